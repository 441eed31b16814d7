// shade.h - the Whitted integrator of docs/core-api.md ("Whitted shading"), in the tracer precision.
//
// One camera ray at a time, recursively (depth 0 = camera ray, children need depth + 1 <=
// plan.max_depth and a weight that is not all zero; camera_shading.h traces the rays of kPacket
// camera hits together where packets apply, with the same results). Ray masks: camera
// VIS_CAMERA, reflection VIS_REFLECTION, refraction VIS_TRANSMISSION, shadow VIS_SHADOW.
// Secondary rays start at offset_ray_origin(p, p_err, ngf, w) (offset.h) with tmin = 0;
// reflection/refraction rays have tmax = inf; shadow rays go from the offset origin o to the
// light sample q: direction normalize(q - o), tmax = |q - o| (1 - 1e-4) (sun: direction wi,
// tmax = inf).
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
    uint64_t shadow_in_packets = 0;     // of the shadow rays, those traced in packets (a statistic)
    uint64_t secondary_in_packets = 0;  // of the reflection and refraction rays, likewise
    RayCounts &operator+=(const RayCounts &o) {
        camera += o.camera; shadow += o.shadow; reflection += o.reflection; refraction += o.refraction;
        shadow_in_packets += o.shadow_in_packets;
        secondary_in_packets += o.secondary_in_packets;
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

// A reflection or refraction ray of a shading point: the ray, its visibility mask
// (kVisReflection / kVisTransmission) and the weight its radiance is multiplied by.
template <typename Real>
struct SecondaryRay {
    Ray<Real> ray;
    unsigned mask = 0;
    Vec3<Real> weight;
};

// The answers a caller traced for one shading point's single-sample lights (camera_shading.h):
// light li's slot is slot[li] (-1: none); for a slot s, occluded[s] (1 occluded, 0 not, -1 not
// given: direct() works it out itself) and, where given, sample[s], the light sample its shadow
// ray was made from.
template <typename Real>
struct GivenShadows {
    const int32_t *slot = nullptr;
    const int8_t *occluded = nullptr;
    const LightSample<Real> *sample = nullptr;
};

// Area-light samples gathered per occluded_batch call (direct()): four packets.
constexpr int kShadowChunk = 4 * kPacket;

template <typename Real>
class Shader {
public:
    Shader(const Tracer<Real> &tracer, const ShadeView &view);
    // This shader for another tracer of the same scene (a replica, replicas.h): the same
    // materials, lights and world, its queries traced by `tracer`.
    Shader rebound(const Tracer<Real> &tracer) const {
        Shader s(*this);
        s.tracer_ = &tracer;
        return s;
    }

    // Radiance along `ray` (a camera ray when depth == 0); fills *first when given.
    Vec3<Real> li(const Ray<Real> &ray, int depth, unsigned mask, const EffectPlanC &plan, RayCounts &counts,
                  FirstHit<Real> *first) const;
    // The same with the closest hit of `ray` already found (rec = tracer.intersect(ray, mask), e.g.
    // by a packet of camera rays, tracer_packet.h).
    Vec3<Real> li_hit(const Ray<Real> &ray, const HitRecord<Real> &rec, int depth, const EffectPlanC &plan,
                      RayCounts &counts, FirstHit<Real> *first) const;

    // The rays of camera hits in packets (camera_shading.h). A light with one sample (point,
    // spot, sun, or an area light of 1 x 1) gets one shadow ray per shading point.
    // single_shadow_rays: the shadow rays direct() would trace from the finite surface h of a
    // hit of `ray`, towards the single-sample lights, in light order (rays[k] towards light
    // lights[k], made from light sample samples[k]); returns their number, at most num_lights().
    // secondary_rays: the reflection / refraction rays li_surface traces from h at `depth`, in
    // the order it adds their radiance (at most 2; none for diffuse surfaces).
    // li_surface: li_hit for that surface, given where not nullptr: the answers of its
    // single-sample lights' shadow rays (GivenShadows), so that direct() does not trace them
    // again, and given_secondary[k] the closest hit of secondary ray k.
    // num_single_shadow_lights: how many single-sample lights the plan traces shadow rays to;
    // single_shadow_light: whether light li is one of them.
    // secondary_from_triangles: whether a triangle has a material that starts reflection or
    // refraction rays (conductor, dielectric).
    size_t num_single_shadow_lights(const EffectPlanC &plan) const;
    bool single_shadow_light(size_t li, const EffectPlanC &plan) const {
        return traces_shadows_to(li, plan) && single_sample(lights_[li]);
    }
    bool secondary_from_triangles() const { return secondary_from_triangles_; }
    int single_shadow_rays(const Ray<Real> &ray, const SurfaceHit<Real> &h, const EffectPlanC &plan, Ray<Real> *rays,
                           uint32_t *lights, LightSample<Real> *samples) const;
    int secondary_rays(const Ray<Real> &ray, const SurfaceHit<Real> &h, int depth, const EffectPlanC &plan,
                       SecondaryRay<Real> out[2]) const;
    Vec3<Real> li_surface(const Ray<Real> &ray, const HitRecord<Real> &rec, const SurfaceHit<Real> &h, int depth,
                          const EffectPlanC &plan, RayCounts &counts, FirstHit<Real> *first,
                          const GivenShadows<Real> *given_shadows, const HitRecord<Real> *given_secondary) const;

    size_t num_lights() const { return lights_.size(); }
    const Tracer<Real> &tracer() const { return *tracer_; }

private:
    // The normals facing the incoming direction d (ngf, nsf) and whether d hits the front.
    struct Facing {
        bool front;
        Vec3<Real> ngf, nsf;
    };
    static Facing facing(const Vec3<Real> &d, const SurfaceHit<Real> &h);
    int secondary_rays(const Ray<Real> &ray, const SurfaceHit<Real> &h, const Facing &f, int depth,
                       const EffectPlanC &plan, SecondaryRay<Real> out[2]) const;
    static bool single_sample(const LightC<Real> &l) {
        return !(l.kind == kLightAreaRect || l.kind == kLightAreaDisk) || l.samples == 1;
    }
    bool traces_shadows_to(size_t li, const EffectPlanC &plan) const;
    Vec3<Real> shadow_origin(const SurfaceHit<Real> &h, const Vec3<Real> &ngf, const EffectPlanC &plan) const;
    Vec3<Real> direct(const SurfaceHit<Real> &h, const Vec3<Real> &d, const Vec3<Real> &nsf, const Vec3<Real> &ngf,
                      const MaterialC<Real> &m, const EffectPlanC &plan, RayCounts &counts,
                      const GivenShadows<Real> *given_shadows) const;
    bool light_sample(const LightC<Real> &l, int i, int j, const SurfaceHit<Real> &h, const Vec3<Real> &nsf,
                      const Vec3<Real> &ngf, LightSample<Real> &s) const;
    bool shadow_ray(const Vec3<Real> &o, const Vec3<Real> &wi, const Vec3<Real> *q, Ray<Real> &ray) const;

    const Tracer<Real> *tracer_;
    std::vector<MaterialC<Real>> materials_;
    std::vector<LightC<Real>> lights_;
    Vec3<Real> world_;
    bool secondary_from_triangles_ = false;
};

extern template class Shader<float>;
extern template class Shader<double>;

}  // namespace rc
