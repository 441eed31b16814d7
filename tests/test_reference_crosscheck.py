"""The NumPy reference against the C++ core, per ray and per pixel, on a random scene with every
primitive, material and light kind (the contract of docs/core-api.md, both backends)."""
import math

import numpy as np
import pytest

import raycast_core as rc
from raycast_core.plan import EffectPlan

pytest.importorskip("raycast_core.backend_cpp")


def random_scene(seed):
    rng = np.random.default_rng(seed)
    b = rc.SceneBuilder()
    b.add_material(rc.Material("d", color=(0.7, 0.6, 0.5), phong=(0.2, 0.2, 0.2), phong_exponent=30))
    b.add_material(rc.Material("m", kind="mirror", color=(0.9, 0.8, 0.7)))
    b.add_material(rc.Material("g", kind="glass", color=(1, 1, 0.9), ior=1.5))
    b.add_material(rc.Material("e", color=(0.1, 0.1, 0.1), emission=(2, 2, 2)))
    for k in range(4):
        b.add_object(f"o{k}")
    V = rng.uniform(-2, 2, (60, 3))
    F = rng.integers(0, 60, (80, 3))
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    b.add_mesh(V, F, material=rng.integers(0, 4, len(F)), object_id=0)
    for i in range(5):
        b.add_sphere(rng.uniform(-2, 2, 3), rng.uniform(0.2, 0.8), material=int(rng.integers(0, 4)),
                     object_id=1 + i % 3)
    b.add_plane((0, 0, -2.5), (0, 0, 1), material=0, object_id=3)
    b.add_light(rc.Light("point", position=(0, 0, 5), radiance=(20, 20, 20)))
    b.add_light(rc.Light("spot", position=(3, 0, 4), direction=(-0.5, 0, -1), radiance=(30, 30, 30),
                         spot_cos_half=math.cos(0.5), spot_blend=0.3))
    b.add_light(rc.Light("sun", direction=(0.3, 0.2, -1), radiance=(1, 1, 1)))
    b.add_light(rc.Light("area_rect", position=(-2, 2, 4), direction=(0, 0, -1), radiance=(5, 5, 5),
                         samples=2))
    b.add_light(rc.Light("area_disk", position=(2, 2, 4), direction=(0, -0.3, -1),
                         radiance=(5, 5, 5), samples=3))
    b.set_world((0.05, 0.1, 0.2))
    return b.build()


CONFIGS = [("float32", "watertight", "robust", "error_bounds"),
           ("float64", "watertight", "robust", "error_bounds"),
           ("float32", "moller_trumbore", "algebraic", "fixed"),
           ("float64", "moller_trumbore", "geometric", "mitsuba")]


@pytest.mark.parametrize("precision, tri, sph, off", CONFIGS)
def test_reference_and_cpp_agree(precision, tri, sph, off):
    scene = random_scene(0)
    M = np.array([[1, 0, 0, 0], [0, 0, -1, -9], [0, 1, 0, 0.5], [0, 0, 0, 1.0]])
    cam = rc.PerspectiveCamera(world_from_camera=M, width=40, height=30)
    r = cam.generate_rays(*cam.pixel_centers())
    s = rc.RenderSettings(backend="reference", precision=precision, triangle_test=tri,
                          sphere_test=sph, offset=off)
    ref, cpp = rc.make_tracer(scene, s), rc.make_tracer(scene, s.with_(backend="cpp"))
    ha = ref.intersect(r.origins, r.directions, r.tmin, r.tmax)
    hb = cpp.intersect(r.origins, r.directions, r.tmin, r.tmax)
    np.testing.assert_array_equal(ha.prim_id, hb.prim_id)
    hit = ha.prim_id >= 0
    assert hit.mean() > 0.3
    # Same formulas, same dtype: t agrees to the bit here (measured); positions and error bounds
    # to a few ulps (operation order in normalise / sums differs).
    np.testing.assert_allclose(ha.t[hit], hb.t[hit], rtol=4 * np.finfo(precision).eps)
    np.testing.assert_allclose(ha.position[hit], hb.position[hit], atol=8 * np.finfo(precision).eps * 4)
    np.testing.assert_allclose(ha.geom_normal[hit], hb.geom_normal[hit], atol=8 * np.finfo(precision).eps)
    plan = EffectPlan(True, np.ones(len(scene.lights), bool), True, True, 5)
    sa = ref.shade(r.origins, r.directions, r.tmin, r.tmax, plan)
    sb = cpp.shade(r.origins, r.directions, r.tmin, r.tmax, plan)
    rel = np.abs(sa.radiance - sb.radiance).max(1) / np.maximum(np.abs(sa.radiance).max(1), 1e-3)
    # A pixel whose secondary/shadow ray passes within rounding of an edge may differ entirely;
    # measured 0 of 1728 pixels (0.06 % for float64 Möller–Trumbore + error_bounds).
    assert np.mean(rel > 1e-3) < 0.01
    assert np.median(rel) < 1e-6
    for k in ("camera", "reflection", "refraction"):
        assert sa.counts[k] == sb.counts[k], k
    assert abs(sa.counts["shadow"] - sb.counts["shadow"]) <= 0.005 * sa.counts["shadow"]
