"""Scaling of the C++ core: build and trace time vs triangle count, resolution and threads, memory.

  triangles 1k .. 1M (UV sphere, 512^2 primary rays, 1 thread): build time (should grow ~ n log n)
    and per-ray trace time (should grow ~ log n), with build / (n log2 n) and time / log2 n printed;
  resolution 128^2 .. 1024^2 on 100k triangles: Mrays/s (flat = linear in pixels);
  threads 1 .. cores: Mrays/s and speed-up;
  memory per triangle: what the tracer's arrays hold (bvh_info()["memory_bytes"], the capacity of
    every array, BLASes and top level included) and what the single-ray traversals read of it
    (bvh_info()["traversal_bytes"]: wide nodes and leaf packets), both reported by the core; RSS
    deltas are not used because the allocator reuses what the previous size freed.
Table in out/benchmarks/scaling.md, plot in scaling.png.

    .venv/bin/python benchmarks/scaling.py [--tiny]
"""
from __future__ import annotations

import argparse
import gc
import math
import os
import sys

import numpy as np

from common import best_time, camera_rays, machine, markdown_table, mesh_scene, plot_figure, write_out

from raycast_core import RenderSettings  # noqa: E402
from raycast_core.backend_cpp import CppTracer  # noqa: E402


def rays(res):
    return [x.astype(np.float32) for x in camera_rays(res)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    tiny = args.tiny
    reps = 1 if tiny else args.repeats
    sizes = [1000, 10000] if tiny else [1000, 3000, 10000, 30000, 100000, 300000, 1000000]
    res = 64 if tiny else 512
    print(f"machine: {machine()}")
    o, d, t0, t1 = rays(res)
    n = len(o)
    size_rows, plot = [], []
    for size in sizes:
        scene, _, _ = mesh_scene(size)
        T = scene.num_triangles
        gc.collect()
        tr = CppTracer(scene, RenderSettings(threads=1))
        info = tr.bvh_info()
        bt = best_time(lambda: CppTracer(scene, RenderSettings(threads=1)), reps)
        bt2 = best_time(lambda: CppTracer(scene, RenderSettings(threads=0)), reps)
        tt = best_time(lambda: tr.intersect(o, d, t0, t1), reps)
        per_ray = tt / n * 1e9
        size_rows.append((T, f"{bt * 1e3:.1f}", f"{bt2 * 1e3:.1f}", f"{bt / (T * math.log2(T)) * 1e9:.1f}",
                          f"{per_ray:.0f}", f"{per_ray / math.log2(T):.1f}", f"{n / tt / 1e6:.2f}",
                          f"{info['memory_bytes'] / T:.0f}", f"{info['traversal_bytes'] / T:.0f}", info["depth"]))
        plot.append((T, bt, per_ray))
        print(" | ".join(str(x) for x in size_rows[-1]), flush=True)
        del tr
    # resolution and threads on the 100k (tiny: 10k) mesh
    scene, _, _ = mesh_scene(10000 if tiny else 100000)
    tr = CppTracer(scene, RenderSettings(threads=1))
    res_rows = []
    for r in ([32, 64] if tiny else [128, 256, 512, 1024]):
        ro = rays(r)
        tt = best_time(lambda: tr.intersect(*ro), reps)
        res_rows.append((f"{r}x{r}", r * r, f"{tt * 1e3:.1f}", f"{r * r / tt / 1e6:.2f}"))
        print(res_rows[-1], flush=True)
    th_rows = []
    base = None
    for th in range(1, (os.cpu_count() or 1) + 1):
        tr.threads = th
        tt = best_time(lambda: tr.intersect(o, d, t0, t1), reps)
        base = base or tt
        th_rows.append((th, f"{n / tt / 1e6:.2f}", f"{base / tt:.2f}"))
        print(th_rows[-1], flush=True)
    md = ["# Scaling of the C++ core", "", f"machine: {machine()}", "",
          f"## Triangle count ({res}x{res} primary rays, float32 watertight, trace on 1 thread)", "",
          markdown_table(["triangles", "build ms (1 thread)", "build ms (all cores)", "build ns / (n log2 n)",
                          "trace ns/ray", "ns/ray / log2 n", "Mrays/s", "tracer bytes/tri",
                          "traversal bytes/tri", "depth"], size_rows), "",
          f"## Resolution ({scene.num_triangles} triangles, 1 thread)", "",
          markdown_table(["resolution", "rays", "ms", "Mrays/s"], res_rows), "",
          f"## Threads ({scene.num_triangles} triangles, {res}x{res})", "",
          markdown_table(["threads", "Mrays/s", "speed-up"], th_rows), ""]
    path = write_out("scaling.md", "\n".join(md))
    def draw(plt):
        Ts = np.array([p[0] for p in plot], float)
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
        a1.loglog(Ts, [p[1] * 1e3 for p in plot], "o-", label="build (1 thread)")
        a1.loglog(Ts, Ts * np.log2(Ts) * plot[-1][1] * 1e3 / (Ts[-1] * np.log2(Ts[-1])), "k--", label="n log n")
        a1.set_xlabel("triangles"), a1.set_ylabel("ms"), a1.legend()
        a2.semilogx(Ts, [p[2] for p in plot], "o-", label="trace ns/ray")
        a2.semilogx(Ts, np.log2(Ts) * plot[-1][2] / np.log2(Ts[-1]), "k--", label="log n")
        a2.set_xlabel("triangles"), a2.set_ylabel("ns per primary ray"), a2.legend()
        return fig

    plot_figure("scaling.png", draw)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
