"""The same scene at the same resolution: our engine vs Mitsuba 3 (llvm_ad_rgb Whitted integrator of
validation/) vs Cycles (CPU, bpy): time to equal error.

Scene: blend_files/whitted.blend exported by the add-on (falls back to demo_scenes.whitted_scene
when bpy is missing; Cycles is then skipped with a message). Each renderer renders at increasing
sample counts; the error is the RMSE of linear RGB against a converged image: ours and Mitsuba
against our float64 high-spp render (both compute the same Whitted model, box-filtered pixels),
Cycles against its own high-spp render (it is a path tracer: its converged image is a different
model, the RMSE between the two converged images is printed as the model gap). The figure is the
time to reach the error our engine reaches at --target-spp samples. Mitsuba's first render
includes the LLVM JIT compile; it is shown separately (first minus second render of the same spp).

    DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so .venv/bin/python benchmarks/vs_renderers.py
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

from common import ROOT, machine, markdown_table, write_out

from raycast_core import RenderSettings, demo_scenes, plan_effects, render  # noqa: E402


def rmse(a, b):
    return float(np.sqrt(np.mean((np.asarray(a, float)[..., :3] - np.asarray(b, float)[..., :3]) ** 2)))


def load_scene(width: int):
    blend = os.path.join(ROOT, "blend_files", "whitted.blend")
    try:
        import bpy  # noqa: F401
        from validation.cycles_reference import load_and_export
        import bpy as _b
        _b.ops.wm.open_mainfile(filepath=blend)
        scale = width / _b.context.scene.render.resolution_x / (_b.context.scene.render.resolution_percentage / 100)
        scene, cam, _, _ = load_and_export(blend, scale)
        return scene, cam, "blend_files/whitted.blend (add-on export)", True
    except Exception as e:
        print(f"bpy/blend unavailable ({type(e).__name__}: {e}): demo_scenes.whitted_scene, no Cycles")
        s, c = demo_scenes.whitted_scene(width, width * 3 // 4)
        return s, c, "demo_scenes.whitted_scene", False


def cycles_runs(spps, ref_spp):
    import bpy
    from validation.cycles_reference import configure_pixel_centre, render_cycles
    bscene = bpy.context.scene
    configure_pixel_centre(bscene, direct_only=True)
    bscene.cycles.filter_width = 1.0  # box over the pixel, like our box filter
    bscene.cycles.device = "CPU"
    out = {}
    tmp = tempfile.mkdtemp()
    for s in list(spps) + [ref_spp]:
        bscene.cycles.samples = s
        t0 = time.perf_counter()
        p = render_cycles(bscene, os.path.join(tmp, f"c{s}.exr"))
        out[s] = (time.perf_counter() - t0, p.rgb)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="seconds: 32 px wide, ours only (no Mitsuba/Cycles)")
    ap.add_argument("--width", type=int)
    ap.add_argument("--ref-spp", type=int)
    ap.add_argument("--target-spp", type=int, default=16)
    ap.add_argument("--no-cycles", action="store_true")
    ap.add_argument("--no-mitsuba", action="store_true")
    args = ap.parse_args(argv)
    W = args.width or (32 if args.tiny else 160)
    ref_spp = args.ref_spp or (16 if args.tiny else 1024)
    spps = [1, 4] if args.tiny else [1, 4, 16, 64]
    print(f"machine: {machine()}")
    if args.tiny:
        scene, cam, src, have_bpy = *demo_scenes.whitted_scene(W, W * 3 // 4), "demo_scenes.whitted_scene", False
    else:
        scene, cam, src, have_bpy = load_scene(W)
    H = cam.height
    st = RenderSettings()
    ref = render(scene, cam, st.with_(precision="float64", samples=ref_spp)).combined
    rows, curves = [], {}
    for s in spps:
        t0 = time.perf_counter()
        img = render(scene, cam, st.with_(samples=s)).combined
        t = time.perf_counter() - t0
        rows.append(("ours (C++, all cores)", s, f"{t:.3f}", f"{rmse(img, ref):.2e}", ""))
        curves.setdefault("ours", []).append((s, t, rmse(img, ref)))
    notes = []
    if not args.tiny and not args.no_mitsuba:
        try:
            from validation.whitted_mitsuba import WhittedMitsuba
            t0 = time.perf_counter()
            m = WhittedMitsuba(scene, cam, plan_effects(scene, st))
            t_init = time.perf_counter() - t0
            first = m.render(1).time_s
            for k in (1, 2, 4, 8):
                r = m.render(k)
                e = rmse(r.combined, ref)
                jit = f"first render {first:.2f} s (JIT compile ~{first - r.time_s:.2f} s), scene load {t_init:.2f} s" \
                    if k == 1 else ""
                rows.append(("Mitsuba llvm_ad_rgb Whitted", k * k, f"{r.time_s:.3f}", f"{e:.2e}", jit))
                curves.setdefault("mitsuba", []).append((k * k, r.time_s, e))
        except Exception as e:
            notes.append(f"Mitsuba skipped: {type(e).__name__}: {e}")
    if not args.tiny and have_bpy and not args.no_cycles:
        try:
            runs = cycles_runs(spps, 256)
            cref = runs[256][1]
            for s in spps:
                t, img = runs[s]
                rows.append(("Cycles CPU (vs own 256 spp)", s, f"{t:.3f}", f"{rmse(img, cref):.2e}", ""))
                curves.setdefault("cycles", []).append((s, t, rmse(img, cref)))
            notes.append(f"model gap: RMSE(Cycles 256 spp, ours {ref_spp} spp) = {rmse(cref, ref):.2e} "
                         "(path tracing vs Whitted; Cycles' errors are against its own converged image)")
        except Exception as e:
            notes.append(f"Cycles skipped: {type(e).__name__}: {e}")
    elif not args.tiny:
        notes.append("Cycles skipped: bpy or blend_files/whitted.blend not available")
    target = next((e for s, t, e in curves["ours"] if s == args.target_spp), curves["ours"][-1][2])
    eq = []
    for name, c in curves.items():
        ok = [(t, s) for s, t, e in c if e <= target * 1.0001]
        eq.append((name, f"{ok[0][0]:.3f} s at {ok[0][1]} spp" if ok else "not reached"))
    for r in rows:
        print(" | ".join(str(x) for x in r))
    for n in notes:
        print(n)
    md = ["# Our engine vs Mitsuba vs Cycles", "", f"machine: {machine()}", "",
          f"Scene: {src}, {W}x{H}; reference: ours float64 {ref_spp} spp.", "",
          markdown_table(["renderer", "spp", "time s", "RMSE", "notes"], rows), "",
          f"## Time to equal error (target: our error at {args.target_spp} spp = {target:.2e})", "",
          markdown_table(["renderer", "time to target"], eq), ""] + [f"- {n}" for n in notes] + [""]
    path = write_out("vs_renderers.md", "\n".join(md))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
