"""render(scene, camera, settings): tiles, samples, passes, statistics.

In:  ``Scene``, a camera (``camera.py``), ``RenderSettings``; optional ``on_tile(fraction, rect,
     result)`` called after every tile and ``should_cancel() -> bool`` polled between tiles.
Out: ``RenderResult`` (docs/core-api.md, "Rendering"): images (H, W, C) with row 0 at the top —
     ``combined`` (H,W,4) f32, ``depth`` (H,W) f32, ``normal`` (H,W,3) f32, ``object_index`` (H,W)
     f32, ``object_id`` (H,W) i32, ``material_index`` (H,W) i32 — plus ``stats``, ``plan`` and
     ``cancelled``.

One sample per pixel traces exactly the pixel centre. With n > 1 samples, every pixel gets n
stratified samples (``sampling.py``) and the radiance is reconstructed with the box or
Blackman–Harris filter; a tile then also traces the samples of the pixels around it that fall in
its filter support, so tiles are independent and the picture does not depend on the tile size.
The data passes (depth, normal, indices) always come from the pixel-centre ray.

Backend "cpp" with a perspective or orthographic camera renders each tile in one C++ call
(``CppTracer.render_tile``, cpp/tile.h): the same samples, rays, shading and splat as the NumPy
code here, which stays the reference (the reference backend, panoramic cameras, and
``render(..., _cpp_film=False)``, kept so tests and benchmarks can compare the two). Stage times
keep their meaning: ``camera_rays`` (sample positions and camera rays), ``trace_shade``,
``reconstruct`` (the filter splat); on the C++ path each is timed inside the C++ call.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from .backends import tracer_class
from .plan import EffectPlan, plan_effects
from .rendering_space import rendering_offset, translate_camera, translate_scene
from .sampling import filter_radius, filter_weight_1d, pixel_samples
from .scene import VIS_CAMERA, Scene
from .settings import RenderSettings

BACKGROUND_DEPTH = 1e10          # Blender/Cycles Z-pass value on the background
BYTES_PER_PIXEL = 4 * (4 + 1 + 3 + 1) + 4 * 2   # output passes: f32 RGBA, Z, XYZ, index; i32 ids
MAX_PIXELS = 1 << 28             # 16384 x 16384: beyond this the result buffers alone exceed ~11 GB


class RenderError(ValueError):
    """Raised for a render that cannot be done as asked (e.g. a resolution that exhausts memory)."""


@dataclass
class RenderStats:
    counts: dict = field(default_factory=lambda: {"camera": 0, "shadow": 0, "reflection": 0,
                                                  "refraction": 0})
    times: dict = field(default_factory=dict)     # seconds per stage
    backend: str = ""
    samples: int = 1
    # World point that was the rendering-space origin (rendering_space.py; zeros: world space).
    render_offset: tuple = (0.0, 0.0, 0.0)

    @property
    def total_rays(self) -> int:
        return int(sum(self.counts.values()))

    @property
    def mrays_per_s(self) -> float:
        t = self.times.get("trace_shade", 0.0)
        return self.total_rays / t / 1e6 if t > 0 else 0.0

    def as_text(self) -> str:
        c = self.counts
        parts = [f"rays: camera {c['camera']:,}, shadow {c['shadow']:,}, reflection "
                 f"{c['reflection']:,}, refraction {c['refraction']:,} (total {self.total_rays:,})",
                 f"{self.mrays_per_s:.2f} Mrays/s on the {self.backend} backend, {self.samples} spp",
                 "time: " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in self.times.items())]
        return "\n".join(parts)


@dataclass
class RenderResult:
    combined: np.ndarray
    depth: np.ndarray
    normal: np.ndarray
    object_index: np.ndarray
    object_id: np.ndarray
    material_index: np.ndarray
    stats: RenderStats
    plan: EffectPlan
    cancelled: bool = False
    tracer: object = None    # the tracer used, only when render() was given ``reuse``


def check_resolution(width: int, height: int) -> None:
    """Raises RenderError when a width x height render would not fit (call before allocating)."""
    pixels = int(width) * int(height)
    if pixels > MAX_PIXELS:
        raise RenderError(f"resolution {width}x{height} ({pixels:,} pixels) is above the supported "
                          f"maximum of {MAX_PIXELS:,} pixels")
    need = pixels * BYTES_PER_PIXEL
    try:
        avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return
    if need > 0.8 * avail:
        raise RenderError(f"resolution {width}x{height} needs {need / 2**30:.1f} GiB for its passes "
                          f"but only {avail / 2**30:.1f} GiB of memory is free")


def _tiles(width: int, height: int, size: int):
    for y0 in range(0, height, size):
        for x0 in range(0, width, size):
            yield x0, y0, min(x0 + size, width), min(y0 + size, height)


def _add_counts(stats: RenderStats, counts: dict) -> None:
    for k, v in counts.items():
        stats.counts[k] = stats.counts.get(k, 0) + int(v)


def _face_forward(normal: np.ndarray, directions: np.ndarray, geom: np.ndarray) -> np.ndarray:
    """Shading normal turned to the side of the incoming ray (as shade() returns it)."""
    front = np.einsum("ij,ij->i", directions, geom) < 0
    sigma = np.where(front, 1.0, -1.0)
    same = np.einsum("ij,ij->i", normal, geom) >= 0
    return normal * (sigma * np.where(same, 1.0, -1.0))[:, None]


def render(scene: Scene, camera, settings: RenderSettings | None = None, on_tile=None,
           should_cancel=None, reuse=None, *, _cpp_film: bool = True) -> RenderResult:
    """``reuse`` (C++ backend; ignored by the reference backend): ``True`` builds a two-level
    tracer, a previous ``result.tracer`` builds one that shares the bottom-level BVHs of objects
    whose geometry is unchanged (docs/core-api.md). Either way ``result.tracer`` is the tracer
    used, to pass to the next render; without ``reuse`` it stays None (single-level BVH).
    ``_cpp_film=False`` (private, for tests and benchmarks): the C++ backend takes the NumPy
    sample, camera-ray and splat path instead of ``CppTracer.render_tile``."""
    settings = settings or RenderSettings()
    W, H = int(camera.width), int(camera.height)
    check_resolution(W, H)
    stats = RenderStats(backend=settings.backend)
    tracer_cls = tracer_class(settings.backend)      # import (and any editable rebuild) is not timed
    t_start = time.perf_counter()
    # Far from the origin, trace in a frame next to the camera (rendering_space.py): the same
    # picture without float32 quantising the geometry at the scale of the objects.
    offset = rendering_offset(scene, camera, settings.render_space)
    scene, camera = translate_scene(scene, offset), translate_camera(camera, offset)
    stats.render_offset = tuple(float(x) for x in offset)
    plan = plan_effects(scene, settings)
    stats.samples = plan.samples
    t0 = time.perf_counter()
    if reuse is None:
        tracer = tracer_cls(scene, settings)
    elif settings.backend == "cpp":
        from .backend_cpp import CppTracer
        prev = reuse if isinstance(reuse, CppTracer) else None
        tracer = tracer_cls(scene, settings, two_level=True, reuse=prev)
    else:
        tracer = tracer_cls(scene, settings)
    stats.times["build"] = time.perf_counter() - t0
    stats.times.update(camera_rays=0.0, trace_shade=0.0, reconstruct=0.0)

    combined = np.zeros((H, W, 4), np.float32)
    depth = np.zeros((H, W), np.float32)
    normal = np.zeros((H, W, 3), np.float32)
    object_index = np.zeros((H, W), np.float32)
    object_id = np.full((H, W), -1, np.int32)
    material_index = np.full((H, W), -1, np.int32)
    result = RenderResult(combined, depth, normal, object_index, object_id, material_index,
                          stats, plan, tracer=tracer if reuse is not None else None)
    radius = filter_radius(settings.pixel_filter, settings.filter_width)
    margin = max(0, int(math.ceil(radius - 0.5)))
    tiles = list(_tiles(W, H, settings.tile_size))
    frame = None
    if settings.backend == "cpp" and _cpp_film:
        from .backend_cpp import camera_frame, tile_path_filter
        # None for panoramic cameras and for Blackman-Harris filters wider than the C++ path
        # takes: the NumPy path.
        frame = camera_frame(camera) if tile_path_filter(settings) else None
    # The object pass index per object, or None when every object's is 0 (the pass stays zero).
    pass_index = scene.object_pass_index if np.any(scene.object_pass_index) else None
    passes = (combined, depth, normal, object_index, object_id, material_index)
    for k, (x0, y0, x1, y1) in enumerate(tiles):
        if should_cancel is not None and should_cancel():
            result.cancelled = True
            break
        if frame is not None:
            # One C++ call: rays, shading, splat (cpp/tile.h), and the tile written into the
            # passes as _write_tile writes the NumPy path's (cpp/frame_passes.h).
            counts, seconds = tracer.render_tile_into(frame, (x0, y0, x1, y1), plan, settings, passes,
                                                      pass_index, BACKGROUND_DEPTH)
            for stage, sec in seconds.items():
                stats.times[stage] += sec
            _add_counts(stats, counts)
        else:
            hit, pos, nrm, obj, mat, tile_rgba = _numpy_tile(scene, camera, tracer, plan, settings, stats,
                                                             (x0, y0, x1, y1), margin, W, H)
            _write_tile(passes, pass_index, (x0, y0, x1, y1), hit, camera.depth(pos), nrm, obj, mat, tile_rgba)
        if on_tile is not None:
            on_tile((k + 1) / len(tiles), (x0, y0, x1, y1), result)
    stats.times["total"] = time.perf_counter() - t_start
    return result


def _write_tile(passes, pass_index, rect, hit, tile_depth, nrm, obj, mat, tile_rgba):
    """One tile's pixel-centre results (flat, h*w) and RGBA (h, w, 4) into the frame's passes
    (combined, depth, normal, object_index, object_id, material_index): the background depth,
    -1 ids and a 0 object index on a miss (cpp/frame_passes.h writes the same for the C++ path)."""
    combined, depth, normal, object_index, object_id, material_index = passes
    x0, y0, x1, y1 = rect
    h, w = y1 - y0, x1 - x0
    sl = (slice(y0, y1), slice(x0, x1))
    depth[sl] = np.where(hit, tile_depth, BACKGROUND_DEPTH).reshape(h, w)
    normal[sl] = np.asarray(nrm, np.float32).reshape(h, w, 3)
    object_id[sl] = np.where(hit, obj, -1).reshape(h, w)
    material_index[sl] = np.where(hit, mat, -1).reshape(h, w)
    if pass_index is not None:
        object_index[sl] = np.where(hit, pass_index[np.clip(obj, 0, None)], 0).reshape(h, w)
    combined[sl] = tile_rgba


def _numpy_tile(scene, camera, tracer, plan, settings, stats, rect, margin, W, H):
    """One tile on the NumPy path: (hit, position, normal, object, material) of the pixel-centre
    rays, flat, and the tile's (h, w, 4) float32 RGBA."""
    x0, y0, x1, y1 = rect
    h, w = y1 - y0, x1 - x0
    transparent = settings.transparent_film
    # --- pixel-centre rays: data passes (and the radiance when n == 1) -----------------
    t0 = time.perf_counter()
    jj, ii = np.mgrid[y0:y1, x0:x1]
    rays = camera.generate_rays(ii.ravel() + 0.5, jj.ravel() + 0.5)
    stats.times["camera_rays"] += time.perf_counter() - t0
    t0 = time.perf_counter()
    if plan.samples == 1:
        sr = tracer.shade(rays.origins, rays.directions, rays.tmin, rays.tmax, plan)
        _add_counts(stats, sr.counts)
        hit, pos, nrm, obj, mat = sr.hit, sr.position, sr.normal, sr.object_id, sr.material
        rgb = np.asarray(sr.radiance, np.float32).copy()
        if transparent:
            rgb[~hit] = 0.0
        alpha = hit.astype(np.float32) if transparent else np.ones(len(hit), np.float32)
        stats.times["trace_shade"] += time.perf_counter() - t0
        return hit, pos, nrm, obj, mat, np.concatenate([rgb, alpha[:, None]], 1).reshape(h, w, 4)
    # Camera visibility, as the shaded camera rays (and the 1-spp passes above) use: an object
    # hidden from the camera must not appear in the depth / normal / id passes either.
    hits = tracer.intersect(rays.origins, rays.directions, rays.tmin, rays.tmax, VIS_CAMERA)
    stats.counts["camera"] += len(rays.origins)
    hit, pos, obj, mat = hits.hit, hits.position, hits.object_id, hits.material
    nrm = _face_forward(hits.shading_normal, rays.directions, hits.geom_normal)
    nrm = np.where(hit[:, None], nrm, 0.0)
    stats.times["trace_shade"] += time.perf_counter() - t0
    rgba = _supersample_tile(scene, camera, tracer, plan, settings, stats, rect, margin, W, H)
    return hit, pos, nrm, obj, mat, rgba


def _supersample_tile(scene, camera, tracer, plan, settings, stats, rect, margin, W, H):
    """Filtered RGBA of one tile from n stratified samples per pixel (splatted to neighbours)."""
    x0, y0, x1, y1 = rect
    ex0, ey0 = max(0, x0 - margin), max(0, y0 - margin)
    ex1, ey1 = min(W, x1 + margin), min(H, y1 + margin)
    t0 = time.perf_counter()
    px, py, rows, cols = pixel_samples(ex0, ey0, ex1, ey1, plan.samples, settings.seed)
    rays = camera.generate_rays(px, py)
    stats.times["camera_rays"] += time.perf_counter() - t0
    t0 = time.perf_counter()
    sr = tracer.shade(rays.origins, rays.directions, rays.tmin, rays.tmax, plan)
    stats.times["trace_shade"] += time.perf_counter() - t0
    _add_counts(stats, sr.counts)
    t0 = time.perf_counter()
    rgb = np.asarray(sr.radiance, np.float64)
    if settings.transparent_film:
        rgb = np.where(sr.hit[:, None], rgb, 0.0)
        alpha = sr.hit.astype(np.float64)
    else:
        alpha = np.ones(len(rgb))
    values = np.concatenate([rgb, alpha[:, None]], 1)
    out = _splat(px, py, rows, cols, values, rect, margin, settings.pixel_filter, settings.filter_width)
    stats.times["reconstruct"] += time.perf_counter() - t0
    return out


def _splat(px, py, rows, cols, values, rect, margin, kind, width):
    """(h, w, 4) float32: the samples (positions px, py of pixels rows, cols; values (N, 4)
    float64) filtered into the tile rect = (x0, y0, x1, y1) (the NumPy twin of cpp/film.h)."""
    x0, y0, x1, y1 = rect
    h, w = y1 - y0, x1 - x0
    acc = np.zeros((h * w, 4))
    wsum = np.zeros(h * w)
    # The filter is separable: one weight per sample and column (row) offset, zero for targets
    # outside the tile; a sample's weight for pixel (i+di, j+dj) is wx[di] * wy[dj].
    offsets = range(-margin, margin + 1)
    wx = {di: filter_weight_1d(kind, width, px - (cols + di + 0.5))
          * ((cols + di >= x0) & (cols + di < x1)) for di in offsets}
    wy = {dj: filter_weight_1d(kind, width, py - (rows + dj + 0.5))
          * ((rows + dj >= y0) & (rows + dj < y1)) for dj in offsets}
    for dj in offsets:
        for di in offsets:
            wgt = wy[dj] * wx[di]
            sel = np.nonzero(wgt)[0]          # zero weights add nothing: skip them
            if not len(sel):
                continue
            wgt = wgt[sel]
            target = (rows[sel] + dj - y0) * w + (cols[sel] + di - x0)
            wsum += np.bincount(target, weights=wgt, minlength=h * w)
            for c in range(4):
                acc[:, c] += np.bincount(target, weights=wgt * values[sel, c], minlength=h * w)
    out = acc / np.maximum(wsum, 1e-300)[:, None]
    return out.reshape(h, w, 4).astype(np.float32)
