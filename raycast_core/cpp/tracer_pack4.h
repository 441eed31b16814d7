// tracer_pack4.h - the float32 watertight test of one 4-triangle packet (TriPack4) against one
// ray (member definition, included at the end of tracer.h; see test_pack there).
//
// test_pack is always inlined and takes its edge functions from a policy (edge4.h): Edge4Sse in
// the 4-wide traversal's baseline leaves, Edge4Avx in the AVX2 leaves of the 8-wide traversals
// (closest_impl / any_impl through traverse_packs, and packet_blas).
#pragma once

#if RC_BVH_SSE
namespace rc {

template <typename Real>
template <typename Edge, typename Hit>
RC_ALWAYS_INLINE bool Tracer<Real>::test_pack(const Blas &B, size_t p, const PackRay &pr, float limit, Hit &&hit) const {
    const TriPack4 &pk = B.packs[p];
    const __m128 az = _mm_sub_ps(_mm_load_ps(pk.v[pr.kz]), pr.oz);
    const __m128 bz = _mm_sub_ps(_mm_load_ps(pk.v[3 + pr.kz]), pr.oz);
    const __m128 cz = _mm_sub_ps(_mm_load_ps(pk.v[6 + pr.kz]), pr.oz);
    const __m128 ax = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[pr.kx]), pr.ox), _mm_mul_ps(pr.Sx, az));
    const __m128 ay = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[pr.ky]), pr.oy), _mm_mul_ps(pr.Sy, az));
    const __m128 bx = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[3 + pr.kx]), pr.ox), _mm_mul_ps(pr.Sx, bz));
    const __m128 by = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[3 + pr.ky]), pr.oy), _mm_mul_ps(pr.Sy, bz));
    const __m128 cx = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[6 + pr.kx]), pr.ox), _mm_mul_ps(pr.Sx, cz));
    const __m128 cy = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[6 + pr.ky]), pr.oy), _mm_mul_ps(pr.Sy, cz));
    const __m128 e0 = Edge::edge4(bx, cy, by, cx), e1 = Edge::edge4(cx, ay, cy, ax), e2 = Edge::edge4(ax, by, ay, bx);
    const __m128 zero = _mm_setzero_ps();
    const __m128 neg = _mm_or_ps(_mm_or_ps(_mm_cmplt_ps(e0, zero), _mm_cmplt_ps(e1, zero)), _mm_cmplt_ps(e2, zero));
    const __m128 pos = _mm_or_ps(_mm_or_ps(_mm_cmpgt_ps(e0, zero), _mm_cmpgt_ps(e1, zero)), _mm_cmpgt_ps(e2, zero));
    const __m128 det = _mm_add_ps(_mm_add_ps(e0, e1), e2);
    unsigned ok = unsigned(_mm_movemask_ps(_mm_andnot_ps(_mm_and_ps(neg, pos), _mm_cmpneq_ps(det, zero))));
    if (!ok) return false;
    const __m128 z0 = _mm_mul_ps(az, pr.Sz), z1 = _mm_mul_ps(bz, pr.Sz), z2 = _mm_mul_ps(cz, pr.Sz);
    const __m128 ts = _mm_add_ps(_mm_add_ps(_mm_mul_ps(e0, z0), _mm_mul_ps(e1, z1)), _mm_mul_ps(e2, z2));
    const __m128 inv = _mm_div_ps(_mm_set1_ps(1.0f), det);
    const __m128 t = _mm_mul_ps(ts, inv);
    ok &= unsigned(_mm_movemask_ps(_mm_and_ps(_mm_cmpgt_ps(t, pr.tmin), _mm_cmplt_ps(t, _mm_set1_ps(limit)))));
    if (!ok) return false;
    const __m128 absmask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
    const __m128 max_zt = _mm_max_ps(_mm_and_ps(z0, absmask), _mm_max_ps(_mm_and_ps(z1, absmask), _mm_and_ps(z2, absmask)));
    const __m128 delta_z = _mm_mul_ps(_mm_set1_ps(gamma<float>(3)), max_zt);
    const unsigned fast = unsigned(_mm_movemask_ps(_mm_cmpgt_ps(_mm_min_ps(_mm_min_ps(z0, z1), z2), delta_z)));
    if ((ok & fast) != ok) {
        // Lanes next to the origin: the scalar test's delta_t bound, the same float operations
        // in the same order (max of |.| over three values: any order gives the same value).
        const __m128 max_xt = _mm_max_ps(_mm_and_ps(ax, absmask), _mm_max_ps(_mm_and_ps(bx, absmask), _mm_and_ps(cx, absmask)));
        const __m128 max_yt = _mm_max_ps(_mm_and_ps(ay, absmask), _mm_max_ps(_mm_and_ps(by, absmask), _mm_and_ps(cy, absmask)));
        const __m128 delta_x = _mm_mul_ps(_mm_set1_ps(gamma<float>(5)), _mm_add_ps(max_xt, max_zt));
        const __m128 delta_y = _mm_mul_ps(_mm_set1_ps(gamma<float>(5)), _mm_add_ps(max_yt, max_zt));
        const __m128 delta_e = _mm_mul_ps(
            _mm_set1_ps(2.0f),
            _mm_add_ps(_mm_add_ps(_mm_mul_ps(_mm_mul_ps(_mm_set1_ps(gamma<float>(2)), max_xt), max_yt), _mm_mul_ps(delta_y, max_xt)),
                       _mm_mul_ps(delta_x, max_yt)));
        const __m128 max_e = _mm_max_ps(_mm_and_ps(e0, absmask), _mm_max_ps(_mm_and_ps(e1, absmask), _mm_and_ps(e2, absmask)));
        const __m128 delta_t = _mm_mul_ps(
            _mm_mul_ps(_mm_set1_ps(3.0f),
                       _mm_add_ps(_mm_add_ps(_mm_mul_ps(_mm_mul_ps(_mm_set1_ps(gamma<float>(3)), max_e), max_zt), _mm_mul_ps(delta_e, max_zt)),
                                  _mm_mul_ps(delta_z, max_e))),
            _mm_and_ps(inv, absmask));
        ok &= fast | unsigned(_mm_movemask_ps(_mm_cmpnle_ps(t, delta_t)));
        if (!ok) return false;
    }
    alignas(16) float tt[4], b0[4], b1[4], b2[4];
    _mm_store_ps(tt, t);
    _mm_store_ps(b0, _mm_mul_ps(e0, inv));
    _mm_store_ps(b1, _mm_mul_ps(e1, inv));
    _mm_store_ps(b2, _mm_mul_ps(e2, inv));
    while (ok) {
        const int l = __builtin_ctz(ok);
        ok &= ok - 1;
        if (hit(tt[l], pk.id[l], b0[l], b1[l], b2[l], uint32_t(4 * p + size_t(l)))) return true;
    }
    return false;
}

}  // namespace rc
#endif
