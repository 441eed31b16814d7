"""Spawned-ray origins: move a hit point off its surface so the new ray cannot re-hit it.

In:  p (N,3) hit points, p_err (N,3) their absolute error bounds, n (N,3) face-forwarded unit
     geometric normals, w (N,3) new directions, all one float dtype; ``strategy`` one of
     ``OFFSET_STRATEGIES``; ``fixed_epsilon`` (float, strategy 'fixed'); optional ``side`` (N,) ±1
     to force the side (refraction uses −1).
Out: ``offset_ray_origin(...) -> (N,3)`` origins in the same dtype.

s = +1 where w·n > 0, else −1 (docs/core-api.md). The strategies:
* ``error_bounds`` (pbrt-v4 ``OffsetRayOrigin``): δ = |n|·p_err, o = p + s δ n, then each component
  with a nonzero offset is pushed one more ulp away from p (rounding of p + s δ n could undo it).
* ``ulp`` (Wächter & Binder, Ray Tracing Gems ch. 6): add int(256 s n_i) ulps to each component's
  integer bit pattern (away from p along s n); components with |p_i| < 1/32 get p_i + s n_i/65536
  instead (ulps are tiny near 0). float64 uses the int64 pattern and 256·2^29 ulps (same relative size).
* ``fixed``: o = p + s ε n with ε = fixed_epsilon (the seed's approach; fails far from the origin).
* ``mitsuba`` (mitsuba3 ``Interaction::spawn_ray``): o = p + s (1 + max_i |p_i|) RayEpsilon n,
  RayEpsilon = 1500 ε_mach (8.94e-5 in float32).
"""
from __future__ import annotations

import numpy as np

from .fp import dot, machine_epsilon, next_float_down, next_float_up

OFFSET_STRATEGIES = ("error_bounds", "ulp", "fixed", "mitsuba")

_ORIGIN = 1.0 / 32.0
_FLOAT_SCALE = 1.0 / 65536.0
_INT_SCALE = 256.0


def _ulp_offset(p, sn):
    """RTG6 ``offset_ray`` applied to p along the signed normal sn, in p's dtype."""
    dt = p.dtype
    if dt == np.float32:
        ity, scale = np.int32, _INT_SCALE
    else:
        ity, scale = np.int64, _INT_SCALE * 2.0**29
    of_i = (scale * sn).astype(ity)                      # C cast: truncation towards zero
    bits = p.view(ity)
    moved = (bits + np.where(p < 0, -of_i, of_i)).view(dt)
    near = np.abs(p) < dt.type(_ORIGIN)
    return np.where(near, p + dt.type(_FLOAT_SCALE) * sn, moved)


def offset_ray_origin(p, p_err, n, w, strategy: str = "error_bounds",
                      fixed_epsilon: float = 1e-4, side=None) -> np.ndarray:
    """Origin for a ray leaving p in direction w (see the module docstring)."""
    if strategy not in OFFSET_STRATEGIES:
        raise ValueError(f"offset strategy must be one of {OFFSET_STRATEGIES}, got {strategy!r}")
    dt = p.dtype
    if side is None:
        s = np.where(dot(w, n) > 0, dt.type(1), dt.type(-1))
    else:
        s = np.asarray(side).astype(dt)
    sn = s[:, None] * n
    if strategy == "error_bounds":
        delta = dot(np.abs(n), p_err)[:, None]
        off = delta * sn
        po = p + off
        return np.where(off > 0, next_float_up(po), np.where(off < 0, next_float_down(po), po))
    if strategy == "ulp":
        return _ulp_offset(np.ascontiguousarray(p), sn)
    if strategy == "fixed":
        return p + dt.type(fixed_epsilon) * sn
    ray_eps = dt.type(1500.0 * machine_epsilon(dt))
    scale = (dt.type(1) + np.max(np.abs(p), axis=1)) * ray_eps
    return p + scale[:, None] * sn
