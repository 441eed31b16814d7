"""One scene through every renderer and comparison: ours, Mitsuba (Whitted + aov), optionally Cycles.

``run_scene(name, scene, camera, settings, ...) -> SceneRun`` renders
* ours: ``raycast_core.render`` at pixel centres (samples 1) and anti-aliased (aa_axis^2 samples,
  box filter), optionally from a perturbed ``ours_scene`` / ``ours_camera`` (the harness's own
  failure tests: Mitsuba and Cycles always see the true scene);
* Mitsuba: the Whitted integrator at pixel centres and on an aa_axis x aa_axis grid of cell
  centres, and the stock ``aov`` integrator;
* Cycles: passes from a ``CyclesPasses`` the caller rendered (bpy stays in cycles_reference.py);
and compares them (compare.py). ``SceneRun.passed`` is True when every comparison passes.
Images in a SceneRun are (H,W,3) / (H,W) float32 arrays, row 0 at the top.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from raycast_core import RenderSettings, render
from raycast_core.sampling import stratified_offsets
from raycast_core.scene import LIGHT_POINT, LIGHT_SPOT, MAT_DIFFUSE
from . import compare as C
from . import conventions as CV
from .whitted_mitsuba import WhittedMitsuba

SIG_WHY = ("Mitsuba's path signature (objects hit along every reflection/refraction branch and "
           "each shadow-ray outcome) changes within the 8-neighbourhood: a reflected or refracted "
           "silhouette, a shadow boundary or a TIR switch, where a sample within rounding of the "
           "boundary may take either branch")


def recentre(scene, camera):
    """(scene, camera, shift): both translated by -shift (shift = the camera position), in
    float64. Whitted radiance, Blender Z, normals and ids are translation invariant; Mitsuba then
    rounds coordinates to float32 near its origin and its spawn offset (1 + max|p|) 8.9e-5
    stays ~1e-3 instead of 8.9 scene units at 1e5 (far_origin.blend)."""
    shift = np.asarray(camera.position, np.float64)
    lt = scene.lights
    moved = dataclasses.replace(
        scene, positions=scene.positions - shift, sphere_center=scene.sphere_center - shift,
        plane_point=scene.plane_point - shift,
        lights=dataclasses.replace(lt, position=lt.position - shift))
    m = np.array(camera.world_from_camera, np.float64)
    m[:3, 3] -= shift
    return moved, dataclasses.replace(camera, world_from_camera=m), shift


def precision_slack(fh: dict, scene, precision: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel slack from OUR OWN documented rounding (core-api.md), negligible near the origin
    (~1e-6) but not at 1e5 in float32 (far_origin.blend): (normal_deg, rgb_rel), both (H,W).

    delta = gamma(16) |p|_1 bounds the hit-point error (the triangle bound gamma(7) sum|b_i p_i|,
    the sphere bound gamma(6) (|c| + |p - c|) per component; x2 margin). A sphere normal (p - c)/r
    then turns by <= delta / r. Direct light from a point or spot at distance d changes by
    <= delta (2 + tan theta) / d relative (2 delta/d from 1/d^2, delta tan theta / d from cos
    theta), theta clamped at 89 deg; specular first hits get no slack (kept strict)."""
    eps = 2.0 ** -24 if precision == "float32" else 2.0 ** -53
    gamma = 16 * eps / (1 - 16 * eps)
    p, hit = fh["position"], fh["hit"]
    delta = gamma * np.abs(p).sum(-1)
    obj = fh["object_id"]
    r = np.full(obj.shape, np.inf)
    for k in range(scene.num_spheres):
        r[obj == scene.sphere_object[k]] = scene.sphere_radius[k]
    ndeg = np.where(hit, np.degrees(delta / r), 0.0)
    lt = scene.lights
    rel = np.zeros(obj.shape)
    for l in range(len(lt)):
        if lt.kind[l] not in (LIGHT_POINT, LIGHT_SPOT):
            continue
        v = lt.position[l] - p
        d = np.maximum(np.linalg.norm(v, axis=-1), 1e-30)
        cos = np.clip(np.abs(np.einsum("...i,...i->...", fh["normal"], v)) / d,
                      np.cos(np.radians(89.0)), 1.0)
        rel = np.maximum(rel, delta * (2.0 + np.sqrt(1 - cos ** 2) / cos) / d)
    kind = scene.materials.kind[np.clip(fh["material"], 0, None)]
    return ndeg, np.where(hit & (kind == MAT_DIFFUSE), rel, 0.0)


def depth_abs_bound(fh: dict, camera, precision: str) -> np.ndarray:
    """(H,W) absolute error bound of our float32/64 Blender Z: gamma(10) (|p|_1 + |eye|_1),
    i.e. our hit-point bound gamma(7) sum|b_i p_i| (core-api.md) plus the rounding of the ray
    origin and of the projection (p - eye).forward (3 more operations)."""
    eps = 2.0 ** -24 if precision == "float32" else 2.0 ** -53
    gamma = 10 * eps / (1 - 10 * eps)
    return gamma * (np.abs(fh["position"]).sum(-1) + np.abs(camera.position).sum())


@dataclass
class SceneRun:
    name: str
    images: dict = field(default_factory=dict)        # label -> (H,W,3) linear rgb
    comparisons: dict = field(default_factory=dict)   # label -> Comparison
    times: dict = field(default_factory=dict)         # renderer -> seconds
    notes: list = field(default_factory=list)
    plan_text: str = ""
    stats_text: str = ""
    counts: dict = field(default_factory=dict)        # renderer -> ray counts

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.comparisons.values())


def _ours_passes(res) -> C.Passes:
    return C.Passes(res.combined[..., :3], res.depth, res.normal, res.object_id)


def _face_forward(n: np.ndarray, d: np.ndarray) -> np.ndarray:
    s = np.where(np.einsum("...i,...i->...", n, d) > 0, -1.0, 1.0)
    return n * s[..., None]


def run_scene(name, scene, camera, settings: RenderSettings | None = None, aa_axis: int = 2,
              cycles=None, ours_scene=None, ours_camera=None, progress=None,
              mitsuba_variant=None) -> SceneRun:
    """See the module docstring. ``progress(text)`` is called before each stage."""
    say = progress or (lambda text: None)
    settings = (settings or RenderSettings()).with_(samples=1)
    run = SceneRun(name)
    W, H = camera.width, camera.height

    say("ours (pixel centres)")
    t0 = time.perf_counter()
    ours = render(ours_scene or scene, ours_camera or camera, settings)
    run.times["ours"] = time.perf_counter() - t0
    run.plan_text, run.stats_text = ours.plan.describe(), ours.stats.as_text()
    run.counts["ours"] = dict(ours.stats.counts)
    run.images["ours"] = ours.combined[..., :3]

    fh = CV.first_hits(ours_scene or scene, ours_camera or camera, settings)
    depth_abs = depth_abs_bound(fh, ours_camera or camera, settings.precision)
    normal_slack, rgb_slack = precision_slack(fh, ours_scene or scene, settings.precision)
    conv = CV.masks_for("mitsuba", ours_scene or scene, fh)
    for name, why, m in conv:
        run.notes.append(f"Mitsuba convention difference '{name}': {m.mean():.2%} of pixels "
                         f"masked from its radiance checks. {why}")

    say("Mitsuba Whitted (pixel centres)")
    t0 = time.perf_counter()
    m_scene, m_camera, shift = recentre(scene, camera)
    engine = WhittedMitsuba(m_scene, m_camera, ours.plan, variant=mitsuba_variant)
    run.times["mitsuba setup"] = time.perf_counter() - t0
    run.notes += engine.notes
    if np.abs(shift).max() > 1e3:
        run.notes.append(f"Mitsuba renders the scene translated by {-shift} (exact in float64): "
                         "its float32 coordinates and (1+max|p|) 8.9e-5 spawn offset are "
                         "otherwise far too coarse here")
    mit = engine.render(1)
    run.times["mitsuba"] = mit.time_s
    run.counts["mitsuba"] = mit.counts
    run.images["mitsuba"] = mit.combined
    sig_edges = CV._neighbour_differs(mit.signature)
    masks = conv + [("secondary-path discontinuities", SIG_WHY, sig_edges)]
    edges = (CV.discontinuities(ours.object_id >= 0, ours.object_id, ours.material_index)
             | CV.discontinuities(mit.object_id >= 0, mit.object_id, mit.material_index))
    run.comparisons["ours vs Mitsuba Whitted (exact)"] = C.compare(
        _ours_passes(ours), C.Passes(mit.combined, mit.depth, mit.normal, mit.object_id), C.EXACT,
        masks=masks, edges=edges, depth_abs=depth_abs, normal_slack=normal_slack,
        rgb_slack=rgb_slack)

    say("Mitsuba aov")
    t0 = time.perf_counter()
    try:
        aov = engine.aov()
    except NotImplementedError as e:
        run.notes.append(f"Mitsuba aov check skipped: {e}")
        aov = None
    run.times["mitsuba aov"] = time.perf_counter() - t0
    if aov is not None:
        jj, ii = np.mgrid[0:H, 0:W]
        _, d, _ = engine.camera_rays(ii.ravel() + 0.5, jj.ravel() + 0.5)
        n_ff = np.where(aov["hit"][..., None], _face_forward(aov["normal"], d.reshape(H, W, 3)),
                        0)
        run.comparisons["ours vs Mitsuba aov (geometry)"] = C.compare(
            C.Passes(None, ours.depth, ours.normal, ours.object_id),
            C.Passes(None, aov["depth"], n_ff, aov["object_id"]), C.EXACT, depth_abs=depth_abs,
            normal_slack=normal_slack)

    if aa_axis > 1:
        say(f"ours anti-aliased ({aa_axis * aa_axis} spp)")
        t0 = time.perf_counter()
        ours_aa = render(ours_scene or scene, ours_camera or camera,
                         settings.with_(samples=aa_axis * aa_axis, pixel_filter="box",
                                        supersampling="ON"))
        run.times["ours AA"] = time.perf_counter() - t0
        run.images["ours AA"] = ours_aa.combined[..., :3]
        say(f"Mitsuba anti-aliased (our {aa_axis}x{aa_axis} stratified sample positions)")
        jj, ii = np.mgrid[0:H, 0:W]
        offsets = stratified_offsets(jj.ravel(), ii.ravel(), aa_axis * aa_axis, settings.seed)
        mit_aa = engine.render(offsets=offsets)
        run.times["mitsuba AA"] = mit_aa.time_s
        run.images["mitsuba AA"] = mit_aa.combined
        # A sub-pixel sample reaches half a pixel from the centre: every mask grows by a pixel.
        edges = CV.dilate(edges)
        run.comparisons["ours vs Mitsuba (anti-aliased)"] = C.compare(
            C.Passes(ours_aa.combined[..., :3]), C.Passes(mit_aa.combined), C.ANTIALIASED,
            masks=[(n, w, CV.dilate(m)) for n, w, m in masks], edges=edges,
            rgb_slack=rgb_slack)

    if cycles is not None:
        say("Cycles comparison")
        from .cycles_reference import direct_light_comparable
        run.times["cycles"] = cycles.time_s
        run.images["cycles"] = cycles.rgb
        pidx = ours.object_index.astype(np.int32)
        ours_ids = np.where(ours.object_id >= 0, pidx, -1)
        cyc_ids = np.where(cycles.hit, np.rint(cycles.object_index).astype(np.int32), -1)
        direct, why = direct_light_comparable(ours_scene or scene)
        run.notes.append(f"Cycles Combined {'compared' if direct else 'not compared'}: {why}")
        th = C.CYCLES_DIRECT if direct else C.CYCLES
        # Analytic spheres are exported as spheres but Cycles renders the tessellated mesh.
        sph = np.isin(ours.object_id, np.unique((ours_scene or scene).sphere_object))
        if sph.any():
            run.notes.append(f"Cycles: {sph.mean():.1%} of pixels show analytic spheres, which "
                             "Cycles renders as their mesh: left out of the Cycles checks")
        # Silhouettes/material edges of both, and the scene's secondary discontinuities (shadow
        # boundaries are where they are for any correct renderer; Mitsuba's trace finds them).
        cyc_edges = (CV.discontinuities(ours.object_id >= 0, ours.object_id, ours.material_index)
                     | CV.discontinuities(cycles.hit, cyc_ids))
        run.comparisons["ours vs Cycles"] = C.compare(
            C.Passes(ours.combined[..., :3] if direct else None, ours.depth, ours.normal, ours_ids,
                     ours.object_id >= 0),
            C.Passes(cycles.rgb if direct else None, cycles.depth, cycles.normal, cyc_ids,
                     cycles.hit), th, exclude=sph, edges=cyc_edges,
            masks=[("secondary-path discontinuities", SIG_WHY, sig_edges)],
            # Cycles also works in float32 world coordinates: its rounding bound equals ours.
            depth_abs=2 * depth_abs, rgb_slack=2 * rgb_slack)
        if direct:
            checked = run.comparisons["ours vs Cycles"].heatmaps["masked pixels"] == 0
            for name, _, m in conv:
                run.notes.append(f"'{name}': Cycles checks {(m & checked).sum()} of the {m.sum()} "
                                 "pixels masked from the Mitsuba radiance checks")
    return run


def run_blend(blend, out_dir, res_scale: float = 1.0, aa: int = 2, backend: str = "cpp",
              progress=None) -> SceneRun:
    """One .blend end to end: export with the add-on (bpy), Cycles at pixel centres (once per
    light where that makes its direct light exact), then ``run_scene``. Raises on error.

    This is the per-scene body of ``python -m validation``; the farm calls it on its workers.
    """
    from pathlib import Path

    import bpy

    from . import cycles_reference as cr
    say = progress or (lambda stage: None)
    name = Path(blend).stem
    say("loading and exporting with the add-on")
    scene, camera, settings, notes = cr.load_and_export(str(blend), res_scale)
    notes += cr.configure_pixel_centre(bpy.context.scene)
    per_light = cr.direct_light_comparable(scene)[0]
    say("Cycles (pixel centres" + (", once per light)" if per_light else ")"))
    cycles = cr.render_cycles(bpy.context.scene, str(Path(out_dir) / f"{name}_cycles.exr"),
                              per_light=per_light)
    run = run_scene(name, scene, camera, settings.with_(backend=backend), aa_axis=aa,
                    cycles=cycles, progress=say)
    run.notes = list(notes) + list(scene.warnings) + run.notes
    return run
