"""Ray-triangle intersection, brute force over triangles in chunks: Möller–Trumbore and watertight.

In:  origins o (N,3), unit directions d (N,3), tmin/tmax (N,), triangle corners p0, p1, p2 (T,3), one
     float dtype (float32 or float64; the arithmetic is done in it except where noted).
Out: ``triangle_t(o, d, tmin, tmax, p0, p1, p2, method) -> (t, b1, b2)`` each (N,C), t = inf on miss;
     ``closest_triangle(...) -> (t (N,), index (N,) int64 (−1 on miss), b1 (N,), b2 (N,))``, ties to
     the lowest index. Barycentrics: p = (1−b1−b2) p0 + b1 p1 + b2 p2.

* ``moller_trumbore``: the seed's Cramer's-rule solve of o + t d = p0 + b1 (p1−p0) + b2 (p2−p0)
  (Möller & Trumbore 1997), no epsilon: det = 0 is a miss, the edges are inclusive (b1 >= 0,
  b2 >= 0, b1 + b2 <= 1). Its edge tests are not consistent between neighbours, so rays can leak
  through shared edges.
* ``watertight`` (default): Woop, Benthin, Wald, "Watertight Ray/Triangle Intersection", JCGT 2013,
  as in pbrt-v4 ``IntersectTriangle``: translate to the ray origin, permute so the ray's largest
  direction component is z, shear so the ray is +z; 2-D edge functions e0, e1, e2; hit iff they do
  not have mixed signs (zero counts as inside: both triangles of a shared edge report it, the
  closest-hit tie-break picks one), det = e0+e1+e2 = 0 is a miss. Edge functions are evaluated
  without losing the sign: in float32 mode from exact float64 products of the sheared float32
  coordinates (pbrt recomputes in double when a float result is exactly 0; float64 products of
  float32 values are exact, so the sign is always exact); in float64 mode a product difference whose
  sign is uncertain (|e| <= 4ε(|ab|+|cd|), including e = 0) is recomputed with error-free products
  (Dekker's TwoProduct). The shared edge gets the same sign from both triangles: no leaks.
  t = (e0 z0 + e1 z1 + e2 z2)/det, tested strictly inside (tmin, tmax). Since the e_i share a sign,
  t is a convex combination of the z_i: if every vertex is conservatively in front of the origin
  (min z_i > γ(3) max|z_i|) t > 0 is certain and the hit is kept. Otherwise (the origin is on or
  next to the triangle) it is rejected if t <= δt, pbrt-v4's conservative bound on the rounding
  error of t (so a hit "at the origin up to rounding" is never reported; this is what lets the
  error-bound offset be exactly 0 for a point with zero error, e.g. on an axis-aligned triangle,
  without self-intersection). pbrt applies δt to every hit, but δt grows like max|z|²/det (the
  sheared vertex errors are absolute, ~γ(5) max|z|): in float32 that rejected legitimate hits on
  far, near-edge-on triangles (unit triangles at 1e4: 5 %, 1e5: 42 %, 1e6: all).
"""
from __future__ import annotations

import numpy as np

from .fp import gamma

TRIANGLE_METHODS = ("watertight", "moller_trumbore")
_SPLIT = 134217729.0          # 2^27 + 1, Veltkamp/Dekker splitting constant for float64


def _two_product(a, b):
    """Dekker: (p, e) with p = fl(a b) and p + e = a b exactly (float64, no overflow assumed)."""
    p = a * b
    ca = _SPLIT * a
    ah = ca - (ca - a)
    al = a - ah
    cb = _SPLIT * b
    bh = cb - (cb - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


def _difference_of_products(a, b, c, d, dtype):
    """a b − c d with the correct sign, returned in ``dtype`` (see the module docstring)."""
    if dtype == np.float32:
        r64 = a.astype(np.float64) * b.astype(np.float64) - c.astype(np.float64) * d.astype(np.float64)
        return r64.astype(np.float32), np.sign(r64)
    ab, cd = a * b, c * d
    r = ab - cd
    unsure = np.abs(r) <= 4 * 2.0**-53 * (np.abs(ab) + np.abs(cd))
    if np.any(unsure):
        p1, e1 = _two_product(a[unsure], b[unsure])
        p2, e2 = _two_product(c[unsure], d[unsure])
        r[unsure] = (p1 - p2) + (e1 - e2)
    return r, np.sign(r)


def _moller_trumbore(o, d, tmin, tmax, p0, e1, e2):
    """(t, b1, b2) each (N,C); p0, e1 = p1−p0, e2 = p2−p0 of one chunk, (C,3)."""
    dt = o.dtype
    D = d[:, None, :]
    pvec = np.cross(D, e2[None, :, :])                    # d × e2
    det = np.sum(e1[None] * pvec, axis=2)
    ok = det != 0
    inv = dt.type(1) / np.where(ok, det, 1)
    tvec = o[:, None, :] - p0[None]
    u = np.sum(tvec * pvec, axis=2) * inv
    qvec = np.cross(tvec, e1[None, :, :])
    v = np.sum(D * qvec, axis=2) * inv
    t = np.sum(e2[None] * qvec, axis=2) * inv
    ok &= (u >= 0) & (v >= 0) & (u + v <= 1) & (t > tmin[:, None]) & (t < tmax[:, None])
    zero = np.array(0, dt)
    return np.where(ok, t, np.array(np.inf, dt)), np.where(ok, u, zero), np.where(ok, v, zero)


def _watertight(o, d, tmin, tmax, p0, p1, p2):
    """(t, b1, b2) each (N,C) for one chunk of triangles (C,3) each."""
    dt = o.dtype
    n, c = o.shape[0], p0.shape[0]
    t_out = np.full((n, c), np.inf, dt)
    b1_out = np.zeros((n, c), dt)
    b2_out = np.zeros((n, c), dt)
    # pbrt-v4 MaxComponentIndex (ties go to the later axis): x if |dx|>|dy| and |dx|>|dz|, ...
    ad = np.abs(d)
    kz_all = np.where(ad[:, 0] > ad[:, 1], np.where(ad[:, 0] > ad[:, 2], 0, 2),
                      np.where(ad[:, 1] > ad[:, 2], 1, 2))
    for kz in range(3):
        rows = np.nonzero(kz_all == kz)[0]
        if rows.size == 0:
            continue
        kx = (kz + 1) % 3
        ky = (kx + 1) % 3
        oo, dd = o[rows], d[rows]
        dz = dd[:, kz]
        sx = (-dd[:, kx] / dz)[:, None]                  # shear so the ray becomes +z
        sy = (-dd[:, ky] / dz)[:, None]
        sz = (dt.type(1) / dz)[:, None]

        def local(p):
            x = p[None, :, kx] - oo[:, None, kx]          # translate to the ray origin, permute
            y = p[None, :, ky] - oo[:, None, ky]
            z = p[None, :, kz] - oo[:, None, kz]
            return x + sx * z, y + sy * z, z

        ax, ay, az = local(p0)
        bx, by, bz = local(p1)
        cx, cy, cz = local(p2)
        e0, s0 = _difference_of_products(bx, cy, by, cx, dt)   # edge p1→p2, weight of p0
        e1, s1 = _difference_of_products(cx, ay, cy, ax, dt)   # edge p2→p0, weight of p1
        e2, s2 = _difference_of_products(ax, by, ay, bx, dt)   # edge p0→p1, weight of p2
        mixed = ((s0 < 0) | (s1 < 0) | (s2 < 0)) & ((s0 > 0) | (s1 > 0) | (s2 > 0))
        det = e0 + e1 + e2
        ok = ~mixed & (det != 0)
        inv = dt.type(1) / np.where(ok, det, 1)
        z0, z1, z2 = az * sz, bz * sz, cz * sz
        t = (e0 * z0 + e1 * z1 + e2 * z2) * inv
        ok &= (t > tmin[rows, None]) & (t < tmax[rows, None])
        # pbrt-v4 IntersectTriangle: t must exceed its own rounding-error bound δt (evaluated
        # only for the candidates that passed every other test).
        k = np.nonzero(ok)
        if k[0].size:
            g2, g3, g5 = (dt.type(gamma(n_, dt)) for n_ in (2, 3, 5))
            amax = lambda a, b, c_: np.maximum(np.maximum(np.abs(a[k]), np.abs(b[k])), np.abs(c_[k]))
            max_z, max_x, max_y = amax(z0, z1, z2), amax(ax, bx, cx), amax(ay, by, cy)
            max_e = amax(e0, e1, e2)
            delta_z = g3 * max_z
            # Every vertex conservatively in front of the origin: t, a convex combination of the
            # z's, is surely > 0 and the hit is kept without δt (which grows like max_z²/det and
            # rejected legitimate far hits in float32).
            front = np.minimum(np.minimum(z0[k], z1[k]), z2[k]) > delta_z
            delta_x = g5 * (max_x + max_z)
            delta_y = g5 * (max_y + max_z)
            delta_e = dt.type(2) * (g2 * max_x * max_y + delta_y * max_x + delta_x * max_y)
            delta_t = (dt.type(3) * (g3 * max_e * max_z + delta_e * max_z + delta_z * max_e)
                       * np.abs(inv[k]))
            ok[k] = front | (t[k] > delta_t)
        t_out[rows] = np.where(ok, t, np.array(np.inf, dt))
        b1_out[rows] = np.where(ok, e1 * inv, 0)
        b2_out[rows] = np.where(ok, e2 * inv, 0)
    return t_out, b1_out, b2_out


def triangle_t(o, d, tmin, tmax, p0, p1, p2, method: str = "watertight"):
    """(t, b1, b2), each (N,C), for every ray against every given triangle; t = inf on miss."""
    if method not in TRIANGLE_METHODS:
        raise ValueError(f"triangle method must be one of {TRIANGLE_METHODS}, got {method!r}")
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        if method == "moller_trumbore":
            return _moller_trumbore(o, d, tmin, tmax, p0, p1 - p0, p2 - p0)
        return _watertight(o, d, tmin, tmax, p0, p1, p2)


def closest_triangle(o, d, tmin, tmax, p0, p1, p2, method: str = "watertight",
                     budget: int = 1 << 20):
    """Closest triangle per ray over all triangles, in chunks of about ``budget`` ray-triangle pairs.

    Returns t (N,), index (N,) int64 (−1 on miss), b1 (N,), b2 (N,). Ties go to the lowest index:
    argmin takes the first minimum within a chunk and later chunks must be strictly closer.
    """
    n = o.shape[0]
    best_t = np.full(n, np.inf, o.dtype)
    best_i = np.full(n, -1, np.int64)
    best_b1 = np.zeros(n, o.dtype)
    best_b2 = np.zeros(n, o.dtype)
    if n == 0:
        return best_t, best_i, best_b1, best_b2
    chunk = max(1, budget // n)
    rows = np.arange(n)
    for c0 in range(0, p0.shape[0], chunk):
        sl = slice(c0, c0 + chunk)
        t, b1, b2 = triangle_t(o, d, tmin, tmax, p0[sl], p1[sl], p2[sl], method)
        j = np.argmin(t, axis=1)
        tj = t[rows, j]
        better = tj < best_t
        best_t = np.where(better, tj, best_t)
        best_i = np.where(better, j + c0, best_i)
        best_b1 = np.where(better, b1[rows, j], best_b1)
        best_b2 = np.where(better, b2[rows, j], best_b2)
    return best_t, best_i, best_b1, best_b2
