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
wrong IOR; tests/test_validation_harness.py checks that it does). Nothing is tuned to results:

* exact mode (one pixel-centre ray, the same Whitted rules, float32 both sides):
  - coverage and TRUE object-id mismatch <= 0.1% of pixels: sensor rays agree to ~1e-6 rad, so
    a pixel changes its first hit only when its centre lies within ~1e-5 px of a silhouette.
    An id mismatch where both depths agree within the depth tolerance is a TIE (a pixel centre
    on the shared edge of coincident surfaces, e.g. two walls meeting): counted
    (``id_tie_share``), not an error, and left out of the normal and radiance checks;
  - depth error > 1e-4 |z| (+ an absolute bound from our float32 hit-point error bound,
    pipeline.depth_abs_bound, which only matters far from the origin) on <= 0.1% of pixels:
    float32 hit distances carry ~10 ulps (~1e-6 relative), 1e-4 keeps a 100x margin while a
    half-pixel shift moves floor depths by ~1%;
  - normal angle > 0.05 deg on <= 0.1%: float32 normals agree to ~1e-5 rad (3e-4 deg);
  - radiance: first, MASKED pixels are left out, each mask with its share and reason in the
    report: silhouettes (first-hit coverage, object or material changes in the 8-neighbourhood
    in EITHER render, plus id ties), the reference's secondary-path discontinuities
    (whitted_mitsuba.py: a change of any significant branch's objects or shadow outcomes in the
    8-neighbourhood) and convention differences (conventions.py). On every other pixel the
    radiance is a continuous function of the ray, so the two renderers differ by rounding only:
    e <= 1e-3 with NO exceptions (share 0). Why 1e-3: float32 shading arithmetic is ~1e-6
    relative per bounce; the largest legitimate continuous term is Mitsuba's spawn offset
    (1 + max|p|) 8.9e-5 along the normal, which moves secondary origins and hence 1/d^2 and
    cosines by ~2 (1 + |p|) 8.9e-5 / d ~ 2e-4 for |p| ~ d ~ 5 (the bundled scenes): 1e-3 keeps
    5x on that, while a light 10% too bright or a wrong IOR moves checked pixels by 1e-2..1e-1;
  - PSNR over the checked pixels >= -10 log10(s + (1.01 r)^2) for e <= r on all but a share s
    (peak: the 99.9th percentile; 1.01 covers e's floor): implied by the share check (59.9 dB
    for r = 1e-3, s = 0), listed as a summary on the usual image-quality scale.
* anti-aliased mode (k x k samples): Mitsuba traces OUR stratified sample positions
  (raycast_core.sampling.stratified_offsets), box filter on both sides, so every pixel is the
  mean of k^2 exact-mode samples and the exact radiance rule applies, with every mask dilated by
  one pixel (a sample lies up to half a pixel from the centre the masks were computed at).
* Cycles (geometry passes at pixel centres; Cycles has its own float32 camera, BVH and smooth-
  normal interpolation): coverage/true id mismatch <= 0.5%, depth > 1e-3 |z| on <= 0.5%,
  normal > 0.5 deg on <= 0.5%. Radiance only on diffuse scenes under point/spot/sun lights,
  rendered once per light (cycles_reference.py): Cycles' float32 light evaluation and its own
  shading normals give ~1e-4; 1e-2 per pixel (share 0 outside silhouette/material edges)
  leaves 100x, while a smoothstep/linear spot ramp mix-up is a 10..50% error.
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


def implied_psnr_db(rgb_rel: float, rgb_share: float) -> float:
    """PSNR floor implied by "e <= rgb_rel except on rgb_share of the pixels" (see PSNR_WHY)."""
    return float(-10.0 * np.log10(rgb_share + (1.01 * rgb_rel) ** 2))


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
    rgb_share: float | None = None      # ... on at most this share of the checked pixels
    edge_exclusion: bool = False        # leave discontinuity pixels out of the radiance checks

    @property
    def psnr_db(self) -> float | None:
        if self.rgb_rel is None:
            return None
        return implied_psnr_db(self.rgb_rel, self.rgb_share)


RGB_REL = 1e-3
RGB_SHARE = 0.0
EXACT = Thresholds("exact (pixel centres)", 1e-3, 1e-3, 1e-4, 1e-3, 0.05, 1e-3, RGB_REL, RGB_SHARE,
                   True)
# Same sample positions on both sides (ours' stratified jitter, given to Mitsuba): each pixel is
# the mean of k^2 exact-mode samples, so the exact rules hold per pixel.
ANTIALIASED = Thresholds("anti-aliased (same sample positions)", 1.0, 1.0, 1.0, 1.0, 180.0, 1.0,
                         RGB_REL, RGB_SHARE, True)
CYCLES = Thresholds("Cycles geometry", 5e-3, 5e-3, 1e-3, 5e-3, 0.5, 5e-3)
CYCLES_DIRECT = Thresholds("Cycles direct light", 5e-3, 5e-3, 1e-3, 5e-3, 0.5, 5e-3, 1e-2, 0.0,
                           True)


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
    masked: list = field(default_factory=list)        # (name, why, share) of radiance masks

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


def _masked_psnr(a, b, keep) -> float:
    a, b = np.asarray(a, np.float64)[..., :3], np.asarray(b, np.float64)[..., :3]
    return psnr(a[keep], b[keep]) if keep.any() else float("inf")


def compare(ours: Passes, ref: Passes, th: Thresholds = EXACT, exclude=None, masks=(),
            edges=None, depth_abs=0.0, normal_slack=0.0, rgb_slack=0.0) -> Comparison:
    """See the module docstring.

    ``exclude`` (H,W) bool: pixels left out of every check (e.g. analytic spheres that the
    reference renders as meshes), reported as ``excluded_share``. ``masks``: (name, why, (H,W)
    bool) entries left out of the radiance checks only (convention differences, conventions.py),
    each reported as ``masked: <name>``. ``edges`` (H,W) bool: discontinuity pixels (default:
    computed from both renders' coverage and ids when ``th.edge_exclusion``). ``depth_abs``
    (scalar or (H,W)): absolute depth tolerance added to ``th.depth_rel * |depth|``;
    ``normal_slack`` (deg) and ``rgb_slack`` (relative), scalar or (H,W), are added to
    ``th.normal_deg`` and ``th.rgb_rel`` per pixel (pipeline.precision_slack: our own float
    rounding bounds, which only matter far from the origin).
    """
    from .conventions import discontinuities
    out = Comparison(th)
    ca, cb = ours.coverage(), ref.coverage()
    keep = np.ones(np.shape(ours.rgb if ours.rgb is not None else ours.depth)[:2], bool)
    if exclude is not None:
        keep = ~np.asarray(exclude, bool)
        out.metrics["excluded_share"] = float(1.0 - keep.mean())
        ca = ca & keep if ca is not None else None
        cb = cb & keep if cb is not None else None
    both, ties = None, np.zeros_like(keep)
    if ca is not None and cb is not None:
        mism = ca != cb
        out.metrics["coverage_mismatch_share"] = float(mism.mean())
        out.heatmaps["coverage mismatch"] = mism.astype(np.float64)
        out.add("coverage mismatch (share of pixels)", mism.mean(), th.coverage_share,
                why="hit in one render, background in the other")
        both = ca & cb
    da = db = tol = None
    if ours.depth is not None and ref.depth is not None:
        da, db = np.asarray(ours.depth, np.float64), np.asarray(ref.depth, np.float64)
        tol = th.depth_rel * np.abs(db) + depth_abs
    if ours.ids is not None and ref.ids is not None and both is not None:
        diff = both & (np.asarray(ours.ids) != np.asarray(ref.ids))
        if da is not None:
            ties = diff & (np.abs(da - db) <= tol)
        bad = diff & ~ties
        out.metrics["id_tie_share"] = float(ties.mean())
        out.metrics["id_mismatch_share"] = float(bad.mean())
        out.add("object id mismatch, depths differ (share)", bad.mean(), th.id_share,
                why=f"both hit different objects at different depths; {ties.mean():.3%} of pixels "
                    "are ties (different ids, same depth within tolerance: a shared edge of "
                    "coincident surfaces), not counted")
        both = both & ~diff
    if da is not None and both is not None and both.any():
        rel = np.where(both, np.abs(da - db) / np.maximum(np.abs(db), 1e-12), 0.0)
        out.metrics.update(depth_rel_max=float(rel.max()),
                           depth_rel_p99=float(np.percentile(rel[both], 99)))
        out.heatmaps["depth relative error"] = rel
        over = both & (np.abs(da - db) > tol)
        what = f"> {th.depth_rel:g} |z|" + (" + abs. bound" if np.any(depth_abs) else "")
        out.add(f"depth error {what} (share)", over.mean(), th.depth_share,
                why="Blender Z of the first hit")
    if ours.normal is not None and ref.normal is not None and both is not None and both.any():
        ang = np.where(both, normal_angle_deg(ours.normal, ref.normal), 0.0)
        out.metrics.update(normal_deg_max=float(ang.max()),
                           normal_deg_p99=float(np.percentile(ang[both], 99)))
        out.heatmaps["normal angle (deg)"] = ang
        extra = " + bound" if np.any(normal_slack) else ""
        out.add(f"normal angle > {th.normal_deg:g} deg{extra} (share)",
                (ang > th.normal_deg + normal_slack).mean(),
                th.normal_share, why="face-forwarded shading normal")
    if ours.rgb is not None and ref.rgb is not None:
        rkeep = keep.copy()
        skip = list(masks)
        if edges is None and th.edge_exclusion and ca is not None and cb is not None:
            edges = discontinuities(ca, ours.ids) | discontinuities(cb, ref.ids)
        if edges is not None:
            edges = np.asarray(edges, bool) | ties
        if edges is not None:
            skip.insert(0, ("silhouette/object-edge pixels", EDGE_WHY, edges))
        for name, why, m in skip:           # shares are incremental: they add up
            m = np.asarray(m, bool) & rkeep
            out.metrics[f"masked: {name}"] = float(m.mean())
            out.masked.append((name, why, float(m.mean())))
            rkeep &= ~m
        e = np.where(rkeep, radiance_error(ours.rgb, ref.rgb), 0.0)
        out.heatmaps["radiance error e"] = e
        out.heatmaps["masked pixels"] = (~rkeep).astype(np.float64)
        p = _masked_psnr(ours.rgb, ref.rgb, rkeep)
        a3 = np.asarray(ours.rgb, np.float64)[..., :3][rkeep]
        b3 = np.asarray(ref.rgb, np.float64)[..., :3][rkeep]
        mean_ref = max(float(luminance(b3).mean()) if b3.size else 0.0, 1e-6)
        out.metrics.update(checked_share=float(rkeep.mean()), rgb_err_max=float(e.max()),
                           rgb_err_p99=float(np.percentile(e[rkeep], 99)) if rkeep.any() else 0.0,
                           psnr_db=p, mean_abs_rel=float(np.abs(a3 - b3).mean() / mean_ref)
                           if a3.size else 0.0,
                           mean_ratio=float(luminance(a3).mean() / mean_ref) if a3.size else 1.0)
        if th.rgb_rel is not None:
            extra = " + bound" if np.any(rgb_slack) else ""
            out.metrics["rgb_slack_max"] = float(np.max(np.where(rkeep, rgb_slack, 0.0)))
            out.add(f"radiance error > {th.rgb_rel:g}{extra} (share of pixels)",
                    (e > th.rgb_rel + rgb_slack).mean(),
                    th.rgb_share, why=f"per-pixel relative error e on the {rkeep.mean():.1%} of "
                                      "pixels not masked")
        if th.psnr_db is not None:
            out.add("PSNR over the checked pixels (dB)", min(p, 1e9), th.psnr_db, le=False,
                    why="implied by the share check: " + PSNR_WHY)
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


EDGE_WHY = ("coverage, object or material changes within the 8-neighbourhood in either render, "
            "or an id tie: a pixel-centre ray within rounding of such an edge may legitimately "
            "land on either side, so its radiance is a discrete quantity, not a rounded one")
PSNR_WHY = ("if all but a share s of the checked pixels have e <= r, with the error of the rest "
            "clipped to the peak (99.9th percentile), then MSE <= peak^2 (s + (1.01 r)^2) (the "
            "1.01 covers e's floor, 1% of the mean luminance): PSNR >= -10 log10(s + (1.01 r)^2)")

# Convention differences, listed in every report (where they matter).
KNOWN_DIFFERENCES = [
    "Shadow-ray end: raycast_core ignores occluders in the last 1e-4 of the segment, Mitsuba's "
    "spawn_ray_to in the last ShadowEpsilon ~ 8.9e-4 (occluders within 0.09% of a light).",
    "Ray-origin offset: Mitsuba moves spawned origins by (1+max|p|)*8.9e-5 along the normal; our "
    "default error-bound offset is ~5e-7|p|: thin features and contact shadows can differ.",
    "Emission: Mitsuba's area emitter is one-sided; the integrator evaluates it facing the viewer.",
    "Analytic spheres: Cycles renders the Blender mesh, so their pixels are left out of the Cycles "
    "checks (their shadows are not: a 32x16 UV sphere's silhouette is within 0.5% of r).",
    "Area lights: Cycles samples a random point on them, so scenes with area lights get no "
    "Cycles radiance check (Mitsuba evaluates our exact cell centres).",
    "Side of a surface: we decide front/back with the geometric normal, Mitsuba's BSDFs with the "
    "shading frame (only differs where interpolated normals face away from the viewer).",
]
