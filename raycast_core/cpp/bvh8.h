// bvh8.h - the single-ray traversal of the 8-wide BVH (Bvh8Node, bvh.h; float rays, AVX2) and
// bvh_traverse, which picks the traversal for a BVH and a query mask. Included at the end of bvh.h.
//
// In: a Bvh with wide8 nodes, a RayPre<float> (o, 1/d, signs, tmin), the query mask, `limit` (a
// reference the leaf callback lowers as closer hits are found) and leaf(first, count) -> bool
// (true: stop, the any-hit query). Out: true when the leaf callback stopped the traversal.
//
// Child test: bvh_traverse_wide's slab test (bbox.h, pbrt-v4 Bounds3::IntersectP) on 8 boxes per
// AVX register, near distances fl(fl(b - o) rho) with rho = fl(1 / d), except that the far
// distances are fl(fl(b - o) rho_far), rho_far = fl(rho (1 + 12u)) computed once per ray, instead
// of fl(fl(fl(b - o) rho) w), w = 1 + 2 gamma(3) = 1 + 6u: one multiply per axis and node less,
// and one less on the far bound's path (in-process A/B, docs/benchmarks.md, stop 20).
// It enters every box the 4-wide / binary test enters (wherever the far distances are normal
// numbers, below), so the leaves reached are again a superset of the binary traversal's and
// results are identical to it. Proof (u = 2^-24; x = fl(b - o) is the same in both tests):
//   - x rho > 0 (the far face ahead), fl(x rho) normal: the old far distance is at most
//     x rho w (1 + u)^2, the new one at least x rho (1 + 12u)(1 - u)^2, and
//     (1 + 12u)(1 - u)^2 - (1 + 6u)(1 + u)^2 = 2u - 36u^2 + 6u^3 > 0. 1 + 12u = 1 + 6 * 2^-23
//     and w are exact in float.
//   - x rho < 0 (the far face behind the origin): both distances are negative and cull the box,
//     since t0 >= tmin >= 0 (the contract in ray.h, checked by the bindings' check_rays).
//   - x = 0: both 0; rho = +-inf (a zero direction component): inf or NaN (0 * inf) in both,
//     and NaN keeps the old bound. rho_far may overflow where rho does not (|d| below about
//     2^-128): then x = 0 gives NaN (no bound: more permissive) and x != 0 an infinity of the
//     product's sign, never below the old value ahead and still negative behind.
//   - fl(x rho) subnormal (|x rho| < 2^-126, a face within about 1e-38 of the origin in t): the
//     new value may be one step (2^-149) further from zero than the old one, e.g. -2^-149 where
//     the old one rounds to -0, and then a box ending at the origin is culled that a ray with
//     tmin = 0 entered before. Hits in it are at t < 2^-126, below what float32 distances resolve
//     (docs/benchmarks.md, stop 19 section 5). Never the other way: the new value's magnitude is
//     never below fl(x rho)'s.
// vmaxps / vminps keep the old bound on NaN as maxps / minps do, and the comparison is the
// ordered <=, as in the 4-wide test. tests/test_cpp_bvh8.py compares this path with the 4-wide
// one bit for bit on rays through shared edges of flat leaf boxes (without the 1 + 12u scale it
// fails).
#pragma once

#include "bvh.h"  // normally included from its end; this makes the header stand alone

#if RC_BVH_AVX2
namespace rc {

// The far-distance scale of the 8-wide child test (file comment).
constexpr float kFarScale8 = 1.0f + 12.0f * 0x1p-24f;

// bvh_traverse_wide's algorithm (bvh.h) with 8 children per node and the child test above.
template <bool kCheckVis, typename Leaf>
RC_TARGET_AVX2 bool bvh8_traverse(const Bvh &bvh, const RayPre<float> &ray, unsigned mask, const float &limit, Leaf &leaf) {
    const Bvh8Node *N = bvh.wide8.data();
    struct Entry {
        uint32_t ref;
        uint32_t count;
        float t;
    };
    Entry stack[kWide8StackSize];
    int sp = 0;
    Entry cur{0, 0, ray.tmin};
    int near[3], far[3];
    __m256 o8[3], rho8[3], rho_far8[3];
    for (int i = 0; i < 3; ++i) {
        near[i] = ray.neg[i] ? 24 + 8 * i : 8 * i;
        far[i] = ray.neg[i] ? 8 * i : 24 + 8 * i;
        o8[i] = _mm256_set1_ps(ray.o[i]);
        rho8[i] = _mm256_set1_ps(ray.inv_d[i]);
        rho_far8[i] = _mm256_set1_ps(ray.inv_d[i] * kFarScale8);
    }
    const __m256 tmin8 = _mm256_set1_ps(ray.tmin);
    for (;;) {
        if (cur.count) {
            if (leaf(cur.ref, unsigned(cur.count))) return true;
        } else {
            const Bvh8Node &n = N[cur.ref];
            unsigned bits = 255;
            if constexpr (kCheckVis) {
                bits = 0;
                for (int c = 0; c < 8; ++c) bits |= unsigned((n.vis[c] & mask) != 0) << c;
            }
            const float *box = &n.lo[0][0];
            __m256 t0 = tmin8, t1 = _mm256_set1_ps(limit);
            for (int i = 0; i < 3; ++i) {
                const __m256 tn = _mm256_mul_ps(_mm256_sub_ps(_mm256_load_ps(box + near[i]), o8[i]), rho8[i]);
                const __m256 tf = _mm256_mul_ps(_mm256_sub_ps(_mm256_load_ps(box + far[i]), o8[i]), rho_far8[i]);
                t0 = _mm256_max_ps(tn, t0);
                t1 = _mm256_min_ps(tf, t1);
            }
            alignas(32) float te[8];
            _mm256_store_ps(te, t0);
            bits &= unsigned(_mm256_movemask_ps(_mm256_cmp_ps(t0, t1, _CMP_LE_OQ)));
            if (bits) {
                if (bvh.prefetch) prefetch_children(bvh, N, n, bits);
                order_children<8>(bits, te, [&](int c) { return Entry{n.ref[c], n.count[c], te[c]}; }, stack, sp, cur);
                continue;
            }
        }
        if (!pop_reachable(stack, sp, limit, cur)) return false;
    }
}

}  // namespace rc
#endif

namespace rc {

template <typename Real, typename Leaf>
inline bool bvh_traverse(const Bvh &bvh, const RayPre<Real> &ray, unsigned mask, const Real &limit, Leaf &&leaf) {
#if RC_BVH_AVX2
    if constexpr (std::is_same_v<Real, float>) {
        if (!bvh.wide8.empty()) {
            if (bvh.uniform_vis & mask) return bvh8_traverse<false>(bvh, ray, mask, limit, leaf);
            return bvh8_traverse<true>(bvh, ray, mask, limit, leaf);
        }
    }
#endif
    if (bvh.wide.empty()) return false;
    if (bvh.uniform_vis & mask) return bvh_traverse_wide<false>(bvh, ray, mask, limit, leaf);
    return bvh_traverse_wide<true>(bvh, ray, mask, limit, leaf);
}

}  // namespace rc
