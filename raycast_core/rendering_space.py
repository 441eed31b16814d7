"""Rendering space: the frame the tracer works in, chosen so that float32 keeps its precision.

In: a ``Scene``, a camera, ``RenderSettings.render_space`` ("auto" or "world"). Out: an offset
(3,) float64 and copies of the scene and the camera translated by minus that offset. Tracing and
shading are translation invariant, so the rendered image is the same picture; only the rounding
changes.

Why: float32 has 24 bits. A scene built 1e5 units from the world origin (blend_files/far_origin)
has vertex spacing ~8e-3 there, so geometry, hit points and shadow-ray origins are quantised at
the scale of the objects and the float32 image differs from the float64 one by ~1e-2 RMSE.
pbrt-v4 renders in "camera-world" space for this reason (the camera position subtracted in
double precision before anything is rounded). We do the same, with two refinements:

* the offset is the camera position rounded to a grid whose cell is the power of two nearest the
  scene's extent, so small camera moves (viewport, animation) keep the same offset and the
  two-level tracer can still reuse bottom-level BVHs (their keys are the translated geometry);
* "auto" only translates scenes that are far from the origin compared with their size (their
  bounds' centre at least ``FAR_CELLS`` cells away); a scene near the origin is traced exactly as
  in world space, wherever the camera is.

All positions are translated in float64 (scene arrays are float64) before the tracer rounds them.
Direction-like data (normals, light directions, area-light axes) are unchanged.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .settings import RENDER_SPACES

FAR_CELLS = 16


def rendering_offset(scene, camera, mode: str = "auto") -> np.ndarray:
    """(3,) float64: the world point that becomes the rendering-space origin (zeros: world space)."""
    if mode == "world":
        return np.zeros(3)
    if mode != "auto":
        raise ValueError(f"render_space must be one of {RENDER_SPACES}, got {mode!r}")
    lo, hi = scene.bounds()
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):   # planes only: nothing to judge by
        return np.zeros(3)
    ext = float(np.max(hi - lo))
    cell = 2.0 ** round(math.log2(ext)) if ext > 0 and math.isfinite(ext) else 1.0
    centre = 0.5 * (lo + hi)
    pos = np.asarray(camera.position, np.float64)
    # Only a scene that is itself far from the origin (its centre FAR_CELLS cells away or more) is
    # moved: a small scene at the origin seen from afar stays in world space, where its own
    # coordinates are smallest.
    if not np.all(np.isfinite(pos)) or float(np.max(np.abs(centre))) < FAR_CELLS * cell:
        return np.zeros(3)
    return np.round(pos / cell) * cell


def translate_scene(scene, offset):
    """The scene with every position minus offset (float64); the same object when offset is 0."""
    off = np.asarray(offset, np.float64)
    if not np.any(off):
        return scene
    lights = dataclasses.replace(scene.lights, position=scene.lights.position - off)
    return dataclasses.replace(scene, positions=scene.positions - off, sphere_center=scene.sphere_center - off,
                               plane_point=scene.plane_point - off, lights=lights)


def translate_camera(camera, offset):
    """The camera with its world_from_camera translation minus offset."""
    off = np.asarray(offset, np.float64)
    if not np.any(off):
        return camera
    m = np.array(camera.world_from_camera, np.float64)
    m[:3, 3] -= off
    return dataclasses.replace(camera, world_from_camera=m)
