"""Shared helpers of the benchmark scripts: meshes, ray batches, timing, tables."""
from __future__ import annotations

import os
import platform
import sys
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


OUT_DIR = os.environ.get("RAYCAST_BENCH_OUT") or os.path.join(ROOT, "out", "benchmarks")  # tests: a temp dir


def sample_times(fn, repeats: int) -> list:
    """Wall-clock seconds of `repeats` calls of fn() (other jobs share the machine: take the best)."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def best_time(fn, repeats: int) -> float:
    """Best of `repeats` wall-clock timings of fn()."""
    return min(sample_times(fn, repeats))


def best_interleaved(fns: dict, repeats: int) -> dict:
    """Best wall-clock seconds of each fn in `fns` (name -> fn), the fns called in turn, `repeats`
    rounds: a burst of load from other jobs then slows every contender of a round instead of
    all repeats of one of them. A fn that returns a float reports its own time (e.g. the slowest
    of several worker processes), used instead of the wall clock around it."""
    best = {k: float("inf") for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            r = fn()
            t = r if isinstance(r, float) else time.perf_counter() - t0
            best[k] = min(best[k], t)
    return best


def warmed(fn):
    """fn timed right after one untimed call of itself (a float: best_interleaved uses it as the
    time): each contender of an interleaved round then starts as it would in a run of its own,
    its caches, branch predictors and helper threads warm. Without it, a contender that follows
    another one's run starts cold (measured: 2 to 5 % slower on 2 threads; docs/benchmarks.md,
    stop 17)."""
    def run():
        fn()
        t0 = time.perf_counter()
        r = fn()
        return r if isinstance(r, float) else time.perf_counter() - t0
    return run


def plot_figure(name: str, draw) -> str | None:
    """draw(plt) -> figure, saved as OUT_DIR/name (save_figure); None, with a message, when
    matplotlib is missing (the tables are written anyway)."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no plot")
        return None
    return save_figure(draw(plt), name)


def save_figure(fig, name: str) -> str:
    """tight_layout + savefig into OUT_DIR; returns the path."""
    path = os.path.join(OUT_DIR, name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def uv_sphere_mesh(n_triangles: int):
    """UV sphere (radius 1) with about n_triangles triangles: nu = 2 nv, 2 nu (nv - 1) triangles."""
    nv = max(3, int(round(np.sqrt(n_triangles / 4))))
    nu = 2 * nv
    th = np.linspace(0, np.pi, nv + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    verts = np.concatenate([[[0, 0, 1.0]], ring, [[0, 0, -1.0]]])
    j = np.arange(nu)
    jn = (j + 1) % nu
    faces = [np.stack([np.zeros(nu, int), 1 + j, 1 + jn], 1)]
    i = np.arange(nv - 2)[:, None]
    a, b = 1 + i * nu + j, 1 + i * nu + jn
    faces.append(np.stack([a, a + nu, b + nu], -1).reshape(-1, 3))
    faces.append(np.stack([a, b + nu, b], -1).reshape(-1, 3))
    last = len(verts) - 1
    base = 1 + (nv - 2) * nu
    faces.append(np.stack([base + j, np.full(nu, last), base + jn], 1))
    return verts, np.concatenate(faces).astype(np.int32)


def camera_rays(res: int):
    """res x res pinhole rays from (0, -3, 0) towards the origin, 40 degree field of view."""
    x, y = np.meshgrid((np.arange(res) + 0.5) / res * 2 - 1, 1 - (np.arange(res) + 0.5) / res * 2)
    half = np.tan(np.radians(20.0))
    d = np.stack([x.ravel() * half, np.ones(x.size), y.ravel() * half], 1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.tile([0.0, -3.0, 0.0], (x.size, 1))
    return o, d, np.zeros(x.size), np.full(x.size, np.inf)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical cores, Python {platform.python_version()}, {platform.system()}"


def mesh_scene(n_triangles: int):
    """(Scene, verts, faces): a UV sphere of about n_triangles triangles, one diffuse object."""
    from raycast_core import Material, SceneBuilder
    v, f = uv_sphere_mesh(n_triangles)
    b = SceneBuilder()
    b.add_material(Material())
    b.add_object("sphere")
    b.add_mesh(v, f)
    return b.build(), v, f


def block_order(res: int, block: int = 4) -> np.ndarray:
    """Permutation of a res x res image's row-major pixels into block x block squares (block rows
    top to bottom, blocks left to right, row-major inside a block): the order in which the
    renderer traces a tile's camera rays (cpp/tile.h block_order)."""
    r, c = np.divmod(np.arange(res * res), res)
    key = ((r // block) * ((res + block - 1) // block) + c // block) * block * block + (r % block) * block + c % block
    return np.argsort(key, kind="stable")


def ray_batches(res: int, seed: int = 0, blocks: bool = False) -> dict:
    """Float32 ray batches on the unit sphere scene: name -> (o, d, tmin, tmax).

    primary: camera_rays(res); shadow: from the primary hit points (offset outwards by 1e-3) to a
    point light at (2, -3, 2), tmax = distance; reflection: mirror direction at the primary hit
    points (offset outwards) - they leave a convex sphere, so most miss after a short traversal;
    incoherent: random origins in the [-1.5, 1.5]^3 box towards random directions.
    blocks: also "primary 4x4", "shadow 4x4" and "reflection 4x4", the same rays with the pixels
    in 4 x 4 blocks (block_order; the shadow and reflection rays follow their pixels), as the
    renderer issues them (cpp/tile.h, cpp/camera_shading.h).
    """
    o, d, t0, t1 = camera_rays(res)
    out = _batches(o, d, t0, t1)
    rng = np.random.default_rng(seed)
    n = len(o)
    io = rng.uniform(-1.5, 1.5, (n, 3))
    idr = rng.normal(size=(n, 3))
    idr /= np.linalg.norm(idr, axis=1, keepdims=True)
    out["incoherent"] = _f32(io, idr, np.zeros(n), np.full(n, np.inf))
    if blocks:
        idx = block_order(res)
        b = _batches(o[idx], d[idx], t0[idx], t1[idx])
        out["primary 4x4"] = b["primary"]
        out["shadow 4x4"] = b["shadow"]
        out["reflection 4x4"] = b["reflection"]
    return out


def _f32(*a):
    return tuple(np.ascontiguousarray(x, np.float32) for x in a)


def _batches(o, d, t0, t1) -> dict:
    """primary, shadow and reflection batches of ray_batches from the camera rays, in their order."""
    # Analytic hit points on the unit sphere (the mesh is inscribed, close enough for batches).
    b = np.einsum("ij,ij->i", o, d)
    c = np.einsum("ij,ij->i", o, o) - 1.0
    disc = b * b - c
    hit = disc > 0
    t = np.where(hit, -b - np.sqrt(np.maximum(disc, 0)), 0.0)
    p = o + t[:, None] * d
    nrm = p / np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-12)
    p = p[hit] + 1e-3 * nrm[hit]
    nh = nrm[hit]
    light = np.array([2.0, -3.0, 2.0])
    sd = light - p
    dist = np.linalg.norm(sd, axis=1)
    sd /= dist[:, None]
    rd = d[hit] - 2 * np.einsum("ij,ij->i", d[hit], nh)[:, None] * nh
    m = len(p)
    return {
        "primary": _f32(o, d, t0, t1),
        "shadow": _f32(p, sd, np.zeros(m), dist),
        "reflection": _f32(p, rd, np.zeros(m), np.full(m, np.inf)),
    }


def markdown_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(str(x) for x in r) + " |")
    return "\n".join(lines)


def write_out(name: str, text: str) -> str:
    os.makedirs(OUT_DIR, exist_ok=True)
    path = os.path.join(OUT_DIR, name)
    with open(path, "w") as f:
        f.write(text)
    return path
