"""Two-level C++ tracers (per-object bottom-level BVHs + a top-level BVH; docs/core-api.md):
bit-identical to the single-level BVH in every returned array, and BLAS reuse across tracers.

Expected values are the single-level tracer's (whose own correctness tests/test_cpp_bvh.py
checks against a NumPy brute force) and counts that follow from how the scenes are built.
"""
import numpy as np
import pytest

from raycast_core import Light, Material, RenderSettings, SceneBuilder
from raycast_core.backend_cpp import CppTracer
from raycast_core.plan import EffectPlan
from raycast_core.scene import VIS_ALL, VIS_CAMERA, VIS_SHADOW

PRECISIONS = ("float32", "float64")


def _scene(rng, n_obj=6, shift=None, vis=None, interleave=False):
    """n_obj mesh objects (random triangle soups, some sharing edges and exact duplicates), a few
    sphere objects, a plane and lights; shift = (object, offset) moves one mesh object."""
    b = SceneBuilder()
    b.add_material(Material("d", color=(0.7, 0.6, 0.5), phong=(0.2, 0.2, 0.2)))
    b.add_material(Material("m", kind="conductor", color=(0.9, 0.9, 0.9)))
    b.add_material(Material("g", kind="dielectric", color=(1, 1, 1), ior=1.5))
    objs = [b.add_object(f"o{i}", visibility=(vis[i] if vis else VIS_ALL)) for i in range(n_obj + 2)]
    meshes = []
    for k in range(n_obj):
        c = rng.uniform(-6, 6, 3)
        nt = int(rng.integers(1, 60))
        pts = c + rng.normal(size=(nt + 2, 3)) * 1.5
        faces = [(i, i + 1, i + 2) for i in range(nt)]
        if k == 1:
            faces.append(faces[0])       # an exact duplicate: ties broken by the smaller id
        if shift is not None and shift[0] == k:
            pts = pts + shift[1]
        meshes.append((pts, faces, objs[k], k % 3))
    if interleave:                       # triangles of one object in several runs
        for pts, faces, o, m in meshes:
            half = len(faces) // 2
            b.add_mesh(pts, faces[:half] or faces, object_id=o, material=m)
        for pts, faces, o, m in meshes:
            b.add_mesh(pts, faces[len(faces) // 2:], object_id=o, material=m)
    else:
        for pts, faces, o, m in meshes:
            b.add_mesh(pts, faces, object_id=o, material=m)
    for i in range(8):
        b.add_sphere(rng.uniform(-6, 6, 3), rng.uniform(0.3, 1.2), material=i % 3, object_id=objs[n_obj + i % 2])
    b.add_plane((0, 0, -9), (0, 0, 1))
    b.add_light(Light("point", position=(0, 0, 12), radiance=(200, 200, 200)))
    b.add_light(Light("area_disk", position=(5, 5, 8), direction=(0, 0, -1), samples=2))
    return b.build()


def _rays(rng, n=4000):
    o = rng.uniform(-14, 14, (n, 3))
    tgt = rng.uniform(-6, 6, (n, 3))
    d = tgt - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o, d


def _same_intersect(a, b, o, d, mask):
    ha, hb = a.intersect(o, d, 0, np.inf, mask), b.intersect(o, d, 0, np.inf, mask)
    for x, y in zip(ha, hb):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(a.intersect_ids(o, d, 0, np.inf, mask), b.intersect_ids(o, d, 0, np.inf, mask)):
        np.testing.assert_array_equal(x, y)
    tm = np.where(ha.hit, ha.t * 0.999, 50.0)
    np.testing.assert_array_equal(a.occluded(o, d, 0, tm, mask), b.occluded(o, d, 0, tm, mask))
    np.testing.assert_array_equal(a.occluded(o, d, 0, np.inf, mask), b.occluded(o, d, 0, np.inf, mask))
    return ha


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("triangle_test", ("watertight", "moller_trumbore"))
@pytest.mark.parametrize("seed", (0, 1, 2))
def test_two_level_bit_identical(precision, triangle_test, seed):
    rng = np.random.default_rng(seed)
    vis = [VIS_ALL, VIS_CAMERA, VIS_ALL, VIS_SHADOW, VIS_ALL, VIS_ALL, VIS_CAMERA, VIS_ALL] if seed == 2 else None
    sc = _scene(rng, vis=vis, interleave=seed == 1)
    st = RenderSettings(precision=precision, triangle_test=triangle_test)
    one, two = CppTracer(sc, st), CppTracer(sc, st, two_level=True)
    assert not one.bvh_info()["two_level"] and two.bvh_info()["two_level"]
    info = two.bvh_info()
    assert info["blas_count"] > 1 and info["blas_built"] == info["blas_count"] and info["blas_reused"] == 0
    o, d = _rays(rng)
    hits = 0
    for mask in (VIS_ALL, VIS_CAMERA, VIS_SHADOW, 0):
        hits += int(_same_intersect(one, two, o, d, mask).hit.sum())
    assert hits > 1000
    plan = EffectPlan(True, np.array([True, True]), True, True, 6)
    ra, rb = one.shade(o, d, 0, np.inf, plan), two.shade(o, d, 0, np.inf, plan)
    for x, y in zip(ra[:-1], rb[:-1]):
        np.testing.assert_array_equal(x, y)
    assert ra.counts == rb.counts


@pytest.mark.parametrize("precision", PRECISIONS)
def test_reuse_after_moving_one_object(precision):
    st = RenderSettings(precision=precision)
    sc0 = _scene(np.random.default_rng(5))
    sc1 = _scene(np.random.default_rng(5), shift=(2, np.array([0.5, -0.25, 1.0])))
    first = CppTracer(sc0, st, two_level=True)
    n = first.bvh_info()["blas_count"]
    assert first.stats() == {"blas_built": n, "blas_reused": 0}
    again = CppTracer(sc1, st, reuse=first)
    assert again.stats() == {"blas_built": 1, "blas_reused": n - 1}
    fresh = CppTracer(sc1, st)
    rng = np.random.default_rng(9)
    o, d = _rays(rng)
    for mask in (VIS_ALL, VIS_SHADOW):
        _same_intersect(again, fresh, o, d, mask)
    # the same scene again: everything reused; the previous tracer can be dropped
    third = CppTracer(sc1, st, reuse=again)
    del first, again
    assert third.stats() == {"blas_built": 0, "blas_reused": n}
    _same_intersect(third, fresh, o, d, VIS_ALL)
    # a single-level or other-precision tracer shares nothing
    other = "float64" if precision == "float32" else "float32"
    assert CppTracer(sc1, st, reuse=fresh).stats()["blas_reused"] == 0
    assert CppTracer(sc1, st, reuse=CppTracer(sc1, RenderSettings(precision=other), two_level=True)).stats()["blas_reused"] == 0
    with pytest.raises(ValueError):
        CppTracer(sc1, st, reuse="tracer")


def test_reuse_takes_visibility_and_materials_from_the_new_scene():
    st = RenderSettings()
    vis = [VIS_ALL] * 8
    sc0 = _scene(np.random.default_rng(3), vis=vis)
    vis2 = list(vis)
    vis2[0] = VIS_SHADOW
    sc1 = _scene(np.random.default_rng(3), vis=vis2)
    first = CppTracer(sc0, st, two_level=True)
    again = CppTracer(sc1, st, reuse=first)
    assert again.stats()["blas_built"] == 0
    o, d = _rays(np.random.default_rng(4))
    fresh = CppTracer(sc1, st)
    for mask in (VIS_ALL, VIS_CAMERA, VIS_SHADOW):
        _same_intersect(again, fresh, o, d, mask)


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("kind", ["planes", "spheres", "both"])
def test_two_level_without_triangles(precision, kind):
    """A two-level tracer over a scene with no triangles (its top level may hold no BLAS): the
    same hits, surfaces and shading as the single-level tracer. It used to dereference a BLAS that
    a plane hit does not have (Tracer::surface)."""
    b = SceneBuilder()
    b.add_material(Material("d", color=(0.7, 0.6, 0.5)))
    b.add_material(Material("m", kind="conductor", color=(0.9, 0.9, 0.9)))
    b.add_object("floor")
    b.add_object("balls")
    if kind in ("planes", "both"):
        b.add_plane((0, 0, -1.0), (0, 0, 1), object_id=0)
        b.add_plane((0, 4.0, 0), (0, -1, 0), material=1, object_id=0)
    if kind in ("spheres", "both"):
        b.add_sphere((0.5, 1.0, 0.0), 0.7, material=1, object_id=1)
        b.add_sphere((-1.0, 0.5, 0.2), 0.4, object_id=1)
    b.add_light(Light(kind="point", position=(1.0, -2.0, 3.0), radiance=(20, 20, 20)))
    scene = b.build()
    rng = np.random.default_rng(5)
    n = 512
    o = np.tile([0.0, -3.0, 0.5], (n, 1))
    d = np.column_stack([rng.uniform(-0.5, 0.5, n), np.ones(n), rng.uniform(-0.6, 0.4, n)])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t0, t1 = np.zeros(n), np.full(n, np.inf)
    s = RenderSettings(precision=precision, threads=1)
    one, two = CppTracer(scene, s), CppTracer(scene, s, two_level=True)
    a, c = one.intersect(o, d, t0, t1), two.intersect(o, d, t0, t1)
    for field in a._fields:
        np.testing.assert_array_equal(getattr(a, field), getattr(c, field), err_msg=field)
    assert (a.prim_id >= 0).sum() > n // 10   # the rays do hit something
    plan = EffectPlan(shadows=True, shadow_lights=np.array([True]), reflection=True, refraction=False, max_depth=2)
    ra, rc_ = one.shade(o, d, t0, t1, plan), two.shade(o, d, t0, t1, plan)
    np.testing.assert_array_equal(ra.radiance, rc_.radiance)
    assert ra.counts == rc_.counts
