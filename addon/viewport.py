"""Interactive Rendered viewport: incremental export, the viewport camera, progressive rendering.

bpy-light on purpose: nothing here imports ``bpy`` or ``gpu``; the functions take the objects
Blender passes (depsgraph, RegionView3D matrices) duck-typed, so background-mode tests drive them.

* ``records_from_updates(depsgraph.updates) -> [UpdateRecord]``: what Blender says changed.
* ``ViewportSession.sync(depsgraph, records)``: decides what to re-export and keeps the cached
  object-space arrays of untouched meshes; all reading goes through addon/export
  (``export.read_instances``: one plain record per instance, mesh/light/sphere/material data read
  on demand, the same reader ``export_scene`` uses); ``session.log`` (``SyncLog``) says what was re-exported
  (mesh reads, re-transformed objects, converted materials, lights, world, added/removed).
  ``session.snapshot()`` -> ``Snapshot`` (immutable), ``build_scene(snapshot)`` -> raycast_core
  ``Scene`` (pure NumPy, run on the worker thread; cached per snapshot).
* ``camera_from_view(view_matrix, window_matrix, is_perspective, w, h)``: a raycast_core camera
  with the rays of the viewport's projection (perspective, orthographic, camera view with zoom
  and offset alike: they are all in ``window_matrix``).
* ``ProgressiveRender`` (``progressive.py``, re-exported here): a worker thread renders 1/8, 1/2,
  full resolution, then 4, 16, ... up to the scene's samples; each pass becomes ``latest``.

A new tracer is built for every pass, because a Scene's arrays (materials included) go into the
tracer at construction. ``ProgressiveRender`` keeps the last (two-level) tracer and passes it to
``raycast_core.render(reuse=...)``. The next tracer then shares the bottom-level BVHs of every
object whose world-space triangles/spheres are bit-identical and rebuilds only the others. After
moving suzanne.blend's floor, the tracer build takes about 0.5 ms, against 5.5 ms for a full
rebuild (tests/blender/test_viewport_reuse.py prints this). Materials, lights and world always
come from the new scene.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from raycast_core import Material, OrthographicCamera, PerspectiveCamera, SceneBuilder

from .export import area_light_samples, read_instances, render_settings_from_scene
from .export.mesh import to_world
from .export.world import world_color
from .progressive import Frame, ProgressiveRender, plan_passes  # noqa: F401  (re-exported)

EMBEDDED_TREES = ("Shader Nodetree",)       # a material's or world's own tree (not a group)


@dataclass(frozen=True)
class UpdateRecord:
    kind: str           # ID.id_type: OBJECT, MESH, MATERIAL, LIGHT, WORLD, SCENE, NODETREE, ...
    name: str
    transform: bool = False
    geometry: bool = False
    shading: bool = False


def records_from_updates(updates) -> list:
    out = []
    for u in updates:
        idb = u.id
        orig = getattr(idb, "original", None) or idb
        out.append(UpdateRecord(getattr(idb, "id_type", type(idb).__name__.upper()),
                                getattr(orig, "name_full", orig.name), bool(u.is_updated_transform),
                                bool(u.is_updated_geometry), bool(u.is_updated_shading)))
    return out


@dataclass
class SyncLog:
    full: bool = False
    mesh_reads: set = field(default_factory=set)     # object names whose geometry was read
    transforms: set = field(default_factory=set)     # instances that moved (re-transformed)
    materials: set = field(default_factory=set)      # materials converted
    lights: set = field(default_factory=set)         # lights re-exported
    world: bool = False
    settings: bool = False
    added: set = field(default_factory=set)
    removed: set = field(default_factory=set)

    @property
    def changed(self) -> bool:
        return bool(self.full or self.mesh_reads or self.transforms or self.materials or
                    self.lights or self.world or self.settings or self.added or self.removed)

    def as_dict(self) -> dict:
        return {k: sorted(v) if isinstance(v, set) else v for k, v in vars(self).items()}


@dataclass(frozen=True)
class _Entry:
    name: str                    # "Obj" or "Parent/Obj" for instances
    ob_name: str
    kind: str                    # mesh | sphere | light
    matrix: np.ndarray
    mesh_key: tuple = None
    arrays: object = None        # MeshArrays (object space, shared by instances)
    slots: tuple = ()            # material names (None = default)
    visibility: int = 15
    pass_index: int = 0
    light: object = None
    sphere: tuple = None
    warnings: tuple = ()
    world_cache: dict = field(default_factory=dict, compare=False)   # filled by build_scene


@dataclass(frozen=True)
class Snapshot:
    serial: int
    entries: tuple
    materials: dict
    world: tuple
    settings: object
    warnings: tuple


class ViewportSession:
    """Cached export state of one viewport; ``sync`` applies Blender's update records."""

    def __init__(self, version=(5, 0, 0), backend_override=None):
        self.version = tuple(version)
        self.backend_override = backend_override
        self._entries: dict = {}
        self._arrays: dict = {}          # mesh key -> MeshArrays
        self._materials: dict = {}       # material name -> (Material, warnings)
        self._world = None
        self._settings = None
        self._serial = 0
        self._built = (None, None)       # (serial, Scene)
        self._lock = threading.Lock()
        self.log = SyncLog(full=True)

    @property
    def serial(self) -> int:
        """Increases with every sync that changed something."""
        return self._serial

    def sync(self, depsgraph, records=(), scene=None) -> SyncLog:
        scene = scene or depsgraph.scene
        full = self._settings is None
        log = SyncLog(full=full)
        if full:
            self._entries.clear(), self._arrays.clear(), self._materials.clear()
        dirty_obs, dirty_light_data = set(), set()
        world_dirty = full
        for r in records:
            if r.kind == "MATERIAL":
                self._materials.pop(r.name, None)
            elif r.kind == "NODETREE" and r.name not in EMBEDDED_TREES:
                self._materials.clear()                 # a node group: any material may use it
                world_dirty = True
            elif r.kind == "MESH" and r.geometry:
                self._arrays.pop(("mesh", r.name), None)
            elif r.kind == "OBJECT" and r.geometry:
                dirty_obs.add(r.name)
                self._arrays.pop(("object", r.name), None)
                for e in self._entries.values():
                    if e.ob_name == r.name and e.mesh_key is not None:
                        self._arrays.pop(e.mesh_key, None)
            elif r.kind == "LIGHT":
                dirty_light_data.add(r.name)
            elif r.kind == "WORLD":
                world_dirty = True
        settings = render_settings_from_scene(scene, self.backend_override)
        log.settings = not full and settings != self._settings
        self._settings = settings
        area_samples = area_light_samples(scene)
        if world_dirty or scene.world is None or self._world is None:
            wc = world_color(scene.world)
            log.world = not full and (world_dirty or wc[0] != self._world[0])
            self._world = (tuple(wc[0]), tuple(wc[1]))
        seen = set()
        for rec in read_instances(depsgraph):
            key, name, oname, m = rec.key, rec.name, rec.ob_name, rec.matrix
            seen.add(key)
            old = self._entries.get(key)
            new = old is None
            moved = not new and not np.array_equal(old.matrix, m)
            if new and not full:
                log.added.add(name)
            if rec.kind == "light":
                if new or moved or oname in dirty_obs or rec.data_name in dirty_light_data:
                    light, lw = rec.read_light(self.version, area_samples)
                    self._entries[key] = _Entry(name, oname, "light", m, light=light,
                                                warnings=tuple(lw))
                    if not full:
                        log.lights.add(name)
                continue
            slots = rec.slots
            for i, mname in enumerate(slots):
                if mname is not None and mname not in self._materials:
                    mat, mw = rec.read_material(i)
                    self._materials[mname] = (mat, tuple(mw))
                    log.materials.add(mname)
            vis, pidx = rec.visibility, rec.pass_index
            same = (old is not None and not moved and old.slots == slots and
                    old.visibility == vis and old.pass_index == pidx)
            if rec.kind == "sphere":
                if same and old.kind == "sphere" and oname not in dirty_obs:
                    continue                             # untouched: keep the entry as it is
                if new or moved or oname in dirty_obs or old.kind != "sphere":
                    c, r, sw = rec.read_sphere()
                    sphere, warnings = (c, r), ((sw,) if sw else ())
                    if moved:
                        log.transforms.add(name)
                else:
                    sphere, warnings = old.sphere, old.warnings
                self._entries[key] = _Entry(name, oname, "sphere", m, slots=slots, visibility=vis,
                                            pass_index=pidx, sphere=sphere, warnings=warnings)
                continue
            mk = rec.mesh_key
            if mk not in self._arrays:
                self._arrays[mk] = rec.read_mesh()
                if not full:
                    log.mesh_reads.add(oname)
            arrays = self._arrays[mk]
            if moved:
                log.transforms.add(name)
            if same and old.kind == "mesh" and old.arrays is arrays:
                continue                                 # untouched: world arrays stay cached
            keep = old if (old is not None and not moved and old.arrays is arrays) else None
            self._entries[key] = _Entry(name, oname, "mesh", m, mesh_key=mk, arrays=arrays,
                                        slots=slots, visibility=vis, pass_index=pidx,
                                        world_cache=keep.world_cache if keep else {})
        for key in [k for k in self._entries if k not in seen]:
            log.removed.add(self._entries.pop(key).name)
        used = {e.mesh_key for e in self._entries.values()}
        for k in [k for k in self._arrays if k not in used]:
            del self._arrays[k]
        if log.changed:
            self._serial += 1
        self.log = log
        return log

    def snapshot(self) -> Snapshot:
        mats = {k: v[0] for k, v in self._materials.items()}
        warnings = list(self._world[1])
        for v in self._materials.values():
            warnings += v[1]
        for e in self._entries.values():
            warnings += e.warnings
        return Snapshot(self._serial, tuple(self._entries.values()), mats, self._world[0],
                        self._settings, tuple(warnings))

    def scene_for(self, snap: Snapshot):
        """The built Scene of a snapshot (built once; called from the worker thread)."""
        with self._lock:
            serial, built = self._built
            if serial == snap.serial and built is not None:
                return built
        built = build_scene(snap)
        with self._lock:
            if self._built[0] is None or self._built[0] <= snap.serial:
                self._built = (snap.serial, built)
        return built


def build_scene(snap: Snapshot):
    """Snapshot -> raycast_core Scene (pure NumPy; world-space arrays cached per entry)."""
    b = SceneBuilder(degenerate="drop")
    b.set_world(snap.world)
    index: dict = {}

    def mat(name):
        if name not in index:
            m = snap.materials.get(name) if name is not None else None
            index[name] = b.add_material(m if m is not None else Material("(default)"))
        return index[name]

    for e in snap.entries:
        if e.kind == "light":
            b.add_light(e.light)
            continue
        slot_ids = np.array([mat(s) for s in e.slots], np.int32)
        oid = b.add_object(e.name, e.visibility, e.pass_index)
        if e.kind == "sphere":
            b.add_sphere(e.sphere[0], e.sphere[1], int(slot_ids[0]), oid, name=e.name)
            continue
        a = e.arrays
        if a is None or len(a.triangles) == 0:
            continue
        if "world" not in e.world_cache:
            e.world_cache["world"] = to_world(a, e.matrix)
        pos, tris, cn = e.world_cache["world"]
        b.add_mesh(pos, tris, slot_ids[np.clip(a.slot, 0, len(slot_ids) - 1)], oid,
                   corner_normals=cn, name=e.name)
    return b.build()


# -- the viewport camera -----------------------------------------------------------------------
def camera_from_view(view_matrix, window_matrix, is_perspective, width, height):
    """A raycast_core camera whose pixel rays are those of OpenGL's (window @ view) projection.

    Perspective: at distance 1 the image spans x in [(-1 + P02)/P00, (1 + P02)/P00], so the
    extent is 2/P00 and the centre P02/P00 (a shift of P02/2 in units of the horizontal extent);
    y likewise with P11, P12. Near/far: n = P23/(P22 - 1), f = P23/(P22 + 1).
    Orthographic: x = (x_ndc - P03)/P00, extent 2/P00, centre -P03/P00; n = (P23 + 1)/P22,
    f = (P23 - 1)/P22. Blender's ortho views have a negative near plane (they see behind the view
    point), so the origin is moved back by -n and clip_start becomes 0.
    """
    V = np.asarray(view_matrix, np.float64)
    P = np.asarray(window_matrix, np.float64)
    wfc = np.linalg.inv(V)
    w, h = int(width), int(height)
    if is_perspective:
        ex = 2.0 / P[0, 0]
        cx, cy = P[0, 2] / P[0, 0], P[1, 2] / P[1, 1]
        near, far = P[2, 3] / (P[2, 2] - 1.0), P[2, 3] / (P[2, 2] + 1.0)
        return PerspectiveCamera(world_from_camera=wfc, width=w, height=h, lens=1.0,
                                 sensor_width=ex, sensor_height=ex * h / w,
                                 sensor_fit="HORIZONTAL", shift_x=cx / ex, shift_y=cy / ex,
                                 clip_start=float(max(near, 0.0)), clip_end=float(far))
    ex = 2.0 / P[0, 0]
    cx, cy = -P[0, 3] / P[0, 0], -P[1, 3] / P[1, 1]
    near, far = (P[2, 3] + 1.0) / P[2, 2], (P[2, 3] - 1.0) / P[2, 2]
    if near < 0:                                     # step back along the view's +Z
        wfc = wfc.copy()
        wfc[:3, 3] += wfc[:3, 2] / np.linalg.norm(wfc[:3, 2]) * (-near)
        near, far = 0.0, far - near
    return OrthographicCamera(world_from_camera=wfc, width=w, height=h, ortho_scale=ex,
                              sensor_fit="HORIZONTAL", shift_x=cx / ex, shift_y=cy / ex,
                              clip_start=float(near), clip_end=float(far))
