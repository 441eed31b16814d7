"""The C++ backend: ``CppTracer(scene, settings)`` wraps ``raycast_core._core`` (docs/core-api.md).

This module only converts: it flattens the ``Scene`` into the dict of arrays the extension takes,
casts ray arrays to the tracer precision (C-contiguous), and packs results into ``Hits`` /
``ShadeResult``. All validation of array contents happens again in ``bindings.cpp``; shape errors
are caught here first so the message names the Python argument.
"""
from __future__ import annotations

import numpy as np

from typing import NamedTuple

from . import _core
from .camera import OrthographicCamera, PerspectiveCamera
from .hits import Hits, ShadeResult
from .scene import VIS_ALL, VIS_SHADOW, Scene
from .settings import RenderSettings, TRIANGLE_TESTS, SPHERE_TESTS, OFFSETS

_TRIANGLE = {name: i for i, name in enumerate(TRIANGLE_TESTS)}   # watertight 0, moller_trumbore 1
_SPHERE = {name: i for i, name in enumerate(SPHERE_TESTS)}       # robust 0, algebraic 1, geometric 2
_OFFSET = {name: i for i, name in enumerate(OFFSETS)}            # error_bounds 0, ulp 1, fixed 2, mitsuba 3
assert _TRIANGLE == {"watertight": 0, "moller_trumbore": 1}
assert _SPHERE == {"robust": 0, "algebraic": 1, "geometric": 2}
assert _OFFSET == {"error_bounds": 0, "ulp": 1, "fixed": 2, "mitsuba": 3}


def scene_arrays(scene: Scene) -> dict:
    """The flat dict of C-contiguous arrays ``_core.Tracer32/64`` expects."""
    def c(a, dtype):
        return np.ascontiguousarray(a, dtype=dtype)
    m, l = scene.materials, scene.lights
    return {
        "positions": c(scene.positions, np.float64),
        "triangles": c(scene.triangles, np.int32),
        "corner_normals": c(scene.corner_normals, np.float32),
        "tri_material": c(scene.tri_material, np.int32),
        "tri_object": c(scene.tri_object, np.int32),
        "sphere_center": c(scene.sphere_center, np.float64),
        "sphere_radius": c(scene.sphere_radius, np.float64),
        "sphere_material": c(scene.sphere_material, np.int32),
        "sphere_object": c(scene.sphere_object, np.int32),
        "plane_point": c(scene.plane_point, np.float64),
        "plane_normal": c(scene.plane_normal, np.float64),
        "plane_material": c(scene.plane_material, np.int32),
        "plane_object": c(scene.plane_object, np.int32),
        "object_visibility": c(scene.object_visibility, np.uint8),
        "mat_kind": c(m.kind, np.int32),
        "mat_color": c(m.color, np.float64).reshape(-1, 3),
        "mat_ior": c(m.ior, np.float64),
        "mat_emission": c(m.emission, np.float64).reshape(-1, 3),
        "mat_phong": c(m.phong, np.float64).reshape(-1, 3),
        "mat_phong_exponent": c(m.phong_exponent, np.float64),
        "light_kind": c(l.kind, np.int32),
        "light_position": c(l.position, np.float64).reshape(-1, 3),
        "light_direction": c(l.direction, np.float64).reshape(-1, 3),
        "light_radiance": c(l.radiance, np.float64).reshape(-1, 3),
        "light_cos_half": c(l.spot_cos_half, np.float64),
        "light_blend": c(l.spot_blend, np.float64),
        "light_u": c(l.u, np.float64).reshape(-1, 3),
        "light_v": c(l.v, np.float64).reshape(-1, 3),
        "light_samples": c(l.samples, np.int32),
        "world_color": c(scene.world_color, np.float64),
    }


def _max_depth(plan) -> int:
    """plan.max_depth as an int; a bool, float or other type is refused (not truncated)."""
    md = plan.max_depth
    if isinstance(md, bool) or not isinstance(md, (int, np.integer)):
        raise ValueError(f"plan.max_depth must be an integer, got {md!r}")
    return int(md)


def _shadow_lights(plan, n_lights: int) -> np.ndarray:
    """plan.shadow_lights as a contiguous (L,) bool array, one flag per light."""
    sl = np.ascontiguousarray(np.asarray(plan.shadow_lights, dtype=bool).reshape(-1))
    if sl.shape != (n_lights,):
        raise ValueError(f"plan.shadow_lights must have shape ({n_lights},) (one per light), got {sl.shape}")
    return sl


def tile_path_filter(settings: RenderSettings) -> bool:
    """Whether ``settings``' pixel filter fits the C++ tile path: the box (whatever its width, which
    it does not use) or Blackman-Harris up to ``_core.MAX_FILTER_WIDTH`` pixels."""
    return settings.pixel_filter == "box" or float(settings.filter_width) <= _core.MAX_FILTER_WIDTH


def camera_frame(camera) -> dict | None:
    """The frame vectors of a perspective or orthographic camera for ``_core`` (camera_rays.h);
    None for any other camera (panoramic ones keep camera.generate_rays)."""
    common = {"width": int(camera.width), "height": int(camera.height),
              "clip_start": float(camera.clip_start), "clip_end": float(camera.clip_end),
              # the depth pass (camera.depth): distance along depth_axis from depth_origin
              "depth_origin": np.ascontiguousarray(camera.position, np.float64),
              "depth_axis": np.ascontiguousarray(camera.forward, np.float64)}
    if type(camera) is PerspectiveCamera:
        e, c, a, b = camera.image_plane()
        return dict(common, kind=0, e=e, c=c, a=a, b=b, forward=np.ascontiguousarray(camera.forward))
    if type(camera) is OrthographicCamera:
        centre, right, up, direction = (np.ascontiguousarray(v, np.float64) for v in camera.frame())
        ex, ey = camera.extents()
        return dict(common, kind=1, centre=centre, right=right, up=up, direction=direction,
                    ex=float(ex), ey=float(ey))
    return None


# The frame passes of render_tile_into, in its order.
_PASS_NAMES = ("combined", "depth", "normal", "object_index", "object_id", "material_index")


def _int32(a, name: str) -> np.ndarray:
    """An integer array as C-contiguous int32, its values checked to fit (a Scene built by hand
    may carry int64)."""
    a = np.asarray(a)
    if a.dtype.kind not in "iu":
        raise ValueError(f"{name}: expected integers, got dtype {a.dtype}")
    if a.size and (a.min() < np.iinfo(np.int32).min or a.max() > np.iinfo(np.int32).max):
        raise ValueError(f"{name}: values outside the int32 range")
    return np.ascontiguousarray(a, np.int32)


def _int_counts(counts) -> dict:
    """The core's ray counts dict as plain ints."""
    return {k: int(v) for k, v in counts.items()}


def _tile_stats(counts, seconds) -> tuple[dict, dict]:
    """(counts, seconds by stage) of a tile call, as TileResult holds them."""
    return _int_counts(counts), dict(zip(("camera_rays", "trace_shade", "reconstruct"), seconds))


class TileResult(NamedTuple):
    """``CppTracer.render_tile``: the tile's filtered RGBA and the pixel-centre data passes."""
    rgba: np.ndarray        # (h, w, 4) float32
    hit: np.ndarray         # (h*w,) bool, pixel-centre ray
    position: np.ndarray    # (h*w, 3) float64
    normal: np.ndarray      # (h*w, 3) float32, face-forwarded shading normal (0 on a miss)
    object_id: np.ndarray   # (h*w,) int32, -1 on a miss
    material: np.ndarray    # (h*w,) int32, -1 on a miss
    depth: np.ndarray       # (h*w,) float64, camera.depth(position) (0 on a miss)
    counts: dict            # rays traced per kind
    seconds: dict           # camera_rays, trace_shade, reconstruct (each stage timed in C++)


_FILTER = {"box": 0, "blackman_harris": 1}


def _core_switch(name: str, doc: str) -> property:
    """A read/write bool property of CppTracer kept by its C++ tracer (``self._core.<name>``)."""
    def get(self) -> bool:
        return bool(getattr(self._core, name))

    def set_(self, on: bool) -> None:
        setattr(self._core, name, bool(on))
    return property(get, set_, doc=doc)


def _core_count(name: str, doc: str) -> property:
    """A read-only int property of CppTracer: a counter of its C++ tracer (``self._core.<name>``)."""
    return property(lambda self: int(getattr(self._core, name)), doc=doc)


class CppTracer:
    """Tracer backed by the C++ core; see docs/core-api.md for the methods' contract."""

    def __init__(self, scene: Scene, settings: RenderSettings, *, two_level: bool = False, reuse=None):
        """``two_level``: per-object bottom-level BVHs (world space) under a top-level BVH over
        their bounds (same results bit for bit; slower to trace, see docs/core-api.md).
        ``reuse``: a previous ``CppTracer`` (implies ``two_level``): the bottom-level BVHs of
        objects whose triangle/sphere arrays are bit-identical in the tracer precision are shared
        with it instead of rebuilt; a single-level or other-precision ``reuse`` shares nothing.
        Materials, lights and world always come from ``scene``."""
        if not isinstance(scene, Scene):
            raise ValueError(f"CppTracer needs a raycast_core.Scene, got {type(scene).__name__}")
        if not isinstance(settings, RenderSettings):
            raise ValueError(f"CppTracer needs RenderSettings, got {type(settings).__name__}")
        self.scene = scene
        self.settings = settings
        self.dtype = np.dtype(np.float32 if settings.precision == "float32" else np.float64)
        cls = _core.Tracer32 if self.dtype == np.float32 else _core.Tracer64
        if reuse is not None and not isinstance(reuse, CppTracer):
            raise ValueError(f"reuse must be a CppTracer or None, got {type(reuse).__name__}")
        prev = reuse._core if reuse is not None and isinstance(reuse._core, cls) else None
        self.two_level = bool(two_level or reuse is not None)
        self._core = cls(scene_arrays(scene), _TRIANGLE[settings.triangle_test], _SPHERE[settings.sphere_test],
                         _OFFSET[settings.offset], float(settings.fixed_epsilon), int(settings.threads),
                         self.two_level, prev)

    @property
    def threads(self) -> int:
        return self._core.threads

    @threads.setter
    def threads(self, n: int) -> None:
        self._core.threads = int(n)

    packets = _core_switch("packets", """
        Coherent ray packets in ``intersect``, ``intersect_ids``, ``occluded`` and in ``shade``
        / ``render_tile`` (their camera rays; the shadow rays of 16 camera hits towards each
        point, spot, sun and 1 x 1 area light, and their reflection and refraction rays off
        triangles; the S x S shadow rays of a shading point towards an area light; default on):
        runs of 16 or 32 consecutive coherent rays traverse the BVH together (cpp/frustum.h). Results
        are bit-identical either way; off forces the ray-by-ray path (tests compare the two).""")

    reorder = _core_switch("reorder", """
        With ``packets``: ``intersect``, ``intersect_ids`` and ``occluded`` trace rays given in
        image rows (scanline order, or the rows of an object's pixels) 4 rows at a time, so that a
        packet covers 4 x 4 pixels instead of 16 x 1 (cpp/ray_order.h; default on), on scenes
        whose BVH outgrows the L2 cache. Batches in another order (4 x 4 blocks already, random
        rays) and small scenes keep it. Results are bit-identical either way;
        ``last_reordered_rays`` says how many rays the last query reordered.""")

    root_cull = _core_switch("root_cull", """
        ``intersect``, ``intersect_ids`` and ``occluded`` test the rays they would trace one by
        one against the scene's root box, 8 at a time, and answer those that miss it as misses
        without a traversal (cpp/root_cull.h; default on; float32 tracers on AVX2 CPUs, scenes
        without planes; ``shade`` and ``render_tile`` always do it). Results are bit-identical
        either way; ``last_root_miss_rays`` says how many rays the last query answered so.""")

    last_root_miss_rays = _core_count("last_root_miss_rays", """
        Rays the last ``intersect`` / ``intersect_ids`` / ``occluded`` call answered as misses
        of the root box without tracing them (``root_cull``).""")

    replicas = _core_switch("replicas", """
        On more than one thread, each worker beyond the first traces with a copy of the
        tracer (cpp/replicas.h; default on) where the traversal data fits the L2 cache
        (``bvh_info()["traversal_bytes"] <= bvh_info()["l2_bytes"]``), so that the workers of a
        call do not read one copy. The copies (``bvh_info()["memory_bytes"]`` each) are made by
        the first call (with ``replicas`` on) that needs more than exist, and kept
        (``replica_count``; past a memory budget workers share them round robin). Results are
        bit-identical either way.""")

    replica_count = _core_count("replica_count", """
        Copies of the tracer made so far for multi-threaded calls (``replicas``).""")

    last_reordered_rays = _core_count("last_reordered_rays", """
        Rays the last ``intersect`` / ``intersect_ids`` / ``occluded`` call traced in an order
        of its own (``reorder``; 0 where nothing was reordered).""")

    last_wide_packet_rays = _core_count("last_wide_packet_rays", """
        Of the rays the last ``intersect`` / ``intersect_ids`` / ``occluded`` call traced in
        packets, those traced in 32-ray packets (the rest went in 16-ray packets).""")

    last_packet_rays = _core_count("last_packet_rays", """
        How many rays the last ``intersect`` / ``intersect_ids`` / ``occluded`` / ``shade`` /
        ``render_tile`` call traced in packets (0 where the packet path does not apply: float64,
        Moller-Trumbore, no AVX2, or incoherent rays). For ``shade`` and ``render_tile`` it counts
        camera and shadow rays, so it can exceed the number of camera rays.""")

    def bvh_info(self) -> dict:
        """BVH figures plus ``two_level``, ``blas_count``, ``tlas_nodes``, ``blas_built`` and
        ``blas_reused`` (how many bottom-level BVHs this tracer built / took from ``reuse``),
        ``traversal_bytes`` (what the single-ray traversals read), ``l2_bytes`` (this CPU's L2
        cache) and ``memory_bytes`` (every array of the tracer: what a per-worker copy holds)."""
        return dict(self._core.bvh_info())

    def stats(self) -> dict:
        """``{"blas_built": n, "blas_reused": m}`` of this tracer's construction."""
        i = self._core.bvh_info()
        return {"blas_built": int(i["blas_built"]), "blas_reused": int(i["blas_reused"])}

    # -- conversions -------------------------------------------------------------------------
    def _rays(self, origins, directions, tmin, tmax):
        def arr(x, name):
            try:
                a = np.asarray(x)
            except Exception as e:  # ragged lists and other junk
                raise ValueError(f"{name}: cannot convert to an array ({e})") from None
            if a.dtype.kind not in "fiu" and a.dtype != np.bool_:
                raise ValueError(f"{name}: expected a float array, got dtype {a.dtype}")
            return a.astype(self.dtype, copy=False)
        o, d = arr(origins, "origins"), arr(directions, "directions")
        if o.ndim != 2 or o.shape[1] != 3:
            raise ValueError(f"origins must have shape (N, 3), got {o.shape}")
        n = o.shape[0]
        if d.shape != (n, 3):
            raise ValueError(f"directions must have shape ({n}, 3) like origins, got {d.shape}")
        t0, t1 = arr(tmin, "tmin"), arr(tmax, "tmax")
        if t0.ndim == 0:
            t0 = np.full(n, t0, self.dtype)
        if t1.ndim == 0:
            t1 = np.full(n, t1, self.dtype)
        o, d, t0, t1 = (np.ascontiguousarray(x) for x in (o, d, t0, t1))
        if t0.shape != (n,):
            raise ValueError(f"tmin must have shape ({n},), got {t0.shape}")
        if t1.shape != (n,):
            raise ValueError(f"tmax must have shape ({n},), got {t1.shape}")
        return o, d, t0, t1

    @staticmethod
    def _mask(mask) -> int:
        if isinstance(mask, (bool, np.bool_)) or not isinstance(mask, (int, np.integer)):
            raise ValueError(f"mask must be an integer bit mask, got {mask!r}")
        return int(mask)

    # -- the Tracer interface ------------------------------------------------------------------
    def intersect(self, origins, directions, tmin, tmax, mask=VIS_ALL) -> Hits:
        o, d, t0, t1 = self._rays(origins, directions, tmin, tmax)
        return Hits(*self._core.intersect(o, d, t0, t1, self._mask(mask)))

    def intersect_ids(self, origins, directions, tmin, tmax, mask=VIS_ALL) -> tuple[np.ndarray, np.ndarray]:
        """Closest hit without the surface record: ``(t, prim_id)``, (N,) each, the same values
        (bit for bit) as ``intersect(...).t`` / ``.prim_id`` (t = +inf, prim_id = -1 on a miss).
        For queries that need only the distance or the id (and benchmarks against Embree's
        ``run()``, which returns only ids); ``intersect`` additionally builds position, error
        bound, normals, barycentrics, object and material per hit."""
        o, d, t0, t1 = self._rays(origins, directions, tmin, tmax)
        return self._core.intersect_ids(o, d, t0, t1, self._mask(mask))

    def occluded(self, origins, directions, tmin, tmax, mask=VIS_SHADOW) -> np.ndarray:
        o, d, t0, t1 = self._rays(origins, directions, tmin, tmax)
        return self._core.occluded(o, d, t0, t1, self._mask(mask))

    def shade(self, origins, directions, tmin, tmax, plan) -> ShadeResult:
        o, d, t0, t1 = self._rays(origins, directions, tmin, tmax)
        sl = _shadow_lights(plan, len(self.scene.lights))
        rad, hit, t, pos, nrm, obj, mat, counts = self._core.shade(
            o, d, t0, t1, bool(plan.shadows), sl, bool(plan.reflection), bool(plan.refraction), _max_depth(plan))
        return ShadeResult(radiance=rad, hit=hit, t=t, position=pos, normal=nrm, object_id=obj, material=mat,
                           counts=_int_counts(counts))

    def render_tile(self, frame: dict, rect, plan, settings: RenderSettings) -> TileResult:
        """One tile of ``render()`` in C++ (cpp/tile.h): pixel-centre rays (the data passes, and
        the radiance at 1 spp), the stratified samples of the tile and of its filter margin, their
        shading and the filter splat; the same values as renderer._supersample_tile (docs/core-api.md).
        ``frame``: ``camera_frame(camera)``; ``rect``: (x0, y0, x1, y1)."""
        rgba, hit, pos, nrm, obj, mat, depth, counts, sec = self._core.render_tile(
            frame, *self._tile_args(rect, plan, settings))
        return TileResult(rgba, hit, pos, nrm, obj, mat, depth, *_tile_stats(counts, sec))

    def render_tile_into(self, frame: dict, rect, plan, settings: RenderSettings, passes, pass_index,
                         background_depth: float) -> tuple[dict, dict]:
        """``render_tile`` written by the core straight into the frame's passes, as
        ``renderer.render`` assigns a TileResult (cpp/frame_passes.h): ``passes`` = (combined
        (H,W,4), depth (H,W), normal (H,W,3), object_index (H,W)) float32 and (object_id,
        material_index) (H,W) int32, all C-contiguous and writable; ``pass_index`` (O,) int32 per
        object, or None (the object-index pass stays 0); depth on a miss = ``background_depth``.
        Returns (counts, seconds) as the TileResult's."""
        for name, a in zip(_PASS_NAMES, passes):
            if isinstance(a, np.ndarray) and not a.flags.writeable:
                raise ValueError(f"{name}: the pass array is read-only")
        pidx = np.zeros(0, np.int32) if pass_index is None else _int32(pass_index, "pass_index")
        counts, sec = self._core.render_tile_into(
            frame, *self._tile_args(rect, plan, settings), *passes, pidx, float(background_depth))
        return _tile_stats(counts, sec)

    def _tile_args(self, rect, plan, settings: RenderSettings) -> tuple:
        """The arguments after ``camera`` that _core.render_tile and render_tile_into share."""
        x0, y0, x1, y1 = (int(v) for v in rect)
        return (x0, y0, x1, y1, int(plan.samples), int(settings.seed), _FILTER[settings.pixel_filter],
                float(settings.filter_width), bool(settings.transparent_film), bool(plan.shadows),
                _shadow_lights(plan, len(self.scene.lights)), bool(plan.reflection), bool(plan.refraction),
                _max_depth(plan))

