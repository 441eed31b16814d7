// sphere.h - ray/sphere intersection, three algorithms (RenderSettings.sphere_test), and the hit
// point reconstruction shared by all three.
//
// Frame: world space. Ray o + t d with |d| = 1 (so the quadratic's a = 1). Sphere centre c, radius r.
// Every test returns the nearest root t with tmin < t < tmax (strict), or false.
//   algebraic (seed course): b = 2 d.(o-c), c' = |o-c|^2 - r^2, disc = b^2 - 4c', t = (-b -+ sqrt)/2.
//     Catastrophic cancellation in disc for far or small spheres (robustness.md hard case 1).
//   geometric (seed course, early rejection): L = c - o, tP = L.d, d2 = |L|^2 - tP^2;
//     origin outside (|L|^2 > r^2) and tP < 0 -> miss; d2 > r^2 -> miss; t = tP -+ sqrt(r^2 - d2).
//   robust (default; Ray Tracing Gems ch. 7, Haines, Guenther, Akenine-Moeller):
//     f = o - c, b' = -f.d, disc = r^2 - |f + b' d|^2 (Hearn-Baker: the distance of the line to c
//     is computed directly, no b^2 - c difference), c' = |f|^2 - r^2,
//     q = b' + sign(b') sqrt(disc) (sign(0) = +1), roots t0 = c'/q, t1 = q (Press et al. q-form:
//     no -b + sqrt cancellation when the origin is close to a large sphere).
// Hit point (docs/core-api.md): p = o + t d reprojected onto the surface, p' = c + r (p-c)/|p-c|;
// error bound gamma(6) (|c| + |p'-c|) per component; geometric normal (p'-c)/r.
#pragma once

#include "ray.h"

namespace rc {

enum class SphereTest : int { robust = 0, algebraic = 1, geometric = 2 };

// Picks the nearer of two roots inside (tmin, tmax). NaN roots never pass the comparisons.
template <typename Real>
inline bool nearest_root(Real ta, Real tb, Real tmin, Real tmax, Real &t) {
    Real t0 = ta < tb ? ta : tb, t1 = ta < tb ? tb : ta;
    if (std::isnan(ta)) t0 = t1 = tb;
    if (std::isnan(tb)) t0 = t1 = ta;
    if (t0 > tmin && t0 < tmax) { t = t0; return true; }
    if (t1 > tmin && t1 < tmax) { t = t1; return true; }
    return false;
}

template <typename Real>
inline bool intersect_sphere_algebraic(const Vec3<Real> &o, const Vec3<Real> &d, const Vec3<Real> &c,
                                       Real r, Real tmin, Real tmax, Real &t) {
    const Vec3<Real> f = o - c;
    const Real b = Real(2) * dot(d, f);
    const Real cc = dot(f, f) - r * r;
    const Real disc = b * b - Real(4) * cc;
    if (disc < 0) return false;
    const Real s = std::sqrt(disc);
    return nearest_root<Real>((-b - s) * Real(0.5), (-b + s) * Real(0.5), tmin, tmax, t);
}

template <typename Real>
inline bool intersect_sphere_geometric(const Vec3<Real> &o, const Vec3<Real> &d, const Vec3<Real> &c,
                                       Real r, Real tmin, Real tmax, Real &t) {
    const Vec3<Real> L = c - o;
    const Real tp = dot(L, d);
    const Real L2 = dot(L, L);
    const Real r2 = r * r;
    if (L2 > r2 && tp < 0) return false;  // outside and the sphere is behind: early rejection
    const Real d2 = L2 - tp * tp;
    if (d2 > r2) return false;
    const Real th = std::sqrt(r2 - d2);
    return nearest_root<Real>(tp - th, tp + th, tmin, tmax, t);
}

template <typename Real>
inline bool intersect_sphere_robust(const Vec3<Real> &o, const Vec3<Real> &d, const Vec3<Real> &c,
                                    Real r, Real tmin, Real tmax, Real &t) {
    const Vec3<Real> f = o - c;
    const Real bp = -dot(f, d);
    const Vec3<Real> l = f + bp * d;  // f - (f.d) d: foot of the perpendicular from c, relative to c
    const Real r2 = r * r;
    const Real disc = r2 - dot(l, l);
    if (disc < 0) return false;
    const Real cc = dot(f, f) - r2;
    const Real q = bp + (bp >= 0 ? Real(1) : Real(-1)) * std::sqrt(disc);
    // q == 0 only when b' = 0 and disc = 0 (tangent through the foot point): c'/q is then NaN/inf,
    // nearest_root ignores NaN.
    return nearest_root<Real>(cc / q, q, tmin, tmax, t);
}

template <typename Real>
inline bool intersect_sphere(SphereTest algo, const Vec3<Real> &o, const Vec3<Real> &d,
                             const Vec3<Real> &c, Real r, Real tmin, Real tmax, Real &t) {
    switch (algo) {
        case SphereTest::algebraic: return intersect_sphere_algebraic(o, d, c, r, tmin, tmax, t);
        case SphereTest::geometric: return intersect_sphere_geometric(o, d, c, r, tmin, tmax, t);
        default: return intersect_sphere_robust(o, d, c, r, tmin, tmax, t);
    }
}

// Surface point of a sphere hit: reprojected position, its error bound and the outward normal.
template <typename Real>
inline void sphere_hit_point(const Vec3<Real> &o, const Vec3<Real> &d, Real t, const Vec3<Real> &c,
                             Real r, Vec3<Real> &p, Vec3<Real> &p_err, Vec3<Real> &n) {
    const Vec3<Real> p_ray = o + t * d;
    const Vec3<Real> v = p_ray - c;
    const Real len = length(v);
    // len == 0 cannot happen for a hit (|p - c| ~ r > 0); guard anyway so no NaN escapes.
    const Vec3<Real> u = len > 0 ? v / len : Vec3<Real>(0, 0, 1);
    p = c + r * u;
    const Vec3<Real> pc = p - c;
    p_err = gamma<Real>(6) * (vabs(c) + vabs(pc));
    n = pc / r;
}

}  // namespace rc
