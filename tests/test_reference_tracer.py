"""ReferenceTracer.intersect / occluded (raycast_core/reference/tracer.py, closest.py, fp.py): the
Hits fields of docs/core-api.md, error bounds, tie-breaks across kinds, masks, validation, NaN rays."""
import numpy as np
import pytest

import raycast_core as rc
from raycast_core.reference.fp import gamma, next_float_down, next_float_up
from raycast_core.scene import VIS_CAMERA, VIS_REFLECTION, VIS_SHADOW

PRECISIONS = ("float32", "float64")


def rays(o, d):
    o = np.asarray(o, float).reshape(-1, 3)
    d = np.asarray(d, float).reshape(-1, 3)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return o, d, np.zeros(len(o)), np.full(len(o), np.inf)


def make(precision="float64", build=None, **kw):
    b = rc.SceneBuilder()
    b.add_material(rc.Material("a"))
    b.add_material(rc.Material("b"))
    build(b)
    return rc.make_tracer(b.build(), rc.RenderSettings(backend="reference", precision=precision, **kw))


def test_fp_helpers():
    assert gamma(1, np.float32) == pytest.approx(2.0 ** -24 / (1 - 2.0 ** -24))
    assert gamma(3, np.float64) == pytest.approx(3 * 2.0 ** -53, rel=1e-15)
    x = np.array([1.0, -0.0], np.float32)
    assert next_float_up(x)[0] == np.float32(1 + 2 ** -23) and next_float_up(x)[1] > 0
    assert next_float_down(np.array([1.0]))[0] == 1 - 2 ** -53
    with pytest.raises(ValueError, match="precision"):
        rc.reference.fp.dtype_of("float16")


@pytest.mark.parametrize("precision", PRECISIONS)
def test_triangle_hit_fields(precision):
    def build(b):
        b.add_object("tri", pass_index=3)
        cn = np.array([[[0, 0, 1], [1, 0, 1], [0, 1, 1]]], float)
        b.add_mesh(np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0]], float), [[0, 1, 2]], material=1, corner_normals=cn)
    tr = make(precision, build)
    h = tr.intersect(*rays([[0.5, 0.5, 3], [5, 5, 3]], [[0, 0, -1], [0, 0, -1]]))
    dt = np.dtype(precision)
    assert h.t.dtype == dt and h.position.dtype == dt and h.prim_id.dtype == np.int32
    assert h.t[0] == 3 and np.isinf(h.t[1])
    assert h.prim_id.tolist() == [0, -1] and h.object_id.tolist() == [0, -1]
    assert h.material.tolist() == [1, -1]
    np.testing.assert_allclose(h.bary[0], [0.25, 0.25])
    np.testing.assert_allclose(h.position[0], [0.5, 0.5, 0])
    np.testing.assert_allclose(h.geom_normal[0], [0, 0, 1])
    # Shading normal: normalize(0.5 n0 + 0.25 n1 + 0.25 n2) of the normalised corner normals.
    n = np.array([[0, 0, 1], [1, 0, 1], [0, 1, 1]]) / np.array([1, np.sqrt(2), np.sqrt(2)])[:, None]
    s = 0.5 * n[0] + 0.25 * n[1] + 0.25 * n[2]
    np.testing.assert_allclose(h.shading_normal[0], s / np.linalg.norm(s), rtol=1e-6)
    for f in ("bary", "position", "position_error", "geom_normal", "shading_normal"):
        assert np.all(getattr(h, f)[1] == 0), f          # misses have zeros


def test_geom_normal_is_not_face_forwarded():
    def build(b):
        b.add_object("o")
        b.add_mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float), [[0, 1, 2]])
        b.add_plane((0, 0, -1), (0, 0, 1))
    tr = make("float64", build)
    h = tr.intersect(*rays([[0.2, 0.2, -0.5], [0.2, 0.2, -3]], [[0, 0, 1], [0, 0, 1]]))
    np.testing.assert_array_equal(h.geom_normal, [[0, 0, 1], [0, 0, 1]])   # hit from behind


@pytest.mark.parametrize("precision", PRECISIONS)
def test_positions_lie_within_their_error_bounds(precision):
    # Exact hit points (float64 closed forms for the float-rounded primitives) lie within
    # position ± position_error; the bounds are a few ulps of the coordinates, not more.
    rng = np.random.default_rng(7)
    dt = np.dtype(precision)
    c = np.array([1e3, -2e2, 5e2])

    def build(b):
        b.add_object("o")
        b.add_sphere(c, 7.0)
        b.add_plane((3e2, 1e2, -4e2), (0.3, -0.5, 0.8))
    tr = make(precision, build)
    n = 500
    target = c + 7.0 * rng.normal(size=(n, 3)) / 2
    o = np.zeros((n, 3))
    h = tr.intersect(*rays(o, target))
    hit = h.prim_id >= 0
    assert hit.sum() > 100
    p = h.position.astype(float)
    err = h.position_error.astype(float)
    sph = h.prim_id == 0
    cc = c.astype(dt).astype(float)
    u = (p[sph] - cc) / np.linalg.norm(p[sph] - cc, axis=1, keepdims=True)
    exact = cc + 7.0 * u                                # nearest point on the sphere
    assert np.all(np.abs(exact - p[sph]) <= err[sph])
    assert np.all(err[sph] < 64 * np.spacing(np.abs(p[sph]).astype(dt)).astype(float) + 1e-300)
    pl = h.prim_id == 1
    q = np.array([3e2, 1e2, -4e2])
    nn = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    exact = p[pl] - ((p[pl] - q) @ nn)[:, None] * nn
    assert np.all(np.abs(exact - p[pl]) <= err[pl] + np.abs(q) * gamma(2, dt))  # plane itself rounded


def test_ties_across_kinds_go_to_the_smallest_prim_id():
    def build(b):
        b.add_object("o")
        b.add_sphere((0, 0, -1), 1.0)                   # top at z = 0: same t as the plane
        b.add_plane((0, 0, 0), (0, 0, 1))
        b.add_mesh(np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0]], float), [[0, 1, 2]])
    tr = make("float64", build)
    h = tr.intersect(*rays([[0, 0, 2]], [[0, 0, -1]]))
    assert h.t[0] == 2 and h.prim_id[0] == 0            # triangle (id 0) < sphere (1) < plane (2)
    h = tr.intersect(*rays([[0.9, 0, 2]], [[0, 0, -1]]))   # outside the triangle
    assert h.prim_id[0] == 2                            # plane t = 2 beats the sphere's 2.56

    def build2(b):
        b.add_object("o")
        b.add_plane((0, 0, 0), (0, 0, 1))
        b.add_sphere((0, 0, -1), 1.0)
    h = make("float64", build2).intersect(*rays([[0, 0, 2]], [[0, 0, -1]]))
    assert h.t[0] == 2 and h.prim_id[0] == 0            # sphere (id 0) ties the plane (id 1)


def test_visibility_masks():
    def build(b):
        b.add_object("cam_only", visibility=VIS_CAMERA)
        b.add_object("all")
        b.add_plane((0, 0, 1), (0, 0, 1), object_id=0)
        b.add_plane((0, 0, 0), (0, 0, 1), object_id=1)
    tr = make("float64", build)
    r = rays([[0, 0, 3]], [[0, 0, -1]])
    assert tr.intersect(*r, mask=VIS_CAMERA).object_id[0] == 0
    assert tr.intersect(*r, mask=VIS_REFLECTION).object_id[0] == 1
    assert tr.intersect(*r, mask=0).prim_id[0] == -1
    assert tr.occluded(*r).tolist() == [True]           # VIS_SHADOW default: only 'all' counts
    o, d, lo, hi = r
    assert tr.occluded(o, d, lo, np.array([2.5])).tolist() == [False]   # only the z=1 plane is closer
    assert tr.occluded(o, d, lo, np.array([3.0])).tolist() == [False]   # t == tmax is outside
    assert tr.occluded(o, d, lo, np.array([3.0 + 1e-9])).tolist() == [True]


@pytest.mark.parametrize("precision", PRECISIONS)
def test_non_finite_rays_miss_and_do_not_poison_others(precision):
    def build(b):
        b.add_object("o")
        b.add_sphere((0, 0, 0), 1.0)
        b.add_mesh(np.array([[-1, -1, -2], [1, -1, -2], [0, 1, -2]], float), [[0, 1, 2]])
    tr = make(precision, build)
    o, d, lo, hi = rays([[0, 0, 5]] * 6, [[0, 0, -1]] * 6)
    o[1, 2] = np.nan
    d[2, 0] = np.inf
    lo[3] = np.nan
    hi[4] = np.nan
    with np.errstate(all="raise"):                      # the tracer must not raise FP warnings
        h = tr.intersect(o, d, lo, hi)
        occ = tr.occluded(o, d, lo, hi)
    assert h.prim_id.tolist() == [1, -1, -1, -1, -1, 1]
    assert h.t[0] == 4 and h.t[5] == 4
    assert occ.tolist() == [True, False, False, False, False, True]


def test_axis_aligned_ray_with_origin_on_a_face_plane_hits():
    # Part of hard case 8: an origin exactly in the plane of a box face (0·∞ in a slab test).
    def build(b):
        b.add_object("o")
        b.add_mesh(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float), [[0, 1, 2], [0, 2, 3]])
    tr = make("float32", build)
    h = tr.intersect(*rays([[0.0, 0.5, 1.0], [0.5, 0.5, 1.0]], [[0, 0, -1], [0, 0, -1]]))
    assert h.prim_id.tolist() == [1, 0] and h.t.tolist() == [1, 1]


def test_input_validation_messages():
    tr = make("float32", lambda b: b.add_object("o"))
    o, d, lo, hi = rays([[0, 0, 0]], [[0, 0, 1]])
    with pytest.raises(ValueError, match=r"origins must have shape \(N, 3\)"):
        tr.intersect(o[:, :2], d, lo, hi)
    with pytest.raises(ValueError, match="float32 or float64"):
        tr.intersect(o.astype(int), d, lo, hi)
    with pytest.raises(ValueError, match="same length"):
        tr.intersect(o, d, np.zeros(2), hi)
    with pytest.raises(ValueError, match="tmin must be >= 0"):
        tr.intersect(o, d, -lo - 1, hi)
    with pytest.raises(ValueError, match="mask"):
        tr.intersect(o, d, lo, hi, mask=1.5)
    with pytest.raises(ValueError, match="Scene"):
        rc.reference.ReferenceTracer("not a scene", rc.RenderSettings())
    h = tr.intersect(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))
    assert h.t.shape == (0,) and h.position.shape == (0, 3)
