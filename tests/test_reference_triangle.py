"""Ray-triangle tests of raycast_core/reference/triangle.py: closed forms and the hard cases 4-6 of
shared/docs/robustness.md in float32 and float64, Möller–Trumbore shown to leak at seams."""
import time

import numpy as np
import pytest

from raycast_core.reference.triangle import closest_triangle, triangle_t

DTYPES = (np.float32, np.float64)
METHODS = ("watertight", "moller_trumbore")


def trace(o, d, p0, p1, p2, dt, method, tmin=None, tmax=None):
    o = np.asarray(o, float).reshape(-1, 3)
    n = len(o)
    tmin = np.zeros(n) if tmin is None else np.asarray(tmin, float)
    tmax = np.full(n, np.inf) if tmax is None else np.asarray(tmax, float)
    c = lambda a: np.asarray(a, dt).reshape(-1, 3)
    return triangle_t(c(o), c(d), tmin.astype(dt), tmax.astype(dt), c(p0), c(p1), c(p2), method)


def rand_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("method", METHODS)
def test_random_hits_match_barycentric_construction(dt, method):
    rng = np.random.default_rng(2)
    n = 300
    p0, p1, p2 = (rng.uniform(-3, 3, (n, 3)) for _ in range(3))
    b = rng.dirichlet([2, 2, 2], n)                 # interior barycentrics, away from the edges
    target = b[:, :1] * p0 + b[:, 1:2] * p1 + b[:, 2:] * p2
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ng = np.cross(p1 - p0, p2 - p0)
    ng /= np.linalg.norm(ng, axis=1, keepdims=True)
    keep = np.abs(np.sum(d * ng, 1)) > 0.2          # at least 11.5° off the plane: well conditioned
    dist = rng.uniform(1, 10, n)
    o = target - dist[:, None] * d
    hits_t, hits_b1, hits_b2 = [], [], []
    for i in np.nonzero(keep)[0]:
        t, b1, b2 = trace(o[i], d[i], p0[i], p1[i], p2[i], dt, method)
        hits_t.append(t[0, 0]); hits_b1.append(b1[0, 0]); hits_b2.append(b2[0, 0])
    # float32: coordinates ~3, t ~10, conditioning ≤ 1/0.2: 1e-4 absolute is ~100 ulps of slack.
    tol = 1e-4 if dt == np.float32 else 1e-11
    np.testing.assert_allclose(hits_t, dist[keep], atol=tol * 10)
    np.testing.assert_allclose(hits_b1, b[keep, 1], atol=tol * 10)
    np.testing.assert_allclose(hits_b2, b[keep, 2], atol=tol * 10)


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("method", METHODS)
def test_both_faces_miss_outside_and_strict_interval(dt, method):
    tri = ([0, 0, 0], [1, 0, 0], [0, 1, 0])
    # front (from +z), back (from −z), outside, behind, tmax = t exactly, tmin = t exactly
    o = [[0.25, 0.25, 2], [0.25, 0.25, -2], [0.8, 0.8, 2], [0.25, 0.25, 2], [0.25, 0.25, 2],
         [0.25, 0.25, 2]]
    d = [[0, 0, -1], [0, 0, 1], [0, 0, -1], [0, 0, 1], [0, 0, -1], [0, 0, -1]]
    tmin = [0, 0, 0, 0, 0, 2]
    tmax = [np.inf, np.inf, np.inf, np.inf, 2, np.inf]
    t, b1, b2 = trace(o, d, *tri, dt, method, tmin, tmax)
    assert t[:, 0].tolist()[:2] == [2.0, 2.0]
    assert b1[0, 0] == pytest.approx(0.25) and b2[0, 0] == pytest.approx(0.25)
    assert np.all(np.isinf(t[2:, 0]))
    assert np.all(b1[2:] == 0) and np.all(b2[2:] == 0)


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("method", METHODS)
def test_case5_exact_seam_hit(dt, method):
    V = np.array([[-1, -1, 0], [-1, 1, 0], [1, 1, 0], [1, -1, 0.0]])
    F = np.array([[0, 1, 2], [2, 3, 0]])
    t, i, b1, b2 = closest_triangle(np.array([[0, 0, 1]], dt), np.array([[0, 0, -1]], dt),
                                    np.zeros(1, dt), np.full(1, np.inf, dt),
                                    V[F[:, 0]].astype(dt), V[F[:, 1]].astype(dt),
                                    V[F[:, 2]].astype(dt), method)
    assert t[0] == 1.0
    assert i[0] == 0                                # both contain the seam point: lowest id wins


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("method", METHODS)
def test_case6_ray_in_triangle_plane(dt, method):
    t, b1, b2 = trace([-1, 0.5, 0], [1, 0, 0], [0, 0, 0], [1, 0, 0], [0, 1, 0], dt, method)
    assert np.isinf(t[0, 0]) and t[0, 0] > 0
    assert np.all(np.isfinite(b1)) and np.all(np.isfinite(b2))


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("method", METHODS)
def test_degenerate_triangle_never_hit(dt, method):
    # Collinear corners: det = 0 (MT) and all edge functions 0 (watertight).
    t, _, _ = trace([[0.5, 0, 1], [0.5, 0.0, -1]], [[0, 0, -1], [0, 0, 1]],
                    [0, 0, 0], [1, 0, 0], [2, 0, 0], dt, method)
    assert np.all(np.isinf(t))


def seam_leak_rate(dt, method, seed=0, nquads=100, nrays=50):
    """Case 4: rays aimed at points of the shared diagonal (rounded to dt), 17-90° off the plane."""
    rng = np.random.default_rng(seed)
    leaks = total = 0
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    for _ in range(nquads):
        R = rand_rotation(rng)
        V = sq @ R.T + rng.uniform(-10, 10, 3)
        s = rng.uniform(0.01, 0.99, nrays)
        target = (V[0] + s[:, None] * (V[2] - V[0])).astype(dt).astype(float)
        el = np.radians(rng.uniform(17, 90, nrays))
        az = rng.uniform(0, 2 * np.pi, nrays)
        d = -(np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1) @ R.T)
        t, _, _ = trace(target - 2.0 * d, d, V[[0, 0]], V[[1, 2]], V[[2, 3]], dt, method)
        leaks += int(np.sum(~np.any(np.isfinite(t), axis=1)))
        total += nrays
    return leaks / total


@pytest.mark.parametrize("dt", DTYPES)
def test_case4_watertight_seam_has_no_leaks(dt):
    assert seam_leak_rate(dt, "watertight") == 0.0


@pytest.mark.parametrize("dt", DTYPES)
def test_case4_moller_trumbore_leaks(dt):
    # Measured 2.1 % (float32) and 2.2 % (float64) of 5000 rays; robustness.md reports ~7 % on its setup.
    assert seam_leak_rate(dt, "moller_trumbore") > 0.005


def test_chunking_and_tie_break_do_not_change_results():
    rng = np.random.default_rng(5)
    n, T = 200, 60
    p0, p1, p2 = (rng.uniform(-1, 1, (T, 3)) for _ in range(3))
    p0[T // 2:], p1[T // 2:], p2[T // 2:] = p0[:T // 2], p1[:T // 2], p2[:T // 2]   # duplicates
    o = rng.uniform(-1, 1, (n, 3)) + [0, 0, 4]
    d = rng.normal(size=(n, 3)) * [0.2, 0.2, 1] - [0, 0, 2]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    args = (o, d, np.zeros(n), np.full(n, np.inf), p0, p1, p2)
    big = closest_triangle(*args, budget=1 << 22)
    small = closest_triangle(*args, budget=n * 7)   # 7 triangles per chunk
    for a, b in zip(big, small):
        np.testing.assert_array_equal(a, b)
    hit = big[1] >= 0
    assert hit.sum() > 20 and np.all(big[1][hit] < T // 2)   # duplicates never win a tie


def test_unknown_method_raises():
    with pytest.raises(ValueError, match="triangle method"):
        trace([0, 0, 1], [0, 0, -1], [0, 0, 0], [1, 0, 0], [0, 1, 0], np.float64, "fast")


def test_brute_force_speed_budget():
    # 64x48 rays against 1000 triangles: the brief asks for "a couple of seconds"; measured ~0.6 s.
    rng = np.random.default_rng(3)
    T, n = 1000, 64 * 48
    c = rng.uniform(-2, 2, (T, 3))
    p0, p1, p2 = (c + rng.normal(scale=0.1, size=(T, 3)) for _ in range(3))
    d = rng.normal(size=(n, 3)) * [0.3, 0.3, 1] - [0, 0, 3]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.tile([0, 0, 6.0], (n, 1))
    f = np.float32
    t0 = time.perf_counter()
    closest_triangle(o.astype(f), d.astype(f), np.zeros(n, f), np.full(n, np.inf, f),
                     p0.astype(f), p1.astype(f), p2.astype(f))
    assert time.perf_counter() - t0 < 4.0           # 2x headroom for slow CI machines
