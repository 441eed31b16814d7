"""The hard cases of /work/shared/docs/robustness.md as one table: case x setting x backend x precision.

Each ``case_*`` function runs one hard case with one setting on one backend ('cpp' or 'reference')
in one precision and returns (passed, detail). ``EXPECTED`` says which combinations must pass and
which must fail: the robust settings (watertight, robust sphere, error_bounds offsets) pass
everything; the non-robust ones (algebraic/geometric sphere, Möller–Trumbore, fixed epsilon) are
shown to fail what they are known to fail (the case discriminates), and ulp/mitsuba offsets are
recorded as measured. ``python tests/test_robustness_cases.py`` prints the whole table.

Expected values come from closed forms or from float64 computations written here (on the float32
inputs where the tracer runs in float32), never from the tracer under test.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from core_helpers import EPS, PRECISIONS, line_sphere_f64
from raycast_core import Material, RenderSettings, SceneBuilder
from raycast_core.backends import make_tracer
from raycast_core.plan import EffectPlan
from raycast_core.reference.offset import offset_ray_origin
from raycast_core.reference.triangle import triangle_t

BACKENDS = ("cpp", "reference")


def _tracer(scene, backend, prec, **kw):
    return make_tracer(scene, RenderSettings(backend=backend, precision=prec, **kw))


def _isect(tr, o, d, tmin=0.0, tmax=np.inf):
    dt = tr.dtype if hasattr(tr, "dtype") else np.float64
    o = np.asarray(o, dt)
    n = o.shape[0]
    return tr.intersect(o, np.asarray(d, dt), np.full(n, tmin, dt), np.full(n, tmax, dt))


def _one(prims, materials=(Material(),)):
    b = SceneBuilder()
    for m in materials:
        b.add_material(m)
    b.add_object("o")
    for kind, *args in prims:
        getattr(b, "add_" + kind)(*args)
    return b


# -- spheres (setting: sphere_test) --------------------------------------------------------------
def case1_small_far_sphere(backend, prec, setting):
    """Unit sphere at (1e5,0,0), 2000 rays towards (1e5,h,0): hit iff h < 1, relative t error < 1e-6."""
    c = np.array([1e5, 0, 0])
    h_ = np.linspace(0, 1.5, 2000)
    d = np.c_[np.full(2000, 1e5), h_, np.zeros(2000)]
    d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(prec)
    o = np.zeros((2000, 3), prec)
    hit_exp, t_exp, disc = line_sphere_f64(o, d, c, 1.0)
    sure = np.abs(disc) > 1e-5     # rounding of d moves the line by ~1e-7|h|: skip that band
    res = _isect(_tracer(_one([("sphere", c, 1.0)]).build(), backend, prec, sphere_test=setting), o, d)
    wrong = int(np.sum((res.prim_id[sure] >= 0) != hit_exp[sure]))
    hit = hit_exp & sure & (res.prim_id >= 0)
    err = float(np.max(np.abs(res.t[hit] / t_exp[hit] - 1))) if hit.any() else np.inf
    return wrong == 0 and err < 1e-6, f"misclassified {wrong}/{sure.sum()}, max rel t err {err:.1e}"


def case2_distant_ortho(backend, prec, setting):
    """Unit sphere at 0, orthographic rays from z = 1e3 and 1e5: silhouette independent of distance."""
    g = np.linspace(-1.2, 1.2, 41).astype(prec)
    x, y = np.meshgrid(g, g)
    r2 = x.ravel().astype(np.float64) ** 2 + y.ravel().astype(np.float64) ** 2
    sure = np.abs(r2 - 1) > 1e-5   # grid points within rounding of the silhouette are skipped
    tr = _tracer(_one([("sphere", (0, 0, 0), 1.0)]).build(), backend, prec, sphere_test=setting)
    bad = []
    for z in (1e3, 1e5):
        o = np.c_[x.ravel(), y.ravel(), np.full(x.size, z)]
        res = _isect(tr, o, np.tile([0, 0, -1.0], (x.size, 1)))
        bad.append(float(np.mean((res.prim_id[sure] >= 0) != (r2[sure] < 1))))
    return max(bad) == 0, f"misclassified at z=1e3: {bad[0]:.1%}, z=1e5: {bad[1]:.1%}"


def case3_huge_sphere(backend, prec, setting):
    """R = 1e3 at (0,0,−R), origin 0.01 above the top, rays 11–74° down: relative t error < 1e-5."""
    R = 1e3
    c = np.array([0, 0, -R])
    rng = np.random.default_rng(3)
    n = 1000
    el = np.radians(rng.uniform(11, 74, n))
    az = rng.uniform(0, 2 * np.pi, n)
    d = np.c_[np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)].astype(prec)
    o = np.tile(np.array([0, 0, 0.01], prec), (n, 1))
    _, t_exp, _ = line_sphere_f64(o, d, c, R)
    res = _isect(_tracer(_one([("sphere", c, R)]).build(), backend, prec, sphere_test=setting), o, d)
    miss = int(np.sum(res.prim_id != 0))
    err = float(np.max(np.abs(res.t / t_exp - 1))) if miss < n else np.inf
    return miss == 0 and err < 1e-5, f"misses {miss}, max rel t err {err:.1e}"


# -- triangles (setting: triangle_test) ----------------------------------------------------------
def _seam_scene(rng, n):
    """n random unit quads (two triangles sharing p0–p2), float32 rays at points of the diagonal."""
    b = _one([])
    o_all, d_all = [], []
    for _ in range(n):
        c = rng.uniform(-10, 10, 3)
        u = rng.normal(size=3); u /= np.linalg.norm(u)
        v = np.cross(u, rng.normal(size=3)); v /= np.linalg.norm(v)
        nrm = np.cross(u, v)
        p = np.array([c - 0.5 * u - 0.5 * v, c + 0.5 * u - 0.5 * v, c + 0.5 * u + 0.5 * v,
                      c - 0.5 * u + 0.5 * v]).astype(np.float32).astype(np.float64)
        b.add_mesh(p, [(0, 1, 2), (2, 3, 0)])
        target = (p[0] + rng.uniform(0.05, 0.95) * (p[2] - p[0])).astype(np.float32).astype(np.float64)
        while True:                                      # >= 17 degrees off the plane
            w = rng.normal(size=3); w /= np.linalg.norm(w)
            if abs(w @ nrm) >= math.sin(math.radians(17)):
                break
        o_all.append(target - 3.0 * w)
        d_all.append(w)
    return b.build(), np.array(o_all, np.float32), np.array(d_all, np.float32)


def case4_shared_edge(backend, prec, setting):
    """Rays at float32 points of a quad's shared diagonal: zero rays pass between the triangles."""
    rng = np.random.default_rng(4)
    leaks = total = 0
    for _ in range(2):
        sc, o, d = _seam_scene(rng, 400)
        h = _isect(_tracer(sc, backend, prec, triangle_test=setting), o, d)
        leaks += int(np.sum(h.prim_id < 0))
        total += len(o)
    return leaks == 0, f"leaks {leaks}/{total}"


def case5_exact_seam(backend, prec, setting):
    """Quad split on its diagonal, ray from (0,0,1) along −z through the seam: hit at t = 1."""
    v = np.array([(-1, -1, 0), (-1, 1, 0), (1, 1, 0), (1, -1, 0)], float)
    tr = _tracer(_one([("mesh", v, [(0, 1, 2), (2, 3, 0)])]).build(), backend, prec, triangle_test=setting)
    h = _isect(tr, [[0, 0, 1]], [[0, 0, -1]])
    return bool(h.t[0] == 1 and h.prim_id[0] == 0), f"t={h.t[0]}, prim {h.prim_id[0]}"


def case6_ray_in_plane(backend, prec, setting):
    """Triangle (0,0,0),(1,0,0),(0,1,0), ray (−1,0.5,0) along +x in its plane: miss, no NaN."""
    v = np.array([(0, 0, 0), (1, 0, 0), (0, 1, 0)], float)
    tr = _tracer(_one([("mesh", v, [(0, 1, 2)])]).build(), backend, prec, triangle_test=setting)
    h = _isect(tr, [[-1, 0.5, 0]], [[1, 0, 0]])
    nan = any(np.isnan(np.asarray(a, np.float64)).any() for a in h)
    return bool(h.prim_id[0] == -1 and not nan), f"prim {h.prim_id[0]}, NaN in outputs: {nan}"


def _far_triangles(M, n, seed):
    """n random unit-size triangles at distance M from the origin in random directions."""
    rng = np.random.default_rng(seed)
    dirs = rng.normal(size=(n, 3)); dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    tris = dirs[:, None, :] * M + rng.uniform(-0.5, 0.5, (n, 3, 3))
    b = _one([])
    for t in tris:
        b.add_mesh(t, [(0, 1, 2)])
    return b.build()


def case7b_far_hits_kept(backend, prec, setting):
    """Rays from the origin to unit triangles at 1e2..1e5 (float64 also 1e7): every hit that is sure
    (the float64 test on the same rounded inputs hits, and the hit point is further from each
    projected edge than 7 ε (2 (|Sx| + |Sy|) M + 1): a sheared vertex coordinate x + Sx z (origin 0,
    so no translation error) is off by at most ε|x'| + 2ε|Sx z|, and distances in the sheared
    frame differ from the perpendicular ones by at most √3 (|d_kz| >= 1/√3); 7 > 4√3 leaves a factor
    of 4) is found. pbrt's δt rule, applied to every hit, lost 1/189 of these at 1e4 and 6/86 at
    1e5 in float32 (of all rays: 3 % and 40 %; at 1e6 all)."""
    lost = []
    for M in (1e2, 1e4, 1e5) + ((1e7,) if prec == "float64" else ()):
        sc = _far_triangles(M, 200, int(M) % 1000)
        P = sc.positions[sc.triangles].astype(prec).astype(np.float64)
        d = P.mean(1) / np.linalg.norm(P.mean(1), axis=1, keepdims=True)
        d = d.astype(prec)
        n = len(d)
        o = np.zeros((n, 3))
        i = np.arange(n)
        t, b1, b2 = (a[i, i] for a in triangle_t(o, d.astype(np.float64), np.zeros(n), np.full(n, np.inf),
                                                  P[:, 0], P[:, 1], P[:, 2]))
        t = np.where(np.isfinite(t), t, 0)
        hit64 = t > 0
        hitp = t[:, None] * d.astype(np.float64)
        q = P - hitp[:, None, :]                                # vertices relative to the hit point
        q -= np.einsum("nki,ni->nk", q, d.astype(np.float64))[..., None] * d.astype(np.float64)[:, None]
        dist = np.full(n, np.inf)
        for a_, b_ in ((0, 1), (1, 2), (2, 0)):
            e = q[:, b_] - q[:, a_]
            cr = np.linalg.norm(np.cross(q[:, a_], q[:, b_]), axis=1)
            dist = np.minimum(dist, cr / np.linalg.norm(e, axis=1))
        ad = np.abs(d.astype(np.float64))
        shear = (np.sum(ad, 1) - ad.max(1)) / ad.max(1)                 # |Sx| + |Sy|
        margin = 7 * EPS[prec] * (2 * shear * M + 1)
        sure = hit64 & (dist > margin)
        h = _isect(_tracer(sc, backend, prec, triangle_test=setting), o, d)
        lost.append((M, int(np.sum(h.prim_id[sure] != i[sure])), int(sure.sum())))
    ok = all(l == 0 for _, l, _ in lost) and all(s > 50 for *_, s in lost)
    return ok, ", ".join(f"M={M:.0e}: lost {l}/{s}" for M, l, s in lost)


# -- offsets (setting: offset) ------------------------------------------------------------------
def case7_self_intersection(backend, prec, setting):
    """Triangles at M in {1, 1e2, 1e3, 1e4, 1e5}; 32 hemisphere rays spawned from each hit point with
    the offset strategy: zero re-hits of the source triangle (fixed ε = 1e-4)."""
    rehits = []
    for M in (1.0, 1e2, 1e3, 1e4, 1e5):
        rng = np.random.default_rng(int(M))
        k = 60
        dirs = rng.normal(size=(k, 3)); dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        b = _one([])
        for j in range(k):
            b.add_mesh(dirs[j] * M + rng.uniform(-0.5, 0.5, (3, 3)) * max(1.0, M * 1e-3), [(0, 1, 2)])
        sc = b.build()
        tr = _tracer(sc, backend, prec, offset=setting)
        cent = sc.positions[sc.triangles].mean(1)
        h = _isect(tr, np.zeros((k, 3)), cent / np.linalg.norm(cent, axis=1, keepdims=True))
        ok = h.prim_id >= 0
        m = 32
        w = rng.normal(size=(ok.sum() * m, 3))
        w = (w / np.linalg.norm(w, axis=1, keepdims=True)).astype(prec)
        rep = lambda a: np.repeat(a, m, axis=0)
        ng = rep(h.geom_normal[ok])
        o = offset_ray_origin(rep(h.position[ok]), rep(h.position_error[ok]), ng, w, setting, 1e-4)
        hh = _isect(tr, o, w)
        rehits.append((M, int(np.sum(hh.prim_id == rep(h.prim_id[ok]))), len(w)))
    return all(r == 0 for _, r, _ in rehits), ", ".join(f"M={M:.0e}: {r}/{n}" for M, r, n in rehits)


# -- degenerate rays (C++ BVH; the reference has no BVH but follows the same rule) ---------------
def case8_degenerate_rays(backend, prec, setting):
    """Axis-aligned rays (±0 components) from origins on BVH box faces (grid of quads at x = 5,
    origins on the integer lines) all hit at t = 5; NaN/Inf rays miss, without changing the
    other rays' results, and take less time than the same number of valid rays."""
    b = _one([])
    for y in range(4):
        for z in range(4):
            b.add_mesh(np.array([(5, y, z), (5, y + 1, z), (5, y + 1, z + 1), (5, y, z + 1)], float),
                       [(0, 1, 2), (2, 3, 0)])
    tr = _tracer(b.build(), backend, prec)
    yy, zz = np.meshgrid(np.arange(5.0), np.arange(5.0))
    o = np.c_[np.zeros(yy.size), yy.ravel(), zz.ravel()]
    o = np.concatenate([o, o])
    d = np.concatenate([np.tile([1.0, 0.0, 0.0], (yy.size, 1)), np.tile([1.0, -0.0, -0.0], (yy.size, 1))])
    h = _isect(tr, o, d)
    face_ok = bool(np.all(h.t == 5) and np.all(h.prim_id >= 0))
    n = 20000 if backend == "cpp" else 2000
    rng = np.random.default_rng(8)
    og = np.c_[np.zeros(n), rng.uniform(0, 4, (n, 2))]
    dg = np.tile([1.0, 0, 0], (n, 1))
    clean = _isect(tr, og, dg)
    bad = rng.random(n) < 0.5
    ob, db = og.copy(), dg.copy()
    ob[bad & (rng.random(n) < 0.5), 1] = np.nan
    db[bad, 2] = np.where(rng.random(bad.sum()) < 0.5, np.inf, -np.inf)
    mixed = _isect(tr, ob, db)
    poison = not (np.all(mixed.prim_id[bad] == -1) and
                  all(np.array_equal(a[~bad], c[~bad]) for a, c in zip(mixed, clean)))
    allbad = ob.copy(); allbad[:, 0] = np.nan
    t0 = time.perf_counter(); _isect(tr, og, dg); t_valid = time.perf_counter() - t0
    t0 = time.perf_counter(); hb = _isect(tr, allbad, dg); t_bad = time.perf_counter() - t0
    quick = bool(np.all(hb.prim_id == -1)) and t_bad < max(t_valid, 0.05)
    return face_ok and not poison and quick, (f"on-face hits {face_ok}, poisoned {poison}, "
                                              f"NaN rays {t_bad * 1e3:.1f} ms vs valid {t_valid * 1e3:.1f} ms")


# -- shading cases -------------------------------------------------------------------------------
def case9_shadow_ray_end(backend, prec, setting):
    """Floor hit at the origin, point light at height 10, small occluder at fraction f of the way:
    f = 0.9995 shadows (our rule ignores only the last 0.01 %; Mitsuba's ShadowEpsilon 8.9e-4 would
    ignore it), f = 0.99995 is ignored (lit)."""
    out = {}
    for f in (0.9995, 0.99995):
        b = SceneBuilder()
        b.add_material(Material(color=(1, 1, 1)))
        b.add_object("o")
        b.add_plane((0, 0, 0), (0, 0, 1))
        zc = 10 * f
        b.add_mesh(np.array([(-.1, -.1, zc), (.1, -.1, zc), (.1, .1, zc), (-.1, .1, zc)]), [(0, 1, 2), (2, 3, 0)])
        b.add_light(__import__("raycast_core").Light(kind="point", position=(0, 0, 10), radiance=(100, 100, 100)))
        tr = _tracer(b.build(), backend, prec, offset=setting)
        o = np.array([[3.0, 0, 1]], prec)
        d = (-o / np.linalg.norm(o)).astype(prec)
        plan = EffectPlan(shadows=True, shadow_lights=np.array([True]), reflection=False, refraction=False,
                          max_depth=0)
        r = tr.shade(o, d, np.zeros(1, prec), np.full(1, np.inf, prec), plan)
        out[f] = float(r.radiance[0, 0])
    lit = 1 / math.pi                                   # color/π · I/dist² · cos = 1/π · 100/100 · 1
    ok = out[0.9995] == 0 and abs(out[0.99995] - lit) < 1e-4 * lit   # 1e-4: float32 shading of p ≈ 0
    return ok, f"radiance at f=0.9995: {out[0.9995]:.4g}, f=0.99995: {out[0.99995]:.4g} (lit {lit:.4g})"


def case10_tir(backend, prec, setting):
    """Ray inside glass (IOR 1.5, plane z = 0 seen from below) at the critical angle ± 1e-6 rad:
    no NaN; past it all energy goes to reflection (red emitter below), before it (1 − F) refracts
    to the blue world, with F from the float64 Fresnel formula (tolerance: float32 loses ~10 % of
    cos_t = √(1 − sin²t) ≈ 1.5e-3 to rounding of sin²t; float64 1e-6)."""
    from raycast_core.reference.bsdf import fresnel_dielectric
    res = {}
    for sgn in (+1, -1):
        th = math.asin(1 / 1.5) + sgn * 1e-6
        b = SceneBuilder()
        b.add_material(Material(name="glass", kind="dielectric", color=(1, 1, 1), ior=1.5))
        b.add_material(Material(name="red", color=(0, 0, 0), emission=(1, 0, 0)))
        b.add_object("o")
        b.add_plane((0, 0, 0), (0, 0, 1), material=0)
        b.add_plane((0, 0, -5), (0, 0, 1), material=1)
        b.set_world((0, 0, 1))
        tr = _tracer(b.build(), backend, prec, offset=setting)
        d = np.array([[math.sin(th), 0, math.cos(th)]])
        o = -d
        plan = EffectPlan(shadows=False, shadow_lights=np.zeros(0, bool), reflection=True, refraction=True,
                          max_depth=2)
        r = tr.shade(o.astype(prec), d.astype(prec), np.zeros(1, prec), np.full(1, np.inf, prec), plan)
        F, _, tir = fresnel_dielectric(np.array([math.cos(th)]), np.array([1.5]))
        res[sgn] = (r.radiance[0].astype(np.float64), float(F[0]), bool(tir[0]), r.counts["refraction"])
    (rp, Fp, tirp, np_), (rm, Fm, tirm, nm) = res[+1], res[-1]
    tol = 0.1 if prec == "float32" else 1e-6
    finite = bool(np.all(np.isfinite(rp)) and np.all(np.isfinite(rm)))
    ok = (finite and tirp and not tirm and np_ == 0 and nm == 1 and abs(rp[0] - 1) < 1e-6 and rp[2] == 0
          and abs(rm[2] - (1 - Fm)) <= tol * (1 - Fm) and abs(rm[0] + rm[2] - 1) < 1e-5)
    return ok, f"past: rgb {np.round(rp, 6)}; before: rgb {np.round(rm, 6)}, 1-F {1 - Fm:.4g}"


# -- the table ------------------------------------------------------------------------------------
SPHERE = ("robust", "algebraic", "geometric")
TRI = ("watertight", "moller_trumbore")
CASES = {
    "1 small far sphere": (case1_small_far_sphere, SPHERE),
    "2 distant ortho": (case2_distant_ortho, SPHERE),
    "3 huge sphere": (case3_huge_sphere, SPHERE),
    "4 shared edge": (case4_shared_edge, TRI),
    "5 exact seam": (case5_exact_seam, TRI),
    "6 ray in plane": (case6_ray_in_plane, TRI),
    "7 self-intersection": (case7_self_intersection, ("error_bounds", "ulp", "mitsuba", "fixed")),
    "7b far hits kept": (case7b_far_hits_kept, TRI),
    "8 degenerate rays": (case8_degenerate_rays, ("default",)),
    "9 shadow-ray end": (case9_shadow_ray_end, ("error_bounds", "mitsuba")),
    "10 TIR": (case10_tir, ("error_bounds",)),
}
# Combinations known to FAIL (everything else must pass), as measured and explained in the report.
EXPECTED_FAIL = {
    (case, setting, backend, "float32")
    for backend in BACKENDS
    for case, setting in [(c, s) for c in ("1 small far sphere", "2 distant ortho", "3 huge sphere")
                          for s in ("algebraic", "geometric")]
    + [("4 shared edge", "moller_trumbore"), ("7 self-intersection", "fixed")]
}


def _rows():
    for name, (fn, settings) in CASES.items():
        for s in settings:
            for be in BACKENDS:
                for prec in PRECISIONS:
                    yield name, s, be, prec


@pytest.mark.parametrize("name,setting,backend,prec", list(_rows()))
def test_hard_case(name, setting, backend, prec):
    fn = CASES[name][0]
    ok, detail = fn(backend, prec, setting if setting != "default" else None)
    expected = (name, setting, backend, prec) not in EXPECTED_FAIL
    assert ok == expected, f"{name} [{setting}, {backend}, {prec}]: expected {'pass' if expected else 'FAIL'}; {detail}"


def main():
    print(f"{'case':22s} {'setting':16s} {'backend':9s} {'prec':8s} {'result':6s} detail")
    for name, s, be, prec in _rows():
        ok, detail = CASES[name][0](be, prec, s if s != "default" else None)
        print(f"{name:22s} {s:16s} {be:9s} {prec:8s} {'pass' if ok else 'FAIL':6s} {detail}")


if __name__ == "__main__":
    main()
