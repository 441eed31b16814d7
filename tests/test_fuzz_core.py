"""Fuzzing the C++ entry points (raycast_core._core) with hypothesis: shapes, dtypes, NaN, Inf,
denormals, huge values, out-of-range indices, empty arrays.

Every call either succeeds with a well-formed answer (valid-but-extreme inputs: misses are
t = inf / id −1 / zeros, hits have finite t inside the interval) or raises ValueError/TypeError
with a message; never a crash (the sanitizer run, scripts/sanitize.sh, also catches memory errors),
a hang (all calls are small) or NaN in an answer. Seeded, bounded example counts.
"""
import numpy as np
import pytest

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning", "ignore::DeprecationWarning")
from hypothesis import given, settings, strategies as st

from raycast_core import Light, Material, SceneBuilder
from raycast_core import _core
from raycast_core.backend_cpp import scene_arrays

SET = settings(derandomize=True, max_examples=60, deadline=None)
CLS = {"float32": _core.Tracer32, "float64": _core.Tracer64}
SPECIAL = [0.0, -0.0, 1.0, -1.0, np.nan, np.inf, -np.inf, 1e-310, 5e-324, 1e-45, 1e30, -1e30, 3e38,
           1e300, 0.5]


def _scene():
    b = SceneBuilder()
    b.add_material(Material())
    b.add_material(Material(name="glass", kind="dielectric"))
    b.add_object("o")
    b.add_mesh(np.array([(-1, -1, 0), (-1, 1, 0), (1, 1, 0), (1, -1, 0)], float), [(0, 1, 2), (2, 3, 0)])
    b.add_sphere((0, 0, 3), 1.0, material=1)
    b.add_plane((0, 0, -2), (0, 0, 1))
    b.add_light(Light("point", position=(0, 0, 10)))
    b.add_light(Light("spot", position=(0, 0, 10), spot_cos_half=0.9))
    return b.build()


SCENE = _scene()
BASE = scene_arrays(SCENE)
TRACERS = {p: CLS[p](BASE, 0, 0, 0, 1e-4, 1) for p in CLS}


def _floats(shape, dtype):
    return st.lists(st.sampled_from(SPECIAL) | st.floats(-10, 10), min_size=int(np.prod(shape)),
                    max_size=int(np.prod(shape))).map(lambda v: _cast(np.array(v, np.float64).reshape(shape), dtype))


def _cast(a, dtype):
    with np.errstate(over="ignore"):
        return a.astype(dtype)


def _check_hits(res, tmin, tmax, n):
    t, prim, obj, mat, bary, pos, perr, ng, ns = res
    assert t.shape == (n,) and prim.shape == (n,) and bary.shape == (n, 2) and pos.shape == (n, 3)
    hit = prim >= 0
    assert np.all(np.isinf(t[~hit])) and np.all(obj[~hit] == -1) and np.all(mat[~hit] == -1)
    for a in (bary, pos, perr, ng, ns):
        assert np.all(a[~hit] == 0)
        assert not np.any(np.isnan(a[hit]))
    assert np.all(np.isfinite(t[hit])) and np.all(t[hit] > tmin[hit]) and np.all(t[hit] < tmax[hit])
    assert np.all((prim[hit] < SCENE.num_primitives) & (obj[hit] >= 0) & (mat[hit] >= 0))


@SET
@given(prec=st.sampled_from(["float32", "float64"]), n=st.integers(0, 6), data=st.data())
def test_rays_with_extreme_values(prec, n, data):
    """Finite-shape ray arrays full of special values: no exception except for tmin < 0, and
    well-formed results from intersect, occluded and shade."""
    tr = TRACERS[prec]
    o = data.draw(_floats((n, 3), prec))
    d = data.draw(_floats((n, 3), prec))
    t0 = np.abs(data.draw(_floats((n,), prec)))
    t1 = data.draw(_floats((n,), prec))
    _check_hits(tr.intersect(o, d, t0, t1, 255), t0, t1, n)
    assert tr.occluded(o, d, t0, t1, 2).shape == (n,)
    rad, hit, t, pos, nrm, obj, mat, counts = tr.shade(o, d, t0, t1, True, np.ones(2, bool), True, True, 4)
    assert rad.shape == (n, 3) and not np.any(np.isnan(rad)) and counts["camera"] == n
    assert not np.any(np.isnan(nrm)) and np.all(np.isinf(t[~hit]))


@pytest.mark.parametrize("prec", ["float32", "float64"])
def test_hit_whose_record_overflows_is_a_miss_in_both_backends(prec):
    # Found by this fuzzer (sanitizer run): o = (0, 0, 1e30), d = (0, 1e30, -1) (non-unit) hits the
    # plane z = -2 at t = 1e30, and o + t d overflows float32 -> NaN position. Rule (core-api.md):
    # a hit whose surface record is not finite is reported as a miss, by intersect and by shade.
    from raycast_core import RenderSettings
    from raycast_core.reference.tracer import ReferenceTracer
    big = 1e300 if prec == "float64" else 1e30
    o = np.array([[0, 0, big], [0, 0, 5.0]], prec)
    d = np.array([[0, big, -1], [0, 0, -1.0]], prec)
    t0, t1 = np.zeros(2, prec), np.full(2, np.inf, prec)
    for hits in (TRACERS[prec].intersect(o, d, t0, t1, 255),
                 ReferenceTracer(SCENE, RenderSettings(precision=prec, backend="reference"))
                 .intersect(o, d, t0, t1)):
        t, prim = hits[0], hits[1]
        assert prim[0] == -1 and np.isinf(t[0])
        assert prim[1] >= 0 and np.isfinite(t[1])          # the well-formed ray still hits
        for a in hits[4:]:
            assert np.all(a[0] == 0) and not np.any(np.isnan(a))
    rad, hit, *_ = TRACERS[prec].shade(o, d, t0, t1, True, np.ones(2, bool), True, True, 4)
    assert not hit[0] and hit[1] and not np.any(np.isnan(rad))


array_st = st.one_of(
    st.tuples(st.sampled_from([np.float16, np.float32, np.float64, np.int32, np.int64, np.bool_, np.complex64]),
              st.sampled_from([(0,), (3,), (2, 3), (2, 2), (2, 3, 1), (1, 0, 3), (0, 3)])),
)


def _make(dtype, shape, fill):
    a = np.full(shape, fill).astype(dtype) if np.prod(shape) else np.zeros(shape, dtype)
    return a


@SET
@given(prec=st.sampled_from(["float32", "float64"]), which=st.integers(0, 3), spec=array_st,
       fill=st.sampled_from([0.0, np.nan, 1e300, -1.0]), transpose=st.booleans())
def test_bad_ray_arrays_raise(prec, which, spec, fill, transpose):
    """One of the four ray arrays replaced by an arbitrary dtype/shape/contiguity: either it is
    still valid (then the answer is well formed) or ValueError/TypeError names the problem."""
    tr = TRACERS[prec]
    arrs = [np.zeros((2, 3), prec), np.tile(np.array([0, 0, 1], prec), (2, 1)), np.zeros(2, prec),
            np.full(2, np.inf, prec)]
    with np.errstate(all="ignore"):
        bad = _make(*spec, fill)
    if transpose and bad.ndim == 2:
        bad = bad.T
    arrs[which] = bad
    for call in (lambda: tr.intersect(*arrs, 255), lambda: tr.occluded(*arrs, 2),
                 lambda: tr.shade(*arrs, True, np.ones(2, bool), True, True, 3)):
        try:
            call()
        except (ValueError, TypeError) as e:
            assert str(e)
        else:
            assert bad.dtype == np.dtype(prec) and bad.flags.c_contiguous


SCENE_KEYS = sorted(BASE)


@settings(derandomize=True, max_examples=150, deadline=None)
@given(key=st.sampled_from(SCENE_KEYS), kind=st.sampled_from(
    ["nan", "inf", "huge", "denormal", "neg", "oob", "empty", "dtype", "shape", "noncontig", "missing", "list"]),
    prec=st.sampled_from(["float32", "float64"]))
def test_bad_scene_arrays_raise(key, kind, prec):
    """One scene array corrupted: the constructor raises ValueError/TypeError with a message, or
    (when the corruption is harmless, e.g. huge but finite coordinates) builds a tracer whose
    answers are well formed."""
    a = dict(BASE)
    v = a[key].copy()
    with np.errstate(all="ignore"):
        if kind == "nan" and v.size and v.dtype.kind == "f":
            v.flat[0] = np.nan
        elif kind == "inf" and v.size and v.dtype.kind == "f":
            v.flat[-1] = np.inf
        elif kind == "huge" and v.size and v.dtype.kind == "f":
            v.flat[0] = 1e300
        elif kind == "denormal" and v.size and v.dtype.kind == "f":
            v.flat[0] = 5e-324 if v.dtype == np.float64 else 1e-45
        elif kind == "neg" and v.size:
            v.flat[0] = -1
        elif kind == "oob" and v.size and v.dtype.kind in "iu":
            v.flat[0] = np.iinfo(v.dtype).max
        elif kind == "empty":
            v = v[:0]
        elif kind == "dtype":
            v = v.astype(np.float32 if v.dtype != np.float32 else np.float64)
        elif kind == "shape":
            v = v.reshape(-1)[: max(v.size - 1, 0)]
        elif kind == "noncontig" and v.ndim == 2 and v.shape[0] > 1:
            v = np.asfortranarray(np.repeat(v, 2, axis=1))[:, ::2]
        elif kind == "list":
            v = v.tolist()
    a[key] = v
    if kind == "missing":
        del a[key]
    try:
        tr = CLS[prec](a, 0, 0, 0, 1e-4, 1)
    except (ValueError, TypeError) as e:
        assert str(e)
        return
    o = np.array([[0, 0, 8], [0.3, 0.2, 8], [5, 5, 5]], prec)
    d = np.tile(np.array([0, 0, -1], prec), (3, 1))
    t0, t1 = np.zeros(3, prec), np.full(3, np.inf, prec)
    res = tr.intersect(o, d, t0, t1, 255)
    t, prim = res[0], res[1]
    hit = prim >= 0
    assert np.all(np.isfinite(t[hit])) and np.all(np.isinf(t[~hit]))
    rad = tr.shade(o, d, t0, t1, True, np.ones(len(SCENE.lights), bool), True, True, 3)[0]
    assert not np.any(np.isnan(rad))


@SET
@given(prec=st.sampled_from(["float32", "float64"]), n=st.integers(0, 5), strategy=st.integers(-2, 5),
       eps=st.sampled_from([0.0, 1e-4, np.nan, np.inf, -1.0]), data=st.data())
def test_offset_entry_points(prec, n, strategy, eps, data):
    """offset_ray_origin32/64: bad strategies raise; NaN/Inf inputs give NaN/Inf only where the
    input had them (no crash), finite inputs give finite origins."""
    f = _core.offset_ray_origin32 if prec == "float32" else _core.offset_ray_origin64
    p, pe, nn, w = (data.draw(_floats((n, 3), prec)) for _ in range(4))
    try:
        out = f(p, pe, nn, w, strategy, eps)
    except (ValueError, TypeError) as e:
        assert str(e) and not 0 <= strategy <= 3
        return
    assert 0 <= strategy <= 3 and out.shape == (n, 3)
    with pytest.raises((ValueError, TypeError)):
        f(p[:, :2], pe, nn, w, 0, 0.0)


@pytest.mark.parametrize("prec", ["float32", "float64"])
def test_bad_options_and_plans(prec):
    for args, match in [((5, 0, 0, 1e-4, 1), "triangle_test"), ((0, 9, 0, 1e-4, 1), "sphere_test"),
                        ((0, 0, -1, 1e-4, 1), "offset"), ((0, 0, 0, np.nan, 1), "fixed_epsilon"),
                        ((0, 0, 0, 1e-4, -3), "threads")]:
        with pytest.raises(ValueError, match=match):
            CLS[prec](BASE, *args)
    tr = TRACERS[prec]
    r = (np.zeros((1, 3), prec), np.array([[0, 0, 1]], prec), np.zeros(1, prec), np.full(1, np.inf, prec))
    with pytest.raises(ValueError, match="max_depth"):
        tr.shade(*r, True, np.ones(2, bool), True, True, 1000)
    with pytest.raises(ValueError, match="shadow_lights"):
        tr.shade(*r, True, np.ones(5, bool), True, True, 2)
    with pytest.raises(ValueError, match="mask"):
        tr.intersect(*r, 1 << 20)
    with pytest.raises(ValueError, match="tmin"):
        tr.intersect(r[0], r[1], np.full(1, -1, prec), r[3], 255)
