"""Blender's own Cycles (bpy module) as a pixel-centre reference. The only bpy user in validation/
apart from ``pipeline.run_blend``, which hands it ``bpy.context.scene``.

``configure_pixel_centre(bscene, direct_only=True) -> list[str]`` sets Cycles to one sample at the
pixel centre (samples 1, BOX filter of width 0.01 px, no denoising, no adaptive sampling, light
threshold 0 (no light-sample roulette), world not a light of diffuse surfaces, diffuse
bounces 0 so diffuse surfaces get direct light only while glossy/transmission paths stay on),
enables the Depth, Normal and Object Index passes, a 32-bit multilayer EXR output, and makes point
and spot lights points (radius 0) and suns parallel (angle 0). It returns what it changed.

``render_cycles(bscene, exr_path) -> CyclesPasses``: renders, then reads the EXR with OpenImageIO
(each pass is one subimage ``ViewLayer.<Pass>``) into arrays with row 0 at the top:
``rgb`` (H,W,3) f32 Combined, ``depth`` (H,W) f32 (Cycles writes 1e10 on background),
``normal`` (H,W,3) f32, ``object_index`` (H,W) f32 (IndexOB = pass_index), ``hit`` (H,W) bool,
``time_s``.

``load_and_export(blend_path, res_scale) -> (Scene, camera, settings, warnings)`` opens a .blend and
converts it with the add-on's exporter (``addon.export.export_scene``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from raycast_core.scene import (LIGHT_AREA_DISK, LIGHT_AREA_RECT, MAT_DIFFUSE, Scene)


@dataclass
class CyclesPasses:
    rgb: np.ndarray
    depth: np.ndarray
    normal: np.ndarray
    object_index: np.ndarray
    hit: np.ndarray
    time_s: float


def direct_light_comparable(scene: Scene) -> tuple[bool, str]:
    """Whether Cycles' Combined (rendered once per light, ``render_cycles(per_light=True)``) is
    a deterministic reference for this scene, and why (not)."""
    if np.any(scene.materials.kind != MAT_DIFFUSE):
        return False, "specular materials: Cycles traces them stochastically with its own BSDFs"
    if np.any(scene.materials.phong > 0):
        return False, "Blinn-Phong highlights have no Cycles equivalent"
    if np.any(scene.materials.emission > 0):
        return False, ("emissive materials: Cycles samples them as lights of diffuse surfaces; "
                       "raycast_core's emission is only seen, it lights nothing")
    if np.any(np.isin(scene.lights.kind, [LIGHT_AREA_RECT, LIGHT_AREA_DISK])):
        return False, ("area lights: Cycles samples a random point on them (1 spp is noise, "
                       "not our deterministic cell centres), so they stay excluded")
    if len(scene.lights) == 0:
        return False, "no lights"
    return True, (f"diffuse materials under {len(scene.lights)} point/spot/sun light(s) of radius "
                  "0 / angle 0: Cycles rendered once per light (the others hidden) at 1 spp, "
                  "summed; each light's direct light is deterministic and radiance is linear "
                  "in the lights")


def configure_pixel_centre(bscene, direct_only: bool = True, res_scale: float = 1.0) -> list:
    import bpy
    changes = []
    r, c = bscene.render, bscene.cycles
    r.engine = "CYCLES"
    c.samples = 1
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.pixel_filter_type = "BOX"
    c.filter_width = 0.01
    c.seed = 0
    # Cycles' default light threshold (0.01) terminates light samples whose contribution is below
    # it with probability 1 - contribution/threshold and returns the threshold otherwise
    # (unbiased on average, but at 1 spp a grazing-lit pixel reads 0 or 0.01: seen on
    # diffuse_only.blend, a cube face at 89 deg to the sun read 3.02x our and Mitsuba's value).
    c.light_sampling_threshold = 0.0
    if direct_only:
        c.diffuse_bounces = 0
    r.use_border = False
    # A compositor tree (or the sequencer) would replace the passes by its own output.
    r.use_compositing = False
    r.use_sequencer = False
    if res_scale != 1.0:
        r.resolution_percentage = max(1, int(round(r.resolution_percentage * res_scale)))
    w = bscene.world
    if w is not None:
        # Whitted: the world is what a missed ray returns, never a light of diffuse surfaces.
        # Cycles would sample it as a light (and pick it at random against the lamps).
        w.cycles_visibility.diffuse = False
        w.cycles.sampling_method = "NONE"
        changes.append("world: diffuse ray visibility off and not sampled as a light (raycast_core "
                       "shows the world only to rays that miss)")
    for vl in bscene.view_layers:
        vl.use_pass_z = vl.use_pass_normal = vl.use_pass_object_index = True
    s = r.image_settings
    s.media_type = "MULTI_LAYER_IMAGE"
    s.file_format = "OPEN_EXR_MULTILAYER"
    s.color_depth = "32"
    s.exr_codec = "ZIP"
    for ob in bscene.objects:
        if ob.type != "LIGHT":
            continue
        lt = ob.data
        if lt.type in ("POINT", "SPOT") and lt.shadow_soft_size != 0:
            changes.append(f"light '{ob.name}': radius {lt.shadow_soft_size:g} -> 0 (a point light)")
            lt.shadow_soft_size = 0.0
        if lt.type == "SUN" and lt.angle != 0:
            changes.append(f"light '{ob.name}': sun angle {lt.angle:g} -> 0")
            lt.angle = 0.0
    return changes


def read_multilayer_exr(path: str) -> dict:
    """{"<layer>.<pass>": (H,W,C) float32} of a multilayer EXR (row 0 at the top).

    Blender writes either one subimage per pass (multi-part) or all channels in one part (e.g.
    with the ZIP codec); channels are grouped by their name without the last ``.X`` component.
    """
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise OSError(f"cannot open {path}: {oiio.geterror()}")
    groups: dict = {}
    try:
        i = 0
        while inp.seek_subimage(i, 0):
            spec = inp.spec()
            px = np.asarray(inp.read_image(0, spec.nchannels, oiio.FLOAT), np.float32)
            px = px.reshape(spec.height, spec.width, spec.nchannels)
            for c, cname in enumerate(spec.channelnames):
                key = cname.rsplit(".", 1)[0] if "." in cname else (
                    spec.get_string_attribute("name") or f"subimage{i}")
                groups.setdefault(key, []).append(px[..., c])
            i += 1
    finally:
        inp.close()
    return {k: np.stack(v, -1) for k, v in groups.items()}


def _pass(layers: dict, name: str) -> np.ndarray:
    for key, arr in layers.items():
        if key.split(".", 1)[-1] == name:
            return arr
    raise KeyError(f"pass '{name}' not in the EXR (have {sorted(layers)})")


def _render(bscene, exr_path: str) -> dict:
    import bpy
    bscene.render.filepath = str(exr_path)
    bpy.ops.render.render(write_still=True, scene=bscene.name)
    return read_multilayer_exr(str(exr_path))


def render_cycles(bscene, exr_path: str, per_light: bool = False) -> CyclesPasses:
    """One render; or, with ``per_light``, one render with every light hidden (world seen by
    camera rays, emission) plus one per light with the others hidden: Combined = none +
    sum_l (light_l - none). Geometry passes come from the first render."""
    t0 = time.perf_counter()
    layers = _render(bscene, exr_path)
    rgb = _pass(layers, "Combined")[..., :3].astype(np.float64)
    lights = [ob for ob in bscene.objects if ob.type == "LIGHT" and not ob.hide_render]
    if per_light and lights:
        saved = {ob.name: ob.hide_render for ob in lights}
        try:
            for ob in lights:
                ob.hide_render = True
            base = _pass(_render(bscene, exr_path.replace(".exr", "_nolight.exr")),
                         "Combined")[..., :3].astype(np.float64)
            rgb = base.copy()
            for ob in lights:
                ob.hide_render = False
                one = _render(bscene, exr_path.replace(".exr", f"_{len(rgb)}_{ob.name}.exr"))
                rgb += _pass(one, "Combined")[..., :3] - base
                ob.hide_render = True
        finally:
            for ob in lights:
                ob.hide_render = saved[ob.name]
    depth = _pass(layers, "Depth")[..., 0]
    normal = _pass(layers, "Normal")[..., :3]
    index = _pass(layers, "Object Index")[..., 0]
    return CyclesPasses(rgb.astype(np.float32), depth, normal, index, depth < 1e9,
                        time.perf_counter() - t0)


def load_and_export(blend_path: str, res_scale: float = 1.0):
    """Opens ``blend_path`` and exports it with the add-on: (Scene, camera, settings, warnings)."""
    import bpy
    bpy.ops.wm.open_mainfile(filepath=str(blend_path))
    import addon
    try:
        addon.register()
    except ValueError:        # already registered in this process
        pass
    from addon.export import export_scene
    bscene = bpy.context.scene
    if res_scale != 1.0:
        bscene.render.resolution_percentage = max(
            1, int(round(bscene.render.resolution_percentage * res_scale)))
    res = export_scene(bpy.context.evaluated_depsgraph_get(), bscene)
    return res.scene, res.camera, res.settings, list(res.warnings)
