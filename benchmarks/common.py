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

from primary_rays import uv_sphere_mesh, camera_rays  # noqa: E402,F401

OUT_DIR = os.environ.get("RAYCAST_BENCH_OUT") or os.path.join(ROOT, "out", "benchmarks")  # tests: a temp dir


def best_time(fn, repeats: int) -> float:
    """Best of `repeats` wall-clock timings of fn() (other jobs share the machine)."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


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


def ray_batches(res: int, seed: int = 0) -> dict:
    """Float32 ray batches on the unit sphere scene: name -> (o, d, tmin, tmax).

    primary: camera_rays(res); shadow: from the primary hit points (offset outwards by 1e-3) to a
    point light at (2, -3, 2), tmax = distance; reflection: mirror direction at the primary hit
    points (offset outwards) - they leave a convex sphere, so most miss after a short traversal;
    incoherent: random origins in the [-1.5, 1.5]^3 box towards random directions.
    """
    o, d, t0, t1 = camera_rays(res)
    n = len(o)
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
    rng = np.random.default_rng(seed)
    io = rng.uniform(-1.5, 1.5, (n, 3))
    idr = rng.normal(size=(n, 3))
    idr /= np.linalg.norm(idr, axis=1, keepdims=True)
    f32 = lambda *a: tuple(np.ascontiguousarray(x, np.float32) for x in a)  # noqa: E731
    m = len(p)
    return {
        "primary": f32(o, d, t0, t1),
        "shadow": f32(p, sd, np.zeros(m), dist),
        "reflection": f32(p, rd, np.zeros(m), np.full(m, np.inf)),
        "incoherent": f32(io, idr, np.zeros(n), np.full(n, np.inf)),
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
