"""Spawned-origin offsets (raycast_core/reference/offset.py): each strategy's formula, and hard
case 7 of shared/docs/robustness.md (self-intersection sweep) through the ReferenceTracer."""
import numpy as np
import pytest

import raycast_core as rc
from raycast_core.reference.offset import offset_ray_origin

DTYPES = (np.float32, np.float64)


def one(p, err, n, w, strategy, dt, eps=1e-4):
    a = lambda v: np.asarray(v, dt).reshape(1, 3)
    return offset_ray_origin(a(p), a(err), a(n), a(w), strategy, eps)[0]


@pytest.mark.parametrize("dt", DTYPES)
def test_error_bounds_formula(dt):
    p, err = [1.0, 2.0, -3.0], [1e-6, 2e-6, 3e-6]
    n = np.array([0.6, 0.0, 0.8])
    o = one(p, err, n, [0, 0, 1], "error_bounds", dt)
    delta = 0.6e-6 + 0.8 * 3e-6
    naive = (np.asarray(p, dt) + (dt(delta) * n.astype(dt))).astype(dt)
    # x, z moved one more ulp in the offset direction; y (zero offset) untouched.
    assert o[0] == np.nextafter(naive[0], dt(np.inf)) and o[2] == np.nextafter(naive[2], dt(np.inf))
    assert o[1] == dt(2.0)
    o = one(p, err, n, [0, 0, -1], "error_bounds", dt)       # other side
    naive = (np.asarray(p, dt) - (dt(delta) * n.astype(dt))).astype(dt)
    assert o[0] == np.nextafter(naive[0], dt(-np.inf)) and o[2] == np.nextafter(naive[2], dt(-np.inf))


@pytest.mark.parametrize("dt", DTYPES)
def test_side_rule_w_dot_n_zero_goes_below(dt):
    # docs/core-api.md: s = +1 only if w·n > 0.
    o = one([0, 0, 0], [0, 0, 0], [0, 0, 1], [1, 0, 0], "fixed", dt, eps=0.5)
    assert o.tolist() == [0, 0, -0.5]


def test_ulp_formula_float32_and_float64():
    # n = +x: 256 ulps up for x=1 (bit pattern + 256), y = 0.01 < 1/32 gets n_y/65536 (n_y = 0).
    o = one([1.0, 0.01, -2.0], [0, 0, 0], [1, 0, 0], [1, 0, 0], "ulp", np.float32)
    assert o.view(np.int32)[0] - np.float32(1.0).view(np.int32) == 256
    assert o[1] == np.float32(0.01) and o[2] == np.float32(-2.0)
    n = np.array([0.0, 0.0, -1.0])           # negative component, negative p: magnitude grows
    o = one([0.0, 0.0, -2.0], [0, 0, 0], n, n, "ulp", np.float32)
    assert o.view(np.int32)[2] - np.float32(-2.0).view(np.int32) == 256 and o[2] < -2
    o = one([0.0, 0.0, 0.0], [0, 0, 0], [0, 0, 1], [0, 0, 1], "ulp", np.float32)
    assert o[2] == np.float32(1 / 65536)
    o = one([1.0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0], "ulp", np.float64)
    assert o.view(np.int64)[0] - np.float64(1.0).view(np.int64) == 256 * 2 ** 29


@pytest.mark.parametrize("dt", DTYPES)
def test_fixed_and_mitsuba_formulas(dt):
    o = one([1, 2, 3], [0, 0, 0], [0, 1, 0], [0, 1, 0], "fixed", dt, eps=1e-3)
    np.testing.assert_array_equal(o, np.asarray([1, 2 + 1e-3, 3], dt))
    o = one([1, -4, 3], [0, 0, 0], [0, 1, 0], [0, -1, 0], "mitsuba", dt)
    eps = 1500 * (2.0 ** -24 if dt == np.float32 else 2.0 ** -53)
    assert (2.0 ** -24) * 1500 == pytest.approx(8.94e-5, rel=1e-3)   # the doc's float32 value
    # 5 * eps: the offset as computed in dt; rtol 1e-6 covers its own rounding.
    assert float(o[1]) == pytest.approx(-4 - 5 * eps, rel=1e-6)


def test_unknown_strategy_raises():
    with pytest.raises(ValueError, match="offset strategy"):
        one([0, 0, 0], [0, 0, 0], [0, 0, 1], [0, 0, 1], "magic", np.float64)


# --- hard case 7: self-intersection sweep ------------------------------------------------------
def rehit_rate(kind, M, precision, strategy, seed=0, K=100, R=4):
    """Hit K random primitives at distance M from the origin, spawn R rays per hemisphere side
    from each hit, count re-hits of the source (for inward sphere rays: a hit before half the
    chord 2r|w·n|, i.e. not the far side)."""
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(K, 3))
    c *= M / np.linalg.norm(c, axis=1, keepdims=True)
    b = rc.SceneBuilder()
    b.add_material(rc.Material())
    b.add_object("o")
    rad = rng.uniform(0.5, 2, K)
    if kind == "triangle":
        V = np.concatenate([c + rng.normal(size=(K, 3)) for _ in range(3)])
        b.add_mesh(V, np.arange(3 * K).reshape(3, K).T)
        w = rng.dirichlet([1, 1, 1], K)
        target = w[:, :1] * V[:K] + w[:, 1:2] * V[K:2 * K] + w[:, 2:] * V[2 * K:]
    else:
        for i in range(K):
            if kind == "sphere":
                b.add_sphere(c[i] * (1 + 3 / M), rad[i])
            else:
                b.add_plane(c[i], rng.normal(size=3))
        target = c
    tr = rc.make_tracer(b.build(), rc.RenderSettings(backend="reference", precision=precision,
                                                     offset=strategy))
    d = target / np.linalg.norm(target, axis=1, keepdims=True)
    h = tr.intersect(np.zeros((K, 3)), d, np.zeros(K), np.full(K, np.inf))
    # pbrt-v4's conservative t > δt test drops far triangles seen nearly edge-on in float32:
    # δt ≈ 12 γ(5) M²/det, so at M = 1e4 (1e5) triangles with projected det < 0.04 (0.4) are
    # rejected: 2 % (11 %) of these primary rays miss, the C++ core identically. Count hits only.
    src = h.prim_id >= 0
    assert src.mean() >= 0.85
    ng = h.geom_normal.astype(float)
    ngf = np.where(((d * ng).sum(1) < 0)[:, None], ng, -ng)
    rehits = total = 0
    for side in (1, -1):
        for _ in range(R):
            w = rng.normal(size=(K, 3))
            w /= np.linalg.norm(w, axis=1, keepdims=True)
            w = np.where(((w * ngf).sum(1) * side < 0)[:, None], -w, w)
            o = offset_ray_origin(h.position, h.position_error, ngf.astype(tr.dtype),
                                  w.astype(tr.dtype), strategy, 1e-4)
            h2 = tr.intersect(o, w, np.zeros(K), np.full(K, np.inf))
            same = (h2.prim_id == h.prim_id) & src
            if kind == "sphere" and side == -1:
                same &= h2.t < -(w * ngf).sum(1) * rad[h.prim_id]
            rehits += int(same.sum())
            total += int(src.sum())
    return rehits / total


@pytest.mark.parametrize("precision", ("float32", "float64"))
@pytest.mark.parametrize("strategy", ("error_bounds", "ulp", "mitsuba"))
def test_case7_triangles_never_rehit(precision, strategy):
    for M in (1, 1e2, 1e3, 1e4, 1e5):
        assert rehit_rate("triangle", M, precision, strategy) == 0, M


@pytest.mark.parametrize("precision", ("float32", "float64"))
@pytest.mark.parametrize("kind", ("sphere", "plane"))
def test_case7_error_bounds_spheres_planes_never_rehit(precision, kind):
    for M in (1, 1e2, 1e3, 1e4, 1e5):
        assert rehit_rate(kind, M, precision, "error_bounds") == 0, M


@pytest.mark.parametrize("precision", ("float32", "float64"))
def test_zero_error_hit_points_on_axis_aligned_triangles_do_not_rehit(precision):
    # A floor in z = 0: every hit has position_error_z = 0, so the error-bound offset is 0 along z
    # and the spawned origin stays in the plane; the triangle test's t > δt rule must reject it.
    b = rc.SceneBuilder()
    b.add_material(rc.Material())
    b.add_object("floor")
    V = np.array([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0.0]])
    b.add_mesh(V, [[0, 1, 2], [0, 2, 3]])
    tr = rc.make_tracer(b.build(), rc.RenderSettings(backend="reference", precision=precision))
    rng = np.random.default_rng(3)
    n = 400
    p = np.column_stack([rng.uniform(-4, 4, (n, 2)), np.zeros(n)])
    w = rng.normal(size=(n, 3))
    w[:, 2] = np.abs(w[:, 2]) * 0.05 + 1e-3          # grazing upward rays: x or y dominant
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    h = tr.intersect(p + [0, 0, 1], np.tile([0, 0, -1.0], (n, 1)), np.zeros(n), np.full(n, np.inf))
    assert np.all(h.position_error[:, 2] == 0)
    o = offset_ray_origin(h.position, h.position_error, h.geom_normal, w.astype(tr.dtype))
    assert np.all(o[:, 2] == 0)                       # no offset at all along z
    assert not tr.occluded(o, w, np.zeros(n), np.full(n, np.inf)).any()


def test_case7_fixed_epsilon_fails_far_away_in_float32():
    # 1e-4 is below the float32 spacing past |p| ~ 1e3 (ulp(1e4) = 1e-3): measured 45 % re-hits at 1e4.
    assert rehit_rate("triangle", 1, "float32", "fixed") == 0
    assert rehit_rate("triangle", 1e4, "float32", "fixed") > 0.2
    assert rehit_rate("triangle", 1e5, "float32", "fixed") > 0.2
