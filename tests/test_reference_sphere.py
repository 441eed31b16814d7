"""Ray-sphere tests of raycast_core/reference/sphere.py against closed forms and the hard cases
1-3 of shared/docs/robustness.md, in float32 and float64."""
import numpy as np
import pytest

from raycast_core.reference.sphere import closest_sphere, sphere_t

DTYPES = (np.float32, np.float64)
METHODS = ("robust", "algebraic", "geometric")


def trace(o, d, centers, radii, dt, method, tmin=None, tmax=None):
    n = len(o)
    tmin = np.zeros(n) if tmin is None else tmin
    tmax = np.full(n, np.inf) if tmax is None else tmax
    return sphere_t(np.asarray(o, dt), np.asarray(d, dt), np.asarray(tmin, dt), np.asarray(tmax, dt),
                    np.asarray(centers, dt).reshape(-1, 3), np.asarray(radii, dt).reshape(-1),
                    method)


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_rays_with_impact(rng, n, c, r, dist):
    """Rays whose line passes at impact parameter b < r from c, origin ``dist`` before the closest
    approach: analytic near root dist − sqrt(r² − b²)."""
    d = unit(rng.normal(size=(n, 3)))
    perp = unit(np.cross(d, rng.normal(size=(n, 3))))
    b = rng.uniform(0, 0.95 * r, n)
    o = c + b[:, None] * perp - dist * d
    return o, d, dist - np.sqrt(r * r - b * b)


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("method", METHODS)
def test_random_hits_match_closed_form(dt, method):
    rng = np.random.default_rng(1)
    c, r = np.array([0.3, -0.2, 0.5]), 1.3
    o, d, t_exp = random_rays_with_impact(rng, 500, c, r, 5.0)
    t = trace(o, d, c, r, dt, method)[:, 0]
    # Relative error: b ≤ 0.95 r keeps the root well conditioned; 1e-4 (f32) is ~1000 ulps of slack
    # for the b² − 4c' cancellation of the naive forms, 1e-10 (f64) likewise.
    tol = 1e-4 if dt == np.float32 else 1e-10
    np.testing.assert_allclose(t, t_exp, rtol=tol)


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("method", METHODS)
def test_inside_tangent_behind_and_interval(dt, method):
    c, r = np.zeros(3), 2.0
    # From the centre: t = r exactly (far root; the near root −r is behind).
    o = [[0, 0, 0], [0, 0, 5], [0, 0, 5], [0, 0, 5], [0, 0, 5], [0, 0, 5]]
    d = [[1, 0, 0], [0, 0, 1], [0, 0, -1], [0, 0, -1], [0, 0, -1], [0, 2.5 / 5, -np.sqrt(1 - 0.25)]]
    tmin = [0, 0, 0, 3.5, 0, 0]
    tmax = [np.inf, np.inf, np.inf, np.inf, 3.0, np.inf]
    t = trace(o, d, c, r, dt, method, tmin, tmax)[:, 0]
    assert t[0] == pytest.approx(2.0, rel=1e-6)
    assert np.isinf(t[1])                      # sphere behind the origin
    assert t[2] == pytest.approx(3.0, rel=1e-6)
    assert t[3] == pytest.approx(7.0, rel=1e-6)  # tmin past the near root: the far root
    assert np.isinf(t[4])                       # tmax == t_near: strict interval, far root beyond
    assert np.isinf(t[5])                       # passes at distance 2.5 > r


@pytest.mark.parametrize("method", METHODS)
def test_strict_interval_at_exact_root(method):
    # Ray along the axis: roots exactly 3 and 7 in any precision.
    o, d = [[0, 0, 5]], [[0, 0, -1]]
    assert trace(o, d, [0, 0, 0], 2.0, np.float64, method, [3.0], [np.inf])[0, 0] == 7.0
    assert np.isinf(trace(o, d, [0, 0, 0], 2.0, np.float64, method, [0.0], [3.0])[0, 0])
    assert trace(o, d, [0, 0, 0], 2.0, np.float64, method, [0.0], [3.0 + 1e-12])[0, 0] == 3.0


def test_closest_tie_goes_to_lowest_index_and_nearest_wins():
    dt = np.float64
    o = np.array([[0, 0, 5.0], [0, 0, -5.0]])
    d = np.array([[0, 0, -1.0], [0, 0, 1.0]])
    centers = np.array([[0, 0, -3.0], [0, 0, 0.0], [0, 0, 0.0]])   # spheres 1 and 2 identical
    t, i = closest_sphere(o, d, np.zeros(2), np.full(2, np.inf), centers, np.ones(3), chunk=1)
    assert i.tolist() == [1, 0] and t.tolist() == [4.0, 1.0]
    t, i = closest_sphere(o[:1], d[:1], np.zeros(1), np.full(1, np.inf), centers[1:], np.ones(2))
    assert i.tolist() == [0]


def test_unknown_method_raises():
    with pytest.raises(ValueError, match="sphere method"):
        trace([[0, 0, 0]], [[0, 0, 1]], [0, 0, 5], 1.0, np.float64, "fast")


# --- hard case 1: small sphere far away -------------------------------------------------------
def case1(dt, method):
    h = np.linspace(0, 1.5, 2000)
    d = unit(np.stack([np.full_like(h, 1e5), h, 0 * h], 1))
    t = trace(np.zeros_like(d), d, [1e5, 0, 0], 1.0, dt, method)[:, 0]
    # Analytic (float64): t = C·d − sqrt(r² − |C×d|²), |C×d| = 1e5 |d_y| (no cancellation).
    t_exp = 1e5 * d[:, 0] - np.sqrt(np.maximum(1 - (1e5 * d[:, 1]) ** 2, 0))
    return h, t, t_exp


@pytest.mark.parametrize("dt", DTYPES)
def test_case1_small_far_sphere_robust(dt):
    h, t, t_exp = case1(dt, "robust")
    hit = np.isfinite(t)
    np.testing.assert_array_equal(hit, h < 1)        # nearest h to 1 is 3e-4 away: no rounding doubt
    # The robust.md bound: relative error below 1e-6 (float32 ulp is 6e-8; the f64 reference itself
    # cancels to ~1e-10 relative, far below 1e-6).
    assert np.max(np.abs(t[hit] - t_exp[hit]) / t_exp[hit]) < 1e-6


@pytest.mark.parametrize("method", ("algebraic", "geometric"))
def test_case1_naive_forms_fail_in_float32(method):
    h, t, _ = case1(np.float32, method)
    wrong_misses = np.isfinite(t) & (h >= 1)
    # robustness.md: "the naive b²−4ac form in float32 turns every miss into a hit here".
    assert wrong_misses.sum() == (h >= 1).sum()


# --- hard case 2: distant orthographic camera -------------------------------------------------
def case2(dt, method, z):
    g = np.linspace(-1.5, 1.5, 101)            # grid: |x²+y²−1| >= 1.9e-3, far above rounding
    X, Y = (a.ravel() for a in np.meshgrid(g, g))
    o = np.stack([X, Y, np.full_like(X, z)], 1)
    d = np.tile([0, 0, -1.0], (len(X), 1))
    t = trace(o, d, [0, 0, 0], 1.0, dt, method)[:, 0]
    return np.isfinite(t), X ** 2 + Y ** 2 < 1, t, z - np.sqrt(np.maximum(1 - X ** 2 - Y ** 2, 0))


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("z", (1e3, 1e5))
def test_case2_distant_ortho_silhouette_robust(dt, z):
    hit, expected, t, t_exp = case2(dt, "robust", z)
    np.testing.assert_array_equal(hit, expected)
    # Absolute error of t: a few ulps of z (ulp(1e5) = 7.8e-3 in float32).
    ulp = np.spacing(dt(z))
    assert np.max(np.abs(t[hit] - t_exp[hit])) <= 4 * ulp


@pytest.mark.parametrize("z, min_wrong", ((1e3, 0.005), (1e5, 0.3)))
def test_case2_algebraic_float32_misclassifies(z, min_wrong):
    hit, expected, _, _ = case2(np.float32, "algebraic", z)
    # robustness.md reports 2 % and 47 % on its grid; on this grid we measure 0.9 % and 66 %.
    assert (hit != expected).mean() > min_wrong


# --- hard case 3: origin just above a huge sphere ----------------------------------------------
def case3(dt, method):
    R = 1e3
    ang = np.radians(np.linspace(11, 74, 200))
    d = np.stack([np.cos(ang), 0 * ang, -np.sin(ang)], 1)
    o = np.tile([0, 0, 0.01], (200, 1))
    t = trace(o, d, [0, 0, -R], R, dt, method)[:, 0]
    # Closed form for the inputs as rounded to dt, evaluated in float64 with Press's stable root.
    f = o.astype(dt).astype(float) - [0, 0, -R]
    dd = d.astype(dt).astype(float)
    b = -(f * dd).sum(1)
    c = (f * f).sum(1) - R * R
    t_exp = c / (b + np.sqrt(b * b - c * (dd * dd).sum(1)))
    return np.abs(t - t_exp) / t_exp


@pytest.mark.parametrize("dt", DTYPES)
def test_case3_huge_sphere_near_origin_robust(dt):
    # robustness.md: relative error below 1e-5 in float32 (measured 5e-6); float64 to 1e-12.
    assert np.max(case3(dt, "robust")) < (1e-5 if dt == np.float32 else 1e-12)


@pytest.mark.parametrize("method", ("algebraic", "geometric"))
def test_case3_cancellation_of_naive_forms_float32(method):
    # −b + √Δ cancels: measured 3.8e-3 relative error, 700x the robust form's.
    assert np.max(case3(np.float32, method)) > 1e-4
