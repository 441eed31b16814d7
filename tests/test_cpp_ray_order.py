"""Rays given in image rows traced 4 rows at a time (cpp/ray_order.h, CppTracer.reorder):
intersect, intersect_ids and occluded must give bit-identical results with reorder on and off,
whatever the order of the batch, and every ray must be traced exactly once. The order is taken
only where it pays (scanline rows, the rows of an object's pixels, on scenes whose BVH outgrows
the L2 cache), never for batches already in 4 x 4 blocks, shuffled or incoherent rays, small
scenes, and never without packets: asserted through last_reordered_rays. Equality is exact: the
order only changes which rays share a packet, and a packet gives each ray the result it gets
alone (test_cpp_packets.py).
"""
import numpy as np
import pytest

from raycast_core import Material, RenderSettings, SceneBuilder

from core_helpers import uv_sphere
from test_cpp_packets import assert_same_hits, build, camera, packets_possible, salt, secondary, toggled

# Latitude bands of the UV-sphere meshes here: 102k triangles, 6.8 MB of BVH and leaf data, more
# than any L2 cache (ray_order.h order_pays: smaller scenes keep the caller's order).
BIG = 160


def big(kind):
    """test_cpp_packets.build(kind) with a mesh of BIG bands."""
    return build(kind, bands=BIG)


def cpp_tracer(scene, threads=2, two_level=False, **kw):
    from raycast_core.backend_cpp import CppTracer
    tr = CppTracer(scene, RenderSettings(precision=kw.pop("precision", "float32"), threads=threads, **kw),
                   two_level=two_level)
    info = tr.bvh_info()
    tr.outgrows_l2 = info["traversal_bytes"] > info["l2_bytes"]
    return tr


def on_off(tr, fn):
    """fn() with reorder on, then off; the rays the first call reordered."""
    return toggled(tr, "reorder", "last_reordered_rays", fn)


def assert_same(tr, o, d, t0, t1):
    """intersect, intersect_ids and occluded agree with reorder on and off; returns the rays
    reordered by each (they must be the same: the decision depends on the rays only)."""
    n = assert_same_hits(tr, o, d, t0, t1, flip=on_off)
    oa, ob, n_occ = on_off(tr, lambda: tr.occluded(o, d, t0, t1))
    np.testing.assert_array_equal(oa, ob)
    assert n == n_occ
    return n


def pixel_orders(res):
    """Permutations of a res x res image's row-major pixels: name -> (order, reordered?)."""
    r, c = np.divmod(np.arange(res * res), res)
    blocks = np.argsort(((r // 4) * res + (c // 4) * 4) * 4 + (r % 4) * 4 + c % 4, kind="stable")
    snake = np.where(r % 2 == 0, r * res + c, r * res + (res - 1 - c))
    return {
        "scanline": (np.arange(res * res), True),
        "bottom up": (((res - 1 - r) * res + c), True),
        "right to left": ((r * res + (res - 1 - c)), True),
        "boustrophedon": (snake, False),   # no jump at a row's end: rows are not found
        "4x4 blocks": (blocks, False),
        "shuffled": (np.random.default_rng(3).permutation(res * res), False),
    }


@pytest.mark.parametrize("two_level", [False, True])
@pytest.mark.parametrize("kind", ["mesh", "mixed", "masked"])
@pytest.mark.parametrize("threads", [1, 2])
def test_reorder_matches_the_callers_order(kind, two_level, threads):
    tr = cpp_tracer(big(kind), threads=threads, two_level=two_level)
    if not packets_possible(tr):
        pytest.skip("no AVX2: the packet path, and with it the reordering, does not apply")
    assert tr.outgrows_l2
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
    tr = cpp_tracer(big("mixed"))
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
    b.add_object("fine ball")
    b.add_mesh(*uv_sphere(BIG, center=(-0.6, 0.9, 0.4), r=0.5), object_id=2)
    return b.build()


@pytest.mark.parametrize("ragged", [False, True])
def test_every_ray_is_traced_exactly_once(ragged):
    """Inside a closed box every ray hits, so a ray the new order dropped would read as a miss
    and one traced twice would leave another out. ragged: only the pixels inside a disc, in
    row order (rows of different lengths and starts, like an object's shadow rays)."""
    tr = cpp_tracer(closed_box_scene())
    if not packets_possible(tr):
        pytest.skip("no AVX2")
    assert tr.outgrows_l2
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


def test_no_reorder_where_it_does_not_pay_or_packets_do_not_apply():
    o, d, t0, t1 = camera(128)
    scene = big("mesh")
    tr = cpp_tracer(scene)
    if not packets_possible(tr):
        pytest.skip("no AVX2")
    tr.intersect_ids(o, d, t0, t1)
    assert tr.last_reordered_rays > 0  # the batch does qualify
    # Windows under kOrderMinWindow rays (a small batch on 2 threads) keep the caller's order.
    tr.intersect_ids(o[:8000], d[:8000], t0[:8000], t1[:8000])
    assert tr.last_reordered_rays == 0
    # A scene whose BVH fits the L2 cache.
    small = cpp_tracer(build("mesh", bands=12))  # 528 triangles, about 40 KB: under any L2 cache
    assert not small.outgrows_l2
    assert assert_same(small, o, d, t0, t1) == 0
    for kw in ({"precision": "float64"}, {"triangle_test": "moller_trumbore"}):
        tr = cpp_tracer(scene, **kw)
        tr.intersect_ids(o, d, t0, t1)
        assert tr.last_reordered_rays == 0, kw
    tr = cpp_tracer(scene)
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


def permutation(o, d, b, e, extent=2.0):
    from raycast_core import _core
    f = lambda x: np.ascontiguousarray(x, np.float32)  # noqa: E731
    n = len(o)
    return _core.ray_order_permutation(f(o), f(d), f(np.zeros(n)), f(np.full(n, np.inf)), extent, b, e)


def packet_spans(perm, width):
    """Per packet of 16 consecutive rays of perm (pixel indices of a width-wide image): (rows
    spanned - 1, columns spanned - 1)."""
    r, c = np.divmod(perm[: len(perm) // 16 * 16].reshape(-1, 16), width)
    return np.ptp(r, axis=1), np.ptp(c, axis=1)


@pytest.mark.parametrize("flip", [False, True])
def test_the_order_makes_4x4_packets(flip):
    """A window of whole rows in scanline order (left to right, or right to left: flip) becomes
    4 x 4 blocks, every packet one block; the caller's packets were 16 x 1."""
    res = 512
    o, d, _, _ = camera(res)
    idx = np.arange(res * res)
    if flip:  # each row right to left
        r, c = np.divmod(idx, res)
        idx = r * res + (res - 1 - c)
    o, d = o[idx], d[idx]
    b = 64 * res  # a window of 16 whole rows
    perm = permutation(o, d, b, b + 16 * res)
    assert perm is not None
    assert np.array_equal(np.sort(perm), np.arange(b, b + 16 * res))
    dr, dc = packet_spans(idx[perm], res)
    assert np.all(dr == 3) and np.all(dc == 3)


def test_rows_of_different_lengths_and_with_holes():
    """Only the pixels in a ring (rows of varying start, length, and with a hole in the middle),
    in row order: most packets are 4 rows x 4 columns; the caller's cover 1 or 2 rows."""
    res = 400
    o, d, _, _ = camera(res)
    r, c = np.divmod(np.arange(res * res), res)
    rad = np.hypot(r - res / 2, c - res / 2)
    keep = np.nonzero((rad < 0.48 * res) & (rad > 0.2 * res))[0]
    o, d = o[keep], d[keep]
    b = len(keep) // 2 - 4096
    perm = permutation(o, d, b, b + 8192)
    assert perm is not None
    assert np.array_equal(np.sort(perm), np.arange(b, b + 8192))
    dr, dc = packet_spans(keep[perm], res)
    square = np.mean((dr == 3) & (dc <= 4))
    dr0, dc0 = packet_spans(keep[np.arange(b, b + 8192)], res)
    # 0.82 measured (deterministic input): packets at the ring's ragged edges and across its hole
    # are not square; the caller's order gives none (asserted below).
    assert square > 0.75, square
    assert np.mean(dr0 == 3) == 0


def test_the_order_is_a_permutation_of_any_window():
    """Random rows (lengths 1 to 300, either direction, with noise, ties, NaN and inf rays, random
    cuts at the window's ends) and random rays: whenever an order is given, it is a permutation
    of the window."""
    rng = np.random.default_rng(11)
    given = 0
    for case in range(300):
        rows = []
        y = 0.0
        while sum(len(x) for x in rows) < 3000:
            n = int(rng.integers(1, 300))
            step = 1e-3 * rng.choice([1.0, -1.0] if case % 3 == 0 else [1.0])
            x = np.arange(n) * step + rng.normal(scale=2e-4 if case % 2 else 0.0, size=n)
            rows.append(np.stack([x, np.full(n, y), np.ones(n)], 1))
            y += 1e-3
        d = np.concatenate(rows)
        if case % 4 == 1:
            d[rng.integers(0, len(d), 20)] = np.nan
        if case % 4 == 2:
            d[rng.integers(0, len(d), 20), 0] = np.inf
        if case % 5 == 3:
            d = rng.normal(size=d.shape)
        d /= np.linalg.norm(np.nan_to_num(d, posinf=1.0), axis=1, keepdims=True)
        o = np.zeros_like(d) if case % 2 else rng.normal(scale=1e-3, size=d.shape)
        n = len(d)
        b = int(rng.integers(0, n - 1024))
        e = min(n, b + int(rng.integers(1024, 8193)))
        perm = permutation(o, d, b, e)
        if perm is not None:
            given += 1
            assert np.array_equal(np.sort(perm), np.arange(b, e)), case
    assert given > 50  # the cases do reach the reordering (240 of 300 as written)
