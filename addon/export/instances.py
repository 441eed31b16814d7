"""Per-instance reading: ``depsgraph.object_instances`` -> plain ``InstanceRecord``s.

Input: an evaluated depsgraph. Output: ``read_instances(depsgraph)`` yields one
``InstanceRecord`` per rendered light or geometry instance (instances, and objects that show
themselves and are not hidden from render), with what the final export and the viewport's
incremental sync both need, read once here:

* ``key``        stable across depsgraph evaluations: (parent name, object name, persistent id),
                 made unique within one call (the same persistent id twice keeps both);
* ``name``       display name, ``"Obj"`` or ``"Parent/Obj"`` for instances;
* ``ob_name``    the original object's ``name_full`` (what ``depsgraph.updates`` name);
* ``data_name``  the original object data's ``name_full`` (light or mesh data), or None;
* ``kind``       ``"mesh"``, ``"sphere"`` (Render as analytic sphere) or ``"light"``;
* ``matrix``     (4,4) float64 world matrix (finite for geometry: NaN/Inf raises ExportError);
* ``slots``      material names per slot (None = default material; ``(None,)`` without slots);
* ``visibility`` raycast_core VIS_* bits, ``pass_index``; ``mesh_key`` (name-based cache key
                 of the object-space mesh: shared mesh data without modifiers, else the object).

and readers for the heavy data, called on demand: ``read_mesh(cache=None)`` (object-space
``MeshArrays``), ``read_sphere()``, ``read_light(version, area_samples)``,
``read_material(slot)``. Blender reuses the instance iterator's objects, so the readers (and
``slot_materials``) are valid only until the next record is yielded.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from raycast_core import VIS_CAMERA, VIS_REFLECTION, VIS_SHADOW, VIS_TRANSMISSION

from .camera import _matrix
from .lights import light_from_object
from .materials import MaterialExporter
from .mesh import read_object_mesh, sphere_from_object

GEOMETRY_TYPES = {"MESH", "CURVE", "SURFACE", "META", "FONT", "CURVES", "POINTCLOUD"}
SPHERE_PROP = ("whitted_analytic_sphere", "Render as analytic sphere")


def _visibility(ob) -> int:
    """Per-object ray visibility (Object.visible_* in 3.0+) -> raycast_core VIS_* bits."""
    vis = 0
    for attr, bit in (("visible_camera", VIS_CAMERA), ("visible_shadow", VIS_SHADOW),
                      ("visible_glossy", VIS_REFLECTION), ("visible_transmission", VIS_TRANSMISSION)):
        if getattr(ob, attr, True):
            vis |= bit
    return vis


def _is_analytic_sphere(ob) -> bool:
    orig = getattr(ob, "original", ob)
    props = getattr(orig, "whitted", None)
    if props is not None and getattr(props, "analytic_sphere", False):
        return True
    return any(bool(orig.get(k, False)) for k in SPHERE_PROP)


def _orig_name(idb) -> str:
    o = getattr(idb, "original", None) or idb
    return getattr(o, "name_full", o.name)


def mesh_key(ob) -> tuple:
    """Cache key of an object's object-space mesh, stable across depsgraph evaluations."""
    data = getattr(ob, "data", None)
    if ob.type == "MESH" and data is not None and not ob.modifiers:
        return ("mesh", _orig_name(data))
    return ("object", _orig_name(ob))


def rendered_instances(depsgraph):
    """The entries of ``depsgraph.object_instances`` a render shows: instances, and objects that
    show themselves and are not hidden from render (each valid until the next one is yielded)."""
    for inst in depsgraph.object_instances:
        if not inst.is_instance and not inst.show_self:
            continue
        if getattr(inst.object.original, "hide_render", False) and not inst.is_instance:
            continue
        yield inst


@dataclass(frozen=True)
class InstanceRecord:
    key: tuple
    name: str
    ob_name: str
    data_name: str | None
    kind: str                          # mesh | sphere | light
    matrix: np.ndarray
    is_instance: bool = False
    slots: tuple = ()
    visibility: int = 15
    pass_index: int = 0
    mesh_key: tuple | None = None
    _ob: object = field(default=None, repr=False, compare=False)   # valid until the next record

    def read_mesh(self, cache=None):
        """Object-space MeshArrays (None if the object has no mesh); through ``cache``
        (a ``mesh.MeshCache``) when given, so shared meshes are read once per export."""
        return cache.get(self._ob) if cache is not None else read_object_mesh(self._ob)

    def read_sphere(self):
        """(world centre (3,), world radius, warning or None) of an analytic sphere."""
        return sphere_from_object(self._ob, self.matrix)

    def read_light(self, version=(5, 0, 0), area_samples: int = 4):
        """(raycast_core Light, warnings)."""
        return light_from_object(self._ob, self.matrix, version, area_samples)

    def slot_materials(self) -> list:
        """The bpy materials of the slots ([None] without slots), for ``MaterialExporter``."""
        return [s.material for s in self._ob.material_slots] or [None]

    def read_material(self, slot: int):
        """(raycast_core Material, warnings) of material slot ``slot``."""
        warnings: list = []
        return MaterialExporter(None, warnings).convert(self.slot_materials()[slot]), warnings


def read_instances(depsgraph):
    """Yields an ``InstanceRecord`` per rendered light or geometry instance (see the module)."""
    from . import ExportError
    seen = set()
    for inst in rendered_instances(depsgraph):
        ob = inst.object
        if ob.type != "LIGHT" and ob.type not in GEOMETRY_TYPES:
            continue
        oname = _orig_name(ob)
        if inst.is_instance:
            parent = _orig_name(inst.parent) if inst.parent else ""
            key = (parent, oname, tuple(inst.persistent_id))
        else:
            key = ("", oname, ())
        if key in seen:                              # same persistent id twice: keep both
            key = key + (len(seen),)
        seen.add(key)
        name = f"{inst.parent.name}/{ob.name}" if inst.is_instance and inst.parent else ob.name
        data = getattr(ob, "data", None)
        m = _matrix(inst.matrix_world)
        common = dict(key=key, name=name, ob_name=oname,
                      data_name=None if data is None else _orig_name(data), matrix=m,
                      is_instance=bool(inst.is_instance), _ob=ob)
        if ob.type == "LIGHT":
            yield InstanceRecord(kind="light", **common)
            continue
        if not np.all(np.isfinite(m)):
            raise ExportError(f"object '{name}': its transform contains NaN or Inf")
        slots = tuple(None if s.material is None else s.material.name_full
                      for s in ob.material_slots) or (None,)
        sphere = _is_analytic_sphere(ob)
        yield InstanceRecord(kind="sphere" if sphere else "mesh", slots=slots,
                             visibility=_visibility(ob), pass_index=int(ob.pass_index),
                             mesh_key=None if sphere else mesh_key(ob), **common)
