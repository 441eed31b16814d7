"""Ray-sphere intersection: the seed's algebraic and geometric tests and the robust RTG ch. 7 test.

In:  origins o (N,3), unit directions d (N,3), tmin/tmax (N,), sphere centres c (S,3), radii r (S,),
     all in one float dtype (float32 or float64: the arithmetic is done in that dtype).
Out: ``sphere_t(...) -> (N,S)`` the nearest root t with tmin < t < tmax, ``inf`` where there is none;
     ``closest_sphere(...) -> (t (N,), index (N,) int64)``, index −1 on miss; ties go to the lowest index.

Methods (docs/core-api.md, "Algorithms"):
* ``algebraic``: a=1, b=2 d·(o−c), c'=|o−c|²−r², Δ=b²−4c', t=(−b∓√Δ)/2. Loses everything when
  |o−c| ≫ r (b² and 4c' cancel) and the near root when t ≪ |b| (−b+√Δ cancels).
* ``geometric``: the seed's early-rejection form. L=c−o, tP=L·d, d²=|L|²−tP²: origin outside and
  tP<0 → miss; d²>r² → miss; t = tP ∓ √(r²−d²). Same cancellation in d² as the algebraic Δ.
* ``robust``: Haines, Günther, Akenine-Möller, "Precision Improvements for Ray/Sphere Intersection",
  Ray Tracing Gems ch. 7: f=o−c, b'=−f·d, Hearn–Baker discriminant Δ=r²−|f−(f·d)d|² (the squared
  distance from the centre to the line is formed from a short vector, no b² − c cancellation), and
  Press's stable roots q=b'+sign(b')√Δ, t0=c'/q, t1=q (a=1 since |d|=1).
"""
from __future__ import annotations

import numpy as np

SPHERE_METHODS = ("robust", "algebraic", "geometric")


def _pick(t_near, t_far, tmin, tmax):
    """Nearest of two roots (t_near <= t_far) strictly inside (tmin, tmax), else inf."""
    inf = np.array(np.inf, t_near.dtype)
    near_ok = (t_near > tmin) & (t_near < tmax)
    far_ok = (t_far > tmin) & (t_far < tmax)
    return np.where(near_ok, t_near, np.where(far_ok, t_far, inf))


def sphere_t(o, d, tmin, tmax, centers, radii, method: str = "robust") -> np.ndarray:
    """(N,S) nearest hit distance of every ray with every sphere, inf where it misses."""
    if method not in SPHERE_METHODS:
        raise ValueError(f"sphere method must be one of {SPHERE_METHODS}, got {method!r}")
    dt = o.dtype
    oo, dd = o[:, None, :], d[:, None, :]                 # (N,1,3)
    cc, r = centers[None, :, :], radii[None, :]           # (1,S,3), (1,S)
    lo, hi = tmin[:, None], tmax[:, None]
    r2 = r * r
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        if method == "algebraic":
            f = oo - cc
            b = dt.type(2) * np.sum(dd * f, axis=2)
            c = np.sum(f * f, axis=2) - r2
            disc = b * b - dt.type(4) * c
            ok = disc >= 0
            s = np.sqrt(np.where(ok, disc, 0))
            t_near = (-b - s) * dt.type(0.5)
            t_far = (-b + s) * dt.type(0.5)
        elif method == "geometric":
            L = cc - oo
            tp = np.sum(L * dd, axis=2)
            l2 = np.sum(L * L, axis=2)
            outside = l2 > r2
            d2 = l2 - tp * tp
            ok = ~(outside & (tp < 0)) & (d2 <= r2)
            th = np.sqrt(np.where(ok, r2 - d2, 0))
            t_near, t_far = tp - th, tp + th
        else:
            f = oo - cc
            fd = np.sum(f * dd, axis=2)
            bp = -fd
            perp = f - fd[..., None] * dd                 # f minus its projection on the line
            disc = r2 - np.sum(perp * perp, axis=2)       # Hearn-Baker: r² − (distance to line)²
            ok = disc >= 0
            c = np.sum(f * f, axis=2) - r2
            s = np.sqrt(np.where(ok, disc, 0))
            q = bp + np.where(bp >= 0, s, -s)             # |q| = |b'| + √Δ: no cancellation
            t0 = np.where(q != 0, c / np.where(q != 0, q, 1), 0)   # q=0 only for a tangent at t=0
            t1 = q
            t_near, t_far = np.minimum(t0, t1), np.maximum(t0, t1)
        t = _pick(t_near, t_far, lo, hi)
    return np.where(ok, t, np.array(np.inf, dt))


def closest_sphere(o, d, tmin, tmax, centers, radii, method: str = "robust",
                   chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Closest sphere hit per ray over all spheres (in chunks); ties broken by the lowest index."""
    n = o.shape[0]
    best_t = np.full(n, np.inf, o.dtype)
    best_i = np.full(n, -1, np.int64)
    for s0 in range(0, len(radii), chunk):
        t = sphere_t(o, d, tmin, tmax, centers[s0:s0 + chunk], radii[s0:s0 + chunk], method)
        j = np.argmin(t, axis=1)                          # first minimum = lowest index on ties
        tj = t[np.arange(n), j]
        better = tj < best_t                              # strict: earlier chunks win ties
        best_t = np.where(better, tj, best_t)
        best_i = np.where(better, j + s0, best_i)
    return best_t, best_i
