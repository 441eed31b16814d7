"""Primary-ray throughput of the C++ core (and the NumPy reference on small cases).

Scene: one tessellated UV sphere of ~1k .. ~1M triangles, seen by a pinhole camera whose image
the sphere fills to ~75 % (so most rays hit and traverse deep). Every configuration traces the
same rays. Prints BVH build time (CppTracer construction: conversion + binned SAH build) and
Mrays/s for precision x triangle test x threads, plus the reference where it is affordable.

    .venv/bin/python benchmarks/primary_rays.py            # 1k, 10k, 100k, 1M triangles
    .venv/bin/python benchmarks/primary_rays.py --tiny     # seconds: 1k and 10k, few rays
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from raycast_core import Material, RenderSettings, SceneBuilder  # noqa: E402
from raycast_core.backend_cpp import CppTracer  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import best_time, camera_rays, uv_sphere_mesh  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="a seconds-long run (1k and 10k triangles, 64^2 rays)")
    ap.add_argument("--sizes", type=int, nargs="*", help="triangle counts (default 1e3 1e4 1e5 1e6)")
    ap.add_argument("--res", type=int, help="image side in pixels (default 512)")
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2], help="thread counts (default 1 2)")
    ap.add_argument("--repeats", type=int, default=3, help="best of N timings (default 3)")
    ap.add_argument("--reference-max", type=int, default=2000,
                    help="largest triangle count the NumPy reference runs on (default 2000)")
    args = ap.parse_args(argv)
    sizes = args.sizes or ([1000, 10000] if args.tiny else [1000, 10000, 100000, 1000000])
    res = args.res or (64 if args.tiny else 512)
    repeats = 1 if args.tiny else args.repeats
    o, d, tmin, tmax = camera_rays(res)
    n = len(o)
    print(f"primary rays: {n} ({res}x{res}), cores available: {os.cpu_count()}")
    print(f"{'triangles':>10} {'backend':>9} {'precision':>9} {'triangle test':>15} {'threads':>7} "
          f"{'build s':>8} {'Mrays/s':>8} {'hit %':>6}")
    rows = []
    for size in sizes:
        v, f = uv_sphere_mesh(size)
        b = SceneBuilder()
        b.add_material(Material())
        b.add_object("sphere")
        b.add_mesh(v, f)
        scene = b.build()
        T = scene.num_triangles
        for prec in ("float32", "float64"):
            for tri in ("watertight", "moller_trumbore"):
                t0 = time.perf_counter()
                tracer = CppTracer(scene, RenderSettings(precision=prec, triangle_test=tri, threads=1))
                build = time.perf_counter() - t0
                ro, rd = o.astype(prec), d.astype(prec)
                rt0, rt1 = tmin.astype(prec), tmax.astype(prec)
                for th in args.threads:
                    tracer.threads = th
                    hits = tracer.intersect(ro, rd, rt0, rt1)
                    sec = best_time(lambda: tracer.intersect(ro, rd, rt0, rt1), repeats)
                    rate = n / sec / 1e6
                    hit = 100.0 * np.mean(hits.prim_id >= 0)
                    rows.append((T, "cpp", prec, tri, th, build, rate, hit))
                    print(f"{T:>10} {'cpp':>9} {prec:>9} {tri:>15} {th:>7} {build:>8.3f} {rate:>8.3f} {hit:>6.1f}",
                          flush=True)
        if T <= args.reference_max:
            from raycast_core.reference.tracer import ReferenceTracer
            m = min(n, 4096)
            for prec in ("float32", "float64"):
                ref = ReferenceTracer(scene, RenderSettings(precision=prec, backend="reference"))
                ro, rd = o[:m].astype(prec), d[:m].astype(prec)
                rt0, rt1 = tmin[:m].astype(prec), tmax[:m].astype(prec)
                sec = best_time(lambda: ref.intersect(ro, rd, rt0, rt1), 1)
                rate = m / sec / 1e6
                print(f"{T:>10} {'reference':>9} {prec:>9} {'watertight':>15} {'-':>7} {'-':>8} {rate:>8.3f} "
                      f"{'':>6}", flush=True)
                rows.append((T, "reference", prec, "watertight", 0, 0.0, rate, float("nan")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
