"""The C++ core against the NumPy reference (the oracle) on seeded random scenes.

intersect: same hit/miss and prim ids, except rays within a stated distance of a silhouette
(triangle edge or sphere outline) or at a near tie between two primitives; t, positions and
normals within tolerances stated per precision. shade: per-pixel radiance on a small scene
with every light and material kind.
"""
import numpy as np
import pytest

from raycast_core import Light, Material, RenderSettings, SceneBuilder
from raycast_core.backend_cpp import CppTracer
from raycast_core.plan import EffectPlan
from raycast_core.scene import VIS_ALL, VIS_CAMERA, VIS_REFLECTION, VIS_SHADOW

ref_mod = pytest.importorskip("raycast_core.reference.tracer")
ReferenceTracer = ref_mod.ReferenceTracer

# A mismatch is excused when the ray passes within this distance (scene units, scene size ~20)
# of the silhouette of either candidate primitive: float32 rounding of the inputs alone moves a
# ray by ~1e-6 * 20; the two backends' different but valid rounding orders stay far below 1e-4.
SILHOUETTE = {"float32": 1e-4, "float64": 1e-9}
# Relative t tolerance: both backends evaluate the same formulas in the same precision; they
# differ by a few roundings (different summation order), i.e. <= ~100 ulps.
T_RTOL = {"float32": 1e-5, "float64": 1e-12}


def uv_sphere(center, radius, nu=24, nv=12):
    th = np.linspace(0, np.pi, nv + 1)
    ph = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    pts = [np.array([0, 0, 1.0])]
    for t in th[1:-1]:
        for p in ph:
            pts.append([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])
    pts.append([0, 0, -1.0])
    v = np.array(pts) * radius + center
    f = []
    for j in range(nu):
        f.append((0, 1 + j, 1 + (j + 1) % nu))
    for i in range(nv - 2):
        for j in range(nu):
            a, b = 1 + i * nu + j, 1 + i * nu + (j + 1) % nu
            c, d = a + nu, b + nu
            f += [(a, c, d), (a, d, b)]
    last = len(pts) - 1
    base = 1 + (nv - 2) * nu
    for j in range(nu):
        f.append((base + j, last, base + (j + 1) % nu))
    return v, np.array(f)


def random_scene(seed):
    rng = np.random.default_rng(seed)
    b = SceneBuilder()
    b.add_material(Material("a"))
    b.add_material(Material("b", color=(0.2, 0.5, 0.9)))
    objs = [b.add_object("all"), b.add_object("cam_only", visibility=VIS_CAMERA),
            b.add_object("shadow_only", visibility=VIS_SHADOW)]
    for k in range(3):
        v, f = uv_sphere(rng.uniform(-6, 6, 3), rng.uniform(1, 3))
        b.add_mesh(v, f, material=k % 2, object_id=objs[k % 3])
    g = np.linspace(-8, 8, 9)
    x, y = np.meshgrid(g, g)
    gv = np.c_[x.ravel(), y.ravel(), rng.normal(0, 0.3, x.size) - 9]
    gf = [(i * 9 + j, i * 9 + j + 1, (i + 1) * 9 + j + 1) for i in range(8) for j in range(8)]
    gf += [(i * 9 + j, (i + 1) * 9 + j + 1, (i + 1) * 9 + j) for i in range(8) for j in range(8)]
    b.add_mesh(gv, gf, object_id=objs[0])
    for i in range(60):
        c = rng.uniform(-8, 8, 3)
        b.add_mesh(c + rng.normal(0, 0.8, (3, 3)), [(0, 1, 2)], material=i % 2, object_id=objs[i % 3])
    for i in range(25):
        b.add_sphere(rng.uniform(-8, 8, 3), rng.uniform(0.2, 1.5), material=i % 2, object_id=objs[i % 3])
    b.add_plane((0, 0, -12), (0.1, 0.05, 1), object_id=objs[0])
    b.add_plane((0, 14, 0), (0, -1, 0.02), object_id=objs[1])
    return b.build(), rng


def silhouette_distance(sc, prim, o, d):
    """float64 distance from the ray's line to the silhouette of `prim` (inf for planes)."""
    T, S = sc.num_triangles, sc.num_spheres
    if prim < 0 or prim >= T + S:
        return np.inf
    if prim < T:
        p = sc.positions[sc.triangles[prim]]
        n = np.cross(p[1] - p[0], p[2] - p[0])
        n /= np.linalg.norm(n)
        denom = d @ n
        if abs(denom) < 1e-12:
            return 0.0
        x = o + ((p[0] - o) @ n) / denom * d          # line/plane point
        dist = []
        for a, b in ((p[0], p[1]), (p[1], p[2]), (p[2], p[0])):
            e = b - a
            s = np.clip((x - a) @ e / (e @ e), 0, 1)
            dist.append(np.linalg.norm(x - (a + s * e)))
        # distance in the plane, converted to distance from the ray (grazing rays are closer)
        return min(dist) * abs(denom)
    c, r = sc.sphere_center[prim - T], sc.sphere_radius[prim - T]
    f = o - c
    line = np.linalg.norm(f - (f @ d) * d)
    return abs(line - r)


def rays(rng, n, spread=12.0):
    o = rng.uniform(-spread, spread, (n, 3))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o, d


@pytest.mark.parametrize("prec", ["float32", "float64"])
@pytest.mark.parametrize("tri", ["watertight", "moller_trumbore"])
@pytest.mark.parametrize("mask", [VIS_ALL, VIS_CAMERA])
def test_intersect_matches_reference(prec, tri, mask):
    sc, rng = random_scene(7)
    st = RenderSettings(precision=prec, triangle_test=tri)
    n = 3000
    o, d = rays(rng, n)
    o, d = o.astype(prec), d.astype(prec)
    tmin = np.where(rng.random(n) < 0.2, rng.uniform(0, 3, n), 0.0)
    tmax = np.where(rng.random(n) < 0.2, rng.uniform(3, 30, n), np.inf)
    hc = CppTracer(sc, st).intersect(o, d, tmin, tmax, mask)
    hr = ReferenceTracer(sc, st.with_(backend="reference")).intersect(o, d, tmin, tmax, mask)
    for a, b in zip(hc, hr):
        assert a.dtype == b.dtype and a.shape == b.shape
    o64, d64 = o.astype(np.float64), d.astype(np.float64)
    diff = np.nonzero(hc.prim_id != hr.prim_id)[0]
    for i in diff:
        margin = min(silhouette_distance(sc, hc.prim_id[i], o64[i], d64[i]),
                     silhouette_distance(sc, hr.prim_id[i], o64[i], d64[i]))
        near_tie = np.isfinite(hc.t[i]) and np.isfinite(hr.t[i]) and \
            abs(float(hc.t[i]) - float(hr.t[i])) <= 1e-4 * float(hr.t[i])
        assert margin < SILHOUETTE[prec] or near_tie, (i, hc.prim_id[i], hr.prim_id[i], hc.t[i], hr.t[i])
    assert len(diff) <= n // 200                      # excused cases stay rare
    same = (hc.prim_id == hr.prim_id) & (hc.prim_id >= 0)
    assert same.sum() > n // 3
    # t is formed from coordinate differences of magnitude |o| + t and divided by the cosine
    # with the surface, so the absolute tolerance scales with both.
    cos = np.abs(np.sum(hr.geom_normal[same].astype(np.float64) * d64[same], axis=1))
    tol = T_RTOL[prec] * (np.abs(hr.t[same]) + np.max(np.abs(o64[same]), axis=1)) / np.maximum(cos, 1e-2)
    np.testing.assert_array_less(np.abs(hc.t[same].astype(np.float64) - hr.t[same]), tol)
    for name in ("object_id", "material"):
        np.testing.assert_array_equal(getattr(hc, name)[same], getattr(hr, name)[same])
    # positions: t error times |d| plus the reconstruction's own bound; normals are unit vectors
    # computed by the same formulas: a few ulps.
    scale = np.max(np.abs(hr.position[same]), axis=1, keepdims=True) + np.abs(hr.t[same])[:, None]
    dp = np.abs(hc.position[same].astype(np.float64) - hr.position[same])
    assert np.all(dp <= 4 * T_RTOL[prec] * scale / np.maximum(cos, 1e-2)[:, None])
    for name in ("geom_normal", "shading_normal"):
        np.testing.assert_allclose(getattr(hc, name)[same], getattr(hr, name)[same], atol=4 * T_RTOL[prec])
    np.testing.assert_allclose(hc.bary[same], hr.bary[same], atol=T_RTOL[prec] * 100)
    np.testing.assert_array_equal(hc.t[hc.prim_id < 0], np.inf)
    occ_c = CppTracer(sc, st).occluded(o, d, tmin, tmax, mask)
    occ_r = ReferenceTracer(sc, st.with_(backend="reference")).occluded(o, d, tmin, tmax, mask)
    assert np.sum(occ_c != occ_r) <= len(diff)        # only where the closest hits disagreed


def shade_scene(rect_samples=2):
    b = SceneBuilder()
    b.set_world((0.05, 0.07, 0.1))
    b.add_material(Material("diffuse", color=(0.8, 0.7, 0.6)))
    b.add_material(Material("shiny", color=(0.3, 0.5, 0.8), phong=(0.4, 0.4, 0.4), phong_exponent=30))
    b.add_material(Material("mirror", kind="conductor", color=(0.9, 0.85, 0.8)))
    b.add_material(Material("glass", kind="dielectric", color=(1.0, 0.95, 0.9), ior=1.5))
    b.add_material(Material("lamp", color=(0, 0, 0), emission=(2, 2, 1.5)))
    o = b.add_object("o")
    hidden = b.add_object("no_reflection", visibility=VIS_CAMERA | VIS_SHADOW)
    v, f = uv_sphere(np.array([-2.5, 0, 1]), 1.0, 16, 8)
    b.add_mesh(v, f, material=1, object_id=o)
    b.add_sphere((0, 0, 1), 1.0, material=3, object_id=o)
    b.add_sphere((2.5, 0.5, 1), 1.0, material=2, object_id=o)
    b.add_sphere((0, 3, 0.5), 0.5, material=4, object_id=o)
    b.add_sphere((1.5, -2.5, 0.5), 0.5, material=0, object_id=hidden)
    b.add_plane((0, 0, 0), (0, 0, 1), material=0, object_id=o)
    b.add_plane((0, 6, 0), (0, -1, 0), material=2, object_id=o)
    b.add_light(Light("point", position=(3, -3, 6), radiance=(80, 80, 80)))
    b.add_light(Light("spot", position=(-3, -4, 5), direction=(0.4, 0.5, -0.75), radiance=(150, 120, 100),
                      spot_cos_half=np.cos(0.5), spot_blend=0.3))
    b.add_light(Light("sun", direction=(-0.3, 0.2, -1), radiance=(1.0, 1.0, 0.9)))
    b.add_light(Light("area_rect", position=(0, 0, 5), direction=(0, 0, -1), radiance=(5, 5, 5),
                      u=(0.5, 0, 0), v=(0, 0.5, 0), samples=rect_samples))
    b.add_light(Light("area_disk", position=(-1, 2, 4), direction=(0, -0.3, -1), radiance=(4, 3, 3),
                      u=(0.4, 0, 0), v=(0, 0.4, 0.12), samples=3, cast_shadow=False))
    return b.build()


def camera_rays(w, h):
    eye = np.array([0.0, -9.0, 3.0])
    target = np.array([0.0, 0.0, 0.8])
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0, 0, 1.0]); right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    x, y = np.meshgrid((np.arange(w) + 0.5) / w * 2 - 1, 1 - (np.arange(h) + 0.5) / h * 2)
    d = fwd + 0.5 * x.reshape(-1, 1) * right + 0.5 * h / w * y.reshape(-1, 1) * up
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.tile(eye, (w * h, 1)), d


# rect_samples 4 and 9: the rect light's 16 / 81 shadow rays per shading point go through
# occluded_batch in packets (shade.cpp direct; 81 leaves a remainder traced ray by ray).
@pytest.mark.parametrize("prec,rect_samples", [("float32", 2), ("float64", 2), ("float32", 4), ("float32", 9)])
def test_shade_matches_reference(prec, rect_samples):
    sc = shade_scene(rect_samples)
    st = RenderSettings(precision=prec)
    o, d = camera_rays(48, 36)
    n = len(o)
    plan = EffectPlan(shadows=True, shadow_lights=np.array([True, True, True, True, False]),
                      reflection=True, refraction=True, max_depth=6)
    t0, t1 = np.zeros(n), np.full(n, np.inf)
    rc = CppTracer(sc, st).shade(o, d, t0, t1, plan)
    rr = ReferenceTracer(sc, st.with_(backend="reference")).shade(o, d, t0, t1, plan)
    assert rc.radiance.dtype == np.float32 and rc.t.dtype == np.float64 and rc.normal.dtype == np.float32
    np.testing.assert_array_equal(rc.hit, rr.hit)
    np.testing.assert_array_equal(rc.object_id, rr.object_id)
    np.testing.assert_array_equal(rc.material, rr.material)
    np.testing.assert_allclose(rc.t[rc.hit], rr.t[rr.hit], rtol=T_RTOL[prec])
    np.testing.assert_allclose(rc.normal, rr.normal, atol=1e-5)
    # Radiance: the reference does light sampling in float64, the C++ core in the tracer
    # precision: 1e-4 relative covers float32 shading arithmetic over <= 6 bounces. A pixel whose
    # secondary rays graze a silhouette may take another path: at most 1 % of pixels may differ more.
    close = np.all(np.abs(rc.radiance - rr.radiance) <= 1e-4 * np.abs(rr.radiance) + 1e-6, axis=1)
    assert close.mean() >= 0.99, close.mean()
    if prec == "float64":      # same formulas in the same precision: no path may differ at all
        assert close.all() and rc.counts == rr.counts
    assert np.abs(rc.radiance - rr.radiance).mean() < 1e-3 * np.abs(rr.radiance).mean()
    assert rc.counts["camera"] == rr.counts["camera"] == n
    for k in ("shadow", "reflection", "refraction"):
        assert rc.counts[k] > 0
        assert abs(rc.counts[k] - rr.counts[k]) <= 0.01 * rr.counts[k], (k, rc.counts, rr.counts)
