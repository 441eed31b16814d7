// tracer.h - the scene in the tracer precision, its BVH, and the per-ray queries: closest hit,
// any hit (occlusion), and the surface record of a hit.
//
// Global primitive ids are [triangles | spheres | planes] (raycast_core/scene.py). Triangles and
// spheres live in the BVH (bvh.h); planes are tested one by one after it. Slot data (primitive
// data in BVH leaf order, 9 Reals per slot): triangle p0, p1, p2; sphere c, r (rest unused).
// Every leaf starts at a slot that is a multiple of 4 (padding slots between leaves), so the
// float32 tracer also keeps slots [4p, 4p + 4) as one SoA packet (TriPack4) and its watertight
// closest/any-hit queries test 4 triangles per pass (SSE, edge functions in SSE2 or AVX registers:
// edge4.h) when every primitive is visible to the
// query (the BLAS's bvh.uniform_vis & mask); results are the scalar test's (see test_pack).
//
// Closest hit: the smallest t with tmin < t < tmax over all primitives visible to the query mask
// (object_visibility & mask != 0); equal t are broken by the smallest prim_id, so the answer does
// not depend on the BVH layout or traversal order. To let ties through, the search limit after a
// hit at t is next_float_up(t) (tests accept t < limit strictly) and `accept` compares ids.
// Invalid rays (ray.h) miss without traversal. Triangles degenerate in Real (zero cross product
// after conversion) are left out of the BVH.
//
// Two-level tracers (two_level = true): one bottom-level BVH (Blas) per maximal run of
// consecutive triangles (then spheres) of one object, in world space (no instance transforms:
// the same slot data and tests as the single BVH), and a top-level BVH (tlas_) over the BLAS
// root boxes whose leaves are BLASes; the closest hit keeps the same (t, id) rule across BLASes
// (slot ids are local, global id = blas_base_ + slot id), so results are bit-identical to the
// single-level tracer. BLASes are shared (shared_ptr) with a previous two-level tracer when the
// run's Real-precision geometry is bit-identical (hash, then memcmp). The single-level tracer is
// one Blas with global ids (base 0) and no top level.
//
// Member definitions elsewhere (included at the end): tracer_build.h (slot data, two-level
// build, replicas), tracer_pack4.h (the 4-triangle test), tracer_packet.h (coherent ray
// packets), root_cull.h (the root-box test of the batch loops).
#pragma once

#include <cstring>
#include <memory>
#include <stdexcept>
#include <unordered_map>
#include <vector>

#include "bvh.h"
#include "edge4.h"
#include "frustum.h"
#include "hit_record.h"
#include "offset.h"
#include "pack_ray.h"
#include "plane.h"
#include "sphere.h"
#include "threads.h"
#include "triangle.h"
#include "watertight8.h"

namespace rc {

// Borrowed views of the validated scene arrays (see raycast_core/scene.py for shapes).
struct SceneView {
    const double *positions = nullptr; size_t V = 0;
    const int32_t *triangles = nullptr; size_t T = 0;
    const float *corner_normals = nullptr;            // (T,3,3)
    const int32_t *tri_material = nullptr, *tri_object = nullptr;
    const double *sphere_center = nullptr, *sphere_radius = nullptr; size_t S = 0;
    const int32_t *sphere_material = nullptr, *sphere_object = nullptr;
    const double *plane_point = nullptr, *plane_normal = nullptr; size_t P = 0;
    const int32_t *plane_material = nullptr, *plane_object = nullptr;
    const uint8_t *object_visibility = nullptr; size_t O = 0;
};

struct TracerOptions {
    TriangleTest triangle_test = TriangleTest::watertight;
    SphereTest sphere_test = SphereTest::robust;
    OffsetStrategy offset = OffsetStrategy::error_bounds;
    double fixed_epsilon = 1e-4;
    int threads = 0;
};

template <typename Real>
class Tracer {
#if RC_BVH_SSE
    // Slots [4p, 4p + 4) as SoA: v[3 * vertex + axis][lane]; id -1 for a sphere or padding lane.
    struct alignas(16) TriPack4 {
        float v[9][4];
        int32_t id[4];
    };
#endif
    // One bottom-level BVH and its slot data. Slot ids are local: the global id is
    // blas_base_[b] + slot id; ids below tri_end are triangles, the others spheres.
    struct Blas {
        Bvh bvh;
        size_t tri_end = 0;
        HugeVector<Real> slot_geom;
        std::vector<int32_t> slot_id;
        std::vector<uint8_t> slot_vis;
#if RC_BVH_SSE
        HugeVector<TriPack4> packs;  // float32 tracers only
#endif
        // Two-level reuse key: the run's input geometry in Real (9 per triangle: p0 p1 p2;
        // 4 per sphere: c r), compared bit for bit; hash of it and the kind.
        bool spheres = false;
        std::vector<Real> key;
        uint64_t hash = 0;
    };

public:
    // two_level: one bottom-level BVH (BLAS) per run of primitives of one object (triangles and
    // spheres apart) plus a top-level BVH over their bounds; reuse (two-level tracers of the same
    // precision only): BLASes whose run geometry is bit-identical to one of reuse's are shared.
    Tracer(const SceneView &s, const TracerOptions &opt, bool two_level = false, const Tracer *reuse = nullptr)
        : opt_(opt), T_(s.T), S_(s.S), P_(s.P), two_level_(two_level) {
        pos_.resize(3 * s.V);
        for (size_t i = 0; i < 3 * s.V; ++i) pos_[i] = Real(s.positions[i]);
        tris_.assign(s.triangles, s.triangles + 3 * s.T);
        cn_.assign(s.corner_normals, s.corner_normals + 9 * s.T);
        const size_t N = s.T + s.S + s.P;
        material_.resize(N);
        object_.resize(N);
        for (size_t i = 0; i < s.T; ++i) { material_[i] = s.tri_material[i]; object_[i] = s.tri_object[i]; }
        for (size_t i = 0; i < s.S; ++i) { material_[T_ + i] = s.sphere_material[i]; object_[T_ + i] = s.sphere_object[i]; }
        for (size_t i = 0; i < s.P; ++i) { material_[T_ + S_ + i] = s.plane_material[i]; object_[T_ + S_ + i] = s.plane_object[i]; }
        vis_.resize(N);
        for (size_t i = 0; i < N; ++i) vis_[i] = s.object_visibility[object_[i]];
        sc_.resize(3 * s.S);
        sr_.resize(s.S);
        for (size_t i = 0; i < 3 * s.S; ++i) sc_[i] = Real(s.sphere_center[i]);
        for (size_t i = 0; i < s.S; ++i) sr_[i] = Real(s.sphere_radius[i]);
        pq_.resize(3 * s.P);
        pn_.resize(3 * s.P);
        pD_.resize(s.P);
        for (size_t i = 0; i < 3 * s.P; ++i) { pq_[i] = Real(s.plane_point[i]); pn_[i] = Real(s.plane_normal[i]); }
        // D = -n.q from the float64 scene data, rounded once to Real (as the reference does).
        for (size_t i = 0; i < s.P; ++i) pD_[i] = Real(-dot(load3<double>(s.plane_normal + 3 * i), load3<double>(s.plane_point + 3 * i)));

        if (!two_level) {
            // Single level: one BVH over every bounded primitive (global ids, base 0).
            std::vector<BBoxD> boxes;
            std::vector<uint8_t> bvis;
            std::vector<int32_t> ids;
            std::vector<Real> geom;
            boxes.reserve(s.T + s.S);
            for (size_t i = 0; i < s.T; ++i)
                if (add_triangle(i, boxes, geom)) { bvis.push_back(vis_[i]); ids.push_back(int32_t(i)); }
            for (size_t i = 0; i < s.S; ++i) {
                add_sphere(i, boxes, geom);
                bvis.push_back(vis_[T_ + i]);
                ids.push_back(int32_t(T_ + i));
            }
            auto b = std::make_shared<Blas>();
            build_blas(*b, boxes, bvis, ids, geom, T_);
            blases_.push_back(std::move(b));
            blas_base_.push_back(0);
            blas_vis_.push_back(0xFF);
            ++built_;
        } else {
            build_two_level(s, reuse);
        }
    }

    const TracerOptions &options() const { return opt_; }

    // Bvh::traversal_bytes summed over the BLASes (not the small top level): what replicas.h and
    // ray_order.h compare with the L2 cache, and bvh_info's traversal_bytes.
    size_t traversal_bytes() const;
    // A deep copy (every BLAS too, leaf_data re-pointed) that answers every query bit for bit as
    // this one (replicas.h); memory_bytes: what it copies (every array's capacity, BLASes included).
    std::unique_ptr<Tracer> replica() const;
    size_t memory_bytes() const;
    // For tests of replica(): a BLAS or its nodes, slot data or packets shared with other; every
    // BLAS's leaf_data pointing into its own arrays.
    bool shares_blas_memory_with(const Tracer &other) const;
    bool leaf_data_is_own() const;
    const Bvh &bvh() const { return blases_[0]->bvh; }  // single-level tracers: the BVH
    bool two_level() const { return two_level_; }
    const Bvh &tlas() const { return tlas_; }
    size_t num_blas() const { return blases_.size(); }
    const Bvh &blas(size_t i) const { return blases_[i]->bvh; }
    size_t blas_built() const { return built_; }
    size_t blas_reused() const { return reused_; }
    size_t num_primitives() const { return T_ + S_ + P_; }
    size_t num_triangles() const { return T_; }
    int32_t material_of(int32_t prim) const { return material_[size_t(prim)]; }

    // Closest hit with tmin < t < tmax; rec.prim == -1 on a miss.
    HitRecord<Real> intersect(const Ray<Real> &ray, unsigned mask) const {
        return opt_.triangle_test == TriangleTest::watertight ? closest<TriangleTest::watertight>(ray, mask)
                                                              : closest<TriangleTest::moller_trumbore>(ray, mask);
    }

    // Any hit with tmin < t < tmax.
    bool occluded(const Ray<Real> &ray, unsigned mask) const {
        return opt_.triangle_test == TriangleTest::watertight ? any<TriangleTest::watertight>(ray, mask)
                                                              : any<TriangleTest::moller_trumbore>(ray, mask);
    }

    // Coherent packets of K rays (K = kPacket or kWidePacket; frustum.h, tracer_packet.h): when
    // the packet path applies to this tracer, mask and rays, writes out[k] = intersect(rays[k],
    // mask) (or occluded) for every k, bit for bit, and returns true; otherwise false, nothing
    // written (per packet: intersect_batch / occluded_batch, tracer_packet.h).
    template <int K> bool intersect_packet(const Ray<Real> *rays, unsigned mask, HitRecord<Real> *out) const;
    template <int K> bool occluded_packet(const Ray<Real> *rays, unsigned mask, bool *out) const;
    // Whether the packet path can apply at all (float32, watertight test, 8-wide BVHs: AVX2).
    bool packets_apply() const;
    // Rays of rays[0, n) (n a multiple of 8, at most 32) that certainly hit nothing: they miss
    // the root box of the BVH and the scene has no planes. Bit k: rays[k]. 0 where the test does
    // not apply (root_cull.h).
    uint32_t root_misses(const Ray<Real> *rays, size_t n) const;
    float packet_extent() const;  // where it does, the root box's largest side (make_packet's), else 0

    // Whether a hit (rec.prim >= 0) is on a triangle (not an analytic sphere or plane).
    bool hit_triangle(const HitRecord<Real> &rec) const { return size_t(rec.prim) < T_; }

    // Surface record of a hit (rec.prim >= 0).
    SurfaceHit<Real> surface(const Ray<Real> &ray, const HitRecord<Real> &rec) const {
        SurfaceHit<Real> h;
        const size_t id = size_t(rec.prim);
        h.object = object_[id];
        h.material = material_[id];
        if (id < T_) {
            // Only triangles need their BLAS (a scene of planes alone has none: rec.blas is unset).
            const Blas &B = *blases_[rec.blas];
            // The vertices from the hit's slot (rec.slot, set for every triangle hit): the same
            // Real values as vertex(id, c), without the index -> vertex cache misses; the float32
            // packet was just read by the test.
            Vec3<Real> v[3];
#if RC_BVH_SSE
            if constexpr (std::is_same_v<Real, float>) {
                const TriPack4 &pk = B.packs[rec.slot / 4];
                const unsigned l = rec.slot % 4;
                for (int c = 0; c < 3; ++c) v[c] = {pk.v[3 * c][l], pk.v[3 * c + 1][l], pk.v[3 * c + 2][l]};
            } else
#endif
            for (int c = 0; c < 3; ++c) v[c] = load3<Real>(&B.slot_geom[9 * size_t(rec.slot) + 3 * size_t(c)]);
            triangle_hit_point(v[0], v[1], v[2], rec.b0, rec.b1, rec.b2, h.p, h.p_err, h.ng);
            const float *n = &cn_[9 * id];
            const Vec3<Real> ns = rec.b0 * load3<Real>(n) + rec.b1 * load3<Real>(n + 3) + rec.b2 * load3<Real>(n + 6);
            const Real l = length(ns);
            h.ns = (l > 0 && std::isfinite(l)) ? ns / l : h.ng;
        } else if (id < T_ + S_) {
            const size_t k = id - T_;
            sphere_hit_point(ray.o, ray.d, rec.t, load3<Real>(&sc_[3 * k]), sr_[k], h.p, h.p_err, h.ng);
            h.ns = h.ng;
        } else {
            const size_t k = id - T_ - S_;
            plane_hit_point(ray.o, ray.d, rec.t, load3<Real>(&pq_[3 * k]), load3<Real>(&pn_[3 * k]), h.p, h.p_err);
            h.ng = h.ns = load3<Real>(&pn_[3 * k]);
        }
        return h;
    }

private:
    // Every member by value; the BLASes (shared_ptr) stay shared: only replica() uses it.
    Tracer(const Tracer &) = default;
    Tracer &operator=(const Tracer &) = delete;
    // Points B.bvh.leaf_data (what prefetch_children prefetches) at B's own packets or slot data.
    static void point_leaf_data(Blas &B);
    Vec3<Real> vertex(size_t tri, int corner) const {
        return load3<Real>(&pos_[3 * size_t(tris_[3 * tri + size_t(corner)])]);
    }

    // Tests slot s; on a hit inside (tmin, limit) returns true with t and barycentrics.
    // A BLAS's slot arrays as plain pointers (loaded once per BLAS visit, not per slot).
    struct Slots {
        const Real *geom;
        const int32_t *id;
        const uint8_t *vis;
        size_t tri_end;
        explicit Slots(const Blas &B) : geom(B.slot_geom.data()), id(B.slot_id.data()), vis(B.slot_vis.data()), tri_end(B.tri_end) {}
    };
    template <TriangleTest TT>
    bool test_slot(const Slots &B, size_t s, const RayPre<Real> &r, const WatertightRay<Real> &wr, Real limit,
                   TriHit<Real> &h) const {
        const Real *g = B.geom + 9 * s;
        if (size_t(B.id[s]) < B.tri_end) {
            if constexpr (TT == TriangleTest::watertight)
                return intersect_triangle_watertight(wr, g, r.tmin, limit, h);
            else
                return intersect_triangle_mt(r.o, r.d, load3<Real>(g), load3<Real>(g + 3), load3<Real>(g + 6),
                                             r.tmin, limit, h);
        }
        h.b0 = h.b1 = h.b2 = 0;
        return intersect_sphere(opt_.sphere_test, r.o, r.d, load3<Real>(g), g[3], r.tmin, limit, h.t);
    }

#if RC_BVH_SSE
    // Watertight test of the 4 triangles of packet pk (float32), the scalar test's arithmetic lane
    // by lane: the same float operations in the same order (no contraction), the edge functions as
    // differences of exact double products rounded once to float (edge4.h: 2 or 4 lanes per register), the
    // fast acceptance (every vertex conservatively in front of the origin) and, only when a lane
    // needs it, the delta_t bound; so every lane's hit/miss, t and barycentrics are the scalar
    // test's. hit(t, id, b0, b1, b2, slot) returns true to stop. pr: the ray's PackRay (pack_ray.h).
    // Edge: Edge4Sse or Edge4Avx (edge4.h), for the caller's target (definition: tracer_pack4.h).
    template <typename Edge, typename Hit>
    RC_ALWAYS_INLINE bool test_pack(const Blas &B, size_t p, const PackRay &pr, float limit, Hit &&hit) const;
#endif

#if RC_BVH_AVX2
    // The triangles of leaf slots [first, first + count) against the packet rays in ray_bits, rays
    // in the AVX lanes (tracer_packet.h): test_pack's arithmetic, lane by lane, for packets whose
    // rays share the permutation (P.shared_axes).
    // vis_mask != 0: only slots visible to it are tested.
    template <int K, bool kAny, typename Hit>
    RC_TARGET_AVX2 uint32_t leaf_packet_avx2(const Blas &B, uint32_t first, unsigned count, uint32_t ray_bits,
                                             const Packet<K> &P, unsigned vis_mask, Hit &hit) const;
#endif
    template <int K>
    bool packet_setup(const Ray<Real> *rays, unsigned mask, Packet<K> &P) const;
    template <int K>
    void per_ray_setup(const Ray<Real> *rays, const Packet<K> &P, RayPre<Real> *pre, WatertightRay<Real> *wr) const;
    template <int K, bool kAny, typename Accept>
    uint32_t packet_blas(size_t bi, Packet<K> &P, const RayPre<Real> *pre, const WatertightRay<Real> *wr,
                         unsigned mask, Accept &accept) const;
    template <int K, bool kAny, typename Accept>
    uint32_t packet_scene(Packet<K> &P, const RayPre<Real> *pre, const WatertightRay<Real> *wr, unsigned mask,
                          Accept &accept) const;

    // kTwo: the two-level traversal (a separate instantiation, so that the single-level one is
    // the same code as without the top level).
    template <TriangleTest TT>
    HitRecord<Real> closest(const Ray<Real> &ray, unsigned mask) const {
        return two_level_ ? closest_impl<TT, true>(ray, mask) : closest_impl<TT, false>(ray, mask);
    }
    template <TriangleTest TT, bool kTwo>
    HitRecord<Real> closest_impl(const Ray<Real> &ray, unsigned mask) const {
        HitRecord<Real> best;
        if (!ray.valid()) return best;
        const RayPre<Real> r(ray);
        LazyWatertight<Real> lazy(ray);
        Real limit = ray.tmax;
        auto accept = [&](Real t, int32_t id, Real b0, Real b1, Real b2, uint32_t slot = UINT32_MAX, uint32_t bi = 0) {
            if (t < best.t || (t == best.t && id < best.prim)) {
                best.t = t; best.prim = id; best.b0 = b0; best.b1 = b1; best.b2 = b2; best.slot = slot; best.blas = bi;
                limit = next_float_up(t);
            }
        };
        auto visit = [&](size_t bi) {
            const Blas &B = *blases_[bi];
            const int32_t base = blas_base_[bi];
#if RC_BVH_SSE
            // float32 watertight, every primitive of the BLAS visible: 4 triangles per test (same
            // results; the order in which hits are offered does not matter, accept keeps the
            // smallest (t, id)).
            if constexpr (std::is_same_v<Real, float> && TT == TriangleTest::watertight) {
                if (B.bvh.uniform_vis & mask) {
                    auto hit = [&](float t, int32_t id, float b0, float b1, float b2, uint32_t slot) {
                        accept(t, base + id, b0, b1, b2, slot, uint32_t(bi));
                        return false;
                    };
                    auto leaf = [&](auto edge, uint32_t first, unsigned count) RC_ALWAYS_INLINE_LAMBDA {
                        const PackRay &pr = lazy.pack(r.tmin);
                        for (size_t p = first / 4, pe = (size_t(first) + count + 3) / 4; p < pe; ++p)
                            test_pack<decltype(edge)>(B, p, pr, limit, hit);
                        if (S_) spheres_in_leaf(B, first, count, r, limit, mask, [&](Real t, int32_t id) { accept(t, base + id, 0, 0, 0, UINT32_MAX, uint32_t(bi)); return false; });
                        return false;
                    };
                    traverse_packs(B.bvh, r, mask, limit, leaf);
                    return false;
                }
            }
#endif
            const Slots S(B);
            bvh_traverse(B.bvh, r, mask, limit, [&](uint32_t first, unsigned count) {
                for (size_t s = first; s < size_t(first) + count; ++s) {
                    if (!(S.vis[s] & mask)) continue;
                    TriHit<Real> h;
                    if (test_slot<TT>(S, s, r, lazy.watertight(), limit, h)) accept(h.t, base + S.id[s], h.b0, h.b1, h.b2, uint32_t(s), uint32_t(bi));
                }
                return false;
            });
            return false;
        };
        if constexpr (kTwo) each_blas(r, mask, limit, visit);
        else visit(0);
        planes_closest(ray, mask, limit, accept);
        return best;
    }

    // Any plane visible to mask hit in (tmin, tmax).
    bool planes_occlude(const Ray<Real> &ray, unsigned mask) const {
        for (size_t k = 0; k < P_; ++k) {
            Real t;
            if ((vis_[T_ + S_ + k] & mask) &&
                intersect_plane(ray.o, ray.d, load3<Real>(&pn_[3 * k]), pD_[k], ray.tmin, ray.tmax, t))
                return true;
        }
        return false;
    }

    template <typename Accept>
    void planes_closest(const Ray<Real> &ray, unsigned mask, Real &limit, Accept &accept) const {
        for (size_t k = 0; k < P_; ++k) {
            const size_t id = T_ + S_ + k;
            if (!(vis_[id] & mask)) continue;
            Real t;
            if (intersect_plane(ray.o, ray.d, load3<Real>(&pn_[3 * k]), pD_[k], ray.tmin, limit, t))
                accept(t, int32_t(id), 0, 0, 0);
        }
    }

    // The sphere slots of a leaf visible to mask; hit(t, id) -> stop.
    template <typename Hit>
    bool spheres_in_leaf(const Blas &B, uint32_t first, unsigned count, const RayPre<Real> &r, const Real &limit,
                         unsigned mask, Hit &&hit) const {
        for (size_t s = first; s < size_t(first) + count; ++s) {
            if (size_t(B.slot_id[s]) < B.tri_end || !(B.slot_vis[s] & mask)) continue;
            const Real *g = &B.slot_geom[9 * s];
            Real t;
            if (intersect_sphere(opt_.sphere_test, r.o, r.d, load3<Real>(g), g[3], r.tmin, limit, t) && hit(t, B.slot_id[s]))
                return true;
        }
        return false;
    }

    template <TriangleTest TT>
    bool any(const Ray<Real> &ray, unsigned mask) const {
        return two_level_ ? any_impl<TT, true>(ray, mask) : any_impl<TT, false>(ray, mask);
    }
    template <TriangleTest TT, bool kTwo>
    bool any_impl(const Ray<Real> &ray, unsigned mask) const {
        if (!ray.valid()) return false;
        const RayPre<Real> r(ray);
        if (planes_occlude(ray, mask)) return true;
        LazyWatertight<Real> lazy(ray);
        const Real limit = ray.tmax;
        auto visit = [&](size_t bi) {
            const Blas &B = *blases_[bi];
#if RC_BVH_SSE
            if constexpr (std::is_same_v<Real, float> && TT == TriangleTest::watertight) {
                if (B.bvh.uniform_vis & mask) {
                    auto hit = [](float, int32_t, float, float, float, uint32_t) { return true; };
                    auto leaf = [&](auto edge, uint32_t first, unsigned count) RC_ALWAYS_INLINE_LAMBDA {
                        const PackRay &pr = lazy.pack(r.tmin);
                        for (size_t p = first / 4, pe = (size_t(first) + count + 3) / 4; p < pe; ++p)
                            if (test_pack<decltype(edge)>(B, p, pr, limit, hit)) return true;
                        return S_ && spheres_in_leaf(B, first, count, r, limit, mask, [](Real, int32_t) { return true; });
                    };
                    return traverse_packs(B.bvh, r, mask, limit, leaf);
                }
            }
#endif
            const Slots S(B);
            return bvh_traverse(B.bvh, r, mask, limit, [&](uint32_t first, unsigned count) {
                for (size_t s = first; s < size_t(first) + count; ++s) {
                    TriHit<Real> h;
                    if ((S.vis[s] & mask) && test_slot<TT>(S, s, r, lazy.watertight(), limit, h)) return true;
                }
                return false;
            });
        };
        if constexpr (kTwo) return each_blas(r, mask, limit, visit);
        else return visit(0);
    }

    // Calls f(blas index) for every BLAS the ray may reach (f returns true to stop): the single
    // BLAS, or the two-level tracer's BLASes whose bounds the ray enters in [tmin, limit] and whose
    // object is visible to mask (a top-level traversal with the same box tests as bvh.h's).
    template <typename F>
    bool each_blas(const RayPre<Real> &r, unsigned mask, const Real &limit, F &&f) const {
        return bvh_traverse(tlas_, r, mask, limit, [&](uint32_t first, unsigned count) {
            for (uint32_t s = first; s < first + count; ++s) {
                const uint32_t bi = tlas_ids_[tlas_.order[s]];
                if ((blas_vis_[bi] & mask) && f(size_t(bi))) return true;
            }
            return false;
        });
    }

    TracerOptions opt_;
    size_t T_, S_, P_;
    std::vector<Real> pos_;
    std::vector<int32_t> tris_;
    std::vector<float> cn_;
    std::vector<int32_t> material_, object_;
    std::vector<uint8_t> vis_;
    std::vector<Real> sc_, sr_, pq_, pn_, pD_;
    // Appends triangle i's box and slot geometry (9 Reals) unless it is degenerate in Real.
    bool add_triangle(size_t i, std::vector<BBoxD> &boxes, std::vector<Real> &geom) const;
    void add_sphere(size_t i, std::vector<BBoxD> &boxes, std::vector<Real> &geom) const;
    // Builds B's BVH over boxes (bvis, local ids, 9 geometry Reals per box) and its slot data.
    void build_blas(Blas &B, const std::vector<BBoxD> &boxes, const std::vector<uint8_t> &bvis,
                    const std::vector<int32_t> &ids, const std::vector<Real> &geom, size_t tri_end) const;
    static uint64_t hash_key(const std::vector<Real> &key, bool spheres);
    // Two-level build: a BLAS per maximal run of consecutive triangles (then spheres) of one object,
    // shared with `prev` when its key is bit-identical, and the top-level BVH over their root boxes.
    void build_two_level(const SceneView &s, const Tracer *prev);

    bool two_level_ = false;
    std::vector<std::shared_ptr<const Blas>> blases_;
    std::vector<int32_t> blas_base_;   // per BLAS: global id of its local id 0
    std::vector<uint8_t> blas_vis_;    // per BLAS: visibility of its object (0xFF single-level)
    Bvh tlas_;                         // two-level: over the BLAS root boxes; order -> tlas_ids_
    std::vector<uint32_t> tlas_ids_;
    size_t built_ = 0, reused_ = 0;
};

}  // namespace rc

#include "tracer_build.h"
#include "tracer_pack4.h"
#include "tracer_packet.h"
#include "root_cull.h"
