// frustum.h - coherent ray packets on the 8-wide BVH: K float32 rays traverse together under one
// conservative interval test per node (the packet's frustum), and at a leaf each ray that enters
// the leaf's box by its own slab test is handed to the leaf callback.
//
// In: K rays as RayPre<float> (ray.h). Out: the leaf callback sees (first slot, count, mask of
// the packet's rays that enter the leaf box); the rays' limits live in Packet::limit and the
// callback may lower them (closest hit) or report rays as done (any hit).
//
// Why the results are the single-ray traversal's, bit for bit. The frustum test is interval
// arithmetic over the packet: origins o in [o_lo, o_hi], inverse directions inv in [inv_lo,
// inv_hi] per axis, all finite, of one sign along the axis (else see "Mixed signs"). Rounding to
// nearest is monotone, so fl(B - o) for every ray lies between fl(B - o_hi) and fl(B - o_lo), and
// fl(x * inv) between the products of the interval corners computed in float (the corner is
// picked by signs, below). Hence L = max(tmin_lo, lower bounds of the near-plane distances) is
// <= every ray's entry distance t0 and U = min(limit_hi, upper bounds of the widened far-plane
// distances) >= every ray's exit t1 in bvh8_traverse's test (the same float operations): L > U
// proves that no ray of the packet would enter that child, so culling it loses nothing. At a leaf
// the per-ray mask is bvh8_traverse's test itself (same operations, rays in the lanes instead of
// children). A ray therefore tests every leaf its single-ray traversal could reach with a limit
// >= its hit, and the closest hit with the smallest-id tie rule (tracer.h) does not depend on the
// order in which leaves are offered. No NaN can appear: inv is finite and non-zero, o is finite
// and box bounds are finite or +-inf (empty child slots), so (B - o) * inv is a number or +-inf.
//
// Mixed signs. Where the rays' direction signs differ along an axis i (camera rays around the
// image centre column, shadow rays from one point to an area light above it), the corner rule
// above does not apply. The per-ray leaf mask then picks each ray's near and far planes by the
// sign of its own inverse direction (RayPre::neg), so it is still bvh8_traverse's test, and the
// frustum test takes from axis i only a lower bound on entry, for children wholly on one side of
// the origins (U gets no term from axis i):
//   lo_i > o_hi: only rays with inv > 0 can enter; their entry fl(fl(lo - o) inv) >=
//     fl(fl(lo - o_hi) ipos), ipos = the smallest positive inv (monotone rounding, both factors
//     >= 0). A ray with inv < 0 has far distance fl(fl(fl(lo - o) inv) widen) < 0 <= tmin: it
//     is rejected by its own test anyway; strictly < 0 needs the product not to underflow to -0,
//     hence the bound is used only when every |inv| >= 1 and tmin_lo >= 0 (p.mixed_bound; both
//     always hold today: a mixed axis within the spread limit has |d_i| <= 0.5, and the bindings
//     and the shader give tmin >= 0; the check keeps the argument local).
//   hi_i < o_lo: the mirror image with the largest negative inv.
// Otherwise axis i adds nothing (L loses a term of its max, so L <= t0 still holds). Either way
// an empty child slot (lo > hi: no ray enters it) gets U = -inf from axis i.
//
// Coherence (make_packet): the packet path only pays when the rays' frustum is narrow; the
// spread limits below were tuned on the benchmark batches (benchmarks/vs_embree.py): primary and
// point-light shadow rays of neighbouring pixels pass, random rays never do.
#pragma once

#include <algorithm>

#include "bvh.h"

namespace rc {

// Rays per packet (two AVX registers of per-ray values).
constexpr int kPacket = 16;
// Largest spread of a direction component over a packet (unit directions), and of an origin
// component relative to the root box's largest extent, for which the packet path is taken.
constexpr float kPacketMaxDirSpread = 0.25f;
constexpr float kPacketMaxOriginSpread = 0.1f;
// Packets whose rays share one origin (camera rays, the shadow rays of one shading point towards
// an area light) are cones from that point: their frustum stays tight at a wider direction spread.
// 0.5 measured best with 1.0 and 2.0 on cornell.blend's 4 x 4 area light (shadow rays in packets
// 51 % -> 92 %); 0.25 kept for the rest.
constexpr float kPacketMaxDirSpreadPointOrigin = 0.5f;

template <int K>
struct alignas(32) Packet {
    static_assert(K % 8 == 0, "packets are whole AVX registers");
    static_assert(K <= 32, "ray masks are uint32_t");
    float o[3][K], inv[3][K], tmin[K], limit[K];
    float sh[6][K];   // shared_axes: WatertightRay's ox, oy, oz, Sx, Sy, Sz per ray
    uint32_t active;  // bit k: ray k still traced (make_packet sets all K)
    int neg[3];       // per axis: every ray's inverse direction is negative (unused where mixed)
    bool mixed[3];    // per axis: the rays' direction signs differ (see "Mixed signs" above)
    bool mixed_bound[3];          // mixed axis whose one-side entry bound applies
    float ipos[3], ineg[3];       // mixed axis: smallest positive inv, largest negative inv
    float o_lo[3], o_hi[3], inv_lo[3], inv_hi[3], tmin_lo;
    bool shared_axes;  // every ray has the same dominant axis kz (then kx, ky, kz and sh are set)
    int kx, ky, kz;
};

#if RC_BVH_AVX2
// Smallest / largest of the 8 lanes (log-step shuffles).
RC_TARGET_AVX2 inline float hmin8(__m256 v) {
    __m128 m = _mm_min_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
    m = _mm_min_ps(m, _mm_movehl_ps(m, m));
    return _mm_cvtss_f32(_mm_min_ss(m, _mm_shuffle_ps(m, m, 1)));
}
RC_TARGET_AVX2 inline float hmax8(__m256 v) {
    __m128 m = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
    m = _mm_max_ps(m, _mm_movehl_ps(m, m));
    return _mm_cvtss_f32(_mm_max_ss(m, _mm_shuffle_ps(m, m, 1)));
}

// Fills p from K rays (limit = each ray's tmax), 8 rays per AVX register: 1 / d is the same
// correctly rounded division as RayPre's, and the shear values Sx = -d[kx] / d[kz],
// Sy = -d[ky] / d[kz], Sz = 1 / d[kz] are WatertightRay's (triangle.h), computed only when every
// ray has the same dominant axis kz (p.shared_axes). False when the packet path does not apply:
// a ray is invalid (ray.h), an inverse direction is not finite, or the direction or origin
// spread is too large (signs may differ: p.mixed). extent: the largest side of the BVH root box.
template <int K>
RC_TARGET_AVX2 inline bool make_packet(const Ray<float> *rays, float extent, Packet<K> &p) {
    // Incoherent rays fail here, before the copies and divisions below: a direction spread over
    // the largest limit either origin case allows (NaN directions pass on to the full checks).
    // The spread is kept for the check against the limit of this packet's origin case below
    // (by then every direction is known finite, so it is the exact max - min).
    constexpr float max_spread = std::max(kPacketMaxDirSpread, kPacketMaxDirSpreadPointOrigin);
    float dir_spread[3];
    for (int i = 0; i < 3; ++i) {
        float lo = rays[0].d[i], hi = lo;
        for (int k = 1; k < K; ++k) {
            lo = std::min(lo, rays[k].d[i]);
            hi = std::max(hi, rays[k].d[i]);
        }
        dir_spread[i] = hi - lo;
        if (dir_spread[i] > max_spread) return false;
    }
    alignas(32) float d[3][K];
    for (int k = 0; k < K; ++k) {
        for (int i = 0; i < 3; ++i) {
            p.o[i][k] = rays[k].o[i];
            d[i][k] = rays[k].d[i];
        }
        p.tmin[k] = rays[k].tmin;
        p.limit[k] = rays[k].tmax;
    }
    const __m256 one = _mm256_set1_ps(1.0f), zero = _mm256_setzero_ps();
    // x - x == 0 exactly when x is finite.
    auto finite = [&](__m256 x) RC_TARGET_AVX2 { return _mm256_cmp_ps(_mm256_sub_ps(x, x), zero, _CMP_EQ_OQ); };
    __m256 olo[3], ohi[3], ilo[3], ihi[3], ipos8[3], ineg8[3], tlo = _mm256_load_ps(p.tmin);
    unsigned pos_seen[3] = {0, 0, 0}, neg_seen[3] = {0, 0, 0};  // lanes with inv >= 0 / < 0
    for (int j = 0; j < K; j += 8) {
        // tmin < tmax is false when either is NaN (Ray::valid).
        __m256 ok = _mm256_cmp_ps(_mm256_load_ps(p.tmin + j), _mm256_load_ps(p.limit + j), _CMP_LT_OQ);
        tlo = _mm256_min_ps(tlo, _mm256_load_ps(p.tmin + j));
        for (int i = 0; i < 3; ++i) {
            const __m256 o = _mm256_load_ps(p.o[i] + j), dd = _mm256_load_ps(d[i] + j);
            const __m256 inv = _mm256_div_ps(one, dd);
            _mm256_store_ps(p.inv[i] + j, inv);
            ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_and_ps(finite(o), finite(dd)), finite(inv)));
            const unsigned s = unsigned(_mm256_movemask_ps(inv));  // sign bits: RayPre::neg
            neg_seen[i] |= s;
            pos_seen[i] |= ~s & 0xFFu;
            olo[i] = j ? _mm256_min_ps(olo[i], o) : o;
            ohi[i] = j ? _mm256_max_ps(ohi[i], o) : o;
            ilo[i] = j ? _mm256_min_ps(ilo[i], inv) : inv;
            ihi[i] = j ? _mm256_max_ps(ihi[i], inv) : inv;
            // Positive lanes only (others +inf) / negative lanes only (others -inf).
            const __m256 ip = _mm256_blendv_ps(inv, _mm256_set1_ps(std::numeric_limits<float>::infinity()), inv);
            const __m256 in = _mm256_blendv_ps(_mm256_set1_ps(-std::numeric_limits<float>::infinity()), inv, inv);
            ipos8[i] = j ? _mm256_min_ps(ipos8[i], ip) : ip;
            ineg8[i] = j ? _mm256_max_ps(ineg8[i], in) : in;
        }
        if (_mm256_movemask_ps(ok) != 0xFF) return false;
    }
    // No value reduced below is NaN (checked above: o, d, inv finite, tmin < tmax), so the
    // reductions are exact in any order (a -0 / +0 choice compares equal wherever these bounds
    // are used).
    bool point_origin = true;
    for (int i = 0; i < 3; ++i) {
        p.o_lo[i] = hmin8(olo[i]);
        p.o_hi[i] = hmax8(ohi[i]);
        point_origin = point_origin && p.o_lo[i] == p.o_hi[i];
    }
    const float max_dir_spread = point_origin ? kPacketMaxDirSpreadPointOrigin : kPacketMaxDirSpread;
    p.tmin_lo = hmin8(tlo);
    for (int i = 0; i < 3; ++i) {
        if (!(dir_spread[i] <= max_dir_spread) || !(p.o_hi[i] - p.o_lo[i] <= kPacketMaxOriginSpread * extent))
            return false;
        p.mixed[i] = pos_seen[i] && neg_seen[i];
        p.neg[i] = neg_seen[i] && !p.mixed[i] ? 1 : 0;
        p.inv_lo[i] = hmin8(ilo[i]);
        p.inv_hi[i] = hmax8(ihi[i]);
        p.ipos[i] = p.mixed[i] ? hmin8(ipos8[i]) : 0.0f;
        p.ineg[i] = p.mixed[i] ? hmax8(ineg8[i]) : 0.0f;
        p.mixed_bound[i] = p.mixed[i] && p.tmin_lo >= 0 && p.ipos[i] >= 1 && p.ineg[i] <= -1;
    }
    p.active = K == 32 ? 0xFFFFFFFFu : (1u << K) - 1u;
    // Dominant axis per ray, as WatertightRay: max_component_index(|d|).
    const Vec3<float> d0 = vabs(rays[0].d);
    p.kz = max_component_index(d0);
    p.shared_axes = true;
    for (int k = 1; k < K && p.shared_axes; ++k) p.shared_axes = max_component_index(vabs(rays[k].d)) == p.kz;
    if (p.shared_axes) {
        p.kx = p.kz + 1 == 3 ? 0 : p.kz + 1;
        p.ky = p.kx + 1 == 3 ? 0 : p.kx + 1;
        const __m256 signbit = _mm256_set1_ps(-0.0f);
        for (int j = 0; j < K; j += 8) {
            const __m256 dz = _mm256_load_ps(d[p.kz] + j);
            _mm256_store_ps(p.sh[0] + j, _mm256_load_ps(p.o[p.kx] + j));
            _mm256_store_ps(p.sh[1] + j, _mm256_load_ps(p.o[p.ky] + j));
            _mm256_store_ps(p.sh[2] + j, _mm256_load_ps(p.o[p.kz] + j));
            _mm256_store_ps(p.sh[3] + j, _mm256_div_ps(_mm256_xor_ps(_mm256_load_ps(d[p.kx] + j), signbit), dz));
            _mm256_store_ps(p.sh[4] + j, _mm256_div_ps(_mm256_xor_ps(_mm256_load_ps(d[p.ky] + j), signbit), dz));
            _mm256_store_ps(p.sh[5] + j, _mm256_load_ps(p.inv[p.kz] + j));  // 1 / d[kz]
        }
    }
    return true;
}
#endif

#if RC_BVH_AVX2
// Lower bound of x * inv over x in [xl, xh] (already rounded) and inv in [il, ih] of one sign
// (neg: both < 0): the product of the minimising corner, rounded (see the file comment).
RC_TARGET_AVX2 inline __m256 lower_product(__m256 xl, __m256 xh, __m256 il, __m256 ih, bool neg) {
    const __m256 zero = _mm256_setzero_ps();
    if (!neg) return _mm256_mul_ps(xl, _mm256_blendv_ps(ih, il, _mm256_cmp_ps(xl, zero, _CMP_GE_OQ)));
    return _mm256_mul_ps(xh, _mm256_blendv_ps(ih, il, _mm256_cmp_ps(xh, zero, _CMP_GE_OQ)));
}
// Upper bound of the same product: the maximising corner.
RC_TARGET_AVX2 inline __m256 upper_product(__m256 xl, __m256 xh, __m256 il, __m256 ih, bool neg) {
    const __m256 zero = _mm256_setzero_ps();
    if (!neg) return _mm256_mul_ps(xh, _mm256_blendv_ps(il, ih, _mm256_cmp_ps(xh, zero, _CMP_GE_OQ)));
    return _mm256_mul_ps(xl, _mm256_blendv_ps(il, ih, _mm256_cmp_ps(xl, zero, _CMP_GE_OQ)));
}

// The largest p.limit of the rays in `active` (-inf when none), 8 lanes at a time: the upper end
// of the packet's search, recomputed after every leaf that may have lowered limits. Limits are
// never NaN (packets hold valid rays; a limit is a tmax or next_float_up of a hit's t), so the
// lane order does not matter. Replaced a scalar max loop whose dependency chain (16 rays) was
// 5 % of the 1M-triangle reflection batch's samples.
template <int K>
RC_TARGET_AVX2 inline float max_active_limit(const Packet<K> &p, uint32_t active) {
    const __m256i bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    const __m256 ninf = _mm256_set1_ps(-std::numeric_limits<float>::infinity());
    __m256 m = ninf;
    for (int j = 0; j < K; j += 8) {
        const __m256i on = _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(int(active >> j)), bit), bit);
        m = _mm256_max_ps(m, _mm256_blendv_ps(ninf, _mm256_load_ps(p.limit + j), _mm256_castsi256_ps(on)));
    }
    return hmax8(m);
}

// Front-to-back traversal of bvh.wide8 by packet p. kCheckVis: children whose visibility flags
// miss `mask` are skipped (as bvh8_traverse<true>; false when every primitive is visible to the
// query, bvh.uniform_vis & mask). leaf(first, count, rays) -> mask of rays that are finished (any
// hit; 0 for closest hit, which lowers p.limit instead). Children are ordered by their frustum
// entry bound.
template <int K, bool kCheckVis, typename Leaf>
RC_TARGET_AVX2 void bvh8_traverse_packet(const Bvh &bvh, Packet<K> &p, unsigned mask, Leaf &leaf) {
    const Bvh8Node *N = bvh.wide8.data();
    struct Entry {
        uint32_t ref;
        uint32_t count;  // 0: interior (ref = node); > 0: leaf (ref = first slot)
        float t;         // frustum entry bound
        uint32_t node;   // the node whose child this is (leaf boxes are read from it)
        uint32_t child;
    };
    Entry stack[kWide8StackSize];
    int sp = 0;
    Entry cur{0, 0, p.tmin_lo, 0, 0};
    uint32_t active = p.active;
    if (!active) return;
    float limit_hi = max_active_limit(p, active);
    int near[3], far[3];
    __m256 olo[3], ohi[3], ilo[3], ihi[3], ipos[3], ineg[3];
    for (int i = 0; i < 3; ++i) {
        ipos[i] = _mm256_set1_ps(p.ipos[i]);
        ineg[i] = _mm256_set1_ps(p.ineg[i]);
        near[i] = p.neg[i] ? 24 + 8 * i : 8 * i;
        far[i] = p.neg[i] ? 8 * i : 24 + 8 * i;
        olo[i] = _mm256_set1_ps(p.o_lo[i]);
        ohi[i] = _mm256_set1_ps(p.o_hi[i]);
        ilo[i] = _mm256_set1_ps(p.inv_lo[i]);
        ihi[i] = _mm256_set1_ps(p.inv_hi[i]);
    }
    const __m256 tmin8 = _mm256_set1_ps(p.tmin_lo);
    const __m256 widen = _mm256_set1_ps(1.0f + 2.0f * gamma<float>(3));
    for (;;) {
        if (cur.count) {
            // The rays of the packet that enter this leaf's box: bvh8_traverse's child test per
            // ray (rays in the lanes), with each ray's own limit.
            const float *box = &N[cur.node].lo[0][0];
            uint32_t rays = 0;
            for (int j = 0; j < K; j += 8) {
                __m256 t0 = _mm256_load_ps(p.tmin + j), t1 = _mm256_load_ps(p.limit + j);
                for (int i = 0; i < 3; ++i) {
                    const __m256 o = _mm256_load_ps(p.o[i] + j), inv = _mm256_load_ps(p.inv[i] + j);
                    __m256 bn = _mm256_set1_ps(box[near[i] + cur.child]), bf = _mm256_set1_ps(box[far[i] + cur.child]);
                    if (p.mixed[i]) {  // near/far per ray (near[i] is lo here): hi/lo where inv < 0
                        const __m256 lo = bn;
                        bn = _mm256_blendv_ps(lo, bf, inv);
                        bf = _mm256_blendv_ps(bf, lo, inv);
                    }
                    const __m256 tn = _mm256_mul_ps(_mm256_sub_ps(bn, o), inv);
                    const __m256 tf = _mm256_mul_ps(_mm256_mul_ps(_mm256_sub_ps(bf, o), inv), widen);
                    t0 = _mm256_max_ps(tn, t0);
                    t1 = _mm256_min_ps(tf, t1);
                }
                rays |= uint32_t(_mm256_movemask_ps(_mm256_cmp_ps(t0, t1, _CMP_LE_OQ))) << j;
            }
            rays &= active;
            if (rays) {
                active &= ~leaf(cur.ref, unsigned(cur.count), rays);
                if (!active) return;
                limit_hi = max_active_limit(p, active);
            }
        } else {
            const Bvh8Node &n = N[cur.ref];
            const float *box = &n.lo[0][0];
            __m256 L = tmin8, U = _mm256_set1_ps(limit_hi);
            for (int i = 0; i < 3; ++i) {
                if (p.mixed[i]) {  // entry bound for children on one side of the origins ("Mixed signs")
                    const __m256 lo = _mm256_load_ps(box + 8 * i), hi = _mm256_load_ps(box + 24 + 8 * i);
                    // Empty slots (lo = +inf, hi = -inf, ref 0 = the root) get U = -inf here: a
                    // packet mixed on all three axes has no other axis to reject them.
                    U = _mm256_blendv_ps(U, _mm256_set1_ps(-std::numeric_limits<float>::infinity()), _mm256_cmp_ps(lo, hi, _CMP_GT_OQ));
                    if (!p.mixed_bound[i]) continue;
                    __m256 li = _mm256_set1_ps(-std::numeric_limits<float>::infinity());
                    li = _mm256_blendv_ps(li, _mm256_mul_ps(_mm256_sub_ps(lo, ohi[i]), ipos[i]), _mm256_cmp_ps(lo, ohi[i], _CMP_GT_OQ));
                    li = _mm256_blendv_ps(li, _mm256_mul_ps(_mm256_sub_ps(hi, olo[i]), ineg[i]), _mm256_cmp_ps(hi, olo[i], _CMP_LT_OQ));
                    L = _mm256_max_ps(li, L);
                    continue;
                }
                const __m256 bn = _mm256_load_ps(box + near[i]), bf = _mm256_load_ps(box + far[i]);
                // x = B - o over o in [o_lo, o_hi]: [B - o_hi, B - o_lo].
                const __m256 tn = lower_product(_mm256_sub_ps(bn, ohi[i]), _mm256_sub_ps(bn, olo[i]), ilo[i], ihi[i], p.neg[i]);
                const __m256 tf = _mm256_mul_ps(
                    upper_product(_mm256_sub_ps(bf, ohi[i]), _mm256_sub_ps(bf, olo[i]), ilo[i], ihi[i], p.neg[i]), widen);
                L = _mm256_max_ps(tn, L);
                U = _mm256_min_ps(tf, U);
            }
            alignas(32) float te[8];
            _mm256_store_ps(te, L);
            unsigned bits = unsigned(_mm256_movemask_ps(_mm256_cmp_ps(L, U, _CMP_LE_OQ)));
            if constexpr (kCheckVis) {
                unsigned vis = 0;
                for (int c = 0; c < 8; ++c) vis |= unsigned((n.vis[c] & mask) != 0) << c;
                bits &= vis;
            }
            if (bits) {
                const uint32_t node = cur.ref;
                order_children<8>(bits, te, [&](int c) { return Entry{n.ref[c], n.count[c], te[c], node, uint32_t(c)}; },
                                  stack, sp, cur);
                continue;
            }
        }
        if (!pop_reachable(stack, sp, limit_hi, cur)) return;
    }
}
#endif

}  // namespace rc
