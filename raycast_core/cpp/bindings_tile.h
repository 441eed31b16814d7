// bindings_tile.h - the argument checks and buffers of Tracer.render_tile / render_tile_into
// (binding layer; included by bindings.cpp after bindings_arrays.h).
//   check_tile_job: the TileJob of one call (tile inside the image, samples, filter).
//   TileBuffers: the tile's output arrays (tile.h TileOutput points into them), P = h*w pixels.
//   check_frame_passes: render_tile_into's full-frame arrays (frame_passes.h) against the image.
#pragma once

#include "frame_passes.h"

namespace {

// Everything but the effect plan (PyTracer::check_plan, checked after these, as before).
TileJob check_tile_job(const CameraFrame &cam, int64_t x0, int64_t y0, int64_t x1, int64_t y1, int samples,
                       uint64_t seed, int filter_kind, double filter_width, bool transparent) {
    TileJob job;
    job.width = int64_t(cam.width);
    job.height = int64_t(cam.height);
    job.tile = check_tile(x0, y0, x1, y1, job.width, job.height);
    job.n = check_samples(samples);
    job.seed = seed;
    job.filter = check_filter(filter_kind, filter_width);
    job.transparent = transparent;
    return job;
}

struct TileBuffers {
    explicit TileBuffers(size_t P)
        : rgba(alloc<float>(4 * P, 0.f)), normal(alloc<float>(3 * P, 0.f)), hit(alloc<bool>(P, false)),
          pos(alloc<double>(3 * P, 0.0)), object(alloc<int32_t>(P, -1)), material(alloc<int32_t>(P, -1)),
          depth(alloc<double>(P, 0.0)) {
        out.rgba = rgba.get();
        out.normal = normal.get();
        out.hit = hit.get();
        out.pos = pos.get();
        out.object = object.get();
        out.material = material.get();
        out.depth = depth.get();
    }
    std::unique_ptr<float[]> rgba, normal;
    std::unique_ptr<bool[]> hit;
    std::unique_ptr<double[]> pos;
    std::unique_ptr<int32_t[]> object, material;
    std::unique_ptr<double[]> depth;
    TileOutput out;
};

// pass_index: (objects,) int32, one per object of the scene, or empty for a pass that stays 0.
FramePasses check_frame_passes(int64_t width, int64_t height, const OutArray &combined, const OutArray &depth,
                               const OutArray &normal, const OutArray &object_index, const OutArray &object_id,
                               const OutArray &material, const AnyArray &pass_index, size_t objects) {
    FramePasses f;
    f.width = width;
    f.height = height;
    f.combined = const_cast<float *>(check_array<float>(combined, "combined", {height, width, 4}));
    f.depth = const_cast<float *>(check_array<float>(depth, "depth", {height, width}));
    f.normal = const_cast<float *>(check_array<float>(normal, "normal", {height, width, 3}));
    f.object_index = const_cast<float *>(check_array<float>(object_index, "object_index", {height, width}));
    f.object_id = const_cast<int32_t *>(check_array<int32_t>(object_id, "object_id", {height, width}));
    f.material = const_cast<int32_t *>(check_array<int32_t>(material, "material_index", {height, width}));
    if (pass_index.size()) {
        f.pass_index = check_array<int32_t>(pass_index, "pass_index", {int64_t(objects)});
        f.objects = objects;
    }
    return f;
}

}  // namespace
