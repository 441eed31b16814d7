"""Material, light and world previews (``bl_use_preview``): the preview scene Blender builds
(its own camera, preview object, lights and world) through the same exporter, small and fast.

Input: the engine (``is_preview`` True) and the preview depsgraph. Output: the Combined pass of
the preview result. Differences from a final render: no render border, no data passes, no report
or ``scene["whitted_last_render"]`` marker (previews run in their own scene, often many per
second); 4 samples (1 on the NumPy reference, which is slow), depth <= 6, area lights 2 x 2
shadow samples (``export_scene(max_area_samples=2)``; their total power does not depend on the
sample count). The class attribute ``last_preview`` (dict) and a ``WHITTED_RAYCASTER_PREVIEW:`` stdout line record each
preview for tests.
"""
from __future__ import annotations

import json
import time

PREVIEW_SAMPLES = 4
PREVIEW_DEPTH = 6
PREVIEW_AREA_SAMPLES = 2     # per axis: the preview scene's area lights, 4 shadow rays not 16


def preview_settings(settings):
    samples = PREVIEW_SAMPLES if settings.backend == "cpp" else 1
    return settings.with_(samples=samples, max_depth=min(settings.max_depth, PREVIEW_DEPTH),
                          pixel_filter="box")


def render_preview(engine, depsgraph):
    import raycast_core
    from .engine import _write, cpp_backend_error
    from .export import export_scene
    scene = depsgraph.scene
    t0 = time.perf_counter()
    backend = None if cpp_backend_error() is None else "reference"
    info = {"scene": scene.name, "time": time.time()}
    result = None
    try:
        ex = export_scene(depsgraph, scene, camera_override=engine.camera_override,
                          backend_override=backend, max_area_samples=PREVIEW_AREA_SAMPLES)
        settings = preview_settings(ex.settings)
        cam = ex.camera
        result = engine.begin_result(0, 0, cam.width, cam.height)
        rr = raycast_core.render(ex.scene, cam, settings, should_cancel=engine.test_break)
        combined = result.layers[0].passes.get("Combined") if result.layers else None
        if combined is not None:
            _write(combined, rr.combined)
        engine.end_result(result, cancel=bool(rr.cancelled))
        result = None
        info.update(width=cam.width, height=cam.height, backend=settings.backend,
                    samples=rr.plan.samples, cancelled=bool(rr.cancelled),
                    objects=ex.stats["objects"], triangles=ex.stats["triangles"],
                    lights=ex.stats["lights"], materials=list(ex.scene.materials.names))
    except Exception as e:          # a broken preview must never take Blender down
        info["error"] = f"{type(e).__name__}: {e}"
        if result is not None:
            engine.end_result(result, cancel=True)
    info["seconds"] = time.perf_counter() - t0
    type(engine).last_preview = info
    print("WHITTED_RAYCASTER_PREVIEW:", json.dumps({k: v for k, v in info.items()
                                                   if k != "materials"}), flush=True)
