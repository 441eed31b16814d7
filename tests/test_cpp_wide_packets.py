"""Wide packets and the watertight sign pre-filter (cpp/tracer_packet.h, cpp/watertight8.h).

intersect_batch / occluded_batch first try 32 consecutive rays as one packet (kWidePacket), then
each 16-ray half as its own packet, then ray by ray; the tail of a batch goes through 16-ray
packets and single rays. The packet leaf's 8-lane triangle test drops, before its exact edge
functions, the lanes whose float-computed edge functions already prove a sign conflict
(sign_conflicts8, with a rounding bound). Both must leave every result bit for bit as the
ray-by-ray path gives it (`tracer.packets = False`: the 4-triangle SSE test, which has no
pre-filter, so it is an independent oracle here). Exact equality, no tolerance.
"""
import numpy as np
import pytest

from core_helpers import tracer, uv_sphere
from raycast_core import Material, SceneBuilder
from test_cpp_packets import assert_same_hits, both, packets_possible


def sphere_tracer():
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("mesh")
    v, f = uv_sphere(40)
    b.add_mesh(v, f)
    tr = tracer(b.build(), precision="float32", threads=1)
    tr.reorder = False   # the caller's order: packets are exactly consecutive runs of the batch
    return tr


def cone(n, rng, axis=(0.0, 1.0, 0.0), spread=0.01, origin=(0.1, -3.5, 0.2)):
    """n rays from one point in a narrow cone towards the unit sphere (one coherent packet)."""
    d = np.asarray(axis) + rng.uniform(-spread, spread, (n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.tile(origin, (n, 1)), d


def random_rays(n, rng):
    o = rng.uniform(-1.5, 1.5, (n, 3))
    d = rng.normal(size=(n, 3))
    return o, d / np.linalg.norm(d, axis=1, keepdims=True)


def varied_tmax(tr, o, d, t0):
    """Per-ray tmax that alternates between beyond and before each ray's hit (5.0 for a miss), so
    that occlusion answers differ from ray to ray: an answer written to the wrong index fails."""
    t_hit = tr.intersect_ids(o, d, t0, np.full(len(o), np.inf))[0]
    frac = np.where(np.arange(len(o)) % 3 == 1, 0.9, 1.05)
    tmax = np.where(np.isfinite(t_hit), t_hit * frac, 5.0)
    return tmax, np.isfinite(t_hit) & (frac > 1)


@pytest.mark.parametrize("n", [15, 16, 31, 32, 33, 47, 48, 63, 64, 65, 96, 113])
def test_batch_lengths_around_the_wide_packet(n):
    """Coherent batches of every length near the packet sizes: the rays in packets are the
    32-packets, then one 16-packet in the tail, the rest ray by ray."""
    tr = sphere_tracer()
    o, d = cone(n, np.random.default_rng(n))
    t0, t1 = np.zeros(n), np.full(n, np.inf)
    in_packets = assert_same_hits(tr, o, d, t0, t1)
    assert tr.intersect(o, d, t0, t1).prim_id.min() >= 0   # the cone lies on the sphere
    tmax, expect_occluded = varied_tmax(tr, o, d, t0)
    a, c, n_occ = both(tr, lambda: tr.occluded(o, d, t0, tmax))
    np.testing.assert_array_equal(a, c)
    np.testing.assert_array_equal(a, expect_occluded)
    if packets_possible(tr):
        expect = 32 * (n // 32) + 16 * ((n % 32) // 16)
        assert in_packets == expect and n_occ == expect
        tr.occluded(o, d, t0, tmax)
        assert tr.last_wide_packet_rays == 32 * (n // 32)
        tr.intersect_ids(o, d, t0, t1)
        assert tr.last_wide_packet_rays == 32 * (n // 32)


@pytest.mark.parametrize("incoherent", [(0,), (1,), (0, 1), (2,), (3,), (1, 2)])
def test_wide_packet_falls_back_to_its_halves(incoherent):
    """64 rays as four 16-ray groups, the listed groups random: a wide packet holding a random
    group is rejected, its coherent half still runs as a 16-ray packet, and every record and
    occlusion answer lands at its own index."""
    rng = np.random.default_rng(sum(incoherent) + 10 * len(incoherent))
    groups = [random_rays(16, rng) if g in incoherent else cone(16, rng, spread=0.02) for g in range(4)]
    o = np.concatenate([g[0] for g in groups])
    d = np.concatenate([g[1] for g in groups])
    t0, t1 = np.zeros(64), np.full(64, np.inf)
    tr = sphere_tracer()
    in_packets = assert_same_hits(tr, o, d, t0, t1)
    tmax, expect_occluded = varied_tmax(tr, o, d, t0)
    a, c, n_occ = both(tr, lambda: tr.occluded(o, d, t0, tmax))
    np.testing.assert_array_equal(a, c)
    np.testing.assert_array_equal(a, expect_occluded)
    if packets_possible(tr):
        assert in_packets == n_occ == 16 * (4 - len(incoherent))
        # Wide packets: groups (0, 1) and (2, 3), each only where both its halves are coherent.
        wide = 32 * sum(1 for pair in ((0, 1), (2, 3)) if not set(pair) & set(incoherent))
        tr.intersect(o, d, t0, t1)
        assert tr.last_wide_packet_rays == wide
        tr.occluded(o, d, t0, tmax)
        assert tr.last_wide_packet_rays == wide


@pytest.mark.parametrize("threads", [1, 2])
def test_wide_packet_count_sums_over_windows_and_workers(threads):
    """A batch of many windows (kChunk = 256 rays each with reorder off) on 1 and 2 threads: the
    wide-packet count of each query is the sum over every window, whichever worker traced it.
    512 groups of 32 rays, every third group random (no packet), the others one cone each."""
    rng = np.random.default_rng(threads)
    groups = [random_rays(32, rng) if g % 3 == 0 else cone(32, rng, spread=0.02) for g in range(512)]
    o = np.concatenate([g[0] for g in groups])
    d = np.concatenate([g[1] for g in groups])
    t0, t1 = np.zeros(len(o)), np.full(len(o), np.inf)
    tr = sphere_tracer()
    tr.threads = threads
    if not packets_possible(tr):
        pytest.skip("packet path not available on this CPU")
    wide = 32 * sum(1 for g in range(512) if g % 3)
    for query in (tr.intersect, tr.intersect_ids, tr.occluded):
        query(o, d, t0, t1)
        assert tr.last_wide_packet_rays == wide
        assert tr.last_packet_rays == wide   # no random group yields a 16-ray half packet


# The grid's scales (test_rays_through_edges_and_vertices), measured with this test's rays: from
# EXACT up to WATERTIGHT[1] the two paths agree bit for bit; within WATERTIGHT no ray leaks.
EXACT = 1e-11
WATERTIGHT = (1e-13, 1e11)
# Share of those rays traced in wide packets where packets apply (measured 0.993: the padded far-
# camera runs and every close-up group).
WIDE_SHARE = 0.9


def jittered_grid(n, rng, scale, shift):
    """An (n+1)^2-vertex grid over [-1, 1]^2 with jittered vertices and heights, scaled and
    shifted; two triangles per cell. Returns (vertices, faces, interior edges as vertex pairs)."""
    g = np.linspace(-1.0, 1.0, n + 1)
    gx, gy = np.meshgrid(g, g)
    v = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], 1)
    v[:, :2] += rng.uniform(-0.3, 0.3, (len(v), 2)) * (2.0 / n)
    v[:, 2] = rng.uniform(-0.05, 0.05, len(v))
    q = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    faces = np.concatenate([np.stack([q, q + 1, q + n + 2], 1), np.stack([q, q + n + 2, q + n + 1], 1)])
    # Interior edges: each cell's diagonal, and its lower and left sides away from the border.
    i, j = np.divmod(np.arange(n * n), n)
    edges = [np.stack([q, q + n + 2], 1), np.stack([q, q + 1], 1)[i > 0], np.stack([q, q + n + 1], 1)[j > 0]]
    return v * scale + shift, faces, np.concatenate(edges)


@pytest.mark.parametrize("scale,shift", [(1.0, 0.0), (1.0, 300.0), (1e-11, 0.0), (1e-12, 0.0), (1e-13, 0.0),
                                         (1e-18, 0.0), (1e-22, 0.0),
                                         (1e11, 0.0), (1e14, 0.0)])
def test_rays_through_edges_and_vertices(scale, shift):
    """Rays aimed at points on the interior edges and at the interior vertices of a jittered grid,
    from a camera above it and from close up: their edge functions are near zero, where a filter
    that mixed up an edge or a sign would drop a lane the exact test accepts (measured: negating
    one edge, or counting a zero as negative, fails this test; a zero error bound does not, as
    rounding is monotone: the bound only matters where p - q would underflow in edge8).

    Scales (coordinates ~scale, edge-function products ~scale^2, the distance's numerator ~scale^3):
    - 1 (and shifted to 300) to 1e-11 and 1e11: results bit for bit equal, no ray leaks.
    - 1e-12, 1e-13: the filter's absolute floor 2^-100 governs (2^-20 M < 2^-100 for products
      under 2^-80 ~ 8e-25), and the distance's numerator is near or below float32's subnormal
      limit (1.2e-38), so distances lose bits and one of two triangles at a shared edge may
      come out closer than its BVH box's entry distance; the traversals skip boxes that start
      beyond the closest hit so far, packets and single rays at different moments, so they may
      report different ones of the two (measured: 1 ray of 18,304 differs, in prim_id, and in t
      by at most 9e-7 relative at 3e-13; each path alone finds both triangles when they are the
      whole scene). Asserted: the same hit/miss and occlusion answers on both paths, t to a
      relative 1e-5 (10x the largest measured difference), no leak.
    - 1e-18, 1e-22 (numerator underflows to 0) and 1e14 (~1e42 overflows): the float32 test cannot
      resolve the mesh at all (measured: leaks from 1e-14, every ray misses from 1e-15); float64
      is the setting for such scenes. Asserted: both paths agree, and every ray misses (the
      limit as documented; change this if the float32 test is made to resolve them).
    The core rejects coordinates over ~1.1e15 in float32."""
    rng = np.random.default_rng(abs(int(np.log10(scale))) + int(shift))
    n = 12
    v, f, edges = jittered_grid(n, rng, scale, shift)
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("grid")
    b.add_mesh(v, f)
    tr = tracer(b.build(), precision="float32", threads=1)
    tr.reorder = False
    # The scene is stored in float32: aim at points of the float32 vertices' edges.
    v32 = v.astype(np.float32).astype(np.float64)
    s = rng.uniform(0.05, 0.95, (len(edges), 3))
    targets = [v32[edges[:, 0]] + s[:, k:k + 1] * (v32[edges[:, 1]] - v32[edges[:, 0]]) for k in range(3)]
    interior = np.arange(len(v)).reshape(n + 1, n + 1)[1:-1, 1:-1].ravel()
    targets = np.concatenate(targets + [v32[interior]])
    # In 16 tiles of the grid, one after the other (coherent runs of rays: packets).
    uv = np.floor((targets[:, :2] - shift) / scale * 2).clip(-2, 1)
    targets = targets[np.lexsort((uv[:, 0], uv[:, 1]))]
    # Padded to whole wide packets, so that each close-up group below is one wide packet.
    targets = np.concatenate([targets, targets[:(-len(targets)) % 32]])
    eye = np.array([0.13, -0.21, 2.9]) * scale + shift
    o = np.tile(eye, (len(targets), 1))
    # Close-ups (a ray from afar can be aimed at an edge only to its direction's rounding, ~1e-7
    # of its length: too coarse to bring its edge functions down to their rounding error): 32
    # rays from a point 0.1 above each edge to points along its middle tenth, and 32 rays from
    # points 0.1 above each interior vertex to the vertex. One wide packet each.
    h = 0.1 * scale
    a, c = v32[edges[:, 0]], v32[edges[:, 1]]
    mid = 0.5 * (a + c)
    eyes = mid + h * np.array([0.0, 0.0, 1.0]) + 0.2 * h * rng.uniform(-1, 1, (len(edges), 1)) * (c - a) / scale
    along = mid[:, None, :] + rng.uniform(-0.05, 0.05, (len(edges), 32, 1)) * (c - a)[:, None, :]
    o_v = v32[interior][:, None, :] + h * np.concatenate([rng.uniform(-0.05, 0.05, (len(interior), 32, 2)),
                                                          np.ones((len(interior), 32, 1))], 2)
    o = np.concatenate([o, np.repeat(eyes, 32, 0), o_v.reshape(-1, 3)])
    targets = np.concatenate([targets, along.reshape(-1, 3), np.repeat(v32[interior], 32, 0)])
    d = targets - o
    dist = np.linalg.norm(d, axis=1)
    d /= dist[:, None]
    t0, t1 = np.zeros(len(o)), np.full(len(o), np.inf)
    watertight = WATERTIGHT[0] <= scale <= WATERTIGHT[1]
    if scale >= EXACT or not watertight:
        in_packets = assert_same_hits(tr, o, d, t0, t1)
    else:
        a, c, in_packets = both(tr, lambda: tr.intersect(o, d, t0, t1))
        np.testing.assert_array_equal(a.prim_id >= 0, c.prim_id >= 0)
        np.testing.assert_allclose(a.t, c.t, rtol=1e-5)
    h = tr.intersect(o, d, t0, t1)
    if watertight:
        assert (h.prim_id >= 0).all(), f"{np.count_nonzero(h.prim_id < 0)} rays leaked through the mesh"
    else:
        assert (h.prim_id < 0).all()
    # Shadow rays ending just beyond the target (occluded) or well before it (not), alternating.
    frac = np.where(np.arange(len(o)) % 3 == 1, 0.9, 1.05)
    a, c, _ = both(tr, lambda: tr.occluded(o, d, t0, dist * frac))
    np.testing.assert_array_equal(a, c)
    np.testing.assert_array_equal(a, (frac > 1) & watertight)
    if packets_possible(tr):
        assert in_packets > 0.5 * len(o)
        tr.intersect_ids(o, d, t0, t1)
        assert tr.last_wide_packet_rays >= WIDE_SHARE * len(o)
