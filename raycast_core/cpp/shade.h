// shade.h - the Whitted integrator of docs/core-api.md ("Whitted shading"), in the tracer precision.
//
// One camera ray at a time, recursively (depth 0 = camera ray, children need depth + 1 <=
// plan.max_depth and a weight that is not all zero; shade_camera_rays, below, traces the shadow
// rays of kPacket camera hits together where packets apply, with the same results). Ray masks: camera VIS_CAMERA, reflection
// VIS_REFLECTION, refraction VIS_TRANSMISSION, shadow VIS_SHADOW. Secondary rays start at
// offset_ray_origin(p, p_err, ngf, w) (offset.h) with tmin = 0; reflection/refraction rays have
// tmax = inf; shadow rays go from the offset origin o to the light sample q: direction
// normalize(q - o), tmax = |q - o| (1 - 1e-4) (sun: direction wi, tmax = inf).
//
// Materials (MAT_*): diffuse = Lambert + normalised Blinn-Phong over all light samples; conductor
// = perfect mirror tinted by color; dielectric = Fresnel-weighted mirror + refraction (TIR: all
// reflection). Lights (LIGHT_*): point, spot (smoothstep blend), sun, area rect / disk with S x S
// deterministic cell-centre samples (disk: Shirley-Chiu concentric map).
// Light samples whose contribution is exactly zero (cos <= 0 at the surface or at the area light,
// E == 0: outside a spot cone, zero power) are skipped before any shadow ray is traced. The
// refracted ray's origin is offset to the -ngf side whatever the sign of t.ngf.
//
// Units: light.radiance holds W/sr (point, spot), W/m^2 (sun) or W/(m^2 sr) (area); results are
// radiance. Material and light arrays are copied from the validated scene tables (scene.py).
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "tracer.h"

namespace rc {

enum MaterialKind : int32_t { kMatDiffuse = 0, kMatConductor = 1, kMatDielectric = 2 };
enum LightKind : int32_t { kLightPoint = 0, kLightSpot = 1, kLightSun = 2, kLightAreaRect = 3, kLightAreaDisk = 4 };
enum VisFlag : unsigned { kVisCamera = 1, kVisShadow = 2, kVisReflection = 4, kVisTransmission = 8 };

// Borrowed views of the material and light tables (float64 / int32), see scene.py.
struct ShadeView {
    size_t M = 0;
    const int32_t *mat_kind = nullptr;
    const double *mat_color = nullptr, *mat_ior = nullptr, *mat_emission = nullptr, *mat_phong = nullptr,
                 *mat_phong_exponent = nullptr;
    size_t L = 0;
    const int32_t *light_kind = nullptr, *light_samples = nullptr;
    const double *light_position = nullptr, *light_direction = nullptr, *light_radiance = nullptr,
                 *light_cos_half = nullptr, *light_blend = nullptr, *light_u = nullptr, *light_v = nullptr;
    const double *world_color = nullptr;
};

// raycast_core.plan.EffectPlan, as the integrator needs it.
struct EffectPlanC {
    bool shadows = false;
    std::vector<uint8_t> shadow_lights;  // (L,)
    bool reflection = false, refraction = false;
    int max_depth = 0;
    // Trace shadow rays with occluded_batch, in packets where the packet path applies (the same
    // answers as ray by ray): an area light's S x S samples at one shading point (direct()), and
    // the single-sample lights' rays of kPacket camera hits (shade_camera_rays).
    bool packets = false;
};

struct alignas(64) RayCounts {  // one cache line: per-worker counters must not share one (false sharing)
    uint64_t camera = 0, shadow = 0, reflection = 0, refraction = 0;
    uint64_t shadow_in_packets = 0;  // of the shadow rays, those traced in packets (a statistic)
    RayCounts &operator+=(const RayCounts &o) {
        camera += o.camera; shadow += o.shadow; reflection += o.reflection; refraction += o.refraction;
        shadow_in_packets += o.shadow_in_packets;
        return *this;
    }
};

// First-hit data of a camera ray (ShadeResult fields other than radiance).
template <typename Real>
struct FirstHit {
    bool hit = false;
    Real t = std::numeric_limits<Real>::infinity();
    Vec3<Real> p, nsf;
    int32_t object = -1, material = -1;
};

template <typename Real>
struct MaterialC {
    int32_t kind;
    Vec3<Real> color, emission, phong;
    Real ior, phong_exponent;
    bool has_phong;
};

template <typename Real>
struct LightC {
    int32_t kind, samples;
    Vec3<Real> position, direction, radiance, u, v;
    Real cos_half, blend, area;  // area: 4|u x v| (rect), pi |u x v| (disk)
};

// One light sample as direct() uses it: direction to the light wi, irradiance at normal
// incidence E, cos_s = nsf.wi, the sample point q (not the sun), and whether a shadow ray was made.
template <typename Real>
struct LightSample {
    Vec3<Real> wi, E, q;
    Real cos_s = 0;
    bool traced = false;
};

// Area-light samples gathered per occluded_batch call (direct()): four packets.
constexpr int kShadowChunk = 4 * kPacket;

template <typename Real>
class Shader {
public:
    Shader(const Tracer<Real> &tracer, const ShadeView &view);

    // Radiance along `ray` (a camera ray when depth == 0); fills *first when given.
    Vec3<Real> li(const Ray<Real> &ray, int depth, unsigned mask, const EffectPlanC &plan, RayCounts &counts,
                  FirstHit<Real> *first) const;
    // The same with the closest hit of `ray` already found (rec = tracer.intersect(ray, mask), e.g.
    // by a packet of camera rays, tracer_packet.h).
    Vec3<Real> li_hit(const Ray<Real> &ray, const HitRecord<Real> &rec, int depth, const EffectPlanC &plan,
                      RayCounts &counts, FirstHit<Real> *first) const;

    // Point-light shadow rays in packets (shade_camera_rays). A light with one sample (point,
    // spot, sun, or an area light of 1 x 1) gets one shadow ray per shading point.
    // has_single_shadow_lights: the plan traces shadow rays to at least one such light.
    // single_shadow_rays: the shadow rays direct() would trace from the finite surface h of a
    // hit of `ray`, towards the single-sample lights, in light order (rays[k] towards light
    // lights[k]); returns their number, at most num_lights(). li_surface: li_hit for that
    // surface, with occluded_single[li] (1 occluded, 0 not, -1 not given) the answer of light
    // li's shadow ray where given, so that direct() does not trace it again; nullptr: none given.
    bool has_single_shadow_lights(const EffectPlanC &plan) const;
    int single_shadow_rays(const Ray<Real> &ray, const SurfaceHit<Real> &h, const EffectPlanC &plan, Ray<Real> *rays,
                           uint32_t *lights) const;
    Vec3<Real> li_surface(const Ray<Real> &ray, const HitRecord<Real> &rec, const SurfaceHit<Real> &h, int depth,
                          const EffectPlanC &plan, RayCounts &counts, FirstHit<Real> *first,
                          const int8_t *occluded_single) const;

    size_t num_lights() const { return lights_.size(); }

private:
    // The normals facing the incoming direction d (ngf, nsf) and whether d hits the front.
    struct Facing {
        bool front;
        Vec3<Real> ngf, nsf;
    };
    static Facing facing(const Vec3<Real> &d, const SurfaceHit<Real> &h);
    static bool single_sample(const LightC<Real> &l) {
        return !(l.kind == kLightAreaRect || l.kind == kLightAreaDisk) || l.samples == 1;
    }
    bool traces_shadows_to(size_t li, const EffectPlanC &plan) const;
    Vec3<Real> shadow_origin(const SurfaceHit<Real> &h, const Vec3<Real> &ngf, const EffectPlanC &plan) const;
    Vec3<Real> direct(const SurfaceHit<Real> &h, const Vec3<Real> &d, const Vec3<Real> &nsf, const Vec3<Real> &ngf,
                      const MaterialC<Real> &m, const EffectPlanC &plan, RayCounts &counts,
                      const int8_t *occluded_single) const;
    bool light_sample(const LightC<Real> &l, int i, int j, const SurfaceHit<Real> &h, const Vec3<Real> &nsf,
                      const Vec3<Real> &ngf, LightSample<Real> &s) const;
    bool shadow_ray(const Vec3<Real> &o, const Vec3<Real> &wi, const Vec3<Real> *q, Ray<Real> &ray) const;

    const Tracer<Real> &tracer_;
    std::vector<MaterialC<Real>> materials_;
    std::vector<LightC<Real>> lights_;
    Vec3<Real> world_;
};

extern template class Shader<float>;
extern template class Shader<double>;

// Camera rays [b, e), ray_at(i) -> Ray: traced with mask VIS_CAMERA (in packets where they apply,
// tracer_packet.h) and shaded from depth 0; sink(i, radiance, first hit) per ray, in index order.
// Counts the camera rays (and the shader's secondary rays) into counts; returns the camera rays
// traced in packets.
// With packets (where they can apply: Tracer::packets_apply) and shadow rays to single-sample
// lights (point, spot, sun), the camera hits are shaded kPacket at a time: their shadow rays
// (Shader::single_shadow_rays) are traced together, light by light, by occluded_batch, in
// packets where the packet path applies, and the shading
// takes those answers (li_surface). occluded_batch answers as ray by ray, so the radiance and
// the counts are those of li_hit, bit for bit; shadow_in_packets counts the packet rays.
template <typename Real, typename RayAt, typename Sink>
size_t shade_camera_rays(const Tracer<Real> &tracer, const Shader<Real> &shader, size_t b, size_t e, bool packets,
                         const EffectPlanC &plan, RayCounts &counts, RayAt &&ray_at, Sink &&sink) {
    if (!packets || !tracer.packets_apply() || !shader.has_single_shadow_lights(plan))
        return intersect_batch(tracer, b, e, kVisCamera, packets, ray_at,
                               [&](size_t i, const Ray<Real> &ray, const HitRecord<Real> &rec) {
            FirstHit<Real> fh;
            ++counts.camera;
            const Vec3<Real> L = shader.li_hit(ray, rec, 0, plan, counts, &fh);
            sink(i, L, fh);
        });
    const size_t NL = shader.num_lights();
    struct Pending {
        size_t i;
        Ray<Real> ray;
        HitRecord<Real> rec;
        SurfaceHit<Real> h;
        bool surface;  // rec hit and h is finite
    };
    Pending pend[kPacket];
    std::vector<Ray<Real>> shadow(kPacket * NL);
    std::vector<uint32_t> light(kPacket * NL);
    std::vector<int8_t> occluded(kPacket * NL);  // per pending camera ray, per light
    std::vector<int> owner(kPacket * NL);       // the pending camera ray of each shadow ray
    std::vector<uint32_t> by_light(kPacket * NL), per_light(NL + 1);
    bool occ[kPacket * 4];
    int n = 0;
    auto flush = [&]() {
        size_t total = 0;
        for (int k = 0; k < n; ++k) {
            if (!pend[k].surface) continue;
            const int m = shader.single_shadow_rays(pend[k].ray, pend[k].h, plan, &shadow[total], &light[total]);
            std::fill(owner.begin() + std::ptrdiff_t(total), owner.begin() + std::ptrdiff_t(total + size_t(m)), k);
            total += size_t(m);
        }
        // Traced light by light (a stable counting sort on the light), so that a packet holds
        // the rays of neighbouring shading points towards one light.
        std::fill(per_light.begin(), per_light.end(), 0u);
        for (size_t s = 0; s < total; ++s) ++per_light[light[s] + 1];
        for (size_t l = 1; l <= NL; ++l) per_light[l] += per_light[l - 1];
        for (size_t s = 0; s < total; ++s) by_light[per_light[light[s]]++] = uint32_t(s);
        std::fill(occluded.begin(), occluded.begin() + std::ptrdiff_t(size_t(n) * NL), int8_t(-1));
        for (size_t s0 = 0; s0 < total; s0 += kPacket * 4) {  // occ holds four packets at a time
            const size_t m = std::min(total - s0, size_t(kPacket * 4));
            counts.shadow_in_packets += occluded_batch(tracer, 0, m, kVisShadow, true,
                                                       [&](size_t s) { return shadow[by_light[s0 + s]]; }, occ);
            for (size_t s = 0; s < m; ++s) {
                const uint32_t r = by_light[s0 + s];
                occluded[size_t(owner[r]) * NL + light[r]] = occ[s] ? 1 : 0;
            }
        }
        for (int k = 0; k < n; ++k) {
            FirstHit<Real> fh;
            ++counts.camera;
            const Pending &p = pend[k];
            const Vec3<Real> L = p.surface ? shader.li_surface(p.ray, p.rec, p.h, 0, plan, counts, &fh,
                                                               &occluded[size_t(k) * NL])
                                           : shader.li_hit(p.ray, p.rec, 0, plan, counts, &fh);
            sink(p.i, L, fh);
        }
        n = 0;
    };
    const size_t in_packets = intersect_batch(tracer, b, e, kVisCamera, packets, ray_at,
                                              [&](size_t i, const Ray<Real> &ray, const HitRecord<Real> &rec) {
        Pending &p = pend[n++];
        p.i = i;
        p.ray = ray;
        p.rec = rec;
        p.surface = false;
        if (rec.prim >= 0) {
            p.h = tracer.surface(ray, rec);
            p.surface = p.h.finite();
        }
        if (n == kPacket) flush();
    });
    if (n) flush();
    return in_packets;
}

}  // namespace rc
