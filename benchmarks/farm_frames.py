"""Frames per minute of ``python -m farm render`` on this machine for 1 and 2 Dask workers.

    .venv/bin/python benchmarks/farm_frames.py [--frames 8] [--scene blend_files/whitted.blend]
                                               [--workers 1,2] [--threads 0]

Each configuration renders the frames into a fresh temporary folder (nothing skipped) on a
LocalCluster, like the CLI. Wall time counts the cluster start, the plan task and every frame
subprocess (bpy import + add-on + .blend load + render + verify + rename): the cost a farm user
pays. The per-frame render time the engine reports is printed alongside.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def run(scene, frames, workers, threads):
    from farm.cluster import connect
    from farm.render import render_frames
    with tempfile.TemporaryDirectory(prefix="farm-bench-") as d:
        t0 = time.perf_counter()
        with connect(None, workers) as client:
            t1 = time.perf_counter()
            r = render_frames(client, scene, f"1-{frames}", os.path.join(d, "f_"),
                              threads=threads, echo=lambda s: None)
        t2 = time.perf_counter()
    assert r.exit_code == 0 and len(r.frames("ok")) == frames, r.summary()
    per = [x["seconds"] for x in r.results.values()]
    eng = [x["engine"].get("seconds") or 0 for x in r.results.values()]
    return {"workers": workers, "wall": t2 - t0, "start": t1 - t0, "frames_wall": t2 - t1,
            "task": statistics.median(per), "engine": statistics.median(eng),
            "size": f"{r.plan['width']}x{r.plan['height']}"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--scene", default=os.path.join(ROOT, "blend_files", "whitted.blend"))
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--threads", type=int, default=None,
                    help="engine threads per frame (default: the scene's, 0 = all cores)")
    a = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    rows = [run(a.scene, a.frames, int(w), a.threads) for w in a.workers.split(",")]
    print(f"{os.path.basename(a.scene)} {rows[0]['size']}, {a.frames} frames, "
          f"{os.cpu_count()} cores, load average {load0:.1f} -> {os.getloadavg()[0]:.1f} "
          "(other work on the machine skews the table)")
    print(f"{'workers':>7} {'wall s':>8} {'start s':>8} {'frames/min':>11} {'f/min excl start':>17}"
          f" {'task s (median)':>16} {'render s (median)':>18}")
    for x in rows:
        print(f"{x['workers']:>7} {x['wall']:>8.1f} {x['start']:>8.1f} "
              f"{60 * a.frames / x['wall']:>11.1f} {60 * a.frames / x['frames_wall']:>17.1f} "
              f"{x['task']:>16.2f} {x['engine']:>18.3f}")


if __name__ == "__main__":
    main()
