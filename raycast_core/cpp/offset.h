// offset.h - where a secondary ray starts: offset_ray_origin(p, p_err, n, w, strategy, fixed_eps).
//
// p is a hit point with per-component rounding-error bound p_err, n the face-forwarded unit
// geometric normal, w the new direction. s = +1 if w.n > 0 else -1: the origin moves to the side
// of the surface the new ray leaves towards. Strategies (docs/core-api.md), all in the tracer
// precision Real:
//   error_bounds (default; pbrt-v4 OffsetRayOrigin): delta = |n|.p_err, o = p + s delta n, then each
//     component with a nonzero offset moves one more ulp away from p (next_float_up for a positive
//     offset, next_float_down for a negative one), so rounding the sum cannot land back inside
//     the error box.
//   ulp (Ray Tracing Gems ch. 6, Waechter & Binder): of = int(int_scale * s n) added to the integer
//     bit pattern of p (sign-aware), int_scale = 256; components with |p_i| < origin = 1/32 use
//     p_i + float_scale * s n_i instead, float_scale = 1/65536. float64: the same on the int64
//     bit pattern with int_scale * 2^29 (the extra mantissa bits) so the relative offset matches.
//   fixed: o = p + s fixed_eps n.
//   mitsuba (Mitsuba 3 Interaction::spawn_ray): o = p + s (1 + max_i |p_i|) RayEpsilon n,
//     RayEpsilon = 1500 eps (8.94e-5 for float32).
#pragma once

#include "vec3.h"

namespace rc {

enum class OffsetStrategy : int { error_bounds = 0, ulp = 1, fixed = 2, mitsuba = 3 };

template <typename Real>
inline Real ulp_offset_component(Real p, Real sn) {
    using Int = typename FloatBits<Real>::Int;
    using UInt = typename FloatBits<Real>::UInt;
    constexpr Real origin = Real(1.0 / 32.0);
    constexpr Real float_scale = Real(1.0 / 65536.0);
    constexpr Real int_scale = std::is_same<Real, float>::value ? Real(256.0) : Real(256.0 * 536870912.0);
    if (std::abs(p) < origin) return p + float_scale * sn;
    const Int of = Int(int_scale * sn);  // truncation toward zero, as the chapter's int() cast
    const UInt bits = float_to_bits(p);
    // Moving away from zero in value = adding to the magnitude bits: subtract for negative p.
    const UInt moved = std::signbit(p) ? UInt(bits - UInt(of)) : UInt(bits + UInt(of));
    return bits_to_float<Real>(moved);
}

template <typename Real>
inline Vec3<Real> offset_ray_origin(const Vec3<Real> &p, const Vec3<Real> &p_err, const Vec3<Real> &n,
                                    const Vec3<Real> &w, OffsetStrategy strategy, Real fixed_eps) {
    const Real s = dot(w, n) > 0 ? Real(1) : Real(-1);
    switch (strategy) {
        case OffsetStrategy::ulp: {
            const Vec3<Real> sn = s * n;
            return {ulp_offset_component(p.x, sn.x), ulp_offset_component(p.y, sn.y),
                    ulp_offset_component(p.z, sn.z)};
        }
        case OffsetStrategy::fixed:
            return p + (s * fixed_eps) * n;
        case OffsetStrategy::mitsuba: {
            constexpr Real ray_eps = Real(1500) * machine_eps<Real>();
            const Real scale = (Real(1) + max_component(vabs(p))) * ray_eps;
            return p + (s * scale) * n;
        }
        default: {
            const Real d = dot(vabs(n), p_err);
            const Vec3<Real> off = (s * d) * n;
            Vec3<Real> o = p + off;
            for (int i = 0; i < 3; ++i) {
                if (off[i] > 0) o[i] = next_float_up(o[i]);
                else if (off[i] < 0) o[i] = next_float_down(o[i]);
            }
            return o;
        }
    }
}

}  // namespace rc
