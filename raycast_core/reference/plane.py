"""Ray-plane intersection with the implicit form n·x + D = 0.

In:  origins o (N,3), unit directions d (N,3), tmin/tmax (N,), plane points q (P,3), unit normals
     n (P,3), all one float dtype (the arithmetic is done in it).
Out: ``plane_t(...) -> (N,P)`` t = −(n·o + D)/(n·d) with D = −n·q, ``inf`` where n·d = 0 or t is not
     strictly inside (tmin, tmax); ``closest_plane(...) -> (t (N,), index (N,) int64, −1 on miss)``.
Both faces are hit (the shader face-forwards). D is formed in float64 and rounded once to the
tracer dtype, so a plane far from the origin keeps its offset to the last bit.
"""
from __future__ import annotations

import numpy as np


def plane_offsets(points: np.ndarray, normals: np.ndarray, dtype) -> np.ndarray:
    """D = −n·q per plane, (P,), computed in float64 and rounded once to ``dtype``."""
    return (-np.sum(np.asarray(normals, np.float64) * np.asarray(points, np.float64), axis=1)).astype(dtype)


def plane_t(o, d, tmin, tmax, normals, offsets) -> np.ndarray:
    """(N,P) hit distance of every ray with every plane, inf on a miss."""
    dt = o.dtype
    num = o @ normals.T + offsets[None, :]                # n·o + D, (N,P)
    den = d @ normals.T                                   # n·d
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        t = -num / np.where(den != 0, den, 1)
    ok = (den != 0) & (t > tmin[:, None]) & (t < tmax[:, None])
    return np.where(ok, t, np.array(np.inf, dt))


def closest_plane(o, d, tmin, tmax, normals, offsets) -> tuple[np.ndarray, np.ndarray]:
    """Closest plane hit per ray; ties broken by the lowest index."""
    n = o.shape[0]
    if len(offsets) == 0:
        return np.full(n, np.inf, o.dtype), np.full(n, -1, np.int64)
    t = plane_t(o, d, tmin, tmax, normals, offsets)
    j = np.argmin(t, axis=1)
    tj = t[np.arange(n), j]
    return tj, np.where(np.isfinite(tj), j, -1).astype(np.int64)
