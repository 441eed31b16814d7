// film.h - reconstruction of a tile from its samples: the C++ twin of the splat in
// raycast_core/renderer.py (_splat, used by _supersample_tile) and of sampling.filter_weight_1d.
//
// In:  the samples of the extended rectangle ext = the tile grown by `margin` pixels and clipped
// to the image, n per pixel in PixelRect order (sampler.h); their positions px, py and values
// (R, G, B, A), float32 or float64, summed in float64. Out: the tile's RGBA, float32, row-major.
//
// Filter (separable, d = offset in pixels from a pixel centre, per axis):
//   box: w(d) = 1 if -1/2 <= d < 1/2 else 0 (half-open: each sample belongs to one pixel), radius 1/2;
//   Blackman-Harris of width W: w(d) = 0.35875 - 0.48829 c + 0.14128 (2c^2 - 1) - 0.01168 c (4c^2 - 3),
//   c = cos(2 pi (d / W + 1/2)), for |d| < W/2, else 0; radius W/2.
//   margin = max(0, ceil(radius - 1/2)): the pixels around the tile whose samples can reach it.
// A sample of pixel (col, row) gives target (col + di, row + dj), |di|, |dj| <= margin, inside the
// tile, the weight wy[dj] * wx[di], wx[di] = w(px - (col + di + 1/2)), wy[dj] = w(py - (row + dj + 1/2)).
// Pixel = sum(w v) / max(sum(w), 1e-300).
//
// Invariants: the sums are formed in the NumPy code's order (for each (dj, di), dj outer: the
// samples in order, zero weights skipped, that partial sum then added to the pixel's running sum),
// so with equal weights the result is bit-identical to it; gathered per target pixel, so rows of
// the tile can run on different threads with identical results. Blackman-Harris weights use
// std::cos, NumPy np.cos: equal where both are the correctly rounded libm result (they are on the
// project machine), otherwise an ulp apart.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "sampler.h"
#include "threads.h"

namespace rc {

enum FilterKind : int { kFilterBox = 0, kFilterBlackmanHarris = 1 };
// Widest Blackman-Harris filter the C++ tile path takes (pixels; _core.MAX_FILTER_WIDTH): the
// weight arrays hold 2 * ceil(width / 2) + 1 entries per sample. Wider ones render on the NumPy path.
constexpr double kMaxFilterWidth = 64.0;

struct FilterSpec {
    int kind = kFilterBox;
    double width = 1.5;  // Blackman-Harris width in pixels (unused by the box)

    double radius() const { return kind == kFilterBox ? 0.5 : width / 2.0; }
    int margin() const { return std::max(0, int(std::ceil(radius() - 0.5))); }
    double weight(double d) const {
        if (kind == kFilterBox) return (d >= -0.5 && d < 0.5) ? 1.0 : 0.0;
        if (!(std::abs(d) < width / 2)) return 0.0;
        const double c = std::cos(2.0 * 3.14159265358979323846 * (d / width + 0.5));
        return ((0.35875 - 0.48829 * c) + 0.14128 * (2 * c * c - 1)) - 0.01168 * c * (4 * c * c - 3);
    }
};

// The tile grown by the margin and clipped to the W x H image.
inline PixelRect extended_rect(const PixelRect &tile, int margin, int64_t W, int64_t H) {
    return {std::max<int64_t>(0, tile.x0 - margin), std::max<int64_t>(0, tile.y0 - margin),
            std::min<int64_t>(W, tile.x1 + margin), std::min<int64_t>(H, tile.y1 + margin)};
}

// Per sample of the pixels [p0, p1) of ext: wx[i * K + (di + m)], wy[i * K + (dj + m)], K = 2m + 1,
// zero where the target column / row is outside the tile.
inline void splat_weights(const FilterSpec &f, const PixelRect &ext, const PixelRect &tile, int n, const double *px,
                          const double *py, size_t p0, size_t p1, double *wx, double *wy) {
    const int m = f.margin(), K = 2 * m + 1;
    for (size_t p = p0; p < p1; ++p) {
        const int64_t row = ext.row(p), col = ext.col(p);
        for (size_t i = p * size_t(n); i < (p + 1) * size_t(n); ++i)
            for (int o = -m; o <= m; ++o) {
                const int64_t tc = col + o, tr = row + o;
                wx[i * K + size_t(o + m)] =
                    (tc >= tile.x0 && tc < tile.x1) ? f.weight(px[i] - (double(tc) + 0.5)) : 0.0;
                wy[i * K + size_t(o + m)] =
                    (tr >= tile.y0 && tr < tile.y1) ? f.weight(py[i] - (double(tr) + 0.5)) : 0.0;
            }
    }
}

// RGBA of the tile pixels [q0, q1) (PixelRect order) into out (4 floats per pixel); values (4 per
// sample, float or double) are widened to double.
template <typename T>
void splat_gather(const FilterSpec &f, const PixelRect &ext, const PixelRect &tile, int n, const double *wx,
                  const double *wy, const T *values, size_t q0, size_t q1, float *out) {
    const int m = f.margin(), K = 2 * m + 1;
    for (size_t q = q0; q < q1; ++q) {
        const int64_t tr = tile.row(q), tc = tile.col(q);
        double acc[4] = {0, 0, 0, 0}, wsum = 0;
        for (int dj = -m; dj <= m; ++dj) {
            const int64_t sr = tr - dj;
            if (sr < ext.y0 || sr >= ext.y1) continue;
            for (int di = -m; di <= m; ++di) {
                const int64_t sc = tc - di;
                if (sc < ext.x0 || sc >= ext.x1) continue;
                const size_t p = ext.index(sr, sc);
                double part[4] = {0, 0, 0, 0}, pw = 0;
                for (size_t i = p * size_t(n); i < (p + 1) * size_t(n); ++i) {
                    // A zero weight adds +0.0 (the partial sums start at +0.0, so never -0.0: the
                    // sum is unchanged, as when NumPy skips the sample) and never 0 * inf.
                    const double w = wy[i * K + size_t(dj + m)] * wx[i * K + size_t(di + m)];
                    const bool use = w != 0;
                    pw += w;
                    for (int c = 0; c < 4; ++c) part[c] += use ? w * double(values[4 * i + size_t(c)]) : 0.0;
                }
                wsum += pw;
                for (int c = 0; c < 4; ++c) acc[c] += part[c];
            }
        }
        for (int c = 0; c < 4; ++c) out[4 * q + size_t(c)] = float(acc[c] / std::max(wsum, 1e-300));
    }
}

// The whole splat of a tile: weights for every sample of ext, then every tile pixel gathered,
// each stage a parallel_for over independent pixels (identical output for any thread count).
template <typename T>
void splat_tile(const FilterSpec &f, const PixelRect &ext, const PixelRect &tile, int n, const double *px,
                const double *py, const T *values, float *out, int threads) {
    const size_t K = size_t(2 * f.margin() + 1);
    std::vector<double> wx(ext.pixels() * size_t(n) * K), wy(ext.pixels() * size_t(n) * K);
    parallel_for(ext.pixels(), threads, [&](size_t b, size_t e, int) {  // pixels of ext
        splat_weights(f, ext, tile, n, px, py, b, e, wx.data(), wy.data());
    });
    parallel_for(tile.pixels(), threads, [&](size_t b, size_t e, int) {  // pixels of the tile
        splat_gather(f, ext, tile, n, wx.data(), wy.data(), values, b, e, out);
    });
}

}  // namespace rc
