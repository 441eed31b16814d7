"""The RenderEngine ``WHITTED_RAYCASTER``: export, render with raycast_core, write the passes.

Input: the render depsgraph Blender hands to ``render()``. Output: the Combined, Depth, Normal
and IndexOB passes of the render result (the passes the view layer enables, registered in
``update_render_passes``), progress/stats/report messages, and a marker that proves this engine
ran: ``scene["whitted_last_render"]`` (JSON text), the class attribute ``last_render`` (dict) and
a ``WHITTED_RAYCASTER:`` line on stdout.

The Rendered viewport (``view_update`` / ``view_draw``) is ``viewport.py``'s incremental
session and progressive worker thread, drawn with ``gpu`` (imported only inside ``view_draw``,
which Blender never calls in background mode); ``is_preview`` renders go to ``preview.py``.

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

from . import CORE_SOURCE, viewport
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
    bl_use_preview = True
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
    def should_cancel(self) -> bool:
        """Polled by raycast_core.render between tiles: True once the user pressed Esc."""
        return bool(self.test_break())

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
        if self.is_preview:
            from .preview import render_preview
            return render_preview(self, depsgraph)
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
        try:        # before begin_result: Blender would allocate the passes of a huge frame first
            raycast_core.check_resolution(W, H)
        except raycast_core.RenderError as e:
            return self._fail(scene, str(e))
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
                                     should_cancel=self.should_cancel)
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


    # -- Rendered viewport ------------------------------------------------------------------
    def __del__(self):
        try:
            vp = self.__dict__.get("_vp")
        except Exception:            # the struct is gone
            return
        if vp is not None:
            vp.close()

    def view_update(self, context, depsgraph):
        vp = self.__dict__.get("_vp")
        if vp is None:
            backend = None
            if getattr(depsgraph.scene.whitted, "backend", "cpp") == "cpp" and cpp_backend_error():
                backend = "reference"
            vp = self._vp = ViewportState(viewport.ViewportSession(bpy.app.version, backend))
        try:
            first = vp.session.log.full and vp.view_key is None
            records = [] if first else viewport.records_from_updates(depsgraph.updates)
            log = vp.session.sync(depsgraph, records)
            vp.error = None
        except Exception as e:
            vp.error = f"{type(e).__name__}: {e}"
            vp.renderer.cancel()
            self.update_stats("", f"Whitted: {vp.error}")
            return
        VIEWPORT_INFO["last_sync"] = log.as_dict()
        if log.changed:
            vp.view_key = None           # view_draw restarts the render at once
            vp.renderer.cancel()
        self.tag_redraw()

    def view_draw(self, context, depsgraph):
        vp = self.__dict__.get("_vp")
        if vp is None or vp.error:
            return
        scene = depsgraph.scene
        cam, window, key = view_camera(context, scene, vp.session)
        if key != vp.view_key:
            vp.view_key, vp.window = key, window
            snap = vp.session.snapshot()
            session = vp.session
            vp.renderer.start(lambda: session.scene_for(snap), cam, snap.settings)
            vp.started = time.perf_counter()
        frame = vp.renderer.latest
        if frame is None:
            return
        draw_frame(self, vp, frame, context.region, scene)
        if vp.renderer.error:
            self.update_stats("", f"Whitted: {vp.renderer.error}")
        else:
            self.update_stats("", f"Whitted: {frame.label}{' (partial)' if frame.partial else ''}"
                              f" {frame.seconds:.2f} s")
        VIEWPORT_INFO.update(generation=frame.generation, label=frame.label, final=frame.final,
                             seconds=frame.seconds, history=list(vp.renderer.history[-40:]),
                             size=None if frame.image is None else frame.image.shape[:2][::-1])


def _pixel_size(context, scene) -> int:
    """scene.render.preview_pixel_size (Cycles' viewport Pixel Size); AUTO follows the UI scale."""
    ps = getattr(scene.render, "preview_pixel_size", "AUTO")
    if ps == "AUTO":
        return max(1, int(round(getattr(context.preferences.system, "pixel_size", 1.0))))
    return max(1, int(ps))


def _border(context, scene, rv3d, W, H):
    """The viewport's render border as a region window (x0, y0, x1, y1), rows from the top.

    Camera view: scene.render.border_* inside the camera frame, the frame being the camera's
    ``view_frame`` corners projected with ``perspective_matrix`` (this covers
    ``view_camera_zoom`` / ``view_camera_offset``). Other views: View3D.render_border_*.
    """
    if rv3d.view_perspective == "CAMERA":
        if not scene.render.use_border or scene.camera is None:
            return None
        cam = scene.camera
        P = np.array(rv3d.perspective_matrix, np.float64) @ np.array(cam.matrix_world, np.float64)
        pts = np.array([list(v) + [1.0] for v in cam.data.view_frame(scene=scene)]) @ P.T
        ndc = pts[:, :2] / pts[:, 3:4]
        fx0, fy0 = (ndc.min(0) + 1) * 0.5 * (W, H)
        fx1, fy1 = (ndc.max(0) + 1) * 0.5 * (W, H)
        r = scene.render
        bx = (fx0 + r.border_min_x * (fx1 - fx0), fx0 + r.border_max_x * (fx1 - fx0))
        by = (fy0 + r.border_min_y * (fy1 - fy0), fy0 + r.border_max_y * (fy1 - fy0))
    else:
        v3d = context.space_data
        if not getattr(v3d, "use_render_border", False):
            return None
        bx = (v3d.render_border_min_x * W, v3d.render_border_max_x * W)
        by = (v3d.render_border_min_y * H, v3d.render_border_max_y * H)
    x0, x1 = int(max(0, min(W, bx[0]))), int(max(0, min(W, bx[1])))
    y0, y1 = int(max(0, min(H, by[0]))), int(max(0, min(H, by[1])))
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, H - y1, x1, H - y0


def view_camera(context, scene, session):
    """(camera, window in region pixels or None, key): the key changes when the view does."""
    region, rv3d = context.region, context.region_data
    px = _pixel_size(context, scene)
    W, H = region.width, region.height
    w, h = max(1, W // px), max(1, H // px)
    V = [list(r) for r in rv3d.view_matrix]
    P = [list(r) for r in rv3d.window_matrix]
    cam = viewport.camera_from_view(V, P, rv3d.is_perspective, w, h)
    window = _border(context, scene, rv3d, W, H)
    if window is not None:
        sub = (window[0] // px, window[1] // px, max(window[0] // px + 1, window[2] // px),
               max(window[1] // px + 1, window[3] // px))
        cam = crop_camera(cam, sub) or cam
    key = (str(V), str(P), bool(rv3d.is_perspective), w, h, window, session.serial)
    return cam, window, key


def draw_frame(engine, vp, frame, region, scene):
    """Uploads the frame (once) and draws it over the region or the border window."""
    import gpu
    from gpu_extras.presets import draw_texture_2d
    if frame.image is None:
        return
    if vp.texture_serial != frame.serial:
        img = np.ascontiguousarray(frame.image[::-1], np.float32)      # GPU row 0 = bottom
        h, w = img.shape[:2]
        try:
            buf = gpu.types.Buffer("FLOAT", w * h * 4, img.ravel())
        except TypeError:
            buf = gpu.types.Buffer("FLOAT", w * h * 4, img.ravel().tolist())
        vp.texture = gpu.types.GPUTexture((w, h), format="RGBA16F", data=buf)
        vp.texture_serial = frame.serial
    W, H = region.width, region.height
    x0, y0, x1, y1 = vp.window or (0, 0, W, H)
    gpu.state.blend_set("ALPHA_PREMULT")
    engine.bind_display_space_shader(scene)
    draw_texture_2d(vp.texture, (x0, H - y1), x1 - x0, y1 - y0)
    engine.unbind_display_space_shader()
    gpu.state.blend_set("NONE")


VIEWPORT_INFO: dict = {}     # the newest viewport frame and sync log (tests and stats read it)


class ViewportState:
    """Per-engine viewport state: session, worker, the drawn texture, a redraw timer."""

    def __init__(self, session):
        self.session = session
        self.renderer = viewport.ProgressiveRender()
        self.view_key = None
        self.window = None
        self.error = None
        self.texture = None
        self.texture_serial = -1
        self.started = 0.0
        self._tagged = -1
        if not bpy.app.background:
            bpy.app.timers.register(self._tick, first_interval=0.05)

    def close(self):
        self.renderer.close()

    def _tick(self):
        """Main-thread poll (no reference to the engine, so its __del__ still runs)."""
        r = self.renderer
        if r.closed:
            return None
        f = r.latest
        if f is not None and f.serial != self._tagged:
            self._tagged = f.serial
            try:
                for win in bpy.context.window_manager.windows:
                    for area in win.screen.areas:
                        if area.type == "VIEW_3D":
                            area.tag_redraw()
            except Exception:
                pass
        return 0.03 if r.busy else 0.2


def register():
    bpy.utils.register_class(WhittedRenderEngine)


def unregister():
    bpy.utils.unregister_class(WhittedRenderEngine)
