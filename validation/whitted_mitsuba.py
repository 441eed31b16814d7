"""A Whitted ray caster built on Mitsuba 3's own machinery (the independent cross-check).

Mitsuba does every geometric and radiometric query: sensor rays (``sensor.sample_ray``),
intersections (``scene.ray_intersect``), light sampling (``emitter.sample_direction`` for point,
spot and directional lights), area-light radiance (intersecting the light's own ``rectangle``/
``disk`` and ``emitter.eval``), BSDF values (``bsdf.eval`` of ``twosided diffuse``), mirror
directions and weights (``bsdf.sample`` of ``conductor``), Fresnel (``mi.fresnel``,
``mi.reflect``, ``mi.refract``), ray spawning with Mitsuba's offsets (``si.spawn_ray``,
``si.spawn_ray_to``) and shadow tests (``scene.ray_test``). The recursion scheme and the rules
that decide which rays exist are docs/core-api.md's ("Whitted shading"): both reflection and
refraction are followed at dielectrics, breadth first (one wavefront per depth, NumPy keeps the
queue of (pixel, weight) pairs), up to the same ``max_depth``.

Area lights use exactly our S x S deterministic cell centres (rectangle: a_k = 2(k+1/2)/S - 1 along
u, v; disk: Shirley-Chiu concentric map), E = L_mitsuba cos_l (A_mitsuba / S^2) / dist^2.

``WhittedMitsuba(scene, camera, plan)``:
* ``render(spp_axis=1) -> MitsubaRender``: one ray per pixel centre (spp_axis=1) or a k x k grid
  of sub-pixel cell centres, box-averaged; images (H, W, C) float32, row 0 at the top:
  ``combined`` (H,W,3), ``depth`` (H,W) (Blender Z, 1e10 background), ``normal`` (H,W,3)
  (face-forwarded shading normal), ``object_id`` (H,W) i32, ``material_index`` (H,W) i32,
  ``counts`` dict, ``time_s``.
* ``camera_rays(px, py)``: Mitsuba's sensor rays (origins (N,3), directions (N,3), maxt (N,)).
* ``aov()``: Mitsuba's stock ``aov`` integrator (position, sh_normal, shape_index) at pixel centres.
``make_sampling_integrator(engine)`` wraps the same tracer as a ``mi.SamplingIntegrator``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from raycast_core.scene import (LIGHT_AREA_DISK, LIGHT_AREA_RECT, LIGHT_SUN, MAT_CONDUCTOR,
                                MAT_DIELECTRIC, MAT_DIFFUSE, Scene)
from . import mitsuba_scene
from .mitsuba_scene import convert, import_mitsuba

BACKGROUND_DEPTH = 1e10
_MIX = np.uint64(0x9E3779B97F4A7C15)      # odd 64-bit constants for the path-signature hash
_MIX2 = np.uint64(0xBF58476D1CE4E5B9)


@dataclass
class MitsubaRender:
    combined: np.ndarray
    depth: np.ndarray
    normal: np.ndarray
    object_id: np.ndarray
    material_index: np.ndarray
    counts: dict
    time_s: float
    variant: str
    signature: np.ndarray | None = None    # (H,W) uint64 path signature (pixel centres)


def area_light_samples(scene: Scene, l: int) -> np.ndarray:
    """(S*S, 3) world points of light l's deterministic cell centres (docs/core-api.md)."""
    lt = scene.lights
    S = int(lt.samples[l])
    a = 2.0 * (np.arange(S) + 0.5) / S - 1.0
    ai, aj = np.meshgrid(a, a, indexing="ij")
    x, y = ai.ravel(), aj.ravel()
    if lt.kind[l] == LIGHT_AREA_DISK:              # Shirley-Chiu concentric map
        big = np.abs(x) > np.abs(y)
        r = np.where(big, x, y)
        safe = np.where(big, x, np.where(y == 0, 1.0, y))
        phi = np.where(big, np.pi / 4 * (y / safe), np.pi / 2 - np.pi / 4 * (x / safe))
        phi = np.where((x == 0) & (y == 0), 0.0, phi)
        x, y = r * np.cos(phi), r * np.sin(phi)
    return lt.position[l] + x[:, None] * lt.u[l] + y[:, None] * lt.v[l]


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


class WhittedMitsuba:
    signature_rel = 1e-3                 # = compare.RGB_REL (see trace)

    def __init__(self, scene: Scene, camera, plan, variant: str | None = None):
        self.mi, self.variant = import_mitsuba(variant)
        self.scalar = not self.variant.startswith("llvm")
        mi = self.mi
        import drjit as dr
        self.dr = dr
        self.scene, self.camera, self.plan = scene, camera, plan
        self.ms = convert(scene, camera)
        self.notes = list(self.ms.unrepresentable)
        if self.scalar:
            why = mitsuba_scene.FALLBACK_REASON or "requested"
            self.notes.append(f"Mitsuba {self.variant} fallback (llvm_ad_rgb unavailable: {why}): "
                              "the Whitted cross-check traces one ray at a time "
                              "(whitted_scalar.py), same rules; the stock aov check is skipped")
        self.mscene = mi.load_dict(self.ms.geometry)
        self.sensor = self.mscene.sensors()[0]
        if not self.scalar:
            # Shape registry id -> (object, material).
            ids = {s.id(): int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0])
                   for s in self.mscene.shapes()}
            size = max(ids.values()) + 1
            self.shape_obj = np.full(size, -1, np.int32)
            self.shape_mat = np.full(size, -1, np.int32)
            for name, (obj, m) in self.ms.shape_info.items():
                self.shape_obj[ids[name]], self.shape_mat[ids[name]] = obj, m
        emitters = {e.id(): e for e in self.mscene.emitters()}
        self.point_lights = [(l, emitters[lid]) for l, lid in enumerate(self.ms.light_ids)
                             if lid in emitters]
        self.area_lights = []
        for l, d in self.ms.area_lights:
            sc = mi.load_dict(d)
            self.area_lights.append((l, sc, float(np.array(sc.shapes()[0].surface_area()).ravel()[0]),
                                     area_light_samples(scene, l)))
        self.env = self.mscene.environment()

    # -- conversions ----------------------------------------------------------------------------
    def _v(self, a):
        return self.mi.Vector3f(np.ascontiguousarray(np.asarray(a, np.float32).T))

    def _p(self, a):
        return self.mi.Point3f(np.ascontiguousarray(np.asarray(a, np.float32).T))

    @staticmethod
    def _np3(x, n: int | None = None):
        a = np.array(x, np.float64).T.reshape(-1, 3)
        return np.broadcast_to(a, (n, 3)).copy() if n is not None and len(a) != n else a

    def camera_rays(self, px, py):
        """Mitsuba sensor rays for image positions px, py (pixels, y from the top)."""
        mi = self.mi
        W, H = self.camera.width, self.camera.height
        if self.scalar:
            rays = [self.sensor.sample_ray(0.0, 0.0, mi.Point2f(float(x) / W, float(y) / H),
                                           mi.Point2f(0.5, 0.5))[0]
                    for x, y in zip(np.atleast_1d(px), np.atleast_1d(py))]
            o = np.array([np.array(r.o, np.float64) for r in rays])
            d = np.array([np.array(r.d, np.float64) for r in rays])
            return o, d / np.linalg.norm(d, axis=1, keepdims=True), np.array(
                [float(r.maxt) for r in rays])
        pos = mi.Point2f(np.asarray(px, np.float32) / W, np.asarray(py, np.float32) / H)
        ray, _ = self.sensor.sample_ray(0.0, 0.0, pos, mi.Point2f(0.5, 0.5))
        n = len(np.atleast_1d(px))
        d = self._np3(ray.d, n)
        maxt = np.broadcast_to(np.array(ray.maxt, np.float64), (n,)).copy()
        return self._np3(ray.o, n), d / np.linalg.norm(d, axis=1, keepdims=True), maxt

    # -- one wavefront ----------------------------------------------------------------------------
    def _shade(self, o, d, maxt, weight, counts):
        """Direct radiance (N,3) of rays (o, d, maxt) and their children (list of tuples)."""
        mi, dr = self.mi, self.dr
        n = len(o)
        ray = mi.Ray3f(self._p(o), self._v(d))        # Ray3f(o, d, x) would set the *time* to x
        ray.maxt = mi.Float(np.minimum(maxt, 3e38).astype(np.float32))
        si = self.mscene.ray_intersect(ray)
        valid_m = si.is_valid()
        hit = np.array(valid_m, bool)
        sid = np.array(dr.reinterpret_array(mi.UInt32, si.shape), np.int64)
        sid = np.where(hit, sid, 0)
        mat = np.where(hit, self.shape_mat[np.clip(sid, 0, len(self.shape_mat) - 1)], -1)
        obj = np.where(hit, self.shape_obj[np.clip(sid, 0, len(self.shape_obj) - 1)], -1)
        L = np.zeros((n, 3))
        if self.env is not None:
            L[~hit] = self._np3(self.env.eval(si, ~valid_m), n)[~hit]
        ng = self._np3(si.n)
        ns = self._np3(si.sh_frame.n)
        front = _dot(d, ng) < 0
        sigma = np.where(front, 1.0, -1.0)[:, None]
        ngf = sigma * ng
        nsf = sigma * np.where((_dot(ns, ng) >= 0)[:, None], ns, -ns)
        p = self._np3(si.p)
        first = dict(hit=hit, t=np.where(hit, np.array(si.t, np.float64), np.inf), position=p,
                     normal=np.where(hit[:, None], nsf, 0.0), object_id=obj, material=mat)
        # Emission, two-sided: evaluate Mitsuba's one-sided area emitter facing wi.
        si_e = mi.SurfaceInteraction3f(si)
        si_e.wi = mi.Vector3f(si.wi.x, si.wi.y, dr.abs(si.wi.z))
        L += np.where(hit[:, None], self._np3(si.emitter(self.mscene).eval(si_e, valid_m)), 0.0)
        mats = self.scene.materials
        kind = np.where(hit, mats.kind[np.clip(mat, 0, None)], -1)
        ctx = mi.BSDFContext()
        bsdf = si.bsdf(ray)
        diffuse = kind == MAT_DIFFUSE
        vis = np.zeros(n, np.uint64)
        if np.any(diffuse):
            Ld, vis = self._direct(si, bsdf, ctx, diffuse, p, d, ngf, nsf, mat, counts)
            L += Ld
        first["code"] = ((obj.astype(np.int64) + 2).astype(np.uint64) * _MIX
                         + (mat.astype(np.int64) + 2).astype(np.uint64)) * _MIX2 + vis
        children = []
        plan = self.plan
        conductor, dielectric = kind == MAT_CONDUCTOR, kind == MAT_DIELECTRIC
        if plan.reflection and np.any(conductor | dielectric):
            # Mirror direction and weight from Mitsuba's BSDF sample (conductor) / fresnel.
            bs, w = bsdf.sample(ctx, si, mi.Float(0.5), mi.Point2f(0.5, 0.5),
                                mi.Bool(conductor.tolist()) & valid_m)
            r_mi = self._np3(si.to_world(bs.wo))
            r_sh = self._np3(si.to_world(mi.reflect(si.wi)))
            r = np.where(conductor[:, None], r_mi, r_sh)
            bad = _dot(r, ngf) <= 0
            r_geo = d - 2.0 * _dot(d, ngf)[:, None] * ngf
            r = np.where(bad[:, None], r_geo, r)
            r /= np.linalg.norm(np.where(np.isfinite(r), r, 1.0), axis=1, keepdims=True)
            wr = np.where(conductor[:, None], self._np3(w), 0.0)
            children.append(("reflection", r, wr, conductor | dielectric))
        if np.any(dielectric):
            eta = mi.Float(np.where(dielectric, mats.ior[np.clip(mat, 0, None)], 1.0).astype(np.float32))
            cos_i = mi.Frame3f.cos_theta(si.wi)
            F, cos_t, eta_it, eta_ti = mi.fresnel(cos_i, eta)
            Fn = np.array(F, np.float64)
            if plan.reflection:
                name, r, wr, sel = children[-1]
                wr = np.where(dielectric[:, None], Fn[:, None], wr)
                children[-1] = (name, r, wr, sel)
            if plan.refraction:
                t_dir = self._np3(si.to_world(mi.refract(si.wi, cos_t, eta_ti)))
                tir = Fn >= 1.0
                tint = mats.color[np.clip(mat, 0, None)]
                wt = np.where((dielectric & ~tir)[:, None], (1.0 - Fn)[:, None] * tint, 0.0)
                children.append(("refraction", t_dir, wt, dielectric & ~tir))
        out = []
        for name, direction, w, sel in children:
            sel = sel & np.any(w > 0, axis=1) & np.any(weight > 0, axis=1)
            if not np.any(sel):
                continue
            spawned = si.spawn_ray(self._v(np.where(sel[:, None], direction, (0, 0, 1.0))))
            out.append((name, sel, self._np3(spawned.o), direction, w))
        return L, out, first

    def _direct(self, si, bsdf, ctx, active_np, p, d, ngf, nsf, mat, counts):
        mi, dr = self.mi, self.dr
        plan, mats = self.plan, self.scene.materials
        n = len(p)
        L = np.zeros((n, 3))
        vis = np.zeros(n, np.uint64)            # shadow-ray outcomes, hashed (path signature)
        active = mi.Bool(active_np.tolist())
        phong = mats.phong[np.clip(mat, 0, None)]
        expo = mats.phong_exponent[np.clip(mat, 0, None)]
        has_phong = active_np & np.any(phong > 0, axis=1)

        def add(l, wi, E, wi_ok, target, to_infinity):
            """wi (N,3) unit, E (N,3) irradiance at normal incidence, wi_ok (N,) bool."""
            nonlocal vis
            ok = wi_ok & active_np & (_dot(ngf, wi) > 0) & (_dot(nsf, wi) > 0)
            vis = vis * _MIX2 + ok.astype(np.uint64)
            if not np.any(ok):
                return
            ok_m = mi.Bool(ok.tolist())
            if plan.shadows and plan.shadow_lights[l]:
                if to_infinity:
                    sray = si.spawn_ray(self._v(wi))
                else:
                    sray = si.spawn_ray_to(target)
                occ = np.array(self.mscene.ray_test(sray, ok_m), bool)
                counts["shadow"] += int(ok.sum())
                ok &= ~occ
                vis = vis + 2 * ok.astype(np.uint64)
                ok_m = mi.Bool(ok.tolist())
            f = self._np3(bsdf.eval(ctx, si, si.to_local(self._v(wi)), ok_m))  # colour/pi * cos_s
            contrib = f * E
            if np.any(has_phong):
                h = wi - d
                h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-30)
                spec = np.maximum(0.0, _dot(nsf, h)) ** expo
                cos_s = _dot(nsf, wi)
                contrib += np.where(has_phong[:, None], phong * ((expo + 8) / (8 * np.pi) * spec
                                                                  * cos_s)[:, None] * E, 0.0)
            L[ok] += contrib[ok]

        for l, em in self.point_lights:
            ds, spec = em.sample_direction(si, mi.Point2f(0.5, 0.5), active)
            wi = self._np3(ds.d)
            E = self._np3(spec)
            sun = self.scene.lights.kind[l] == LIGHT_SUN
            add(l, wi, E, np.any(E > 0, axis=1), ds.p, sun)
        for l, lscene, area, qs in self.area_lights:
            S2 = len(qs)
            for q in qs:
                wi = q[None, :] - p
                wi /= np.maximum(np.linalg.norm(wi, axis=1, keepdims=True), 1e-30)
                lsi = lscene.ray_intersect(mi.Ray3f(si.p, self._v(wi)), active)
                Le = self._np3(lsi.emitter(lscene).eval(lsi, lsi.is_valid()))
                cos_l = np.abs(_dot(self._np3(lsi.n), wi))
                dist = np.array(lsi.t, np.float64)
                ok = np.array(lsi.is_valid(), bool) & np.any(Le > 0, axis=1)
                E = Le * np.where(ok, cos_l * (area / S2) / np.where(ok, dist, 1.0) ** 2, 0.0)[:, None]
                add(l, wi, E, ok, lsi.p, False)
        return L, vis

    # -- driver -----------------------------------------------------------------------------------
    def trace(self, o, d, maxt):
        """Whitted radiance (N,3) of camera rays, plus first-hit data and ray counts."""
        if self.scalar:
            from .whitted_scalar import ScalarWhitted
            return ScalarWhitted(self).trace(o, d, maxt)
        n = len(o)
        counts = {"camera": n, "shadow": 0, "reflection": 0, "refraction": 0}
        out = np.zeros((n, 3))
        # Path signature: per pixel, a hash of every (branch, object hit, shadow outcomes) of
        # its Whitted tree; each queue entry is one branch (a reflection/refraction sequence).
        # A branch of throughput w changes the pixel by about w * Lb if it flips, Lb the radiance
        # it sees, estimated by the largest radiance any camera ray sees (what a ray leaving the
        # branch point sees is what a camera ray there would). Only branches with w * Lb >=
        # signature_rel * (max_c L_pixel + floor), the radiance check's error denominator, enter
        # the signature: a flip elsewhere stays below the tolerance. (Too small a signature can
        # only make the radiance check stricter, i.e. report a failure, never hide an error.)
        records = []
        sig = np.zeros(n, np.uint64)
        queue = [(np.arange(n), o, d, maxt, np.ones((n, 3)), np.uint64(1))]
        first = None
        with np.errstate(over="ignore"):
            for depth in range(self.plan.max_depth + 1):
                nxt = []
                for pix, qo, qd, qt, w, salt in queue:
                    L, children, f = self._shade(qo, qd, qt, w, counts)
                    if first is None:
                        first = f
                    records.append((pix, w.max(axis=1),
                                    f["code"] * (salt * _MIX2 + np.uint64(1))))
                    np.add.at(out, pix, w * L)
                    if depth + 1 > self.plan.max_depth:
                        continue
                    for k, (name, sel, co, cd, cw) in enumerate(children):
                        counts[name] += int(sel.sum())
                        nxt.append((pix[sel], co[sel], cd[sel], np.full(int(sel.sum()), np.inf),
                                    w[sel] * cw[sel], salt * np.uint64(3) + np.uint64(
                                        1 if name == "reflection" else 2)))
                queue = nxt
                if not queue:
                    break
            l_branch = float(out.max(initial=0.0))
            lum = out @ np.array([0.2126, 0.7152, 0.0722])
            denom = out.max(axis=1) + 1e-2 * max(float(lum.mean()), 1e-6)
            for pix, wmax, code in records:
                strong = wmax * l_branch >= self.signature_rel * denom[pix]
                sig[pix[strong]] += code[strong]
        first["signature"] = sig
        return out, first, counts

    def render(self, spp_axis: int = 1, offsets=None) -> MitsubaRender:
        """``offsets`` (ox, oy), each (H*W, n) in [0,1): the sub-pixel sample positions of
        every pixel (row-major), box-averaged; default: a spp_axis x spp_axis grid of cell
        centres (spp_axis 1: the pixel centre). Data passes always come from pixel centres."""
        t0 = time.perf_counter()
        W, H = self.camera.width, self.camera.height
        jj, ii = np.mgrid[0:H, 0:W]
        o, d, maxt = self.camera_rays(ii.ravel() + 0.5, jj.ravel() + 0.5)
        rgb, first, counts = self.trace(o, d, maxt)
        if offsets is None and spp_axis > 1:
            c = (np.arange(spp_axis) + 0.5) / spp_axis
            gx, gy = np.meshgrid(c, c)
            offsets = (np.broadcast_to(gx.ravel(), (H * W, gx.size)),
                       np.broadcast_to(gy.ravel(), (H * W, gy.size)))
        if offsets is not None:
            ox, oy = offsets
            acc = np.zeros((H * W, 3))
            for s in range(ox.shape[1]):
                so, sd, st = self.camera_rays(ii.ravel() + ox[:, s], jj.ravel() + oy[:, s])
                c, _, cc = self.trace(so, sd, st)
                acc += c
                for key in counts:
                    counts[key] += cc[key]
            rgb = acc / ox.shape[1]
        hit = first["hit"]
        depth = np.where(hit, self.camera.depth(first["position"]), BACKGROUND_DEPTH)
        return MitsubaRender(rgb.reshape(H, W, 3).astype(np.float32),
                             depth.reshape(H, W).astype(np.float32),
                             first["normal"].reshape(H, W, 3).astype(np.float32),
                             first["object_id"].reshape(H, W).astype(np.int32),
                             first["material"].reshape(H, W).astype(np.int32),
                             counts, time.perf_counter() - t0, self.variant,
                             first["signature"].reshape(H, W))

    def aov(self) -> dict:
        """Mitsuba's stock aov integrator at pixel centres: depth (Blender Z), normal, object id."""
        if self.scalar:
            raise NotImplementedError("aov check needs the llvm variant (shape registry ids)")
        mi = self.mi
        geo = dict(self.ms.geometry)
        sensor = dict(geo["sensor"])
        sensor["sampler"] = {"type": "stratified", "sample_count": 1, "jitter": False}
        geo["sensor"] = sensor
        sc = mi.load_dict(geo)
        integ = mi.load_dict({"type": "aov", "aovs": "dd:depth,pp:position,nn:sh_normal,ss:shape_index"})
        img = np.array(mi.render(sc, integrator=integ, spp=1), np.float64)
        W, H = self.camera.width, self.camera.height
        dist, pos, nrm, sidx = img[..., 0], img[..., 1:4], img[..., 4:7], img[..., 7]
        hit = dist > 0
        obj = np.full((H, W), -1, np.int32)
        for shape in sc.shapes():       # shape_index is the shape's registry id
            rid = int(self.dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape))[0])
            obj[hit & (np.rint(sidx) == rid)] = self.ms.shape_info[shape.id()][0]
        depth = np.where(hit, self.camera.depth(pos.reshape(-1, 3)).reshape(H, W), BACKGROUND_DEPTH)
        return {"depth": depth.astype(np.float32), "normal": nrm.astype(np.float32),
                "object_id": obj, "hit": hit}


def make_sampling_integrator(engine: WhittedMitsuba):
    """A ``mi.SamplingIntegrator`` whose ``sample()`` runs ``engine.trace`` on the given rays."""
    mi = engine.mi

    class WhittedIntegrator(mi.SamplingIntegrator):
        def __init__(self, props=mi.Properties()):
            super().__init__(props)

        def sample(self, scene, sampler, ray, medium=None, active=True):
            o = engine._np3(ray.o)
            d = engine._np3(ray.d)
            d = d / np.linalg.norm(d, axis=1, keepdims=True)
            rgb, first, _ = engine.trace(o, d, np.array(ray.maxt, np.float64))
            return mi.Spectrum(np.ascontiguousarray(rgb.T.astype(np.float32))), \
                mi.Bool(first["hit"].tolist()), []

        def aov_names(self):
            return []

    return WhittedIntegrator()
