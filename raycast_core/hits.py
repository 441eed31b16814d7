"""Result structures shared by both backends (structures of arrays, see docs/core-api.md).

In:  the arrays a tracer returns. Out: ``Hits`` (``Tracer.intersect``) and ``ShadeResult``
(``Tracer.shade``), NamedTuples; shapes and dtypes are in the field comments.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Hits(NamedTuple):
    t: np.ndarray               # (N,) float, inf on miss
    prim_id: np.ndarray         # (N,) int32, -1 on miss
    object_id: np.ndarray       # (N,) int32, -1 on miss
    material: np.ndarray        # (N,) int32, -1 on miss
    bary: np.ndarray            # (N,2) float, triangle (b1, b2)
    position: np.ndarray        # (N,3) float
    position_error: np.ndarray  # (N,3) float, conservative absolute bound
    geom_normal: np.ndarray     # (N,3) float, unit, as stored
    shading_normal: np.ndarray  # (N,3) float, unit

    @property
    def hit(self) -> np.ndarray:
        return self.prim_id >= 0


class ShadeResult(NamedTuple):
    radiance: np.ndarray        # (N,3) float32
    hit: np.ndarray             # (N,) bool
    t: np.ndarray               # (N,) float64, inf on miss
    position: np.ndarray        # (N,3) float64
    normal: np.ndarray          # (N,3) float32, face-forwarded shading normal
    object_id: np.ndarray       # (N,) int32
    material: np.ndarray        # (N,) int32
    counts: dict                # rays traced per kind
