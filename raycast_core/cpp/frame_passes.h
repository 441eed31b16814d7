// frame_passes.h - writes one render tile's outputs (TileOutput, tile.h) into the full-frame
// passes of renderer.render.
//
// In: the tile rectangle and its outputs (P = h*w pixels, row-major, row y0 first). Out: the tile's
// pixels of the frame arrays, each C-contiguous with `height` rows of `width` pixels (row 0 = image
// row 0, as the tile rows are):
//   combined     (H, W, 4) float32  the tile's filtered RGBA
//   depth        (H, W) float32     the pixel-centre depth, background_depth on a miss
//   normal       (H, W, 3) float32  the face-forwarded shading normal (0 on a miss)
//   object_index (H, W) float32     pass_index[object] on a hit, 0 on a miss or without pass_index
//   object_id    (H, W) int32       -1 on a miss
//   material     (H, W) int32       -1 on a miss
// The values are those of renderer.render's NumPy assignments from CppTracer.render_tile (float64
// depth rounded to float32 once, int pass indices converted exactly), so a render is the same
// picture whichever of the two writes it. Writing here saves the six per-tile NumPy assignments
// and the tile's result arrays: the 640x480 Whitted render at 1 spp on 2 threads (80 tiles) went
// from 53.9-54.9 to 52.3-52.6 ms (best of 15, three alternated runs; docs/benchmarks.md, stop 17).
#pragma once

#include <cstddef>
#include <cstdint>

#include "sampler.h"
#include "tile.h"

namespace rc {

struct FramePasses {
    int64_t width = 0, height = 0;
    float *combined = nullptr, *depth = nullptr, *normal = nullptr, *object_index = nullptr;
    int32_t *object_id = nullptr, *material = nullptr;
    const int32_t *pass_index = nullptr;  // per object; nullptr: the pass stays 0
    size_t objects = 0;                   // entries of pass_index
};

// tile must lie inside the frame (check_tile) and out's object ids must index pass_index (they
// are object indices of the traced scene; an id outside it writes 0, never reads past the array).
inline void write_tile_passes(const PixelRect &tile, const TileOutput &out, const FramePasses &f, float background_depth) {
    const size_t w = size_t(tile.width());
    for (int64_t y = tile.y0; y < tile.y1; ++y) {
        const size_t row = size_t(y) * size_t(f.width) + size_t(tile.x0);  // frame pixel of the row's first
        const size_t src = size_t(y - tile.y0) * w;                        // tile pixel of the same
        for (size_t c = 0; c < w; ++c) {
            const size_t i = src + c, p = row + c;
            const bool hit = out.hit[i];
            for (int k = 0; k < 4; ++k) f.combined[4 * p + k] = out.rgba[4 * i + k];
            for (int k = 0; k < 3; ++k) f.normal[3 * p + k] = out.normal[3 * i + k];
            f.depth[p] = hit ? float(out.depth[i]) : background_depth;
            f.object_id[p] = out.object[i];
            f.material[p] = out.material[i];
            const int32_t o = out.object[i];
            f.object_index[p] = hit && f.pass_index && o >= 0 && size_t(o) < f.objects ? float(f.pass_index[o]) : 0.f;
        }
    }
}

}  // namespace rc
