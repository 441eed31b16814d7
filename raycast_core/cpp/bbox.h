// bbox.h - axis-aligned boxes: the float32 BVH node box and its conservative slab test, and the
// double box the builder works with.
//
// Node boxes are always float32 (compact 32-byte nodes, bvh.h), also for float64 tracers: the
// builder rounds each box outwards (lo down, hi up) so the float box contains the exact one.
//
// Slab test (pbrt-v4 Bounds3::IntersectP, Williams et al. 2005):
//   t_near_i = (near_i - o_i) / d_i, t_far_i = (far_i - o_i) / d_i, with near/far chosen by the sign
//   of d_i; t_far_i *= 1 + 2 gamma(3) so that rounding never culls a box the ray really crosses
//   (otherwise watertight triangles could be lost at box faces).
//   Interval update keeps the old bound when the new one is NaN: (o_i - face) = 0 with d_i = 0 gives
//   0 * inf = NaN, i.e. an axis-aligned ray whose origin lies on a face of the box. That axis then
//   does not restrict the interval, so such a ray still enters the box (hard case 8).
#pragma once

#include "ray.h"

namespace rc {

struct BBoxF {
    float lo[3], hi[3];
};

struct BBoxD {
    double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                    std::numeric_limits<double>::infinity()};
    double hi[3] = {-std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                    -std::numeric_limits<double>::infinity()};

    void grow(const double p[3]) {
        for (int i = 0; i < 3; ++i) {
            lo[i] = std::min(lo[i], p[i]);
            hi[i] = std::max(hi[i], p[i]);
        }
    }
    void grow(const BBoxD &b) {
        for (int i = 0; i < 3; ++i) {
            lo[i] = std::min(lo[i], b.lo[i]);
            hi[i] = std::max(hi[i], b.hi[i]);
        }
    }
    bool empty() const { return !(lo[0] <= hi[0]); }
    // Half the surface area (the SAH only uses ratios); 0 for an empty box.
    double half_area() const {
        if (empty()) return 0.0;
        double dx = hi[0] - lo[0], dy = hi[1] - lo[1], dz = hi[2] - lo[2];
        return dx * dy + dy * dz + dz * dx;
    }
    // Outward-rounded float box: contains this box exactly.
    BBoxF to_float() const {
        BBoxF f;
        for (int i = 0; i < 3; ++i) {
            float l = float(lo[i]), h = float(hi[i]);
            if (double(l) > lo[i]) l = std::nextafter(l, -std::numeric_limits<float>::infinity());
            if (double(h) < hi[i]) h = std::nextafter(h, std::numeric_limits<float>::infinity());
            f.lo[i] = l;
            f.hi[i] = h;
        }
        return f;
    }
};

// Conservative slab test of ray r against box b over [r.tmin, t_max]; on success t_entry is the
// (clamped) entry distance, used to order the children front to back.
template <typename Real>
inline bool slab_test(const BBoxF &b, const RayPre<Real> &r, Real t_max, Real &t_entry) {
    constexpr Real widen = Real(1) + Real(2) * gamma<Real>(3);
    Real t0 = r.tmin, t1 = t_max;
    for (int i = 0; i < 3; ++i) {
        const Real near = Real(r.neg[i] ? b.hi[i] : b.lo[i]);
        const Real far = Real(r.neg[i] ? b.lo[i] : b.hi[i]);
        const Real tn = (near - r.o[i]) * r.inv_d[i];
        const Real tf = (far - r.o[i]) * r.inv_d[i] * widen;
        // "x > t0 ? x : t0" keeps t0 when x is NaN (comparisons with NaN are false).
        t0 = tn > t0 ? tn : t0;
        t1 = tf < t1 ? tf : t1;
    }
    t_entry = t0;
    return t0 <= t1;
}

}  // namespace rc
