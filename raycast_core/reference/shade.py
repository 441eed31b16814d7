"""The Whitted integrator as a wavefront over arrays of live rays (docs/core-api.md, "Whitted shading").

In:  ``Geometry`` (closest.py), the ``Scene``, an offset strategy and fixed epsilon, camera rays
     o (N,3), d (N,3), tmin (N,), tmax (N,) in the tracer dtype, ``valid`` (N,) bool (False for
     non-finite rays: they miss), and an ``EffectPlan``.
Out: ``WhittedShader(geom, scene, offset, eps).render(...) -> raycast_core.hits.ShadeResult`` (radiance (N,3) float32, first-hit data,
     counts of rays traced per kind).

A wave is a structure of arrays: pixel index, RGB weight (float64), depth, kind, ray. Each round
intersects the whole wave (one call per kind, since each kind has its own visibility mask), adds
weight × (world colour on a miss; emission + direct light on a hit) to its pixel, and collects the
children (mirror reflection, Fresnel reflection and refraction) of depth k+1 <= max_depth with a
non-zero weight as the next wave. Shading arithmetic is float64; rays are in the tracer dtype.
"""
from __future__ import annotations

import numpy as np

from ..hits import ShadeResult
from ..scene import (MAT_CONDUCTOR, MAT_DIELECTRIC, MAT_DIFFUSE, VIS_CAMERA, VIS_REFLECTION,
                     VIS_SHADOW, VIS_TRANSMISSION, LIGHT_SUN)
from .bsdf import blinn_phong, fresnel_dielectric, lambert, reflect, refract
from .lights import light_samples
from .offset import offset_ray_origin

KIND_CAMERA, KIND_REFLECTION, KIND_REFRACTION = 0, 1, 2
_MASKS = {KIND_CAMERA: VIS_CAMERA, KIND_REFLECTION: VIS_REFLECTION, KIND_REFRACTION: VIS_TRANSMISSION}
SHADOW_EPSILON = 1e-4          # occluders in the last 0.01 % of a shadow segment are ignored


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


class _Wave:
    """Live rays: pixel (M,) i64, weight (M,3) f64, depth (M,) i64, kind (M,) i8, o, d (M,3), tmin, tmax."""

    def __init__(self):
        self.parts = []

    def add(self, pix, weight, depth, kind, o, d):
        if len(pix):
            self.parts.append((pix, weight, depth, np.full(len(pix), kind, np.int8), o, d))

    def arrays(self):
        return [np.concatenate(x) for x in zip(*self.parts)]


class WhittedShader:
    def __init__(self, geom, scene, offset: str, fixed_epsilon: float):
        self.geom = geom
        self.scene = scene
        self.offset = offset
        self.fixed_epsilon = fixed_epsilon
        self.dt = geom.dtype

    def _spawn(self, p, perr, ngf, w, side=None):
        return offset_ray_origin(p, perr, ngf, w.astype(self.dt), self.offset, self.fixed_epsilon,
                                 side)

    # -- direct light at diffuse hits ----------------------------------------------------------
    def _direct(self, p, perr, ngf64, nsf, d, m, plan, counts):
        """(n,3) f64 reflected direct light at diffuse hits (points p in the tracer dtype)."""
        sc = self.scene
        mats, lights = sc.materials, sc.lights
        n = p.shape[0]
        out = np.zeros((n, 3))
        color = mats.color[m]
        ks = mats.phong[m]
        e = mats.phong_exponent[m]
        has_phong = np.any(ks != 0, axis=1)
        p64 = p.astype(np.float64)
        ngf = ngf64.astype(self.dt)
        for l in range(len(lights)):
            ls = light_samples(lights, l, p64)
            K = ls.wi.shape[0]
            cos_s = np.einsum("kni,ni->kn", ls.wi, nsf)
            ok = ls.valid & (cos_s > 0) & (np.einsum("kni,ni->kn", ls.wi, ngf64) > 0)
            # Effect economy: a sample with E exactly 0 (outside a spot cone, zero power)
            # contributes nothing, so it traces no shadow ray either.
            ok &= np.any(ls.E != 0, axis=2)
            if plan.shadows and bool(plan.shadow_lights[l]):
                kk, ii = np.nonzero(ok)
                if kk.size:
                    wi = ls.wi[kk, ii]
                    so = self._spawn(p[ii], perr[ii], ngf[ii], wi)
                    if int(lights.kind[l]) == LIGHT_SUN:
                        sd = wi.astype(self.dt)
                        stmax = np.full(kk.size, np.inf, self.dt)
                    else:
                        to = ls.point[kk, ii] - so.astype(np.float64)
                        dist = np.sqrt(np.sum(to * to, axis=1))
                        sd = (to / np.where(dist > 0, dist, 1)[:, None]).astype(self.dt)
                        stmax = (dist * (1.0 - SHADOW_EPSILON)).astype(self.dt)
                    blocked = self.geom.any_hit(so, sd, np.zeros(kk.size, self.dt), stmax, VIS_SHADOW)
                    counts["shadow"] += int(kk.size)
                    ok[kk[blocked], ii[blocked]] = False
            for k in range(K):
                sel = np.nonzero(ok[k])[0]
                if sel.size == 0:
                    continue
                E, cs, wi = ls.E[k, sel], cos_s[k, sel], ls.wi[k, sel]
                contrib = lambert(color[sel], E, cs)
                ph = sel[has_phong[sel]]
                if ph.size:
                    j = has_phong[sel]
                    contrib[j] += blinn_phong(ks[ph], e[ph], nsf[ph], wi[j], d[ph], E[j], cs[j])
                out[sel] += contrib
        return out

    # -- one round ------------------------------------------------------------------------------
    def _round(self, pix, w, depth, kind, o, d, tmin, tmax, plan, radiance, counts, nxt):
        """Traces one kind's rays, accumulates into ``radiance``, queues children in ``nxt``.

        Returns (hits, k, nsf): the Hits, the indices of the rays that hit, their nsf (k,3).
        """
        sc = self.scene
        mats = sc.materials
        h = self.geom.closest(o, d, tmin, tmax, _MASKS[int(kind)])
        hit = h.prim_id >= 0
        miss = ~hit
        np.add.at(radiance, pix[miss], w[miss] * sc.world_color)
        k = np.nonzero(hit)[0]
        if k.size == 0:
            return h, k, np.zeros((0, 3))
        pix, w, depth = pix[k], w[k], depth[k]
        d64 = d[k].astype(np.float64)
        ng = h.geom_normal[k].astype(np.float64)
        ns = h.shading_normal[k].astype(np.float64)
        p, perr = h.position[k], h.position_error[k]
        m = h.material[k].astype(np.int64)
        front = _dot(d64, ng) < 0
        sigma = np.where(front, 1.0, -1.0)[:, None]
        ngf = sigma * ng
        nsf = sigma * np.where((_dot(ns, ng) >= 0)[:, None], ns, -ns)
        L = mats.emission[m].copy()
        mk = mats.kind[m]

        diff = np.nonzero(mk == MAT_DIFFUSE)[0]
        if diff.size and len(sc.lights):
            L[diff] += self._direct(p[diff], perr[diff], ngf[diff], nsf[diff], d64[diff], m[diff],
                                    plan, counts)
        np.add.at(radiance, pix, w * L)

        child_depth = depth + 1
        can = child_depth <= plan.max_depth
        spec = np.nonzero(can & (mk != MAT_DIFFUSE))[0]
        if spec.size == 0 or not (plan.reflection or plan.refraction):
            return h, k, nsf
        dd, nf, gf = d64[spec], nsf[spec], ngf[spec]
        r = reflect(dd, nf)
        bad = _dot(r, gf) <= 0                            # shading normal reflects below: use ng
        r[bad] = reflect(dd[bad], gf[bad])
        color = mats.color[m[spec]]
        is_glass = mk[spec] == MAT_DIELECTRIC
        ior = mats.ior[m[spec]]
        eta = np.where(front[spec], 1.0 / ior, ior)
        cos_i = np.clip(-_dot(dd, nf), 0.0, 1.0)
        F, cos_t, tir = fresnel_dielectric(cos_i, eta)
        if plan.reflection:
            rw = w[spec] * np.where(is_glass[:, None], F[:, None], color)
            keep = np.any(rw != 0, axis=1)
            s = spec[keep]
            if s.size:
                o_r = self._spawn(p[s], perr[s], ngf[s].astype(self.dt), r[keep])
                nxt.add(pix[s], rw[keep], child_depth[s], KIND_REFLECTION, o_r, r[keep].astype(self.dt))
        if plan.refraction:
            tw = w[spec] * ((1.0 - F)[:, None] * color)
            keep = is_glass & ~tir & np.any(tw != 0, axis=1)
            s = spec[keep]
            if s.size:
                tdir = refract(dd[keep], nf[keep], eta[keep], cos_i[keep], cos_t[keep])
                o_t = self._spawn(p[s], perr[s], ngf[s].astype(self.dt), tdir,
                                  side=np.full(s.size, -1.0))
                nxt.add(pix[s], tw[keep], child_depth[s], KIND_REFRACTION, o_t, tdir.astype(self.dt))
        return h, k, nsf

    def render(self, o, d, tmin, tmax, valid, plan) -> ShadeResult:
        n = o.shape[0]
        dt = self.dt
        if len(plan.shadow_lights) != len(self.scene.lights):
            raise ValueError(f"plan.shadow_lights has {len(plan.shadow_lights)} entries, the scene "
                             f"has {len(self.scene.lights)} lights")
        radiance = np.zeros((n, 3))
        counts = {"camera": n, "shadow": 0, "reflection": 0, "refraction": 0}
        res_t = np.full(n, np.inf)
        res_p = np.zeros((n, 3))
        res_n = np.zeros((n, 3), np.float32)
        res_obj = np.full(n, -1, np.int32)
        res_mat = np.full(n, -1, np.int32)
        vi = np.nonzero(valid)[0]
        invalid = np.nonzero(~valid)[0]
        radiance[invalid] = self.scene.world_color

        wave = (vi, np.ones((vi.size, 3)), np.zeros(vi.size, np.int64), np.zeros(vi.size, np.int8),
                o[vi], d[vi])
        rnd = 0
        while wave[0].size:
            pix, w, depth, kind, oo, dd = wave
            nxt = _Wave()
            for kd in (KIND_CAMERA, KIND_REFLECTION, KIND_REFRACTION):
                sel = np.nonzero(kind == kd)[0]
                if sel.size == 0:
                    continue
                if kd == KIND_REFLECTION:
                    counts["reflection"] += int(sel.size)
                elif kd == KIND_REFRACTION:
                    counts["refraction"] += int(sel.size)
                lo = tmin[vi] if rnd == 0 else np.zeros(sel.size, dt)
                hi = tmax[vi] if rnd == 0 else np.full(sel.size, np.inf, dt)
                h, k, nsf = self._round(pix[sel], w[sel], depth[sel], kd, oo[sel], dd[sel], lo, hi,
                                        plan, radiance, counts, nxt)
                if rnd == 0:                               # the camera wave: first-hit data
                    res_t[vi] = h.t
                    res_p[vi] = h.position
                    res_obj[vi] = h.object_id
                    res_mat[vi] = h.material
                    res_n[vi[k]] = nsf.astype(np.float32)
            wave = tuple(nxt.arrays()) if nxt.parts else (np.zeros(0, np.int64),) * 6
            rnd += 1
        return ShadeResult(radiance=radiance.astype(np.float32), hit=res_obj >= 0, t=res_t,
                           position=res_p, normal=res_n, object_id=res_obj, material=res_mat,
                           counts=counts)
