"""The C++ core's BVH and threads: closest hits and occlusion vs a float64 brute force over every
primitive, visibility masks, and results (BVH layout included) independent of the thread count.

Expected values come from NumPy computations written here, never from the C++ core itself.
"""
import numpy as np
import pytest

from core_helpers import TRI_TESTS, quad_scene, tracer
from raycast_core import Light, Material, SceneBuilder
from raycast_core.plan import EffectPlan
from raycast_core.scene import VIS_ALL, VIS_CAMERA, VIS_SHADOW


# -- BVH ----------------------------------------------------------------------------------------
def _random_scene(rng, ntri=300, nsph=30, vis=None):
    b = SceneBuilder()
    b.add_material(Material())
    objs = [b.add_object(f"o{i}", visibility=(vis[i] if vis else VIS_ALL)) for i in range(4)]
    for i in range(ntri):
        c = rng.uniform(-10, 10, 3)
        b.add_mesh(c + rng.normal(size=(3, 3)), [(0, 1, 2)], object_id=objs[i % 4])
    for i in range(nsph):
        b.add_sphere(rng.uniform(-10, 10, 3), rng.uniform(0.2, 1.5), object_id=objs[i % 4])
    return b.build()


def _brute_force(sc, o, d, mask):
    """float64 closest hit by Moller-Trumbore + the quadratic, over every primitive (NumPy)."""
    n = len(o)
    best_t = np.full(n, np.inf)
    best_i = np.full(n, -1)
    vis = sc.object_visibility
    p = sc.positions[sc.triangles]
    for i in range(sc.num_triangles):
        if not vis[sc.tri_object[i]] & mask:
            continue
        e1, e2 = p[i, 1] - p[i, 0], p[i, 2] - p[i, 0]
        P = np.cross(d, e2)
        det = P @ e1
        with np.errstate(divide="ignore", invalid="ignore"):
            T = o - p[i, 0]
            u = np.sum(T * P, 1) / det
            Q = np.cross(T, e1)
            v = np.sum(d * Q, 1) / det
            t = (Q @ e2) / det
        ok = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < best_t)
        best_t[ok], best_i[ok] = t[ok], i
    for k in range(sc.num_spheres):
        if not vis[sc.sphere_object[k]] & mask:
            continue
        f = o - sc.sphere_center[k]
        bq = -np.sum(f * d, 1)
        disc = sc.sphere_radius[k] ** 2 - np.sum((f + bq[:, None] * d) ** 2, 1)
        sq = np.sqrt(np.maximum(disc, 0))
        for t in (bq - sq, bq + sq):
            ok = (disc >= 0) & (t > 0) & (t < best_t)
            best_t[ok], best_i[ok] = t[ok], sc.num_triangles + k
    return best_t, best_i


@pytest.mark.parametrize("mask", [VIS_ALL, VIS_SHADOW])
def test_bvh_matches_brute_force(mask):
    rng = np.random.default_rng(21)
    sc = _random_scene(rng, vis=[VIS_ALL, VIS_CAMERA, VIS_SHADOW, VIS_CAMERA | VIS_SHADOW])
    n = 3000
    o = rng.uniform(-15, 15, (n, 3))
    d = rng.normal(size=(n, 3)); d /= np.linalg.norm(d, axis=1, keepdims=True)
    t_exp, i_exp = _brute_force(sc, o, d, mask)
    for algo in TRI_TESTS:
        tr = tracer(sc, precision="float64", triangle_test=algo)
        info = tr.bvh_info()
        assert info["node_bytes"] == 32 and info["max_leaf_size"] <= 8 and info["depth"] < 64
        h = tr.intersect(o, d, 0, np.inf, mask)
        # float64 random rays: none is within rounding (1e-12) of an edge, so ids agree exactly.
        np.testing.assert_array_equal(h.prim_id, i_exp)
        hit = i_exp >= 0
        np.testing.assert_allclose(h.t[hit], t_exp[hit], rtol=1e-9)
        occ = tr.occluded(o, d, 0, np.inf, mask)
        np.testing.assert_array_equal(occ, hit)
        # occlusion respects tmax: segments ending just before the first hit are free.
        occ2 = tr.occluded(o[hit], d[hit], 0, t_exp[hit] * (1 - 1e-9), mask)
        assert not occ2.any()


def _brute_force_ids(sc, o, d, chunk=20000):
    """Closest triangle id per ray (-1: none), float64 Moller-Trumbore over every triangle, in
    chunks of triangles (rays x chunk arrays)."""
    v = sc.positions[sc.triangles]
    best_t = np.full(len(o), np.inf)
    best_i = np.full(len(o), -1)
    for s0 in range(0, len(v), chunk):
        w = v[s0:s0 + chunk]
        e1, e2 = w[:, 1] - w[:, 0], w[:, 2] - w[:, 0]
        P = np.cross(d[:, None, :], e2[None])
        det = np.sum(P * e1[None], -1)
        T = o[:, None, :] - w[None, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.sum(T * P, -1) / det
            Q = np.cross(T, e1[None])
            x = np.sum(d[:, None, :] * Q, -1) / det
            t = np.sum(Q * e2[None], -1) / det
        t = np.where((u >= 0) & (x >= 0) & (u + x <= 1) & (t > 0), t, np.inf)
        k = t.argmin(1)
        tk = t[np.arange(len(o)), k]
        better = tk < best_t
        best_t[better], best_i[better] = tk[better], s0 + k[better]
    return best_i


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_prefetch_only_for_bvhs_larger_than_l2_and_same_hits(precision):
    """A BVH whose nodes and leaf data exceed the L2 threshold the core uses (bvh_info l2_bytes)
    prefetches (bvh.h prefetch_children), a small one does not; either way closest hits match a
    float64 brute force over every triangle."""
    rng = np.random.default_rng(41)
    # 150k triangles: about 12 MiB of float32 traversal data, more than any L2 we know of; the
    # count is fixed so that the scene and rays below are the same on every machine.
    for ntri in (200, 150000):
        c = rng.uniform(-10, 10, (ntri, 1, 3))
        p = (c + 0.3 * rng.normal(size=(ntri, 3, 3))).reshape(-1, 3)
        b = SceneBuilder()
        b.add_material(Material())
        b.add_object("o")
        b.add_mesh(p, np.arange(3 * ntri).reshape(-1, 3))
        sc = b.build()
        tr = tracer(sc, precision=precision)
        info = tr.bvh_info()
        assert info["l2_bytes"] > 0
        assert info["prefetch_blas"] == int(info["traversal_bytes"] > info["l2_bytes"])
        if ntri == 200:
            assert info["prefetch_blas"] == 0  # a few KiB: below any L2
        elif info["traversal_bytes"] <= info["l2_bytes"]:
            pytest.skip(f"L2 of {info['l2_bytes']} bytes holds the large BVH: prefetch path not reached")
        else:
            assert info["prefetch_blas"] == 1
        n = 64
        o = rng.uniform(-12, 12, (n, 3))
        d = rng.normal(size=(n, 3)); d /= np.linalg.norm(d, axis=1, keepdims=True)
        i_exp = _brute_force_ids(sc, o, d)
        h = tr.intersect(o, d, 0, np.inf)
        # Seeded random rays: rounding the vertices to float32 moves an edge by ~1e-6, and none of
        # these 64 rays passes that close to an edge, so the float32 ids agree exactly too.
        np.testing.assert_array_equal(h.prim_id, i_exp)
        np.testing.assert_array_equal(tr.occluded(o, d, 0, np.inf), i_exp >= 0)


def test_bvh_build_is_deterministic_and_threads_do_not_change_results():
    rng = np.random.default_rng(31)
    sc = _random_scene(rng, ntri=2000, nsph=100)
    n = 5000
    o = rng.uniform(-15, 15, (n, 3))
    d = rng.normal(size=(n, 3)); d /= np.linalg.norm(d, axis=1, keepdims=True)
    results = []
    for threads in (1, 2, 3, 0):
        tr = tracer(sc, precision="float32", threads=threads)
        results.append((tr.bvh_info(), tr.intersect(o, d, 0, np.inf), tr.occluded(o, d, 0, np.inf)))
    for info, h, occ in results[1:]:
        assert info == results[0][0]
        for a, b_ in zip(h, results[0][1]):
            np.testing.assert_array_equal(a, b_)
        np.testing.assert_array_equal(occ, results[0][2])


def _pool_case():
    rng = np.random.default_rng(37)
    sc = _random_scene(rng, ntri=2000, nsph=100)
    n = 20000                               # 79 chunks of 256 rays: every helper gets work
    o = rng.uniform(-15, 15, (n, 3))
    d = rng.normal(size=(n, 3)); d /= np.linalg.norm(d, axis=1, keepdims=True)
    ref = tracer(sc, precision="float32", threads=1)
    return sc, o, d, ref.intersect(o, d, 0, np.inf).prim_id, ref.occluded(o, d, 0, np.inf)


def test_concurrent_callers_share_the_thread_pool():
    """Python threads calling one tracer at once (the GIL is released around the batch) each get
    the pool's free helpers or none (cpp/threads.h, ThreadPool): every answer is the one-thread
    answer and every call returns. threads=4: up to three helpers join one job."""
    import threading
    import time
    sc, o, d, ids, occ = _pool_case()
    tr = tracer(sc, precision="float32", threads=4)
    done = []

    def work(k):
        for _ in range(6):
            if k % 2:
                assert np.array_equal(tr.occluded(o, d, 0, np.inf), occ)
            else:
                assert np.array_equal(tr.intersect(o, d, 0, np.inf).prim_id, ids)
        done.append(k)
    # Daemon threads joined by one deadline: a pool that deadlocks fails the test, not the run.
    ts = [threading.Thread(target=work, args=(k,), daemon=True) for k in range(4)]
    for t in ts:
        t.start()
    deadline = time.monotonic() + 120
    for t in ts:
        t.join(max(0.0, deadline - time.monotonic()))
    assert not any(t.is_alive() for t in ts), "a concurrent batch did not return in 120 s"
    assert sorted(done) == [0, 1, 2, 3]      # a failed comparison leaves its thread out


def test_thread_pool_in_a_forked_child():
    """A child forked after the pool's helpers started (multiprocessing's fork start method) has
    none of them: its pool starts empty (pthread_atfork; otherwise it would count the parent's
    helpers and wait on a mutex one of them may hold), starts its own helpers, and its two-thread
    batches finish with the one-thread answer."""
    import multiprocessing
    from raycast_core.backend_cpp import _core
    sc, o, d, ids, occ = _pool_case()
    tr = tracer(sc, precision="float32", threads=2)
    np.testing.assert_array_equal(tr.intersect(o, d, 0, np.inf).prim_id, ids)   # helpers running
    assert _core.thread_pool_helpers() >= 1

    def child():
        if _core.thread_pool_helpers() != 0:
            raise SystemExit(4)
        ok = np.array_equal(tr.intersect(o, d, 0, np.inf).prim_id, ids)
        ok &= np.array_equal(tracer(sc, precision="float32", threads=2).occluded(o, d, 0, np.inf), occ)
        ok &= _core.thread_pool_helpers() >= 1
        raise SystemExit(0 if ok else 3)
    p = multiprocessing.get_context("fork").Process(target=child)
    p.start()
    p.join(120)
    if p.is_alive():
        p.kill()
        pytest.fail("the forked child's batch did not finish in 120 s")
    assert p.exitcode == 0


_DAEMON_AT_EXIT = """
import sys, threading, time
import numpy as np
from raycast_core import Material, RenderSettings, SceneBuilder
from raycast_core.backend_cpp import CppTracer
b = SceneBuilder()
b.add_material(Material())
b.add_object("quad")
b.add_mesh(np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0.0]]), np.array([[0, 1, 2], [0, 2, 3]]))
tr = CppTracer(b.build(), RenderSettings(threads=int(sys.argv[1])))
rng = np.random.default_rng(3)
o = np.tile([0.0, 0.0, 5.0], (1000, 1)).astype(np.float32)
d = rng.normal(size=(1000, 3)).astype(np.float32)
d /= np.linalg.norm(d, axis=1, keepdims=True)
def work():  # short calls, so that one returns while the interpreter shuts down
    while True:
        tr.intersect_ids(o, d, 0.0, np.inf)
        tr.occluded(o, d, 0.0, np.inf)
threading.Thread(target=work, daemon=True).start()
time.sleep(0.3)
"""


@pytest.mark.parametrize("threads", [1, 2])
def test_daemon_thread_in_a_core_call_at_interpreter_exit(threads):
    """A daemon thread that comes back from a core call while the interpreter shuts down is ended
    by Python inside the GIL re-acquire (pthread_exit); the process must still exit normally
    (bindings_gil.h). With nb::gil_scoped_release every run aborted: "terminate called without an
    active exception", SIGABRT (return code -6). Timing-dependent, so it runs several times."""
    import subprocess
    import sys
    # -P as in this process (scripts/sanitize.sh): the same raycast_core._core is imported.
    cmd = [sys.executable] + (["-P"] if sys.flags.safe_path else []) + ["-c", _DAEMON_AT_EXIT, str(threads)]
    for _ in range(4):
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and "terminate" not in r.stderr, (r.returncode, r.stderr[-2000:])


def test_shade_threads_deterministic():
    rng = np.random.default_rng(41)
    b = SceneBuilder()
    b.add_material(Material("d", color=(0.7, 0.6, 0.5), phong=(0.2, 0.2, 0.2)))
    b.add_material(Material("m", kind="conductor", color=(0.9, 0.9, 0.9)))
    b.add_material(Material("g", kind="dielectric", color=(1, 1, 1), ior=1.5))
    b.add_object("o")
    for i in range(30):
        b.add_sphere(rng.uniform(-5, 5, 3), rng.uniform(0.3, 1.0), material=i % 3)
    b.add_plane((0, 0, -6), (0, 0, 1))
    b.add_light(Light("point", position=(0, 0, 10), radiance=(200, 200, 200)))
    b.add_light(Light("area_disk", position=(5, 5, 8), direction=(0, 0, -1), samples=2))
    sc = b.build()
    n = 3000
    o = np.tile([0, -20, 2.0], (n, 1))
    d = rng.normal(size=(n, 3)) * 0.2 + [0, 1, 0]; d /= np.linalg.norm(d, axis=1, keepdims=True)
    plan = EffectPlan(True, np.array([True, True]), True, True, 6)
    base = None
    for threads in (1, 2, 4):
        r = tracer(sc, threads=threads).shade(o, d, 0, np.inf, plan)
        if base is None:
            base = r
            assert r.counts["reflection"] > 0 and r.counts["refraction"] > 0 and r.counts["shadow"] > 0
            continue
        for a, b_ in zip(r[:-1], base[:-1]):
            np.testing.assert_array_equal(a, b_)
        assert r.counts == base.counts


def test_visibility_mask():
    def add(b):
        hidden = b.add_object("hidden", visibility=VIS_SHADOW)
        b.add_sphere((0, 0, 3), 1.0, object_id=hidden)
    tr = tracer(quad_scene(add))
    o, d = [[0.1, 0.1, 10]], [[0, 0, -1]]
    assert tr.intersect(o, d, 0, np.inf, VIS_CAMERA).prim_id[0] == 0      # sees through the sphere
    assert tr.intersect(o, d, 0, np.inf, VIS_SHADOW).prim_id[0] == 2      # shadow rays see it
    assert tr.intersect(o, d, 0, np.inf, 0).prim_id[0] == -1
    assert tr.occluded([[0.1, 0.1, 2.5]], [[0, 0, 1]], 0, np.inf, VIS_SHADOW)[0]
    assert not tr.occluded([[0.1, 0.1, 2.5]], [[0, 0, 1]], 0, np.inf, VIS_CAMERA)[0]
