"""Progressive rendering for the Rendered viewport: a worker thread, coarse to fine passes.

Inputs: a function returning the raycast_core Scene (called on the worker thread), a raycast_core
camera and RenderSettings. Output: ``ProgressiveRender.latest``, the newest ``Frame``.

* ``plan_passes(samples)``: 1/8, 1/2, full resolution, then 4, 16, ... up to the scene's samples.
* ``ProgressiveRender``: each pass (and partial tiles every ``publish_interval`` s) becomes
  ``latest``; ``start()`` cancels the in-flight render (``should_cancel`` polled between tiles).

bpy-free: nothing here imports ``bpy`` or ``gpu`` (the engine draws the frames).
"""
from __future__ import annotations

import dataclasses
import threading
import time
from dataclasses import dataclass

import numpy as np


def plan_passes(samples: int) -> list:
    """[(label, downscale, samples)]: 1/8, 1/2, full, then supersampling 4, 16, ... samples."""
    out = [("1/8", 8, 1), ("1/2", 2, 1), ("full", 1, 1)]
    s = 4
    while s < samples:
        out.append((f"{s} spp", 1, s))
        s *= 4
    if samples > 1:
        out.append((f"{samples} spp", 1, samples))
    return out


@dataclass(frozen=True)
class Frame:
    serial: int              # increases with every published frame
    generation: int          # one per start(): a new view or scene
    label: str               # the pass ("1/8", "1/2", "full", "16 spp")
    image: np.ndarray        # (h, w, 4) float32 linear RGBA, row 0 at the top
    final: bool              # the last pass, complete
    partial: bool            # some tiles of this pass still show the previous pass
    seconds: float           # since start()


class ProgressiveRender:
    """One worker thread at a time; ``latest`` is the newest Frame (or None)."""

    def __init__(self, on_frame=None, publish_interval=0.1):
        self.on_frame = on_frame
        self.publish_interval = publish_interval
        self.latest = None
        self.error = None
        self.history: list = []          # (generation, label, seconds) of completed passes
        # Two-level tracer of the last pass: the next pass/render shares its bottom-level BVHs of
        # unchanged objects (raycast_core.render(reuse=...)); reuse_log: per pass (generation,
        # label, build seconds, tracer.stats()) when the C++ backend reports them.
        self.last_tracer = None
        self.reuse_log: list = []
        self._gen = 0
        self._serial = 0
        self._lock = threading.Lock()
        self._thread = None
        self.closed = False

    @property
    def busy(self) -> bool:
        t = self._thread
        return t is not None and t.is_alive()

    def start(self, scene_fn, camera, settings) -> int:
        """Cancels the in-flight render and starts a new one; returns its generation."""
        with self._lock:
            self._gen += 1
            gen = self._gen
        prev = self._thread
        t = threading.Thread(target=self._run, args=(gen, prev, scene_fn, camera, settings),
                             name=f"whitted-viewport-{gen}", daemon=True)
        self._thread = t
        t.start()
        return gen

    def cancel(self):
        with self._lock:
            self._gen += 1

    def close(self):
        self.closed = True
        self.cancel()

    def wait(self, timeout=None) -> bool:
        t = self._thread
        if t is not None:
            t.join(timeout)
        return not self.busy

    def _stale(self, gen) -> bool:
        return self._gen != gen

    def _publish(self, gen, label, image, final, partial, t0):
        with self._lock:
            if self._gen != gen:
                return
            self._serial += 1
            self.latest = Frame(self._serial, gen, label, image, final, partial,
                                time.perf_counter() - t0)
        if self.on_frame is not None:
            try:
                self.on_frame(self.latest)
            except Exception:
                pass

    def _run(self, gen, prev, scene_fn, camera, settings):
        import raycast_core
        t0 = time.perf_counter()
        if prev is not None:
            prev.join()                   # the previous pass stops at its next tile
        if self._stale(gen):
            return
        try:
            scene = scene_fn()
            previous = None
            passes = plan_passes(settings.samples)
            for k, (label, down, spp) in enumerate(passes):
                if self._stale(gen):
                    return
                w = max(1, camera.width // down)
                h = max(1, camera.height // down)
                cam = dataclasses.replace(camera, width=w, height=h)
                shown = _upscale(previous, h, w)
                last = [time.perf_counter()]

                def on_tile(frac, rect, partial, shown=shown, last=last, label=label):
                    x0, y0, x1, y1 = rect
                    if shown is None:
                        return
                    shown[y0:y1, x0:x1] = partial.combined[y0:y1, x0:x1]
                    now = time.perf_counter()
                    if now - last[0] > self.publish_interval and frac < 1:
                        self._publish(gen, label, shown.copy(), False, True, t0)
                        last[0] = now

                rr = raycast_core.render(scene, cam, settings.with_(samples=spp), on_tile=on_tile,
                                         should_cancel=lambda: self._stale(gen),
                                         reuse=self.last_tracer or True)
                if rr.tracer is not None:
                    self.last_tracer = rr.tracer
                    st = getattr(rr.tracer, "stats", None)
                    if st is not None:
                        self.reuse_log.append((gen, label, rr.stats.times.get("build", 0.0), st()))
                if rr.cancelled or self._stale(gen):
                    return
                previous = rr.combined
                final = k == len(passes) - 1
                self._publish(gen, label, rr.combined, final, False, t0)
                self.history.append((gen, label, time.perf_counter() - t0))
        except Exception as e:           # shown in the viewport's stats line
            self.error = f"{type(e).__name__}: {e}"
            self._publish(gen, "error", None, True, False, t0)


def _upscale(img, h, w):
    """Nearest-neighbour resize of (H, W, 4) to (h, w, 4); None -> None."""
    if img is None:
        return None
    H, W = img.shape[:2]
    rows = np.minimum(np.arange(h) * H // h, H - 1)
    cols = np.minimum(np.arange(w) * W // w, W - 1)
    return np.ascontiguousarray(img[rows][:, cols])
