"""The root-box test of the batch loops (cpp/root_cull.h, CppTracer.root_cull).

Rays the batch loops would trace one by one are first tested 8 at a time against the root box;
those that miss it are answered as misses. Two checks, both exact:
* the answers (intersect's record, intersect_ids, occluded) are bit-identical with the test on and
  off (off: every ray is traversed), on rays chosen where a test that culls too much shows: on and
  along the root box's faces, through its edges and corners, with zero direction components, with
  tmin / tmax that end just before or start just after the box, and invalid rays;
* the count of rays it answers (last_root_miss_rays) is the count of rays that miss the root box
  by the same float32 arithmetic done in NumPy (IEEE operations, no tolerance needed), so the
  8-ray transposition and the lane order are right, not merely harmless.
The root box of a float32 triangle mesh is the min / max of its float32 vertices (bvh.cpp: boxes
are rounded outwards, which is exact for float32 coordinates); that of spheres, centre -+ radius
in float64 from their float32 values, rounded outwards to float32. Every input is seeded.
"""
import numpy as np
import pytest

from raycast_core import Material, RenderSettings, SceneBuilder

_core = pytest.importorskip("raycast_core._core")
from raycast_core.backend_cpp import CppTracer  # noqa: E402

from core_helpers import uv_sphere  # noqa: E402

FAR_SCALE = np.float32(1 + 12 * 2.0**-24)   # bvh8.h kFarScale8


def mesh(kind):
    """(vertices float32, faces): 'sphere' a UV sphere; 'flat' a grid of squares at z = 0 (a root
    box of zero height); 'offset' the sphere moved off the origin and scaled."""
    if kind == "flat":
        g = np.arange(5, dtype=np.float64) - 2
        X, Y = np.meshgrid(g, g, indexing="ij")
        v = np.stack([X, Y, 0 * X], -1).reshape(-1, 3)
        f = [(i * 5 + j, i * 5 + j + 1, (i + 1) * 5 + j + 1) for i in range(4) for j in range(4)]
        f += [(i * 5 + j, (i + 1) * 5 + j + 1, (i + 1) * 5 + j) for i in range(4) for j in range(4)]
        return v.astype(np.float32), np.array(f)
    v, f = uv_sphere(12)
    if kind == "offset":
        v = v * 0.37 + np.array([3.1, -0.7, 12.5])
    return v.astype(np.float32), f


def build(v, f, objects=1, planes=False, spheres=(), **settings):
    b = SceneBuilder()
    b.add_material(Material())
    for k, part in enumerate(np.array_split(f, objects)) if len(f) else ():
        b.add_mesh(v.astype(np.float64), part, object_id=b.add_object(f"part{k}"))
    for c, r in spheres:
        b.add_sphere(c, r, object_id=b.add_object("ball"))
    if planes:
        b.add_plane((0, 0, -5.0), (0, 0, 1.0))
    return CppTracer(b.build(), RenderSettings(**settings), two_level=objects > 1)


def hard_rays(lo, hi, n, seed):
    """float32 rays (o, d, tmin, tmax), n a multiple of 32, around the box [lo, hi]."""
    rng = np.random.default_rng(seed)
    lo, hi = lo.astype(np.float64), hi.astype(np.float64)
    c, ext = (lo + hi) / 2, np.maximum(hi - lo, 1e-3)
    k = n // 8
    corners = np.array([[lo, hi][(m >> a) & 1][a] for m in range(8) for a in range(3)]).reshape(8, 3)
    # 1. random origins in a box twice as large, random directions
    o1 = c + rng.uniform(-1, 1, (k, 3)) * ext
    d1 = rng.normal(size=(k, 3))
    # 2. origins exactly on the box faces, directions along the faces (zero components, +-0)
    o2 = c + rng.uniform(-0.5, 0.5, (k, 3)) * ext
    ax = rng.integers(0, 3, k)
    o2[np.arange(k), ax] = np.where(rng.random(k) < 0.5, lo[ax], hi[ax])
    d2 = rng.normal(size=(k, 3))
    d2[np.arange(k), ax] = np.where(rng.random(k) < 0.5, 0.0, -0.0)
    # 3. from outside through a corner or an edge midpoint exactly
    o3 = c + rng.normal(size=(k, 3)) * ext * 3
    tgt = corners[rng.integers(0, 8, k)]
    half = rng.random(k) < 0.5
    tgt[half] = (tgt[half] + corners[rng.integers(0, 8, half.sum())]) / 2
    d3 = tgt - o3
    # 4. axis-aligned rays from outside, grazing the faces
    o4 = c + rng.uniform(-0.5, 0.5, (k, 3)) * ext
    ax4 = rng.integers(0, 3, k)
    o4[np.arange(k), ax4] = c[ax4] - 3 * ext[ax4]
    d4 = np.zeros((k, 3))
    d4[np.arange(k), ax4] = 1.0
    side = rng.integers(0, 3, k)
    on = side != ax4
    o4[np.arange(k)[on], side[on]] = np.where(rng.random(on.sum()) < 0.5, lo[side[on]], hi[side[on]])
    o = np.concatenate([o1, o2, o3, o4])
    d = np.concatenate([d1, d2, d3, d4])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    m = len(o)
    # the rest: copies of those with intervals that end just before / start just after the box
    idx = rng.integers(0, m, n - m)
    o, d = np.concatenate([o, o[idx]]), np.concatenate([d, d[idx]])
    tmin, tmax = np.zeros(n), np.full(n, np.inf)
    dist = np.linalg.norm(o[m:] - c, axis=1)
    r = np.linalg.norm(ext) / 2
    tmax[m:] = np.where(rng.random(n - m) < 0.5, np.maximum(dist - r, 0) * rng.uniform(0.5, 1.01, n - m), np.inf)
    tmin[m:] = np.where(np.isinf(tmax[m:]), (dist + r) * rng.uniform(0.99, 1.5, n - m), 0)
    # a few invalid rays
    o[m + 0] = np.nan
    d[m + 1] = np.inf
    tmin[m + 2], tmax[m + 2] = 2.0, 1.0
    return (o.astype(np.float32), d.astype(np.float32), tmin.astype(np.float32), tmax.astype(np.float32))


def numpy_root_misses(lo, hi, o, d, tmin, tmax):
    """root_misses8's test in float32 NumPy: True where the ray does not enter [lo, hi]."""
    with np.errstate(all="ignore"):
        rho = np.float32(1) / d
        rho_far = rho * FAR_SCALE
        neg = np.signbit(rho)
        near = np.where(neg, hi, lo).astype(np.float32)
        far = np.where(neg, lo, hi).astype(np.float32)
        tn = (near - o) * rho
        tf = (far - o) * rho_far
        t0, t1 = tmin.copy(), tmax.copy()
        for i in range(3):
            t0 = np.where(tn[:, i] > t0, tn[:, i], t0)   # maxps(tn, t0): NaN keeps t0
            t1 = np.where(tf[:, i] < t1, tf[:, i], t1)
        return ~(t0 <= t1)


def answers(tr, r):
    return [*tr.intersect(*r), *tr.intersect_ids(*r), tr.occluded(*r)]


def check(tr, r, expect_count):
    tr.root_cull = False
    off = answers(tr, r)
    assert tr.last_root_miss_rays == 0
    tr.root_cull = True
    on = answers(tr, r)
    for x, y in zip(off, on):
        assert np.array_equal(x, y, equal_nan=True)
    if expect_count is not None:
        assert tr.last_root_miss_rays == expect_count   # the last query: occluded
    return off


def cull_applies(tr):
    return tr.bvh_info()["node_width"] == 8   # float32 on an AVX2 CPU: the 8-wide traversal


@pytest.mark.parametrize("kind", ["sphere", "flat", "offset"])
@pytest.mark.parametrize("packets", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_answers_and_count(kind, packets, seed):
    v, f = mesh(kind)
    tr = build(v, f, threads=1)
    tr.packets = packets
    lo, hi = v.min(0), v.max(0)
    r = hard_rays(lo, hi, 4096, seed)
    miss = numpy_root_misses(lo, hi, *r)
    assert 0.2 < miss.mean() < 0.9                 # both kinds of ray are there
    # Ray by ray (packets off) every ray is a candidate; with packets, those the packets take are
    # not, so only the answers are compared.
    expect = (int(miss.sum()) if cull_applies(tr) else 0) if not packets else None
    hits = check(tr, r, expect)
    assert (hits[1] >= 0).any()                    # and some rays hit the mesh
    if packets and cull_applies(tr):
        assert 0 < tr.last_root_miss_rays <= miss.sum()


@pytest.mark.parametrize("threads", [1, 2])
def test_two_level_mt_and_threads(threads):
    """Two-level tracers (the top level's root box), the Moeller-Trumbore test and 2 threads."""
    v, f = mesh("sphere")
    lo, hi = v.min(0), v.max(0)
    r = hard_rays(lo, hi, 2048, 5)
    miss = int(numpy_root_misses(lo, hi, *r).sum())
    for tr in (build(v, f, objects=3, threads=threads), build(v, f, threads=threads, triangle_test="moller_trumbore")):
        tr.packets = False
        check(tr, r, miss if cull_applies(tr) else 0)


def test_no_cull_with_planes_or_float64():
    """Planes are unbounded (a ray that misses the root box may hit one); float64 tracers use the
    4-wide traversal: neither culls, and the answers are the traversal's."""
    v, f = mesh("sphere")
    r = hard_rays(v.min(0), v.max(0), 1024, 7)
    with_plane = build(v, f, planes=True, threads=1)
    with_plane.packets = False
    hits = check(with_plane, r, 0)
    assert (hits[1] >= len(f)).any()               # some rays hit the plane (id after the triangles)
    f64 = build(v, f, threads=1, precision="float64")
    f64.packets = False
    check(f64, tuple(x.astype(np.float64) for x in r), 0)


def test_batch_tails_are_traced():
    """A batch whose length is not a multiple of 16: the last rays go one by one without the test,
    and every answer still matches."""
    v, f = mesh("sphere")
    tr = build(v, f, threads=1)
    tr.packets = False
    r = tuple(x[:1000 + 13] for x in hard_rays(v.min(0), v.max(0), 1024 + 32, 9))
    check(tr, r, None)
    miss = numpy_root_misses(v.min(0), v.max(0), *r)
    if cull_applies(tr):
        assert tr.last_root_miss_rays == int(miss[:1008].sum())   # 1013 = 63 x 16 + 5


def sphere_box(spheres):
    """The float32 root box of analytic spheres: centre -+ radius from the float32 values, in
    float64, rounded outwards to float32 (tracer_build.h add_sphere, bvh.cpp)."""
    c = np.array([x for x, _ in spheres], np.float32).astype(np.float64)
    r = np.array([y for _, y in spheres], np.float32).astype(np.float64)[:, None]
    lo, hi = (c - r).min(0), (c + r).max(0)
    lo32, hi32 = lo.astype(np.float32), hi.astype(np.float32)
    lo32 = np.where(lo32.astype(np.float64) > lo, np.nextafter(lo32, np.float32(-np.inf)), lo32)
    hi32 = np.where(hi32.astype(np.float64) < hi, np.nextafter(hi32, np.float32(np.inf)), hi32)
    return lo32, hi32


@pytest.mark.parametrize("with_mesh", [False, True])
def test_spheres(with_mesh):
    """Analytic spheres in the BVH (alone, and with a mesh): the root box bounds them too."""
    spheres = [((0.3, -1.1, 0.7), 0.45), ((-2.0, 0.4, 1.3), 1.1), ((1.7, 1.9, -0.6), 0.3)]
    v, f = mesh("sphere") if with_mesh else (np.zeros((0, 3), np.float32), np.zeros((0, 3), int))
    tr = build(v, f, spheres=spheres, threads=1)
    tr.packets = False
    lo, hi = sphere_box(spheres)
    if with_mesh:
        lo, hi = np.minimum(lo, v.min(0)), np.maximum(hi, v.max(0))
    r = hard_rays(lo, hi, 4096, 11)
    miss = numpy_root_misses(lo, hi, *r)
    assert 0.2 < miss.mean() < 0.9
    hits = check(tr, r, int(miss.sum()) if cull_applies(tr) else 0)
    assert (hits[1] >= len(f)).any()               # some rays hit a sphere
