"""Known convention differences between raycast_core and a reference, as per-pixel masks.

A convention difference is a place where two correct renderers legitimately disagree because they
implement different (documented) models. Such pixels are MASKED: left out of that reference's
radiance checks, with the masked share and the reason written into the report; every other pixel
is still checked at full strictness. Nothing here loosens a threshold.

``REGISTRY`` lists ``ConventionDifference(name, why, references, mask)``; ``mask(scene, fh)``
returns an (H,W) bool array (True = masked) or None when the scene has no such difference, where
``fh = first_hits(scene, camera, settings)`` holds our own first hits at pixel centres (row 0 at
the top): ``hit`` (H,W) bool, ``position`` (H,W,3) f64, ``normal`` (H,W,3) face-forwarded shading
normal, ``material`` (H,W) i32 (-1 on miss), ``object_id`` (H,W) i32.

``masks_for(reference, scene, fh) -> list[(name, why, mask)]`` applies the registry.
``discontinuities(hit, ids, materials) -> (H,W) bool``: pixels whose 8-neighbourhood holds a
different coverage, object id or material (silhouettes and object borders: a pixel-centre ray within rounding of such
an edge may land on either side of it, so radiance there is a discrete, not a rounding, quantity).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from raycast_core.scene import LIGHT_SPOT, MAT_DIFFUSE, Scene


@dataclass(frozen=True)
class ConventionDifference:
    name: str
    why: str
    references: tuple          # labels of the references that differ ("mitsuba", "cycles")
    mask: Callable


def first_hits(scene: Scene, camera, settings) -> dict:
    """Our first hits of the pixel-centre camera rays (the tracer the render uses)."""
    from raycast_core.backends import make_tracer
    W, H = camera.width, camera.height
    px, py = camera.pixel_centers()
    rays = camera.generate_rays(px, py)
    hits = make_tracer(scene, settings).intersect(rays.origins, rays.directions, rays.tmin,
                                                  rays.tmax, mask=1)   # VIS_CAMERA
    hit = np.asarray(hits.prim_id) >= 0
    d = np.asarray(rays.directions, np.float64)
    ng = np.asarray(hits.geom_normal, np.float64)
    ns = np.asarray(hits.shading_normal, np.float64)
    sigma = np.where(np.einsum("ij,ij->i", d, ng) < 0, 1.0, -1.0)[:, None]
    nsf = sigma * np.where((np.einsum("ij,ij->i", ns, ng) >= 0)[:, None], ns, -ns)
    return {"hit": hit.reshape(H, W),
            "position": np.asarray(hits.position, np.float64).reshape(H, W, 3),
            "normal": np.where(hit[:, None], nsf, 0.0).reshape(H, W, 3),
            "material": np.asarray(hits.material, np.int32).reshape(H, W),
            "object_id": np.asarray(hits.object_id, np.int32).reshape(H, W)}


def _neighbour_differs(a: np.ndarray) -> np.ndarray:
    """(H,W) bool: some 8-neighbour (inside the image) of the pixel holds a different value."""
    H, W = a.shape
    pad = np.pad(a, 1, mode="edge")        # edge padding: the image border is no discontinuity
    out = np.zeros((H, W), bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy or dx:
                out |= pad[1 + dy:1 + dy + H, 1 + dx:1 + dx + W] != a
    return out


def discontinuities(hit: np.ndarray, ids: np.ndarray | None = None,
                    materials: np.ndarray | None = None) -> np.ndarray:
    """Coverage, object-id or (if given) material changes within the 8-neighbourhood (a
    material border inside one object, e.g. a checker floor, is a radiance discontinuity too)."""
    key = np.zeros(np.shape(hit), np.int64)
    if ids is not None:
        key = key + np.asarray(ids, np.int64) * (1 << 32)
    if materials is not None:
        key = key + np.asarray(materials, np.int64)
    return _neighbour_differs(np.where(np.asarray(hit, bool), key, -1))


def dilate(mask: np.ndarray) -> np.ndarray:
    """One-pixel (8-neighbourhood) dilation."""
    m = np.asarray(mask, bool)
    H, W = m.shape
    pad = np.pad(m, 1)
    out = m.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            out |= pad[1 + dy:1 + dy + H, 1 + dx:1 + dx + W]
    return out


# -- spot falloff ------------------------------------------------------------------------------
def spot_cones(scene: Scene, l: int) -> dict:
    """The falloff ramp of spot ``l`` under both conventions, as intervals of cos(theta).

    Ours (Blender): smoothstep over cos theta in (cos_half, cos_full), cos_full = cos_half +
    (1 - cos_half) blend. Mitsuba (mitsuba_scene.convert): linear in theta over (beam_width,
    cutoff_angle), cutoff = acos(cos_half), beam = acos(cos_full), i.e. the same cos interval
    (recomputed here from the angles Mitsuba is given, so that a change there shows up)."""
    lt = scene.lights
    ch = float(np.clip(lt.spot_cos_half[l], -1.0, 1.0))
    blend = float(lt.spot_blend[l])
    cf = ch + (1.0 - ch) * blend
    cutoff = math.acos(ch)
    beam = min(math.acos(float(np.clip(cf, -1.0, 1.0))), cutoff)
    return {"ours": (ch, cf), "mitsuba": (math.cos(cutoff), math.cos(beam)), "blend": blend}


def _spot_ramp_mask(scene: Scene, fh: dict):
    lt = scene.lights
    spots = [l for l in range(len(lt)) if lt.kind[l] == LIGHT_SPOT and lt.spot_blend[l] > 0]
    if not spots:
        return None
    hit, p, n = fh["hit"], fh["position"], fh["normal"]
    mask = np.zeros(hit.shape, bool)
    for l in spots:
        wi = lt.position[l] - p
        wi /= np.maximum(np.linalg.norm(wi, axis=-1, keepdims=True), 1e-300)
        cos_t = -np.einsum("...i,i->...", wi, lt.direction[l])
        facing = np.einsum("...i,...i->...", n, wi) > 0     # both skip a light behind nsf
        cones = spot_cones(scene, l)
        for lo, hi in (cones["ours"], cones["mitsuba"]):
            mask |= hit & facing & (cos_t > lo) & (cos_t < hi)
    # Pixels whose first hit is specular see other surfaces through reflection/refraction; we do
    # not follow those paths here, so they are masked conservatively.
    kind = scene.materials.kind[np.clip(fh["material"], 0, None)]
    mask |= hit & (kind != MAT_DIFFUSE)
    return mask


SPOT_RAMP = ConventionDifference(
    "spot falloff ramp (blend > 0)",
    "Blender/raycast_core: smoothstep((cos t - cos_half)/((1 - cos_half) blend)); Mitsuba's spot: "
    "linear in the angle t from beam_width to cutoff_angle. Both are 0 outside the cone and 1 "
    "inside the full-strength cone, and the converter makes the two ramps span the same angles, "
    "so they differ only where the first hit lies inside the ramp of a spot it faces (exact "
    "interval, no margin needed: the difference is continuous and vanishes at both ends), or "
    "where it is specular (the surfaces seen through it are not traced here: masked "
    "conservatively). Cycles uses Blender's smoothstep and checks these pixels instead.",
    ("mitsuba",), _spot_ramp_mask)

REGISTRY = [SPOT_RAMP]


def masks_for(reference: str, scene: Scene, fh: dict) -> list:
    out = []
    for cd in REGISTRY:
        if reference in cd.references:
            m = cd.mask(scene, fh)
            if m is not None and m.any():
                out.append((cd.name, cd.why, m))
    return out
