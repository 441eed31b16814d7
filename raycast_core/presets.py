"""Quality presets chosen from the measured time-vs-error front (benchmarks/accuracy_time.py,
docs/benchmarks.md). Each preset is a ``RenderSettings`` plus what it measurably costs on the
bundled Whitted scene at 160x120 on the benchmark machine (1 thread), so the panel can show it.

The sweep found that the robust algorithms (watertight triangles, robust spheres, error-bound
offsets) cost no measurable time over the fast ones while the fast ones fail the hard cases
(Moeller-Trumbore leaks through mesh seams, the fixed offset self-hits far from the origin), so
every preset keeps them; float64 costs time without lowering the image error at these sample
counts (nor, since the rendering space, far from the origin), so only the reference preset uses it.
Times re-measured 2026-12-13 after the C++ tile path (samples, camera rays and splat in C++; the
pictures are bit-identical to before, so the errors stand; min of 5, 3 for reference). Samples per pixel are what buys image error; the
max depth only matters up to 4 bounces on the bundled scenes (0: 1.0e-1, 2: 3.7e-2, 4 and 8: 3.49e-2).
"""
from __future__ import annotations

from dataclasses import dataclass

from .settings import RenderSettings


@dataclass(frozen=True)
class Preset:
    name: str
    settings: RenderSettings
    measured_ms: float          # render time (min of repeats), Whitted scene 160x120, 1 thread
    measured_rmse: float        # RMSE of linear RGB vs the converged reference (float64, 256 spp,
                                # own jitter seed; ~1e-3 is that reference's own noise floor)
    description: str


PRESETS = {
    "draft": Preset(
        "draft", RenderSettings(samples=1, max_depth=4), 5.5, 3.49e-2,
        "pixel centres, 4 bounces (the image stops changing past 4 here): interactive previews"),
    "final": Preset(
        "final", RenderSettings(samples=16, max_depth=8), 97.5, 7.90e-3,
        "16 stratified samples, 8 bounces: anti-aliased stills (error 4.4x lower than draft)"),
    "reference": Preset(
        "reference", RenderSettings(samples=256, max_depth=16, precision="float64"), 2782.0, 1.36e-3,
        "256 samples in float64, 16 bounces: ground truth for comparisons (at the reference's noise floor)"),
}


def preset(name: str) -> RenderSettings:
    """The RenderSettings of preset ``name`` ('draft', 'final' or 'reference')."""
    try:
        return PRESETS[name].settings
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; one of {sorted(PRESETS)}") from None
