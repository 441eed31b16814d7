"""The C++ core on its own: analytic cases of every intersection algorithm (float32 and float64),
the intersection hard cases of /work/shared/docs/robustness.md, tie-breaking, error bounds,
offsets and a closed-form shade (BVH, masks and thread counts: test_cpp_bvh.py).

Expected values come from closed forms or from float64 NumPy computations written here, never
from the C++ core itself.
"""
import numpy as np
import pytest

from core_helpers import (EPS, PRECISIONS, SPHERE_TESTS, TRI_TESTS, line_sphere_f64, quad_scene,
                          sphere_scene, tracer)
from raycast_core import Light, Material, SceneBuilder
from raycast_core import _core
from raycast_core.plan import EffectPlan


# -- analytic cases -------------------------------------------------------------------------
@pytest.mark.parametrize("prec", PRECISIONS)
@pytest.mark.parametrize("algo", SPHERE_TESTS)
def test_sphere_analytic(prec, algo):
    tr = tracer(sphere_scene((0, 0, 0), 1.0), precision=prec, sphere_test=algo)
    o = [[0, 0, 5], [0, 0, 0], [0, 0, 5], [0, 0, -5], [0.6, 0, 5], [0, 0, 5]]
    d = [[0, 0, -1], [1, 0, 0], [0, 0, 1], [0, 0, -1], [0, 0, -1], [0, 1, 0]]
    h = tr.intersect(o, d, 0, np.inf)
    # t: outside hit 4, inside from the centre 1, pointing away miss, behind miss, off-axis
    # 5 - sqrt(1 - 0.36) = 4.2, perpendicular miss. Tolerance: a few ulps of the t values (<= 5).
    exp_t = [4.0, 1.0, np.inf, np.inf, 4.2, np.inf]
    np.testing.assert_allclose(h.t, exp_t, rtol=8 * EPS[prec])
    assert h.prim_id.tolist() == [0, 0, -1, -1, 0, -1]
    np.testing.assert_allclose(h.geom_normal[0], [0, 0, 1], atol=4 * EPS[prec])
    np.testing.assert_allclose(h.geom_normal[4], [0.6, 0, 0.8], atol=8 * EPS[prec])
    np.testing.assert_array_equal(h.shading_normal[:2], h.geom_normal[:2])
    assert np.all(h.position[2] == 0) and np.all(h.bary == 0)
    assert h.t.dtype == np.dtype(prec) and h.position.dtype == np.dtype(prec)
    # Strict interval: tmax = 4 exactly excludes the hit at 4; tmin = 4 skips it to the far side (6).
    h2 = tr.intersect([[0, 0, 5]] * 2, [[0, 0, -1]] * 2, [0.0, 4.0], [4.0, np.inf])
    assert h2.prim_id[0] == -1 and h2.t[1] == pytest.approx(6.0, rel=8 * EPS[prec])


@pytest.mark.parametrize("prec", PRECISIONS)
def test_plane_analytic(prec):
    def add(b):
        b.add_plane((0, 0, -2), (0, 0, 1))
    tr = tracer(quad_scene(add), precision=prec)
    o = [[5, 5, 1], [5, 5, -4], [5, 5, 1], [5, 5, -4]]
    d = [[0, 0, -1], [0, 0, 1], [1, 0, 0], [0, 0, -1]]
    h = tr.intersect(o, d, 0, np.inf)
    # from above t=3, from below t=2 (both faces), parallel miss, pointing away miss.
    np.testing.assert_allclose(h.t, [3, 2, np.inf, np.inf], rtol=4 * EPS[prec])
    assert h.prim_id.tolist() == [2, 2, -1, -1]            # planes come after the 2 triangles
    np.testing.assert_array_equal(h.geom_normal[:2], [[0, 0, 1], [0, 0, 1]])   # as stored
    np.testing.assert_array_equal(h.position[0], [5, 5, -2])


@pytest.mark.parametrize("prec", PRECISIONS)
@pytest.mark.parametrize("algo", TRI_TESTS)
def test_triangle_analytic(prec, algo):
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("t")
    cn = np.array([[[0, 0, 1], [1, 0, 0], [0, 1, 0]]], float)
    b.add_mesh(np.array([(0, 0, 0), (1, 0, 0), (0, 1, 0)], float), [(0, 1, 2)], corner_normals=cn)
    tr = tracer(b.build(), precision=prec, triangle_test=algo)
    h = tr.intersect([[0.25, 0.5, 2], [0.6, 0.6, 2], [0.25, 0.5, -3]], [[0, 0, -1], [0, 0, -1], [0, 0, 1]],
                     0, np.inf)
    tol = 8 * EPS[prec]            # a handful of roundings on values of order 1
    np.testing.assert_allclose(h.t, [2, np.inf, 3], rtol=tol)
    np.testing.assert_allclose(h.bary[0], [0.25, 0.5], atol=tol)      # p = b0 p0 + b1 p1 + b2 p2
    np.testing.assert_allclose(h.bary[2], [0.25, 0.5], atol=tol)      # back face hit as well
    np.testing.assert_allclose(h.position[0], [0.25, 0.5, 0], atol=tol)
    np.testing.assert_allclose(h.geom_normal[0], [0, 0, 1], atol=tol)
    ns = 0.25 * np.array([0, 0, 1.0]) + 0.25 * np.array([1, 0, 0.0]) + 0.5 * np.array([0, 1, 0.0])
    np.testing.assert_allclose(h.shading_normal[0], ns / np.linalg.norm(ns), atol=tol)
    assert h.prim_id.tolist() == [0, -1, 0]


@pytest.mark.parametrize("prec", PRECISIONS)
@pytest.mark.parametrize("algo", TRI_TESTS)
def test_exact_seam_hit(prec, algo):
    """robustness.md case 5: a ray through the shared diagonal hits at t = 1 (lowest id on ties)."""
    tr = tracer(quad_scene(), precision=prec, triangle_test=algo)
    h = tr.intersect([[0, 0, 1]], [[0, 0, -1]], 0, np.inf)
    assert h.t[0] == 1.0
    if algo == "watertight":
        assert h.prim_id[0] == 0   # both triangles contain (0,0): the tie goes to the smaller id


@pytest.mark.parametrize("prec", PRECISIONS)
@pytest.mark.parametrize("algo", TRI_TESTS)
def test_ray_in_triangle_plane(prec, algo):
    """robustness.md case 6: no hit, and no NaN anywhere in the outputs."""
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("t")
    b.add_mesh(np.array([(0, 0, 0), (1, 0, 0), (0, 1, 0)], float), [(0, 1, 2)])
    tr = tracer(b.build(), precision=prec, triangle_test=algo)
    h = tr.intersect([[-1, 0.5, 0]], [[1, 0, 0]], 0, np.inf)
    assert h.prim_id[0] == -1
    for a in h:
        assert not np.any(np.isnan(a))


def test_ties_go_to_smallest_prim_id():
    """60 copies of one quad, shuffled into the BVH: the hit is always triangle 0 or 1."""
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("q")
    v = np.array([(-1, -1, 0), (-1, 1, 0), (1, 1, 0), (1, -1, 0)], float)
    for _ in range(30):
        b.add_mesh(v, [(0, 1, 2), (2, 3, 0)])
    tr = tracer(b.build(), precision="float32")
    rng = np.random.default_rng(5)
    n = 500
    o = np.c_[rng.uniform(-0.9, 0.9, (n, 2)), np.full(n, 3.0)]
    h = tr.intersect(o, np.tile([0, 0, -1.0], (n, 1)), 0, np.inf)
    above = o[:, 1] > o[:, 0]      # triangle 0 = (-1,-1),(-1,1),(1,1) covers y > x
    assert np.all(h.prim_id[above] == 0) and np.all(h.prim_id[~above] == 1)


# -- robustness.md hard cases -----------------------------------------------------------------
def test_small_far_sphere():
    """Case 1: unit sphere at (1e5,0,0), rays towards (1e5,h,0): hit iff h < 1, rel. t error < 1e-6."""
    c = np.array([1e5, 0, 0])
    h_ = np.linspace(0, 1.5, 2000)
    d = np.c_[np.full(2000, 1e5), h_, np.zeros(2000)]
    d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
    o = np.zeros((2000, 3), np.float32)
    hit_exp, t_exp, disc = line_sphere_f64(o, d, c, 1.0)
    sure = np.abs(disc) > 1e-5     # float32 rounding of d moves the line by ~1e-7*|h|: skip that band
    assert sure.sum() > 1990
    res = tracer(sphere_scene(c, 1.0), precision="float32").intersect(o, d, 0, np.inf)
    np.testing.assert_array_equal(res.prim_id[sure] >= 0, hit_exp[sure])
    hit = hit_exp & sure
    assert np.max(np.abs(res.t[hit] / t_exp[hit] - 1)) < 1e-6
    # The seed's algebraic form fails here in float32 (what the case is for): b^2 - 4c rounds to 0,
    # so every hit reports the tangent distance 1e5. (Its false hits for h > 1 are culled by the
    # BVH box, so they do not show in this setup.)
    naive = tracer(sphere_scene(c, 1.0), precision="float32", sphere_test="algebraic").intersect(o, d, 0, np.inf)
    assert np.max(np.abs(naive.t[hit] / t_exp[hit] - 1)) > 1e-6


@pytest.mark.parametrize("z", [1e3, 1e5])
def test_distant_orthographic(z):
    """Case 2: the silhouette of a unit sphere does not depend on the camera distance."""
    g = np.linspace(-1.2, 1.2, 61, dtype=np.float32)
    x, y = np.meshgrid(g, g)
    o = np.c_[x.ravel(), y.ravel(), np.full(x.size, z)].astype(np.float32)
    d = np.tile(np.float32([0, 0, -1]), (x.size, 1))
    r2 = x.ravel().astype(np.float64) ** 2 + y.ravel().astype(np.float64) ** 2
    sure = np.abs(r2 - 1) > 1e-5   # grid points within float32 rounding of the silhouette are skipped
    res = tracer(sphere_scene((0, 0, 0), 1.0), precision="float32").intersect(o, d, 0, np.inf)
    np.testing.assert_array_equal(res.prim_id[sure] >= 0, r2[sure] < 1)


def test_origin_above_huge_sphere():
    """Case 3: R = 1e3 sphere, origin 0.01 above it, rays 11-74 deg down: rel. t error < 1e-5."""
    R = 1e3
    c = np.array([0, 0, -R])
    rng = np.random.default_rng(3)
    n = 2000
    elev = np.radians(rng.uniform(11, 74, n))
    az = rng.uniform(0, 2 * np.pi, n)
    d = np.c_[np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), -np.sin(elev)].astype(np.float32)
    o = np.tile(np.float32([0, 0, 0.01]), (n, 1))
    hit_exp, t_exp, _ = line_sphere_f64(o, d, c, R)
    assert hit_exp.all()
    res = tracer(sphere_scene(c, R), precision="float32").intersect(o, d, 0, np.inf)
    assert (res.prim_id == 0).all()
    assert np.max(np.abs(res.t / t_exp - 1)) < 1e-5


def _seam_rays(rng, n):
    """Random unit quads (as 2 triangles sharing p0-p2) and float32 rays through diagonal points."""
    quads = []
    o_all, d_all = [], []
    for _ in range(n):
        c = rng.uniform(-10, 10, 3)
        u = rng.normal(size=3); u /= np.linalg.norm(u)
        v = np.cross(u, rng.normal(size=3)); v /= np.linalg.norm(v)
        nrm = np.cross(u, v)
        p = np.array([c - 0.5 * u - 0.5 * v, c + 0.5 * u - 0.5 * v, c + 0.5 * u + 0.5 * v, c - 0.5 * u + 0.5 * v])
        p = p.astype(np.float32).astype(np.float64)
        quads.append(p)
        s = rng.uniform(0.05, 0.95)
        target = (p[0] + s * (p[2] - p[0])).astype(np.float32).astype(np.float64)
        while True:   # >= 17 degrees off the plane
            w = rng.normal(size=3); w /= np.linalg.norm(w)
            if abs(w @ nrm) >= np.sin(np.radians(17)):
                break
        o_all.append(target - 3.0 * w)
        d_all.append(w)
    return quads, np.array(o_all, np.float32), np.array(d_all, np.float32)


@pytest.mark.parametrize("prec", PRECISIONS)
def test_shared_edge_seam_watertight(prec):
    """Case 4: rays at float32 points of a shared edge never pass between the two triangles."""
    rng = np.random.default_rng(4)
    leaks = {}
    for algo in TRI_TESTS:
        nleak = 0
        for rep in range(4):
            quads, o, d = _seam_rays(rng, 500)
            b = SceneBuilder()
            b.add_material(Material())
            b.add_object("q")
            for i, p in enumerate(quads):
                b.add_mesh(p, [(0, 1, 2), (2, 3, 0)])
            # one quad per ray, so each ray must hit its own quad (quads are far apart only
            # statistically: count a hit on any quad)
            h = tracer(b.build(), precision=prec, triangle_test=algo).intersect(o, d, 0, np.inf)
            nleak += int(np.sum(h.prim_id < 0))
        leaks[algo] = nleak
    assert leaks["watertight"] == 0
    if prec == "float32":
        assert leaks["moller_trumbore"] > 0    # the case does discriminate


@pytest.mark.parametrize("M", [1.0, 1e2, 1e3, 1e4, 1e5])
def test_self_intersection_sweep(M):
    """Case 7: hemisphere rays spawned (error_bounds offset) from hit points never re-hit the source."""
    rng = np.random.default_rng(int(M))
    k = 100
    dirs = rng.normal(size=(k, 3)); dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("t")
    for i in range(k):
        c = dirs[i] * M
        tri = c + rng.uniform(-0.5, 0.5, (3, 3)) * max(1.0, M * 1e-3)
        b.add_mesh(tri, [(0, 1, 2)])
    sc = b.build()
    cent = sc.positions.reshape(k, 3, 3).mean(1)
    d0 = cent / np.linalg.norm(cent, axis=1, keepdims=True)
    tr = tracer(sc, precision="float32")
    h = tr.intersect(np.zeros((k, 3)), d0, 0, np.inf)
    ok = h.prim_id >= 0
    assert ok.sum() > 90
    src = h.prim_id[ok]
    p, pe, ng = h.position[ok], h.position_error[ok], h.geom_normal[ok]
    m = 32
    w = rng.normal(size=(ok.sum(), m, 3)).astype(np.float32)
    w /= np.linalg.norm(w, axis=2, keepdims=True)
    rep = lambda a: np.repeat(a, m, axis=0)
    P, PE, NG, W = rep(p), rep(pe), rep(ng), w.reshape(-1, 3)
    o = _core.offset_ray_origin32(P, PE, NG, W, 0, 0.0)
    hh = tr.intersect(o, W, 0, np.inf)
    assert np.sum(hh.prim_id == rep(src)) == 0


def test_axis_aligned_ray_on_box_face():
    """Case 8: d_y = 0 with o_y on the box face y = 0 (0*inf = NaN in the slab test) still hits."""
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("w")
    v = np.array([(5, 0, -1), (5, 0, 1), (5, 2, 1), (5, 2, -1)], float)
    b.add_mesh(v, [(0, 1, 2), (2, 3, 0)])
    for prec in PRECISIONS:
        h = tracer(b.build(), precision=prec).intersect([[0, 0, 0]], [[1, 0, 0]], 0, np.inf)
        assert h.t[0] == 5.0 and h.prim_id[0] == 0


@pytest.mark.parametrize("prec", PRECISIONS)
def test_nonfinite_rays_miss_without_poisoning(prec):
    def add(b):
        b.add_sphere((0, 0, 3), 1.0)
        b.add_plane((0, 0, -2), (0, 0, 1))
    tr = tracer(quad_scene(add), precision=prec)
    rng = np.random.default_rng(8)
    n = 600
    o = np.c_[rng.uniform(-1, 1, (n, 2)), np.full(n, 6.0)]
    d = np.tile([0, 0, -1.0], (n, 1))
    clean = tr.intersect(o, d, 0, np.inf)
    bad = rng.random(n) < 0.3
    o2, d2 = o.copy(), d.copy()
    t0, t1 = np.zeros(n), np.full(n, np.inf)
    kinds = rng.integers(0, 4, n)
    o2[bad & (kinds == 0), 0] = np.nan
    d2[bad & (kinds == 1), 2] = np.inf
    t0[bad & (kinds == 2)] = np.nan
    t1[bad & (kinds == 3)] = np.nan
    res = tr.intersect(o2, d2, t0, t1)
    assert np.all(res.prim_id[bad] == -1) and np.all(np.isinf(res.t[bad]))
    for a, b_ in zip(res, clean):
        np.testing.assert_array_equal(a[~bad], b_[~bad])
    assert not np.any(tr.occluded(o2, d2, t0, t1)[bad])


# -- hit records: error bounds ------------------------------------------------------------------
@pytest.mark.parametrize("prec", PRECISIONS)
def test_position_error_bounds_contain_surface(prec):
    """The surface passes within |n|.p_err of every reported point (what offsets rely on)."""
    rng = np.random.default_rng(11)
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("o")
    for _ in range(20):
        c = rng.uniform(-1e3, 1e3, 3)
        b.add_mesh(c + rng.uniform(-50, 50, (3, 3)), [(0, 1, 2)])
        b.add_sphere(rng.uniform(-1e3, 1e3, 3), rng.uniform(1, 100))
    b.add_plane(rng.uniform(-1e3, 1e3, 3), rng.normal(size=3))
    sc = b.build()
    tr = tracer(sc, precision=prec)
    n = 4000
    targets = np.concatenate([sc.positions.reshape(-1, 3, 3).mean(1), sc.sphere_center])
    tg = targets[rng.integers(0, len(targets), n)] + rng.normal(size=(n, 3)) * 20
    o = rng.uniform(-3e3, 3e3, (n, 3))
    d = tg - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    h = tr.intersect(o, d, 0, np.inf)
    assert h.hit.sum() > n // 2
    T, S = sc.num_triangles, sc.num_spheres
    for i in np.nonzero(h.hit)[0]:
        pid, p = h.prim_id[i], h.position[i].astype(np.float64)
        ng = h.geom_normal[i].astype(np.float64)
        bound = np.abs(ng) @ h.position_error[i].astype(np.float64)
        if pid < T:
            q = sc.positions[sc.triangles[pid]].astype(prec).astype(np.float64)
            nn = np.cross(q[1] - q[0], q[2] - q[0]); nn /= np.linalg.norm(nn)
            dist = abs((p - q[0]) @ nn)
        elif pid < T + S:
            c = sc.sphere_center[pid - T].astype(prec).astype(np.float64)
            r = float(np.asarray(sc.sphere_radius[pid - T], prec))
            dist = abs(np.linalg.norm(p - c) - r)
        else:
            q = sc.plane_point[0].astype(prec).astype(np.float64)
            nn = sc.plane_normal[0].astype(prec).astype(np.float64)
            dist = abs((p - q) @ nn) / np.linalg.norm(nn)
        # The stored (rounded) geometry vs. its exact form adds a few ulps: 2 ulps of |q| slack.
        slack = 4 * EPS[prec] * np.max(np.abs(p))
        assert dist <= bound + slack, (i, pid, dist, bound)


@pytest.mark.parametrize("prec", PRECISIONS)
def test_offset_strategies(prec):
    p = np.array([[1.0, 2.0, 3.0], [0.01, -5e3, 1e5]], prec)
    pe = np.array([[1e-6, 1e-6, 1e-6], [1e-3, 1e-3, 1e-3]], prec)
    n = np.array([[0, 0, 1.0], [0, -0.6, 0.8]], prec)
    w = np.array([[0, 0, -1.0], [0, -0.6, 0.8]], prec)           # first below, second above
    off = _core.offset_ray_origin32 if prec == "float32" else _core.offset_ray_origin64
    s = np.array([-1.0, 1.0])[:, None]
    # error_bounds: delta = |n|.p_err, plus one ulp outward on moved components.
    eb = off(p, pe, n, w, 0, 0.0).astype(np.float64)
    delta = np.sum(np.abs(n.astype(np.float64)) * pe.astype(np.float64), 1)[:, None]
    moved = (eb - p.astype(np.float64)) * s * n.astype(np.float64)
    # The offset s*delta*n_i is formed in the tracer precision: one rounding of the product can
    # shrink it by a relative ulp (<= 2^-23 in float32), so compare with a 0.1 % margin, far above
    # that rounding and far below the extra outward ulp the strategy then adds.
    assert np.all(moved[n != 0] >= (delta * n.astype(np.float64) ** 2)[n != 0] * 0.999)
    np.testing.assert_array_equal(eb[n == 0], p.astype(np.float64)[n == 0])
    # fixed: exactly p + s eps n (up to the one rounding of the sum).
    fx = off(p, pe, n, w, 2, 0.5).astype(np.float64)
    np.testing.assert_allclose(fx, p + s * 0.5 * n, rtol=2 * EPS[prec])
    # mitsuba: (1 + max|p|) * 1500 eps along s n.
    mi = off(p, pe, n, w, 3, 0.0).astype(np.float64)
    scale = (1 + np.max(np.abs(p.astype(np.float64)), 1, keepdims=True)) * 1500 * EPS[prec]
    # p + s*scale*n is three roundings (scale, product, sum) in the tracer precision: 4 eps covers them.
    np.testing.assert_allclose(mi, p + s * scale * n, rtol=4 * EPS[prec], atol=0)
    # ulp: component 0.01 < 1/32 uses the float_scale branch; the others move by int(256 n) ulps.
    ul = off(p, pe, n, w, 1, 0.0)
    assert ul[1, 0] == np.asarray(0.01, prec)                     # n_x = 0: unchanged
    scale_bits = 256 if prec == "float32" else 256 * 2**29
    ib = np.dtype("int32" if prec == "float32" else "int64")
    bits = lambda x: np.asarray(x, prec).view(ib).astype(np.int64)
    assert bits(ul[1, 2]) - bits(p[1, 2]) == int(scale_bits * 0.8 if prec == "float32" else
                                                   np.int64(scale_bits * np.float64(np.asarray(0.8, prec))))
    assert bits(ul[0, 2]) - bits(p[0, 2]) == -scale_bits


def test_shade_simple_lambert_closed_form():
    """One quad, one point light straight above: L = color/pi * I/d^2 * cos (closed form)."""
    def add(b):
        b.add_light(Light("point", position=(0, 0, 2), radiance=(8, 4, 2)))
    sc = quad_scene(add)
    plan = EffectPlan(True, np.array([True]), False, False, 0)
    for prec in PRECISIONS:
        r = tracer(sc, precision=prec).shade([[0, 0.5, 1], [5, 5, 1]], [[0, 0, -1]] * 2, 0, np.inf, plan)
        dist2 = 0.25 + 4
        cos = 2 / np.sqrt(dist2)
        exp = 0.8 / np.pi * np.array([8, 4, 2]) / dist2 * cos
        np.testing.assert_allclose(r.radiance[0], exp, rtol=1e-6)   # float32 output rounding
        np.testing.assert_array_equal(r.radiance[1], [0, 0, 0])     # miss: world colour (black)
        assert r.hit.tolist() == [True, False] and r.t[0] == 1.0
        np.testing.assert_array_equal(r.normal[0], [0, 0, 1])       # face-forwarded towards the ray
        assert r.counts == {"camera": 2, "shadow": 1, "reflection": 0, "refraction": 0}


def test_benchmark_tiny_runs(capsys):
    """benchmarks/primary_rays.py --tiny finishes and prints a row per configuration."""
    import importlib.util
    import pathlib
    path = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "primary_rays.py"
    spec = importlib.util.spec_from_file_location("primary_rays", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--tiny", "--sizes", "1000", "--reference-max", "0"]) == 0
    out = capsys.readouterr().out
    rows = [l for l in out.splitlines() if l.strip().startswith("960")]
    assert len(rows) == 8     # 2 precisions x 2 triangle tests x 2 thread counts
    assert all(float(r.split()[-2]) > 0 for r in rows)
