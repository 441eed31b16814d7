"""Runs the whole benchmark suite, writing tables and plots to out/benchmarks/.

    DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so .venv/bin/python benchmarks/run_all.py [--tiny]

Scripts run one after another in subprocesses (so their timings do not overlap); the default sizes
keep the whole suite at a few minutes on 2 cores (vs_embree 1k..1M triangles at 512^2 rays, best of 5;
the accuracy sweep at 160x120 against a 256-spp reference). Pass --full for the brief's sizes (512^2 rays, best of 5).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))

SUITE = {
    "primary_rays": {"quick": ["--sizes", "1000", "100000", "--res", "256"], "full": []},
    "vs_embree": {"quick": ["--repeats", "5"], "full": ["--repeats", "5"]},
    "scaling": {"quick": ["--repeats", "2"], "full": ["--repeats", "5"]},
    "accuracy_time": {"quick": ["--ref-spp", "256", "--repeats", "5"], "full": ["--repeats", "5"]},
    "vs_renderers": {"quick": [], "full": ["--ref-spp", "1024"]},
    "render_pipeline": {"quick": [], "full": []},
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="every script with --tiny (seconds)")
    ap.add_argument("--full", action="store_true", help="the brief's sizes (longer)")
    ap.add_argument("--only", nargs="*", help="script names to run")
    args = ap.parse_args(argv)
    env = dict(os.environ)
    env.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")
    failed = []
    for name, opts in SUITE.items():
        if args.only and name not in args.only:
            continue
        extra = ["--tiny"] if args.tiny else opts["full" if args.full else "quick"]
        cmd = [sys.executable, os.path.join(HERE, f"{name}.py"), *extra]
        print(f"== {name}: {' '.join(extra)}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call(cmd, env=env)
        print(f"== {name}: exit {rc} in {time.perf_counter() - t0:.1f} s", flush=True)
        if rc:
            failed.append(name)
    if failed:
        print("failed:", ", ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
