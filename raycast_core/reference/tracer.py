"""``ReferenceTracer``: the NumPy oracle implementing the Tracer contract of docs/core-api.md.

In:  ``ReferenceTracer(scene: Scene, settings: RenderSettings)``; queries take origins (N,3),
     unit directions (N,3), tmin (N,), tmax (N,) as float32 or float64 arrays (converted to the
     tracer precision), and a visibility mask or an ``EffectPlan``.
Out: ``intersect -> Hits`` (tracer precision, int32 ids), ``occluded -> (N,) bool``,
     ``shade -> ShadeResult``.

Validation: wrong shapes or dtypes, negative tmin and a bad mask raise ``ValueError``. A ray with
NaN/Inf in its origin or direction, or a NaN tmin/tmax, misses without touching the others.
"""
from __future__ import annotations

import numpy as np

from ..hits import Hits
from ..scene import VIS_ALL, VIS_SHADOW, Scene
from ..settings import RenderSettings
from .closest import Geometry
from .fp import dtype_of
from .shade import WhittedShader


def _check_rays(origins, directions, tmin, tmax, dtype):
    """Validated copies in ``dtype`` and the (N,) mask of finite rays."""
    arrs = []
    for name, a, nd in (("origins", origins, 2), ("directions", directions, 2), ("tmin", tmin, 1),
                        ("tmax", tmax, 1)):
        a = np.asarray(a)
        if a.dtype not in (np.float32, np.float64):
            raise ValueError(f"{name} must be float32 or float64, got dtype {a.dtype}")
        if a.ndim != nd or (nd == 2 and a.shape[1] != 3):
            want = "(N, 3)" if nd == 2 else "(N,)"
            raise ValueError(f"{name} must have shape {want}, got {a.shape}")
        arrs.append(a)
    n = arrs[0].shape[0]
    if any(a.shape[0] != n for a in arrs):
        raise ValueError(f"origins, directions, tmin, tmax must have the same length N, got "
                         f"{[a.shape[0] for a in arrs]}")
    o, d, lo, hi = arrs
    if np.any(lo < 0):
        raise ValueError(f"tmin must be >= 0 (got min {float(np.nanmin(lo))})")
    valid = (np.all(np.isfinite(o), axis=1) & np.all(np.isfinite(d), axis=1)
             & ~np.isnan(lo) & ~np.isnan(hi))
    cast = [np.ascontiguousarray(a, dtype) for a in arrs]
    return (*cast, valid)


def _check_mask(mask) -> int:
    m = int(mask)
    if m != mask or not (0 <= m <= 255):
        raise ValueError(f"mask must be an integer bit mask in [0, 255], got {mask!r}")
    return m


class ReferenceTracer:
    """Brute-force NumPy tracer (the oracle). See the module docstring."""

    def __init__(self, scene: Scene, settings: RenderSettings | None = None):
        if not isinstance(scene, Scene):
            raise ValueError(f"scene must be a raycast_core.Scene, got {type(scene).__name__}")
        self.scene = scene
        self.settings = settings = settings or RenderSettings(backend="reference")
        self.dtype = dtype_of(settings.precision)
        self.geom = Geometry(scene, self.dtype, settings.triangle_test, settings.sphere_test)
        self.shader = WhittedShader(self.geom, scene, settings.offset, settings.fixed_epsilon)

    def _miss(self, n) -> Hits:
        dt = self.dtype
        return Hits(np.full(n, np.inf, dt), np.full(n, -1, np.int32), np.full(n, -1, np.int32),
                    np.full(n, -1, np.int32), np.zeros((n, 2), dt), np.zeros((n, 3), dt),
                    np.zeros((n, 3), dt), np.zeros((n, 3), dt), np.zeros((n, 3), dt))

    def intersect(self, origins, directions, tmin, tmax, mask=VIS_ALL) -> Hits:
        o, d, lo, hi, valid = _check_rays(origins, directions, tmin, tmax, self.dtype)
        mask = _check_mask(mask)
        out = self._miss(o.shape[0])
        vi = np.nonzero(valid)[0]
        if vi.size:
            h = self.geom.closest(o[vi], d[vi], lo[vi], hi[vi], mask)
            for full, part in zip(out, h):
                full[vi] = part
        return out

    def occluded(self, origins, directions, tmin, tmax, mask=VIS_SHADOW) -> np.ndarray:
        o, d, lo, hi, valid = _check_rays(origins, directions, tmin, tmax, self.dtype)
        mask = _check_mask(mask)
        out = np.zeros(o.shape[0], bool)
        vi = np.nonzero(valid)[0]
        if vi.size:
            out[vi] = self.geom.any_hit(o[vi], d[vi], lo[vi], hi[vi], mask)
        return out

    def shade(self, origins, directions, tmin, tmax, plan):
        o, d, lo, hi, valid = _check_rays(origins, directions, tmin, tmax, self.dtype)
        for attr in ("shadows", "shadow_lights", "reflection", "refraction", "max_depth"):
            if not hasattr(plan, attr):
                raise ValueError(f"plan must be an EffectPlan (missing '{attr}')")
        return self.shader.render(o, d, lo, hi, valid, plan)
