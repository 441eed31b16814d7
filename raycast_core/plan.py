"""Effect planning: derive, before tracing, which effects a scene calls for, and why.

In:  ``Scene``, ``RenderSettings``.
Out: ``EffectPlan`` — ``shadows`` (bool), ``shadow_lights`` ((L,) bool), ``reflection`` (bool),
     ``refraction`` (bool), ``max_depth`` (int), ``samples`` (int), ``reasons`` (effect -> sentence).

Each effect is Auto/On/Off in the settings. ``ON`` and ``OFF`` are obeyed as given; ``AUTO`` turns an
effect on only where it can change the picture:

* shadows: a light casts shadows, has non-zero power, and something visible to shadow rays could
  stand between it and a lit surface. A single convex primitive (one sphere, or one plane) cannot
  shadow itself, so a scene of at most one sphere or plane and no triangles needs no shadow rays.
* reflection: some geometry uses a conductor with non-zero reflectance or a dielectric (Fresnel).
* refraction: some geometry uses a dielectric with non-zero transmission tint.
* depth: 0 without specular materials (camera rays only). With a single convex conductor and no
  dielectric, a reflected ray leaves the convex surface and can only reach non-specular geometry,
  so depth 1 gives the same picture as any deeper limit.
* supersampling: one sample per pixel when the scene has no primitive at all (every pixel is the
  background, so extra samples cannot change it).

Invariant (tested): with AUTO the picture is identical to the one rendered with every effect ON.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .scene import (LIGHT_AREA_DISK, LIGHT_AREA_RECT, MAT_CONDUCTOR, MAT_DIELECTRIC, VIS_SHADOW,
                    Scene)
from .settings import RenderSettings


@dataclass(frozen=True)
class EffectPlan:
    shadows: bool
    shadow_lights: np.ndarray   # (L,) bool: trace shadow rays for light l
    reflection: bool
    refraction: bool
    max_depth: int
    samples: int = 1
    reasons: dict = field(default_factory=dict)

    def describe(self) -> str:
        """Printable plan: one line per effect with why it is on or off."""
        lines = []
        for key, on in (("shadows", self.shadows), ("reflection", self.reflection),
                        ("refraction", self.refraction)):
            lines.append(f"{key:<13} {'on ' if on else 'off'}  {self.reasons.get(key, '')}")
        lines.append(f"{'max depth':<13} {self.max_depth:<3}  {self.reasons.get('max_depth', '')}")
        lines.append(f"{'samples':<13} {self.samples:<3}  {self.reasons.get('samples', '')}")
        return "\n".join(lines)


def _used_materials(scene: Scene) -> np.ndarray:
    """Indices of materials referenced by any primitive."""
    return np.unique(scene.prim_material()).astype(np.int64)


def _override(value: str, auto: bool, auto_reason: str, name: str) -> tuple[bool, str]:
    if value == "ON":
        return True, f"forced on by the '{name}' setting"
    if value == "OFF":
        return False, f"forced off by the '{name}' setting"
    return auto, auto_reason


def plan_effects(scene: Scene, settings: RenderSettings) -> EffectPlan:
    reasons: dict[str, str] = {}
    mats = scene.materials
    used = _used_materials(scene)
    kinds = mats.kind[used] if len(used) else np.zeros(0, np.int32)
    colors = mats.color[used] if len(used) else np.zeros((0, 3))

    # --- shadows ---------------------------------------------------------------------------
    lt = scene.lights
    nonzero = np.any(lt.radiance > 0, axis=1) if len(lt) else np.zeros(0, bool)
    casting = lt.cast_shadow & nonzero if len(lt) else np.zeros(0, bool)
    vis = scene.object_visibility
    def shadow_visible(obj_ids):
        return int(np.count_nonzero(vis[obj_ids] & VIS_SHADOW)) if len(obj_ids) else 0
    n_occ_tri = shadow_visible(scene.tri_object)
    n_occ_convex = shadow_visible(scene.sphere_object) + shadow_visible(scene.plane_object)
    can_occlude = n_occ_tri > 0 or n_occ_convex > 1
    if len(lt) == 0:
        auto, why = False, "the scene has no lights"
    elif not np.any(casting):
        auto, why = False, "no light casts shadows (shadow switch off or zero power)"
    elif not can_occlude:
        auto, why = False, ("nothing can occlude: at most one convex primitive (sphere or plane) "
                            "is visible to shadow rays")
    else:
        auto, why = True, (f"{int(casting.sum())} of {len(lt)} lights cast shadows and "
                           f"{n_occ_tri} triangles + {n_occ_convex} spheres/planes can occlude")
    shadows, reasons["shadows"] = _override(settings.shadows, auto, why, "shadows")
    if settings.shadows == "ON":
        shadow_lights = lt.cast_shadow.copy() if len(lt) else np.zeros(0, bool)
    else:
        shadow_lights = casting.copy() if shadows else np.zeros(len(lt), bool)

    # --- reflection / refraction -------------------------------------------------------------
    mirror = (kinds == MAT_CONDUCTOR) & np.any(colors > 0, axis=1)
    glass = kinds == MAT_DIELECTRIC
    glass_transmits = glass & np.any(colors > 0, axis=1)
    auto_refl = bool(np.any(mirror) or np.any(glass))
    why = (f"{int(mirror.sum())} mirror/metal and {int(glass.sum())} glass materials in use"
           if auto_refl else "no mirror, metal or glass material is used by any geometry")
    reflection, reasons["reflection"] = _override(settings.reflection, auto_refl, why, "reflection")
    auto_refr = bool(np.any(glass_transmits))
    why = (f"{int(glass_transmits.sum())} transmissive glass materials in use" if auto_refr
           else "no transmissive (glass) material is used by any geometry")
    refraction, reasons["refraction"] = _override(settings.refraction, auto_refr, why, "refraction")

    # --- depth ---------------------------------------------------------------------------------
    depth = settings.max_depth
    if not (reflection or refraction):
        depth, reasons["max_depth"] = 0, "no reflection or refraction: camera rays only"
    elif settings.reflection == "AUTO" and settings.refraction == "AUTO" and not np.any(glass):
        # Count primitives carrying a mirror material; one convex mirror cannot see itself.
        mirror_mats = used[mirror]
        n_tri = int(np.isin(scene.tri_material, mirror_mats).sum())
        n_convex = int(np.isin(scene.sphere_material, mirror_mats).sum()
                       + np.isin(scene.plane_material, mirror_mats).sum())
        if n_tri == 0 and n_convex == 1 and depth > 1:
            depth, reasons["max_depth"] = 1, ("a single convex mirror cannot see itself: depth 1 "
                                              "gives the same picture")
    reasons.setdefault("max_depth", f"from the settings ({settings.max_depth})")

    # --- supersampling -------------------------------------------------------------------------
    samples = settings.samples
    if settings.supersampling == "OFF":
        samples, reasons["samples"] = 1, "supersampling forced off: pixel centres only"
    elif settings.supersampling == "AUTO" and scene.num_primitives == 0 and samples > 1:
        samples, reasons["samples"] = 1, "empty scene: every pixel is the background"
    elif samples == 1:
        reasons["samples"] = "one sample at the pixel centre (exact mode)"
    else:
        reasons["samples"] = f"{samples} stratified samples per pixel, {settings.pixel_filter} filter"
    return EffectPlan(shadows=shadows, shadow_lights=np.asarray(shadow_lights, bool),
                      reflection=reflection, refraction=refraction, max_depth=int(depth),
                      samples=int(samples), reasons=reasons)
