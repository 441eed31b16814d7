"""Bad input to the C++ core: a clear ValueError with a message, never a crash.

Both layers are exercised: the CppTracer wrapper (converts dtypes, checks shapes) and the raw
_core classes (validate every array themselves: dtype, shape, contiguity, finite values, ranges).
"""
import numpy as np
import pytest

from raycast_core import Light, Material, RenderSettings, SceneBuilder
from raycast_core import _core
from raycast_core.backend_cpp import CppTracer, scene_arrays
from raycast_core.plan import EffectPlan


@pytest.fixture(scope="module")
def scene():
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("o")
    b.add_mesh(np.array([(-1, -1, 0), (-1, 1, 0), (1, 1, 0), (1, -1, 0)], float), [(0, 1, 2), (2, 3, 0)])
    b.add_sphere((0, 0, 3), 1.0)
    b.add_plane((0, 0, -2), (0, 0, 1))
    b.add_light(Light("point", position=(0, 0, 10)))
    return b.build()


@pytest.fixture(scope="module")
def tr(scene):
    return CppTracer(scene, RenderSettings())


def good_rays(n=4, dtype=np.float32):
    o = np.tile(np.array([0, 0, 5], dtype), (n, 1))
    d = np.tile(np.array([0, 0, -1], dtype), (n, 1))
    return o, d, np.zeros(n, dtype), np.full(n, np.inf, dtype)


# -- wrapper level ------------------------------------------------------------------------------
@pytest.mark.parametrize("case, match", [
    (lambda o, d, a, b: (o[:, :2], d, a, b), "origins must have shape"),
    (lambda o, d, a, b: (o, d[:3], a, b), "directions must have shape"),
    (lambda o, d, a, b: (o, d, a[:2], b), "tmin must have shape"),
    (lambda o, d, a, b: (o, d, a, b.reshape(2, 2)), "tmax must have shape"),
    (lambda o, d, a, b: (o.astype(str), d, a, b), "origins: expected a float array"),
    (lambda o, d, a, b: (o, d, -np.ones_like(a), b), "tmin must be >= 0"),
    (lambda o, d, a, b: ([[1, 2], [3]], d, a, b), "origins: cannot convert"),
])
def test_wrapper_rejects_bad_rays(tr, case, match):
    args = case(*good_rays())
    for method in (tr.intersect, tr.occluded):
        with pytest.raises(ValueError, match=match):
            method(*args)


def test_wrapper_bad_mask_and_plan(tr):
    o, d, a, b = good_rays()
    for mask in (-1, 256):
        with pytest.raises(ValueError, match="mask"):
            tr.intersect(o, d, a, b, mask)
    with pytest.raises(ValueError, match="mask"):
        tr.intersect(o, d, a, b, 1.5)
    with pytest.raises(ValueError, match="shadow_lights"):
        tr.shade(o, d, a, b, EffectPlan(True, np.array([True, False]), False, False, 1))
    with pytest.raises(ValueError, match="max_depth"):
        tr.shade(o, d, a, b, EffectPlan(True, np.array([True]), False, False, 65))
    with pytest.raises(ValueError, match="max_depth"):
        tr.shade(o, d, a, b, EffectPlan(True, np.array([True]), False, False, 1.5))


def test_wrapper_converts_dtypes_and_layouts(tr):
    o, d, a, b = good_rays(6, np.float64)
    ref = tr.intersect(o, d, a, b)
    o_f = np.asfortranarray(o)
    big = np.zeros((6, 6))
    big[:, ::2] = d
    d_s = big[:, ::2]                          # non-contiguous view of the same directions
    h = tr.intersect(o_f, d_s, a.astype(np.int64), b)
    np.testing.assert_array_equal(h.t, ref.t)
    assert h.t.dtype == np.float32


def test_empty_batches(tr):
    o = np.zeros((0, 3))
    h = tr.intersect(o, o, np.zeros(0), np.zeros(0))
    assert all(len(x) == 0 for x in h)
    assert tr.occluded(o, o, np.zeros(0), np.zeros(0)).shape == (0,)
    r = tr.shade(o, o, np.zeros(0), np.zeros(0), EffectPlan(True, np.array([True]), True, True, 2))
    assert r.radiance.shape == (0, 3) and r.counts["camera"] == 0


def test_nan_rays_are_not_errors(tr):
    o, d, a, b = good_rays()
    o[0, 0] = np.nan
    d[1, 1] = np.inf
    a[2] = np.nan
    b[3] = np.nan
    assert np.all(tr.intersect(o, d, a, b).prim_id == -1)
    r = tr.shade(o, d, a, b, EffectPlan(True, np.array([True]), True, True, 2))
    assert not r.hit.any() and np.all(np.isfinite(r.radiance))


def test_wrapper_rejects_non_scene(scene):
    with pytest.raises(ValueError, match="Scene"):
        CppTracer({"positions": 1}, RenderSettings())
    with pytest.raises(ValueError, match="RenderSettings"):
        CppTracer(scene, {"precision": "float32"})


# -- raw _core level ------------------------------------------------------------------------------
def make_core(arrays, cls=_core.Tracer32):
    return cls(arrays, 0, 0, 0, 1e-4, 1)


def test_core_accepts_wrapper_arrays(scene):
    for cls in (_core.Tracer32, _core.Tracer64):
        info = make_core(scene_arrays(scene), cls).bvh_info()
        # every triangle and sphere of the fixture is in the BVH (planes are tested outside it)
        assert info["primitives"] == scene.num_triangles + scene.num_spheres


@pytest.mark.parametrize("key, value, match", [
    ("positions", lambda a: a[:, :2].copy(), "positions.*dimension 1 must be 3"),
    ("positions", lambda a: a.astype(np.float32), "positions.*dtype float64"),
    ("positions", lambda a: np.asfortranarray(np.tile(a, (1, 1))), "C-contiguous"),
    ("positions", lambda a: np.where(np.arange(a.size).reshape(a.shape) == 4, np.nan, a), "NaN or Inf"),
    ("triangles", lambda a: a + 10, "out of range"),
    ("triangles", lambda a: a.astype(np.int64), "dtype int32"),
    ("tri_material", lambda a: a + 5, "tri_material.*out of range"),
    ("tri_object", lambda a: a[:1].copy(), "rows"),
    ("sphere_radius", lambda a: -a, "radius"),
    ("sphere_center", lambda a: a + np.inf, "NaN or Inf"),
    ("plane_normal", lambda a: a * 0, "zero"),
    ("corner_normals", lambda a: a[:, :2].copy(), "corner_normals"),
    ("object_visibility", lambda a: a[:0].copy(), "out of range"),
    ("mat_kind", lambda a: a + 7, "mat_kind.*out of range"),
    ("mat_ior", lambda a: a * 0, "ior"),
    ("light_kind", lambda a: a + 9, "light_kind"),
    ("light_samples", lambda a: a * 0, "light_samples"),
    ("light_radiance", lambda a: a * np.nan, "NaN or Inf"),
    ("world_color", lambda a: a[:2].copy(), "world_color"),
    ("positions", lambda a: [[0.0, 0.0, 0.0]], "not a CPU array|dtype"),
])
def test_core_rejects_bad_scene_arrays(scene, key, value, match):
    arrays = scene_arrays(scene)
    arrays[key] = value(arrays[key])
    with pytest.raises(ValueError, match=match):
        make_core(arrays)


def test_core_missing_array_and_bad_options(scene):
    arrays = scene_arrays(scene)
    del arrays["plane_point"]
    with pytest.raises(ValueError, match="plane_point.*missing"):
        make_core(arrays)
    good = scene_arrays(scene)
    for args, match in [((2, 0, 0, 1e-4, 1), "triangle_test"), ((0, 3, 0, 1e-4, 1), "sphere_test"),
                        ((0, 0, 4, 1e-4, 1), "offset"), ((0, 0, 0, -1.0, 1), "fixed_epsilon"),
                        ((0, 0, 0, np.nan, 1), "fixed_epsilon"), ((0, 0, 0, 1e-4, -2), "threads")]:
        with pytest.raises(ValueError, match=match):
            _core.Tracer32(good, *args)


def test_core_rejects_bad_ray_arrays(scene):
    core = make_core(scene_arrays(scene))
    o, d, a, b = good_rays()
    with pytest.raises(ValueError, match="origins: expected dtype float32"):
        core.intersect(o.astype(np.float64), d, a, b, 15)
    with pytest.raises(ValueError, match="directions: dimension 0"):
        core.intersect(o, d[:2].copy(), a, b, 15)
    with pytest.raises(ValueError, match="tmax: expected 1 dimensions"):
        core.occluded(o, d, a, b.reshape(4, 1), 15)
    with pytest.raises(ValueError, match="C-contiguous"):
        core.intersect(np.asfortranarray(o), d, a, b, 15)
    with pytest.raises(ValueError, match="mask"):
        core.intersect(o, d, a, b, 1000)
    with pytest.raises(ValueError, match="shadow_lights: expected dtype bool"):
        core.shade(o, d, a, b, True, np.ones(1, np.int32), True, True, 2)
    with pytest.raises(ValueError, match="max_depth"):
        core.shade(o, d, a, b, True, np.ones(1, bool), True, True, -1)
    with pytest.raises(ValueError, match="strategy"):
        _core.offset_ray_origin32(o, o, o, o, 9, 0.0)
    with pytest.raises(ValueError, match="p_err: dimension 0"):
        _core.offset_ray_origin32(o, o[:1].copy(), o, o, 0, 0.0)
    with pytest.raises(ValueError):
        core.threads = -1
