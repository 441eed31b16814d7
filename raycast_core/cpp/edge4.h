// edge4.h - the edge functions of the 4-triangle watertight test (test_pack, tracer_pack4.h):
// a*b - c*d for 4 float lanes, as exact double products rounded once to float, the value of
// edge_function(float) (triangle.h) lane by lane; and traverse_packs, the single-ray traversal
// whose leaf function is compiled with the edge policy of the traversal's target.
//
// Two policies with the same IEEE operations (exact float -> double conversions, one rounding per
// product and per difference, one to float), so the same bits: Edge4Sse, two doubles per SSE2
// register (the baseline), and Edge4Avx, four per AVX register, half the instructions (measured +3
// to +5 % on incoherent batches; docs/benchmarks.md, stop 20). Edge4Avx::edge4 is plain `inline`,
// not always_inline: GCC refuses to force an AVX2 function into test_pack's (baseline) body, but
// inlines it once test_pack is inlined into an AVX2 caller (checked in the disassembly: vcvtps2pd
// to %ymm registers in the 8-wide leaves). watertight8.h's edge8 is Edge4Avx on each half.
#pragma once

#include "bvh.h"  // RC_BVH_SSE, RC_BVH_AVX2, RC_TARGET_AVX2, RC_ALWAYS_INLINE

#if RC_BVH_SSE
namespace rc {

// a*b - c*d per lane as exact double products rounded once to float (edge_function(float)).
struct Edge4Sse {
    static RC_ALWAYS_INLINE __m128 edge4(__m128 a, __m128 b, __m128 c, __m128 d) {
        const __m128d lo = _mm_sub_pd(_mm_mul_pd(_mm_cvtps_pd(a), _mm_cvtps_pd(b)), _mm_mul_pd(_mm_cvtps_pd(c), _mm_cvtps_pd(d)));
        const __m128d hi = _mm_sub_pd(_mm_mul_pd(_mm_cvtps_pd(_mm_movehl_ps(a, a)), _mm_cvtps_pd(_mm_movehl_ps(b, b))),
                                      _mm_mul_pd(_mm_cvtps_pd(_mm_movehl_ps(c, c)), _mm_cvtps_pd(_mm_movehl_ps(d, d))));
        return _mm_movelh_ps(_mm_cvtpd_ps(lo), _mm_cvtpd_ps(hi));
    }
};
#if RC_BVH_AVX2
struct Edge4Avx {
    RC_TARGET_AVX2 static inline __m128 edge4(__m128 a, __m128 b, __m128 c, __m128 d) {
        return _mm256_cvtpd_ps(_mm256_sub_pd(_mm256_mul_pd(_mm256_cvtps_pd(a), _mm256_cvtps_pd(b)),
                                             _mm256_mul_pd(_mm256_cvtps_pd(c), _mm256_cvtps_pd(d))));
    }
};
#endif

// The single-ray traversal of a BLAS whose primitives are all visible to the query, with
// leaf(edge, first, count) (an always-inline lambda that runs test_pack<decltype(edge)>)
// wrapped in a leaf function for the traversal's target: an AVX2 one with Edge4Avx for the
// 8-wide BVH, a baseline one with Edge4Sse for the 4-wide BVH.
// Whether the wrapper is inlined into the traversal loop is left to GCC (stop 19 measured a leaf
// forced inline 0.93-0.94x).
template <typename Leaf>
inline bool traverse_packs(const Bvh &bvh, const RayPre<float> &r, unsigned mask, const float &limit, Leaf &leaf) {
#if RC_BVH_AVX2
    if (!bvh.wide8.empty()) {
        auto leaf8 = [&](uint32_t first, unsigned count) RC_TARGET_AVX2 { return leaf(Edge4Avx{}, first, count); };
        return bvh8_traverse<false>(bvh, r, mask, limit, leaf8);
    }
#endif
    auto leaf4 = [&](uint32_t first, unsigned count) { return leaf(Edge4Sse{}, first, count); };
    return bvh_traverse(bvh, r, mask, limit, leaf4);
}

}  // namespace rc
#endif
