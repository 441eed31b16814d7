// bindings_film.h - the module functions of the film path for bindings.cpp (included only there,
// after bindings_arrays.h; internal linkage): conversion and validation only, the math is in
// sampler.h, camera_rays.h and film.h.
//
//   pixel_samples(x0, y0, x1, y1, samples, seed) -> (px, py, rows, cols): sampling.pixel_samples
//   camera_rays(camera, px, py) -> (origins, directions, tmin, tmax), float64: camera.generate_rays
//   splat(px, py, values, x0, y0, x1, y1, width, height, samples, filter_kind, filter_width)
//        -> (h, w, 4) float32: renderer._splat
// They exist for the tests (each against its NumPy twin); the renderer uses TracerXX.render_tile.
#pragma once

namespace {

// sampling.pixel_samples in C++ (sampler.h): (px, py, rows, cols), (P*n,) each.
nb::tuple py_pixel_samples(int64_t x0, int64_t y0, int64_t x1, int64_t y1, int samples, uint64_t seed) {
    const PixelRect r = check_tile(x0, y0, x1, y1, std::numeric_limits<int32_t>::max(),
                                   std::numeric_limits<int32_t>::max());
    const int n = check_samples(samples);
    const size_t N = check_sample_count(r, n, "pixel_samples");
    auto px = alloc<double>(N, 0.0);
    auto py = alloc<double>(N, 0.0);
    auto rows = alloc<int64_t>(N, 0);
    auto cols = alloc<int64_t>(N, 0);
    {
        ReleaseGil release;
        std::vector<std::pair<double, int>> order;
        rect_samples(r, n, seed, 0, r.pixels(), px.get(), py.get(), order);
        for (size_t i = 0; i < N; ++i) {
            rows[i] = r.row(i / size_t(n));
            cols[i] = r.col(i / size_t(n));
        }
    }
    return nb::make_tuple(to_numpy(px, {N}), to_numpy(py, {N}), to_numpy(rows, {N}), to_numpy(cols, {N}));
}

// camera.generate_rays in C++ (camera_rays.h) for a perspective / orthographic frame: float64
// (origins (N,3), directions (N,3), tmin (N,), tmax (N,)).
nb::tuple py_camera_rays(const nb::dict &camera, const AnyArray &px, const AnyArray &py) {
    const CameraFrame cam = check_camera(camera);
    const double *x = check_array<double>(px, "px", {-1});
    const size_t N = px.shape(0);
    const double *y = check_array<double>(py, "py", {int64_t(N)});
    require_finite_values(x, N, "px");
    require_finite_values(y, N, "py");
    auto o = alloc<double>(3 * N, 0.0);
    auto d = alloc<double>(3 * N, 0.0);
    auto t0 = alloc<double>(N, 0.0);
    auto t1 = alloc<double>(N, 0.0);
    {
        ReleaseGil release;
        for (size_t i = 0; i < N; ++i) {
            const CameraRay r = camera_ray(cam, x[i], y[i]);
            for (int k = 0; k < 3; ++k) { o[3 * i + k] = r.o[k]; d[3 * i + k] = r.d[k]; }
            t0[i] = r.tmin;
            t1[i] = r.tmax;
        }
    }
    return nb::make_tuple(to_numpy(o, {N, 3}), to_numpy(d, {N, 3}), to_numpy(t0, {N}), to_numpy(t1, {N}));
}

// The splat of renderer._splat in C++ (film.h): the samples of the tile's extended rectangle in
// the order of pixel_samples, values (N, 4) float64 -> the tile's (h, w, 4) float32 RGBA.
nb::ndarray<nb::numpy, float> py_splat(const AnyArray &px, const AnyArray &py, const AnyArray &values, int64_t x0,
                                       int64_t y0, int64_t x1, int64_t y1, int64_t width, int64_t height,
                                       int samples, int filter_kind, double filter_width) {
    if (width < 1 || height < 1 || width > (1 << 30) || height > (1 << 30))
        fail("width and height must be in [1, 2^30]");
    const PixelRect tile = check_tile(x0, y0, x1, y1, width, height);
    const int n = check_samples(samples);
    const FilterSpec f = check_filter(filter_kind, filter_width);
    const PixelRect ext = extended_rect(tile, f.margin(), width, height);
    const int64_t N = int64_t(check_sample_count(ext, n, "splat (the extended tile)"));
    const double *x = check_array<double>(px, "px (the samples of the extended tile)", {N});
    const double *y = check_array<double>(py, "py", {N});
    const double *v = check_array<double>(values, "values", {N, 4});
    require_finite_values(x, size_t(N), "px");
    require_finite_values(y, size_t(N), "py");
    auto out = alloc<float>(4 * tile.pixels(), 0.f);
    {
        ReleaseGil release;
        splat_tile(f, ext, tile, n, x, y, v, out.get(), 1);
    }
    return to_numpy(out, {size_t(tile.height()), size_t(tile.width()), 4});
}

}  // namespace
