"""Whole renders on the C++ backend: the C++ tile path (CppTracer.render_tile) vs the NumPy path.

The bundled Whitted scene at 16 spp (160x120 and 640x480, box filter; 160x120 also with
Blackman-Harris), rendered by ``render()`` twice per round: the default C++ tile path (samples,
camera rays, shading and splat in one C++ call per tile, cpp/tile.h) and ``_cpp_film=False``
(NumPy sample positions, camera rays and splat around the same C++ shade). Rounds are
interleaved after one warm-up render of each, the order alternating, and medians reported, so load from other jobs hits both.
Stage times are RenderStats.times: camera_rays, trace_shade, reconstruct; "other" is the rest of
the render (data passes, tile bookkeeping). The two pictures are compared as a check.
Table in out/benchmarks/render_pipeline.md.

    .venv/bin/python benchmarks/render_pipeline.py [--tiny] [--repeats N] [--threads T]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from common import machine, markdown_table, write_out

import raycast_core as rc  # noqa: E402
from raycast_core.demo_scenes import whitted_scene  # noqa: E402

STAGES = ("camera_rays", "trace_shade", "reconstruct")


def run(scene, cam, settings, numpy_path: bool):
    t0 = time.perf_counter()
    r = rc.render(scene, cam, settings, _cpp_film=not numpy_path)
    wall = time.perf_counter() - t0
    t = r.stats.times
    other = t["total"] - t["build"] - sum(t[s] for s in STAGES)
    return r, dict(wall=wall, **{s: t[s] for s in STAGES}, other=other)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="seconds: 40x30 at 4 spp, one round")
    ap.add_argument("--repeats", type=int, default=5, help="interleaved rounds (median; default 5)")
    ap.add_argument("--threads", type=int, default=0, help="tracer threads (default 0 = all cores)")
    args = ap.parse_args(argv)
    if args.tiny:
        cases, spp, repeats = [(40, 30, "box"), (40, 30, "blackman_harris")], 4, 1
    else:
        cases = [(160, 120, "box"), (160, 120, "blackman_harris"), (640, 480, "box")]
        spp, repeats = 16, args.repeats
    print(f"machine: {machine()}\nWhitted scene, {spp} spp, threads={args.threads}, "
          f"{repeats} interleaved rounds, medians", flush=True)
    header = ["image", "filter", "path", "render ms", "camera_rays ms", "trace_shade ms", "reconstruct ms",
              "other ms", "speed-up", "same picture"]
    rows = []
    for w, h, filt in cases:
        scene, cam = whitted_scene(w, h)
        s = rc.RenderSettings(samples=spp, pixel_filter=filt, threads=args.threads)
        samples = {"numpy": [], "cpp": []}
        pictures = {}
        for path in ("numpy", "cpp"):           # warm-up (first import, caches), not timed
            run(scene, cam, s, numpy_path=path == "numpy")
        for k in range(repeats):
            order = ("numpy", "cpp") if k % 2 == 0 else ("cpp", "numpy")
            for path in order:
                r, t = run(scene, cam, s, numpy_path=path == "numpy")
                samples[path].append(t)
                pictures[path] = r.combined
        same = np.array_equal(pictures["numpy"], pictures["cpp"])
        if not same:
            same = f"max diff {np.abs(pictures['numpy'] - pictures['cpp']).max():.1e}"
        med = {p: {key: statistics.median(t[key] for t in v) for key in v[0]} for p, v in samples.items()}
        for path, label in (("numpy", "NumPy samples/rays/splat (before)"), ("cpp", "C++ tile (after)")):
            m = med[path]
            rows.append((f"{w}x{h}", filt, label, f"{m['wall'] * 1e3:.1f}",
                         *(f"{m[s_] * 1e3:.1f}" for s_ in STAGES), f"{m['other'] * 1e3:.1f}",
                         f"{med['numpy']['wall'] / m['wall']:.2f}", same))
            print(" | ".join(str(x) for x in rows[-1]), flush=True)
    md = ["# Render pipeline: C++ tile path vs NumPy samples, rays and splat", "",
          f"machine: {machine()}", "",
          f"Whitted scene, {spp} spp, threads={args.threads}, {repeats} interleaved rounds, medians.", "",
          markdown_table(header, rows), ""]
    print("wrote", write_out("render_pipeline.md", "\n".join(md)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
