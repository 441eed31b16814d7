// watertight8.h - the float32 watertight ray-triangle test (triangle.h) on 8 AVX lanes.
//
// In: the three vertices of the triangle(s), already permuted for the rays (x = axis kx, y = ky,
// z = kz of WatertightRay), and the rays' WatertightRay values, per lane; the packet leaf
// (tracer_packet.h) broadcasts one triangle against 8 rays. Out: the mask of lanes that hit
// inside (tmin, limit) and, for them, t and the barycentrics.
//
// Every lane performs the float operations of intersect_triangle_watertight<float> in the same
// order, with no contraction (-ffp-contract=off): translation, shear, the edge functions as
// differences of exact double products rounded once to float (4 lanes per __m256d), the sign and
// det tests, t, the fast acceptance when every vertex is conservatively in front, and otherwise
// the delta_t bound. So each lane's hit/miss, t and barycentrics are the scalar test's, bit for bit.
// Before the exact edge functions, a float pre-filter (sign_conflicts8) drops the lanes whose
// exact edge functions provably have opposite strict signs, i.e. lanes the sign test rejects
// anyway (most lanes of a packet leaf: they miss the triangle); the result does not change.
// Lanes whose vertices are NaN (sphere slots, padding) produce NaN t and never hit.
#pragma once

#include "bvh.h"
#include "edge4.h"  // Edge4Avx

#if RC_BVH_AVX2
namespace rc {

struct Watertight8Tri {
    __m256 x[3], y[3], z[3];  // vertex c: (x[c], y[c], z[c]) in the permuted axes
};

struct Watertight8Ray {
    __m256 ox, oy, oz, Sx, Sy, Sz, tmin, limit;
};

struct Watertight8Hit {
    __m256 t, b0, b1, b2;
};

// a*b - c*d per lane as exact double products rounded once to float (edge_function(float)):
// Edge4Avx::edge4 (edge4.h) on each 4-lane half.
RC_TARGET_AVX2 RC_ALWAYS_INLINE __m256 edge8(__m256 a, __m256 b, __m256 c, __m256 d) {
    const __m128 lo = Edge4Avx::edge4(_mm256_castps256_ps128(a), _mm256_castps256_ps128(b), _mm256_castps256_ps128(c),
                                      _mm256_castps256_ps128(d));
    const __m128 hi = Edge4Avx::edge4(_mm256_extractf128_ps(a, 1), _mm256_extractf128_ps(b, 1), _mm256_extractf128_ps(c, 1),
                                      _mm256_extractf128_ps(d, 1));
    return _mm256_insertf128_ps(_mm256_castps128_ps256(lo), hi, 1);
}

RC_TARGET_AVX2 RC_ALWAYS_INLINE __m256 abs8(__m256 x) {
    return _mm256_and_ps(x, _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff)));
}

RC_TARGET_AVX2 RC_ALWAYS_INLINE __m256 max_abs3(__m256 a, __m256 b, __m256 c) {
    return _mm256_max_ps(abs8(a), _mm256_max_ps(abs8(b), abs8(c)));
}

// Lanes whose exact edge functions certainly have a strict sign conflict (a miss), from float
// products: e = fl(fl(p) - fl(q)) differs from the exact p - q by at most
// u |fl(p) - fl(q)| + u (|p| + |q|) + 2 * 2^-150 (rounding, and underflow of each product)
// <= 4.01 u M + 2^-149 with M = fl(mx my) >= |fl(p)|, |fl(q)| (mx, my: the largest |x|, |y| of the
// three vertices; every product is an x times a y). err = max(2^-20 M, 2^-100) exceeds that bound
// by more than 2^-126, so e < -err proves p - q <= -2^-126 (its rounding to float in edge8 stays
// negative) and e > err proves it positive. Overflow of M gives err = inf (nothing decided); a
// difference e that overflows while M is finite has the sign of p - q (monotone rounding) and a
// magnitude far above 2^-126; M = NaN (inf * 0) leaves err = 2^-100 with every e 0 or NaN, so
// nothing is decided; NaN lanes may be rejected, and never hit in the full test either. (Rounding is monotone, so a
// strict sign of e already implies that sign of p - q; the bound guarantees the magnitude, that
// edge8 cannot round p - q to 0. Measured: 78-80 % of the packet leaf's calls end here.)
RC_TARGET_AVX2 RC_ALWAYS_INLINE unsigned sign_conflicts8(__m256 ax, __m256 ay, __m256 bx, __m256 by, __m256 cx,
                                                         __m256 cy) {
    const __m256 f0 = _mm256_sub_ps(_mm256_mul_ps(bx, cy), _mm256_mul_ps(by, cx));
    const __m256 f1 = _mm256_sub_ps(_mm256_mul_ps(cx, ay), _mm256_mul_ps(cy, ax));
    const __m256 f2 = _mm256_sub_ps(_mm256_mul_ps(ax, by), _mm256_mul_ps(ay, bx));
    const __m256 m = _mm256_mul_ps(max_abs3(ax, bx, cx), max_abs3(ay, by, cy));
    const __m256 err = _mm256_max_ps(_mm256_mul_ps(m, _mm256_set1_ps(0x1p-20f)), _mm256_set1_ps(0x1p-100f));
    const __m256 nerr = _mm256_xor_ps(err, _mm256_set1_ps(-0.0f));
    const __m256 neg = _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(f0, nerr, _CMP_LT_OQ), _mm256_cmp_ps(f1, nerr, _CMP_LT_OQ)),
                                    _mm256_cmp_ps(f2, nerr, _CMP_LT_OQ));
    const __m256 pos = _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(f0, err, _CMP_GT_OQ), _mm256_cmp_ps(f1, err, _CMP_GT_OQ)),
                                    _mm256_cmp_ps(f2, err, _CMP_GT_OQ));
    return unsigned(_mm256_movemask_ps(_mm256_and_ps(neg, pos)));
}

// Lanes in `ok` are tested; returns the lanes that hit (h is set for them).
RC_TARGET_AVX2 RC_ALWAYS_INLINE unsigned watertight8(const Watertight8Tri &v, const Watertight8Ray &r, unsigned ok,
                                                    Watertight8Hit &h) {
    const __m256 zero = _mm256_setzero_ps();
    // Translate, permute, shear.
    const __m256 az = _mm256_sub_ps(v.z[0], r.oz), bz = _mm256_sub_ps(v.z[1], r.oz), cz = _mm256_sub_ps(v.z[2], r.oz);
    const __m256 ax = _mm256_add_ps(_mm256_sub_ps(v.x[0], r.ox), _mm256_mul_ps(r.Sx, az));
    const __m256 ay = _mm256_add_ps(_mm256_sub_ps(v.y[0], r.oy), _mm256_mul_ps(r.Sy, az));
    const __m256 bx = _mm256_add_ps(_mm256_sub_ps(v.x[1], r.ox), _mm256_mul_ps(r.Sx, bz));
    const __m256 by = _mm256_add_ps(_mm256_sub_ps(v.y[1], r.oy), _mm256_mul_ps(r.Sy, bz));
    const __m256 cx = _mm256_add_ps(_mm256_sub_ps(v.x[2], r.ox), _mm256_mul_ps(r.Sx, cz));
    const __m256 cy = _mm256_add_ps(_mm256_sub_ps(v.y[2], r.oy), _mm256_mul_ps(r.Sy, cz));
    // Most lanes miss with a sign conflict decided by float products alone.
    ok &= ~sign_conflicts8(ax, ay, bx, by, cx, cy);
    if (!ok) return 0;
    const __m256 e0 = edge8(bx, cy, by, cx), e1 = edge8(cx, ay, cy, ax), e2 = edge8(ax, by, ay, bx);
    const __m256 neg = _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(e0, zero, _CMP_LT_OQ), _mm256_cmp_ps(e1, zero, _CMP_LT_OQ)),
                                    _mm256_cmp_ps(e2, zero, _CMP_LT_OQ));
    const __m256 pos = _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(e0, zero, _CMP_GT_OQ), _mm256_cmp_ps(e1, zero, _CMP_GT_OQ)),
                                    _mm256_cmp_ps(e2, zero, _CMP_GT_OQ));
    const __m256 det = _mm256_add_ps(_mm256_add_ps(e0, e1), e2);
    ok &= unsigned(_mm256_movemask_ps(_mm256_andnot_ps(_mm256_and_ps(neg, pos), _mm256_cmp_ps(det, zero, _CMP_NEQ_UQ))));
    if (!ok) return 0;
    const __m256 z0 = _mm256_mul_ps(az, r.Sz), z1 = _mm256_mul_ps(bz, r.Sz), z2 = _mm256_mul_ps(cz, r.Sz);
    const __m256 ts = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(e0, z0), _mm256_mul_ps(e1, z1)), _mm256_mul_ps(e2, z2));
    const __m256 inv = _mm256_div_ps(_mm256_set1_ps(1.0f), det);
    const __m256 t = _mm256_mul_ps(ts, inv);
    ok &= unsigned(_mm256_movemask_ps(_mm256_and_ps(_mm256_cmp_ps(t, r.tmin, _CMP_GT_OQ), _mm256_cmp_ps(t, r.limit, _CMP_LT_OQ))));
    if (!ok) return 0;
    const __m256 max_zt = max_abs3(z0, z1, z2);
    const __m256 delta_z = _mm256_mul_ps(_mm256_set1_ps(gamma<float>(3)), max_zt);
    const unsigned fast = unsigned(_mm256_movemask_ps(_mm256_cmp_ps(_mm256_min_ps(_mm256_min_ps(z0, z1), z2), delta_z, _CMP_GT_OQ)));
    if ((ok & fast) != ok) {
        // Lanes next to the origin: the delta_t bound (max of |.| over three values: any order).
        const __m256 max_xt = max_abs3(ax, bx, cx), max_yt = max_abs3(ay, by, cy);
        const __m256 delta_x = _mm256_mul_ps(_mm256_set1_ps(gamma<float>(5)), _mm256_add_ps(max_xt, max_zt));
        const __m256 delta_y = _mm256_mul_ps(_mm256_set1_ps(gamma<float>(5)), _mm256_add_ps(max_yt, max_zt));
        const __m256 delta_e = _mm256_mul_ps(
            _mm256_set1_ps(2.0f),
            _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(gamma<float>(2)), max_xt), max_yt),
                                        _mm256_mul_ps(delta_y, max_xt)),
                          _mm256_mul_ps(delta_x, max_yt)));
        const __m256 max_e = max_abs3(e0, e1, e2);
        const __m256 delta_t = _mm256_mul_ps(
            _mm256_mul_ps(_mm256_set1_ps(3.0f),
                          _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(gamma<float>(3)), max_e), max_zt),
                                                      _mm256_mul_ps(delta_e, max_zt)),
                                        _mm256_mul_ps(delta_z, max_e))),
            abs8(inv));
        ok &= fast | unsigned(_mm256_movemask_ps(_mm256_cmp_ps(t, delta_t, _CMP_NLE_UQ)));
        if (!ok) return 0;
    }
    h.t = t;
    h.b0 = _mm256_mul_ps(e0, inv);
    h.b1 = _mm256_mul_ps(e1, inv);
    h.b2 = _mm256_mul_ps(e2, inv);
    return ok;
}

}  // namespace rc
#endif
