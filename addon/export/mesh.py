"""Mesh export: evaluated Blender objects -> triangle arrays (no per-vertex Python loops).

Inputs: an evaluated object (mesh, or anything ``to_mesh()`` converts: curves, text, metaballs)
and its world matrix. Outputs: ``MeshArrays`` in object space (cached per evaluated mesh, so
instances and linked duplicates are read once), transformed to world space by ``to_world``.

Reading (bpy 5.0.1 and 3.4.1, both via ``foreach_get``):
* positions ``vertices.co`` (V,3); ``calc_loop_triangles()``; ``loop_triangles`` ``vertices``
  (T,3), ``loops`` (T,3), ``material_index`` (T,), ``use_smooth`` (T,);
* corner normals: ``mesh.corner_normals[].vector`` (4.1+), or ``calc_normals_split()`` then
  ``loops[].normal`` (3.x). Flat triangles get their own geometric normal (what Cycles uses).

World transform: p' = M p + t in float64; normals n' = M^-T n (row form n @ M^-1), so
non-uniform scale keeps them perpendicular. A mirroring matrix (det < 0) flips the winding so
counter-clockwise stays the front side. Both products are ``raycast_core.matrix3.rows_times``,
not ``@``: an OpenBLAS call would leave its worker threads spinning on the second core into the
render that follows (matrix3.py).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from raycast_core.matrix3 import rows_times


@dataclass
class MeshArrays:
    positions: np.ndarray        # (V,3) f64, object space
    triangles: np.ndarray        # (T,3) i32
    slot: np.ndarray             # (T,) i32 material slot per triangle
    corner_normals: np.ndarray | None   # (T,3,3) f32 object space, None if all flat
    smooth: np.ndarray           # (T,) bool


def _get(collection, attr, n, width, dtype):
    out = np.empty(n * width, dtype=dtype)
    collection.foreach_get(attr, out)
    return out.reshape(n, width) if width > 1 else out


def read_mesh(mesh) -> MeshArrays:
    """Reads a bpy Mesh (already evaluated) into object-space arrays."""
    nv = len(mesh.vertices)
    positions = _get(mesh.vertices, "co", nv, 3, np.float32).astype(np.float64)
    mesh.calc_loop_triangles()
    lt = mesh.loop_triangles
    nt = len(lt)
    tris = _get(lt, "vertices", nt, 3, np.int32)
    slot = _get(lt, "material_index", nt, 1, np.int32)
    smooth = _get(lt, "use_smooth", nt, 1, bool)
    corner = None
    if nt and smooth.any():
        loops = _get(lt, "loops", nt, 3, np.int32)
        nl = len(mesh.loops)
        if hasattr(mesh, "corner_normals"):            # Blender 4.1+
            ln = _get(mesh.corner_normals, "vector", len(mesh.corner_normals), 3, np.float32)
        else:                                          # Blender 3.x / 4.0
            mesh.calc_normals_split()
            ln = _get(mesh.loops, "normal", nl, 3, np.float32)
        corner = ln[loops]                             # (T,3,3)
    return MeshArrays(positions, tris, slot, corner, smooth)


def read_object_mesh(ob) -> MeshArrays | None:
    """An evaluated object's mesh (``to_mesh()``: meshes, curves, text, metaballs) -> arrays."""
    mesh = ob.to_mesh()
    try:
        return read_mesh(mesh) if mesh is not None else None
    finally:
        ob.to_mesh_clear()


def to_world(arrays: MeshArrays, matrix: np.ndarray):
    """(positions (V,3) f64, triangles (T,3) i32, corner_normals (T,3,3) or None) in world space."""
    m3 = matrix[:3, :3]
    pos = rows_times(arrays.positions, m3.T) + matrix[:3, 3]
    tris = arrays.triangles
    cn = arrays.corner_normals
    mirrored = np.linalg.det(m3) < 0
    if mirrored:
        tris = tris[:, [0, 2, 1]]
        if cn is not None:
            cn = cn[:, [0, 2, 1], :]
    if cn is not None:
        try:
            inv = np.linalg.inv(m3)
        except np.linalg.LinAlgError:
            inv = np.linalg.pinv(m3)
        cn = rows_times(cn.reshape(-1, 3), inv).reshape(-1, 3, 3)
        flat = ~arrays.smooth
        if flat.any():
            p0, p1, p2 = (pos[tris[flat, k]] for k in range(3))
            ng = np.cross(p1 - p0, p2 - p0)
            cn[flat] = ng[:, None, :]                  # builder normalises; zero area is dropped
    return pos, tris, cn


class MeshCache:
    """Object-space arrays keyed by the evaluated mesh, so shared meshes are read once."""

    def __init__(self):
        self._cache: dict = {}
        self.reads = 0
        self.hits = 0
        self.read_seconds = 0.0

    @staticmethod
    def key(ob):
        data = getattr(ob, "data", None)
        if ob.type == "MESH" and data is not None and not ob.modifiers:
            return ("mesh", data.as_pointer())
        return ("object", ob.as_pointer())

    def get(self, ob) -> MeshArrays | None:
        k = self.key(ob)
        if k in self._cache:
            self.hits += 1
            return self._cache[k]
        t0 = time.perf_counter()
        arrays = read_object_mesh(ob)
        self.read_seconds += time.perf_counter() - t0
        self.reads += 1
        self._cache[k] = arrays
        return arrays


def sphere_from_object(ob, matrix: np.ndarray):
    """Analytic sphere (centre (3,), radius, warning or None) from the object's bounding box.

    Local centre c = mid-point of ``bound_box``; local radius r = half the largest extent;
    world centre M c + t, world radius r * mean axis scale (warned if the scale is not uniform).
    """
    bb = np.array([list(v) for v in ob.bound_box], dtype=np.float64)
    lo, hi = bb.min(0), bb.max(0)
    c = 0.5 * (lo + hi)
    r = 0.5 * float(np.max(hi - lo))
    scale = np.linalg.norm(matrix[:3, :3], axis=0)
    warning = None
    if scale.max() - scale.min() > 1e-6 * scale.max():
        warning = (f"object '{ob.name}': non-uniform scale {np.round(scale, 4).tolist()} on an "
                   "analytic sphere; using the mean scale")
    return matrix[:3, :3] @ c + matrix[:3, 3], r * float(scale.mean()), warning
