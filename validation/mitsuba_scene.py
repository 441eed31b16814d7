"""raycast_core ``Scene`` + camera -> Mitsuba 3 scene dictionaries (``mi.load_dict``).

Never reads Blender data: everything comes from the bpy-free ``Scene`` arrays (scene.py) and a
camera (camera.py). Conversions follow ../shared/docs/blender-conversions.md.

``convert(scene, camera) -> MitsubaScene`` with

* ``geometry``   dict: sensor, meshes/spheres/planes with BSDFs (+ ``area`` emitters for emissive
                 materials), point/spot/directional lights, ``constant`` world. Area *lights* are
                 NOT in it: in raycast_core a light is not geometry (camera rays do not see it, it
                 does not occlude other lights), while a Mitsuba emitter shape would be both.
* ``area_lights`` list of (light index, dict): one small scene per area light holding only its
                 ``rectangle``/``disk`` shape with an ``area`` emitter (radiance); the Whitted
                 integrator intersects it to evaluate the emitter (whitted_mitsuba.py).
* ``full``       dict: ``geometry`` plus every area light shape, for Mitsuba's stock integrators.
* ``shape_info`` dict shape id -> (object index, material index) (one Mitsuba shape per
                 (object, material) pair of a mesh, one per sphere and plane).
* ``light_ids``  list of emitter ids, index = light index ("light_<l>").
* ``unrepresentable`` list of str: what the Mitsuba scene cannot express (for the report).

Shapes: meshes are unwelded (3 vertices per triangle, float32 positions) so our per-corner
normals become Mitsuba vertex normals; a flat mesh (corner normals equal to the face normal) gets
no vertex normals and uses Mitsuba's face normals. Planes become ring meshes (``plane_rings``) of
radius ``plane_half_size`` (default: 2 (clip_end + scene/camera extent), beyond the far clip).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from raycast_core.camera import OrthographicCamera, PanoramicCamera, PerspectiveCamera
from raycast_core.scene import (LIGHT_AREA_DISK, LIGHT_AREA_RECT, LIGHT_POINT, LIGHT_SPOT,
                                LIGHT_SUN, MAT_CONDUCTOR, MAT_DIELECTRIC, MAT_DIFFUSE, VIS_ALL,
                                Scene)

LLVM_PATH = "/usr/lib/x86_64-linux-gnu/libLLVM-19.so"

# Blender camera space (-Z forward, +Y up) -> Mitsuba camera space (+Z forward): Rot(180 deg, Y).
ROT_Y_180 = np.diag([-1.0, 1.0, -1.0, 1.0])


FALLBACK_REASON = None      # why llvm_ad_rgb could not be used (for the report), or None
NO_LLVM_ENV = "VALIDATION_MITSUBA_NO_LLVM"    # set to 1: behave as if libLLVM failed to load


def import_mitsuba(variant: str | None = None):
    """Imports mitsuba with an RGB variant: llvm_ad_rgb if LLVM loads, else scalar_rgb (the
    reason is kept in ``FALLBACK_REASON``).

    Returns (mi, variant name). ``variant`` forces one. The choice is made once per process
    (unless a variant is forced).
    """
    global FALLBACK_REASON
    if os.path.exists(LLVM_PATH):
        os.environ.setdefault("DRJIT_LIBLLVM_PATH", LLVM_PATH)
    import mitsuba as mi
    current = mi.variant()
    if variant is None and current is not None and not (
            os.environ.get(NO_LLVM_ENV) and current.startswith("llvm")):
        return mi, current
    for v in ([variant] if variant else ["llvm_ad_rgb", "scalar_rgb"]):
        try:
            if v.startswith("llvm") and os.environ.get(NO_LLVM_ENV):
                raise RuntimeError(f"{NO_LLVM_ENV} is set")
            mi.set_variant(v)
            if v.startswith("llvm"):
                import drjit as dr
                dr.eval(mi.Float(1.0) + 1.0)      # fails here when libLLVM cannot be loaded
            return mi, v
        except Exception as e:                   # noqa: BLE001 - try the next variant
            if v.startswith("llvm"):
                FALLBACK_REASON = f"{type(e).__name__}: {e}"
            continue
    raise RuntimeError("no usable Mitsuba RGB variant (llvm_ad_rgb, scalar_rgb)")


@dataclass
class MitsubaScene:
    geometry: dict
    area_lights: list
    full: dict
    shape_info: dict
    light_ids: list
    unrepresentable: list = field(default_factory=list)


def _rgb(v) -> dict:
    return {"type": "rgb", "value": [float(x) for x in np.asarray(v, float)]}


def _matrix(m: np.ndarray):
    import mitsuba as mi
    return mi.ScalarTransform4f(np.asarray(m, np.float64).tolist())


def _frame_from_normal(n: np.ndarray) -> np.ndarray:
    """(3,3) rotation whose third column is the unit vector n."""
    n = n / np.linalg.norm(n)
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    t = np.cross(a, n)
    t /= np.linalg.norm(t)
    return np.stack([t, np.cross(n, t), n], 1)


def _rigid(m) -> tuple[np.ndarray, np.ndarray]:
    m = np.asarray(m, np.float64)
    r = m[:3, :3] / np.linalg.norm(m[:3, :3], axis=0)
    return r, m[:3, 3]


def sensor_dict(camera, film_extra: dict | None = None) -> tuple[dict, list]:
    """Mitsuba sensor dict for a raycast_core camera, plus what it cannot represent."""
    notes = []
    W, H = int(camera.width), int(camera.height)
    if tuple(camera.pixel_aspect) != (1.0, 1.0) and camera.pixel_aspect[0] != camera.pixel_aspect[1]:
        notes.append(f"camera: pixel aspect {camera.pixel_aspect} has no Mitsuba equivalent "
                     "(the film assumes square pixels)")
    rot, pos = _rigid(camera.world_from_camera)
    wfc = np.eye(4)
    wfc[:3, :3], wfc[:3, 3] = rot, pos
    film = {"type": "hdrfilm", "width": W, "height": H, "rfilter": {"type": "box"},
            "pixel_format": "rgb", "sample_border": False}
    film.update(film_extra or {})
    if isinstance(camera, PerspectiveCamera):
        ex, ey = camera.extents()
        s = camera.fitted_size()
        horizontal = ex / ey >= W / H - 1e-12 if camera.sensor_fit == "AUTO" else \
            camera.sensor_fit == "HORIZONTAL"
        # Any axis gives the same frustum once extents are fitted; pick the fitted one.
        fov_axis, ext = ("x", ex) if horizontal else ("y", ey)
        d = {"type": "perspective", "fov_axis": fov_axis,
             "fov": math.degrees(2.0 * math.atan(ext / 2.0)),
             "principal_point_offset_x": camera.shift_x * s / ex,
             "principal_point_offset_y": -camera.shift_y * s / ey,
             "near_clip": float(max(camera.clip_start, 1e-6)),
             "far_clip": float(camera.clip_end),
             "to_world": _matrix(wfc @ ROT_Y_180)}
        if camera.clip_start <= 0:
            notes.append("camera: clip_start 0 raised to 1e-6 (Mitsuba needs near_clip > 0)")
    elif isinstance(camera, OrthographicCamera):
        ex, ey = camera.extents()
        # Mitsuba's orthographic film spans local x in [-1, 1], y in [-1/a, 1/a], a = W/H.
        shift = np.eye(4)
        shift[:3, 3] = [camera.shift_x * camera.ortho_scale, camera.shift_y * camera.ortho_scale, 0]
        scale = np.diag([ex / 2.0, ey * (W / H) / 2.0, 1.0, 1.0])
        d = {"type": "orthographic", "near_clip": float(max(camera.clip_start, 1e-6)),
             "far_clip": float(camera.clip_end), "to_world": _matrix(wfc @ shift @ ROT_Y_180 @ scale)}
    elif isinstance(camera, PanoramicCamera):
        raise NotImplementedError("panoramic cameras have no Mitsuba 3 sensor in this harness")
    else:
        raise TypeError(f"unknown camera type {type(camera).__name__}")
    d["film"] = film
    d["sampler"] = {"type": "independent", "sample_count": 1}
    return d, notes


def _bsdf(scene: Scene, m: int) -> dict:
    mats = scene.materials
    kind, color = int(mats.kind[m]), mats.color[m]
    if kind == MAT_CONDUCTOR:
        return {"type": "conductor", "material": "none", "specular_reflectance": _rgb(color)}
    if kind == MAT_DIELECTRIC:
        return {"type": "dielectric", "int_ior": float(mats.ior[m]), "ext_ior": 1.0,
                "specular_transmittance": _rgb(color)}
    return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": _rgb(color)}}


def _emitter(scene: Scene, m: int) -> dict | None:
    e = scene.materials.emission[m]
    return {"type": "area", "radiance": _rgb(e)} if np.any(e > 0) else None


def _mesh(mi, name: str, positions: np.ndarray, normals: np.ndarray | None, bsdf, emitter):
    """An unwelded Mitsuba mesh: positions (T,3,3), normals (T,3,3) or None."""
    T = positions.shape[0]
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    if emitter is not None:
        props["emitter"] = mi.load_dict(emitter)
    mesh = mi.Mesh(name, 3 * T, T, props=props, has_vertex_normals=normals is not None)
    params = mi.traverse(mesh)
    # The buffers' own types: mi.Float/UInt32 (llvm) or dynamic scalar arrays (scalar_rgb).
    tf, tu = type(params["vertex_positions"]), type(params["faces"])
    params["vertex_positions"] = tf(np.ascontiguousarray(positions, np.float32).ravel())
    params["faces"] = tu(np.arange(3 * T, dtype=np.uint32))
    if normals is not None:
        params["vertex_normals"] = tf(np.ascontiguousarray(normals, np.float32).ravel())
    params.update()
    return mesh


def _scene_extent(scene: Scene, camera) -> float:
    lo, hi = scene.bounds()
    pts = [camera.position]
    if np.all(np.isfinite(lo)):
        pts += [lo, hi]
    if scene.num_planes:
        pts += list(scene.plane_point)
    pts = np.array(pts)
    return float(max(np.abs(pts).max(), np.ptp(pts, axis=0).max(), 1.0))


def plane_rings(point, normal, camera, radius: float, segments: int = 48,
                growth: float = 1.15) -> np.ndarray:
    """(T,3,3) triangles tiling the disk of ``radius`` on a plane, centred at the camera's foot
    point, with rings whose width grows geometrically (counter-clockwise around ``normal``)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    cam = np.asarray(camera.position, float)
    h = float(np.dot(cam - point, n))
    c = cam - h * n
    fr = _frame_from_normal(n)
    t, b = fr[:, 0], fr[:, 1]
    r = [0.0, max(abs(h), 1e-3 * radius, 1e-6) * 0.25]
    while r[-1] < radius:
        r.append(r[-1] * growth)
    ang = 2 * np.pi * np.arange(segments + 1) / segments
    ring = lambda rad: c + rad * (np.cos(ang)[:, None] * t + np.sin(ang)[:, None] * b)
    tris = []
    inner = ring(r[1])
    tris += [np.stack([np.broadcast_to(c, (segments, 3)), inner[:-1], inner[1:]], 1)]
    for r0, r1 in zip(r[1:-1], r[2:]):
        a, bb = ring(r0), ring(r1)
        tris.append(np.stack([a[:-1], bb[:-1], bb[1:]], 1))
        tris.append(np.stack([a[:-1], bb[1:], a[1:]], 1))
    return np.concatenate(tris)


def convert(scene: Scene, camera, plane_half_size: float | None = None) -> MitsubaScene:
    mi, _ = import_mitsuba()
    notes: list[str] = []
    sensor, cam_notes = sensor_dict(camera)
    notes += cam_notes
    geo: dict = {"type": "scene", "sensor": sensor}
    info: dict = {}
    mats = scene.materials
    for m in range(len(mats)):
        if np.any(mats.phong[m] > 0) and mats.kind[m] == MAT_DIFFUSE:
            notes.append(f"material '{mats.names[m]}': Blinn-Phong highlight has no Mitsuba BSDF; "
                         "the Whitted integrator adds it analytically (not cross-checked)")
        if np.any(mats.emission[m] > 0):
            notes.append(f"material '{mats.names[m]}': emission is two-sided in raycast_core, "
                         "Mitsuba's area emitter one-sided; the integrator evaluates it facing wi")
    if np.any(scene.object_visibility != VIS_ALL):
        bad = [scene.object_names[i] for i in np.nonzero(scene.object_visibility != VIS_ALL)[0]]
        notes.append(f"objects {bad}: per-ray-kind visibility has no Mitsuba equivalent "
                     "(they are visible to every ray in Mitsuba)")
    # --- meshes: one Mitsuba mesh per (object, material) --------------------------------------
    if scene.num_triangles:
        tri_pos = scene.positions[scene.triangles]                   # (T,3,3)
        p0, p1, p2 = tri_pos[:, 0], tri_pos[:, 1], tri_pos[:, 2]
        ng = np.cross(p1 - p0, p2 - p0)
        ng /= np.linalg.norm(ng, axis=1, keepdims=True)
        keys = np.stack([scene.tri_object, scene.tri_material], 1)
        for obj, m in np.unique(keys, axis=0):
            sel = (scene.tri_object == obj) & (scene.tri_material == m)
            cn = scene.corner_normals[sel].astype(np.float64)
            flat = np.all(np.abs(cn - ng[sel][:, None, :]) < 1e-6)
            name = f"mesh_{obj}_{m}"
            geo[name] = _mesh(mi, name, tri_pos[sel], None if flat else cn, _bsdf(scene, m),
                              _emitter(scene, m))
            info[name] = (int(obj), int(m))
    for k in range(scene.num_spheres):
        m = int(scene.sphere_material[k])
        d = {"type": "sphere", "center": scene.sphere_center[k].tolist(),
             "radius": float(scene.sphere_radius[k]), "bsdf": _bsdf(scene, m)}
        if _emitter(scene, m):
            d["emitter"] = _emitter(scene, m)
        geo[f"sphere_{k}"] = d
        info[f"sphere_{k}"] = (int(scene.sphere_object[k]), m)
    if scene.num_planes:
        notes.append("planes: infinite planes become ring meshes around the camera's foot point "
                     "(tiles grow with distance, so float32 hit points keep ~1e-7 relative "
                     "accuracy; a single huge rectangle loses ~1e-7 x its size)")
    for k in range(scene.num_planes):
        m = int(scene.plane_material[k])
        tri = plane_rings(scene.plane_point[k], scene.plane_normal[k], camera,
                          plane_half_size or 2.0 * (camera.clip_end + _scene_extent(scene, camera)))
        name = f"plane_{k}"
        geo[name] = _mesh(mi, name, tri, None, _bsdf(scene, m), _emitter(scene, m))
        info[name] = (int(scene.plane_object[k]), m)
    # --- lights -------------------------------------------------------------------------------
    lt = scene.lights
    light_ids, area = [], []
    full = dict(geo)
    for l in range(len(lt)):
        lid = f"light_{l}"
        light_ids.append(lid)
        kind, pos, direc = int(lt.kind[l]), lt.position[l], lt.direction[l]
        if kind == LIGHT_POINT:
            geo[lid] = {"type": "point", "position": pos.tolist(), "intensity": _rgb(lt.radiance[l])}
        elif kind == LIGHT_SPOT:
            cutoff = math.acos(float(np.clip(lt.spot_cos_half[l], -1.0, 1.0)))
            blend = float(lt.spot_blend[l])
            cos_full = lt.spot_cos_half[l] + (1.0 - lt.spot_cos_half[l]) * blend
            beam = math.acos(float(np.clip(cos_full, -1.0, 1.0)))
            if blend > 0:
                notes.append(f"light '{lt.names[l]}': spot blend {blend:g}: Mitsuba's falloff is "
                             "linear in angle from beam_width (where our smoothstep reaches 1) to "
                             "the cutoff; pixels lit by the ramp differ")
            if cutoff >= math.pi / 2:
                notes.append(f"light '{lt.names[l]}': spot cone >= 180 deg is clamped by Mitsuba")
            up = [0, 0, 1] if abs(direc[2]) < 0.9 else [0, 1, 0]
            geo[lid] = {"type": "spot", "intensity": _rgb(lt.radiance[l]),
                        "cutoff_angle": math.degrees(cutoff),
                        "beam_width": math.degrees(min(beam, cutoff)),
                        "to_world": mi.ScalarTransform4f().look_at(
                            origin=pos.tolist(), target=(pos + direc).tolist(), up=up)}
        elif kind == LIGHT_SUN:
            geo[lid] = {"type": "directional", "direction": direc.tolist(),
                        "irradiance": _rgb(lt.radiance[l])}
        else:
            u, v = lt.u[l], lt.v[l]
            n = np.cross(u, v)
            M = np.eye(4)
            M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = u, v, n / np.linalg.norm(n), pos
            shape = {"type": "rectangle" if kind == LIGHT_AREA_RECT else "disk",
                     "to_world": _matrix(M), "flip_normals": bool(np.dot(n, direc) < 0),
                     "bsdf": {"type": "diffuse", "reflectance": _rgb([0, 0, 0])},
                     "emitter": {"type": "area", "radiance": _rgb(lt.radiance[l])}}
            area.append((l, {"type": "scene", lid: shape}))
            full[lid] = shape
            continue
        full[lid] = geo[lid]
        if not lt.cast_shadow[l]:
            notes.append(f"light '{lt.names[l]}': shadow switch off has no Mitsuba equivalent; "
                         "the Whitted integrator skips its shadow rays")
    if np.any(scene.world_color > 0):
        geo["world"] = full["world"] = {"type": "constant", "radiance": _rgb(scene.world_color)}
    return MitsubaScene(geo, area, full, info, light_ids, notes)
