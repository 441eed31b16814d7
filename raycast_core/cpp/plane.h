// plane.h - ray/plane intersection with the implicit form n.x + D = 0 (seed course: H(p) =
// Ax + By + Cz + D, D = -n.q for a point q on the plane, n unit).
//
// t = -(n.o + D) / (n.d); n.d == 0 (ray parallel to the plane) -> miss; accept tmin < t < tmax
// (hits behind the origin fail t > tmin). Both faces are hit; facing is the shader's business.
// Hit point (docs/core-api.md): p = o + t d reprojected, p' = p - ((p - q).n) n; error bound
// gamma(6) (|q| + |p'|) per component; geometric normal = the stored n.
// Planes are unbounded, so they live outside the BVH and are tested one by one after it.
#pragma once

#include "ray.h"

namespace rc {

template <typename Real>
inline bool intersect_plane(const Vec3<Real> &o, const Vec3<Real> &d, const Vec3<Real> &n, Real D,
                            Real tmin, Real tmax, Real &t) {
    const Real nd = dot(n, d);
    if (nd == 0) return false;
    const Real tt = -(dot(n, o) + D) / nd;
    if (!(tt > tmin && tt < tmax)) return false;
    t = tt;
    return true;
}

template <typename Real>
inline void plane_hit_point(const Vec3<Real> &o, const Vec3<Real> &d, Real t, const Vec3<Real> &q,
                            const Vec3<Real> &n, Vec3<Real> &p, Vec3<Real> &p_err) {
    const Vec3<Real> p_ray = o + t * d;
    p = p_ray - dot(p_ray - q, n) * n;
    p_err = gamma<Real>(6) * (vabs(q) + vabs(p));
}

}  // namespace rc
