"""The bpy-free scene model: validated, flattened arrays.

A ``SceneBuilder`` collects meshes, analytic spheres, infinite planes, lights and materials;
``build()`` validates everything and returns an immutable ``Scene`` whose arrays are what both
backends (the NumPy reference and the C++ ``_core``) consume.

Primitive ids are global and ordered ``[triangles | spheres | planes]``:

* ``0 <= prim_id < T``                 triangle ``prim_id``
* ``T <= prim_id < T + S``             sphere ``prim_id - T``
* ``T + S <= prim_id < T + S + P``     plane ``prim_id - T - S``
* ``-1``                               miss

Scene arrays (all C-contiguous; float arrays float64, the precision setting converts later):

==========================  =============  =========================================================
``positions``               (V, 3) f64     world-space vertex positions
``triangles``               (T, 3) i32     indices into ``positions``, counter-clockwise = front
``corner_normals``          (T, 3, 3) f32  unit shading normal per triangle corner (flat meshes get
                                           the geometric normal at each corner)
``tri_material``            (T,) i32       material index per triangle
``tri_object``              (T,) i32       object index per triangle
``sphere_center``           (S, 3) f64
``sphere_radius``           (S,) f64       > 0
``sphere_material``         (S,) i32
``sphere_object``           (S,) i32
``plane_point``             (P, 3) f64     a point on the plane
``plane_normal``            (P, 3) f64     unit normal (front side)
``plane_material``          (P,) i32
``plane_object``            (P,) i32
``object_visibility``       (O,) u8        bit flags ``VIS_*``: which ray kinds see the object
``object_pass_index``       (O,) i32       Blender's ``pass_index`` (object-index pass)
==========================  =============  =========================================================

Materials and lights are stored as arrays too (see ``MaterialTable`` and ``LightTable``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

# Ray visibility flags (per object). A query passes a mask; a hit on an object whose
# visibility & mask == 0 is ignored.
VIS_CAMERA = 1
VIS_SHADOW = 2
VIS_REFLECTION = 4
VIS_TRANSMISSION = 8
VIS_ALL = VIS_CAMERA | VIS_SHADOW | VIS_REFLECTION | VIS_TRANSMISSION

# Material kinds.
MAT_DIFFUSE = 0      # Lambert (+ optional normalised Blinn-Phong highlight)
MAT_CONDUCTOR = 1    # perfect mirror, reflectance colour `specular`
MAT_DIELECTRIC = 2   # smooth glass: Fresnel split between reflection and refraction

# Light kinds.
LIGHT_POINT = 0
LIGHT_SPOT = 1
LIGHT_SUN = 2
LIGHT_AREA_RECT = 3
LIGHT_AREA_DISK = 4

MATERIAL_KIND_NAMES = {"diffuse": MAT_DIFFUSE, "conductor": MAT_CONDUCTOR, "mirror": MAT_CONDUCTOR,
                       "metal": MAT_CONDUCTOR, "dielectric": MAT_DIELECTRIC, "glass": MAT_DIELECTRIC}


class SceneError(ValueError):
    """Raised for invalid scene input; the message says what and where."""


def _as_vec3(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,):
        raise SceneError(f"{what}: expected 3 components, got shape {np.shape(v)}")
    if not np.all(np.isfinite(a)):
        raise SceneError(f"{what}: contains NaN or Inf: {a.tolist()}")
    return a


@dataclass(frozen=True)
class Material:
    """A Whitted material. Colours are linear RGB.

    kind        'diffuse' | 'conductor' (mirror/metal) | 'dielectric' (glass)
    color       diffuse albedo (diffuse), reflectance (conductor), transmission tint (dielectric)
    ior         index of refraction (dielectric), > 0
    emission    emitted radiance W/(m^2 sr), added for every kind
    phong       Blinn-Phong highlight weight (diffuse only), 0 = none
    phong_exponent  Blinn-Phong exponent
    """
    name: str = "default"
    kind: str = "diffuse"
    color: tuple = (0.8, 0.8, 0.8)
    ior: float = 1.5
    emission: tuple = (0.0, 0.0, 0.0)
    phong: tuple = (0.0, 0.0, 0.0)
    phong_exponent: float = 50.0


@dataclass(frozen=True)
class Light:
    """A light in radiometric units (see ``units.py`` for the Blender conversions).

    kind        'point' | 'spot' | 'sun' | 'area_rect' | 'area_disk'
    position    world position (point, spot, area centre)
    direction   unit direction the light travels: spot axis, sun direction, area emitting normal
    radiance    RGB: intensity W/sr (point, spot), irradiance W/m^2 (sun), radiance W/(m^2 sr) (area)
    spot_cos_half  cos(spot_size / 2)
    spot_blend  Blender's spot_blend in [0, 1]
    u, v        area light half-extent axes (corners at position +- u +- v; disk: ellipse radii)
    cast_shadow whether shadow rays are traced for this light
    samples     area lights: shadow samples per axis (samples^2 stratified cell centres)
    """
    kind: str
    position: tuple = (0.0, 0.0, 0.0)
    direction: tuple = (0.0, 0.0, -1.0)
    radiance: tuple = (1.0, 1.0, 1.0)
    spot_cos_half: float = -1.0
    spot_blend: float = 0.0
    u: tuple = (0.5, 0.0, 0.0)
    v: tuple = (0.0, 0.5, 0.0)
    cast_shadow: bool = True
    samples: int = 4
    name: str = ""


_LIGHT_KINDS = {"point": LIGHT_POINT, "spot": LIGHT_SPOT, "sun": LIGHT_SUN,
                "area_rect": LIGHT_AREA_RECT, "area_disk": LIGHT_AREA_DISK}


@dataclass(frozen=True)
class MaterialTable:
    """Materials as arrays, (M,) or (M,3); index = material index."""
    kind: np.ndarray            # (M,) i32  MAT_*
    color: np.ndarray           # (M,3) f64
    ior: np.ndarray             # (M,) f64
    emission: np.ndarray        # (M,3) f64
    phong: np.ndarray           # (M,3) f64
    phong_exponent: np.ndarray  # (M,) f64
    names: tuple

    def __len__(self):
        return len(self.names)


@dataclass(frozen=True)
class LightTable:
    """Lights as arrays, (L,) or (L,3); index = light index."""
    kind: np.ndarray            # (L,) i32 LIGHT_*
    position: np.ndarray        # (L,3) f64
    direction: np.ndarray       # (L,3) f64 unit
    radiance: np.ndarray        # (L,3) f64
    spot_cos_half: np.ndarray   # (L,) f64
    spot_blend: np.ndarray      # (L,) f64
    u: np.ndarray               # (L,3) f64
    v: np.ndarray               # (L,3) f64
    cast_shadow: np.ndarray     # (L,) bool
    samples: np.ndarray         # (L,) i32 (per axis, area lights)
    names: tuple

    def __len__(self):
        return len(self.names)


@dataclass(frozen=True)
class Scene:
    """Immutable, validated scene arrays. Build with ``SceneBuilder``."""
    positions: np.ndarray
    triangles: np.ndarray
    corner_normals: np.ndarray
    tri_material: np.ndarray
    tri_object: np.ndarray
    sphere_center: np.ndarray
    sphere_radius: np.ndarray
    sphere_material: np.ndarray
    sphere_object: np.ndarray
    plane_point: np.ndarray
    plane_normal: np.ndarray
    plane_material: np.ndarray
    plane_object: np.ndarray
    materials: MaterialTable
    lights: LightTable
    world_color: np.ndarray                 # (3,) f64 background radiance
    object_names: tuple
    object_visibility: np.ndarray           # (O,) u8
    object_pass_index: np.ndarray           # (O,) i32
    warnings: tuple = ()                    # what validation dropped or changed, for reports

    @property
    def num_triangles(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def num_spheres(self) -> int:
        return int(self.sphere_radius.shape[0])

    @property
    def num_planes(self) -> int:
        return int(self.plane_point.shape[0])

    @property
    def num_primitives(self) -> int:
        return self.num_triangles + self.num_spheres + self.num_planes

    def prim_material(self) -> np.ndarray:
        """(T+S+P,) i32 material index of every primitive in global prim_id order."""
        return np.concatenate([self.tri_material, self.sphere_material, self.plane_material])

    def prim_object(self) -> np.ndarray:
        """(T+S+P,) i32 object index of every primitive in global prim_id order."""
        return np.concatenate([self.tri_object, self.sphere_object, self.plane_object])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World bounds of triangles and spheres (planes are unbounded and left out)."""
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        if self.num_triangles:
            # Vertices some triangle uses (a mask, O(V + T): no sort; the renderer calls this on
            # every pass, rendering_space.py).
            used_mask = np.zeros(len(self.positions), bool)
            used_mask[self.triangles.ravel()] = True
            used = self.positions[used_mask]
            lo = np.minimum(lo, used.min(0))
            hi = np.maximum(hi, used.max(0))
        if self.num_spheres:
            r = self.sphere_radius[:, None]
            lo = np.minimum(lo, (self.sphere_center - r).min(0))
            hi = np.maximum(hi, (self.sphere_center + r).max(0))
        return lo, hi


class SceneBuilder:
    """Collects scene parts; ``build()`` validates and flattens them into a ``Scene``.

    degenerate: 'drop' removes zero-area triangles (listed in ``Scene.warnings``),
                'error' raises ``SceneError`` on the first one.
    """

    def __init__(self, degenerate: str = "drop"):
        if degenerate not in ("drop", "error"):
            raise SceneError("degenerate must be 'drop' or 'error'")
        self.degenerate = degenerate
        self._materials: list[Material] = []
        self._material_index: dict[str, int] = {}
        self._lights: list[Light] = []
        self._objects: list[tuple[str, int, int]] = []   # name, visibility, pass_index
        self._meshes: list[tuple] = []
        self._spheres: list[tuple] = []
        self._planes: list[tuple] = []
        self.world_color = np.zeros(3)
        self._warnings: list[str] = []

    # -- materials, objects, lights -------------------------------------------------------
    def add_material(self, material: Material) -> int:
        """Adds a material and returns its index (names are unique; re-adding returns the old one)."""
        if material.name in self._material_index:
            return self._material_index[material.name]
        if material.kind not in MATERIAL_KIND_NAMES:
            raise SceneError(f"material '{material.name}': unknown kind '{material.kind}'")
        for what in ("color", "emission", "phong"):
            c = _as_vec3(getattr(material, what), f"material '{material.name}' {what}")
            if np.any(c < 0):
                raise SceneError(f"material '{material.name}' {what} must be >= 0, got {c.tolist()}")
        if not (np.isfinite(material.ior) and material.ior > 0):
            raise SceneError(f"material '{material.name}': ior must be finite and > 0, got {material.ior}")
        if not (np.isfinite(material.phong_exponent) and material.phong_exponent >= 0):
            raise SceneError(f"material '{material.name}': phong_exponent must be >= 0")
        self._material_index[material.name] = len(self._materials)
        self._materials.append(material)
        return len(self._materials) - 1

    def add_object(self, name: str, visibility: int = VIS_ALL, pass_index: int = 0) -> int:
        """Registers an object (for ids, visibility flags and the object-index pass)."""
        if not (0 <= int(visibility) <= 255):
            raise SceneError(f"object '{name}': visibility must be a bit mask in [0, 255]")
        self._objects.append((str(name), int(visibility), int(pass_index)))
        return len(self._objects) - 1

    def add_light(self, light: Light) -> int:
        if light.kind not in _LIGHT_KINDS:
            raise SceneError(f"light '{light.name}': unknown kind '{light.kind}'")
        for what in ("position", "direction", "radiance", "u", "v"):
            _as_vec3(getattr(light, what), f"light '{light.name}' {what}")
        if np.any(np.asarray(light.radiance) < 0):
            raise SceneError(f"light '{light.name}': radiance must be >= 0")
        d = np.asarray(light.direction, float)
        if light.kind != "point" and not (np.linalg.norm(d) > 0):
            raise SceneError(f"light '{light.name}': direction must be non-zero")
        if light.kind in ("area_rect", "area_disk"):
            if np.linalg.norm(np.cross(light.u, light.v)) <= 0:
                raise SceneError(f"light '{light.name}': area light has zero area")
            if int(light.samples) < 1:
                raise SceneError(f"light '{light.name}': samples must be >= 1")
        if not (0.0 <= light.spot_blend <= 1.0):
            raise SceneError(f"light '{light.name}': spot_blend must be in [0, 1]")
        self._lights.append(light)
        return len(self._lights) - 1

    def set_world(self, color) -> None:
        c = _as_vec3(color, "world color")
        if np.any(c < 0):
            raise SceneError("world color must be >= 0")
        self.world_color = c

    # -- geometry -------------------------------------------------------------------------
    def _check_indices(self, what, material, obj, n):
        material = np.broadcast_to(np.asarray(material, dtype=np.int64), (n,))
        if n and (material.min() < 0 or material.max() >= len(self._materials)):
            raise SceneError(f"{what}: material index out of range [0, {len(self._materials)})")
        if not (0 <= int(obj) < len(self._objects)):
            raise SceneError(f"{what}: object index {obj} out of range [0, {len(self._objects)})")
        return material.astype(np.int32)

    def add_mesh(self, vertices, triangles, material=0, object_id=0, corner_normals=None,
                 name: str = "mesh") -> None:
        """vertices (V,3) float, triangles (T,3) int, material int or (T,) int,
        corner_normals optional (T,3,3) float (normalised here)."""
        v = np.asarray(vertices)
        f = np.asarray(triangles)
        if v.ndim != 2 or v.shape[1] != 3:
            raise SceneError(f"mesh '{name}': vertices must have shape (V, 3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3:
            raise SceneError(f"mesh '{name}': triangles must have shape (T, 3), got {f.shape}")
        if not np.issubdtype(v.dtype, np.floating):
            raise SceneError(f"mesh '{name}': vertices must be floating point, got {v.dtype}")
        if not np.issubdtype(f.dtype, np.integer):
            raise SceneError(f"mesh '{name}': triangles must be integers, got {f.dtype}")
        v = v.astype(np.float64)
        bad = ~np.all(np.isfinite(v), axis=1)
        if np.any(bad):
            raise SceneError(f"mesh '{name}': {int(bad.sum())} vertices are NaN or Inf "
                             f"(first: vertex {int(np.argmax(bad))})")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise SceneError(f"mesh '{name}': triangle index out of range [0, {len(v)})")
        f = f.astype(np.int64)
        mat = self._check_indices(f"mesh '{name}'", material, object_id, len(f))
        cn = None
        if corner_normals is not None:
            cn = np.asarray(corner_normals, dtype=np.float64)
            if cn.shape != (len(f), 3, 3):
                raise SceneError(f"mesh '{name}': corner_normals must have shape ({len(f)}, 3, 3), "
                                 f"got {cn.shape}")
            if not np.all(np.isfinite(cn)):
                raise SceneError(f"mesh '{name}': corner normals contain NaN or Inf")
        # Zero-area triangles: exactly zero cross product (in float64) or repeated indices.
        p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        ng = np.cross(p1 - p0, p2 - p0)
        area2 = np.linalg.norm(ng, axis=1)
        degenerate = ~(area2 > 0)
        if np.any(degenerate):
            if self.degenerate == "error":
                raise SceneError(f"mesh '{name}': {int(degenerate.sum())} zero-area triangles "
                                 f"(first: triangle {int(np.argmax(degenerate))})")
            self._warnings.append(f"mesh '{name}': dropped {int(degenerate.sum())} zero-area triangles")
            keep = ~degenerate
            f, mat, ng, area2 = f[keep], mat[keep], ng[keep], area2[keep]
            if cn is not None:
                cn = cn[keep]
        ng = ng / np.maximum(area2, 1e-300)[:, None]
        if cn is None:
            cn = np.repeat(ng[:, None, :], 3, axis=1)
        else:
            ln = np.linalg.norm(cn, axis=2, keepdims=True)
            cn = np.where(ln > 0, cn / np.where(ln > 0, ln, 1), ng[:, None, :])
        self._meshes.append((v, f, mat, int(object_id), cn))

    def add_sphere(self, center, radius, material=0, object_id=0, name: str = "sphere") -> None:
        c = _as_vec3(center, f"sphere '{name}' center")
        r = float(radius)
        if not (np.isfinite(r) and r > 0):
            raise SceneError(f"sphere '{name}': radius must be finite and > 0, got {radius}")
        mat = self._check_indices(f"sphere '{name}'", material, object_id, 1)
        self._spheres.append((c, r, int(mat[0]), int(object_id)))

    def add_plane(self, point, normal, material=0, object_id=0, name: str = "plane") -> None:
        p = _as_vec3(point, f"plane '{name}' point")
        n = _as_vec3(normal, f"plane '{name}' normal")
        ln = np.linalg.norm(n)
        if not ln > 0:
            raise SceneError(f"plane '{name}': normal must be non-zero")
        mat = self._check_indices(f"plane '{name}'", material, object_id, 1)
        self._planes.append((p, n / ln, int(mat[0]), int(object_id)))

    # -- build ----------------------------------------------------------------------------
    def build(self) -> Scene:
        if not self._materials:
            self.add_material(Material())
        if not self._objects:
            self.add_object("default")
        # Meshes: concatenate with index offsets.
        verts, tris, mats, objs, cns = [], [], [], [], []
        base = 0
        for v, f, mat, obj, cn in self._meshes:
            verts.append(v)
            tris.append(f + base)
            mats.append(mat)
            objs.append(np.full(len(f), obj, np.int32))
            cns.append(cn)
            base += len(v)
        positions = np.ascontiguousarray(np.concatenate(verts) if verts else np.zeros((0, 3)))
        if base >= 2**31:
            raise SceneError(f"scene has {base} vertices; at most 2^31-1 are supported")
        triangles = np.ascontiguousarray(np.concatenate(tris).astype(np.int32) if tris
                                         else np.zeros((0, 3), np.int32))
        corner_normals = np.ascontiguousarray(np.concatenate(cns).astype(np.float32) if cns
                                              else np.zeros((0, 3, 3), np.float32))
        m = self._materials
        materials = MaterialTable(
            kind=np.array([MATERIAL_KIND_NAMES[x.kind] for x in m], np.int32),
            color=np.array([x.color for x in m], np.float64).reshape(-1, 3),
            ior=np.array([x.ior for x in m], np.float64),
            emission=np.array([x.emission for x in m], np.float64).reshape(-1, 3),
            phong=np.array([x.phong for x in m], np.float64).reshape(-1, 3),
            phong_exponent=np.array([x.phong_exponent for x in m], np.float64),
            names=tuple(x.name for x in m))
        lt = self._lights

        def unit(d):
            d = np.asarray(d, float)
            n = np.linalg.norm(d)
            return d / n if n > 0 else np.array([0.0, 0.0, -1.0])

        lights = LightTable(
            kind=np.array([_LIGHT_KINDS[x.kind] for x in lt], np.int32),
            position=np.array([x.position for x in lt], np.float64).reshape(-1, 3),
            direction=np.array([unit(x.direction) for x in lt], np.float64).reshape(-1, 3),
            radiance=np.array([x.radiance for x in lt], np.float64).reshape(-1, 3),
            spot_cos_half=np.array([x.spot_cos_half for x in lt], np.float64),
            spot_blend=np.array([x.spot_blend for x in lt], np.float64),
            u=np.array([x.u for x in lt], np.float64).reshape(-1, 3),
            v=np.array([x.v for x in lt], np.float64).reshape(-1, 3),
            cast_shadow=np.array([bool(x.cast_shadow) for x in lt], bool),
            samples=np.array([int(x.samples) for x in lt], np.int32),
            names=tuple(x.name or f"light{i}" for i, x in enumerate(lt)))

        def col(items, i, shape, dtype):
            if not items:
                return np.zeros(shape, dtype)
            return np.ascontiguousarray(np.array([it[i] for it in items], dtype).reshape(shape))

        S, P = len(self._spheres), len(self._planes)
        return Scene(
            positions=positions, triangles=triangles, corner_normals=corner_normals,
            tri_material=np.ascontiguousarray(np.concatenate(mats).astype(np.int32) if mats
                                              else np.zeros(0, np.int32)),
            tri_object=np.ascontiguousarray(np.concatenate(objs) if objs else np.zeros(0, np.int32)),
            sphere_center=col(self._spheres, 0, (S, 3), np.float64),
            sphere_radius=col(self._spheres, 1, (S,), np.float64),
            sphere_material=col(self._spheres, 2, (S,), np.int32),
            sphere_object=col(self._spheres, 3, (S,), np.int32),
            plane_point=col(self._planes, 0, (P, 3), np.float64),
            plane_normal=col(self._planes, 1, (P, 3), np.float64),
            plane_material=col(self._planes, 2, (P,), np.int32),
            plane_object=col(self._planes, 3, (P,), np.int32),
            materials=materials, lights=lights, world_color=self.world_color.copy(),
            object_names=tuple(o[0] for o in self._objects),
            object_visibility=np.array([o[1] for o in self._objects], np.uint8),
            object_pass_index=np.array([o[2] for o in self._objects], np.int32),
            warnings=tuple(self._warnings))
