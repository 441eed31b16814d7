"""Blender light units to radiometric quantities (the one place these factors live).

Source: ../shared/docs/blender-conversions.md (checked against Cycles 5.0.1 and Mitsuba 3.9.1).
``power`` is Blender's ``energy`` (W) times colour (times temperature colour, times 2^exposure),
an RGB triple; every function returns an RGB triple as float64 (3,).
"""
from __future__ import annotations

import math

import numpy as np


def blender_power(energy: float, color=(1.0, 1.0, 1.0), exposure: float = 0.0,
                  temperature_color=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Phi = energy * color * temperature_color * 2^exposure (RGB watts)."""
    return (float(energy) * np.asarray(color, float) * np.asarray(temperature_color, float)
            * 2.0 ** float(exposure))


def point_intensity(power) -> np.ndarray:
    """Point and spot lights: intensity I = Phi / (4 pi) W/sr (spot power is not confined)."""
    return np.asarray(power, float) / (4.0 * math.pi)


def sun_irradiance(power) -> np.ndarray:
    """Sun: irradiance E = Phi W/m^2 at normal incidence (Blender's 'strength')."""
    return np.asarray(power, float).copy()


def area_radiance(power, area: float, normalize: bool = True) -> np.ndarray:
    """Area light: L = Phi / (pi A) W/(m^2 sr) (normalize=True, Blender >= 4.0), else Phi / pi."""
    if normalize:
        if not area > 0:
            raise ValueError("area light with zero area")
        return np.asarray(power, float) / (math.pi * float(area))
    return np.asarray(power, float) / math.pi


def area_radiance_legacy(power, area: float) -> np.ndarray:
    """Area light in Blender < 4.0: L = Phi / (4 A) (the old Cycles kernel's 0.25 * inv_area)."""
    if not area > 0:
        raise ValueError("area light with zero area")
    return np.asarray(power, float) / (4.0 * float(area))


def rect_area(size_x: float, size_y: float, scale_x: float = 1.0, scale_y: float = 1.0) -> float:
    return abs(size_x * size_y * scale_x * scale_y)


def disk_area(size_x: float, size_y: float, scale_x: float = 1.0, scale_y: float = 1.0) -> float:
    """Disk/ellipse with diameters size_x, size_y: pi/4 of the rectangle."""
    return math.pi / 4.0 * rect_area(size_x, size_y, scale_x, scale_y)
