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
// point-light shadow rays of neighbouring pixels pass, random rays never do. K is kPacket (16)
// or kWidePacket (32): a batch first tries two neighbouring 16-ray packets as one 32-ray packet
// (one traversal and one node test per 32 rays; measured +7-12 % at 100k triangles) and falls
// back to the halves where the wide one is not coherent (tracer_packet.h).
#pragma once

#include <algorithm>

#include "bvh.h"
#include "watertight8.h"  // abs8

namespace rc {

// Rays per packet (two AVX registers of per-ray values).
constexpr int kPacket = 16;
// Wide packets (intersect_batch / occluded_batch): two kPacket packets traced as one where both
// pass make_packet together.
constexpr int kWidePacket = 32;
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

// The 8 rays at r as 8 registers of one field each (o.x, o.y, o.z, d.x, d.y, d.z, tmin, tmax;
// Ray<float> is those 8 floats): an 8 x 8 transpose.
RC_TARGET_AVX2 RC_ALWAYS_INLINE void load_rays8(const Ray<float> *r, __m256 f[8]) {
    static_assert(sizeof(Ray<float>) == 8 * sizeof(float), "Ray<float> is o, d, tmin, tmax");
    const float *q = &r[0].o.x;
    __m256 a[8], b[8];
    for (int k = 0; k < 8; ++k) a[k] = _mm256_loadu_ps(q + 8 * k);
    for (int k = 0; k < 8; k += 2) {
        b[k] = _mm256_unpacklo_ps(a[k], a[k + 1]);
        b[k + 1] = _mm256_unpackhi_ps(a[k], a[k + 1]);
    }
    for (int k = 0; k < 8; k += 4) {
        a[k] = _mm256_shuffle_ps(b[k], b[k + 2], _MM_SHUFFLE(1, 0, 1, 0));
        a[k + 1] = _mm256_shuffle_ps(b[k], b[k + 2], _MM_SHUFFLE(3, 2, 3, 2));
        a[k + 2] = _mm256_shuffle_ps(b[k + 1], b[k + 3], _MM_SHUFFLE(1, 0, 1, 0));
        a[k + 3] = _mm256_shuffle_ps(b[k + 1], b[k + 3], _MM_SHUFFLE(3, 2, 3, 2));
    }
    // Now a[k] (k < 4) holds field k of rays 0-3 in its low half and field k + 4 in its high
    // half; a[k + 4] the same for rays 4-7.
    for (int k = 0; k < 4; ++k) {
        f[k] = _mm256_permute2f128_ps(a[k], a[k + 4], 0x20);
        f[k + 4] = _mm256_permute2f128_ps(a[k], a[k + 4], 0x31);
    }
}

// Fills p from K rays (limit = each ray's tmax), 8 rays per AVX register: 1 / d is the same
// correctly rounded division as RayPre's, and the shear values Sx = -d[kx] / d[kz],
// Sy = -d[ky] / d[kz], Sz = 1 / d[kz] are WatertightRay's (triangle.h), computed only when every
// ray has the same dominant axis kz (p.shared_axes). False when the packet path does not apply:
// a ray is invalid (ray.h), an inverse direction is not finite, or the direction or origin
// spread is too large (signs may differ: p.mixed). extent: the largest side of the BVH root box.
template <int K>
RC_TARGET_AVX2 inline bool make_packet(const Ray<float> *rays, float extent, Packet<K> &p) {
    alignas(32) float d[3][K];
    __m256 dlo[3], dhi[3];
    // Dominant axis per lane, as WatertightRay's max_component_index(|d|): bits of lanes whose
    // axis is 0 / 1 (2 otherwise). With NaN the packet fails the checks below anyway.
    unsigned axis0 = 0, axis1 = 0;
    for (int j = 0; j < K; j += 8) {
        __m256 f[8];
        load_rays8(rays + j, f);
        for (int i = 0; i < 3; ++i) {
            _mm256_store_ps(p.o[i] + j, f[i]);
            _mm256_store_ps(d[i] + j, f[3 + i]);
            dlo[i] = j ? _mm256_min_ps(dlo[i], f[3 + i]) : f[3 + i];
            dhi[i] = j ? _mm256_max_ps(dhi[i], f[3 + i]) : f[3 + i];
        }
        _mm256_store_ps(p.tmin + j, f[6]);
        _mm256_store_ps(p.limit + j, f[7]);
        const __m256 ax = abs8(f[3]), ay = abs8(f[4]), az = abs8(f[5]);
        const __m256 xy = _mm256_cmp_ps(ax, ay, _CMP_GT_OQ);
        axis0 |= unsigned(_mm256_movemask_ps(_mm256_and_ps(xy, _mm256_cmp_ps(ax, az, _CMP_GT_OQ)))) << j;
        axis1 |= unsigned(_mm256_movemask_ps(_mm256_andnot_ps(xy, _mm256_cmp_ps(ay, az, _CMP_GT_OQ)))) << j;
    }
    // Incoherent rays fail here, before the divisions below: a direction spread over the largest
    // limit either origin case allows (the exact max - min once the directions are known finite;
    // NaN directions fail the full checks below). Kept for the limit of this packet's origin case.
    constexpr float max_spread = std::max(kPacketMaxDirSpread, kPacketMaxDirSpreadPointOrigin);
    float dir_spread[3];
    for (int i = 0; i < 3; ++i) {
        dir_spread[i] = hmax8(dhi[i]) - hmin8(dlo[i]);
        if (dir_spread[i] > max_spread) return false;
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
    constexpr unsigned all = K == 32 ? 0xFFFFFFFFu : (1u << K) - 1u;
    p.active = all;
    p.kz = axis0 == all ? 0 : axis1 == all ? 1 : 2;
    p.shared_axes = axis0 == all || axis1 == all || (axis0 | axis1) == 0;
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
