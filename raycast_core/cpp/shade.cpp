// shade.cpp - the Whitted integrator (shade.h), following docs/core-api.md "Whitted shading".
#include "shade.h"

namespace rc {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kShadowEpsilon = 1e-4;  // occluders in the last 0.01 % of a shadow segment are ignored

template <typename Real>
bool all_zero(const Vec3<Real> &v) { return v.x == 0 && v.y == 0 && v.z == 0; }

template <typename Real>
Real smoothstep01(Real x) {
    x = std::min(std::max(x, Real(0)), Real(1));
    return x * x * (Real(3) - Real(2) * x);
}

// Shirley-Chiu concentric map of a point (a, b) of [-1, 1]^2 to the unit disk (pbrt-v4
// SampleUniformDiskConcentric after its 2u - 1 step).
template <typename Real>
void concentric_disk(Real a, Real b, Real &x, Real &y) {
    if (a == 0 && b == 0) { x = y = 0; return; }
    Real r, theta;
    if (std::abs(a) > std::abs(b)) {
        r = a;
        theta = Real(kPi / 4) * (b / a);
    } else {
        r = b;
        theta = Real(kPi / 2) - Real(kPi / 4) * (a / b);
    }
    x = r * std::cos(theta);
    y = r * std::sin(theta);
}

// Mirror direction about nsf; falls back to ngf when the shading normal would send it below the
// geometric surface.
template <typename Real>
Vec3<Real> reflect_dir(const Vec3<Real> &d, const Vec3<Real> &nsf, const Vec3<Real> &ngf) {
    Vec3<Real> r = d - (Real(2) * dot(d, nsf)) * nsf;
    if (dot(r, ngf) <= 0) r = d - (Real(2) * dot(d, ngf)) * ngf;
    return r;
}

}  // namespace

template <typename Real>
Shader<Real>::Shader(const Tracer<Real> &tracer, const ShadeView &v) : tracer_(&tracer) {
    materials_.resize(v.M);
    for (size_t i = 0; i < v.M; ++i) {
        MaterialC<Real> &m = materials_[i];
        m.kind = v.mat_kind[i];
        m.color = load3<Real>(v.mat_color + 3 * i);
        m.emission = load3<Real>(v.mat_emission + 3 * i);
        m.phong = load3<Real>(v.mat_phong + 3 * i);
        m.ior = Real(v.mat_ior[i]);
        m.phong_exponent = Real(v.mat_phong_exponent[i]);
        m.has_phong = !all_zero(m.phong);
    }
    lights_.resize(v.L);
    for (size_t i = 0; i < v.L; ++i) {
        LightC<Real> &l = lights_[i];
        l.kind = v.light_kind[i];
        l.samples = v.light_samples[i];
        l.position = load3<Real>(v.light_position + 3 * i);
        l.direction = load3<Real>(v.light_direction + 3 * i);
        l.radiance = load3<Real>(v.light_radiance + 3 * i);
        l.u = load3<Real>(v.light_u + 3 * i);
        l.v = load3<Real>(v.light_v + 3 * i);
        l.cos_half = Real(v.light_cos_half[i]);
        l.blend = Real(v.light_blend[i]);
        const Real uv = length(cross(l.u, l.v));
        l.area = l.kind == kLightAreaDisk ? Real(kPi) * uv : Real(4) * uv;
    }
    world_ = load3<Real>(v.world_color);
    for (size_t id = 0; id < tracer.num_triangles() && !secondary_from_triangles_; ++id)
        secondary_from_triangles_ = materials_[size_t(tracer.material_of(int32_t(id)))].kind != kMatDiffuse;
}

// Shadow ray from the offset origin o towards the light sample q (nullptr: the sun, direction
// wi); false when there is nothing to trace (q is the origin itself: nothing in between).
template <typename Real>
bool Shader<Real>::shadow_ray(const Vec3<Real> &o, const Vec3<Real> &wi, const Vec3<Real> *q, Ray<Real> &sr) const {
    sr.o = o;
    sr.tmin = 0;
    if (q) {
        const Vec3<Real> v = *q - sr.o;
        const Real dist = length(v);
        if (!(dist > 0)) return false;
        sr.d = v / dist;
        sr.tmax = dist * Real(1 - kShadowEpsilon);
    } else {
        sr.d = wi;
        sr.tmax = std::numeric_limits<Real>::infinity();
    }
    return true;
}

// Light sample (i, j) of l (area lights: cell (i, j) of S x S; others: i = j = 0) seen from h:
// false when it contributes exactly nothing (below the surface or the light, outside a spot cone,
// E == 0). Otherwise wi, E (irradiance at normal incidence), cos_s = nsf.wi and q (the sample
// point; unused for the sun).
template <typename Real>
bool Shader<Real>::light_sample(const LightC<Real> &l, int i, int j, const SurfaceHit<Real> &h, const Vec3<Real> &nsf,
                                const Vec3<Real> &ngf, LightSample<Real> &s) const {
    const bool area = l.kind == kLightAreaRect || l.kind == kLightAreaDisk;
    const int S = area ? l.samples : 1;
    Real dist = 0;
    if (l.kind == kLightSun) {
        s.wi = -l.direction;
        s.E = l.radiance;
    } else {
        s.q = l.position;
        if (area) {
            Real a = Real(2) * (Real(i) + Real(0.5)) / Real(S) - Real(1);
            Real b = Real(2) * (Real(j) + Real(0.5)) / Real(S) - Real(1);
            if (l.kind == kLightAreaDisk) concentric_disk(a, b, a, b);
            s.q = l.position + a * l.u + b * l.v;
        }
        const Vec3<Real> v = s.q - h.p;
        dist = length(v);
        if (!(dist > 0)) return false;
        s.wi = v / dist;
    }
    s.cos_s = dot(nsf, s.wi);
    if (s.cos_s <= 0 || dot(ngf, s.wi) <= 0) return false;
    if (l.kind == kLightPoint) {
        s.E = l.radiance / (dist * dist);
    } else if (l.kind == kLightSpot) {
        const Real cos_theta = -dot(s.wi, l.direction);
        Real falloff;
        if (cos_theta <= l.cos_half) falloff = 0;
        else if (l.blend == 0) falloff = 1;
        else falloff = smoothstep01((cos_theta - l.cos_half) / ((Real(1) - l.cos_half) * l.blend));
        s.E = l.radiance * (falloff / (dist * dist));
    } else if (area) {
        const Real cos_l = -dot(s.wi, l.direction);
        if (cos_l <= 0) return false;
        s.E = l.radiance * (cos_l * (l.area / Real(S * S)) / (dist * dist));
    }
    // Effect economy: a sample that contributes exactly nothing (outside a spot cone, zero power,
    // E underflowed) traces no shadow ray.
    return !all_zero(s.E);
}

template <typename Real>
bool Shader<Real>::traces_shadows_to(size_t li, const EffectPlanC &plan) const {
    return plan.shadows && li < plan.shadow_lights.size() && plan.shadow_lights[li];
}

template <typename Real>
size_t Shader<Real>::num_single_shadow_lights(const EffectPlanC &plan) const {
    size_t n = 0;
    for (size_t li = 0; li < lights_.size(); ++li) n += single_shadow_light(li, plan);
    return n;
}

template <typename Real>
typename Shader<Real>::Facing Shader<Real>::facing(const Vec3<Real> &d, const SurfaceHit<Real> &h) {
    Facing f;
    f.front = dot(d, h.ng) < 0;
    const Real sigma = f.front ? Real(1) : Real(-1);
    f.ngf = sigma * h.ng;
    f.nsf = sigma * (dot(h.ns, h.ng) >= 0 ? h.ns : -h.ns);
    return f;
}

template <typename Real>
Vec3<Real> Shader<Real>::shadow_origin(const SurfaceHit<Real> &h, const Vec3<Real> &ngf,
                                       const EffectPlanC &plan) const {
    const TracerOptions &opt = tracer_->options();
    return plan.shadows ? offset_ray_origin(h.p, h.p_err, ngf, ngf, opt.offset, Real(opt.fixed_epsilon)) : h.p;
}

// The shadow rays of direct()'s loop over single-sample lights, made by the same calls in the
// same order: a light it traces a shadow ray to (traces_shadows_to), whose sample contributes
// (light_sample) and gives a ray (shadow_ray).
template <typename Real>
int Shader<Real>::single_shadow_rays(const Ray<Real> &ray, const SurfaceHit<Real> &h, const EffectPlanC &plan,
                                     Ray<Real> *rays, uint32_t *lights, LightSample<Real> *samples) const {
    if (materials_[size_t(h.material)].kind != kMatDiffuse) return 0;  // direct() runs for diffuse only
    const Facing f = facing(ray.d, h);
    const Vec3<Real> origin = shadow_origin(h, f.ngf, plan);
    int n = 0;
    for (size_t li = 0; li < lights_.size(); ++li) {
        if (!single_shadow_light(li, plan)) continue;
        const LightC<Real> &l = lights_[li];
        LightSample<Real> s;
        if (!light_sample(l, 0, 0, h, f.nsf, f.ngf, s)) continue;
        if (!shadow_ray(origin, s.wi, l.kind == kLightSun ? nullptr : &s.q, rays[n])) continue;
        samples[n] = s;
        lights[n++] = uint32_t(li);
    }
    return n;
}

template <typename Real>
Vec3<Real> Shader<Real>::direct(const SurfaceHit<Real> &h, const Vec3<Real> &d, const Vec3<Real> &nsf,
                                const Vec3<Real> &ngf, const MaterialC<Real> &m, const EffectPlanC &plan,
                                RayCounts &counts, const GivenShadows<Real> *given_shadows) const {
    Vec3<Real> L(0, 0, 0);
    // Every shadow ray starts at offset_ray_origin(p, p_err, ngf, wi): a light sample only gets
    // one when ngf.wi > 0 (light_sample), so the offset side is +ngf for all of them and the
    // origin is computed once, with w = ngf.
    const Vec3<Real> origin = shadow_origin(h, ngf, plan);
    const Vec3<Real> diffuse = m.color * Real(1 / kPi);
    const Real phong_norm = (m.phong_exponent + Real(8)) * Real(1 / (8 * kPi));
    auto add = [&](const LightSample<Real> &s) {
        L += diffuse * s.E * s.cos_s;
        if (m.has_phong) {
            const Vec3<Real> hv = normalize(s.wi - d);
            const Real spec = std::pow(std::max(Real(0), dot(nsf, hv)), m.phong_exponent);
            L += m.phong * s.E * (phong_norm * spec * s.cos_s);
        }
    };
    for (size_t li = 0; li < lights_.size(); ++li) {
        const LightC<Real> &l = lights_[li];
        const bool trace = traces_shadows_to(li, plan);
        const bool area = l.kind == kLightAreaRect || l.kind == kLightAreaDisk;
        const bool sun = l.kind == kLightSun;
        const int S = area ? l.samples : 1;
        if (area && trace && plan.packets && S * S >= kPacket) {
            // The S x S shadow rays of one shading point share their origin: up to kShadowChunk
            // contributing samples are gathered, traced by occluded_batch (in packets where the
            // packet path applies, the same answers as ray by ray) and summed in sample order,
            // so the radiance is the loop's below, bit for bit.
            LightSample<Real> buf[kShadowChunk];
            Ray<Real> rays[kShadowChunk];
            bool occluded[kShadowChunk];
            int n = 0, traced = 0;
            auto flush = [&]() {
                counts.shadow += uint64_t(traced);
                counts.shadow_in_packets += occluded_batch(*tracer_, 0, size_t(traced), kVisShadow, true,
                                                           [&](size_t k) { return rays[k]; }, occluded);
                for (int k = 0, r = 0; k < n; ++k)
                    if (!(buf[k].traced && occluded[r++])) add(buf[k]);
                n = traced = 0;
            };
            for (int i = 0; i < S; ++i) {
                for (int j = 0; j < S; ++j) {
                    LightSample<Real> &s = buf[n];
                    if (!light_sample(l, i, j, h, nsf, ngf, s)) continue;
                    s.traced = shadow_ray(origin, s.wi, &s.q, rays[traced]);
                    traced += s.traced;
                    if (++n == kShadowChunk) flush();
                }
            }
            if (n) flush();
            continue;
        }
        for (int i = 0; i < S; ++i) {
            for (int j = 0; j < S; ++j) {
                // The caller's answer for this light's one shadow ray (single_shadow_rays made it
                // with the calls below, so its sample is this one and its ray was traced).
                const int32_t slot = given_shadows && S == 1 ? given_shadows->slot[li] : -1;
                const int8_t given = slot >= 0 ? given_shadows->occluded[slot] : int8_t(-1);
                LightSample<Real> s;
                if (given >= 0) {
                    ++counts.shadow;
                    if (given == 1) continue;
                    add(given_shadows->sample[slot]);
                    continue;
                }
                if (!light_sample(l, i, j, h, nsf, ngf, s)) continue;
                if (trace) {
                    Ray<Real> sr;
                    if (shadow_ray(origin, s.wi, sun ? nullptr : &s.q, sr)) {
                        ++counts.shadow;
                        if (tracer_->occluded(sr, kVisShadow)) continue;
                    }
                }
                add(s);
            }
        }
    }
    return L;
}

template <typename Real>
Vec3<Real> Shader<Real>::li(const Ray<Real> &ray, int depth, unsigned mask, const EffectPlanC &plan,
                            RayCounts &counts, FirstHit<Real> *first) const {
    return li_hit(ray, tracer_->intersect(ray, mask), depth, plan, counts, first);
}

template <typename Real>
Vec3<Real> Shader<Real>::li_hit(const Ray<Real> &ray, const HitRecord<Real> &rec, int depth, const EffectPlanC &plan,
                                RayCounts &counts, FirstHit<Real> *first) const {
    if (rec.prim < 0) return world_;
    const SurfaceHit<Real> h = tracer_->surface(ray, rec);
    if (!h.finite()) return world_;                // overflowed record: a miss, as in intersect
    return li_surface(ray, rec, h, depth, plan, counts, first, nullptr, nullptr);
}

template <typename Real>
Vec3<Real> Shader<Real>::li_surface(const Ray<Real> &ray, const HitRecord<Real> &rec, const SurfaceHit<Real> &h,
                                    int depth, const EffectPlanC &plan, RayCounts &counts, FirstHit<Real> *first,
                                    const GivenShadows<Real> *given_shadows,
                                    const HitRecord<Real> *given_secondary) const {
    const Vec3<Real> &d = ray.d;
    const Facing f = facing(d, h);
    const Vec3<Real> ngf = f.ngf, nsf = f.nsf;
    if (first) {
        first->hit = true;
        first->t = rec.t;
        first->p = h.p;
        first->nsf = nsf;
        first->object = h.object;
        first->material = h.material;
    }
    const MaterialC<Real> &m = materials_[size_t(h.material)];
    Vec3<Real> L = m.emission;
    if (m.kind == kMatDiffuse) return L + direct(h, d, nsf, ngf, m, plan, counts, given_shadows);
    SecondaryRay<Real> sec[2];
    const int n = secondary_rays(ray, h, f, depth, plan, sec);
    for (int k = 0; k < n; ++k) {
        if (sec[k].mask == kVisReflection) ++counts.reflection;
        else ++counts.refraction;
        const Vec3<Real> Li = given_secondary ? li_hit(sec[k].ray, given_secondary[k], depth + 1, plan, counts, nullptr)
                                              : li(sec[k].ray, depth + 1, sec[k].mask, plan, counts, nullptr);
        L += sec[k].weight * Li;
    }
    return L;
}

// Conductor: the mirror ray weighted by color. Dielectric: the Fresnel-weighted mirror ray and
// the refracted ray weighted by (1 - F) color (none under total internal reflection). Each needs
// depth + 1 <= max_depth, its effect in the plan and a weight that is not all zero.
template <typename Real>
int Shader<Real>::secondary_rays(const Ray<Real> &ray, const SurfaceHit<Real> &h, int depth, const EffectPlanC &plan,
                                 SecondaryRay<Real> out[2]) const {
    return secondary_rays(ray, h, facing(ray.d, h), depth, plan, out);
}

template <typename Real>
int Shader<Real>::secondary_rays(const Ray<Real> &ray, const SurfaceHit<Real> &h, const Facing &f, int depth,
                                 const EffectPlanC &plan, SecondaryRay<Real> out[2]) const {
    const MaterialC<Real> &m = materials_[size_t(h.material)];
    if (m.kind == kMatDiffuse || depth + 1 > plan.max_depth) return 0;
    const Vec3<Real> &d = ray.d;
    const Vec3<Real> &ngf = f.ngf, &nsf = f.nsf;
    const TracerOptions &opt = tracer_->options();
    const Real eps = Real(opt.fixed_epsilon);
    int n = 0;
    // side: the direction whose sign against ngf picks the offset side (refraction: always -ngf).
    auto child = [&](const Vec3<Real> &w, const Vec3<Real> &side, unsigned mask, const Vec3<Real> &weight) {
        SecondaryRay<Real> &c = out[n++];
        c.ray.o = offset_ray_origin(h.p, h.p_err, ngf, side, opt.offset, eps);
        c.ray.d = w;
        c.ray.tmin = 0;
        c.ray.tmax = std::numeric_limits<Real>::infinity();
        c.mask = mask;
        c.weight = weight;
    };
    if (m.kind == kMatConductor) {
        if (plan.reflection && !all_zero(m.color)) {
            const Vec3<Real> rdir = reflect_dir(d, nsf, ngf);
            child(rdir, rdir, kVisReflection, m.color);
        }
    } else if (m.kind == kMatDielectric) {
        const Real eta = f.front ? Real(1) / m.ior : m.ior;
        const Real cos_i = std::min(std::max(-dot(d, nsf), Real(0)), Real(1));
        const Real sin2_t = eta * eta * (Real(1) - cos_i * cos_i);
        const bool tir = sin2_t >= 1;
        Real F = 1, cos_t = 0;
        if (!tir) {
            cos_t = std::sqrt(Real(1) - sin2_t);
            const Real rs = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
            const Real rp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
            F = (rs * rs + rp * rp) * Real(0.5);
        }
        if (plan.reflection && F > 0) {
            const Vec3<Real> rdir = reflect_dir(d, nsf, ngf);
            child(rdir, rdir, kVisReflection, Vec3<Real>(F, F, F));  // F * v == (F, F, F) * v exactly
        }
        const Vec3<Real> tint = (Real(1) - F) * m.color;
        if (plan.refraction && !tir && !all_zero(tint)) {
            const Vec3<Real> wt = normalize(eta * d + (eta * cos_i - cos_t) * nsf);
            child(wt, -ngf, kVisTransmission, tint);
        }
    }
    return n;
}

template class Shader<float>;
template class Shader<double>;

}  // namespace rc
