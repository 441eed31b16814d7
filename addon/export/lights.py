"""Light export: Blender light objects -> raycast_core ``Light`` in radiometric units.

Inputs: an evaluated light object, its world matrix (4x4 float64), the Blender version and the
area-light sample count. Output: (Light, warnings).

Power (raycast_core.units.blender_power): Phi = energy * color * temperature_color (when
``use_temperature``, Blender 4.5+) * 2^exposure (Blender 4.x+; 0 before). Then
* point, spot: I = Phi / (4 pi) W/sr (``units.point_intensity``); spot cone cos(spot_size/2), blend;
* sun: E = Phi W/m^2 (``units.sun_irradiance``), direction = M (0,0,-1);
* area: L = Phi / (pi A) (``units.area_radiance``, ``normalize`` on 4.0+); Blender < 4.0 used
  L = Phi / (4 A) (old Cycles ``eval_fac = 0.25 * invarea``, shared/docs/blender-conversions.md),
  (units.area_radiance_legacy). Half-axes u = M[:,0] size_x/2, v = M[:,1] size_y/2,
  A = ``units.rect_area`` / ``units.disk_area`` with the object's axis scales; emits along -Z.
The per-light shadow switch is ``light.use_shadow`` (Cycles' ``cast_shadow`` on 3.x).
"""
from __future__ import annotations

import math

import numpy as np

from raycast_core import Light
from raycast_core import units


def light_power(light, version) -> np.ndarray:
    temp = (1.0, 1.0, 1.0)
    if getattr(light, "use_temperature", False) and hasattr(light, "temperature_color"):
        temp = tuple(light.temperature_color)
    return units.blender_power(light.energy, tuple(light.color), getattr(light, "exposure", 0.0),
                               temp)


def _cast_shadow(light) -> bool:
    if hasattr(light, "use_shadow"):
        return bool(light.use_shadow)
    cyc = getattr(light, "cycles", None)
    return bool(getattr(cyc, "cast_shadow", True))


def light_from_object(ob, matrix: np.ndarray, version=(5, 0, 0), area_samples: int = 4):
    light = ob.data
    name = ob.name
    warnings: list[str] = []
    phi = light_power(light, version)
    pos = matrix[:3, 3].copy()
    m3 = matrix[:3, :3]
    down = m3 @ np.array([0.0, 0.0, -1.0])
    nd = np.linalg.norm(down)
    direction = down / nd if nd > 0 else np.array([0.0, 0.0, -1.0])
    shadow = _cast_shadow(light)
    kind = light.type
    if kind in ("POINT", "SPOT") and light.shadow_soft_size > 0:
        warnings.append(f"light '{name}': radius {light.shadow_soft_size:.3g} treated as a point "
                        "(hard shadows)")
    if kind == "POINT":
        return Light("point", pos, direction, units.point_intensity(phi), cast_shadow=shadow,
                     name=name), warnings
    if kind == "SPOT":
        half = 0.5 * float(light.spot_size)
        return Light("spot", pos, direction, units.point_intensity(phi),
                     spot_cos_half=math.cos(half), spot_blend=float(light.spot_blend),
                     cast_shadow=shadow, name=name), warnings
    if kind == "SUN":
        if getattr(light, "angle", 0.0) > 0:
            warnings.append(f"light '{name}': sun angle {math.degrees(light.angle):.3g} deg "
                            "treated as 0 (hard shadows)")
        return Light("sun", pos, direction, units.sun_irradiance(phi), cast_shadow=shadow,
                     name=name), warnings
    if kind == "AREA":
        shape = light.shape
        sx = float(light.size)
        sy = float(light.size_y) if shape in ("RECTANGLE", "ELLIPSE") else sx
        scale_x, scale_y = np.linalg.norm(m3[:, 0]), np.linalg.norm(m3[:, 1])
        disk = shape in ("DISK", "ELLIPSE")
        area = (units.disk_area if disk else units.rect_area)(sx, sy, scale_x, scale_y)
        if area <= 0:
            raise ValueError(f"light '{name}': area light has zero size")
        if version >= (4, 0, 0):
            radiance = units.area_radiance(phi, area, normalize=getattr(light, "normalize", True))
        else:
            radiance = units.area_radiance_legacy(phi, area)   # Phi / (4 A)
        spread = getattr(light, "spread", math.pi)
        if spread < math.pi - 1e-6:
            warnings.append(f"light '{name}': spread {math.degrees(spread):.3g} deg not "
                            "representable; using 180 deg")
        u = m3[:, 0] * (sx / 2.0)
        v = m3[:, 1] * (sy / 2.0)
        return Light("area_disk" if disk else "area_rect", pos, direction, radiance,
                     u=u, v=v, cast_shadow=shadow, samples=int(area_samples), name=name), warnings
    raise ValueError(f"light '{name}': type {kind} is not supported")
