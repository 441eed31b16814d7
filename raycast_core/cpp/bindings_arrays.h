// bindings_arrays.h - NumPy array checks and conversions for bindings.cpp (included only there,
// after `namespace nb = nanobind` and `using namespace rc`; internal linkage).
//
// check_array: dtype, ndim, each dimension (-1 = any) and C-contiguity, else ValueError naming the
// array; scene_array: the same for one entry of the scene dict; require_*: finite values,
// coordinate limits of the tracer precision, index ranges, row counts; to_numpy / alloc: owned
// output buffers handed to NumPy without a copy; check_rays / ray_at: the (N,3) (N,3) (N,) (N,)
// ray arrays and one Ray from them; check_mask: a visibility bit mask in [0, 255];
// check_camera / check_tile / check_samples / check_sample_count / check_filter: the camera frame
// dict, a pixel rectangle, a sample count per pixel and in all, and a filter of the film
// functions (camera_rays.h, sampler.h, film.h).
#pragma once

namespace {

using AnyArray = nb::ndarray<nb::ro, nb::device::cpu>;

[[noreturn]] void fail(const std::string &msg) { throw nb::value_error(msg.c_str()); }

template <typename T>
const char *dtype_name() {
    if constexpr (std::is_same_v<T, float>) return "float32";
    else if constexpr (std::is_same_v<T, double>) return "float64";
    else if constexpr (std::is_same_v<T, int32_t>) return "int32";
    else if constexpr (std::is_same_v<T, uint8_t>) return "uint8";
    else if constexpr (std::is_same_v<T, bool>) return "bool";
    else return "?";
}

// A writable CPU array (the frame passes render_tile_into writes; nanobind refuses read-only ones).
using OutArray = nb::ndarray<nb::device::cpu>;

template <typename A>
std::string shape_str(const A &a) {
    std::string s = "(";
    for (size_t i = 0; i < a.ndim(); ++i) s += std::to_string(a.shape(i)) + (a.ndim() == 1 || i + 1 < a.ndim() ? "," : "");
    return s + ")";
}

// Checks dtype T, ndim == dims.size(), each dims[i] (-1 = any) and C-contiguity; returns the data.
template <typename T, typename A = AnyArray>
const T *check_array(const A &a, const std::string &name, std::initializer_list<int64_t> dims) {
    if (a.dtype() != nb::dtype<T>())
        fail(name + ": expected dtype " + dtype_name<T>() + ", got another dtype (shape " + shape_str(a) + ")");
    if (a.ndim() != dims.size())
        fail(name + ": expected " + std::to_string(dims.size()) + " dimensions, got shape " + shape_str(a));
    size_t i = 0;
    for (int64_t d : dims) {
        if (d >= 0 && int64_t(a.shape(i)) != d)
            fail(name + ": dimension " + std::to_string(i) + " must be " + std::to_string(d) + ", got shape " +
                 shape_str(a));
        ++i;
    }
    int64_t expected = 1;
    for (size_t k = a.ndim(); k-- > 0;) {
        if (a.shape(k) > 1 && a.stride(k) != expected) fail(name + ": array must be C-contiguous");
        expected *= int64_t(a.shape(k));
    }
    return static_cast<const T *>(a.data());
}

AnyArray get(const nb::dict &arrays, const char *key) {
    if (!arrays.contains(key)) fail(std::string("scene array '") + key + "' is missing");
    try {
        return nb::cast<AnyArray>(arrays[key]);
    } catch (const std::exception &) {
        fail(std::string("scene array '") + key + "' is not a CPU array");
    }
}

template <typename T>
const T *scene_array(const nb::dict &arrays, const char *key, std::initializer_list<int64_t> dims, size_t &n0) {
    AnyArray a = get(arrays, key);
    const T *p = check_array<T>(a, std::string("scene array '") + key + "'", dims);
    n0 = a.ndim() ? a.shape(0) : 1;
    return p;
}

// Every one of the n values finite; `what` names the array in the error.
template <typename T>
void require_finite_values(const T *p, size_t n, const std::string &what) {
    for (size_t i = 0; i < n; ++i)
        if (!std::isfinite(double(p[i])))
            fail(what + " contains NaN or Inf (element " + std::to_string(i) + ")");
}

template <typename T>
void require_finite(const T *p, size_t n, const char *key) {
    require_finite_values(p, n, std::string("scene array '") + key + "'");
}

// Scene coordinates must stay far from overflow in the tracer precision: the intersection tests
// multiply two coordinates and sum squares, so |x| <= sqrt(max) * 2^-14 (float32 ~1.1e15, float64
// ~8e149). Larger values (or values that become Inf when rounded to float32) are rejected here;
// before this check such scenes crashed the BVH build.
template <typename Real>
double coord_limit() { return std::sqrt(double(std::numeric_limits<Real>::max())) * 0x1p-14; }

void require_limit(const double *p, size_t n, const char *key, double limit, const char *prec) {
    for (size_t i = 0; i < n; ++i)
        if (!(std::abs(p[i]) <= limit))
            fail(std::string("scene array '") + key + "': element " + std::to_string(i) + " = " + std::to_string(p[i]) +
                 " exceeds " + std::to_string(limit) + " (the largest magnitude usable in " + prec + ")");
}

// Scene coordinates: finite, then within the tracer precision's limit (coord_limit).
void require_coords(const double *p, size_t n, const char *key, double limit, const char *prec) {
    require_finite(p, n, key);
    require_limit(p, n, key, limit, prec);
}

void require_range(const int32_t *p, size_t n, int64_t lo, int64_t hi, const char *key) {
    for (size_t i = 0; i < n; ++i)
        if (p[i] < lo || p[i] >= hi)
            fail(std::string("scene array '") + key + "': value " + std::to_string(p[i]) + " at " + std::to_string(i) +
                 " is out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + ")");
}

void require_count(size_t got, size_t want, const char *key, const char *what) {
    if (got != want)
        fail(std::string("scene array '") + key + "' has " + std::to_string(got) + " rows, expected " +
             std::to_string(want) + " (one per " + what + ")");
}

// Owned output buffer turned into a NumPy array without a copy.
template <typename T>
nb::ndarray<nb::numpy, T> to_numpy(std::unique_ptr<T[]> &data, std::initializer_list<size_t> shape) {
    nb::capsule owner(data.get(), [](void *p) noexcept { delete[] static_cast<T *>(p); });
    T *p = data.release();  // the capsule owns it now
    return nb::ndarray<nb::numpy, T>(p, shape, owner);
}

// An output buffer of n values (at least one), owned until to_numpy hands it to NumPy: an
// exception in between (a failed allocation, an error re-thrown from a worker) frees it.
template <typename T>
std::unique_ptr<T[]> alloc(size_t n, T fill) {
    std::unique_ptr<T[]> p(new T[n ? n : 1]);
    std::fill(p.get(), p.get() + (n ? n : 1), fill);
    return p;
}

template <typename Real>
struct RayArrays {
    const Real *o, *d, *tmin, *tmax;
    size_t n;
};

template <typename Real>
RayArrays<Real> check_rays(const AnyArray &o, const AnyArray &d, const AnyArray &tmin, const AnyArray &tmax) {
    RayArrays<Real> r;
    r.o = check_array<Real>(o, "origins", {-1, 3});
    r.n = o.shape(0);
    r.d = check_array<Real>(d, "directions", {int64_t(r.n), 3});
    r.tmin = check_array<Real>(tmin, "tmin", {int64_t(r.n)});
    r.tmax = check_array<Real>(tmax, "tmax", {int64_t(r.n)});
    for (size_t i = 0; i < r.n; ++i)
        if (r.tmin[i] < 0) fail("tmin must be >= 0 (ray " + std::to_string(i) + " has " + std::to_string(r.tmin[i]) + ")");
    return r;
}

template <typename Real>
RC_ALWAYS_INLINE Ray<Real> ray_at(const RayArrays<Real> &r, size_t i) {
    Ray<Real> ray;
    ray.o = load3<Real>(r.o + 3 * i);
    ray.d = load3<Real>(r.d + 3 * i);
    ray.tmin = r.tmin[i];
    ray.tmax = r.tmax[i];
    return ray;
}

unsigned check_mask(int mask) {
    if (mask < 0 || mask > 255) fail("mask must be a visibility bit mask in [0, 255], got " + std::to_string(mask));
    return unsigned(mask);
}

// A non-empty pixel rectangle [x0, x1) x [y0, y1) inside a width x height image.
PixelRect check_tile(int64_t x0, int64_t y0, int64_t x1, int64_t y1, int64_t width, int64_t height) {
    if (!(0 <= x0 && x0 < x1 && x1 <= width && 0 <= y0 && y0 < y1 && y1 <= height))
        fail("tile [" + std::to_string(x0) + ", " + std::to_string(x1) + ") x [" + std::to_string(y0) + ", " +
             std::to_string(y1) + ") must be a non-empty rectangle inside the " + std::to_string(width) + "x" +
             std::to_string(height) + " image");
    return {x0, y0, x1, y1};
}

int check_samples(int n) {
    if (n < 1 || n > 65536) fail("samples must be in [1, 65536], got " + std::to_string(n));
    return n;
}

// n samples for each pixel of r: at most 2^32 in all (so the sample count and the arrays sized
// from it cannot wrap); returns the count.
size_t check_sample_count(const PixelRect &r, int n, const std::string &what) {
    if (double(r.pixels()) * n > double(1ll << 32)) fail(what + ": more than 2^32 samples");
    return r.pixels() * size_t(n);
}

FilterSpec check_filter(int kind, double width) {
    if (kind != kFilterBox && kind != kFilterBlackmanHarris)
        fail("filter_kind must be 0 (box) or 1 (blackman_harris), got " + std::to_string(kind));
    // The box filter has no width (its footprint is the pixel, as in sampling.py); Blackman-Harris
    // widths past kMaxFilterWidth take the NumPy path (renderer.py), whose memory grows with them.
    if (kind == kFilterBox) width = 1.0;
    if (!(std::isfinite(width) && width > 0 && width <= kMaxFilterWidth))
        fail("filter_width must be finite and in (0, " + std::to_string(int(kMaxFilterWidth)) + "], got " +
             std::to_string(width));
    FilterSpec f;
    f.kind = kind;
    f.width = width;
    return f;
}

// Entry `key` of the camera dict as a T; `expected` ends the error when it is not one.
template <typename T>
T camera_entry(const nb::dict &cam, const char *key, const char *expected) {
    if (!cam.contains(key)) fail(std::string("camera '") + key + "' is missing");
    try {
        return nb::cast<T>(cam[key]);
    } catch (const std::exception &) {
        fail(std::string("camera '") + key + "' " + expected);
    }
}

double camera_scalar(const nb::dict &cam, const char *key) {
    const double v = camera_entry<double>(cam, key, "must be a number");
    if (!std::isfinite(v)) fail(std::string("camera '") + key + "' must be finite, got " + std::to_string(v));
    return v;
}

Vec3<double> camera_vector(const nb::dict &cam, const char *key) {
    const std::string what = std::string("camera '") + key + "'";
    const AnyArray a = camera_entry<AnyArray>(cam, key, "is not a CPU array");  // keeps the data alive
    const double *p = check_array<double>(a, what, {3});
    require_finite_values(p, 3, what);
    return load3<double>(p);
}

// The camera dict of backend_cpp.camera_frame: kind 0 (perspective: e, c, a, b, forward) or 1
// (orthographic: centre, right, up, direction, ex, ey), width, height, clip_start, clip_end,
// depth_origin, depth_axis.
CameraFrame check_camera(const nb::dict &cam) {
    CameraFrame f;
    const double kind = camera_scalar(cam, "kind");
    if (kind != kCameraPerspective && kind != kCameraOrthographic)
        fail("camera 'kind' must be 0 (perspective) or 1 (orthographic)");
    f.kind = int(kind);
    f.width = camera_scalar(cam, "width");
    f.height = camera_scalar(cam, "height");
    for (double v : {f.width, f.height})
        if (!(v >= 1 && v <= double(1 << 30) && v == std::floor(v)))
            fail("camera 'width' and 'height' must be integers in [1, 2^30]");
    f.clip_start = camera_scalar(cam, "clip_start");
    f.clip_end = camera_scalar(cam, "clip_end");
    if (!(0 <= f.clip_start && f.clip_start < f.clip_end)) fail("camera clip range must satisfy 0 <= start < end");
    f.depth_origin = camera_vector(cam, "depth_origin");
    f.depth_axis = camera_vector(cam, "depth_axis");
    if (f.kind == kCameraPerspective) {
        f.e = camera_vector(cam, "e");
        f.c = camera_vector(cam, "c");
        f.a = camera_vector(cam, "a");
        f.b = camera_vector(cam, "b");
        f.forward = camera_vector(cam, "forward");
        if (!image_plane_in_front(f)) fail("camera: the image plane must lie in front of the eye along 'forward'");
    } else {
        f.centre = camera_vector(cam, "centre");
        f.right = camera_vector(cam, "right");
        f.up = camera_vector(cam, "up");
        f.direction = camera_vector(cam, "direction");
        f.ex = camera_scalar(cam, "ex");
        f.ey = camera_scalar(cam, "ey");
        if (!(f.ex > 0 && f.ey > 0)) fail("camera 'ex' and 'ey' must be > 0");
        if (!(std::abs(length(f.direction) - 1) < 1e-9)) fail("camera 'direction' must be a unit vector");
    }
    return f;
}

}  // namespace
