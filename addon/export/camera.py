"""Camera export: the active (or override) Blender camera -> a raycast_core camera.

Inputs: the evaluated camera object, ``scene.render`` (resolution, percentage, pixel aspect).
Output: ``PerspectiveCamera`` | ``OrthographicCamera`` | ``PanoramicCamera`` with the full-frame
resolution, plus warnings. ``crop_camera`` turns a full-frame camera into one that renders only a
pixel window (the render border) with exactly the same rays.

Formulas (shared/docs/blender-conversions.md, "Camera"): resolution = size * percentage / 100
(integer, as Blender's ``winx = rd.xsch * rd.size / 100``); fit AUTO -> horizontal iff
W*pax >= H*pay; extents s = size/lens; shift in units of the fitted size.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from raycast_core import OrthographicCamera, PanoramicCamera, PerspectiveCamera
from raycast_core.camera import CameraError


def resolution(render) -> tuple[int, int]:
    """Blender's final pixel size: resolution * percentage / 100, integer division."""
    pct = int(render.resolution_percentage)
    return (int(render.resolution_x) * pct) // 100, (int(render.resolution_y) * pct) // 100


def _matrix(m) -> np.ndarray:
    return np.array([list(row) for row in m], dtype=np.float64)


def _pano_setting(cam, name, default=None):
    """Panorama settings live on Camera in 4.0+, on ``camera.cycles`` in 3.x."""
    if hasattr(cam, name):
        return getattr(cam, name)
    cyc = getattr(cam, "cycles", None)
    return getattr(cyc, name, default) if cyc is not None else default


def camera_from_object(cam_obj, render):
    """Returns (camera, warnings). Raises CameraError for cameras we cannot build."""
    warnings: list[str] = []
    if cam_obj is None:
        raise CameraError("no active camera: set Scene > Camera")
    if cam_obj.type != "CAMERA":
        raise CameraError(f"active camera '{cam_obj.name}' is a {cam_obj.type} object, not a camera")
    cam = cam_obj.data
    w, h = resolution(render)
    common = dict(width=w, height=h, world_from_camera=_matrix(cam_obj.matrix_world),
                  clip_start=float(cam.clip_start), clip_end=float(cam.clip_end),
                  pixel_aspect=(float(render.pixel_aspect_x), float(render.pixel_aspect_y)))
    if cam.dof.use_dof if hasattr(cam, "dof") else False:
        warnings.append(f"camera '{cam_obj.name}': depth of field is ignored (pinhole camera)")
    if cam.type == "PERSP":
        return PerspectiveCamera(lens=float(cam.lens), sensor_width=float(cam.sensor_width),
                                 sensor_height=float(cam.sensor_height), sensor_fit=cam.sensor_fit,
                                 shift_x=float(cam.shift_x), shift_y=float(cam.shift_y),
                                 **common), warnings
    if cam.type == "ORTHO":
        if not float(cam.ortho_scale) > 0:
            raise CameraError(f"camera '{cam_obj.name}': orthographic scale must be > 0, "
                              f"got {cam.ortho_scale}")
        return OrthographicCamera(ortho_scale=float(cam.ortho_scale), sensor_fit=cam.sensor_fit,
                                  shift_x=float(cam.shift_x), shift_y=float(cam.shift_y),
                                  **common), warnings
    if cam.type == "PANO":
        ptype = _pano_setting(cam, "panorama_type", "EQUIRECTANGULAR")
        if ptype not in ("EQUIRECTANGULAR", "FISHEYE_EQUISOLID"):
            raise CameraError(f"camera '{cam_obj.name}': panorama type {ptype} is not supported "
                              "(use Equirectangular or Fisheye Equisolid)")
        kw = {}
        for name in ("latitude_min", "latitude_max", "longitude_min", "longitude_max",
                     "fisheye_lens", "fisheye_fov"):
            value = _pano_setting(cam, name)
            if value is not None:
                kw[name] = float(value)
        if cam.shift_x or cam.shift_y:
            warnings.append(f"camera '{cam_obj.name}': lens shift is ignored for panoramic cameras")
        return PanoramicCamera(panorama_type=ptype, sensor_width=float(cam.sensor_width),
                               sensor_height=float(cam.sensor_height), sensor_fit=cam.sensor_fit,
                               **kw, **common), warnings
    raise CameraError(f"camera '{cam_obj.name}': type {cam.type} is not supported")


def border_pixels(render, width: int, height: int):
    """The render border as a pixel window (x0, y0, x1, y1), rows counted from the TOP, or None.

    Blender's disprect: xmin = border.xmin * winx truncated to int, likewise for the others
    (pipeline ``render_init_from_main``); border_min_y is measured from the bottom.
    """
    if not render.use_border:
        return None
    bx0 = int(render.border_min_x * width)
    bx1 = int(render.border_max_x * width)
    by0 = int(render.border_min_y * height)   # from the bottom
    by1 = int(render.border_max_y * height)
    bx0, bx1 = max(0, min(bx0, width)), max(0, min(bx1, width))
    by0, by1 = max(0, min(by0, height)), max(0, min(by1, height))
    if bx1 <= bx0 or by1 <= by0:
        raise CameraError("the render border is empty")
    if (bx0, by0, bx1, by1) == (0, 0, width, height):
        return None
    return bx0, height - by1, bx1, height - by0


def crop_camera(camera, window):
    """A camera whose image is exactly pixels [x0, x1) x [y0, y1) (from the top) of ``camera``.

    Perspective/orthographic: the crop keeps the image-plane scale, so the new extents are
    ex*(x1-x0)/W and ey*(y1-y0)/H; with sensor_fit HORIZONTAL the fitted size is ex', and the
    crop centre becomes a shift in units of it. Equirectangular: the angle ranges are cut linearly.
    Returns None where no exact crop exists (fisheye): render the full frame and slice then.
    """
    x0, y0, x1, y1 = window
    W, H = camera.width, camera.height
    cw, ch = x1 - x0, y1 - y0
    # Crop centre in [-1/2, 1/2] image fractions, y up.
    fx = (x0 + x1) / (2.0 * W) - 0.5
    fy = 0.5 - (y0 + y1) / (2.0 * H)
    if isinstance(camera, PerspectiveCamera):
        ex, ey = camera.extents()
        s = camera.fitted_size()
        ex2 = ex * cw / W
        cx = camera.shift_x * s + fx * ex       # crop centre on the plane at distance 1
        cy = camera.shift_y * s + fy * ey
        return dataclasses.replace(camera, width=cw, height=ch, sensor_fit="HORIZONTAL",
                                   sensor_width=ex2 * camera.lens, shift_x=cx / ex2,
                                   shift_y=cy / ex2)
    if isinstance(camera, OrthographicCamera):
        ex, ey = camera.extents()
        s = camera.ortho_scale
        ex2 = ex * cw / W
        cx = camera.shift_x * s + fx * ex
        cy = camera.shift_y * s + fy * ey
        return dataclasses.replace(camera, width=cw, height=ch, sensor_fit="HORIZONTAL",
                                   ortho_scale=ex2, shift_x=cx / ex2, shift_y=cy / ex2)
    if isinstance(camera, PanoramicCamera) and camera.panorama_type == "EQUIRECTANGULAR":
        lon = camera.longitude_max - camera.longitude_min
        lat = camera.latitude_max - camera.latitude_min
        return dataclasses.replace(
            camera, width=cw, height=ch,
            longitude_min=camera.longitude_min + lon * x0 / W,
            longitude_max=camera.longitude_min + lon * x1 / W,
            latitude_min=camera.latitude_min + lat * (H - y1) / H,
            latitude_max=camera.latitude_min + lat * (H - y0) / H)
    return None


def view_angle_x(camera) -> float:
    """Horizontal field of view in radians (perspective), for reports."""
    ex, _ = camera.extents()
    return 2.0 * math.atan(ex / 2.0)
