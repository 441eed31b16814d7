"""Rays given in image rows traced 4 rows at a time (cpp/ray_order.h, CppTracer.reorder):
intersect, intersect_ids and occluded must give bit-identical results with reorder on and off,
whatever the order of the batch, and every ray must be traced exactly once. The order is taken
only where it pays (scanline rows, the rows of an object's pixels), never for batches already in
4 x 4 blocks, shuffled or incoherent rays, and never without packets: asserted through
last_reordered_rays. Equality is exact: the order only changes which rays share a packet, and
a packet gives each ray the result it gets alone (test_cpp_packets.py).
"""
import numpy as np
import pytest

from raycast_core import Material, RenderSettings, SceneBuilder

from test_cpp_packets import build, camera, packets_possible, salt, secondary


def cpp_tracer(scene, threads=2, two_level=False, **kw):
    from raycast_core.backend_cpp import CppTracer
    return CppTracer(scene, RenderSettings(precision=kw.pop("precision", "float32"), threads=threads, **kw),
                     two_level=two_level)


def on_off(tr, fn):
    """fn() with reorder on, then off; the rays the first call reordered."""
    tr.reorder = True
    a = fn()
    n = tr.last_reordered_rays
    tr.reorder = False
    b = fn()
    assert tr.last_reordered_rays == 0
    tr.reorder = True
    return a, b, n


def assert_same(tr, o, d, t0, t1):
    """intersect, intersect_ids and occluded agree with reorder on and off; returns the rays
    reordered by each (they must be the same: the decision depends on the rays only)."""
    fields = ("t", "prim_id", "object_id", "material", "bary", "position", "position_error",
              "geom_normal", "shading_normal")
    a, b, n_full = on_off(tr, lambda: tr.intersect(o, d, t0, t1))
    for f in fields:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    (ta, pa), (tb, pb), n_ids = on_off(tr, lambda: tr.intersect_ids(o, d, t0, t1))
    np.testing.assert_array_equal(ta, tb)
    np.testing.assert_array_equal(pa, pb)
    oa, ob, n_occ = on_off(tr, lambda: tr.occluded(o, d, t0, t1))
    np.testing.assert_array_equal(oa, ob)
    assert n_full == n_ids == n_occ
    return n_full


def pixel_orders(res):
    """Permutations of a res x res image's row-major pixels: name -> (order, reordered?)."""
    r, c = np.divmod(np.arange(res * res), res)
    blocks = np.argsort(((r // 4) * res + (c // 4) * 4) * 4 + (r % 4) * 4 + c % 4, kind="stable")
    snake = np.where(r % 2 == 0, r * res + c, r * res + (res - 1 - c))
    return {
        "scanline": (np.arange(res * res), True),
        "bottom up": (((res - 1 - r) * res + c), True),
        "boustrophedon": (snake, False),   # no jump at a row's end: rows are not found
        "4x4 blocks": (blocks, False),
        "shuffled": (np.random.default_rng(3).permutation(res * res), False),
    }


@pytest.mark.parametrize("two_level", [False, True])
@pytest.mark.parametrize("kind", ["mesh", "mixed", "masked"])
@pytest.mark.parametrize("threads", [1, 2])
def test_reorder_matches_the_callers_order(kind, two_level, threads):
    tr = cpp_tracer(build(kind), threads=threads, two_level=two_level)
    if not packets_possible(tr):
        pytest.skip("no AVX2: the packet path, and with it the reordering, does not apply")
    res = 160
    o, d, t0, t1 = camera(res)
    for name, (order, reordered) in pixel_orders(res).items():
        n = assert_same(tr, o[order], d[order], t0[order], t1[order])
        assert (n > 0) == reordered, name
        if reordered:
            assert n >= len(o) // 2, name
    # The secondary rays of the hit pixels, in pixel order: rows of varying length (a larger
    # image, so that 2 threads get windows of at least kOrderMinWindow rays).
    shadow, mirror = secondary(tr, *camera(288)[:2])
    assert assert_same(tr, *shadow) > 0
    assert assert_same(tr, *mirror) > 0


def test_reorder_with_hard_cases_and_odd_sizes():
    tr = cpp_tracer(build("mixed"))
    if not packets_possible(tr):
        pytest.skip("no AVX2")
    o, d, t0, t1 = salt(*camera(150))
    assert assert_same(tr, o, d, t0, t1) > 0
    # Batches whose windows end inside rows and in the last packet, and tiny ones.
    for n in (1, 15, 17, 255, 257, 4099, 12345):
        assert_same(tr, o[:n], d[:n], t0[:n], t1[:n])
    # Multiple samples per pixel (4 jittered rays per pixel, consecutive).
    rng = np.random.default_rng(5)
    o4, d4 = np.repeat(camera(96)[0], 4, 0), np.repeat(camera(96)[1], 4, 0)
    d4 = d4 + rng.normal(scale=2e-3, size=d4.shape)
    d4 /= np.linalg.norm(d4, axis=1, keepdims=True)
    assert_same(tr, o4, d4, np.zeros(len(o4)), np.full(len(o4), np.inf))


def closed_box_scene():
    """A cube of side 4 around the origin, seen from inside: every ray from inside hits it."""
    v = np.array([[x, y, z] for x in (-2, 2) for y in (-2, 2) for z in (-2, 2)], np.float64)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    f = np.array([t for a, b, c, e in quads for t in ((a, b, c), (a, c, e))], np.int32)
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("box")
    b.add_mesh(v, f)
    b.add_object("ball")
    b.add_sphere((0.3, 0.5, -0.2), 0.6, object_id=1)
    return b.build()


@pytest.mark.parametrize("ragged", [False, True])
def test_every_ray_is_traced_exactly_once(ragged):
    """Inside a closed box every ray hits, so a ray the new order dropped would read as a miss
    and one traced twice would leave another out. ragged: only the pixels inside a disc, in
    row order (rows of different lengths and starts, like an object's shadow rays)."""
    tr = cpp_tracer(closed_box_scene())
    if not packets_possible(tr):
        pytest.skip("no AVX2")
    res = 200
    o, d, t0, t1 = camera(res, origin=(0.0, -1.0, 0.1), half=0.8)
    if ragged:
        r, c = np.divmod(np.arange(res * res), res)
        keep = (r - res / 2) ** 2 + (c - res / 2) ** 2 < (0.45 * res) ** 2
        o, d, t0, t1 = o[keep], d[keep], t0[keep], t1[keep]
    tr.reorder = True
    h = tr.intersect(o, d, t0, t1)
    assert tr.last_reordered_rays > len(o) // 2
    assert np.all(h.prim_id >= 0)
    # Each ray's own record: the hit point lies on its own ray.
    along = np.einsum("ij,ij->i", h.position - o, d)
    np.testing.assert_allclose(h.position, o + along[:, None] * d, atol=1e-5)
    tr.reorder = False
    np.testing.assert_array_equal(tr.intersect(o, d, t0, t1).prim_id, h.prim_id)


def test_no_reorder_where_packets_do_not_apply():
    o, d, t0, t1 = camera(128)
    # Windows under kOrderMinWindow rays (a small batch on 2 threads) keep the caller's order.
    tr = cpp_tracer(build("mesh"), threads=2)
    tr.intersect_ids(o[:8000], d[:8000], t0[:8000], t1[:8000])
    assert tr.last_reordered_rays == 0
    for kw in ({"precision": "float64"}, {"triangle_test": "moller_trumbore"}):
        tr = cpp_tracer(build("mesh"), **kw)
        tr.intersect_ids(o, d, t0, t1)
        assert tr.last_reordered_rays == 0, kw
    tr = cpp_tracer(build("mesh"))
    tr.packets = False
    tr.intersect_ids(o, d, t0, t1)
    assert tr.last_reordered_rays == 0
    # Incoherent rays: random origins and directions.
    rng = np.random.default_rng(0)
    ro = rng.uniform(-1.5, 1.5, (20000, 3))
    rd = rng.normal(size=(20000, 3))
    rd /= np.linalg.norm(rd, axis=1, keepdims=True)
    tr.packets = True
    assert assert_same(tr, ro, rd, np.zeros(20000), np.full(20000, np.inf)) == 0
