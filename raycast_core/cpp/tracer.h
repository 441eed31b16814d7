// tracer.h - the scene in the tracer precision, its BVH, and the per-ray queries: closest hit,
// any hit (occlusion), and the surface record of a hit.
//
// Global primitive ids are [triangles | spheres | planes] (raycast_core/scene.py). Triangles and
// spheres live in the BVH (bvh.h); planes are tested one by one after it. Slot data (primitive
// data in BVH leaf order, 9 Reals per slot): triangle p0, p1, p2; sphere c, r (rest unused).
// Every leaf starts at a slot that is a multiple of 4 (padding slots between leaves), so the
// float32 tracer also keeps slots [4p, 4p + 4) as one SoA packet (TriPack4) and its watertight
// closest/any-hit queries test 4 triangles per SSE pass when every primitive is visible to the
// query (bvh_.uniform_vis & mask); results are the scalar test's (see test_pack).
//
// Closest hit: the smallest t with tmin < t < tmax over all primitives visible to the query mask
// (object_visibility & mask != 0); equal t are broken by the smallest prim_id, so the answer does
// not depend on the BVH layout or traversal order. To let ties through, the search limit after a
// hit at t is next_float_up(t) (tests accept t < limit strictly) and `accept` compares ids.
// Invalid rays (ray.h) miss without traversal. Triangles degenerate in Real (zero cross product
// after conversion) are left out of the BVH.
#pragma once

#include <stdexcept>
#include <vector>

#include "bvh.h"
#include "offset.h"
#include "plane.h"
#include "sphere.h"
#include "threads.h"
#include "triangle.h"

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
struct HitRecord {
    Real t = std::numeric_limits<Real>::infinity();
    int32_t prim = -1;
    Real b0 = 0, b1 = 0, b2 = 0;
    uint32_t slot = UINT32_MAX;  // BVH slot of a triangle or sphere hit (tracer-internal)
};

// What the shader and the Hits arrays need about a hit.
template <typename Real>
struct SurfaceHit {
    Vec3<Real> p, p_err, ng, ns;
    int32_t object = -1, material = -1;
};

template <typename Real>
class Tracer {
public:
    Tracer(const SceneView &s, const TracerOptions &opt) : opt_(opt), T_(s.T), S_(s.S), P_(s.P) {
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

        // Bounded primitives for the BVH (boxes of the Real-precision data, in double).
        std::vector<BBoxD> boxes;
        std::vector<uint8_t> bvis;
        std::vector<int32_t> ids;
        boxes.reserve(s.T + s.S);
        for (size_t i = 0; i < s.T; ++i) {
            const Vec3<Real> p0 = vertex(i, 0), p1 = vertex(i, 1), p2 = vertex(i, 2);
            const Vec3<Real> c = cross(p1 - p0, p2 - p0);
            if (c.x == 0 && c.y == 0 && c.z == 0) continue;  // degenerate in Real: never hit
            BBoxD b;
            for (const Vec3<Real> &p : {p0, p1, p2}) {
                const double q[3] = {double(p.x), double(p.y), double(p.z)};
                b.grow(q);
            }
            boxes.push_back(b);
            bvis.push_back(vis_[i]);
            ids.push_back(int32_t(i));
        }
        for (size_t i = 0; i < s.S; ++i) {
            BBoxD b;
            for (int k = 0; k < 3; ++k) {
                b.lo[k] = double(sc_[3 * i + k]) - double(sr_[i]);
                b.hi[k] = double(sc_[3 * i + k]) + double(sr_[i]);
            }
            boxes.push_back(b);
            bvis.push_back(vis_[T_ + i]);
            ids.push_back(int32_t(T_ + i));
        }
        bvh_ = build_bvh(boxes, bvis, resolve_threads(opt.threads), std::is_same_v<Real, float> && cpu_has_avx2(),
                         std::is_same_v<Real, float> && RC_BVH_SSE ? kLeafCostPacked : kLeafCostScalar);
        // Slot renumbering (float32 with SSE only): every leaf starts at a multiple of 4 (its last group padded with empty
        // slots), so slots [4p, 4p + 4) are triangle packet p (TriPack4) and a leaf's packets are
        // first / 4 .. (first + count + 3) / 4 with no lookup. Only the leaf refs of the wide nodes
        // change; bvh_.order (build order) is kept as built.
        std::vector<uint32_t> old_slot;  // per new slot: build slot, or UINT32_MAX (padding)
        old_slot.reserve(bvh_.order.size() + bvh_.order.size() / 2 + 4);
        auto renumber = [&](auto &wide_nodes, int W) {
            for (auto &n : wide_nodes)
                for (int c = 0; c < W; ++c) {
                    if (!n.count[c]) continue;
                    const uint32_t old = n.ref[c];
                    n.ref[c] = uint32_t(old_slot.size());
                    for (uint32_t j = 0; j < n.count[c]; ++j) old_slot.push_back(old + j);
                    while (old_slot.size() % 4) old_slot.push_back(UINT32_MAX);
                }
        };
        constexpr bool packed = std::is_same_v<Real, float> && RC_BVH_SSE;
        if (packed) {
            renumber(bvh_.wide, 4);
            renumber(bvh_.wide8, 8);
        } else {  // float64 / no SSE: no packets, the build's slot order unchanged
            for (uint32_t k = 0; k < uint32_t(bvh_.order.size()); ++k) old_slot.push_back(k);
        }
        const size_t nslot = old_slot.size();
        slot_geom_.assign(9 * nslot, Real(0));
        slot_id_.assign(nslot, -1);
        slot_vis_.assign(nslot, 0);
        for (size_t s2 = 0; s2 < nslot; ++s2) {
            if (old_slot[s2] == UINT32_MAX) continue;
            const int32_t id = ids[bvh_.order[old_slot[s2]]];
            slot_id_[s2] = id;
            slot_vis_[s2] = vis_[id];
            Real *g = &slot_geom_[9 * s2];
            if (size_t(id) < T_) {
                for (int c = 0; c < 3; ++c) {
                    const Vec3<Real> p = vertex(size_t(id), c);
                    g[3 * c] = p.x; g[3 * c + 1] = p.y; g[3 * c + 2] = p.z;
                }
            } else {
                const size_t k = size_t(id) - T_;
                g[0] = sc_[3 * k]; g[1] = sc_[3 * k + 1]; g[2] = sc_[3 * k + 2]; g[3] = sr_[k];
            }
        }
#if RC_BVH_SSE
        if constexpr (std::is_same_v<Real, float>) {
            packs_.resize(nslot / 4);
            for (size_t s2 = 0; s2 < nslot; ++s2) {
                TriPack4 &pk = packs_[s2 / 4];
                const int l = int(s2 % 4);
                const bool tri = slot_id_[s2] >= 0 && size_t(slot_id_[s2]) < T_;
                pk.id[l] = tri ? slot_id_[s2] : -1;
                // Spheres and padding: NaN vertices, whose t is NaN and never inside (tmin, limit).
                for (int i = 0; i < 9; ++i) pk.v[i][l] = tri ? slot_geom_[9 * s2 + size_t(i)] : std::numeric_limits<float>::quiet_NaN();
            }
        }
#endif
    }

    const TracerOptions &options() const { return opt_; }
    const Bvh &bvh() const { return bvh_; }
    size_t num_primitives() const { return T_ + S_ + P_; }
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

    // Surface record of a hit (rec.prim >= 0).
    SurfaceHit<Real> surface(const Ray<Real> &ray, const HitRecord<Real> &rec) const {
        SurfaceHit<Real> h;
        const size_t id = size_t(rec.prim);
        h.object = object_[id];
        h.material = material_[id];
        if (id < T_) {
            // The vertices from the hit's slot (rec.slot, set for every triangle hit): the same
            // Real values as vertex(id, c), without the index -> vertex cache misses; the float32
            // packet was just read by the test.
            Vec3<Real> v[3];
#if RC_BVH_SSE
            if constexpr (std::is_same_v<Real, float>) {
                const TriPack4 &pk = packs_[rec.slot / 4];
                const unsigned l = rec.slot % 4;
                for (int c = 0; c < 3; ++c) v[c] = {pk.v[3 * c][l], pk.v[3 * c + 1][l], pk.v[3 * c + 2][l]};
            } else
#endif
            for (int c = 0; c < 3; ++c) v[c] = load3<Real>(&slot_geom_[9 * size_t(rec.slot) + 3 * size_t(c)]);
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
    Vec3<Real> vertex(size_t tri, int corner) const {
        return load3<Real>(&pos_[3 * size_t(tris_[3 * tri + size_t(corner)])]);
    }

    // Tests slot s; on a hit inside (tmin, limit) returns true with t and barycentrics.
    template <TriangleTest TT>
    bool test_slot(size_t s, const RayPre<Real> &r, const WatertightRay<Real> &wr, Real limit,
                   TriHit<Real> &h) const {
        const Real *g = &slot_geom_[9 * s];
        if (size_t(slot_id_[s]) < T_) {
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
    // differences of exact double products rounded once to float (two lanes per register), the
    // fast acceptance (every vertex conservatively in front of the origin) and, only when a lane
    // needs it, the delta_t bound; so every lane's hit/miss, t and barycentrics are the scalar
    // test's. hit(t, id, b0, b1, b2, slot) returns true to stop.
    struct PackRay {
        __m128 ox, oy, oz, Sx, Sy, Sz, tmin;
        int kx, ky, kz;
        explicit PackRay(const WatertightRay<float> &w, float tmin_)
            : ox(_mm_set1_ps(w.ox)), oy(_mm_set1_ps(w.oy)), oz(_mm_set1_ps(w.oz)), Sx(_mm_set1_ps(w.Sx)),
              Sy(_mm_set1_ps(w.Sy)), Sz(_mm_set1_ps(w.Sz)), tmin(_mm_set1_ps(tmin_)), kx(w.kx), ky(w.ky), kz(w.kz) {}
    };
    static inline __m128 edge4(__m128 a, __m128 b, __m128 c, __m128 d) {
        const __m128d lo = _mm_sub_pd(_mm_mul_pd(_mm_cvtps_pd(a), _mm_cvtps_pd(b)), _mm_mul_pd(_mm_cvtps_pd(c), _mm_cvtps_pd(d)));
        const __m128d hi = _mm_sub_pd(_mm_mul_pd(_mm_cvtps_pd(_mm_movehl_ps(a, a)), _mm_cvtps_pd(_mm_movehl_ps(b, b))),
                                      _mm_mul_pd(_mm_cvtps_pd(_mm_movehl_ps(c, c)), _mm_cvtps_pd(_mm_movehl_ps(d, d))));
        return _mm_movelh_ps(_mm_cvtpd_ps(lo), _mm_cvtpd_ps(hi));
    }
    template <typename Hit>
    bool test_pack(size_t p, const PackRay &pr, float limit, Hit &&hit) const {
        const TriPack4 &pk = packs_[p];
        const __m128 az = _mm_sub_ps(_mm_load_ps(pk.v[pr.kz]), pr.oz);
        const __m128 bz = _mm_sub_ps(_mm_load_ps(pk.v[3 + pr.kz]), pr.oz);
        const __m128 cz = _mm_sub_ps(_mm_load_ps(pk.v[6 + pr.kz]), pr.oz);
        const __m128 ax = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[pr.kx]), pr.ox), _mm_mul_ps(pr.Sx, az));
        const __m128 ay = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[pr.ky]), pr.oy), _mm_mul_ps(pr.Sy, az));
        const __m128 bx = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[3 + pr.kx]), pr.ox), _mm_mul_ps(pr.Sx, bz));
        const __m128 by = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[3 + pr.ky]), pr.oy), _mm_mul_ps(pr.Sy, bz));
        const __m128 cx = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[6 + pr.kx]), pr.ox), _mm_mul_ps(pr.Sx, cz));
        const __m128 cy = _mm_add_ps(_mm_sub_ps(_mm_load_ps(pk.v[6 + pr.ky]), pr.oy), _mm_mul_ps(pr.Sy, cz));
        const __m128 e0 = edge4(bx, cy, by, cx), e1 = edge4(cx, ay, cy, ax), e2 = edge4(ax, by, ay, bx);
        const __m128 zero = _mm_setzero_ps();
        const __m128 neg = _mm_or_ps(_mm_or_ps(_mm_cmplt_ps(e0, zero), _mm_cmplt_ps(e1, zero)), _mm_cmplt_ps(e2, zero));
        const __m128 pos = _mm_or_ps(_mm_or_ps(_mm_cmpgt_ps(e0, zero), _mm_cmpgt_ps(e1, zero)), _mm_cmpgt_ps(e2, zero));
        const __m128 det = _mm_add_ps(_mm_add_ps(e0, e1), e2);
        unsigned ok = unsigned(_mm_movemask_ps(_mm_andnot_ps(_mm_and_ps(neg, pos), _mm_cmpneq_ps(det, zero))));
        if (!ok) return false;
        const __m128 z0 = _mm_mul_ps(az, pr.Sz), z1 = _mm_mul_ps(bz, pr.Sz), z2 = _mm_mul_ps(cz, pr.Sz);
        const __m128 ts = _mm_add_ps(_mm_add_ps(_mm_mul_ps(e0, z0), _mm_mul_ps(e1, z1)), _mm_mul_ps(e2, z2));
        const __m128 inv = _mm_div_ps(_mm_set1_ps(1.0f), det);
        const __m128 t = _mm_mul_ps(ts, inv);
        ok &= unsigned(_mm_movemask_ps(_mm_and_ps(_mm_cmpgt_ps(t, pr.tmin), _mm_cmplt_ps(t, _mm_set1_ps(limit)))));
        if (!ok) return false;
        const __m128 absmask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
        const __m128 max_zt = _mm_max_ps(_mm_and_ps(z0, absmask), _mm_max_ps(_mm_and_ps(z1, absmask), _mm_and_ps(z2, absmask)));
        const __m128 delta_z = _mm_mul_ps(_mm_set1_ps(gamma<float>(3)), max_zt);
        const unsigned fast = unsigned(_mm_movemask_ps(_mm_cmpgt_ps(_mm_min_ps(_mm_min_ps(z0, z1), z2), delta_z)));
        if ((ok & fast) != ok) {
            // Lanes next to the origin: the scalar test's delta_t bound, the same float operations
            // in the same order (max of |.| over three values: any order gives the same value).
            const __m128 max_xt = _mm_max_ps(_mm_and_ps(ax, absmask), _mm_max_ps(_mm_and_ps(bx, absmask), _mm_and_ps(cx, absmask)));
            const __m128 max_yt = _mm_max_ps(_mm_and_ps(ay, absmask), _mm_max_ps(_mm_and_ps(by, absmask), _mm_and_ps(cy, absmask)));
            const __m128 delta_x = _mm_mul_ps(_mm_set1_ps(gamma<float>(5)), _mm_add_ps(max_xt, max_zt));
            const __m128 delta_y = _mm_mul_ps(_mm_set1_ps(gamma<float>(5)), _mm_add_ps(max_yt, max_zt));
            const __m128 delta_e = _mm_mul_ps(
                _mm_set1_ps(2.0f),
                _mm_add_ps(_mm_add_ps(_mm_mul_ps(_mm_mul_ps(_mm_set1_ps(gamma<float>(2)), max_xt), max_yt), _mm_mul_ps(delta_y, max_xt)),
                           _mm_mul_ps(delta_x, max_yt)));
            const __m128 max_e = _mm_max_ps(_mm_and_ps(e0, absmask), _mm_max_ps(_mm_and_ps(e1, absmask), _mm_and_ps(e2, absmask)));
            const __m128 delta_t = _mm_mul_ps(
                _mm_mul_ps(_mm_set1_ps(3.0f),
                           _mm_add_ps(_mm_add_ps(_mm_mul_ps(_mm_mul_ps(_mm_set1_ps(gamma<float>(3)), max_e), max_zt), _mm_mul_ps(delta_e, max_zt)),
                                      _mm_mul_ps(delta_z, max_e))),
                _mm_and_ps(inv, absmask));
            ok &= fast | unsigned(_mm_movemask_ps(_mm_cmpnle_ps(t, delta_t)));
            if (!ok) return false;
        }
        alignas(16) float tt[4], b0[4], b1[4], b2[4];
        _mm_store_ps(tt, t);
        _mm_store_ps(b0, _mm_mul_ps(e0, inv));
        _mm_store_ps(b1, _mm_mul_ps(e1, inv));
        _mm_store_ps(b2, _mm_mul_ps(e2, inv));
        while (ok) {
            const int l = __builtin_ctz(ok);
            ok &= ok - 1;
            if (hit(tt[l], pk.id[l], b0[l], b1[l], b2[l], uint32_t(4 * p + size_t(l)))) return true;
        }
        return false;
    }
#endif

    template <TriangleTest TT>
    HitRecord<Real> closest(const Ray<Real> &ray, unsigned mask) const {
        HitRecord<Real> best;
        if (!ray.valid()) return best;
        const RayPre<Real> r(ray);
        const WatertightRay<Real> wr(ray.o, ray.d);
        Real limit = ray.tmax;
        auto accept = [&](Real t, int32_t id, Real b0, Real b1, Real b2, uint32_t slot = UINT32_MAX) {
            if (t < best.t || (t == best.t && id < best.prim)) {
                best = {t, id, b0, b1, b2, slot};
                limit = next_float_up(t);
            }
        };
#if RC_BVH_SSE
        // float32 watertight, every primitive visible: 4 triangles per test (same results; the
        // order in which hits are offered does not matter, accept keeps the smallest (t, id)).
        if constexpr (std::is_same_v<Real, float> && TT == TriangleTest::watertight) {
            if (bvh_.uniform_vis & mask) {
                const PackRay pr(wr, r.tmin);
                auto hit = [&](float t, int32_t id, float b0, float b1, float b2, uint32_t slot) {
                    accept(t, id, b0, b1, b2, slot);
                    return false;
                };
                bvh_traverse(bvh_, r, mask, limit, [&](uint32_t first, unsigned count) {
                    for (size_t p = first / 4, pe = (size_t(first) + count + 3) / 4; p < pe; ++p)
                        test_pack(p, pr, limit, hit);
                    if (S_) spheres_in_leaf(first, count, r, limit, [&](Real t, int32_t id) { accept(t, id, 0, 0, 0); return false; });
                    return false;
                });
                planes_closest(ray, mask, limit, accept);
                return best;
            }
        }
#endif
        bvh_traverse(bvh_, r, mask, limit, [&](uint32_t first, unsigned count) {
            for (size_t s = first; s < size_t(first) + count; ++s) {
                if (!(slot_vis_[s] & mask)) continue;
                TriHit<Real> h;
                if (test_slot<TT>(s, r, wr, limit, h)) accept(h.t, slot_id_[s], h.b0, h.b1, h.b2, uint32_t(s));
            }
            return false;
        });
        planes_closest(ray, mask, limit, accept);
        return best;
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

    // The sphere slots of a leaf (all visible: the uniform-visibility path); hit(t, id) -> stop.
    template <typename Hit>
    bool spheres_in_leaf(uint32_t first, unsigned count, const RayPre<Real> &r, const Real &limit, Hit &&hit) const {
        for (size_t s = first; s < size_t(first) + count; ++s) {
            if (size_t(slot_id_[s]) < T_) continue;
            const Real *g = &slot_geom_[9 * s];
            Real t;
            if (intersect_sphere(opt_.sphere_test, r.o, r.d, load3<Real>(g), g[3], r.tmin, limit, t) && hit(t, slot_id_[s]))
                return true;
        }
        return false;
    }

    template <TriangleTest TT>
    bool any(const Ray<Real> &ray, unsigned mask) const {
        if (!ray.valid()) return false;
        const RayPre<Real> r(ray);
        for (size_t k = 0; k < P_; ++k) {
            Real t;
            if ((vis_[T_ + S_ + k] & mask) &&
                intersect_plane(ray.o, ray.d, load3<Real>(&pn_[3 * k]), pD_[k], ray.tmin, ray.tmax, t))
                return true;
        }
        const WatertightRay<Real> wr(ray.o, ray.d);
        const Real limit = ray.tmax;
#if RC_BVH_SSE
        if constexpr (std::is_same_v<Real, float> && TT == TriangleTest::watertight) {
            if (bvh_.uniform_vis & mask) {
                const PackRay pr(wr, r.tmin);
                auto hit = [](float, int32_t, float, float, float, uint32_t) { return true; };
                return bvh_traverse(bvh_, r, mask, limit, [&](uint32_t first, unsigned count) {
                    for (size_t p = first / 4, pe = (size_t(first) + count + 3) / 4; p < pe; ++p)
                        if (test_pack(p, pr, limit, hit)) return true;
                    return S_ && spheres_in_leaf(first, count, r, limit, [](Real, int32_t) { return true; });
                });
            }
        }
#endif
        return bvh_traverse(bvh_, r, mask, limit, [&](uint32_t first, unsigned count) {
            for (size_t s = first; s < size_t(first) + count; ++s) {
                TriHit<Real> h;
                if ((slot_vis_[s] & mask) && test_slot<TT>(s, r, wr, limit, h)) return true;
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
    Bvh bvh_;
    std::vector<Real> slot_geom_;
    std::vector<int32_t> slot_id_;
    std::vector<uint8_t> slot_vis_;
#if RC_BVH_SSE
    // Slots [4p, 4p + 4) as SoA: v[3 * vertex + axis][lane]; id -1 for a sphere or padding lane.
    struct alignas(16) TriPack4 {
        float v[9][4];
        int32_t id[4];
    };
    std::vector<TriPack4> packs_;  // float32 tracers only
#endif
};

}  // namespace rc
