"""Effect planning: which effects this scene calls for, and why (placeholder, see render.py)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class EffectPlan:
    shadows: bool
    shadow_lights: np.ndarray   # (L,) bool
    reflection: bool
    refraction: bool
    max_depth: int
    samples: int = 1
    reasons: dict = field(default_factory=dict)
