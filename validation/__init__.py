"""Cross-checks of raycast_core against Mitsuba 3 (mitsuba_scene, whitted_mitsuba) and Cycles
(cycles_reference), with metrics (compare) and an HTML/JSON report (report). CLI: ``python -m validation``.
Only cycles_reference (and run_blend, through it) imports bpy."""


def run_blend(blend, out_dir, res_scale=1.0, aa=2, backend="cpp", progress=None):
    """One .blend through the whole harness -> ``pipeline.SceneRun`` (see pipeline.run_blend)."""
    from .pipeline import run_blend as _run_blend
    return _run_blend(blend, out_dir, res_scale=res_scale, aa=aa, backend=backend,
                      progress=progress)
