// triangle.h - ray/triangle intersection, two algorithms (RenderSettings.triangle_test), and the
// hit point reconstruction from barycentrics.
//
// Frame: world space; triangle (p0, p1, p2), counter-clockwise = front; barycentrics (b0, b1, b2)
// with p = b0 p0 + b1 p1 + b2 p2. Both tests accept only tmin < t < tmax (strict).
//
// moller_trumbore (the seed's Cramer's rule, Moeller & Trumbore 1997):
//   e1 = p1 - p0, e2 = p2 - p0, P = d x e2, det = e1.P (det == 0: parallel -> miss),
//   T = o - p0, b1 = T.P / det, Q = T x e1, b2 = d.Q / det, t = e2.Q / det; inside iff
//   b1 >= 0, b2 >= 0, b1 + b2 <= 1. Not watertight: rounding can let rays through shared edges.
//
// watertight (default; Woop, Benthin, Wald, JCGT 2013, as pbrt-v4 IntersectTriangle):
//   translate the vertices by -o, permute the axes so that |d_z| is largest (kz), shear so that
//   d becomes +z (Sx = -dx/dz, Sy = -dy/dz, Sz = 1/dz, precomputed per ray in WatertightRay),
//   then the 2D edge functions e0, e1, e2 at the origin decide inside/outside: a hit needs no
//   mixed signs, det = e0 + e1 + e2 != 0. Edge functions of a shared edge are evaluated from the
//   same transformed vertices, so neighbours agree on which side the ray passes: no leaks.
//   float32: every edge function is computed as a difference of exact double products rounded once
//   to float. That is exactly pbrt's double-precision fallback (which pbrt only takes when the
//   float result is 0), applied always: the sign is then correct whenever the exact value
//   is not tiny, and e(a,b) = -e(b,a) exactly. float64: see edge_function(double) below.
//   t = (e0 z0 + e1 z1 + e2 z2) / det. A hit is kept at once when every vertex is conservatively in
//   front of the origin (min z_i > gamma(3) max |z_i|: t is then a convex combination of positive
//   z's); otherwise (the origin is on or next to the triangle) it is rejected if t <= deltaT,
//   pbrt's conservative rounding bound on t (so a hit "at the origin" up to rounding is never
//   reported). pbrt applies deltaT to every hit; for far triangles it grows like max|z|^2/det and
//   rejected legitimate float32 hits (see intersect_triangle_watertight).
//
// Hit point (docs/core-api.md, pbrt-v4 Triangle::InteractionFromIntersection):
//   p = b0 p0 + b1 p1 + b2 p2, error gamma(7) (|b0 p0| + |b1 p1| + |b2 p2|),
//   geometric normal normalize((p1 - p0) x (p2 - p0)) (as stored, not face-forwarded).
#pragma once

#include "ray.h"

namespace rc {

enum class TriangleTest : int { watertight = 0, moller_trumbore = 1 };

template <typename Real>
struct TriHit {
    Real t, b0, b1, b2;
};

template <typename Real>
inline bool intersect_triangle_mt(const Vec3<Real> &o, const Vec3<Real> &d, const Vec3<Real> &p0,
                                  const Vec3<Real> &p1, const Vec3<Real> &p2, Real tmin, Real tmax,
                                  TriHit<Real> &h) {
    const Vec3<Real> e1 = p1 - p0, e2 = p2 - p0;
    const Vec3<Real> P = cross(d, e2);
    const Real det = dot(e1, P);
    if (det == 0) return false;
    const Real inv = Real(1) / det;
    const Vec3<Real> T = o - p0;
    const Real b1 = dot(T, P) * inv;
    if (b1 < 0 || b1 > 1) return false;
    const Vec3<Real> Q = cross(T, e1);
    const Real b2 = dot(d, Q) * inv;
    if (b2 < 0 || b1 + b2 > 1) return false;
    const Real t = dot(e2, Q) * inv;
    if (!(t > tmin && t < tmax)) return false;
    h = {t, Real(1) - b1 - b2, b1, b2};
    return true;
}

// Per-ray constants of the watertight test: the axis permutation, the origin in permuted order
// (ox, oy, oz = o[kx], o[ky], o[kz]) and the shear.
template <typename Real>
struct WatertightRay {
    int kx, ky, kz;
    Real ox, oy, oz;
    Real Sx, Sy, Sz;

    WatertightRay() = default;
    // kz = max_component_index(|d|) (the same comparisons, so the same axis on ties and NaN),
    // selected without branches and applied through indexed arrays: for incoherent rays the axis
    // is random, and the branchy form (one code path per axis) mispredicted about every other ray.
    WatertightRay(const Vec3<Real> &o, const Vec3<Real> &d) {
        const Real ov[3] = {o.x, o.y, o.z}, dv[3] = {d.x, d.y, d.z};
        const Real ax = std::abs(d.x), ay = std::abs(d.y), az = std::abs(d.z);
        const int x_over_y = ax > ay;
        const Real m = x_over_y ? ax : ay;
        kz = 2 - int(m > az) * (1 + x_over_y);  // m > az ? (x_over_y ? 0 : 1) : 2
#if defined(__GNUC__)
        // Hides kz's origin from the optimiser, which otherwise splits the rest back into one
        // branch per axis (GCC 12 did).
        asm("" : "+r"(kz));
#endif
        kx = kz + 1 - 3 * int(kz == 2);  // (kz + 1) mod 3
#if defined(__GNUC__)
        asm("" : "+r"(kx));
#endif
        ky = kx + 1 - 3 * int(kx == 2);
        ox = ov[kx];
        oy = ov[ky];
        oz = ov[kz];
        const Real dz = dv[kz];
        Sx = -dv[kx] / dz;
        Sy = -dv[ky] / dz;
        Sz = Real(1) / dz;
    }
};

// a*b - c*d for the edge functions (see the header comment for why float goes through double).
inline float edge_function(float a, float b, float c, float d) {
    return float(double(a) * double(b) - double(c) * double(d));
}
// float64: when the rounded difference is within its own error bound (|r| <= 4 eps (|ab| + |cd|),
// sign uncertain, including r == 0), it is recomputed from error-free products (fma gives the
// exact rounding error of a product), so the sign is right there too.
inline double edge_function(double a, double b, double c, double d) {
    const double ab = a * b, cd = c * d, r = ab - cd;
    if (std::abs(r) > 4.0 * machine_eps<double>() * (std::abs(ab) + std::abs(cd))) return r;
    const double eab = std::fma(a, b, -ab), ecd = std::fma(c, d, -cd);
    return (ab - cd) + (eab - ecd);
}

// v: the 9 coordinates p0, p1, p2 (x, y, z each), indexed directly by the permutation.
template <typename Real>
inline bool intersect_triangle_watertight(const WatertightRay<Real> &wr, const Real *v, Real tmin,
                                          Real tmax, TriHit<Real> &h) {
    // Translate, permute, shear.
    const Real az = v[wr.kz] - wr.oz, bz = v[3 + wr.kz] - wr.oz, cz = v[6 + wr.kz] - wr.oz;
    const Real ax = (v[wr.kx] - wr.ox) + wr.Sx * az, ay = (v[wr.ky] - wr.oy) + wr.Sy * az;
    const Real bx = (v[3 + wr.kx] - wr.ox) + wr.Sx * bz, by = (v[3 + wr.ky] - wr.oy) + wr.Sy * bz;
    const Real cx = (v[6 + wr.kx] - wr.ox) + wr.Sx * cz, cy = (v[6 + wr.ky] - wr.oy) + wr.Sy * cz;

    const Real e0 = edge_function(bx, cy, by, cx);
    const Real e1 = edge_function(cx, ay, cy, ax);
    const Real e2 = edge_function(ax, by, ay, bx);
    if ((e0 < 0 || e1 < 0 || e2 < 0) && (e0 > 0 || e1 > 0 || e2 > 0)) return false;
    const Real det = e0 + e1 + e2;
    if (det == 0) return false;

    const Real z0 = az * wr.Sz, z1 = bz * wr.Sz, z2 = cz * wr.Sz;
    const Real t_scaled = e0 * z0 + e1 * z1 + e2 * z2;
    const Real inv_det = Real(1) / det;
    const Real t = t_scaled * inv_det;
    if (!(t > tmin && t < tmax)) return false;

    // t must be conservatively greater than zero. All edge functions share a sign, so t is a convex
    // combination of z0, z1, z2 (up to the final roundings): if every vertex is conservatively in
    // front of the origin (min z > delta_z, the z's own rounding bound), t > 0 is certain and the
    // hit is kept. Only otherwise (the triangle straddles the origin's z = 0 plane: the origin is
    // on or next to the triangle, e.g. a secondary ray leaving its own surface) is pbrt-v4's
    // delta_t bound needed. That bound grows like max_zt^2 / det (the vertex errors delta_x,
    // delta_y are absolute, ~gamma(5) max_zt), so applied to a far triangle it rejected
    // legitimate hits (float32, unit triangles at 1e4: 5 %; at 1e5: 42 %; at 1e6: all).
    const Real max_zt = max_component(vabs(Vec3<Real>(z0, z1, z2)));
    const Real delta_z = gamma<Real>(3) * max_zt;
    if (std::min(std::min(z0, z1), z2) > delta_z) {
        h = {t, e0 * inv_det, e1 * inv_det, e2 * inv_det};
        return true;
    }
    const Real max_xt = max_component(vabs(Vec3<Real>(ax, bx, cx)));
    const Real max_yt = max_component(vabs(Vec3<Real>(ay, by, cy)));
    const Real delta_x = gamma<Real>(5) * (max_xt + max_zt);
    const Real delta_y = gamma<Real>(5) * (max_yt + max_zt);
    const Real delta_e = Real(2) * (gamma<Real>(2) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
    const Real max_e = max_component(vabs(Vec3<Real>(e0, e1, e2)));
    const Real delta_t = Real(3) * (gamma<Real>(3) * max_e * max_zt + delta_e * max_zt + delta_z * max_e) *
                         std::abs(inv_det);
    if (t <= delta_t) return false;

    h = {t, e0 * inv_det, e1 * inv_det, e2 * inv_det};
    return true;
}

// Hit point from barycentrics, its rounding-error bound and the stored geometric normal.
template <typename Real>
inline void triangle_hit_point(const Vec3<Real> &p0, const Vec3<Real> &p1, const Vec3<Real> &p2, Real b0,
                               Real b1, Real b2, Vec3<Real> &p, Vec3<Real> &p_err, Vec3<Real> &ng) {
    const Vec3<Real> q0 = b0 * p0, q1 = b1 * p1, q2 = b2 * p2;
    p = q0 + q1 + q2;
    p_err = gamma<Real>(7) * (vabs(q0) + vabs(q1) + vabs(q2));
    ng = normalize(cross(p1 - p0, p2 - p0));
}

}  // namespace rc
