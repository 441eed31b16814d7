"""Quality presets chosen from the measured time-vs-error front (benchmarks/accuracy_time.py,
docs/benchmarks.md). Each preset is a ``RenderSettings`` plus what it measurably costs on the
bundled Whitted scene at 160x120 on the benchmark machine (1 thread), so the panel can show it.

The sweep found that the robust algorithms (watertight triangles, robust spheres, error-bound
offsets) cost no measurable time over the fast ones while the fast ones fail the hard cases
(Moeller-Trumbore leaks through mesh seams, the fixed offset self-hits far from the origin), so
every preset keeps them; float64 costs time without lowering the image error at these sample
counts, so only the reference preset uses it. Samples per pixel are what buys image error; the
max depth only matters for mirror-in-glass paths (depth 2 already holds most of it).
"""
from __future__ import annotations

from dataclasses import dataclass

from .settings import RenderSettings


@dataclass(frozen=True)
class Preset:
    name: str
    settings: RenderSettings
    measured_ms: float          # median render time, Whitted scene 160x120, 1 thread
    measured_rmse: float        # RMSE of linear RGB vs the converged reference (float64, 1024 spp)
    description: str


PRESETS = {
    "draft": Preset(
        "draft", RenderSettings(samples=1, max_depth=2), 24.0, 3.7e-2,
        "pixel centres, 2 bounces: interactive previews"),
    "final": Preset(
        "final", RenderSettings(samples=16, max_depth=8), 200.0, 7.9e-3,
        "16 stratified samples, 8 bounces: anti-aliased stills (error ~4.5x lower than draft)"),
    "reference": Preset(
        "reference", RenderSettings(samples=256, max_depth=16, precision="float64"), 6000.0, 1.0e-3,
        "256 samples in float64, 16 bounces: ground truth for comparisons"),
}


def preset(name: str) -> RenderSettings:
    """The RenderSettings of preset ``name`` ('draft', 'final' or 'reference')."""
    try:
        return PRESETS[name].settings
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; one of {sorted(PRESETS)}") from None
