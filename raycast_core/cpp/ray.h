// ray.h - a ray o + t d with its valid interval (tmin, tmax), and the per-ray values the BVH
// traversal precomputes once (inverse direction, direction signs).
//
// Contract (docs/core-api.md): d is unit length (not renormalised here); a hit needs
// tmin < t < tmax, both strict; tmin >= 0. A ray with a NaN/Inf in o or d, or a NaN tmin/tmax,
// is invalid and misses without being traversed (Cycles intersection_ray_valid).
#pragma once

#include "vec3.h"

namespace rc {

template <typename Real>
struct Ray {
    Vec3<Real> o, d;
    Real tmin = 0, tmax = std::numeric_limits<Real>::infinity();

    // The interval may be empty (tmax <= tmin, or tmax = -inf for "no ray"): such rays miss too.
    bool valid() const {
        return all_finite(o) && all_finite(d) && !std::isnan(tmin) && !std::isnan(tmax) &&
               tmin < tmax;
    }
};

// Traversal-time constants of one ray. inv_d components are +-inf for zero direction components;
// the slab test (bbox.h) tolerates the resulting 0*inf = NaN.
template <typename Real>
struct RayPre {
    Vec3<Real> o, d, inv_d;
    int neg[3];  // 1 if d[i] < 0 (or -0): the slab's near plane is then the box maximum
    Real tmin;

    RayPre() = default;
    explicit RayPre(const Ray<Real> &r) : o(r.o), d(r.d), tmin(r.tmin) {
        inv_d = {Real(1) / d.x, Real(1) / d.y, Real(1) / d.z};
        neg[0] = std::signbit(inv_d.x);
        neg[1] = std::signbit(inv_d.y);
        neg[2] = std::signbit(inv_d.z);
    }
};

}  // namespace rc
