"""The one place that reads Blender data: evaluated depsgraph -> raycast_core inputs.

``export_scene(depsgraph, scene=None, camera_override=None, backend_override=None,
max_area_samples=None) -> ExportResult`` with
* ``scene``     raycast_core.Scene (triangles, analytic spheres, lights, materials, world)
* ``camera``    raycast_core camera for the FULL frame (see ``camera.crop_camera`` for borders)
* ``settings``  raycast_core.RenderSettings from ``scene.whitted`` and ``scene.render``
* ``warnings``  list[str]: everything approximated or dropped, by object/material/light name
* ``stats``     dict: counts (objects, instances, mesh reads, cache hits) and seconds

Raises ``ExportError`` (a clear, user-facing message) for scenes we cannot render: no camera,
nothing renderable, NaN geometry, invalid camera. Objects come from
``depsgraph.object_instances`` (so collection instances, particles and geometry-nodes instances
are included), read per instance by ``instances.read_instances`` (which the viewport's
incremental sync uses too); the same mesh is read once (``mesh.MeshCache``).
``max_area_samples`` caps the area lights' shadow samples per axis (previews use 2).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from raycast_core import RenderSettings, SceneBuilder, SceneError
from raycast_core.camera import CameraError

from .camera import _matrix, camera_from_object, resolution, crop_camera, border_pixels  # noqa: F401
from .instances import (GEOMETRY_TYPES, SPHERE_PROP, InstanceRecord, read_instances,  # noqa: F401
                        rendered_instances)
from .materials import MaterialExporter
from .mesh import MeshCache, to_world
from .world import world_color


class ExportError(RuntimeError):
    """A scene that cannot be rendered; the message is shown in Blender's report."""


@dataclass
class ExportResult:
    scene: object
    camera: object
    settings: RenderSettings
    warnings: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)


def render_settings_from_scene(scene, backend_override=None) -> RenderSettings:
    """scene.whitted (our PropertyGroup; defaults if the add-on's props are missing) -> settings."""
    p = getattr(scene, "whitted", None)
    kw = {}
    if p is not None:
        for name in ("samples", "pixel_filter", "max_depth", "precision", "render_space", "triangle_test",
                     "sphere_test", "offset", "shadows", "reflection", "refraction",
                     "supersampling", "threads", "tile_size", "backend"):
            kw[name] = getattr(p, name)
        kw["fixed_epsilon"] = float(p.fixed_epsilon)
    kw["transparent_film"] = bool(scene.render.film_transparent)
    kw["filter_width"] = float(getattr(scene.render, "filter_size", 1.5)) or 1.5
    if backend_override:
        kw["backend"] = backend_override
    return RenderSettings(**kw)


def area_light_samples(scene, max_area_samples=None) -> int:
    """Samples per axis of area lights (``scene.whitted.area_samples``; 4 without our props),
    at most ``max_area_samples`` when given (previews)."""
    n = int(getattr(getattr(scene, "whitted", None), "area_samples", 4))
    return n if max_area_samples is None else min(n, int(max_area_samples))


def export_scene(depsgraph, scene=None, camera_override=None, backend_override=None,
                 max_area_samples=None):
    t0 = time.perf_counter()
    scene = scene or depsgraph.scene
    warnings: list[str] = []
    version = tuple(__import__("bpy").app.version)
    try:
        settings = render_settings_from_scene(scene, backend_override)
    except ValueError as e:
        raise ExportError(f"invalid render settings: {e}") from e
    area_samples = area_light_samples(scene, max_area_samples)

    cam_obj = camera_override or scene.camera
    if cam_obj is None:
        raise ExportError(f"scene '{scene.name}' has no active camera: set Scene > Camera")
    cam_eval = cam_obj.evaluated_get(depsgraph) if not cam_obj.is_evaluated else cam_obj
    try:
        camera, cw = camera_from_object(cam_eval, scene.render)
    except CameraError as e:
        raise ExportError(f"camera '{cam_obj.name}': {e}") from e
    warnings += cw

    builder = SceneBuilder(degenerate="drop")
    mats = MaterialExporter(builder, warnings)
    cache = MeshCache()
    wc, ww = world_color(scene.world)
    warnings += ww
    builder.set_world(wc)
    n_inst = n_obj = n_spheres = n_lights = 0
    try:
        for rec in read_instances(depsgraph):
            if rec.kind == "light":
                light, lw = rec.read_light(version, area_samples)
                warnings += lw
                builder.add_light(light)
                n_lights += 1
                continue
            slot_ids = np.array([mats.index(mt) for mt in rec.slot_materials()], np.int32)
            oid = builder.add_object(rec.name, rec.visibility, rec.pass_index)
            n_inst += int(rec.is_instance)
            n_obj += 1
            if rec.kind == "sphere":
                c, r, sw = rec.read_sphere()
                if sw:
                    warnings.append(sw)
                builder.add_sphere(c, r, int(slot_ids[0]), oid, name=rec.name)
                n_spheres += 1
                continue
            arrays = rec.read_mesh(cache)
            if arrays is None or len(arrays.triangles) == 0:
                continue
            pos, tris, cn = to_world(arrays, rec.matrix)
            mat = slot_ids[np.clip(arrays.slot, 0, len(slot_ids) - 1)]
            builder.add_mesh(pos, tris, mat, oid, corner_normals=cn, name=rec.name)
        t1 = time.perf_counter()
        built = builder.build()
    except SceneError as e:
        raise ExportError(str(e)) from e
    except ValueError as e:
        raise ExportError(str(e)) from e
    if built.num_primitives == 0:
        raise ExportError(f"scene '{scene.name}' has nothing to render: no visible mesh or "
                          "sphere objects")
    if len(built.lights) == 0 and not np.any(built.materials.emission > 0):
        warnings.append("the scene has no lights: only emission and the world colour will show")
    warnings += list(built.warnings)
    stats = dict(objects=n_obj, instances=n_inst, spheres=n_spheres, lights=n_lights,
                 triangles=built.num_triangles, mesh_reads=cache.reads, mesh_cache_hits=cache.hits,
                 mesh_read_s=cache.read_seconds, collect_s=t1 - t0,
                 build_s=time.perf_counter() - t1, total_s=time.perf_counter() - t0)
    return ExportResult(built, camera, settings, warnings, stats)
