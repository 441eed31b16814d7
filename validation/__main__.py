"""CLI: ``python -m validation <scene.blend>... --out DIR [--res-scale F] [--demo] [--aa K]``.

Each .blend is exported with the add-on (bpy), rendered by us, by Mitsuba (Whitted integrator and
aov) and by Cycles at pixel centres; ``--demo`` adds the bpy-free bundled scenes from
``raycast_core.demo_scenes``. Writes DIR/report.html and DIR/report.json, prints one line per
stage, and exits 1 when any scene fails (2 on a usage error, 3 when a scene could not run).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def _progress(scene_no: int, total: int, name: str):
    t0 = time.perf_counter()

    def say(stage: str):
        print(f"[{scene_no}/{total}] {name}: {stage} ... ({time.perf_counter() - t0:.1f} s)",
              flush=True)
    return say


def demo_scenes(res_scale: float):
    from raycast_core import demo_scenes as ds
    w, h = max(8, int(round(160 * res_scale))), max(6, int(round(120 * res_scale)))
    return [("demo: whitted", *ds.whitted_scene(w, h)), ("demo: diffuse", *ds.diffuse_scene(w, h))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m validation", description=__doc__.split("\n")[0])
    ap.add_argument("blends", nargs="*", help=".blend files")
    ap.add_argument("--out", required=True, help="output directory for report.html/json")
    ap.add_argument("--res-scale", type=float, default=1.0,
                    help="resolution factor (blend: of its percentage; demo: of 160x120)")
    ap.add_argument("--demo", action="store_true", help="also run the bundled bpy-free scenes")
    ap.add_argument("--aa", type=int, default=2, help="anti-aliased check: K x K samples (1: off)")
    ap.add_argument("--backend", default="cpp", choices=("cpp", "reference"))
    args = ap.parse_args(argv)
    if not args.blends and not args.demo:
        ap.error("give .blend files and/or --demo")
    from raycast_core import RenderSettings
    from .pipeline import run_blend, run_scene
    from .report import write_report
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [("demo", item) for item in (demo_scenes(args.res_scale) if args.demo else [])]
    jobs += [("blend", b) for b in args.blends]
    runs, errors = [], 0
    for k, (kind, item) in enumerate(jobs, 1):
        name = item[0] if kind == "demo" else Path(item).stem
        say = _progress(k, len(jobs), name)
        try:
            if kind == "demo":
                _, scene, camera = item
                run = run_scene(name, scene, camera, RenderSettings(backend=args.backend),
                                aa_axis=args.aa, cycles=None, progress=say)
                run.notes = list(scene.warnings) + run.notes
            else:
                run = run_blend(item, out, res_scale=args.res_scale, aa=args.aa,
                                backend=args.backend, progress=say)
            runs.append(run)
            say("PASS" if run.passed else "FAIL")
        except Exception as e:          # noqa: BLE001 - report and go on with the next scene
            errors += 1
            print(f"[{k}/{len(jobs)}] {name}: ERROR {type(e).__name__}: {e}", file=sys.stderr)
    if runs:
        html_path, json_path = write_report(runs, out)
        print(f"report: {html_path}\njson:   {json_path}")
    failed = [r.name for r in runs if not r.passed]
    if failed:
        print("FAILED: " + ", ".join(failed))
        return 1
    return 3 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
