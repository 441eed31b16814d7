"""Whitted shading (raycast_core/reference/shade.py through ReferenceTracer.shade) against analytic
answers: a diffuse plane under a point light, shadows and the shadow-ray end rule (hard case 9), a
mirror sphere reflecting a known background, a glass slab's lateral shift, depth limits, counts."""
import math

import numpy as np
import pytest

import raycast_core as rc
from raycast_core.plan import EffectPlan
from raycast_core.reference.shade import KIND_CAMERA, WhittedShader, _Wave
from raycast_core.scene import VIS_ALL, VIS_CAMERA, VIS_REFLECTION, VIS_SHADOW

PRECISIONS = ("float32", "float64")


def plan(n_lights, shadows=True, reflection=True, refraction=True, max_depth=8):
    return EffectPlan(shadows=shadows, shadow_lights=np.ones(n_lights, bool), reflection=reflection,
                      refraction=refraction, max_depth=max_depth)


def tracer(builder, precision="float64", **kw):
    return rc.make_tracer(builder.build(), rc.RenderSettings(backend="reference",
                                                             precision=precision, **kw))


def down_rays(xs, y=0.0, z=5.0):
    xs = np.asarray(xs, float)
    o = np.stack([xs, np.full_like(xs, y), np.full_like(xs, z)], 1)
    d = np.tile([0, 0, -1.0], (len(xs), 1))
    return o, d, np.zeros(len(xs)), np.full(len(xs), np.inf)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_diffuse_plane_under_point_light(precision):
    rho, I, h = 0.7, 50.0, 2.0
    b = rc.SceneBuilder()
    b.add_material(rc.Material("white", color=(rho, rho / 2, 0.0)))
    b.add_object("floor")
    b.add_plane((0, 0, 0), (0, 0, 1))
    b.add_light(rc.Light("point", position=(0, 0, h), radiance=(I, I, I)))
    tr = tracer(b, precision)
    xs = np.linspace(-3, 3, 25)
    res = tr.shade(*down_rays(xs), plan(1))
    d2 = xs ** 2 + h * h
    E = I * (h / np.sqrt(d2)) / d2                 # E = I cosθ / d²
    expected = np.outer(E / math.pi, [rho, rho / 2, 0.0])
    # float32 radiance output: 1e-6 relative; float32 geometry perturbs d by ~1e-7 relative.
    np.testing.assert_allclose(res.radiance, expected, rtol=2e-6, atol=1e-12)
    assert res.hit.all() and res.counts == {"camera": 25, "shadow": 25, "reflection": 0,
                                            "refraction": 0}
    np.testing.assert_allclose(res.t, 5.0, rtol=1e-7)
    np.testing.assert_allclose(res.normal, np.tile([0, 0, 1.0], (25, 1)))
    assert res.radiance.dtype == np.float32 and res.t.dtype == np.float64


def test_back_face_lit_from_below_is_face_forwarded():
    b = rc.SceneBuilder()
    b.add_material(rc.Material("w", color=(1, 1, 1)))
    b.add_object("o")
    b.add_plane((0, 0, 0), (0, 0, 1))
    b.add_light(rc.Light("point", position=(0, 0, -1), radiance=(1, 1, 1)))
    tr = tracer(b)
    o, d, lo, hi = down_rays([0.0], z=-3.0)
    res = tr.shade(o, -d, lo, hi, plan(1))          # looking up at the back face
    assert res.radiance[0, 0] == pytest.approx(1 / math.pi, rel=1e-6)
    np.testing.assert_allclose(res.normal[0], [0, 0, -1])


@pytest.mark.parametrize("precision", PRECISIONS)
def test_sphere_shadow_and_plan_switch(precision):
    b = rc.SceneBuilder()
    b.add_material(rc.Material("w", color=(1, 1, 1)))
    b.add_object("floor")
    b.add_object("ball")
    b.add_plane((0, 0, 0), (0, 0, 1), object_id=0)
    b.add_sphere((0, 0, 2), 0.5, object_id=1)
    b.add_light(rc.Light("point", position=(0, 0, 4), radiance=(10, 10, 10)))
    tr = tracer(b, precision)
    xs = np.array([0.3, 0.6, 2.0, 3.0])             # shadow radius on the floor: 0.5·4/√(4−.25)/... ≈ 1.03
    o, d, lo, hi = down_rays(xs, y=0.0, z=1.0)       # start below the ball
    lit = 10 * (4 / np.sqrt(xs ** 2 + 16)) / (xs ** 2 + 16) / math.pi
    res = tr.shade(o, d, lo, hi, plan(1))
    np.testing.assert_allclose(res.radiance[:, 0], [0, 0, lit[2], lit[3]], rtol=2e-6)
    res = tr.shade(o, d, lo, hi, plan(1, shadows=False))
    np.testing.assert_allclose(res.radiance[:, 0], lit, rtol=2e-6)
    assert res.counts["shadow"] == 0


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("frac, blocked", ((0.9995, True), (0.99995, False)))
def test_case9_shadow_ray_end_rule(precision, frac, blocked):
    # Occluders in the last 0.01 % of the segment are ignored (tmax = dist·(1 − 1e-4)).
    b = rc.SceneBuilder()
    b.add_material(rc.Material("w", color=(1, 1, 1)))
    b.add_object("floor")
    b.add_object("blocker")
    b.add_plane((0, 0, 0), (0, 0, 1), object_id=0)
    z = 10.0 * frac
    b.add_mesh([[-1, -1, z], [1, -1, z], [0, 1, z]], [[0, 1, 2]], object_id=1)
    b.add_light(rc.Light("point", position=(0, 0, 10.0), radiance=(100, 100, 100)))
    tr = tracer(b, precision)
    o = np.array([[0.0, 0.0, 0.5]])
    res = tr.shade(o, np.array([[0, 0, -1.0]]), np.zeros(1), np.full(1, np.inf), plan(1))
    assert (res.radiance[0, 0] == 0) == blocked
    if not blocked:
        assert res.radiance[0, 0] == pytest.approx(1 / math.pi, rel=1e-5)


def test_visibility_flags_shadow_and_camera():
    b = rc.SceneBuilder()
    b.add_material(rc.Material("w", color=(1, 1, 1)))
    b.add_object("floor")
    b.add_object("ghost", visibility=VIS_ALL & ~VIS_SHADOW & ~VIS_CAMERA)
    b.add_plane((0, 0, 0), (0, 0, 1), object_id=0)
    b.add_sphere((0, 0, 2), 0.5, object_id=1)      # casts no shadow, invisible to the camera
    b.add_light(rc.Light("point", position=(0, 0, 4), radiance=(16, 16, 16)))
    tr = tracer(b)
    res = tr.shade(*down_rays([0.0]), plan(1))
    assert res.object_id[0] == 0
    assert res.radiance[0, 0] == pytest.approx(1 / math.pi, rel=1e-6)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_mirror_sphere_reflects_known_background(precision):
    Le, W, tint = 3.0, 0.25, (0.9, 0.5, 0.2)
    b = rc.SceneBuilder()
    b.add_material(rc.Material("mirror", kind="conductor", color=tint))
    b.add_material(rc.Material("sky", color=(0, 0, 0), emission=(Le, Le, Le)))
    b.add_object("ball")
    b.add_object("ceiling", visibility=VIS_REFLECTION)
    b.add_sphere((0, 0, 0), 1.0, material=0, object_id=0)
    b.add_plane((0, 0, 10), (0, 0, -1), material=1, object_id=1)
    b.set_world((W, W, W))
    tr = tracer(b, precision)
    rng = np.random.default_rng(0)
    xy = rng.uniform(-1, 1, (400, 2))
    r2 = (xy ** 2).sum(1)
    nz2 = 1 - r2
    keep = (r2 < 0.98) & (np.abs(nz2 - 0.5) > 1e-3)   # off the silhouette and the r_z = 0 circle
    xy = xy[keep]
    nz2 = nz2[keep]
    o = np.column_stack([xy, np.full(len(xy), 5.0)])
    d = np.tile([0, 0, -1.0], (len(xy), 1))
    res = tr.shade(o, d, np.zeros(len(xy)), np.full(len(xy), np.inf), plan(0))
    # Reflection of (0,0,−1) about n has r_z = 2 n_z² − 1: up (ceiling, Le) if n_z² > ½, else world.
    sees_ceiling = nz2 > 0.5
    expected = np.where(sees_ceiling[:, None], Le, W) * np.asarray(tint)
    np.testing.assert_allclose(res.radiance, expected, rtol=1e-6)
    assert res.counts["reflection"] == len(xy)      # one bounce each: nothing else to reflect
    np.testing.assert_allclose(res.t, 5 - np.sqrt(nz2), rtol=1e-6)


def slab_scene(ior, thickness, tint, emitter_edge=None, Le=1.0):
    b = rc.SceneBuilder()
    b.add_material(rc.Material("glass", kind="glass", color=tint, ior=ior))
    b.add_material(rc.Material("lamp", color=(0, 0, 0), emission=(Le, Le, Le)))
    b.add_object("slab")
    b.add_object("lamp")
    b.add_plane((0, 0, 0), (0, 0, 1), material=0, object_id=0)            # top face, out = +z
    b.add_plane((0, 0, -thickness), (0, 0, -1), material=0, object_id=0)  # bottom face, out = −z
    if emitter_edge is not None:     # half-plane x > edge at z = −5 (two big triangles)
        e, z, L = emitter_edge, -5.0, 1e3
        b.add_mesh([[e, -L, z], [L, -L, z], [L, L, z], [e, L, z]], [[0, 1, 2], [0, 2, 3]],
                   material=1, object_id=1)
    return b


@pytest.mark.parametrize("precision", PRECISIONS)
def test_glass_slab_lateral_shift_of_the_exit_ray(precision):
    ior, T, theta = 1.5, 0.8, math.radians(40)
    tr = tracer(slab_scene(ior, T, (1, 1, 1)), precision)
    d = np.array([[math.sin(theta), 0, -math.cos(theta)]])
    o = -2.0 * d                                   # hits the top face at the origin
    sh = tr.shader
    dt = tr.dtype
    wave = (np.zeros(1, np.int64), np.ones((1, 3)), np.zeros(1, np.int64), KIND_CAMERA,
            o.astype(dt), d.astype(dt), np.zeros(1, dt), np.full(1, np.inf, dt))
    radiance = np.zeros((1, 3))
    counts = {"shadow": 0}
    p = plan(0, max_depth=4)
    pix, w, depth, kind, oo, dd, lo, hi = wave
    nxt = _Wave()
    sh._round(pix, w, depth, kind, oo, dd, lo, hi, p, radiance, counts, nxt)
    pix, w, depth, kinds, oo, dd = nxt.arrays()
    inside = kinds == 2
    nxt2 = _Wave()
    sh._round(pix[inside], w[inside], depth[inside], 2, oo[inside], dd[inside],
              np.zeros(1, dt), np.full(1, np.inf, dt), p, radiance, counts, nxt2)
    pix, w, depth, kinds, oo, dd = nxt2.arrays()
    out = kinds == 2
    theta_t = math.asin(math.sin(theta) / ior)
    # Exit point x = T tanθt at z = −T, direction parallel to the incoming ray; the perpendicular
    # lateral shift is T sin(θ − θt)/cosθt.
    tol = 1e-5 if precision == "float32" else 1e-12    # a few ulps of the O(1) coordinates
    np.testing.assert_allclose(oo[out][0], [T * math.tan(theta_t), 0, -T], atol=tol)
    np.testing.assert_allclose(dd[out][0], d[0], atol=tol)
    shift_perp = np.linalg.norm(np.cross(oo[out][0].astype(float), d[0]))   # line through 0
    assert shift_perp == pytest.approx(T * math.sin(theta - theta_t) / math.cos(theta_t), abs=tol)
    # Transmitted weight: tint² (1 − F(θ))(1 − F(θt)) with equal F by reciprocity.
    ci, ct = math.cos(theta), math.cos(theta_t)
    rs = (ci - ior * ct) / (ci + ior * ct)
    rp = (ct - ior * ci) / (ct + ior * ci)
    F = (rs * rs + rp * rp) / 2
    # float32 rays perturb cosθ by ~1e-7 and F with it; float64 agrees to rounding.
    np.testing.assert_allclose(w[out][0], (1 - F) ** 2, rtol=1e-6 if precision == "float32" else 1e-12)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_glass_slab_radiance_edge_moves_by_the_shift(precision):
    ior, T, theta, Le = 1.5, 1.0, math.radians(35), 2.0
    theta_t = math.asin(math.sin(theta) / ior)
    edge = 0.0
    tr = tracer(slab_scene(ior, T, (0.9, 0.9, 0.9), emitter_edge=edge, Le=Le), precision)
    d = np.array([math.sin(theta), 0, -math.cos(theta)])
    x0 = np.linspace(-8, -2, 301)                  # entry points on the top face
    o = np.column_stack([x0, np.zeros_like(x0), np.zeros_like(x0)]) - 3.0 * d
    # Exit ray reaches the emitter plane z = −5 at x = x0 + T tanθt + (5 − T) tanθ.
    x_hit = x0 + T * math.tan(theta_t) + (5 - T) * math.tan(theta)
    keep = np.abs(x_hit - edge) > 1e-3
    res = tr.shade(o[keep], np.tile(d, (keep.sum(), 1)), np.zeros(keep.sum()),
                   np.full(keep.sum(), np.inf), plan(0, max_depth=2))
    ci, ct = math.cos(theta), math.cos(theta_t)
    rs = (ci - ior * ct) / (ci + ior * ct)
    rp = (ct - ior * ci) / (ct + ior * ci)
    F = (rs * rs + rp * rp) / 2
    # max_depth 2: only the twice-refracted path reaches the lamp (internal reflections end on
    # glass with no emission); the float32 radiance output limits agreement to ~1e-6.
    expected = np.where(x_hit[keep] > edge, Le * 0.81 * (1 - F) ** 2, 0.0)
    np.testing.assert_allclose(res.radiance[:, 0], expected, rtol=1e-5, atol=1e-7)
    assert 0 < (x_hit[keep] > edge).sum() < keep.sum()


def test_tir_inside_glass_sends_all_energy_to_reflection():
    ior = 1.5
    b = rc.SceneBuilder()
    b.add_material(rc.Material("glass", kind="glass", color=(1, 1, 1), ior=ior))
    b.add_object("o")
    b.add_plane((0, 0, 0), (0, 0, 1))
    tr = tracer(b)
    crit = math.asin(1 / ior)
    for ang, tir in ((crit + 1e-6, True), (crit - 1e-6, False)):
        d = np.array([[math.sin(ang), 0, math.cos(ang)]])      # from inside (below), going up
        res = tr.shade(np.array([[0, 0, -1.0]]), d, np.zeros(1), np.full(1, np.inf), plan(0, max_depth=1))
        assert np.all(np.isfinite(res.radiance))
        assert res.counts["reflection"] == 1 and res.counts["refraction"] == (0 if tir else 1)


def test_depth_limit_and_counts_between_parallel_mirrors():
    b = rc.SceneBuilder()
    b.add_material(rc.Material("m", kind="mirror", color=(0.5, 0.5, 0.5), emission=(1, 1, 1)))
    b.add_object("o")
    b.add_plane((0, 0, 0), (0, 0, 1))
    b.add_plane((0, 0, 2), (0, 0, -1))
    tr = tracer(b)
    o, d, lo, hi = down_rays([0.0], z=1.0)
    for depth in (0, 1, 3, 6):
        res = tr.shade(o, d, lo, hi, plan(0, max_depth=depth))
        assert res.counts["reflection"] == depth
        # Emission 1 at every bounce, weight halves: Σ_{k=0..depth} 0.5^k.
        assert res.radiance[0, 0] == pytest.approx(2 - 0.5 ** depth, rel=1e-6)
    res = tr.shade(o, d, lo, hi, plan(0, reflection=False))
    assert res.counts["reflection"] == 0 and res.radiance[0, 0] == pytest.approx(1.0)


def test_non_finite_camera_rays_miss_without_poisoning_others():
    b = rc.SceneBuilder()
    b.add_material(rc.Material("w", color=(1, 1, 1)))
    b.add_object("o")
    b.add_plane((0, 0, 0), (0, 0, 1))
    b.add_light(rc.Light("sun", direction=(0, 0, -1), radiance=(math.pi, math.pi, math.pi)))
    b.set_world((0.1, 0.2, 0.3))
    tr = tracer(b)
    o, d, lo, hi = down_rays([0, 1, 2, 3, 4.0])
    o[1, 0] = np.nan
    d[2, 2] = np.inf
    lo[3] = np.nan
    res = tr.shade(o, d, lo, hi, plan(1))
    np.testing.assert_allclose(res.radiance[[1, 2, 3]], [[0.1, 0.2, 0.3]] * 3, rtol=1e-7)
    np.testing.assert_allclose(res.radiance[[0, 4]], 1.0, rtol=1e-6)   # E = π, ρ/π·E = 1
    assert res.hit.tolist() == [True, False, False, False, True]
    assert np.isinf(res.t[1:4]).all() and (res.object_id[1:4] == -1).all()


def test_bad_plan_raises():
    b = rc.SceneBuilder()
    b.add_light(rc.Light("point"))
    tr = tracer(b)
    with pytest.raises(ValueError, match="shadow_lights"):
        tr.shade(*down_rays([0.0]), plan(3))
    with pytest.raises(ValueError, match="EffectPlan"):
        tr.shade(*down_rays([0.0]), object())
