"""Floating-point helpers: the tracer precision, rounding-error bounds and ulp steps.

In:  a precision name ('float32' | 'float64') or a NumPy dtype; arrays of that dtype.
Out: ``dtype_of(name) -> np.dtype``; ``machine_epsilon(dtype) -> float`` (unit roundoff ε,
     2^-24 or 2^-53); ``gamma(n, dtype) -> float`` γ(n) = nε/(1−nε) (pbrt-v4 ``util/float.h``);
     ``next_float_up/down(x) -> same shape and dtype`` (one ulp towards ±inf, np.nextafter).
"""
from __future__ import annotations

import numpy as np

_DTYPES = {"float32": np.dtype(np.float32), "float64": np.dtype(np.float64)}


def dtype_of(precision) -> np.dtype:
    """The NumPy dtype for a precision name or dtype; ValueError for anything else."""
    if isinstance(precision, str):
        if precision not in _DTYPES:
            raise ValueError(f"precision must be one of {tuple(_DTYPES)}, got {precision!r}")
        return _DTYPES[precision]
    dt = np.dtype(precision)
    if dt not in (_DTYPES["float32"], _DTYPES["float64"]):
        raise ValueError(f"precision dtype must be float32 or float64, got {dt}")
    return dt


def machine_epsilon(dtype) -> float:
    """Unit roundoff ε: half the distance from 1 to the next float (2^-24 or 2^-53)."""
    return float(np.finfo(dtype_of(dtype)).eps) * 0.5


def gamma(n: int, dtype) -> float:
    """γ(n) = nε/(1−nε): bound on the relative error of n chained roundings (Higham; pbrt-v4)."""
    e = machine_epsilon(dtype)
    return n * e / (1.0 - n * e)


def next_float_up(x: np.ndarray) -> np.ndarray:
    """The next representable value towards +inf, elementwise, in x's own dtype (−0 → +denorm)."""
    x = np.asarray(x)
    return np.nextafter(x, np.array(np.inf, x.dtype))


def next_float_down(x: np.ndarray) -> np.ndarray:
    """The next representable value towards −inf, elementwise, in x's own dtype."""
    x = np.asarray(x)
    return np.nextafter(x, np.array(-np.inf, x.dtype))


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product over the last axis, (..., 3) x (..., 3) -> (...), dtype preserved."""
    return np.einsum("...i,...i->...", a, b)


def normalize(v: np.ndarray) -> np.ndarray:
    """v / |v| over the last axis; zero vectors stay zero (no NaN)."""
    n = np.sqrt(dot(v, v))[..., None]
    return np.where(n > 0, v / np.where(n > 0, n, 1), 0).astype(v.dtype, copy=False)
