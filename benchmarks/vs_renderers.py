"""Every bundled scene at the same resolution: our engine vs Mitsuba 3 (llvm_ad_rgb Whitted
integrator of validation/) vs Cycles (CPU, bpy): time to equal error.

Scenes: blend_files/<name>.blend (default: every bundled .blend; ``--scenes`` picks some), each
exported by the add-on at ``--width`` pixels along its longer side (default 160: 160x120 for the
320x240 scenes, 120x160 for portrait.blend; the aspect ratio, camera and lens shift come from the
blend). Without bpy the run falls back to demo_scenes.whitted_scene, ours and Mitsuba only.

Each renderer renders at a ladder of sample counts; the error is the RMSE of linear RGB against a
converged image of its own model:
* ours and Mitsuba against our float64 ``--ref-spp`` render (default 256, lowered from 1024 to keep
  ten scenes within about 5 minutes on 2 cores): both compute the same Whitted model with a
  deterministic sub-pixel pattern and box-filtered pixels, so their error is the anti-aliasing
  error;
* Cycles (a path tracer, configured as validation/cycles_reference.py does: direct light only on
  diffuse surfaces, box pixel filter of 1 px, no denoising, no adaptive sampling) against its own
  ``--cycles-ref-spp`` render (default 256, seed 0), as before. The ladder renders use seed 0 too
  and each is a prefix of the reference's samples, so RMSE-vs-reference *under*-states Cycles'
  error (by sqrt(1 - s/R) in expectation; measured 0.71-0.74x at 128 of 256 spp). A second estimate
  is printed beside it: every rung is also rendered with seed 1 and RMSE(seed 0, seed 1)/sqrt(2) is
  the RMS error against Cycles' converged image if the two seeds are independent; they are not
  always (at 1 spp portrait and suzanne render identical images under both seeds, estimate 0), so
  it too can only under-state. Cycles' error is the larger of the two: it never over-states Cycles'
  error, so it does not tilt the comparison towards ours. The RMSE between the two converged images (Cycles vs
  ours) is printed per scene as the model gap.

The target is the error our engine reaches at ``--target-spp`` samples (default 16). A renderer's
time to target is interpolated (log time vs log error) between the last rung above the target and
the first one at or below it (both rungs are shown); a renderer whose ladder ends above the target
reports "not reached (> t)". Ours and Cycles rungs take the best of two timings (the machine is
shared). Mitsuba (a Python-driven wavefront integrator: 11-86 s for 16 spp at 160x120 in the runs
so far) runs only on ``--mitsuba-scenes`` (default: whitted) with a ladder that stops once it
reaches the target; its first render includes the LLVM JIT compile, shown separately (first minus
second 1-spp render; near 0 when Dr.Jit's kernel cache in ~/.drjit already holds the kernels).

    DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so .venv/bin/python benchmarks/vs_renderers.py
        [--scenes whitted cornell ...] [--mitsuba-scenes whitted ...] [--no-cycles] [--no-mitsuba]
"""
from __future__ import annotations

import argparse
import glob
import math
import os
import sys
import tempfile
import time

import numpy as np

from common import ROOT, machine, markdown_table, write_out

from raycast_core import RenderSettings, demo_scenes, plan_effects, render  # noqa: E402

LLVM = "/usr/lib/x86_64-linux-gnu/libLLVM-19.so"
BLEND_DIR = os.path.join(ROOT, "blend_files")
BUNDLED = sorted(os.path.splitext(os.path.basename(p))[0]
                 for p in glob.glob(os.path.join(BLEND_DIR, "*.blend")))


def rmse(a, b):
    return float(np.sqrt(np.mean((np.asarray(a, float)[..., :3] - np.asarray(b, float)[..., :3]) ** 2)))


def load_scene(name: str, width: int):
    """(Scene, camera) of blend_files/<name>.blend exported at `width` px along its longer side;
    bpy.context.scene is that blend afterwards (Cycles renders it at the same resolution)."""
    import bpy
    from validation.cycles_reference import load_and_export
    blend = os.path.join(BLEND_DIR, name + ".blend")
    bpy.ops.wm.open_mainfile(filepath=blend)
    r = bpy.context.scene.render
    scale = width / max(r.resolution_x, r.resolution_y) / (r.resolution_percentage / 100)
    scene, cam, _, warnings = load_and_export(blend, scale)
    return scene, cam, warnings


def timed(fn, repeats: int):
    best, out = math.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def cycles_runs(spps, ref_spp, shape, repeats=2, target=None):
    """(the seed-0 reference rgb, [(spp, best time s, RMSE vs reference, RMSE(seed 0, seed 1)/sqrt 2)]);
    the ladder stops at the first rung where both errors are <= target."""
    import bpy
    from validation.cycles_reference import configure_pixel_centre, render_cycles
    bscene = bpy.context.scene
    configure_pixel_centre(bscene, direct_only=True)
    bscene.cycles.filter_width = 1.0  # box over the pixel, like our box filter
    bscene.cycles.device = "CPU"
    tmp = tempfile.mkdtemp()

    def one(s, seed, tag=""):
        bscene.cycles.samples = s
        bscene.cycles.seed = seed
        t0 = time.perf_counter()
        p = render_cycles(bscene, os.path.join(tmp, f"c{s}_{seed}{tag}.exr"))
        t = time.perf_counter() - t0
        if p.rgb.shape[:2] != shape:
            raise RuntimeError(f"Cycles image {p.rgb.shape[:2]} != ours {shape}")
        return t, p.rgb

    one(1, 0, "warm")                  # kernel load / first sync outside the timings
    cref = one(ref_spp, 0, "ref")[1]
    out = []
    for s in spps:
        t0, a = one(s, 0)
        t1, b = one(s, 1)
        t = min([t0, t1] + [one(s, 0)[0] for _ in range(repeats - 2)])
        e_ref, e_2 = rmse(a, cref), rmse(a, b) / math.sqrt(2)
        out.append((s, t, e_ref, e_2))
        if target is not None and max(e_ref, e_2) <= target * 1.0001:
            break
    return cref, out


def time_to_target(curve, target):
    """curve: [(spp, time, error)] in ladder order -> (seconds or None if not reached, text,
    a lower bound: the time of the last rung above the target)."""
    prev = None
    for s, t, e in curve:
        if e <= target * 1.0001:
            if prev is None or prev[2] <= e or prev[1] <= 0 or e <= 0 or e >= target * 0.9999:
                return t, f"{t:.3f} s ({s} spp)", 0.0
            s0, t0, e0 = prev
            f = min(max(math.log(target / e0) / math.log(e / e0), 0.0), 1.0)
            ti = math.exp(math.log(t0) + f * (math.log(t) - math.log(t0)))
            return ti, f"{ti:.3f} s ({s0}-{s} spp: {t0:.3f}-{t:.3f} s)", t0
        prev = (s, t, e)
    if not curve:
        return None, "no runs", 0.0
    s, t, e = curve[-1]
    return None, f"not reached (> {t:.3f} s; {e:.2e} at {s} spp)", t


def run_scene(name, scene, cam, args, do_cycles, do_mitsuba, rows, notes):
    st = RenderSettings()
    W, H = cam.width, cam.height
    render(scene, cam, st.with_(samples=1))    # import (any editable rebuild), caches: not timed
    t0 = time.perf_counter()
    ref = render(scene, cam, st.with_(precision="float64", samples=args.ref_spp)).combined
    t_ref = time.perf_counter() - t0
    curves = {}
    for s in args.spp:
        t, img = timed(lambda: render(scene, cam, st.with_(samples=s)).combined, args.repeats)
        e = rmse(img, ref)
        rows.append((name, "ours (C++, all cores)", s, f"{t:.3f}", f"{e:.2e}", "", ""))
        curves.setdefault("ours", []).append((s, t, e))
    target = next((e for s, t, e in curves["ours"] if s == args.target_spp), curves["ours"][-1][2])
    status = {"mitsuba": "not run", "cycles": "not run"}
    if do_mitsuba:
        try:
            from validation.whitted_mitsuba import WhittedMitsuba
            t0 = time.perf_counter()
            m = WhittedMitsuba(scene, cam, plan_effects(scene, st))
            t_init = time.perf_counter() - t0
            if not m.variant.startswith("llvm"):
                raise RuntimeError(f"variant {m.variant} (one ray at a time), not llvm_ad_rgb: "
                                   + "; ".join(m.notes))
            first = m.render(1).time_s
            for s in args.mitsuba_spp:
                k = int(round(math.sqrt(s)))
                r = m.render(k)
                e = rmse(r.combined, ref)
                jit = (f"first render {first:.2f} s (JIT compile ~{first - r.time_s:.2f} s), "
                       f"scene load {t_init:.2f} s") if k == 1 else ""
                rows.append((name, "Mitsuba llvm_ad_rgb Whitted", k * k, f"{r.time_s:.3f}",
                             f"{e:.2e}", "", jit))
                curves.setdefault("mitsuba", []).append((k * k, r.time_s, e))
                if e <= target * 1.0001:
                    break
            status["mitsuba"] = None
        except Exception as ex:
            status["mitsuba"] = f"failed ({type(ex).__name__})"
            notes.append(f"{name}: Mitsuba failed: {type(ex).__name__}: {ex}")
    if do_cycles:
        try:
            cref, runs = cycles_runs(args.cycles_spp, args.cycles_ref_spp, (H, W), args.repeats,
                                     target)
            for s, t, e_ref, e_2 in runs:
                rows.append((name, f"Cycles CPU (vs own {args.cycles_ref_spp} spp)", s, f"{t:.3f}",
                             f"{e_ref:.2e}", f"{e_2:.2e}", ""))
                curves.setdefault("cycles", []).append((s, t, max(e_ref, e_2)))
            notes.append(f"{name}: model gap RMSE(Cycles {args.cycles_ref_spp} spp, ours "
                         f"{args.ref_spp} spp) = {rmse(cref, ref):.2e}")
            status["cycles"] = None
        except Exception as ex:
            status["cycles"] = f"failed ({type(ex).__name__})"
            notes.append(f"{name}: Cycles failed: {type(ex).__name__}: {ex}")
    eq = {k: time_to_target(c, target) for k, c in curves.items()}
    notes.append(f"{name}: {W}x{H}, ours float64 {args.ref_spp}-spp reference in {t_ref:.1f} s")
    return target, eq, status


def verdict(eq):
    """(winner text, ours wins? or None when no rival ran) from the times to target."""
    ours = eq["ours"][0]
    rivals = {label: eq[key] for key, label in (("cycles", "Cycles"), ("mitsuba", "Mitsuba"))
              if key in eq}
    if not rivals:
        return "ours only (no rival ran)", None
    faster, undecided, beaten = [], [], []
    for label, (t, _, lower) in rivals.items():
        if t is not None and t <= ours:
            faster.append(f"{label} {ours / t:.2f}x faster ({t:.3f} s vs ours {ours:.3f} s)")
        elif t is None and lower <= ours:
            undecided.append(f"{label} did not reach the target within its ladder "
                             f"(> {lower:.3f} s, ours {ours:.3f} s)")
        elif t is None:
            beaten.append(f"{label} > {lower / ours:.1f}x slower")
        else:
            beaten.append(f"{label} {t / ours:.2f}x slower")
    if faster:
        return "**" + "; ".join(faster) + ": ours loses**", False
    if undecided:
        return "undecided: " + "; ".join(undecided), False
    return "ours (" + ", ".join(beaten) + ")", True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="seconds: 32 px wide, ours only (no Mitsuba/Cycles)")
    ap.add_argument("--scenes", nargs="+", metavar="NAME", help=f"default: all of {' '.join(BUNDLED)}")
    ap.add_argument("--mitsuba-scenes", nargs="*", metavar="NAME", default=["whitted"],
                    help="scenes Mitsuba renders (default: whitted; it takes ~1-2 min per scene)")
    ap.add_argument("--width", type=int, help="pixels along the longer side (default 160)")
    ap.add_argument("--ref-spp", type=int, help="ours float64 reference (default 256)")
    ap.add_argument("--target-spp", type=int, default=16)
    ap.add_argument("--spp", type=int, nargs="+", help="ours' ladder (default 1 4 16 64)")
    ap.add_argument("--cycles-spp", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32, 64, 128],
                    help="stops at the first rung where both error estimates reach the target")
    ap.add_argument("--cycles-ref-spp", type=int, default=256)
    ap.add_argument("--mitsuba-spp", type=int, nargs="+", default=[1, 4, 16, 64],
                    help="square numbers; stops at the first that reaches the target")
    ap.add_argument("--repeats", type=int, default=2, help="timings per ours/Cycles rung (best)")
    ap.add_argument("--no-cycles", action="store_true")
    ap.add_argument("--no-mitsuba", action="store_true")
    args = ap.parse_args(argv)
    if os.path.exists(LLVM):
        os.environ.setdefault("DRJIT_LIBLLVM_PATH", LLVM)
    W = args.width or (32 if args.tiny else 160)
    args.ref_spp = args.ref_spp or (16 if args.tiny else 256)
    args.spp = args.spp or ([1, 4] if args.tiny else [1, 4, 16, 64])
    if args.tiny:
        args.repeats = 1
    names = args.scenes or BUNDLED
    unknown = [n for n in names + list(args.mitsuba_scenes) if n not in BUNDLED]
    if unknown and not args.tiny:
        ap.error(f"unknown scene(s) {unknown}; bundled: {BUNDLED}")
    print(f"machine: {machine()}", flush=True)
    t_run = time.perf_counter()
    have_bpy = False
    if not args.tiny:
        try:
            import bpy  # noqa: F401
            have_bpy = True
        except Exception as e:
            print(f"bpy unavailable ({type(e).__name__}: {e}): demo_scenes.whitted_scene, no Cycles")
    rows, notes, summary, wins, losses, nocomp = [], [], [], [], [], []
    if args.tiny or not have_bpy:
        jobs = [("demo_whitted", None)]
    else:
        jobs = [(n, n) for n in names]
    for name, blend in jobs:
        t_scene = time.perf_counter()
        if blend is None:
            scene, cam = demo_scenes.whitted_scene(W, W * 3 // 4)
        else:
            try:
                scene, cam, warnings = load_scene(blend, W)
                for w in warnings:
                    notes.append(f"{name}: export warning: {w}")
            except Exception as e:
                notes.append(f"{name}: export failed, scene skipped: {type(e).__name__}: {e}")
                summary.append((name, "-", "-", "export failed", "not run", "not run", "-"))
                continue
        do_m = not args.tiny and not args.no_mitsuba and (
            (blend or "whitted") in args.mitsuba_scenes)
        do_c = not args.tiny and have_bpy and blend is not None and not args.no_cycles
        try:
            target, eq, status = run_scene(name, scene, cam, args, do_c, do_m, rows, notes)
        except Exception as e:
            notes.append(f"{name}: our render failed, scene skipped: {type(e).__name__}: {e}")
            summary.append((name, f"{cam.width}x{cam.height}", "-", "render failed", "-", "-", "-"))
            continue
        cyc = status["cycles"] or eq["cycles"][1]
        mit = status["mitsuba"] or eq["mitsuba"][1]
        win, ok = verdict(eq)
        (nocomp if ok is None else wins if ok else losses).append(name)
        summary.append((name, f"{cam.width}x{cam.height}", f"{target:.2e}", eq["ours"][1], cyc, mit, win))
        print(f"== {name}: target {target:.2e}; ours {eq['ours'][1]}; Cycles {cyc}; Mitsuba {mit}; "
              f"{win} ({time.perf_counter() - t_scene:.1f} s)", flush=True)
    for r in rows:
        print(" | ".join(str(x) for x in r))
    for n in notes:
        print(n)
    if wins or losses:
        final = (f"Ours wins on {len(wins)} of {len(wins) + len(losses)} scenes: "
                 f"{', '.join(wins) or 'none'}; does not win on: {', '.join(losses) or 'none'}."
                 + (f" No rival ran on: {', '.join(nocomp)}." if nocomp else ""))
    else:
        final = "No rival renderer ran: no comparison."
    wall = time.perf_counter() - t_run
    print(final)
    print(f"total {wall:.1f} s")
    md = ["# Our engine vs Mitsuba vs Cycles", "", f"machine: {machine()}", "",
          f"Scenes at {W} px along the longer side; reference: ours float64 {args.ref_spp} spp "
          f"(ours, Mitsuba), Cycles' own {args.cycles_ref_spp} spp (Cycles; 2-seed column: "
          "RMSE(seed 0, seed 1)/sqrt 2; Cycles' time to target uses the larger of its two "
          "errors, both of which understate it). Times: best of "
          f"{args.repeats} (ours, Cycles). Mitsuba only on: "
          f"{', '.join(args.mitsuba_scenes) if do_any_mitsuba(args) else 'none'}. Run took {wall:.0f} s.", "",
          markdown_table(["scene", "renderer", "spp", "time s", "RMSE", "RMSE 2-seed", "notes"], rows), "",
          f"## Time to equal error (target: our error at {args.target_spp} spp)", "",
          markdown_table(["scene", "res", "target RMSE", "ours", "Cycles CPU",
                          "Mitsuba", "winner"], summary), "",
          final, ""] + [f"- {n}" for n in notes] + [""]
    path = write_out("vs_renderers.md", "\n".join(md))
    print(f"wrote {path}")
    return 0


def do_any_mitsuba(args) -> bool:
    return not args.tiny and not args.no_mitsuba and bool(args.mitsuba_scenes)


if __name__ == "__main__":
    sys.exit(main())
