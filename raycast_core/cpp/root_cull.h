// root_cull.h - Tracer::root_misses: the rays of a group that miss the scene's root box, found 8
// at a time, so that the batch loops (tracer_packet.h packet_schedule) answer them as misses
// without the per-ray set-up and traversal. Member definition, included at the end of tracer.h.
//
// In: rays[0, n), n a multiple of 8 (at most 32), each Ray<float> 32 bytes (o, d, tmin, tmax).
// Out: bit k set when rays[k] certainly hits nothing. Applies to float32 tracers whose single-ray
// traversal is the 8-wide one (bvh8.h: AVX2 CPUs) and whose scene has no planes (planes are
// unbounded, tested outside the BVH); elsewhere it returns 0 and every ray is traced.
//
// The test is bvh8_traverse's child test applied to the root box R (the binary root's box, or
// the top level's in a two-level tracer), with the same operations per lane: rho = fl(1 / d),
// rho_far = fl(rho (1 + 12u)), near and far planes chosen by the sign of rho, t0 = max over
// tmin and the near distances fl(fl(b - o) rho), t1 = min over tmax and the far distances
// fl(fl(b - o) rho_far), each max / min keeping the old bound on NaN, entered when t0 <= t1.
// Why a miss of R is a miss of the traversal: every box the traversal tests at the root (the
// children of the 8-wide root) lies inside R (a node's float box is its primitives' bounds
// rounded outwards, so it contains each descendant's), so per axis its near plane lies at or
// beyond R's along the ray and its far plane at or before R's; subtraction and multiplication
// round monotonically, so its near distances are >= R's and its far distances <= R's, and
// its t0 >= R's t0, its t1 <= R's t1: if R is not entered, no child is, and the traversal ends
// with no hit. NaN distances (0 * inf: d = 0 on an axis and o on a plane) are skipped by both
// tests; a child's plane gives NaN only where R's plane gives +-inf or NaN on the same side,
// which bounds nothing, so the implication holds with them. A ray with NaN or infinite components
// misses in the traversal anyway (Ray::valid), whatever this test says. Results are identical
// with and without it (tests/test_cpp_root_cull.py).
#pragma once

namespace rc {

#if RC_BVH_AVX2
// Rays of 8 (bits) that do not enter box R (root_misses' test).
RC_TARGET_AVX2 RC_ALWAYS_INLINE unsigned root_misses8(const Ray<float> *rays, const BBoxF &R) {
    __m256 c[8];
    load_rays8(rays, c);  // frustum.h: c = o.x, o.y, o.z, d.x, d.y, d.z, tmin, tmax
    const __m256 one = _mm256_set1_ps(1.0f), far_scale = _mm256_set1_ps(kFarScale8);
    __m256 t0 = c[6], t1 = c[7];
    for (int i = 0; i < 3; ++i) {
        const __m256 rho = _mm256_div_ps(one, c[3 + i]);
        const __m256 rho_far = _mm256_mul_ps(rho, far_scale);
        const __m256 lo = _mm256_set1_ps(R.lo[i]), hi = _mm256_set1_ps(R.hi[i]);
        const __m256 nearp = _mm256_blendv_ps(lo, hi, rho), farp = _mm256_blendv_ps(hi, lo, rho);  // sign of rho
        const __m256 tn = _mm256_mul_ps(_mm256_sub_ps(nearp, c[i]), rho);
        const __m256 tf = _mm256_mul_ps(_mm256_sub_ps(farp, c[i]), rho_far);
        t0 = _mm256_max_ps(tn, t0);
        t1 = _mm256_min_ps(tf, t1);
    }
    return ~unsigned(_mm256_movemask_ps(_mm256_cmp_ps(t0, t1, _CMP_LE_OQ))) & 0xFFu;
}

RC_TARGET_AVX2 inline uint32_t root_misses_avx2(const Ray<float> *rays, size_t n, const BBoxF &R) {
    uint32_t m = 0;
    for (size_t k = 0; k + 8 <= n; k += 8) m |= uint32_t(root_misses8(rays + k, R)) << k;
    return m;
}
#endif

template <typename Real>
uint32_t Tracer<Real>::root_misses(const Ray<Real> *rays, size_t n) const {
#if RC_BVH_AVX2
    if constexpr (std::is_same_v<Real, float>) {
        if (P_ || !cpu_has_avx2()) return 0;
        const Bvh &top = two_level_ ? tlas_ : blases_[0]->bvh;
        if (top.wide8.empty() || top.nodes.empty()) return 0;
        return root_misses_avx2(rays, n, top.nodes[0].box);
    }
#endif
    (void)rays; (void)n;
    return 0;
}

}  // namespace rc
