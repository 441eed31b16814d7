// camera_shading.h - camera rays traced and shaded from depth 0, with the rays their hits start
// gathered into packets.
//
// In: the tracer and its shader, camera rays [b, e) through ray_at(i) -> Ray<Real>, the effect
// plan, whether packets are on. Out: sink(i, radiance, first hit) for every ray, in index order;
// the camera rays (and the shader's secondary rays) added to counts; returns the camera rays
// traced in packets.
//
// Ray by ray, each hit is shaded by Shader::li_hit, which traces its shadow, reflection and
// refraction rays one at a time. Where packets can apply (Tracer::packets_apply), the hits are
// instead shaded kPacket at a time, and the rays they start are traced together first:
//   - shadow rays towards single-sample lights (point, spot, sun, 1 x 1 area;
//     Shader::single_shadow_rays), light by light, by occluded_batch;
//   - reflection and refraction rays of triangle hits (Shader::secondary_rays), kind by kind, by
//     intersect_batch; only when some triangle has a conductor or dielectric material
//     (Shader::secondary_from_triangles). Analytic spheres' rays are left out: gathering them
//     made the Whitted scene (mirror and glass spheres, 640x480, 1 spp) 3.5 % slower, as
//     their reflections diverge and their refracted rays start inside them.
// Shader::li_surface then takes those answers. The batch queries answer as ray by ray, so the
// radiance and the counts are those of li_hit, bit for bit; shadow_in_packets and
// secondary_in_packets count the rays traced in packets. Deeper bounces are shaded ray by ray.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "shade.h"

namespace rc {

namespace camera_shading_detail {

// The packet path of shade_camera_rays; kSecondary: gather the triangle hits' reflection and
// refraction rays too (a separate instantiation, so that scenes without them run no part of it).
template <bool kSecondary, typename Real, typename RayAt, typename Sink>
size_t shade_gathered(const Tracer<Real> &tracer, const Shader<Real> &shader, size_t b, size_t e,
                      const EffectPlanC &plan, RayCounts &counts, RayAt &&ray_at, Sink &&sink) {
    const size_t NL = shader.num_lights();
    const size_t NS = shader.num_single_shadow_lights(plan);  // shadow rays per hit, at most
    struct Pending {
        size_t i;
        Ray<Real> ray;
        HitRecord<Real> rec;
        SurfaceHit<Real> h;
        bool surface;  // rec hit and h is finite
    };
    Pending pend[kPacket];
    // Shadow rays of the pending hits; their answers and samples by pending hit and light slot
    // (the single-sample lights the plan traces, numbered 0 .. NS - 1: slot[li]).
    std::vector<Ray<Real>> shadow(kPacket * NS);
    std::vector<LightSample<Real>> sample(kPacket * NS), sample_of(kPacket * NS);  // by ray; by hit, slot
    std::vector<uint32_t> light(kPacket * NS), owner(kPacket * NS), by_light(kPacket * NS), per_light(NL + 1);
    std::vector<int8_t> occluded(kPacket * NS);
    std::vector<int32_t> slot(NL, -1);
    for (size_t li = 0, s = 0; li < NL; ++li)
        if (shader.single_shadow_light(li, plan)) slot[li] = int32_t(s++);
    bool occ[kPacket * 4];
    // Secondary rays: pending hit k's are sec[2k], sec[2k + 1]; their closest hits sec_rec.
    SecondaryRay<Real> sec[kSecondary ? 2 * kPacket : 1];
    HitRecord<Real> sec_rec[kSecondary ? 2 * kPacket : 1];
    uint32_t of_kind[kSecondary ? 2 * kPacket : 1];
    int n_sec[kPacket] = {};
    int n = 0;
    auto flush = [&]() {
        size_t total = 0;
        for (int k = 0; k < n; ++k) {
            n_sec[k] = 0;
            if (!pend[k].surface) continue;
            const int m = shader.single_shadow_rays(pend[k].ray, pend[k].h, plan, shadow.data() + total,
                                                    light.data() + total, sample.data() + total);
            std::fill(owner.begin() + std::ptrdiff_t(total), owner.begin() + std::ptrdiff_t(total + size_t(m)), k);
            total += size_t(m);
            if constexpr (kSecondary)
                if (tracer.hit_triangle(pend[k].rec))
                    n_sec[k] = shader.secondary_rays(pend[k].ray, pend[k].h, 0, plan, &sec[2 * k]);
        }
        // Light by light (a stable counting sort on the light), each light's rays in chunks of
        // four packets, so that no packet mixes two lights' rays.
        std::fill(per_light.begin(), per_light.end(), 0u);
        for (size_t s = 0; s < total; ++s) ++per_light[light[s] + 1];
        for (size_t l = 1; l <= NL; ++l) per_light[l] += per_light[l - 1];
        for (size_t s = 0; s < total; ++s) by_light[per_light[light[s]]++] = uint32_t(s);
        // per_light[l] is now the end of light l's range (and the start of light l + 1's).
        std::fill(occluded.begin(), occluded.begin() + std::ptrdiff_t(size_t(n) * NS), int8_t(-1));
        for (size_t l = 0, s_begin = 0; l < NL; s_begin = per_light[l++]) {
            for (size_t s0 = s_begin; s0 < per_light[l]; s0 += kPacket * 4) {
                const size_t m = std::min(per_light[l] - s0, size_t(kPacket * 4));
                counts.shadow_in_packets += occluded_batch(tracer, 0, m, kVisShadow, true,
                                                           [&](size_t s) { return shadow[by_light[s0 + s]]; }, occ);
                for (size_t s = 0; s < m; ++s) {
                    const uint32_t r = by_light[s0 + s];
                    const size_t at = size_t(owner[r]) * NS + size_t(slot[light[r]]);
                    occluded[at] = occ[s] ? 1 : 0;
                    sample_of[at] = sample[r];
                }
            }
        }
        if constexpr (kSecondary) {
            // Reflection rays of every pending hit, then refraction rays, each kind with its mask.
            for (const unsigned mask : {unsigned(kVisReflection), unsigned(kVisTransmission)}) {
                size_t m = 0;
                for (int k = 0; k < n; ++k)
                    for (int j = 0; j < n_sec[k]; ++j)
                        if (sec[2 * k + j].mask == mask) of_kind[m++] = uint32_t(2 * k + j);
                if (m == 0) continue;
                counts.secondary_in_packets += intersect_batch(
                    tracer, 0, m, mask, true, [&](size_t s) { return sec[of_kind[s]].ray; },
                    [&](size_t s, const Ray<Real> &, const HitRecord<Real> &rec) { sec_rec[of_kind[s]] = rec; });
            }
        }
        for (int k = 0; k < n; ++k) {
            FirstHit<Real> fh;
            ++counts.camera;
            const Pending &p = pend[k];
            const HitRecord<Real> *given = kSecondary && n_sec[k] ? &sec_rec[kSecondary ? 2 * k : 0] : nullptr;
            GivenShadows<Real> answers;  // none without single-sample shadow lights
            if (NS) answers = {slot.data(), occluded.data() + size_t(k) * NS, sample_of.data() + size_t(k) * NS};
            const Vec3<Real> L = p.surface ? shader.li_surface(p.ray, p.rec, p.h, 0, plan, counts, &fh,
                                                               NS ? &answers : nullptr, given)
                                           : shader.li_hit(p.ray, p.rec, 0, plan, counts, &fh);
            sink(p.i, L, fh);
        }
        n = 0;
    };
    const size_t in_packets = intersect_batch(tracer, b, e, kVisCamera, true, ray_at,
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

}  // namespace camera_shading_detail

template <typename Real, typename RayAt, typename Sink>
size_t shade_camera_rays(const Tracer<Real> &tracer, const Shader<Real> &shader, size_t b, size_t e, bool packets,
                         const EffectPlanC &plan, RayCounts &counts, RayAt &&ray_at, Sink &&sink) {
    const bool secondary =
        (plan.reflection || plan.refraction) && plan.max_depth > 0 && shader.secondary_from_triangles();
    const bool shadows = shader.num_single_shadow_lights(plan) > 0;
    if (packets && tracer.packets_apply() && (shadows || secondary)) {
        if (secondary)
            return camera_shading_detail::shade_gathered<true>(tracer, shader, b, e, plan, counts, ray_at, sink);
        return camera_shading_detail::shade_gathered<false>(tracer, shader, b, e, plan, counts, ray_at, sink);
    }
    return intersect_batch(tracer, b, e, kVisCamera, packets, ray_at,
                           [&](size_t i, const Ray<Real> &ray, const HitRecord<Real> &rec) {
        FirstHit<Real> fh;
        ++counts.camera;
        const Vec3<Real> L = shader.li_hit(ray, rec, 0, plan, counts, &fh);
        sink(i, L, fh);
    });
}

}  // namespace rc
