// ray_order.h - a coherent order for a window of rays that the caller gives in image rows
// (scanline order): the packet path (frustum.h) is faster on square packets (4 x 4 pixels) than on
// thin ones (16 x 1 pixels), because a square packet's frustum is narrower.
//
// In:  rays [b, e) of a batch of n rays through ray_at(i) -> Ray<float> (the window: one
//      parallel_for chunk of up to kOrderWindow rays; rays b - 1 and e are read too where they
//      exist), the extent of the scene (largest side of the BVH root box).
// Out: coherent_order(...) == true, s.perm[0 .. e-b) = the window's positions (ray b + p) in
//      the new order (the batch then reads ray b + s.perm[j] at position j); false: keep the
//      caller's order.
//
// Method: rows, then 4 rows in lockstep. The position along a row is the ray component (of the
// direction, or of the origin over the extent) whose steps in the sampled packets go one way (the
// row direction) most consistently, and of those the one that moves furthest; it changes a little
// from ray to ray along a row and jumps back at a row's end, where a new row starts: a step
// against the row direction of more than kOrderBreak times the larger of cunit (the samples'
// median step of the position) and the shorter of its two neighbouring steps (steps grow smoothly
// where a row crosses a curved surface at a grazing angle); a non-finite step too. A jump forward
// (a hole in a row, a second object) stays inside the row. Rows need not have one length (the
// shadow rays of an object's pixels: as many per row as the object covers). Each group of 4
// consecutive rows is aligned at the middle of its first row (binary search on each row's
// positions; a row running the other way is read backwards) and emitted in blocks of 4 rays of
// each row in turn, so that a packet of 16 consecutive rays covers 4 x 4 pixels. Before each whole
// block, the rays emitted since the last packet boundary (a group's ragged left edge, a cut row's
// or an earlier group's tail) are moved to the end of the group, so that the whole blocks start on
// packet boundaries. O(window), no sort.
//
// When it applies (tests 1 and 2 look at kOrderSamples of the caller's packets only):
//  1. at most half of the sampled packets fail the direction-spread test of make_packet (its
//     wider limit): no order makes random rays coherent, so an incoherent batch pays for the
//     samples only;
//  2. the sampled packets are long and thin: their mean span (largest component range) is more
//     than kOrderMinSpan median steps (largest component difference of consecutive rays), and
//     the position moves the same way at almost every step of every sampled packet
//     (kOrderMonotonic: 4 x 4 blocks step back every 4th ray and fail, as do rows that run both
//     ways);
//  3. the window has at least 2 whole rows (one pass over it finds them); a row cut by the
//     window's start or end is not part of a group (its rays stay in order, apart from the tail
//     moved as above).
// The order never changes a result: every ray is traced by itself or in a packet, with
// identical results either way (tracer_packet.h); only which rays share a packet changes.
// Whether a tracer's scene is worth it at all: order_pays.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "frustum.h"
#include "ray.h"
#include "threads.h"

namespace rc {

// Rays per window (one parallel_for chunk): 16 rows of a 512-wide image (against 4096: fewer rows
// cut by a window's ends; measured on the benchmark's shadow rays, docs/benchmarks.md, stop 18).
constexpr size_t kOrderWindow = 8192;
// The smallest window that is reordered (order_chunk): below, the samples would be a large part
// of a window that holds 4 rows of small images only.
constexpr size_t kOrderMinWindow = 1024;
// Sampled packets per window; the least mean span of a sampled packet, in median steps, for which
// the window is reordered; a row ends at a step back of more than kOrderBreak local steps.
constexpr size_t kOrderSamples = 8;
constexpr float kOrderMinSpan = 9.0f;
constexpr float kOrderBreak = 8.0f;
// Least share of the position's steps in the sampled packets that go the row direction, net of
// those that go back (1: every step one way).
constexpr float kOrderMonotonic = 0.8f;

// One worker's buffers, reused from window to window (positions and indices, no rays).
struct OrderScratch {
    std::vector<float> c, step;  // each ray's position along its row; the signed step to it
    // Window positions (ray b + position): row starts; the new order; rays waiting for a group's end.
    std::vector<uint32_t> row, perm, rest;
    bool busy = false;           // in_coherent_order on this thread is using it
};

// Component k of ray r as ray_order compares them: k < 3 the direction, else the origin / extent.
template <typename R>
RC_ALWAYS_INLINE float order_component(const R &r, int k, float inv_extent) {
    return k < 3 ? float(r.d[k]) : float(r.o[k - 3]) * inv_extent;
}
template <typename R>
RC_ALWAYS_INLINE float order_step(const R &a, const R &b, float inv_extent) {
    float g = 0;
    for (int i = 0; i < 3; ++i) {
        g = std::max(g, std::fabs(float(a.d[i]) - float(b.d[i])));
        g = std::max(g, std::fabs(float(a.o[i]) - float(b.o[i])) * inv_extent);
    }
    return g;  // NaN components count as 0 here; such rays are invalid and only miss
}

template <typename RayAt>
bool coherent_order(size_t b, size_t e, size_t n, float extent, RayAt &&ray_at, OrderScratch &s) {
    const size_t m = e - b;
    constexpr size_t K = size_t(kPacket), Q = kOrderSamples;
    if (m < Q * K || !(extent > 0) || !std::isfinite(extent)) return false;
    const float inv_extent = 1.0f / extent;
    constexpr float max_spread = std::max(kPacketMaxDirSpread, kPacketMaxDirSpreadPointOrigin);
    // Samples: Q packets evenly spread over the window. Test 1 (direction spread), their steps
    // (median: the unit of test 2) and spans; per component the signs of its steps summed over
    // all sampled packets (along rows that all run one way: 15 of 15 per packet, less one where
    // a packet crosses a row's end; 9 of 15 in 4 x 4 blocks; about 0 for a component symmetric
    // about the rows' middle, which moves one way in the left half and back in the right) and how
    // far it moves from a packet's first ray to its last.
    size_t firsts[Q], incoherent = 0;
    for (size_t q = 0; q < Q; ++q) {
        const size_t first = firsts[q] = b + (m / K) * q / Q * K;
        float lo[3], hi[3];
        const auto r0 = ray_at(first);  // Ray<float> (a float64 tracer has no extent: never here)
        for (int k = 0; k < 3; ++k) lo[k] = hi[k] = float(r0.d[k]);
        for (size_t j = 1; j < K; ++j) {
            const auto r = ray_at(first + j);
            for (int k = 0; k < 3; ++k) {
                lo[k] = std::min(lo[k], float(r.d[k]));
                hi[k] = std::max(hi[k], float(r.d[k]));
            }
        }
        incoherent += !((hi[0] - lo[0] <= max_spread) & (hi[1] - lo[1] <= max_spread) & (hi[2] - lo[2] <= max_spread));
        if (2 * incoherent > Q) return false;  // random rays leave after Q / 2 + 1 packets
    }
    // steps[i]: the largest component difference of step i (NaN differences count as none);
    // diff[k][i]: component k's (|NaN| stays NaN: an invalid ray, which only misses).
    constexpr size_t S = Q * (K - 1);
    float steps[S], diff[6][S];
    size_t n_steps = 0;
    float span_sum = 0, travel[6] = {0, 0, 0, 0, 0, 0}, signs[6] = {0, 0, 0, 0, 0, 0};
    for (size_t q = 0; q < Q; ++q) {
        const size_t first = firsts[q];
        float lo[6], hi[6], x0[6], sign[6] = {0, 0, 0, 0, 0, 0}, xp[6];
        const auto r0 = ray_at(first);
        for (int k = 0; k < 6; ++k) lo[k] = hi[k] = x0[k] = xp[k] = order_component(r0, k, inv_extent);
        for (size_t j = 1; j < K; ++j, ++n_steps) {
            const auto r = ray_at(first + j);
            float g = 0;
            for (int k = 0; k < 6; ++k) {
                const float x = order_component(r, k, inv_extent), dx = x - xp[k];
                lo[k] = std::min(lo[k], x);
                hi[k] = std::max(hi[k], x);
                sign[k] += float(dx > 0) - float(dx < 0);
                diff[k][n_steps] = std::fabs(dx);
                g = std::max(g, std::fabs(dx));  // std::max(g, NaN) keeps g
                xp[k] = x;
            }
            steps[n_steps] = g;
        }
        float span = 0;
        for (int k = 0; k < 6; ++k) {
            span = std::max(span, hi[k] - lo[k]);
            travel[k] += std::fabs(xp[k] - x0[k]);
            signs[k] += sign[k];
        }
        span_sum += span;
    }
    std::nth_element(steps, steps + n_steps / 2, steps + n_steps);
    const float unit = steps[n_steps / 2];
    if (!(unit > 0) || !std::isfinite(unit) || !(span_sum > kOrderMinSpan * unit * float(Q))) return false;
    // The position: of the components whose steps go one way most often (within 2 steps of the
    // most), the one that moves furthest.
    float most = 0;
    for (int k = 0; k < 6; ++k) most = std::max(most, std::fabs(signs[k]));
    int axis = -1;
    for (int k = 0; k < 6; ++k)
        if (std::fabs(signs[k]) >= most - 2 && (axis < 0 || travel[k] > travel[axis])) axis = k;
    if (axis < 0 || !(std::fabs(signs[axis]) >= kOrderMonotonic * float(Q * (K - 1)))) return false;
    // cunit: the position's median step in the samples (NaN dropped: nth_element needs an order).
    float *dc = diff[axis];
    const size_t n_dc = size_t(std::remove_if(dc, dc + S, [](float x) { return x != x; }) - dc);
    if (n_dc == 0) return false;
    std::nth_element(dc, dc + n_dc / 2, dc + n_dc);
    const float cunit = dc[n_dc / 2];
    if (!(cunit > 0) || !std::isfinite(cunit)) return false;
    // Pass over the window: each ray's position and the step to it from the ray before; then the
    // row starts (test 3): a step of more than kOrderBreak times the shorter of its neighbours
    // (and of cunit, the sampled packets' median step of the position). A NaN position (an
    // invalid ray, which only misses) becomes -inf, so that the searches below see ordered
    // values; its steps are breaks, so it is a row of its own.
    s.c.resize(m);
    s.step.resize(m + 1);
    const float back = signs[axis] > 0 ? -1.0f : 1.0f;  // a step back: step * back > 0
    auto pos = [&](const auto &r) {
        const float x = order_component(r, axis, inv_extent);
        return x == x ? x : -INFINITY;
    };
    for (size_t j = 0; j < m; ++j) s.c[j] = pos(ray_at(b + j));
    s.step[0] = s.step[m] = 0;  // step[j]: from ray j - 1 to ray j; step[0], step[m]: none
    for (size_t j = 1; j < m; ++j) s.step[j] = s.c[j] - s.c[j - 1];
    s.row.clear();
    s.row.push_back(0);
    auto breaks = [&](float step, float before, float after) {
        const float near = std::max(cunit, std::min(std::fabs(before), std::fabs(after)));
        return !std::isfinite(step) || step * back > kOrderBreak * near;
    };
    for (size_t j = 1; j < m; ++j)
        if (breaks(s.step[j], s.step[j - 1], s.step[j + 1])) s.row.push_back(uint32_t(j));
    s.row.push_back(uint32_t(m));
    // A row cut by the window's start or end (no jump from the ray before / to the ray after the
    // window: rays b - 1, e of the batch) keeps its order, alone; the others form the groups.
    const size_t nrows = s.row.size() - 1;
    const bool cut_first = b > 0 && !breaks(s.c[0] - pos(ray_at(b - 1)), s.step[1], s.step[1]);
    const bool cut_last = e < n && !breaks(pos(ray_at(e)) - s.c[m - 1], s.step[m - 1], s.step[m - 1]);
    const size_t g0 = cut_first ? 1 : 0, g1 = std::max(g0, nrows - (cut_last ? 1 : 0));
    if (g1 - g0 < 2) return false;  // fewer than 2 whole rows
    // Each group of 4 rows in lockstep, aligned at the middle of its first row: row i's ray
    // nearest to position C (that middle ray's) is its ray start_i, and block k holds rays
    // [start_i + 4k, start_i + 4k + 4) of every row i (earlier rays: k < 0), the rows in turn.
    // Aligned in the middle, where rays of one column lie closest across rows (near a
    // silhouette the surface turns away, and the positions of one column drift apart).
    s.perm.resize(m);
    size_t out = 0;
    for (uint32_t j = 0; j < s.row[g0]; ++j) s.perm[out++] = j;
    for (size_t g = g0; g < g1; g += 4) {
        const size_t rows = std::min<size_t>(4, g1 - g);
        long first[4], len[4], dir[4], start[4];
        for (size_t i = 0; i < rows; ++i) {
            const long r0 = long(s.row[g + i]), r1 = long(s.row[g + i + 1]);
            const bool reversed = s.c[size_t(r1 - 1)] < s.c[size_t(r0)];
            first[i] = reversed ? r1 - 1 : r0;
            len[i] = r1 - r0;
            dir[i] = reversed ? -1 : 1;
        }
        const float C = s.c[size_t(first[0] + dir[0] * (len[0] / 2))];
        long kmin = 0, kmax = 0;
        for (size_t i = 0; i < rows; ++i) {
            // The first ray at or past C (positions rise along dir: a binary search), or the
            // one before it where that is nearer.
            auto at = [&](long p) { return s.c[size_t(first[i] + dir[i] * p)]; };
            long lo = 0, hi = len[i];
            while (lo < hi) {
                const long mid = (lo + hi) / 2;
                if (at(mid) < C) lo = mid + 1;
                else hi = mid;
            }
            if (lo == len[i] || (lo > 0 && C - at(lo - 1) < at(lo) - C)) --lo;
            start[i] = lo;
            kmin = std::min(kmin, -((lo + 3) / 4));
            kmax = std::max(kmax, (len[i] - lo + 3) / 4);
        }
        // Packets are kPacket consecutive rays from the window's start, so a block of fewer
        // (a row's ends, a group of fewer than 4 rows) would put every later packet across two
        // blocks: before a whole block, the rays emitted since the last packet boundary (at most
        // kPacket - 1; from this group's left edge, or earlier) wait in `rest` for the group's end.
        s.rest.clear();
        for (long k = kmin; k < kmax; ++k) {
            long count = 0;
            for (size_t i = 0; i < rows; ++i)
                count += std::max(0L, std::min(len[i], start[i] + 4 * k + 4) - std::max(0L, start[i] + 4 * k));
            if (count == long(kPacket))
                for (; out % size_t(kPacket); --out) s.rest.push_back(s.perm[out - 1]);
            for (size_t i = 0; i < rows; ++i) {
                const long p0 = std::max(0L, start[i] + 4 * k), p1 = std::min(len[i], start[i] + 4 * k + 4);
                for (long p = p0; p < p1; ++p) s.perm[out++] = uint32_t(first[i] + dir[i] * p);
            }
        }
        for (auto it = s.rest.rbegin(); it != s.rest.rend(); ++it) s.perm[out++] = *it;
    }
    for (uint32_t j = s.row[g1]; j < m; ++j) s.perm[out++] = j;
    return true;
}

// Whether a tracer's queries gain from the order: where its BVHs and leaf data outgrow the L2
// cache (Bvh::traversal_bytes, as for prefetching), a packet of 16 x 1 rays fetches nodes a
// 4 x 4 packet does not; below, the nodes are cached either way and the reordering is pure cost.
// Measured (vs_embree.py, docs/benchmarks.md, stop 18), scanline primary rays with / without:
// 960 triangles (62 KB) 0.79x, 9800 (0.67 MB) 0.96x, 99k (6.7 MB) 1.02-1.10x, 1M 1.04-1.10x.
// The bytes are the bottom-level BVHs' (a two-level tracer's top level is small), as
// bvh_info()["traversal_bytes"] reports them.
template <typename Tracer>
bool order_pays(const Tracer &tr) {
    return tr.traversal_bytes() > l2_cache_bytes();
}

// The parallel_for chunk of a batch of n rays that may be reordered: kOrderWindow, but small
// enough for 8 chunks per worker (load balance), a whole number of packets; 0 where that is under
// kOrderMinWindow (the tests' samples would be a large part of a window that holds 4 rows of
// small images only: such batches keep their order and kChunk).
inline size_t order_chunk(size_t n, int threads) {
    const size_t c = std::min(n / (8 * size_t(resolve_threads(threads))), kOrderWindow) / size_t(kPacket) * size_t(kPacket);
    return c >= kOrderMinWindow ? c : 0;
}

// One scratch per thread (pool helpers and callers keep theirs: about 100 KiB for a full window,
// more where a window has many rows; held for the thread's life).
inline OrderScratch &order_scratch() {
    static thread_local OrderScratch s;
    return s;
}

// Runs batch(count, idx, at) on the window [b, e) of a batch of n rays: position j < count holds
// the ray at(j) of index idx(j), in coherent order where coherent_order applies (and `enabled`;
// `reordered` then grows by the window's size), else idx(j) = b + j. Returns what batch returns
// (the rays it traced in packets). A call nested in batch on the same thread keeps its order
// (the scratch is in use).
template <typename Tracer, typename RayAt, typename Batch>
size_t in_coherent_order(const Tracer &tr, size_t b, size_t e, size_t n, bool enabled, RayAt &&ray_at,
                         size_t &reordered, Batch &&batch) {
    OrderScratch &s = order_scratch();
    if (enabled && !s.busy && coherent_order(b, e, n, tr.packet_extent(), ray_at, s)) {
        reordered += e - b;
        struct Busy {
            bool &flag;
            explicit Busy(bool &f) : flag(f) { flag = true; }
            ~Busy() { flag = false; }
        } busy(s.busy);
        // The rays are read through perm, not copied into a sorted buffer first: without the
        // copy (32 bytes a ray, written and read back), 100k-triangle scanline batches ran
        // faster: shadow +2 % on 1 thread and +6 to 9 % on 2, primary +3 to 4 % on 1 thread,
        // reflection +3 to 11 % on 2, the others within the noise (in-process A/B on an AMD EPYC
        // with 512 KiB of L2, docs/benchmarks.md, stop 22).
        const uint32_t *perm = s.perm.data();
        return batch(e - b, [perm, b](size_t j) { return b + size_t(perm[j]); },
                     [&ray_at, perm, b](size_t j) { return ray_at(b + size_t(perm[j])); });
    }
    return batch(e - b, [b](size_t j) { return b + j; }, [&ray_at, b](size_t j) { return ray_at(b + j); });
}

}  // namespace rc
