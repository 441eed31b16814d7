"""The AVX2 single-ray paths of the float32 core (cpp/bvh8.h, cpp/edge4.h) against the baseline
ones, bit for bit.

On an AVX2 CPU a float32 tracer traverses 8-wide nodes whose far distances are scaled once per ray
(rho_far = 1/d (1 + 12u), bvh8.h) and tests its leaves with 4 double edge functions per AVX
register (Edge4Avx). `RC_NO_AVX2=1` forces the 4-wide SSE traversal (the binary slab test's
arithmetic) and SSE edge functions (Edge4Sse). bvh8.h proves that the 8-wide test enters every box
the 4-wide one enters, and both edge policies are the same IEEE operations, so closest hits (t,
prim id) and occlusion must be identical: the expected values come from the baseline path in a
child process, never from the path under test.

The rays are chosen where a box test that culls too much shows: they hit a grid of axis-aligned
squares exactly at shared edges and vertices (where the hit lies on the faces of flat leaf boxes),
graze those faces at shallow angles, and start on them; plus random rays on a mesh of random triangles.
"""
import functools
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from core_helpers import tracer
from raycast_core import Material, SceneBuilder


def _grid_scene(n=12, jitter=0.0, seed=0):
    """An n x n grid of unit squares at z = 0 (two triangles each), plus a wall of squares at
    x = 0 in the y-z plane: every leaf box is flat in one axis."""
    rng = np.random.default_rng(seed)
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("grid")
    g = np.arange(n + 1, dtype=np.float64) - n / 2
    X, Y = np.meshgrid(g, g, indexing="ij")
    Z = jitter * rng.uniform(-1, 1, X.shape)
    floor = np.stack([X, Y, Z], -1).reshape(-1, 3)
    wall = np.stack([np.zeros_like(X), X, Y + n / 2 + 1e-3], -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, bb, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, bb, c], 1), np.stack([c, d, a], 1)])
    b.add_mesh(floor, faces)
    b.add_mesh(wall, faces)
    return b.build(), floor, wall


def _grid_rays(floor, wall, seed=1):
    """Rays aimed at the grid's vertices and edge midpoints (floor and wall), from far, from close
    up and at grazing angles, and rays that start on a face and leave along it or off it."""
    rng = np.random.default_rng(seed)
    pts = [floor, wall, (floor[:-1] + floor[1:]) / 2, (wall[:-1] + wall[1:]) / 2]
    targets = np.concatenate(pts)
    o_list, d_list = [], []
    for spread, lift in ((20.0, 10.0), (0.5, 0.3), (8.0, 0.05), (8.0, 1e-3)):
        o = targets + rng.uniform(-spread, spread, targets.shape)
        o[:, 2] = np.abs(o[:, 2]) + lift   # above the floor: grazing when lift is small
        d = targets - o
        o_list.append(o)
        d_list.append(d)
    # From a face point along the face (inside the plane) and off it.
    for k in range(2):
        o = targets.copy()
        d = rng.normal(size=targets.shape)
        if k == 0:
            d[: len(floor), 2] = 0.0
        o_list.append(o)
        d_list.append(d)
    o = np.concatenate(o_list).astype(np.float32)
    d = np.concatenate(d_list).astype(np.float32)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    keep = np.all(np.isfinite(d), axis=1)
    return o[keep], d[keep]


def _random_mesh(seed=2):
    rng = np.random.default_rng(seed)
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("m")
    v = rng.uniform(-1, 1, (600, 3))
    f = rng.integers(0, len(v), (900, 3))
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    b.add_mesh(v, f)
    o = rng.uniform(-1.5, 1.5, (20000, 3)).astype(np.float32)
    d = rng.normal(size=(20000, 3)).astype(np.float32)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return b.build(), o, d


@functools.lru_cache(maxsize=1)
def _cases():
    scene, floor, wall = _grid_scene()
    o, d = _grid_rays(floor, wall)
    scene_j, floor_j, wall_j = _grid_scene(jitter=0.25, seed=3)
    oj, dj = _grid_rays(floor_j, wall_j, seed=4)
    scene_m, om, dm = _random_mesh()
    return {"grid": (scene, o, d), "jittered grid": (scene_j, oj, dj), "mesh": (scene_m, om, dm)}


def _results(scene, o, d, packets):
    tr = tracer(scene, threads=1)
    tr.packets = packets
    t, prim = tr.intersect_ids(o, d, np.zeros(len(o), np.float32), np.full(len(o), np.inf, np.float32))
    # Shadow-style: tmax just before each closest hit and just beyond it.
    t1 = np.where(prim >= 0, t, np.float32(50)).astype(np.float32)
    occ = [tr.occluded(o, d, np.zeros(len(o), np.float32), t1 * np.float32(f)) for f in (0.999, 1.001)]
    return t, prim, occ, tr.bvh_info()["node_width"]


_CHILD = textwrap.dedent("""
    import json, sys
    import numpy as np
    sys.path.insert(0, sys.argv[1])
    import test_cpp_bvh8 as m
    out = {}
    for name, (scene, o, d) in m._cases().items():
        t, prim, occ, width = m._results(scene, o, d, packets=False)
        out[name] = {"t": t.view(np.uint32).tolist(), "prim": prim.tolist(),
                     "occ": [x.tolist() for x in occ], "width": width}
    print(json.dumps(out))
""")


@pytest.fixture(scope="module")
def baseline():
    env = dict(os.environ, RC_NO_AVX2="1")
    here = os.path.dirname(os.path.abspath(__file__))
    # -P as in this process (scripts/sanitize.sh): the child imports the same raycast_core._core.
    cmd = [sys.executable] + (["-P"] if sys.flags.safe_path else []) + ["-c", _CHILD, here]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("packets", [False, True], ids=["ray by ray", "packets on"])
@pytest.mark.parametrize("name", ["grid", "jittered grid", "mesh"])
def test_avx2_paths_match_the_baseline_bit_for_bit(baseline, name, packets):
    scene, o, d = _cases()[name]
    t, prim, occ, width = _results(scene, o, d, packets)
    base = baseline[name]
    assert base["width"] == 4  # the child really ran the baseline (4-wide) traversal
    if width != 8:
        pytest.skip("this CPU has no AVX2: both runs took the baseline path")
    hits = prim >= 0
    # The cases must exercise hits on the grid's edges, not only misses.
    assert hits.mean() > 0.3, hits.mean()
    np.testing.assert_array_equal(prim, np.array(base["prim"]))
    np.testing.assert_array_equal(t.view(np.uint32), np.array(base["t"], np.uint32))
    for got, want in zip(occ, base["occ"]):
        np.testing.assert_array_equal(got, np.array(want, bool))


def test_grid_rays_hit_edges_and_vertices():
    """The grid case really aims at shared edges and vertices: many hit points lie on a grid line
    (an integer x or y on the floor), where two or more triangles and leaf boxes meet."""
    scene, o, d = _cases()["grid"]
    t, prim, _, _ = _results(scene, o, d, packets=False)
    hit = prim >= 0
    p = o[hit].astype(np.float64) + t[hit, None].astype(np.float64) * d[hit].astype(np.float64)
    on_floor = np.abs(p[:, 2]) < 1e-4
    frac = np.abs(p[on_floor, :2] - np.round(p[on_floor, :2]))
    on_line = np.any(frac < 1e-4, axis=1)
    assert on_line.sum() > 1000, on_line.sum()
