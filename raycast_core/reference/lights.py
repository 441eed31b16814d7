"""Light samples seen from shading points: direction, distance and irradiance per sample.

In:  a ``LightTable`` (raycast_core/scene.py), a light index l, shading points p (N,3) float64.
Out: ``light_samples(lights, l, p) -> LightSamples`` with K samples (K = 1, or S² for area lights):
     ``wi`` (K,N,3) unit direction towards the sample, ``dist`` (K,N) distance (inf for the sun),
     ``E`` (K,N,3) RGB irradiance at normal incidence (0 where the light does not reach, i.e. outside
     a spot cone or behind an area light), ``point`` (K,N,3) the sample point (None for the sun),
     ``valid`` (K,N) bool (False where the area light faces away: cos_l <= 0).

Formulas (docs/core-api.md, "Whitted shading"):
* point: E = I/dist²; spot: × falloff(cosθ = −wi·axis): 0 if cosθ <= cos_half, 1 if blend = 0,
  else smoothstep(0, 1, (cosθ − cos_half)/((1 − cos_half) blend)) (Cycles, no extra cosine);
* sun: wi = −direction, E = irradiance;
* area, S samples per axis at the cell centres a_k = 2(k+½)/S − 1: rect q = c + a_i u + a_j v,
  A = 4|u×v|; disk: (a_i, a_j) through Shirley–Chiu's concentric map, A = π|u×v|;
  cos_l = −wi·direction, E = L cos_l (A/S²)/dist² (one-sided).
"""
from __future__ import annotations

import math
from typing import NamedTuple, Optional

import numpy as np

from ..scene import (LIGHT_AREA_DISK, LIGHT_AREA_RECT, LIGHT_POINT, LIGHT_SPOT, LIGHT_SUN,
                     LightTable)


class LightSamples(NamedTuple):
    wi: np.ndarray                 # (K,N,3)
    dist: np.ndarray               # (K,N)
    E: np.ndarray                  # (K,N,3)
    point: Optional[np.ndarray]    # (K,N,3) or None (sun)
    valid: np.ndarray              # (K,N) bool


def smoothstep01(x):
    """smoothstep(0, 1, x) = c²(3 − 2c) with c = clamp(x, 0, 1)."""
    c = np.clip(x, 0.0, 1.0)
    return c * c * (3.0 - 2.0 * c)


def spot_falloff(cos_theta, cos_half: float, blend: float):
    """Cycles' spot falloff for cosθ = −wi·axis (see the module docstring)."""
    cos_theta = np.asarray(cos_theta, np.float64)
    inside = cos_theta > cos_half
    if blend == 0:
        return np.where(inside, 1.0, 0.0)
    denom = (1.0 - cos_half) * blend
    x = (cos_theta - cos_half) / denom if denom > 0 else np.where(inside, 1.0, 0.0)
    return np.where(inside, smoothstep01(x), 0.0)


def cell_centres(s: int) -> np.ndarray:
    """(S,) deterministic stratum centres a_k = 2(k+½)/S − 1 in (−1, 1)."""
    return 2.0 * (np.arange(s) + 0.5) / s - 1.0


def concentric_disk(a, b):
    """Shirley & Chiu 1997 concentric map of the square [−1,1]² to the unit disk (pbrt-v4 form)."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    use_a = np.abs(a) > np.abs(b)
    r = np.where(use_a, a, b)
    with np.errstate(invalid="ignore", divide="ignore"):
        theta = np.where(use_a, (math.pi / 4) * (b / np.where(a != 0, a, 1)),
                         math.pi / 2 - (math.pi / 4) * (a / np.where(b != 0, b, 1)))
    zero = (a == 0) & (b == 0)
    return np.where(zero, 0.0, r * np.cos(theta)), np.where(zero, 0.0, r * np.sin(theta))


def area_sample_offsets(kind: int, s: int, u, v) -> tuple[np.ndarray, float]:
    """(S²,3) sample points relative to the light centre, and the light area A."""
    a = cell_centres(s)
    ai, aj = np.meshgrid(a, a, indexing="ij")               # i along u (outer), j along v
    ai, aj = ai.ravel(), aj.ravel()
    u = np.asarray(u, np.float64)
    v = np.asarray(v, np.float64)
    area_uv = float(np.linalg.norm(np.cross(u, v)))
    if kind == LIGHT_AREA_DISK:
        x, y = concentric_disk(ai, aj)
        return x[:, None] * u + y[:, None] * v, math.pi * area_uv
    return ai[:, None] * u + aj[:, None] * v, 4.0 * area_uv


def light_samples(lights: LightTable, l: int, p: np.ndarray) -> LightSamples:
    p = np.asarray(p, np.float64)
    n = p.shape[0]
    kind = int(lights.kind[l])
    rad = lights.radiance[l]
    axis = lights.direction[l]
    if kind == LIGHT_SUN:
        wi = np.broadcast_to(-axis, (1, n, 3)).copy()
        return LightSamples(wi, np.full((1, n), np.inf), np.broadcast_to(rad, (1, n, 3)).copy(),
                            None, np.ones((1, n), bool))
    if kind in (LIGHT_POINT, LIGHT_SPOT):
        q = np.broadcast_to(lights.position[l], (1, n, 3))
        scale_area = None
    elif kind in (LIGHT_AREA_RECT, LIGHT_AREA_DISK):
        offs, area = area_sample_offsets(kind, int(lights.samples[l]), lights.u[l], lights.v[l])
        q = np.broadcast_to((lights.position[l] + offs)[:, None, :], (len(offs), n, 3))
        scale_area = area / len(offs)
    else:
        raise ValueError(f"light {l}: unknown kind {kind}")
    to = q - p[None]
    dist = np.sqrt(np.sum(to * to, axis=2))
    with np.errstate(invalid="ignore", divide="ignore"):
        wi = np.where(dist[..., None] > 0, to / np.where(dist > 0, dist, 1)[..., None], 0.0)
        inv_d2 = np.where(dist > 0, 1.0 / (dist * dist), 0.0)
    valid = dist > 0
    if kind == LIGHT_POINT:
        E = rad * inv_d2[..., None]
    elif kind == LIGHT_SPOT:
        fall = spot_falloff(-(wi @ axis), float(lights.spot_cos_half[l]), float(lights.spot_blend[l]))
        E = rad * (inv_d2 * fall)[..., None]
    else:
        cos_l = -(wi @ axis)
        valid &= cos_l > 0
        E = rad * np.where(valid, cos_l * scale_area * inv_d2, 0.0)[..., None]
    return LightSamples(wi, dist, E, np.array(q), valid)
