"""Ray-plane tests of raycast_core/reference/plane.py against the closed form t = (q−o)·n / (d·n)."""
import numpy as np
import pytest

from raycast_core.reference.plane import closest_plane, plane_offsets, plane_t

DTYPES = (np.float32, np.float64)


def run(o, d, q, n, dt, tmin=None, tmax=None):
    o = np.asarray(o, float).reshape(-1, 3)
    k = len(o)
    tmin = np.zeros(k) if tmin is None else np.asarray(tmin, float)
    tmax = np.full(k, np.inf) if tmax is None else np.asarray(tmax, float)
    q = np.asarray(q, float).reshape(-1, 3)
    n = np.asarray(n, float).reshape(-1, 3)
    return plane_t(o.astype(dt), np.asarray(d, dt).reshape(-1, 3), tmin.astype(dt),
                   tmax.astype(dt), n.astype(dt), plane_offsets(q, n, dt))


@pytest.mark.parametrize("dt", DTYPES)
def test_random_rays_match_closed_form(dt):
    rng = np.random.default_rng(4)
    q = rng.uniform(-5, 5, 3)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    o = rng.uniform(-5, 5, (400, 3))
    d = rng.normal(size=(400, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t_exp = ((q - o) @ n) / (d @ n)
    ok = (np.abs(d @ n) > 0.1) & (t_exp > 0)
    t = run(o, d, q, n, dt)[:, 0]
    assert np.all(np.isinf(t[t_exp < 0]))           # behind the origin
    # |d·n| > 0.1 bounds the conditioning by 10; coordinates ≤ 10: ~1e-5 (f32), 1e-12 (f64).
    np.testing.assert_allclose(t[ok], t_exp[ok], rtol=1e-4 if dt == np.float32 else 1e-11,
                               atol=1e-4 if dt == np.float32 else 1e-11)


@pytest.mark.parametrize("dt", DTYPES)
def test_parallel_both_faces_and_interval(dt):
    q, n = [0, 0, 1], [0, 0, 1]
    o = [[0, 0, 3], [0, 0, -1], [0, 0, 3], [0, 0, 3], [0, 0, 3], [0, 0, 1]]
    d = [[0, 0, -1], [0, 0, 1], [1, 0, 0], [0, 0, -1], [0, 0, -1], [1, 0, 0]]
    tmin = [0, 0, 0, 2, 0, 0]
    tmax = [np.inf, np.inf, np.inf, np.inf, 2, np.inf]
    t = run(o, d, q, n, dt, tmin, tmax)[:, 0]
    assert t[0] == 2 and t[1] == 2                 # front and back faces
    assert np.all(np.isinf(t[2:]))                 # parallel; t == tmin; t == tmax; in the plane
    assert np.all(t > 0)                           # no NaN (NaN > 0 is False)


def test_closest_plane_and_ties():
    q = np.array([[0, 0, -2.0], [0, 0, -1.0], [0, 0, -1.0]])
    n = np.tile([0, 0, 1.0], (3, 1))
    o = np.array([[0, 0, 0.0], [0, 0, 0.0]])
    d = np.array([[0, 0, -1.0], [0, 0, 1.0]])
    t, i = closest_plane(o, d, np.zeros(2), np.full(2, np.inf), n, plane_offsets(q, n, np.float64))
    assert t.tolist() == [1.0, np.inf] and i.tolist() == [1, -1]


def test_far_plane_offset_rounded_once():
    # D = −n·q in float64 then rounded: for q at 1e7 along a skew normal the float32 D equals
    # float32(exact) (one rounding), which a float32 dot product would not guarantee.
    q = np.array([[1e7, 3.3, -2.7e6]])
    n = np.array([[0.6, 0.0, 0.8]])
    D = plane_offsets(q, n, np.float32)
    assert D.dtype == np.float32 and D[0] == np.float32(-(0.6 * 1e7 + 0.8 * -2.7e6))
