"""Closest hit and any hit over all primitive kinds of a ``Scene``, in the tracer precision.

In:  ``Geometry(scene, dtype, triangle_test, sphere_test)`` holds the scene arrays cast to the tracer
     dtype; queries take validated rays o (N,3), d (N,3), tmin (N,), tmax (N,) of that dtype, all
     finite except tmax (may be inf) and a scalar visibility ``mask``.
Out: ``Geometry.closest(...) -> raycast_core.hits.Hits`` (see docs/core-api.md for every field);
     ``Geometry.any_hit(...) -> (N,) bool``.

Rules (docs/core-api.md): a primitive whose object has ``visibility & mask == 0`` is skipped; the
closest t wins and ties go to the smallest global prim_id. Kinds are searched in id order
(triangles, spheres, planes) and a later kind must be strictly closer, so that holds across kinds.
Hit points are rebuilt and bounded as in pbrt-v4 ``InteractionFromIntersection``:
* triangle: p = b0 p0 + b1 p1 + b2 p2, error γ(7)(|b0 p0| + |b1 p1| + |b2 p2|);
* sphere: u = (f + t d)/|f + t d| with f = o − c (p − c formed without the large |c|), p = c + r u,
  error γ(6)(|c| + |r u|); geometric normal u (unit, equal to (p − c)/r in exact arithmetic);
* plane: p = o + t d reprojected p' = p − ((p − q)·n) n, error γ(6)(|q| + |p'|).
"""
from __future__ import annotations

import numpy as np

from ..hits import Hits
from ..scene import Scene
from .fp import dot, gamma, normalize
from .plane import closest_plane, plane_offsets
from .sphere import closest_sphere
from .triangle import closest_triangle


class Geometry:
    """The scene's primitives in one dtype, with per-mask selections of the visible ones."""

    def __init__(self, scene: Scene, dtype, triangle_test: str = "watertight",
                 sphere_test: str = "robust"):
        self.dtype = dt = np.dtype(dtype)
        self.triangle_test = triangle_test
        self.sphere_test = sphere_test
        self.T, self.S, self.P = scene.num_triangles, scene.num_spheres, scene.num_planes
        pos = scene.positions
        tri = scene.triangles.astype(np.int64)
        q0, q1, q2 = pos[tri[:, 0]], pos[tri[:, 1]], pos[tri[:, 2]]
        self.p0, self.p1, self.p2 = (np.ascontiguousarray(x.astype(dt)) for x in (q0, q1, q2))
        # Geometric normals from the float64 positions, rounded once.
        self.tri_ng = normalize(np.cross(q1 - q0, q2 - q0)).astype(dt)
        self.corner_normals = scene.corner_normals.astype(dt)
        self.sc = scene.sphere_center.astype(dt)
        self.sr = scene.sphere_radius.astype(dt)
        self.pq = scene.plane_point.astype(dt)
        self.pn = scene.plane_normal.astype(dt)
        self.pD = plane_offsets(scene.plane_point, scene.plane_normal, dt)
        self.prim_object = scene.prim_object().astype(np.int32)
        self.prim_material = scene.prim_material().astype(np.int32)
        vis = scene.object_visibility.astype(np.int64)
        self._prim_vis = vis[self.prim_object] if len(self.prim_object) else np.zeros(0, np.int64)
        self._selections: dict[int, tuple] = {}

    def _select(self, mask: int):
        """Indices (within each kind) of the primitives visible to ``mask``, cached per mask."""
        mask = int(mask)
        if mask not in self._selections:
            visible = (self._prim_vis & mask) != 0
            T, S = self.T, self.S
            self._selections[mask] = (np.nonzero(visible[:T])[0], np.nonzero(visible[T:T + S])[0],
                                      np.nonzero(visible[T + S:])[0])
        return self._selections[mask]

    # -- queries -----------------------------------------------------------------------------
    def _closest_t(self, o, d, tmin, tmax, mask):
        """(t, global prim_id (−1 on miss), b1, b2), all (N,)."""
        tri_sel, sph_sel, pl_sel = self._select(mask)
        n = o.shape[0]
        t = np.full(n, np.inf, self.dtype)
        pid = np.full(n, -1, np.int64)
        b1 = np.zeros(n, self.dtype)
        b2 = np.zeros(n, self.dtype)
        if tri_sel.size:
            t, j, b1, b2 = closest_triangle(o, d, tmin, tmax, self.p0[tri_sel], self.p1[tri_sel],
                                            self.p2[tri_sel], self.triangle_test)
            pid = np.where(j >= 0, tri_sel[np.maximum(j, 0)], -1)
        if sph_sel.size:
            ts, j = closest_sphere(o, d, tmin, tmax, self.sc[sph_sel], self.sr[sph_sel],
                                   self.sphere_test)
            better = ts < t
            t = np.where(better, ts, t)
            pid = np.where(better, self.T + sph_sel[np.maximum(j, 0)], pid)
            b1 = np.where(better, 0, b1).astype(self.dtype)
            b2 = np.where(better, 0, b2).astype(self.dtype)
        if pl_sel.size:
            tp, j = closest_plane(o, d, tmin, tmax, self.pn[pl_sel], self.pD[pl_sel])
            better = tp < t
            t = np.where(better, tp, t)
            pid = np.where(better, self.T + self.S + pl_sel[np.maximum(j, 0)], pid)
            b1 = np.where(better, 0, b1).astype(self.dtype)
            b2 = np.where(better, 0, b2).astype(self.dtype)
        return t, pid, b1, b2

    def any_hit(self, o, d, tmin, tmax, mask) -> np.ndarray:
        """(N,) bool: some visible primitive is hit strictly inside (tmin, tmax)."""
        t, _, _, _ = self._closest_t(o, d, tmin, tmax, mask)
        return np.isfinite(t)

    def closest(self, o, d, tmin, tmax, mask) -> Hits:
        dt = self.dtype
        n = o.shape[0]
        t, pid, b1, b2 = self._closest_t(o, d, tmin, tmax, mask)
        hit = pid >= 0
        position = np.zeros((n, 3), dt)
        perr = np.zeros((n, 3), dt)
        ng = np.zeros((n, 3), dt)
        ns = np.zeros((n, 3), dt)
        T, S = self.T, self.S

        k = np.nonzero(hit & (pid < T))[0]                         # triangles
        if k.size:
            i = pid[k]
            w1, w2 = b1[k, None], b2[k, None]
            w0 = dt.type(1) - w1 - w2
            a0, a1, a2 = w0 * self.p0[i], w1 * self.p1[i], w2 * self.p2[i]
            position[k] = a0 + a1 + a2
            perr[k] = dt.type(gamma(7, dt)) * (np.abs(a0) + np.abs(a1) + np.abs(a2))
            ng[k] = self.tri_ng[i]
            cn = self.corner_normals[i]
            s = normalize(w0 * cn[:, 0] + w1 * cn[:, 1] + w2 * cn[:, 2])
            zero = ~np.any(s != 0, axis=1)
            ns[k] = np.where(zero[:, None], ng[k], s)

        k = np.nonzero(hit & (pid >= T) & (pid < T + S))[0]        # spheres
        if k.size:
            i = pid[k] - T
            c, r = self.sc[i], self.sr[i, None]
            u = normalize((o[k] - c) + t[k, None] * d[k])         # p − c from f = o − c
            rel = r * u
            position[k] = c + rel
            perr[k] = dt.type(gamma(6, dt)) * (np.abs(c) + np.abs(rel))
            ng[k] = u
            ns[k] = u

        k = np.nonzero(hit & (pid >= T + S))[0]                    # planes
        if k.size:
            i = pid[k] - T - S
            nrm, q = self.pn[i], self.pq[i]
            p = o[k] + t[k, None] * d[k]
            p = p - dot(p - q, nrm)[:, None] * nrm
            position[k] = p
            perr[k] = dt.type(gamma(6, dt)) * (np.abs(q) + np.abs(p))
            ng[k] = nrm
            ns[k] = nrm

        # A record that overflowed the precision (enormous or non-unit rays only) is a miss, as in
        # the C++ core.
        bad = hit & ~(np.all(np.isfinite(position), 1) & np.all(np.isfinite(perr), 1)
                      & np.all(np.isfinite(ng), 1) & np.all(np.isfinite(ns), 1))
        if np.any(bad):
            t, pid = t.copy(), pid.copy()
            t[bad], pid[bad], b1, b2 = np.inf, -1, np.where(bad, 0, b1), np.where(bad, 0, b2)
            for a in (position, perr, ng, ns):
                a[bad] = 0
            hit = pid >= 0
        safe = np.maximum(pid, 0)
        obj = np.where(hit, self.prim_object[safe] if len(self.prim_object) else -1, -1)
        mat = np.where(hit, self.prim_material[safe] if len(self.prim_material) else -1, -1)
        return Hits(t=t, prim_id=pid.astype(np.int32), object_id=obj.astype(np.int32),
                    material=mat.astype(np.int32), bary=np.stack([b1, b2], axis=1).astype(dt),
                    position=position, position_error=perr, geom_normal=ng, shading_normal=ns)
