"""What accuracy costs in time: sweep every accuracy setting on the bundled scenes.

Scenes: the Whitted scene, the diffuse scene, and the Whitted scene 1e5 from the origin ("far").
For each point (one setting changed from the defaults, or a combination): render time (median of
repeated renders in this process), RMSE of the linear RGB against a converged reference (float64,
high spp, world space, same scene and resolution), RMSE against Mitsuba's llvm_ad_rgb Whitted integrator
(validation/) for the 1-spp points where it is cheap, and robustness failure counts:
  self-hits: reflection and shadow rays spawned (with the point's offset strategy, in its precision)
    from camera hits on whitted_scene(offset=(1e5, 0, 0)) (far from the origin) that hit the very
    primitive they start on (floor triangles are flat and spheres convex, so any such hit is wrong);
  leaks: rays from inside a closed 20k-triangle UV sphere aimed exactly at its vertices and edge
    midpoints (the seams) that miss it.
Outputs out/benchmarks/accuracy_time.md (table) and accuracy_time.png (time vs error, Pareto front).

    .venv/bin/python benchmarks/accuracy_time.py [--tiny]
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from common import machine, markdown_table, plot_figure, sample_times, uv_sphere_mesh, write_out

from raycast_core import Material, RenderSettings, SceneBuilder, VIS_ALL, render  # noqa: E402
from raycast_core import _core, demo_scenes  # noqa: E402
from raycast_core.backends import make_tracer  # noqa: E402
from raycast_core.settings import OFFSETS  # noqa: E402

BASE = RenderSettings(threads=1)  # one thread: less exposed to other jobs on the machine
FAR = (1e5, 1e5, 0.0)


def sweep_points(tiny: bool):
    spp = [1, 4] if tiny else [1, 4, 16, 64, 256]
    pts = [(f"spp={s}", BASE.with_(samples=s)) for s in spp if s > 1]
    pts += [(f"max_depth={d}", BASE.with_(max_depth=d)) for d in ([0, 8] if tiny else [0, 1, 2, 4, 8])]
    pts += [("float64", BASE.with_(precision="float64"))]
    pts += [("render_space=world", BASE.with_(render_space="world"))]
    pts += [("moller_trumbore", BASE.with_(triangle_test="moller_trumbore"))]
    pts += [(f"sphere={s}", BASE.with_(sphere_test=s)) for s in ("algebraic", "geometric")]
    pts += [(f"offset={o}", BASE.with_(offset=o)) for o in OFFSETS if o != "error_bounds"]
    pts += [("all effects ON", BASE.with_(shadows="ON", reflection="ON", refraction="ON", supersampling="ON"))]
    if not tiny:  # combinations that matter: the cheap corner and the expensive one, spp with precision
        pts += [("moller+algebraic+fixed", BASE.with_(triangle_test="moller_trumbore", sphere_test="algebraic",
                                                     offset="fixed"))]
        pts += [("float64 spp=16", BASE.with_(precision="float64", samples=16))]
        pts += [("render_space=world spp=16", BASE.with_(render_space="world", samples=16))]
        pts += [("spp=16 max_depth=4", BASE.with_(samples=16, max_depth=4))]
        pts += [("spp=4 max_depth=2", BASE.with_(samples=4, max_depth=2))]
    return [("defaults", BASE)] + pts


def rmse(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a, np.float64)[..., :3] - np.asarray(b, np.float64)[..., :3]) ** 2)))


def self_hits(settings: RenderSettings, width=160, height=120) -> int:
    scene, cam = demo_scenes.whitted_scene(width, height, offset=(1e5, 0.0, 0.0))
    tr = make_tracer(scene, settings)
    jj, ii = np.mgrid[0:height, 0:width]
    r = cam.generate_rays(ii.ravel() + 0.5, jj.ravel() + 0.5)
    h = tr.intersect(r.origins, r.directions, r.tmin, r.tmax)
    hit = h.prim_id >= 0
    dt = tr.dtype
    p, pe, ng = h.position[hit], h.position_error[hit], h.geom_normal[hit]
    d = r.directions[hit].astype(dt)
    s = np.where(np.einsum("ij,ij->i", d, ng) < 0, 1, -1).astype(dt)[:, None]
    ngf = np.ascontiguousarray(ng * s, dt)
    refl = np.ascontiguousarray(d - 2 * np.einsum("ij,ij->i", d, ngf)[:, None] * ngf, dt)
    off = _core.offset_ray_origin32 if dt == np.float32 else _core.offset_ray_origin64
    strat = OFFSETS.index(settings.offset)
    count = 0
    o = off(np.ascontiguousarray(p), np.ascontiguousarray(pe), ngf, refl, strat, settings.fixed_epsilon)
    h2 = tr.intersect(o, refl, 0, np.inf, VIS_ALL)
    count += int(np.sum(h2.prim_id == h.prim_id[hit]))
    lp = scene.lights.position[0].astype(dt)
    w = lp - p
    dist = np.linalg.norm(w.astype(np.float64), axis=1)
    w = np.ascontiguousarray(w / dist[:, None].astype(dt), dt)
    facing = np.einsum("ij,ij->i", w, ngf) > 0
    o = off(np.ascontiguousarray(p[facing]), np.ascontiguousarray(pe[facing]), np.ascontiguousarray(ngf[facing]),
            np.ascontiguousarray(w[facing]), strat, settings.fixed_epsilon)
    dd = np.linalg.norm(lp.astype(np.float64) - o.astype(np.float64), axis=1) * (1 - 1e-4)
    h3 = tr.intersect(o, w[facing], 0, dd, VIS_ALL)
    count += int(np.sum(h3.prim_id == h.prim_id[hit][facing]))
    return count


_LEAK = {}


def leaks(settings: RenderSettings) -> int:
    if "scene" not in _LEAK:
        v, f = uv_sphere_mesh(20000)
        b = SceneBuilder()
        b.add_material(Material())
        b.add_object("closed")
        b.add_mesh(v, f)
        targets = np.concatenate([v, 0.5 * (v[f[:, 0]] + v[f[:, 1]]), 0.5 * (v[f[:, 1]] + v[f[:, 2]])])
        origins = np.array([[0.0, 0.0, 0.0], [0.1, -0.2, 0.3], [-0.31, 0.17, -0.05]])
        o = np.repeat(origins, len(targets), 0)
        d = np.tile(targets, (len(origins), 1)) - o
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        _LEAK["scene"], _LEAK["rays"] = b.build(), (o, d)
    tr = make_tracer(_LEAK["scene"], settings)
    o, d = _LEAK["rays"]
    return int(np.sum(tr.intersect(o, d, 0, np.inf).prim_id < 0))


def mitsuba_rmse(scene, cam, settings, ours_combined):
    try:
        from validation.whitted_mitsuba import WhittedMitsuba
        from raycast_core import plan_effects
        m = WhittedMitsuba(scene, cam, plan_effects(scene, settings))
        return rmse(ours_combined, m.render(1).combined)
    except Exception as e:  # mitsuba missing or llvm unavailable
        print(f"  (mitsuba skipped: {type(e).__name__}: {e})")
        return float("nan")


def pareto(points):
    """Indices of the points no other point beats in both time and error (errors within 1 % count
    as equal, so a slower point with the same error is not on the front)."""
    idx = []
    for i, (t, e) in enumerate(points):
        if not any(t2 <= t and e2 <= e * 1.01 and (t2 < t or e2 < e) for j, (t2, e2) in enumerate(points) if j != i):
            idx.append(i)
    return idx


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="seconds: 48x36, few points, no Mitsuba")
    ap.add_argument("--width", type=int)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ref-spp", type=int)
    ap.add_argument("--no-mitsuba", action="store_true")
    args = ap.parse_args(argv)
    W = args.width or (48 if args.tiny else 160)
    H = W * 3 // 4
    reps = 1 if args.tiny else args.repeats
    ref_spp = args.ref_spp or (16 if args.tiny else 1024)
    # far: the Whitted scene 1e5 from the origin (blend_files/far_origin.blend's set-up), where
    # float32 precision and the rendering space (rendering_space.py) matter.
    scenes = {"whitted": demo_scenes.whitted_scene(W, H), "diffuse": demo_scenes.diffuse_scene(W, H),
              "far": demo_scenes.whitted_scene(W, H, offset=FAR)}
    print(f"machine: {machine()}; {W}x{H}, reference float64 {ref_spp} spp")
    # Reference: its own jitter seed, so that the spp=ref_spp point is not compared with itself.
    refs = {k: render(s, c, BASE.with_(precision="float64", samples=ref_spp, seed=12345, threads=0,
                                       render_space="world")).combined
            for k, (s, c) in scenes.items()}
    rows, plot = [], []
    for name, st in sweep_points(args.tiny):
        line = [name]
        for key, (scene, cam) in scenes.items():
            res = render(scene, cam, st)
            ts = sample_times(lambda: render(scene, cam, st), reps)
            t, tmin = float(np.median(ts)), float(np.min(ts))
            e = rmse(res.combined, refs[key])
            em = (mitsuba_rmse(scene, cam, st, res.combined)
                  if (st.samples == 1 and key != "far" and not args.tiny and not args.no_mitsuba) else float("nan"))
            line += [f"{t * 1e3:.1f}", f"{tmin * 1e3:.1f}", f"{e:.2e}", "-" if np.isnan(em) else f"{em:.2e}"]
            if key == "whitted":
                plot.append((name, tmin, e, st))
        sh, lk = self_hits(st), leaks(st)
        line += [sh, lk]
        rows.append(line)
        print(" | ".join(str(x) for x in line), flush=True)
    header = ["setting"]
    for key in scenes:
        header += [f"{key} ms (median)", f"{key} ms (min)", f"{key} RMSE vs ref", f"{key} RMSE vs Mitsuba"]
    header += ["self-hits (far scene)", "leaks (seams)"]
    front = pareto([(t, e) for _, t, e, _ in plot])
    md = ["# Accuracy vs time", "", f"machine: {machine()}", "",
          f"Resolution {W}x{H}; reference: float64, {ref_spp} spp (stratified, box filter), all other settings "
          f"default, reference jitter seed 12345 (the sweep uses seed 0). Times: median and min of {reps} renders (1 thread); "
          f"the machine is shared, so the Pareto front (Whitted scene) uses the min: "
          + ", ".join(plot[i][0] for i in front), "", markdown_table(header, rows), ""]
    path = write_out("accuracy_time.md", "\n".join(md))
    def draw(plt):
        fig, ax = plt.subplots(figsize=(7, 5))
        ts = np.array([t for _, t, _, _ in plot]) * 1e3
        es = np.array([max(e, 1e-8) for _, _, e, _ in plot])
        ax.scatter(ts, es, c="tab:blue")
        for (n, _, _, _), x, y in zip(plot, ts, es):
            ax.annotate(n, (x, y), fontsize=7)
        fi = sorted(front, key=lambda i: ts[i])
        ax.plot(ts[fi], es[fi], "r-", label="Pareto front")
        ax.set_xscale("log"), ax.set_yscale("log")
        ax.set_xlabel("render time (ms, min of repeats, 1 thread)"), ax.set_ylabel("RMSE vs converged reference")
        ax.set_title(f"Whitted scene {W}x{H}: time vs error")
        ax.legend()
        return fig

    plot_figure("accuracy_time.png", draw)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
