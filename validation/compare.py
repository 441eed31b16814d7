"""Metrics between two renders of one scene, with pass/fail thresholds (never imports bpy).

Inputs are ``Passes``: any of ``rgb`` (H,W,3) f32 linear radiance, ``depth`` (H,W) f32 Blender Z
(>= 1e9 on background), ``normal`` (H,W,3) f32 unit world normals, ``ids`` (H,W) i32 (object
index, -1 background), ``hit`` (H,W) bool (derived from ``ids`` or ``depth`` when not given).

``compare(ours, ref, thresholds) -> Comparison``: ``checks`` (list of ``Check``: name, value,
limit, passed, why), ``metrics`` (dict of floats), ``heatmaps`` (name -> (H,W) f64 error image),
``passed`` (bool). ``heatmap_rgb(err, vmax)`` colours an error image (uint8 (H,W,3)).

Radiance error per pixel: e = max_c |a_c - b_c| / (max_c b_c + floor), floor = 1e-2 x the mean
reference luminance (so that near-black pixels are judged in absolute terms, not relative ones).

Thresholds and why (the harness must fail a half-pixel camera shift, a light 10% too bright, a
wrong IOR; tests/test_validation_fail.py checks that it does):

* exact mode (one pixel-centre ray, the same Whitted rules, float32 both sides):
  - coverage and object-id mismatch <= 0.1% of pixels: sensor rays agree to ~1e-6 rad, so a pixel
    changes its first hit only when its centre lies within ~1e-5 px of a silhouette;
  - depth relative error > 1e-4 on <= 0.1% of pixels: float32 hit distances carry some 10 ulps
    (~1e-6 relative); 1e-4 keeps a 100x margin, and a half-pixel shift moves floor depths by ~1%;
  - normal angle > 0.05 deg on <= 0.1%: float32 normals agree to ~1e-5 rad (3e-4 deg) away from
    the few pixels whose hit flips;
  - PSNR >= 30 dB: PSNR is dominated by discrete flips (k full-contrast pixels out of N give
    ~10 log10(N/k) dB), so 30 dB bounds such flips to ~0.1% of the pixels (measured: 43.8 dB on
    the Whitted scene at 160x120, 74.6 dB at 40x30);
  - radiance error e > 1e-3 on <= 1% of pixels: shading arithmetic differs by
    ~1e-6 relative; the 1% allows the discrete decisions that legitimately flip: the one-pixel
    rim of a glass sphere, where the refracted direction's sensitivity to the hit point grows
    like 1/cos_t and TIR switches on (0.75% of the Whitted scene at 40x30, a share that falls
    as 1/resolution), shadow boundaries, edges seen through a mirror or glass, where offsets
    and the shadow-ray end rule differ: Mitsuba ShadowEpsilon ~9e-4 relative vs our 1e-4; its origin offset ~9e-5(1+|p|) vs
    our error bounds ~5e-7|p|). A light 10% too bright moves every lit pixel by 10%.
* anti-aliased mode (k x k samples; ours jittered, Mitsuba at cell centres): both estimate the same
  box-filtered pixel integrals, so the image means agree to |ratio - 1| <= 1% (the per-pixel
  sample noise averages out over the image; a 10% brighter light moves the ratio by ~10%), while
  single edge pixels differ by up to a sample's worth of contrast: mean |a-b| <= 6% of the mean
  luminance (2.6% measured on the Whitted scene at 80x60 with 2x2, a checker floor that is
  mostly edges at that size) and PSNR >= 25 dB.
* Cycles (geometry passes at pixel centres; Cycles has its own float32 camera and BVH):
  coverage/index mismatch <= 0.5%, depth error > 1e-3 on <= 0.5%, normal > 0.5 deg on <= 0.5%
  (Cycles builds its own float32 camera rays, BVH and smooth-normal interpolation);
  radiance only for direct-light diffuse scenes, e > 1e-2 on <= 1%.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

BACKGROUND = 1e9


@dataclass
class Passes:
    rgb: np.ndarray | None = None
    depth: np.ndarray | None = None
    normal: np.ndarray | None = None
    ids: np.ndarray | None = None
    hit: np.ndarray | None = None

    def coverage(self) -> np.ndarray | None:
        if self.hit is not None:
            return np.asarray(self.hit, bool)
        if self.ids is not None:
            return np.asarray(self.ids) >= 0
        if self.depth is not None:
            return np.asarray(self.depth) < BACKGROUND
        return None


@dataclass(frozen=True)
class Thresholds:
    name: str
    coverage_share: float
    id_share: float
    depth_rel: float
    depth_share: float
    normal_deg: float
    normal_share: float
    rgb_rel: float | None = None        # per-pixel error e limit ...
    rgb_share: float | None = None      # ... on at most this share of pixels
    psnr_db: float | None = None
    mean_abs_rel: float | None = None   # mean |a - b| / mean reference luminance
    mean_ratio_tol: float | None = None  # |mean lum(a) / mean lum(b) - 1|


EXACT = Thresholds("exact (pixel centres)", 1e-3, 1e-3, 1e-4, 1e-3, 0.05, 1e-3, 1e-3, 1e-2, 30.0)
ANTIALIASED = Thresholds("anti-aliased", 1.0, 1.0, 1.0, 1.0, 180.0, 1.0, None, None, 25.0, 0.06,
                         0.01)
CYCLES = Thresholds("Cycles geometry", 5e-3, 5e-3, 1e-3, 5e-3, 0.5, 5e-3)
CYCLES_DIRECT = Thresholds("Cycles direct light", 5e-3, 5e-3, 1e-3, 5e-3, 0.5, 5e-3, 1e-2, 1e-2)


@dataclass
class Check:
    name: str
    value: float
    limit: float
    passed: bool
    why: str = ""


@dataclass
class Comparison:
    thresholds: Thresholds
    checks: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    heatmaps: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def add(self, name, value, limit, le=True, why=""):
        value = float(value)
        ok = bool(value <= limit) if le else bool(value >= limit)
        self.checks.append(Check(name, value, float(limit), ok, why))


def luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb[..., 0] * 0.2126 + rgb[..., 1] * 0.7152 + rgb[..., 2] * 0.0722


def radiance_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel error e (H,W), see the module docstring."""
    a, b = np.asarray(a, np.float64)[..., :3], np.asarray(b, np.float64)[..., :3]
    floor = 1e-2 * max(float(luminance(b).mean()), 1e-6)
    return np.abs(a - b).max(-1) / (b.max(-1) + floor)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR in dB with the reference's 99.9th percentile as the peak (linear data)."""
    a, b = np.asarray(a, np.float64)[..., :3], np.asarray(b, np.float64)[..., :3]
    peak = max(float(np.percentile(b, 99.9)), 1e-6)
    mse = float(np.mean((np.clip(a, 0, peak) - np.clip(b, 0, peak)) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(peak * peak / mse)


def normal_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    na = np.linalg.norm(a, axis=-1)
    nb = np.linalg.norm(b, axis=-1)
    c = np.einsum("...i,...i->...", a, b) / np.maximum(na * nb, 1e-30)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def compare(ours: Passes, ref: Passes, th: Thresholds = EXACT, exclude=None) -> Comparison:
    """``exclude`` (H,W) bool: pixels left out of every check (e.g. analytic spheres that the
    reference renders as meshes); their share is reported as ``excluded_share``."""
    out = Comparison(th)
    ca, cb = ours.coverage(), ref.coverage()
    keep = None
    if exclude is not None:
        keep = ~np.asarray(exclude, bool)
        out.metrics["excluded_share"] = float(1.0 - keep.mean())
        ca = ca & keep if ca is not None else None
        cb = cb & keep if cb is not None else None
    both = None
    if ca is not None and cb is not None:
        mism = ca != cb
        out.metrics["coverage_mismatch_share"] = float(mism.mean())
        out.heatmaps["coverage mismatch"] = mism.astype(np.float64)
        out.add("coverage mismatch (share of pixels)", mism.mean(), th.coverage_share,
                why="hit in one render, background in the other")
        both = ca & cb
    if ours.ids is not None and ref.ids is not None and both is not None:
        bad = both & (np.asarray(ours.ids) != np.asarray(ref.ids))
        out.metrics["id_mismatch_share"] = float(bad.mean())
        out.add("object id mismatch (share)", bad.mean(), th.id_share,
                why="both hit, but different objects")
        both = both & ~bad
    if ours.depth is not None and ref.depth is not None and both is not None and both.any():
        da, db = np.asarray(ours.depth, np.float64), np.asarray(ref.depth, np.float64)
        rel = np.where(both, np.abs(da - db) / np.maximum(np.abs(db), 1e-12), 0.0)
        out.metrics.update(depth_rel_max=float(rel.max()),
                           depth_rel_p99=float(np.percentile(rel[both], 99)))
        out.heatmaps["depth relative error"] = rel
        out.add(f"depth rel. error > {th.depth_rel:g} (share)", (rel > th.depth_rel).mean(),
                th.depth_share, why="Blender Z of the first hit")
    if ours.normal is not None and ref.normal is not None and both is not None and both.any():
        ang = np.where(both, normal_angle_deg(ours.normal, ref.normal), 0.0)
        out.metrics.update(normal_deg_max=float(ang.max()),
                           normal_deg_p99=float(np.percentile(ang[both], 99)))
        out.heatmaps["normal angle (deg)"] = ang
        out.add(f"normal angle > {th.normal_deg:g} deg (share)", (ang > th.normal_deg).mean(),
                th.normal_share, why="face-forwarded shading normal")
    if ours.rgb is not None and ref.rgb is not None:
        e = radiance_error(ours.rgb, ref.rgb)
        if keep is not None:
            e = np.where(keep, e, 0.0)
        out.heatmaps["radiance error e"] = e
        p = psnr(ours.rgb, ref.rgb)
        mean_ref = max(float(luminance(np.asarray(ref.rgb, np.float64)[..., :3]).mean()), 1e-6)
        mar = float(np.abs(np.asarray(ours.rgb, np.float64)[..., :3]
                           - np.asarray(ref.rgb, np.float64)[..., :3]).mean() / mean_ref)
        out.metrics.update(rgb_err_max=float(e.max()), rgb_err_p99=float(np.percentile(e, 99)),
                           psnr_db=p, mean_abs_rel=mar,
                           mean_ratio=float(luminance(np.asarray(ours.rgb, np.float64)[..., :3]).mean()
                                            / mean_ref))
        if th.rgb_rel is not None:
            out.add(f"radiance error > {th.rgb_rel:g} (share)", (e > th.rgb_rel).mean(),
                    th.rgb_share, why="per-pixel relative error e")
        if th.psnr_db is not None:
            out.add("PSNR (dB)", min(p, 1e9), th.psnr_db, le=False)
        if th.mean_abs_rel is not None:
            out.add("mean |a-b| / mean luminance", mar, th.mean_abs_rel)
        if th.mean_ratio_tol is not None:
            out.add("|mean lum. ratio - 1|", abs(out.metrics["mean_ratio"] - 1.0), th.mean_ratio_tol,
                    why="both are unbiased estimates of the same pixel integrals")
    return out


def heatmap_rgb(err: np.ndarray, vmax: float | None = None, cmap: str = "inferno") -> np.ndarray:
    """uint8 (H,W,3) colour image of an error map, 0 -> black end, vmax -> bright end."""
    import matplotlib
    err = np.asarray(err, np.float64)
    if vmax is None:
        vmax = float(np.percentile(err, 99.5)) if err.size else 1.0
    vmax = vmax if vmax > 0 else 1.0
    rgba = matplotlib.colormaps[cmap](np.clip(err / vmax, 0.0, 1.0))
    return (rgba[..., :3] * 255 + 0.5).astype(np.uint8)


# Convention differences, listed in every report (where they matter).
KNOWN_DIFFERENCES = [
    "Shadow-ray end: raycast_core ignores occluders in the last 1e-4 of the segment, Mitsuba's "
    "spawn_ray_to in the last ShadowEpsilon ~ 8.9e-4 (occluders within 0.09% of a light).",
    "Ray-origin offset: Mitsuba moves spawned origins by (1+max|p|)*8.9e-5 along the normal; our "
    "default error-bound offset is ~5e-7|p|: thin features and contact shadows can differ.",
    "Spot falloff: Mitsuba's spot is linear in angle between beam_width and the cutoff; ours "
    "(Blender's) is a smoothstep in cos: identical only for blend = 0.",
    "Emission: Mitsuba's area emitter is one-sided; the integrator evaluates it facing the viewer.",
    "Side of a surface: we decide front/back with the geometric normal, Mitsuba's BSDFs with the "
    "shading frame (only differs where interpolated normals face away from the viewer).",
]
