"""The RenderEngine ``WHITTED_RAYCASTER``: export, render with raycast_core, write the passes.

Input: the render depsgraph Blender hands to ``render()``. Output: the Combined, Depth, Normal
and IndexOB passes of the render result (the passes the view layer enables, registered in
``update_render_passes``), progress/stats/report messages, and a marker that proves this engine
ran: ``scene["whitted_last_render"]`` (JSON text), the class attribute ``last_render`` (dict) and
a ``WHITTED_RAYCASTER:`` line on stdout.

All Blender reading is in ``export/``; this class only delegates and writes pixels. raycast_core
images are (H, W, C) with row 0 at the TOP, Blender's ``rect`` is (w*h, C) with row 0 at the
BOTTOM: the single flip is ``_write``. A render border renders only its window (a cropped camera
with identical rays, ``export.crop_camera``) into a result of the window's size.
"""
from __future__ import annotations

import importlib
import json
import time

import bpy
import numpy as np

from . import CORE_SOURCE
from .export import ExportError, border_pixels, crop_camera, export_scene

# (Blender pass name, channels, channel ids, type, view-layer flag, RenderResult field)
PASSES = (("Combined", 4, "RGBA", "COLOR", None, "combined"),
          ("Depth", 1, "Z", "VALUE", "use_pass_z", "depth"),
          ("Normal", 3, "XYZ", "VECTOR", "use_pass_normal", "normal"),
          ("IndexOB", 1, "X", "VALUE", "use_pass_object_index", "object_index"))


def cpp_backend_error():
    """None if the compiled core imports here, else the reason (e.g. under another Python)."""
    try:
        importlib.import_module("raycast_core._core")
        importlib.import_module("raycast_core.backend_cpp")
        return None
    except Exception as e:  # ImportError, or an ABI mismatch surfacing as another error
        return f"{type(e).__name__}: {e}"


def _write(rpass, img):
    """img (h, w) or (h, w, C), row 0 at the top -> rect (w*h, C), row 0 at the bottom."""
    a = np.ascontiguousarray(np.asarray(img, np.float32)[::-1])
    try:
        rpass.rect.foreach_set(a.ravel())          # 4.x/5.x: flat buffer, fastest
    except TypeError:                              # 3.x: wants one item per pixel
        rpass.rect = a.reshape(-1, rpass.channels)


class WhittedRenderEngine(bpy.types.RenderEngine):
    bl_idname = "WHITTED_RAYCASTER"
    bl_label = "Whitted Raycaster"
    bl_use_preview = False
    bl_use_shading_nodes_custom = False      # keep Cycles/EEVEE nodes: users' trees stay readable
    bl_use_postprocess = True

    last_render: dict = {}       # marker for tests: the last render's summary
    last_export = None           # the ExportResult of the last render (tests compare with it)
    last_result = None           # the raycast_core RenderResult of the last render

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)    # required in Blender >= 4.4

    # -- passes -----------------------------------------------------------------------------
    def update_render_passes(self, scene=None, renderlayer=None):
        for name, ch, chan, kind, flag, _ in PASSES:
            if flag is None or getattr(renderlayer, flag, False):
                self.register_pass(scene, renderlayer, name, ch, chan, kind)

    # -- render -----------------------------------------------------------------------------
    def _fail(self, scene, msg):
        text = f"Whitted Raycaster: {msg}"
        print("WHITTED_RAYCASTER: ERROR", msg, flush=True)
        self.report({"ERROR"}, text)
        self._mark(scene, {"frame": scene.frame_current, "error": msg})

    def _mark(self, scene, info):
        type(self).last_render = info
        try:
            scene.original["whitted_last_render"] = json.dumps(info)
        except Exception:   # read-only during some render contexts; the other markers remain
            pass

    def render(self, depsgraph):
        import raycast_core
        scene = depsgraph.scene
        t0 = time.perf_counter()
        backend = None
        notes = []
        if getattr(scene.whitted, "backend", "cpp") == "cpp":
            why = cpp_backend_error()
            if why is not None:
                backend = "reference"
                notes.append(f"C++ backend unavailable ({why}); using the NumPy reference backend")
        try:
            ex = export_scene(depsgraph, scene, camera_override=self.camera_override,
                              backend_override=backend)
            W, H = ex.camera.width, ex.camera.height
            window = border_pixels(scene.render, W, H)
        except (ExportError, raycast_core.CameraError) as e:
            return self._fail(scene, str(e))
        except Exception as e:   # never crash Blender: report the unexpected too
            return self._fail(scene, f"export failed: {type(e).__name__}: {e}")
        cam, slice_window = ex.camera, None
        if window is not None:
            cam = crop_camera(ex.camera, window)
            if cam is None:                       # no exact crop (fisheye): full frame, sliced
                cam, slice_window = ex.camera, window
        x0, y0, x1, y1 = window or (0, 0, W, H)
        w, h = x1 - x0, y1 - y0
        type(self).last_export = ex
        self.update_stats("", f"Whitted: exported {ex.stats['triangles']:,} triangles, "
                          f"{ex.stats['spheres']} spheres, {ex.stats['lights']} lights")
        # begin_result is relative to the border's disprect when a border is set
        result = self.begin_result(0, 0, w, h)
        layer = result.layers[0]
        passes = {p[0]: layer.passes.get(p[0]) for p in PASSES}
        last_update = [time.perf_counter()]

        def crop(img):
            if slice_window is None:
                return img
            return img[y0:y1, x0:x1]

        def on_tile(frac, rect, partial):
            self.update_progress(frac)
            now = time.perf_counter()
            if now - last_update[0] > 0.25 and passes["Combined"] is not None:
                _write(passes["Combined"], crop(partial.combined))
                self.update_result(result)
                last_update[0] = now
            c = partial.stats.counts
            self.update_stats("", f"Whitted: {frac * 100:.0f}% | rays: camera {c['camera']:,} "
                              f"shadow {c['shadow']:,} reflection {c['reflection']:,} "
                              f"refraction {c['refraction']:,}")

        try:
            rr = raycast_core.render(ex.scene, cam, ex.settings, on_tile=on_tile,
                                     should_cancel=self.test_break)
        except Exception as e:
            self.end_result(result, cancel=True)
            return self._fail(scene, f"render failed: {type(e).__name__}: {e}")
        for name, _, _, _, _, field in PASSES:
            if passes[name] is not None:
                _write(passes[name], crop(getattr(rr, field)))
        self.end_result(result)
        type(self).last_result = rr
        st = rr.stats
        elapsed = time.perf_counter() - t0
        self.update_stats("", f"Whitted: {st.total_rays:,} rays, {st.mrays_per_s:.2f} Mrays/s")
        warnings = notes + ex.warnings
        text = "\n".join([f"Whitted Raycaster: frame {scene.frame_current}, {w}x{h}"
                          f"{' (border)' if window else ''}, backend {ex.settings.backend} "
                          f"(raycast_core: {CORE_SOURCE}), {elapsed:.2f} s",
                          rr.plan.describe(), st.as_text()]
                         + [f"warning: {x}" for x in warnings])
        self.report({"WARNING"} if warnings else {"INFO"}, text)
        info = {"frame": scene.frame_current, "width": w, "height": h, "border": window,
                "backend": ex.settings.backend, "seconds": elapsed, "rays": dict(st.counts),
                "mrays_per_s": st.mrays_per_s, "cancelled": bool(rr.cancelled),
                "warnings": warnings, "export": ex.stats, "report": text,
                "time": time.time()}
        self._mark(scene, info)
        print("WHITTED_RAYCASTER:", json.dumps({k: info[k] for k in
              ("frame", "width", "height", "backend", "rays", "cancelled")}), flush=True)


def register():
    bpy.utils.register_class(WhittedRenderEngine)


def unregister():
    bpy.utils.unregister_class(WhittedRenderEngine)
