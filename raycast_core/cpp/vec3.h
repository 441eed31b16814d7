// vec3.h - a 3-vector templated on the tracer precision, and the floating-point tools the
// robust tests need: machine epsilon, gamma(n), next_float_up/down.
//
// Real is float or double (RenderSettings.precision). All geometry in one tracer uses one Real.
// Rounding model (pbrt-v4 "Managing Rounding Error", src/pbrt/util/float.h):
//   eps = 2^-24 (float) or 2^-53 (double), half an ulp of 1 (round to nearest),
//   gamma(n) = n*eps / (1 - n*eps) bounds the relative error of n chained roundings.
// The build uses -fno-fast-math -ffp-contract=off, so every operation here rounds exactly once.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>

namespace rc {

template <typename Real>
struct FloatBits;  // the unsigned integer type with the same width as Real

template <>
struct FloatBits<float> {
    using Int = int32_t;
    using UInt = uint32_t;
};
template <>
struct FloatBits<double> {
    using Int = int64_t;
    using UInt = uint64_t;
};

// Half an ulp of 1: the unit roundoff of round-to-nearest (NOT numeric_limits::epsilon, which is 2*eps).
template <typename Real>
constexpr Real machine_eps() {
    return std::numeric_limits<Real>::epsilon() * Real(0.5);
}

// gamma(n) = n eps / (1 - n eps); exact in Real for the small n used here.
template <typename Real>
constexpr Real gamma(int n) {
    return (Real(n) * machine_eps<Real>()) / (Real(1) - Real(n) * machine_eps<Real>());
}

template <typename Real>
inline typename FloatBits<Real>::UInt float_to_bits(Real f) {
    typename FloatBits<Real>::UInt u;
    std::memcpy(&u, &f, sizeof(Real));
    return u;
}

template <typename Real>
inline Real bits_to_float(typename FloatBits<Real>::UInt u) {
    Real f;
    std::memcpy(&f, &u, sizeof(Real));
    return f;
}

// Smallest representable value > v (pbrt-v4 NextFloatUp). +inf and NaN map to themselves;
// -0 is treated as +0 so that next_float_up(-0) is the smallest positive denormal.
template <typename Real>
inline Real next_float_up(Real v) {
    if (std::isinf(v) && v > 0) return v;
    if (std::isnan(v)) return v;
    if (v == Real(-0.0)) v = Real(0.0);
    auto ui = float_to_bits(v);
    if (v >= 0) ++ui; else --ui;
    return bits_to_float<Real>(ui);
}

// Largest representable value < v (pbrt-v4 NextFloatDown).
template <typename Real>
inline Real next_float_down(Real v) {
    if (std::isinf(v) && v < 0) return v;
    if (std::isnan(v)) return v;
    if (v == Real(0.0)) v = Real(-0.0);
    auto ui = float_to_bits(v);
    if (v > 0) --ui; else ++ui;
    return bits_to_float<Real>(ui);
}

template <typename Real>
struct Vec3 {
    Real x = 0, y = 0, z = 0;

    Vec3() = default;
    constexpr Vec3(Real x_, Real y_, Real z_) : x(x_), y(y_), z(z_) {}
    template <typename R2>
    explicit Vec3(const Vec3<R2> &o) : x(Real(o.x)), y(Real(o.y)), z(Real(o.z)) {}

    Real operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
    Real &operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }

    Vec3 operator+(const Vec3 &o) const { return {x + o.x, y + o.y, z + o.z}; }
    Vec3 operator-(const Vec3 &o) const { return {x - o.x, y - o.y, z - o.z}; }
    Vec3 operator-() const { return {-x, -y, -z}; }
    Vec3 operator*(Real s) const { return {x * s, y * s, z * s}; }
    Vec3 operator*(const Vec3 &o) const { return {x * o.x, y * o.y, z * o.z}; }
    Vec3 operator/(Real s) const { return {x / s, y / s, z / s}; }
    Vec3 &operator+=(const Vec3 &o) { x += o.x; y += o.y; z += o.z; return *this; }
};

template <typename Real>
inline Vec3<Real> operator*(Real s, const Vec3<Real> &v) { return v * s; }

template <typename Real>
inline Real dot(const Vec3<Real> &a, const Vec3<Real> &b) { return a.x * b.x + a.y * b.y + a.z * b.z; }

template <typename Real>
inline Vec3<Real> cross(const Vec3<Real> &a, const Vec3<Real> &b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

template <typename Real>
inline Vec3<Real> vabs(const Vec3<Real> &a) { return {std::abs(a.x), std::abs(a.y), std::abs(a.z)}; }

template <typename Real>
inline Real length(const Vec3<Real> &a) { return std::sqrt(dot(a, a)); }

// a / |a|; the zero vector stays zero (callers that need a fallback test length first).
template <typename Real>
inline Vec3<Real> normalize(const Vec3<Real> &a) {
    Real l = length(a);
    return l > 0 ? a / l : a;
}

template <typename Real>
inline Real max_component(const Vec3<Real> &a) { return std::max(a.x, std::max(a.y, a.z)); }

template <typename Real>
inline int max_component_index(const Vec3<Real> &a) {
    return (a.x > a.y) ? (a.x > a.z ? 0 : 2) : (a.y > a.z ? 1 : 2);
}

template <typename Real>
inline bool all_finite(const Vec3<Real> &a) {
    return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z);
}

// Loads three consecutive values of any type as a Vec3<Real>.
template <typename Real, typename T>
inline Vec3<Real> load3(const T *p) { return {Real(p[0]), Real(p[1]), Real(p[2])}; }

}  // namespace rc
