"""The Whitted cross-check tracer on Mitsuba's ``scalar_rgb`` variant: one ray at a time.

Used by ``WhittedMitsuba`` when ``llvm_ad_rgb`` cannot load (no libLLVM): the same queries
(``ray_intersect``, ``emitter.sample_direction``, ``bsdf.eval``/``sample``, ``mi.fresnel``,
``spawn_ray``/``spawn_ray_to``, ``ray_test``) and the same rules as the wavefront tracer in
whitted_mitsuba.py (docs/core-api.md "Whitted shading"), recursed depth first. Python calls per
ray make it ~1000x slower: fine for small images, which is what a fallback is for.

``ScalarWhitted(engine).trace(o, d, maxt) -> (rgb (N,3), first dict, counts)``: the same outputs
as ``WhittedMitsuba.trace`` (first: hit, t, position, normal, object_id, material, signature).
Scalar Mitsuba dereferences null shape/BSDF pointers of a missed ray (a crash, not an
exception), so nothing is asked of an invalid interaction.
"""
from __future__ import annotations

import numpy as np

from raycast_core.scene import LIGHT_SUN, MAT_CONDUCTOR, MAT_DIELECTRIC, MAT_DIFFUSE

_MASK = (1 << 64) - 1


def _mix(a: int, b: int) -> int:
    return (a * 0xBF58476D1CE4E5B9 + b) & _MASK


class ScalarWhitted:
    def __init__(self, engine):
        self.e = engine
        self.mi = engine.mi

    def _v(self, a):
        return self.mi.Vector3f(*[float(x) for x in a])

    def trace(self, o, d, maxt):
        n = len(o)
        counts = {"camera": n, "shadow": 0, "reflection": 0, "refraction": 0}
        rgb = np.zeros((n, 3))
        first = {k: [] for k in ("hit", "t", "position", "normal", "object_id", "material")}
        records = []
        for i in range(n):
            rec = []
            rgb[i] = self._ray(o[i], d[i], maxt[i], 0, np.ones(3), 1, rec, counts, first)
            records.append(rec)
        out = {k: np.array(v) for k, v in first.items()}
        # Path signature, with the significance rule of WhittedMitsuba.trace.
        l_branch = float(rgb.max(initial=0.0))
        lum = rgb @ np.array([0.2126, 0.7152, 0.0722])
        denom = rgb.max(axis=1) + 1e-2 * max(float(lum.mean()), 1e-6)
        sig = np.zeros(n, np.uint64)
        for i, rec in enumerate(records):
            s = 0
            for wmax, code in rec:
                if wmax * l_branch >= self.e.signature_rel * denom[i]:
                    s = (s + code) & _MASK
            sig[i] = np.uint64(s)
        out["signature"] = sig
        return rgb, out, counts

    def _ray(self, o, d, maxt, depth, weight, salt, rec, counts, first=None):
        mi, e = self.mi, self.e
        ray = mi.Ray3f(mi.Point3f(*[float(x) for x in o]), self._v(d))
        ray.maxt = float(min(maxt, 3e38))
        si = e.mscene.ray_intersect(ray)
        if not bool(si.is_valid()):
            if first is not None:
                for k, v in (("hit", False), ("t", np.inf), ("position", np.zeros(3)),
                             ("normal", np.zeros(3)), ("object_id", -1), ("material", -1)):
                    first[k].append(v)
            rec.append((float(weight.max()), (_mix(1, 1) * ((salt * 0xBF58476D1CE4E5B9 + 1)
                                                           & _MASK)) & _MASK))
            return np.array(e.env.eval(si, True), np.float64) if e.env is not None else np.zeros(3)
        obj, mat = e.ms.shape_info[si.shape.id()]
        ng, ns = np.array(si.n, np.float64), np.array(si.sh_frame.n, np.float64)
        sigma = 1.0 if np.dot(d, ng) < 0 else -1.0
        ngf = sigma * ng
        nsf = sigma * (ns if np.dot(ns, ng) >= 0 else -ns)
        p = np.array(si.p, np.float64)
        if first is not None:
            for k, v in (("hit", True), ("t", float(si.t)), ("position", p), ("normal", nsf),
                         ("object_id", obj), ("material", mat)):
                first[k].append(v)
        L = np.zeros(3)
        em = si.emitter(e.mscene)
        if em is not None:
            si_e = mi.SurfaceInteraction3f(si)
            si_e.wi = mi.Vector3f(si.wi.x, si.wi.y, abs(si.wi.z))
            L += np.array(em.eval(si_e, True), np.float64)
        mats = e.scene.materials
        kind = int(mats.kind[mat])
        ctx = mi.BSDFContext()
        bsdf = si.bsdf(ray)
        vis = 0
        if kind == MAT_DIFFUSE:
            Ld, vis = self._direct(si, bsdf, ctx, p, d, ngf, nsf, mat, counts)
            L += Ld
        rec.append((float(weight.max()), (_mix(_mix(obj + 2, mat + 2), vis)
                                          * ((salt * 0xBF58476D1CE4E5B9 + 1) & _MASK)) & _MASK))
        plan = e.plan
        if depth + 1 > plan.max_depth or kind == MAT_DIFFUSE:
            return L
        children = []
        if kind == MAT_CONDUCTOR and plan.reflection:
            bs, w = bsdf.sample(ctx, si, 0.5, mi.Point2f(0.5, 0.5), True)
            children.append(("reflection", np.array(si.to_world(bs.wo)), np.array(w, np.float64)))
        if kind == MAT_DIELECTRIC:
            F, cos_t, _, eta_ti = mi.fresnel(mi.Frame3f.cos_theta(si.wi), float(mats.ior[mat]))
            F = float(F)
            if plan.reflection:
                children.append(("reflection", np.array(si.to_world(mi.reflect(si.wi))),
                                 np.full(3, F)))
            if plan.refraction and F < 1.0:
                t_dir = np.array(si.to_world(mi.refract(si.wi, cos_t, eta_ti)), np.float64)
                children.append(("refraction", t_dir, (1.0 - F) * mats.color[mat]))
        for name, direction, w in children:
            direction = np.asarray(direction, np.float64)
            if name == "reflection":
                if np.dot(direction, ngf) <= 0:
                    direction = d - 2.0 * np.dot(d, ngf) * ngf
                direction = direction / np.linalg.norm(direction)
            if not (np.any(w > 0) and np.any(weight > 0)):
                continue
            counts[name] += 1
            spawned = si.spawn_ray(self._v(direction))
            L += w * self._ray(np.array(spawned.o, np.float64), direction, np.inf, depth + 1,
                               weight * w, salt * 3 + (1 if name == "reflection" else 2), rec,
                               counts)
        return L

    def _direct(self, si, bsdf, ctx, p, d, ngf, nsf, mat, counts):
        mi, e = self.mi, self.e
        plan, mats = e.plan, e.scene.materials
        phong, expo = mats.phong[mat], float(mats.phong_exponent[mat])
        L, vis = np.zeros(3), 0

        def add(l, wi, E, ok, target, to_infinity):
            nonlocal L, vis
            ok = ok and np.dot(ngf, wi) > 0 and np.dot(nsf, wi) > 0
            vis = _mix(vis, int(ok))
            if not ok:
                return
            if plan.shadows and plan.shadow_lights[l]:
                sray = si.spawn_ray(self._v(wi)) if to_infinity else si.spawn_ray_to(target)
                counts["shadow"] += 1
                if bool(e.mscene.ray_test(sray, True)):
                    return
                vis = (vis + 2) & _MASK
            f = np.array(bsdf.eval(ctx, si, si.to_local(self._v(wi)), True), np.float64)
            c = f * E
            if np.any(phong > 0):
                h = wi - d
                h /= max(np.linalg.norm(h), 1e-30)
                c = c + phong * (expo + 8) / (8 * np.pi) * max(0.0, np.dot(nsf, h)) ** expo \
                    * np.dot(nsf, wi) * E
            L += c

        for l, em in e.point_lights:
            ds, spec = em.sample_direction(si, mi.Point2f(0.5, 0.5), True)
            E = np.array(spec, np.float64)
            add(l, np.array(ds.d, np.float64), E, bool(np.any(E > 0)), ds.p,
                e.scene.lights.kind[l] == LIGHT_SUN)
        for l, lscene, area, qs in e.area_lights:
            for q in qs:
                wi = q - p
                wi /= max(np.linalg.norm(wi), 1e-30)
                lsi = lscene.ray_intersect(mi.Ray3f(si.p, self._v(wi)))
                if not bool(lsi.is_valid()):
                    add(l, wi, np.zeros(3), False, None, False)
                    continue
                Le = np.array(lsi.emitter(lscene).eval(lsi, True), np.float64)
                cos_l = abs(np.dot(np.array(lsi.n, np.float64), wi))
                E = Le * cos_l * (area / len(qs)) / float(lsi.t) ** 2
                add(l, wi, E, bool(np.any(Le > 0)), lsi.p, False)
        return L, vis
