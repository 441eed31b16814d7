"""Invariants of the tracer as seeded hypothesis property tests (C++ core; the reference where cheap).

* hits lie on the surface within the stated error bound (position_error);
* no secondary ray (default offset, error_bounds) re-hits its own surface, scales 1e-3..1e6,
  distances from the origin up to 1e6;
* closed tessellated meshes are watertight: no ray from inside escapes;
* results do not depend on the thread count or on the order of the primitives;
* translating scene and camera together changes the image by less than a derived bound.
"""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from raycast_core import Light, Material, RenderSettings, SceneBuilder
from raycast_core import _core
from raycast_core.backends import make_tracer
from raycast_core.plan import EffectPlan

EPS = {"float32": 2.0**-24, "float64": 2.0**-53}
SET = settings(derandomize=True, max_examples=12, deadline=None)
prec_st = st.sampled_from(["float32", "float64"])
scale_st = st.sampled_from([1e-3, 1e-1, 1.0, 1e2, 1e4, 1e6])
dist_st = st.sampled_from([0.0, 1.0, 1e3, 1e5, 1e6])


def _rays(tr, o, d, tmin=0.0):
    dt = tr.dtype
    o = np.asarray(o, dt)
    n = len(o)
    return tr.intersect(o, np.asarray(d, dt), np.full(n, tmin, dt), np.full(n, np.inf, dt))


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _soup(rng, k, scale, dist):
    """k random triangles of size ~scale around a centre at distance dist, plus their builder."""
    centre = _unit(rng.normal(size=3)) * dist
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("soup")
    for _ in range(k):
        c = centre + rng.uniform(-4, 4, 3) * scale
        b.add_mesh(c + rng.uniform(-0.5, 0.5, (3, 3)) * scale, [(0, 1, 2)])
    return b, centre


def _aim(rng, sc, centre, scale, dtype):
    """One ray per triangle from outside the soup towards a random interior point."""
    P = sc.positions[sc.triangles].astype(dtype).astype(np.float64)
    w = rng.dirichlet([2, 2, 2], len(P))
    target = np.einsum("nk,nki->ni", w, P)
    o = target - _unit(rng.normal(size=target.shape)) * 12 * scale
    return o, _unit(target - o)


@SET
@given(prec=prec_st, scale=scale_st, dist=dist_st, seed=st.integers(0, 2**16))
def test_hits_within_error_bound(prec, scale, dist, seed):
    """Triangle: the exact point of the returned barycentrics on the rounded vertices lies in
    position ± position_error. Sphere: the box position ± position_error meets the sphere."""
    rng = np.random.default_rng(seed)
    b, centre = _soup(rng, 30, scale, dist)
    b.add_sphere(centre + 10 * scale, scale)
    sc = b.build()
    tr = make_tracer(sc, RenderSettings(precision=prec))
    o, d = _aim(rng, sc, centre, scale, prec)
    h = _rays(tr, o, d)
    tri = (h.prim_id >= 0) & (h.prim_id < sc.num_triangles)
    P = sc.positions[sc.triangles].astype(prec)
    from fractions import Fraction as Fr
    for i in np.nonzero(tri)[0][:10]:        # exact rational arithmetic, a few rays per example
        b1, b2 = (Fr(float(x)) for x in h.bary[i])
        p0, p1, p2 = (P[h.prim_id[i], k] for k in range(3))
        for c in range(3):
            exact = (1 - b1 - b2) * Fr(float(p0[c])) + b1 * Fr(float(p1[c])) + b2 * Fr(float(p2[c]))
            assert abs(Fr(float(h.position[i, c])) - exact) <= Fr(float(h.position_error[i, c]))
    cs = (centre + 10 * scale).astype(prec).astype(np.float64)
    r = float(np.float64(np.asarray(scale, prec)))
    aims = np.tile(cs, (50, 1)) + _unit(rng.normal(size=(50, 3))) * 0.9 * r
    so = aims - _unit(rng.normal(size=(50, 3))) * 12 * scale
    hs = _rays(tr, so, _unit(aims - so))
    on = hs.prim_id == sc.num_triangles
    lo = hs.position[on].astype(np.float64) - hs.position_error[on]
    hi = hs.position[on].astype(np.float64) + hs.position_error[on]
    near = np.linalg.norm(np.clip(cs, lo, hi) - cs, axis=1)
    far = np.linalg.norm(np.maximum(np.abs(lo - cs), np.abs(hi - cs)), axis=1)
    # The float64 evaluation of the check itself rounds by ~1e-16 relative to |c| + r.
    slack = 4e-16 * (np.abs(cs).max() + r)
    assert np.all(near <= r + slack) and np.all(far >= r - slack)


@SET
@given(prec=prec_st, scale=scale_st, dist=dist_st, seed=st.integers(0, 2**16))
def test_no_self_intersection(prec, scale, dist, seed):
    """Spawned rays (error_bounds offset) in random directions never re-hit the source triangle;
    rays leaving a sphere outwards never re-hit it, inwards they hit its far side (t ≈ 2r|cos|)."""
    rng = np.random.default_rng(seed)
    b, centre = _soup(rng, 40, scale, dist)
    sc_c = centre + 10 * scale
    b.add_sphere(sc_c, scale)
    sc = b.build()
    tr = make_tracer(sc, RenderSettings(precision=prec))
    o, d = _aim(rng, sc, centre, scale, prec)
    ps = np.tile(sc_c, (40, 1)) + _unit(rng.normal(size=(40, 3))) * 0.9 * scale
    os_ = ps - _unit(rng.normal(size=(40, 3))) * 12 * scale
    o, d = np.r_[o, os_], np.r_[d, _unit(ps - os_)]
    h = _rays(tr, o, d)
    ok = h.prim_id >= 0
    m = 16
    rep = lambda a: np.repeat(a[ok], m, axis=0)
    w = _unit(rng.normal(size=(ok.sum() * m, 3))).astype(prec)
    off = _core.offset_ray_origin32 if prec == "float32" else _core.offset_ray_origin64
    ng = rep(h.geom_normal)
    so = off(rep(h.position), rep(h.position_error), ng, w, 0, 0.0)
    hh = _rays(tr, so, w)
    src = rep(h.prim_id)
    tri = src < sc.num_triangles
    assert not np.any(tri & (hh.prim_id == src))
    cosn = np.sum(w.astype(np.float64) * ng, axis=1)
    sph = ~tri
    assert not np.any(sph & (cosn > 0) & (hh.prim_id == src))
    inward = sph & (cosn < -0.1)
    r = np.float64(np.asarray(scale, prec))
    # The chord is checked only for spheres larger than 2e4 ulps of their distance (a sphere of
    # 1e-3 at 1e6 is 1/60 ulp in float32); the hit point then sits within ~1e-4 r of the rounded
    # sphere, so rtol 1e-2 on t = 2r|cos| (|cos| >= 0.1) leaves a factor of 10.
    big = r > 1e4 * EPS[prec] * (dist + r) * 2
    if big:
        assert np.all(hh.prim_id[inward] == src[inward])
        np.testing.assert_allclose(hh.t[inward], 2 * r * np.abs(cosn[inward]), rtol=1e-2)


def _uv_sphere(n_lat, n_lon, r, c):
    v = [(0, 0, r), (0, 0, -r)]
    for i in range(1, n_lat):
        th = math.pi * i / n_lat
        for j in range(n_lon):
            ph = 2 * math.pi * j / n_lon
            v.append((r * math.sin(th) * math.cos(ph), r * math.sin(th) * math.sin(ph), r * math.cos(th)))
    idx = lambda i, j: 2 + (i - 1) * n_lon + j % n_lon
    f = []
    for j in range(n_lon):
        f.append((0, idx(1, j), idx(1, j + 1)))
        f.append((1, idx(n_lat - 1, j + 1), idx(n_lat - 1, j)))
        for i in range(1, n_lat - 1):
            f += [(idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)), (idx(i, j), idx(i + 1, j + 1), idx(i, j + 1))]
    return np.array(v) + c, f


def _box(h, c):
    v = np.array([(x, y, z) for x in (-h, h) for y in (-h, h) for z in (-h, h)]) + c
    f = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1), (2, 3, 7), (2, 7, 6),
         (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return v, f


@SET
@given(prec=prec_st, scale=scale_st, dist=dist_st, shape=st.sampled_from(["sphere", "box"]),
       backend=st.sampled_from(["cpp", "reference"]), seed=st.integers(0, 2**16))
def test_closed_mesh_watertight(prec, scale, dist, shape, backend, seed):
    """Rays from random points well inside a closed tessellated sphere or box all hit it."""
    rng = np.random.default_rng(seed)
    c = _unit(rng.normal(size=3)) * dist
    v, f = _uv_sphere(12, 24, scale, c) if shape == "sphere" else _box(scale, c)
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("closed")
    b.add_mesh(v, f)
    tr = make_tracer(b.build(), RenderSettings(precision=prec, backend=backend))
    n = 3000 if backend == "cpp" else 400
    # Origins within half the inradius (the 12x24 sphere's faces are >= 0.96 r from the centre),
    # and more than 1e3 ulps of |c| from the centre's rounding: at dist 1e6 in float32 the ulp is
    # 0.06, so tiny meshes far out are not representable and are skipped.
    if scale < 1e3 * EPS[prec] * (dist + scale) * 8:
        return
    o = c + rng.uniform(-0.4, 0.4, (n, 3)) * scale
    d = _unit(rng.normal(size=(n, 3)))
    d[: n // 10] = np.round(d[: n // 10])                  # axis-aligned and diagonal directions
    d[: n // 10][np.all(d[: n // 10] == 0, axis=1)] = (0, 0, 1)
    d = _unit(d)
    h = _rays(tr, o, d)
    assert np.all(h.prim_id >= 0), f"{np.sum(h.prim_id < 0)} of {n} rays escaped"


@SET
@given(prec=prec_st, scale=scale_st, dist=dist_st, seed=st.integers(0, 2**16))
def test_threads_and_primitive_order(prec, scale, dist, seed):
    """Same rays, threads 1 vs 2, and a permuted triangle order: identical t and hit/miss; prim ids
    map through the permutation (the soup has no shared edges, so exact ties do not occur)."""
    rng = np.random.default_rng(seed)
    k = 200
    b, centre = _soup(rng, k, scale, dist)
    sc = b.build()
    o, d = _aim(rng, sc, centre, scale, prec)
    o = np.r_[o, o + rng.normal(size=o.shape) * scale]
    d = np.r_[d, d]
    tr = make_tracer(sc, RenderSettings(precision=prec, threads=1))
    h1 = _rays(tr, o, d)
    tr.threads = 2
    h2 = _rays(tr, o, d)
    for a, c in zip(h1, h2):
        np.testing.assert_array_equal(a, c)
    perm = rng.permutation(sc.num_triangles)
    b2 = SceneBuilder()
    b2.add_material(Material())
    b2.add_object("soup")
    tris = sc.positions[sc.triangles]
    for j in perm:
        b2.add_mesh(tris[j], [(0, 1, 2)])
    hp = _rays(make_tracer(b2.build(), RenderSettings(precision=prec)), o, d)
    np.testing.assert_array_equal(hp.t, h1.t)
    mapped = np.where(hp.prim_id >= 0, perm[np.maximum(hp.prim_id, 0)], -1)
    np.testing.assert_array_equal(mapped, h1.prim_id)


def _translated_image(prec, T):
    b = SceneBuilder()
    b.add_material(Material(color=(0.8, 0.8, 0.8), phong=(0.2, 0.2, 0.2), phong_exponent=20))
    b.add_object("o")
    b.add_sphere(np.array([0.0, 0.0, 1.0]) + T, 1.0)
    v, f = _box(0.5, np.array([2.0, 0.5, 0.5]) + T)
    b.add_mesh(v, f)
    b.add_plane(np.array([0.0, 0.0, 0.0]) + T, (0, 0, 1))
    b.add_light(Light(kind="point", position=tuple(np.array([3.0, -3.0, 6.0]) + T), radiance=(60, 60, 60)))
    tr = make_tracer(b.build(), RenderSettings(precision=prec))
    g = np.linspace(-0.5, 0.5, 48)
    x, y = np.meshgrid(g, g)
    cam = np.array([0.5, -7.0, 2.0])
    d = _unit(np.c_[x.ravel(), np.ones(x.size), y.ravel() * 0.8 - 0.15])
    o = np.tile(cam + T, (len(d), 1))
    plan = EffectPlan(shadows=True, shadow_lights=np.array([True]), reflection=False, refraction=False,
                      max_depth=0)
    n = len(d)
    return tr.shade(o.astype(prec), d.astype(prec), np.zeros(n, prec), np.full(n, np.inf, prec), plan)


@settings(derandomize=True, max_examples=6, deadline=None)
@given(prec=prec_st, mag=st.sampled_from([1.0, 1e2, 1e3, 1e4]), seed=st.integers(0, 2**16))
def test_translation_invariance(prec, mag, seed):
    """Image of a scene of size L ~ 1..8 translated by T (with the camera) vs untranslated.

    Bound: every position (vertices, centre, light, camera, hit points) moves by δp <= 4 ε (|T| + L)
    through the roundings of T + x and the hit-point reconstruction. Radiance depends on positions
    through the normal (cross products of edges >= L/8 = 1/8, or (p − c)/r with r = 1: direction
    change <= 16 δp), cos terms (<= 16 δp each, two of them), 1/dist² (dist >= 1: <= 2 δp) and the
    Phong lobe (exponent 20 times the half-vector change 16 δp): |ΔL| <= (16·2 + 2 + 20·16) δp
    ~ 360 δp relative to the lit radiance, so |ΔL| <= 360 · 4 ε (|T| + 8) · L_max worst case.
    Measured: |ΔL| <= 1.4 ε (|T| + 8) L_max (float32, |T| = 1e4); the assertion uses 16 ε (|T| + 8)
    L_max, ~10x the measurement and ~100x below the worst case, so a regression shows. Pixels whose
    hit/miss or shadow status flips (silhouettes and shadow edges, within δp/(pixel size) of an
    edge) may exceed it; they must stay under 2 % of the image (measured: none)."""
    rng = np.random.default_rng(seed)
    T = _unit(rng.normal(size=3)) * mag
    a = _translated_image(prec, np.zeros(3))
    b = _translated_image(prec, T)
    La, Lb = a.radiance.astype(np.float64), b.radiance.astype(np.float64)
    Lmax = La.max()
    bound = 16 * EPS[prec] * (mag + 8) * Lmax + 1e-6 * Lmax   # 1e-6: float32 radiance output
    diff = np.abs(La - Lb).max(axis=1)
    flipped = (a.hit != b.hit) | (diff > bound)
    assert flipped.mean() <= 0.02, (flipped.mean(), diff.max(), bound)
