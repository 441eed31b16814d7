"""Pixel sample positions and reconstruction filters.

``pixel_samples(x0, y0, x1, y1, n, seed)`` returns sample positions for the pixels of a rectangle:

* ``px, py``   (P*n,) f64 image coordinates (pixels, y from the top)
* ``pixel``    (P*n,) i64 flat pixel index ``j*W + i`` is left to the caller: here ``(j, i)`` pairs
               are returned as ``rows, cols`` (P*n,) i64

n = 1 gives exactly the pixel centre (the exact mode of the cross-checks). n > 1 gives a stratified
pattern: a jittered k x k grid when n = k^2, otherwise n-rooks (Latin hypercube: one sample per row
and per column of an n x n grid, shuffled). The jitter of pixel (i, j) depends only on
(seed, i, j), so any tile, in any order, on any thread, regenerates the same samples.

Filters (weights for a sample at offset (dx, dy) in pixels from a pixel centre), separable:
* box: 1 inside the pixel footprint -1/2 <= dx, dy < 1/2;
* Blackman–Harris of width w (Cycles' default pixel filter, w = 1.5 px):
  f(x) = 0.35875 − 0.48829 cos(u) + 0.14128 cos(2u) − 0.01168 cos(3u), u = 2π (x/w + 1/2), |x| < w/2.
"""
from __future__ import annotations

import numpy as np

_MIX = np.uint64(0x9E3779B97F4A7C15)


def _pixel_rng_keys(rows: np.ndarray, cols: np.ndarray, seed: int) -> np.ndarray:
    """A 64-bit hash per pixel (splitmix64 of (seed, row, col)): reproducible per-pixel jitter."""
    with np.errstate(over="ignore"):
        z = (np.uint64(seed) * _MIX + rows.astype(np.uint64) * np.uint64(0xBF58476D1CE4E5B9)
             + cols.astype(np.uint64) * np.uint64(0x94D049BB133111EB))
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return z


def _uniforms(keys: np.ndarray, n: int, stream: int) -> np.ndarray:
    """(P, n) uniforms in [0, 1) from per-pixel keys (counter-based: splitmix64 of key + counter)."""
    with np.errstate(over="ignore"):
        ctr = (np.arange(n, dtype=np.uint64)[None, :] + np.uint64(stream) * np.uint64(1 << 20))
        z = keys[:, None] + (ctr + np.uint64(1)) * _MIX
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


def stratified_offsets(rows: np.ndarray, cols: np.ndarray, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(P, n) sample offsets in [0, 1)^2 inside each pixel (see module docstring)."""
    rows = np.asarray(rows, np.int64).ravel()
    cols = np.asarray(cols, np.int64).ravel()
    if n == 1:
        half = np.full((len(rows), 1), 0.5)
        return half, half.copy()
    keys = _pixel_rng_keys(rows, cols, seed)
    jx, jy = _uniforms(keys, n, 0), _uniforms(keys, n, 1)
    k = int(round(np.sqrt(n)))
    if k * k == n:
        s = np.arange(n)
        return (s % k + jx) / k, (s // k + jy) / k
    # n-rooks: x strata in order, y strata permuted per pixel (argsort of uniforms).
    perm = np.argsort(_uniforms(keys, n, 2), axis=1)
    return (np.arange(n)[None, :] + jx) / n, (perm + jy) / n


def pixel_samples(x0: int, y0: int, x1: int, y1: int, n: int, seed: int):
    """Sample positions for every pixel of [x0, x1) x [y0, y1): (px, py, rows, cols), each (P*n,)."""
    jj, ii = np.mgrid[y0:y1, x0:x1]
    rows, cols = jj.ravel(), ii.ravel()
    ox, oy = stratified_offsets(rows, cols, n, seed)
    px = (cols[:, None] + ox).ravel()
    py = (rows[:, None] + oy).ravel()
    return px, py, np.repeat(rows, n), np.repeat(cols, n)


def blackman_harris(x: np.ndarray, width: float) -> np.ndarray:
    x = np.asarray(x, np.float64)
    inside = np.abs(x) < width / 2
    out = np.zeros(x.shape)
    # one cosine per sample: cos 2u = 2c^2 - 1, cos 3u = 4c^3 - 3c (Chebyshev), c = cos u
    c = np.cos(2.0 * np.pi * (x[inside] / width + 0.5))
    out[inside] = 0.35875 - 0.48829 * c + 0.14128 * (2 * c * c - 1) - 0.01168 * c * (4 * c * c - 3)
    return out


def filter_radius(kind: str, width: float) -> float:
    """Support radius in pixels: 1/2 for the box (the pixel itself), width/2 for Blackman–Harris."""
    return 0.5 if kind == "box" else width / 2.0


def filter_weight_1d(kind: str, width: float, d: np.ndarray) -> np.ndarray:
    """One axis of the separable filter at offset d (pixels) from a pixel centre."""
    d = np.asarray(d, np.float64)
    if kind == "box":  # half-open footprint [-1/2, 1/2): each sample belongs to exactly one pixel
        return ((d >= -0.5) & (d < 0.5)).astype(np.float64)
    return blackman_harris(d, width)


def filter_weight(kind: str, width: float, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    return filter_weight_1d(kind, width, dx) * filter_weight_1d(kind, width, dy)
