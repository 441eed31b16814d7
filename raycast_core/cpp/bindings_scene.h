// bindings_scene.h - the scene dict of TracerXX(arrays, ...) checked into the views the core
// builds from (SceneView: tracer.h, ShadeView: shade.h): every array's dtype and shape, finite
// values and the coordinate limits of the tracer precision Real, index ranges, row counts; a
// failure raises ValueError naming the array. Included by bindings.cpp after bindings_arrays.h.
#pragma once

namespace {

template <typename Real>
void check_scene(const nb::dict &a, SceneView &s, ShadeView &v) {
    size_t n;
    s.object_visibility = scene_array<uint8_t>(a, "object_visibility", {-1}, s.O);
    const double lim = coord_limit<Real>(), fmax = double(std::numeric_limits<Real>::max());
    const char *pn = std::is_same_v<Real, float> ? "float32" : "float64";
    s.positions = scene_array<double>(a, "positions", {-1, 3}, s.V);
    require_coords(s.positions, 3 * s.V, "positions", lim, pn);
    s.triangles = scene_array<int32_t>(a, "triangles", {-1, 3}, s.T);
    require_range(s.triangles, 3 * s.T, 0, int64_t(s.V), "triangles");
    s.corner_normals = scene_array<float>(a, "corner_normals", {int64_t(s.T), 3, 3}, n);
    require_finite(s.corner_normals, 9 * s.T, "corner_normals");
    s.sphere_center = scene_array<double>(a, "sphere_center", {-1, 3}, s.S);
    require_coords(s.sphere_center, 3 * s.S, "sphere_center", lim, pn);
    s.sphere_radius = scene_array<double>(a, "sphere_radius", {int64_t(s.S)}, n);
    for (size_t i = 0; i < s.S; ++i) {
        const double r = s.sphere_radius[i];
        if (!(std::isfinite(r) && r > 0))
            fail("scene array 'sphere_radius': radius " + std::to_string(i) + " must be finite and > 0");
        // r^2 must be a normal number in Real (the tests use r*r) and c +- r must stay in range.
        const Real rr = Real(r);
        if (!(rr * rr >= std::numeric_limits<Real>::min()) || !(r <= lim))
            fail("scene array 'sphere_radius': radius " + std::to_string(i) + " = " + std::to_string(r) +
                 " is outside the range usable in " + pn);
    }
    s.plane_point = scene_array<double>(a, "plane_point", {-1, 3}, s.P);
    require_coords(s.plane_point, 3 * s.P, "plane_point", lim, pn);
    s.plane_normal = scene_array<double>(a, "plane_normal", {int64_t(s.P), 3}, n);
    require_finite(s.plane_normal, 3 * s.P, "plane_normal");
    for (size_t i = 0; i < s.P; ++i) {
        const double *q = s.plane_normal + 3 * i;
        const Real qr[3] = {Real(q[0]), Real(q[1]), Real(q[2])};
        if (!(qr[0] * qr[0] + qr[1] * qr[1] + qr[2] * qr[2] > 0))
            fail("scene array 'plane_normal': normal " + std::to_string(i) + " is zero (in " + pn + ")");
    }

    v.mat_kind = scene_array<int32_t>(a, "mat_kind", {-1}, v.M);
    if (v.M == 0) fail("scene has no materials");
    require_range(v.mat_kind, v.M, 0, 3, "mat_kind");
    v.mat_color = scene_array<double>(a, "mat_color", {int64_t(v.M), 3}, n);
    v.mat_ior = scene_array<double>(a, "mat_ior", {int64_t(v.M)}, n);
    v.mat_emission = scene_array<double>(a, "mat_emission", {int64_t(v.M), 3}, n);
    v.mat_phong = scene_array<double>(a, "mat_phong", {int64_t(v.M), 3}, n);
    v.mat_phong_exponent = scene_array<double>(a, "mat_phong_exponent", {int64_t(v.M)}, n);
    require_finite(v.mat_color, 3 * v.M, "mat_color");
    require_finite(v.mat_emission, 3 * v.M, "mat_emission");
    require_finite(v.mat_phong, 3 * v.M, "mat_phong");
    require_finite(v.mat_phong_exponent, v.M, "mat_phong_exponent");
    for (size_t i = 0; i < v.M; ++i)
        if (!(std::isfinite(v.mat_ior[i]) && v.mat_ior[i] > 0)) fail("scene array 'mat_ior': ior must be finite and > 0");

    const int64_t M = int64_t(v.M), O = int64_t(s.O);
    auto ids = [&](const char *mk, const char *ok, size_t count, const int32_t *&mat, const int32_t *&obj) {
        size_t m;
        mat = scene_array<int32_t>(a, mk, {-1}, m);
        require_count(m, count, mk, "primitive");
        require_range(mat, count, 0, M, mk);
        obj = scene_array<int32_t>(a, ok, {-1}, m);
        require_count(m, count, ok, "primitive");
        require_range(obj, count, 0, O, ok);
    };
    ids("tri_material", "tri_object", s.T, s.tri_material, s.tri_object);
    ids("sphere_material", "sphere_object", s.S, s.sphere_material, s.sphere_object);
    ids("plane_material", "plane_object", s.P, s.plane_material, s.plane_object);

    v.light_kind = scene_array<int32_t>(a, "light_kind", {-1}, v.L);
    require_range(v.light_kind, v.L, 0, 5, "light_kind");
    const int64_t L = int64_t(v.L);
    v.light_samples = scene_array<int32_t>(a, "light_samples", {L}, n);
    require_range(v.light_samples, v.L, 1, 1 << 12, "light_samples");
    v.light_position = scene_array<double>(a, "light_position", {L, 3}, n);
    v.light_direction = scene_array<double>(a, "light_direction", {L, 3}, n);
    v.light_radiance = scene_array<double>(a, "light_radiance", {L, 3}, n);
    v.light_u = scene_array<double>(a, "light_u", {L, 3}, n);
    v.light_v = scene_array<double>(a, "light_v", {L, 3}, n);
    v.light_cos_half = scene_array<double>(a, "light_cos_half", {L}, n);
    v.light_blend = scene_array<double>(a, "light_blend", {L}, n);
    for (const char *k : {"light_position", "light_direction", "light_radiance", "light_u", "light_v"})
        require_coords(scene_array<double>(a, k, {L, 3}, n), 3 * v.L, k, lim, pn);
    for (const char *k : {"mat_color", "mat_emission", "mat_phong"})
        require_limit(scene_array<double>(a, k, {M, 3}, n), 3 * v.M, k, fmax, pn);
    require_limit(v.mat_phong_exponent, v.M, "mat_phong_exponent", fmax, pn);
    require_limit(v.mat_ior, v.M, "mat_ior", fmax, pn);
    require_finite(v.light_cos_half, v.L, "light_cos_half");
    require_finite(v.light_blend, v.L, "light_blend");
    v.world_color = scene_array<double>(a, "world_color", {3}, n);
    require_finite(v.world_color, 3, "world_color");
}

}  // namespace
