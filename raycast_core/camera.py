"""Cameras: pixel sample positions -> ray batches, with the seed's formulas and Blender's conventions.

Image coordinates: ``px`` from the left edge, ``py`` from the top edge, in pixels; the centre of
pixel (i, j) (column i, row j from the top) is (i + 0.5, j + 0.5). Any sample positions can be
passed, so pixel-centre rendering and supersampling use the same code.

Camera space is Blender's: the camera looks down -Z, +Y is up, +X is right.
``world_from_camera`` is Blender's ``matrix_world`` (4x4); its scale is removed.

``generate_rays(px, py)`` returns ``CameraRays``:

* ``origins``    (N, 3) f64
* ``directions`` (N, 3) f64, unit length
* ``tmin``       (N,) f64   clip start along the ray (planar clipping, as Cycles)
* ``tmax``       (N,) f64   clip end along the ray; -inf where the sample has no ray (fisheye
                            outside its circle), so such rays always miss

Formulas (../shared/docs/blender-conversions.md, and the seed course):

* perspective: direction = c + x*a + y*b - e with x = px/W, y = 1 - py/H, e the eye, c the
  image-plane corner at distance 1, a and b its edges: the extents come from the lens, sensor
  size and sensor fit, shifted by (shift_x, shift_y) * sensor/lens;
* orthographic: origin = centre + (y - 1/2)*size_y*up + (x - 1/2)*size_x*right, constant direction;
* equirectangular: longitude from lon_min (left) to lon_max (right), latitude from lat_min
  (bottom) to lat_max (top); direction = (cos lat sin lon, sin lat, -cos lat cos lon);
* fisheye equisolid: r = 2 f sin(theta/2) on the sensor (mm), cut at fov/2.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .matrix3 import rows_dot, rows_times

SENSOR_FITS = ("AUTO", "HORIZONTAL", "VERTICAL")


class CameraError(ValueError):
    """Raised for an invalid camera (zero size, NaN transform, bad clip range...)."""


class CameraRays(NamedTuple):
    origins: np.ndarray
    directions: np.ndarray
    tmin: np.ndarray
    tmax: np.ndarray


def _rigid(world_from_camera) -> tuple[np.ndarray, np.ndarray]:
    """Returns (rotation (3,3) with unit columns, translation (3,)) of a 4x4 camera matrix."""
    m = np.asarray(world_from_camera, dtype=np.float64)
    if m.shape != (4, 4):
        raise CameraError(f"world_from_camera must be 4x4, got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise CameraError("world_from_camera contains NaN or Inf")
    r = m[:3, :3].copy()
    scale = np.linalg.norm(r, axis=0)
    if not np.all(scale > 0):
        raise CameraError("world_from_camera has a zero scale axis")
    r /= scale
    return r, m[:3, 3].copy()


def _fit_extents(fit: str, width: int, height: int, pixel_aspect: tuple, s: float) -> tuple[float, float]:
    """(ex, ey) image-plane extents for Blender's sensor fit, ``s`` the size along the fitted axis
    (sensor/lens for perspective, ortho_scale for orthographic, sensor mm for fisheye).

    AUTO fits the larger of W*pax and H*pay; HORIZONTAL and VERTICAL fit that axis."""
    pax, pay = pixel_aspect
    aspect = (width * pax) / (height * pay)
    horizontal = fit == "HORIZONTAL" or (fit == "AUTO" and width * pax >= height * pay)
    return (s, s / aspect) if horizontal else (s * aspect, s)


def _check_fit(fit: str, shift=(0.0, 0.0)) -> None:
    if fit not in SENSOR_FITS:
        raise CameraError(f"sensor_fit must be one of {SENSOR_FITS}, got {fit!r}")
    if not all(math.isfinite(v) for v in shift):
        raise CameraError(f"shift must be finite, got {tuple(shift)}")


def _fitted_sensor(fit: str, sensor_width: float, sensor_height: float) -> float:
    """The sensor size (mm) along the fitted axis: Blender uses sensor_width for AUTO and HORIZONTAL."""
    return sensor_height if fit == "VERTICAL" else sensor_width


@dataclass(frozen=True)
class _CameraBase:
    world_from_camera: np.ndarray = None
    width: int = 640
    height: int = 480
    clip_start: float = 0.1
    clip_end: float = 1000.0
    pixel_aspect: tuple = (1.0, 1.0)

    def _validate_common(self):
        if self.world_from_camera is None:
            object.__setattr__(self, "world_from_camera", np.eye(4))
        self._freeze_frame()
        if not (isinstance(self.width, (int, np.integer)) and isinstance(self.height, (int, np.integer))):
            raise CameraError("width and height must be integers")
        if self.width < 1 or self.height < 1:
            raise CameraError(f"resolution must be at least 1x1, got {self.width}x{self.height}")
        if not (math.isfinite(self.clip_start) and math.isfinite(self.clip_end)
                and 0 <= self.clip_start < self.clip_end):
            raise CameraError(f"clip range must satisfy 0 <= start < end, got "
                              f"[{self.clip_start}, {self.clip_end}]")
        pax, pay = self.pixel_aspect
        if not (pax > 0 and pay > 0 and math.isfinite(pax) and math.isfinite(pay)):
            raise CameraError("pixel aspect must be finite and > 0")

    def _freeze_frame(self):
        """Keeps world_from_camera as a read-only float64 array that owns its data, with its
        decomposition (_frame): a render asks for position and forward per tile (depth pass), and
        _rigid costs about 25 us. A matrix that already is such an array is kept as it is, so that
        dataclasses.replace(camera) shares it (and the copies compare equal, as before)."""
        m = np.asarray(self.world_from_camera, dtype=np.float64)
        if m.flags.writeable or not m.flags.owndata:
            m = m.copy()
            m.setflags(write=False)
        object.__setattr__(self, "world_from_camera", m)
        object.__setattr__(self, "_frame", _rigid(m))

    def __setstate__(self, state):
        # pickle and copy rebuild the matrix writable, and a pickle from before the cache has no
        # _frame: freeze it again.
        self.__dict__.update(state)
        self._freeze_frame()

    @property
    def rotation(self) -> np.ndarray:
        return self._frame[0].copy()

    @property
    def position(self) -> np.ndarray:
        return self._frame[1].copy()

    @property
    def forward(self) -> np.ndarray:
        """Unit viewing direction in world space (camera -Z)."""
        return -self.rotation[:, 2]

    def pixel_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """px, py (H*W,) f64 of every pixel centre, row-major with row 0 at the top."""
        jj, ii = np.mgrid[0:self.height, 0:self.width]
        return ii.ravel() + 0.5, jj.ravel() + 0.5

    def depth(self, points: np.ndarray) -> np.ndarray:
        """Blender's Z pass: distance along the viewing axis (perspective, orthographic).
        ``rows_dot``, not ``rel @ forward``: no OpenBLAS call per tile (matrix3.py)."""
        return rows_dot(np.asarray(points, float) - self.position, self.forward)

    @staticmethod
    def _xy(px, py, width, height):
        px = np.asarray(px, dtype=np.float64).ravel()
        py = np.asarray(py, dtype=np.float64).ravel()
        if px.shape != py.shape:
            raise CameraError("px and py must have the same length")
        return px / width, 1.0 - py / height


@dataclass(frozen=True)
class PerspectiveCamera(_CameraBase):
    """Blender perspective camera: lens (mm), sensor (mm), fit, shift (fraction of the fitted size)."""
    lens: float = 50.0
    sensor_width: float = 36.0
    sensor_height: float = 24.0
    sensor_fit: str = "AUTO"
    shift_x: float = 0.0
    shift_y: float = 0.0

    def __post_init__(self):
        self._validate_common()
        _check_fit(self.sensor_fit, (self.shift_x, self.shift_y))
        for name in ("lens", "sensor_width", "sensor_height"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise CameraError(f"{name} must be finite and > 0, got {v}")

    def fitted_size(self) -> float:
        """s = size / lens along the fitted axis."""
        return _fitted_sensor(self.sensor_fit, self.sensor_width, self.sensor_height) / self.lens

    def extents(self) -> tuple[float, float]:
        return _fit_extents(self.sensor_fit, self.width, self.height, self.pixel_aspect,
                            self.fitted_size())

    def image_plane(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Seed notation, world space: eye e, corner c (bottom-left at distance 1), edges a, b."""
        rot, eye = _rigid(self.world_from_camera)
        ex, ey = self.extents()
        s = self.fitted_size()
        corner_cam = np.array([self.shift_x * s - ex / 2, self.shift_y * s - ey / 2, -1.0])
        c = eye + rot @ corner_cam
        a = rot @ np.array([ex, 0.0, 0.0])
        b = rot @ np.array([0.0, ey, 0.0])
        return eye, c, a, b

    def generate_rays(self, px, py) -> CameraRays:
        x, y = self._xy(px, py, self.width, self.height)
        e, c, a, b = self.image_plane()
        d = c[None, :] + x[:, None] * a[None, :] + y[:, None] * b[None, :] - e[None, :]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        cos = rows_dot(d, self.forward)  # summed as cpp/camera_rays.h does (matrix3.py)
        origins = np.broadcast_to(e, d.shape).copy()
        return CameraRays(origins, d, self.clip_start / cos, self.clip_end / cos)


@dataclass(frozen=True)
class OrthographicCamera(_CameraBase):
    """Blender orthographic camera: ortho_scale along the fitted axis, shift in units of it."""
    ortho_scale: float = 6.0
    sensor_fit: str = "AUTO"
    shift_x: float = 0.0
    shift_y: float = 0.0

    def __post_init__(self):
        self._validate_common()
        _check_fit(self.sensor_fit, (self.shift_x, self.shift_y))
        if not (math.isfinite(self.ortho_scale) and self.ortho_scale > 0):
            raise CameraError(f"ortho_scale must be finite and > 0, got {self.ortho_scale}")

    def extents(self) -> tuple[float, float]:
        return _fit_extents(self.sensor_fit, self.width, self.height, self.pixel_aspect,
                            self.ortho_scale)

    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """World space: image centre (shift included), unit right, up and view direction."""
        rot, centre = _rigid(self.world_from_camera)
        right, up, direction = rot[:, 0], rot[:, 1], -rot[:, 2]
        centre = centre + self.shift_x * self.ortho_scale * right + self.shift_y * self.ortho_scale * up
        return centre, right, up, direction

    def generate_rays(self, px, py) -> CameraRays:
        x, y = self._xy(px, py, self.width, self.height)
        ex, ey = self.extents()
        centre, right, up, direction = self.frame()
        origins = (centre[None, :] + ((y - 0.5) * ey)[:, None] * up[None, :]
                   + ((x - 0.5) * ex)[:, None] * right[None, :])
        d = np.broadcast_to(direction, origins.shape).copy()
        n = len(x)
        return CameraRays(origins, d, np.full(n, float(self.clip_start)), np.full(n, float(self.clip_end)))


@dataclass(frozen=True)
class PanoramicCamera(_CameraBase):
    """Equirectangular (default) or fisheye equisolid panoramic camera.

    Equirectangular ranges are in radians (Blender's latitude_min/max, longitude_min/max).
    Fisheye: fisheye_lens (mm), fisheye_fov (rad), sensor size with the same fit as perspective.
    Depth (Z pass) for panoramic cameras is the distance to the camera, as in Cycles.
    """
    panorama_type: str = "EQUIRECTANGULAR"
    latitude_min: float = -math.pi / 2
    latitude_max: float = math.pi / 2
    longitude_min: float = -math.pi
    longitude_max: float = math.pi
    fisheye_lens: float = 10.5
    fisheye_fov: float = math.pi
    sensor_width: float = 36.0
    sensor_height: float = 24.0
    sensor_fit: str = "AUTO"

    def __post_init__(self):
        self._validate_common()
        _check_fit(self.sensor_fit)
        if self.panorama_type not in ("EQUIRECTANGULAR", "FISHEYE_EQUISOLID"):
            raise CameraError(f"unsupported panorama type {self.panorama_type!r}")
        if not (self.latitude_max > self.latitude_min and self.longitude_max > self.longitude_min):
            raise CameraError("panorama latitude/longitude ranges must be non-empty")
        if not (self.fisheye_lens > 0 and self.fisheye_fov > 0):
            raise CameraError("fisheye lens and fov must be > 0")

    def depth(self, points: np.ndarray) -> np.ndarray:
        return np.linalg.norm(np.asarray(points, float) - self.position, axis=-1)

    def generate_rays(self, px, py) -> CameraRays:
        x, y = self._xy(px, py, self.width, self.height)
        rot, eye = _rigid(self.world_from_camera)
        n = len(x)
        tmax = np.full(n, float(self.clip_end))
        if self.panorama_type == "EQUIRECTANGULAR":
            lon = self.longitude_min + x * (self.longitude_max - self.longitude_min)
            lat = self.latitude_min + y * (self.latitude_max - self.latitude_min)
            d_cam = np.stack([np.cos(lat) * np.sin(lon), np.sin(lat), -np.cos(lat) * np.cos(lon)], 1)
        else:
            size = _fitted_sensor(self.sensor_fit, self.sensor_width, self.sensor_height)
            sw, sh = _fit_extents(self.sensor_fit, self.width, self.height, self.pixel_aspect, size)
            u = (x - 0.5) * sw
            v = (y - 0.5) * sh
            r = np.hypot(u, v)
            ratio = np.clip(r / (2.0 * self.fisheye_lens), 0.0, 1.0)
            theta = 2.0 * np.arcsin(ratio)
            valid = (r <= 2.0 * self.fisheye_lens) & (theta <= self.fisheye_fov / 2)
            safe_r = np.where(r > 0, r, 1.0)
            st = np.sin(theta)
            d_cam = np.stack([st * u / safe_r, st * v / safe_r, -np.cos(theta)], 1)
            tmax = np.where(valid, tmax, -np.inf)
        d = rows_times(d_cam, rot.T)  # d_cam @ rot.T without a BLAS call per tile (matrix3.py)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return CameraRays(np.broadcast_to(eye, d.shape).copy(), d, np.full(n, float(self.clip_start)), tmax)
