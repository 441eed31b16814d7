// hit_record.h - what the tracer's queries return: HitRecord (the closest hit: t, global
// primitive id, barycentrics, and where in the BVH it was found) and SurfaceHit (the surface
// record the shader and the Hits arrays need: position with its error bound, normals, object,
// material). A default HitRecord is a miss (t = +inf, prim = -1).
#pragma once

#include <cstdint>
#include <limits>

#include "vec3.h"

namespace rc {

template <typename Real>
struct HitRecord {
    Real t = std::numeric_limits<Real>::infinity();
    int32_t prim = -1;
    Real b0 = 0, b1 = 0, b2 = 0;
    uint32_t slot = UINT32_MAX;  // BVH slot of a triangle or sphere hit (tracer-internal)
    uint32_t blas = 0;           // the bottom-level BVH of that slot (tracer-internal)
};

// What the shader and the Hits arrays need about a hit.
template <typename Real>
struct SurfaceHit {
    Vec3<Real> p, p_err, ng, ns;
    int32_t object = -1, material = -1;
    // False when the record overflowed the precision (possible only for rays with enormous or
    // non-unit directions, e.g. o = 1e30, |d| = 1e30): such a hit is reported as a miss.
    bool finite() const { return all_finite(p) && all_finite(p_err) && all_finite(ng) && all_finite(ns); }
};

}  // namespace rc
