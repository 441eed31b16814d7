"""Render settings: precision, algorithms, effect overrides, sampling, depth.

In:  keyword values (the allowed names are the tuples below). Out: ``RenderSettings``, frozen;
``with_(**changes)`` returns a copy. A value outside its allowed set or range raises ``ValueError``.
Every accuracy choice is a setting so that the benchmarks can show what each one costs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

PRECISIONS = ("float32", "float64")
TRIANGLE_TESTS = ("watertight", "moller_trumbore")
SPHERE_TESTS = ("robust", "algebraic", "geometric")
# error_bounds: pbrt-v4 style offset by the hit point's rounding-error bound along the normal;
# ulp: Ray Tracing Gems ch. 6 integer-ulp offset; fixed: origin + fixed_epsilon * normal;
# mitsuba: (1 + max|p|) * 8.94e-5 along the normal, as Mitsuba 3 does.
OFFSETS = ("error_bounds", "ulp", "fixed", "mitsuba")
OVERRIDES = ("AUTO", "ON", "OFF")
FILTERS = ("box", "blackman_harris")
BACKENDS = ("cpp", "reference")
EFFECTS = ("shadows", "reflection", "refraction", "supersampling")
# auto: scenes far from the world origin compared with their size are traced in a frame next to
# the camera (rendering_space.py); world: always in world coordinates.
RENDER_SPACES = ("auto", "world")


@dataclass(frozen=True)
class RenderSettings:
    samples: int = 1                    # samples per pixel; 1 = exactly the pixel centre
    pixel_filter: str = "box"           # reconstruction filter for samples > 1
    filter_width: float = 1.5           # pixels (Blender's default Blackman-Harris width)
    max_depth: int = 8                  # maximum number of specular bounces
    precision: str = "float32"
    render_space: str = "auto"
    triangle_test: str = "watertight"
    sphere_test: str = "robust"
    offset: str = "error_bounds"
    fixed_epsilon: float = 1e-4         # only used by offset='fixed'
    shadows: str = "AUTO"
    reflection: str = "AUTO"
    refraction: str = "AUTO"
    supersampling: str = "AUTO"
    transparent_film: bool = False      # alpha 0 on background
    threads: int = 0                    # 0 = all cores
    tile_size: int = 64
    backend: str = "cpp"
    seed: int = 0                       # stratified-sample jitter seed

    def __post_init__(self):
        def check(name, allowed):
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
        check("precision", PRECISIONS)
        check("render_space", RENDER_SPACES)
        check("triangle_test", TRIANGLE_TESTS)
        check("sphere_test", SPHERE_TESTS)
        check("offset", OFFSETS)
        check("pixel_filter", FILTERS)
        check("backend", BACKENDS)
        for e in EFFECTS:
            check(e, OVERRIDES)
        if not (isinstance(self.samples, int) and 1 <= self.samples <= 65536):
            raise ValueError(f"samples must be an integer in [1, 65536], got {self.samples!r}")
        if not (isinstance(self.max_depth, int) and 0 <= self.max_depth <= 64):
            raise ValueError(f"max_depth must be an integer in [0, 64], got {self.max_depth!r}")
        if not (math.isfinite(self.filter_width) and self.filter_width > 0):
            raise ValueError(f"filter_width must be finite and > 0, got {self.filter_width!r}")
        if not (math.isfinite(self.fixed_epsilon) and self.fixed_epsilon >= 0):
            raise ValueError(f"fixed_epsilon must be finite and >= 0, got {self.fixed_epsilon!r}")
        if not (isinstance(self.threads, int) and self.threads >= 0):
            raise ValueError("threads must be an integer >= 0")
        if not (isinstance(self.tile_size, int) and self.tile_size >= 1):
            raise ValueError("tile_size must be an integer >= 1")
        # The jitter hash takes the seed as a uint64 (sampling.py, cpp/sampler.h).
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool) and 0 <= self.seed < 2**64):
            raise ValueError(f"seed must be an integer in [0, 2^64), got {self.seed!r}")

    def with_(self, **changes) -> "RenderSettings":
        return replace(self, **changes)
