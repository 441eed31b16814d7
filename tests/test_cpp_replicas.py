"""Per-worker copies of a small tracer (cpp/replicas.h, CppTracer.replicas).

Where the tracer's traversal data fits the L2 cache, a call on n threads needs a copy per worker
beyond the first, n - 1; the first call that needs more than exist makes them, and every query
then answers bit for bit as the original: a copy holds the same arrays. Tolerance: none
(bit-identical), for that reason. Every input is seeded.
"""
import threading

import numpy as np
import pytest

import raycast_core as rc
from raycast_core import Material, RenderSettings, SceneBuilder, demo_scenes

_core = pytest.importorskip("raycast_core._core")
from raycast_core.backend_cpp import CppTracer, camera_frame  # noqa: E402

from core_helpers import uv_sphere  # noqa: E402


def mesh_scene(nv, objects=1):
    """A UV sphere of 4 nv (nv - 1) triangles, cut into `objects` objects (two-level tracers get a
    BLAS each)."""
    v, f = uv_sphere(nv)
    b = SceneBuilder()
    b.add_material(Material())
    for k, part in enumerate(np.array_split(f, objects)):
        b.add_mesh(v, part, object_id=b.add_object(f"part{k}"))
    return b.build()


def rays(n, seed=0):
    rng = np.random.default_rng(seed)
    o = rng.uniform(-1.5, 1.5, (n, 3)).astype(np.float32)
    d = rng.normal(size=(n, 3))
    d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
    return o, d, np.zeros(n, np.float32), np.full(n, np.inf, np.float32)


def answers(tr, r):
    """Every query's arrays: intersect's record, intersect_ids, occluded."""
    return [*tr.intersect(*r), *tr.intersect_ids(*r), tr.occluded(*r)]


def assert_same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)


def skip_unless_copied(tr):
    """Copies are made only where the traversal data fits the L2 cache (replicas.h copies_pay)."""
    info = tr.bvh_info()
    if info["traversal_bytes"] > info["l2_bytes"]:
        pytest.skip("this machine's L2 cache is smaller than the small test scene's traversal data")
    return tr


def assert_deep_copies(tr, n):
    """n copies, none sharing a BLAS array with the original or another copy, each with its
    leaf_data (the prefetch target) in its own arrays and a shader that traces with it."""
    copies, original_own = tr._core._replica_check()
    assert len(copies) == n and original_own
    for shares, leaf_own, shader_bound in copies:
        assert not shares and leaf_own and shader_bound


def small_tracer(threads, objects=1):
    """A tracer of mesh_scene(24) (2208 triangles): single-level, or two-level with `objects`
    BLASes."""
    scene = mesh_scene(24, objects)
    return skip_unless_copied(CppTracer(scene, RenderSettings(threads=threads), two_level=objects > 1))


@pytest.mark.parametrize("threads", [2, 3, 4])
@pytest.mark.parametrize("objects", [1, 3])
def test_copies_answer_as_the_original(threads, objects):
    r = rays(20000)
    one = small_tracer(1, objects)
    tr = small_tracer(threads, objects)
    assert tr.bvh_info()["blas_count"] == objects
    expect = answers(one, r)
    assert one.replica_count == 0            # one thread: no copy
    tr.replicas = False
    assert_same(answers(tr, r), expect)
    assert tr.replica_count == 0             # switched off: no copy
    tr.replicas = True
    assert_same(answers(tr, r), expect)
    assert tr.replica_count == threads - 1   # one per worker beyond the first, kept
    assert_deep_copies(tr, threads - 1)
    assert_same(answers(tr, r), expect)
    assert tr.replica_count == threads - 1


def test_two_level_copies_with_reused_blases():
    """A tracer that shares BLASes with a previous one (reuse) is copied whole, the shared BLASes
    included: the copy shares no BLAS memory with it (nor, so, with the previous tracer) and
    answers as the original; the previous tracer, which shares its BLASes, still answers so."""
    scene = mesh_scene(24, 3)
    r = rays(8000, 1)
    first = skip_unless_copied(CppTracer(scene, RenderSettings(threads=1), two_level=True))
    second = CppTracer(scene, RenderSettings(threads=2), reuse=first)
    assert second.bvh_info()["blas_reused"] == 3
    expect = answers(CppTracer(scene, RenderSettings(threads=1)), r)
    assert_same(answers(second, r), expect)
    assert second.replica_count == 1
    assert_deep_copies(second, 1)
    assert_same(answers(first, r), expect)


def test_large_tracers_are_not_copied():
    """Traversal data larger than the L2 cache: the workers share the original."""
    tr = CppTracer(mesh_scene(160), RenderSettings(threads=2))
    info = tr.bvh_info()
    if info["traversal_bytes"] <= info["l2_bytes"]:
        pytest.skip("this machine's L2 cache holds the large test mesh's traversal data")
    r = rays(4000, 2)
    expect = answers(CppTracer(mesh_scene(160), RenderSettings(threads=1)), r)
    assert_same(answers(tr, r), expect)
    assert tr.replica_count == 0


def test_render_tile_and_shade_with_copies():
    """The renderer's tiles and shade() trace with the copies (each copy with its own shader):
    the same pixels and counts as one thread."""
    scene, cam = demo_scenes.whitted_scene(40, 30)
    s = rc.RenderSettings(samples=4)
    plan = rc.plan_effects(scene, s)
    a = CppTracer(scene, rc.RenderSettings(samples=4, threads=1))
    b = skip_unless_copied(CppTracer(scene, rc.RenderSettings(samples=4, threads=2)))
    ta = a.render_tile(camera_frame(cam), (0, 0, 40, 30), plan, s)
    tb = b.render_tile(camera_frame(cam), (0, 0, 40, 30), plan, s)
    assert b.replica_count == 1
    assert_deep_copies(b, 1)
    for x, y in zip(ta[:7], tb[:7]):
        assert np.array_equal(x, y)
    assert ta.counts == tb.counts and ta.counts["reflection"] > 0 and ta.counts["shadow"] > 0
    o, d, t0, t1 = rays(5000, 3)
    o = o * 2 + np.float32([0, -6, 2])        # from in front of the spheres, towards them
    d[:, 1] = np.abs(d[:, 1])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    sa, sb = a.shade(o, d, t0, t1, plan), b.shade(o, d, t0, t1, plan)
    assert sa.hit.any()
    for x, y in zip(sa, sb):
        assert x == y if isinstance(x, dict) else np.array_equal(x, y)


def test_concurrent_calls_while_copies_are_made():
    """Python threads calling one tracer at once (the GIL released in the traversal), three rounds
    of the queries each, started together, while the thread count moves between 2, 3 and 4:
    calls that need more copies make them while others may be tracing with the first ones (the
    scheduler decides how often that overlaps; a final 4-thread call makes sure all 3 exist).
    Every call gets the original's answers."""
    r = rays(30000, 4)
    expect = answers(small_tracer(1), r)
    tr = small_tracer(2)
    got, errors = [[] for _ in range(6)], []
    start = threading.Barrier(6)

    def work(k):
        try:
            start.wait(timeout=60)
            for j in range(3):
                tr.threads = 2 + (k + j) % 3          # a call reads it once, under the GIL
                got[k].append(answers(tr, r))
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)
    ts = [threading.Thread(target=work, args=(k,)) for k in range(6)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert not errors
    for g in got:
        assert len(g) == 3
        for a in g:
            assert_same(a, expect)
    tr.threads = 4
    assert_same(answers(tr, r), expect)
    assert tr.replica_count == 3
    assert_deep_copies(tr, 3)
