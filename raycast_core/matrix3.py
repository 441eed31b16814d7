"""Products of many 3-vectors with one 3-vector or 3x3 matrix, without BLAS.

In: ``rows`` (..., 3), converted to float64; ``v`` (3,) or ``m`` (3, 3) float64.
Out: ``rows_dot`` (...,) float64, ``rows_times`` (..., 3) float64 (``rows @ m``).

Why not ``@``: a NumPy product over many rows is an OpenBLAS call, which wakes OpenBLAS's worker
threads; they then spin (``sched_yield``) for about 0.1 s on the other core, while the C++ render
that follows wants it (measured: two render threads were no faster than one on 2 cores, and a
cornell render after the add-on's export took 178 ms instead of 129-141; docs/benchmarks.md,
stops 13 and 14). The sums are also fixed, ``(r0 v0 + r1 v1) + r2 v2`` as cpp/camera_rays.h sums
them, so they are the same on every CPU (BLAS kernels may or may not fuse multiply-adds).
"""
from __future__ import annotations

import numpy as np


def rows_dot(rows, v) -> np.ndarray:
    """rows (..., 3) . v (3,) per row: (r0 v0 + r1 v1) + r2 v2 in float64."""
    r = np.asarray(rows, np.float64)
    return (r[..., 0] * v[0] + r[..., 1] * v[1]) + r[..., 2] * v[2]


def rows_times(rows, m) -> np.ndarray:
    """rows (..., 3) @ m (3, 3) in float64: column j is rows_dot(rows, m[:, j])."""
    r = np.asarray(rows, np.float64)
    out = np.empty(r.shape)
    for j in range(3):
        out[..., j] = rows_dot(r, m[:, j])
    return out
