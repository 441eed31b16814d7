// sampler.h - pixel sample positions, the C++ twin of raycast_core/sampling.py pixel_samples.
//
// In:  a pixel rectangle [x0, x1) x [y0, y1), n samples per pixel, a 64-bit seed. Out: per pixel
// (row-major, row y0 first) n positions px, py in image pixels (y from the top), in sample order.
//
// Formulas (all integer arithmetic wraps mod 2^64, so the NumPy uint64 code gives the same bits):
//   key(row, col) = mix(seed*G + row*C1 + col*C2)                 G = 0x9E3779B97F4A7C15 (golden),
//   u(key, s, stream) = (mix(key + (s + stream*2^20 + 1)*G) >> 11) * 2^-53 in [0, 1),
//   mix(z) = splitmix64's finaliser: z ^= z>>30; z *= C1; z ^= z>>27; z *= C2; z ^= z>>31.
// n = 1: the pixel centre (col + 1/2, row + 1/2). n = k^2: jittered grid, sample s in stratum
// (s % k, s / k): ox = (s % k + u(s,0)) / k, oy = (s / k + u(s,1)) / k. Otherwise n-rooks: ox =
// (s + u(s,0)) / n, oy = (perm[s] + u(s,1)) / n, perm = the indices of u(., 2) in ascending order
// (NumPy: argsort). Position px = col + ox, py = row + oy.
//
// Invariants: each double operation is the one NumPy does, in the same order (the build has
// -ffp-contract=off), so positions are bit-identical to sampling.pixel_samples. A pixel's samples
// depend only on (seed, row, col): any tile, any thread. n-rooks ties: equal 53-bit uniforms in one
// pixel (probability about n^2 / 2^54) are ordered by sample index here; NumPy's argsort (an
// unstable quicksort) may order them differently, the only case where the two could differ.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace rc {

constexpr uint64_t kGolden = 0x9E3779B97F4A7C15ull;
constexpr uint64_t kMix1 = 0xBF58476D1CE4E5B9ull;
constexpr uint64_t kMix2 = 0x94D049BB133111EBull;

inline uint64_t splitmix_finalise(uint64_t z) {
    z = (z ^ (z >> 30)) * kMix1;
    z = (z ^ (z >> 27)) * kMix2;
    return z ^ (z >> 31);
}

// sampling._pixel_rng_keys for one pixel (rows, cols are >= 0, so the int64 -> uint64 cast is exact).
inline uint64_t pixel_key(uint64_t seed, int64_t row, int64_t col) {
    return splitmix_finalise(seed * kGolden + uint64_t(row) * kMix1 + uint64_t(col) * kMix2);
}

// sampling._uniforms for one (pixel, sample, stream).
inline double pixel_uniform(uint64_t key, uint64_t s, uint64_t stream) {
    const uint64_t ctr = s + stream * (uint64_t(1) << 20);
    return double(splitmix_finalise(key + (ctr + 1) * kGolden) >> 11) * (1.0 / double(uint64_t(1) << 53));
}

// The k of a jittered k x k grid, or 0 when n is not a square (n-rooks). NumPy: round(sqrt(n)).
inline int grid_side(int n) {
    const int k = int(std::lround(std::sqrt(double(n))));
    return k * k == n ? k : 0;
}

// Offsets in [0, 1)^2 of the n samples of one pixel (sampling.stratified_offsets for one row).
// order: scratch for the n-rooks permutation (resized here; one per worker).
inline void pixel_offsets(uint64_t seed, int64_t row, int64_t col, int n, double *ox, double *oy,
                          std::vector<std::pair<double, int>> &order) {
    if (n == 1) {
        ox[0] = oy[0] = 0.5;
        return;
    }
    const uint64_t key = pixel_key(seed, row, col);
    const int k = grid_side(n);
    if (k) {
        for (int s = 0; s < n; ++s) {
            ox[s] = (double(s % k) + pixel_uniform(key, uint64_t(s), 0)) / double(k);
            oy[s] = (double(s / k) + pixel_uniform(key, uint64_t(s), 1)) / double(k);
        }
        return;
    }
    order.resize(size_t(n));
    for (int s = 0; s < n; ++s) order[size_t(s)] = {pixel_uniform(key, uint64_t(s), 2), s};
    std::sort(order.begin(), order.end());  // ties (equal uniforms) by sample index
    for (int s = 0; s < n; ++s) {
        ox[s] = (double(s) + pixel_uniform(key, uint64_t(s), 0)) / double(n);
        oy[s] = (double(order[size_t(s)].second) + pixel_uniform(key, uint64_t(s), 1)) / double(n);
    }
}

// A pixel rectangle and its samples: pixel p = (row - y0) * (x1 - x0) + (col - x0), sample
// index p * n + s.
struct PixelRect {
    int64_t x0 = 0, y0 = 0, x1 = 0, y1 = 0;
    int64_t width() const { return x1 - x0; }
    int64_t height() const { return y1 - y0; }
    size_t pixels() const { return size_t(width() * height()); }
    // Image row and column of the rectangle's pixel p (row-major, row y0 first).
    int64_t row(size_t p) const { return y0 + int64_t(p) / width(); }
    int64_t col(size_t p) const { return x0 + int64_t(p) % width(); }
    // The inverse: pixel index of image (row, col), which must lie in the rectangle.
    size_t index(int64_t row, int64_t col) const { return size_t((row - y0) * width() + (col - x0)); }
    bool contains(int64_t row, int64_t col) const { return row >= y0 && row < y1 && col >= x0 && col < x1; }
};

// Positions of the samples of pixels [p0, p1) of rect (px, py indexed by sample, see PixelRect).
inline void rect_samples(const PixelRect &r, int n, uint64_t seed, size_t p0, size_t p1, double *px, double *py,
                         std::vector<std::pair<double, int>> &order) {
    for (size_t p = p0; p < p1; ++p) {
        const int64_t row = r.row(p), col = r.col(p);
        double *ox = px + p * size_t(n), *oy = py + p * size_t(n);
        pixel_offsets(seed, row, col, n, ox, oy, order);
        for (int s = 0; s < n; ++s) {
            ox[s] = double(col) + ox[s];
            oy[s] = double(row) + oy[s];
        }
    }
}

}  // namespace rc
