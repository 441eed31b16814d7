// bvh.h - bounding volume hierarchy over the bounded primitives (triangles and spheres; planes
// are unbounded and tested outside it): binary build (binned SAH, parallel), a 4-wide collapse of
// it that the traversal uses, and the ordered traversal.
//
// Binary layout (32 bytes per node, nodes in one array, root = node 0; kept for bvh_info and as
// the input of the collapse):
//   BBoxF box      24 bytes, float32 box rounded outwards (contains its primitives exactly)
//   uint32 first   interior: index of the left child (right = first + 1); leaf: first slot
//   uint16 count   0 = interior node; > 0 = number of primitives in the leaf (<= kMaxLeafSize)
//   uint8  vis     OR of the visibility flags of every primitive below
// Primitive slots: Bvh::order[slot] = index of the primitive in the build input; a leaf with
// (first, count) owns the slots [first, first + count). The tracer stores primitive data in slot
// order so that a leaf reads contiguous memory.
//
// Build (bvh.cpp): top-down binned SAH (Wald 2007; pbrt-v4 BVHAggregate::buildRecursive), kSahBins
// (32) centroid bins on each axis (one pass bins all three axes), cost = 1 (traversal) + sum_i A_i/A N_i;
// a node becomes a leaf when leaf_cost * N is no more than that and it has <= kMaxLeafSize
// primitives. Depth is capped (median splits past kSahDepth) so the traversal stacks cannot overflow. Parallel: the
// subtrees below the first kParDepth levels (of >= kParMin primitives) are built as separate
// tasks into their own node arrays and merged in a fixed order, so the result is the same node
// array whatever the thread count (tasks only run on threads when threads > 1).
//
// Wide layout (Bvh4Node, 128 bytes = two cache lines): the collapse (Wald et al. 2008, "Getting
// rid of packets") replaces each binary interior node by up to 4 of its descendants, opening the
// child with the largest surface area first. Per child c: box lo[axis][c], hi[axis][c] (SoA so that
// one SSE register holds one bound of 4 boxes), ref (interior child: index of its Bvh4Node; leaf:
// first slot; the tracer renumbers leaf slots, see tracer.h), count (0 = interior) and vis (0 = empty child slot, never entered). The wide boxes
// are exactly the binary nodes' boxes, and the slab test of one box is the same IEEE arithmetic
// in the scalar and the SSE form (bbox.h), so the set of leaves a ray reaches can only grow
// (intermediate boxes are skipped), never lose one: results (closest hit with the smallest-id tie
// rule, any hit) are identical to the binary traversal.
//
// 8-wide layout (Bvh8Node, 256 bytes): the same collapse with up to 8 children, used instead of
// the 4-wide one by float32 tracers when the CPU has AVX2 and POPCNT (cpu_has_avx2, checked
// at run time; the extension itself is built for the x86-64 baseline, only the functions and
// lambdas marked RC_TARGET_AVX2 (in bvh8.h, edge4.h, frustum.h, root_cull.h, watertight8.h and
// tracer_packet.h) are compiled for AVX2). Its single-ray traversal is in bvh8.h.
//
// Traversal: an interior node tests its 4 child boxes in [tmin, limit]; the nearest hit child is
// visited next, the others are pushed far to near with their entry distances; popped entries whose
// entry distance is beyond the current limit are skipped. `limit` is a reference: the leaf
// callback shrinks it as closer hits are found (closest hit), or returns true to stop (any hit).
#pragma once

#include <cstdint>
#include <cstdlib>
#include <type_traits>
#include <vector>

#include "bbox.h"
#include "huge_pages.h"

#if defined(__SSE2__) || defined(_M_X64)
#include <emmintrin.h>
#define RC_BVH_SSE 1
#else
#define RC_BVH_SSE 0
#endif

#if defined(__GNUC__)
#define RC_ALWAYS_INLINE inline __attribute__((always_inline))
#define RC_ALWAYS_INLINE_LAMBDA __attribute__((always_inline))  // after a lambda's parameter list
#else
#define RC_ALWAYS_INLINE inline
#define RC_ALWAYS_INLINE_LAMBDA
#endif

namespace rc {

struct BvhNode {
    BBoxF box;
    uint32_t first;
    uint16_t count;
    uint8_t vis;
    uint8_t pad;
};
static_assert(sizeof(BvhNode) == 32, "BVH nodes must stay 32 bytes");

// Wide node with W children (layout in the file comment): Bvh4Node (128 bytes, SSE traversal)
// and Bvh8Node (256 bytes; float32 tracers on CPUs with AVX2 (runtime dispatch, cpu_has_avx2),
// tested by bvh8_traverse with one AVX register per bound).
template <int W>
struct alignas(64) BvhWideNode {
    float lo[3][W], hi[3][W];
    uint32_t ref[W];
    uint8_t count[W];
    uint8_t vis[W];
    uint32_t pad[W / 2];
};
using Bvh4Node = BvhWideNode<4>;
using Bvh8Node = BvhWideNode<8>;
static_assert(sizeof(Bvh4Node) == 128, "wide BVH nodes must stay 128 bytes");
static_assert(sizeof(Bvh8Node) == 256, "8-wide BVH nodes must stay 256 bytes");

constexpr int kMaxLeafSize = 8;
// Leaf cost per primitive in SAH units (one node traversal = 1) when deciding leaf vs split
// (build_bvh's leaf_cost). The float32 tracer tests 4 triangles at once (tracer.h, TriPack4), so
// a primitive costs less than a traversal step there: kLeafCostPacked. Measured on the
// 100k-triangle benchmark sphere (C++ harness, 8-wide nodes, vs 1.0): 0.3 to 0.6 +10 to 15 %, 0.7
// +5 to 15 % over those, 0.8 and 0.9 slower again; tuned on that one mesh. float64 tracers keep
// scalar leaves and 1.0 (0.7 made them 0.91x). The tree shape never changes results (closest hit
// with the id tie rule; any hit).
constexpr double kLeafCostPacked = 0.7;
constexpr double kLeafCostScalar = 1.0;
// Centroid bins per axis of the SAH split search (nodes of more than 64 primitives). 32, as
// Embree's binned builder uses: against 16, on the 1M-triangle benchmark sphere, +2 to 4 % trace
// throughput (incoherent, reflection, primary; same at 100k) for +2 to 5 % build time.
constexpr int kSahBins = 32;
constexpr int kSahDepth = 48;
constexpr int kStackSize = 128;
constexpr int kWideStackSize = 3 * 80 + 4;  // depth <= kSahDepth + log2(2^32) (median splits)
constexpr int kWide8StackSize = 7 * 80 + 8;
constexpr int kParDepth = 3;                // levels whose subtrees become build tasks
constexpr uint32_t kParMin = 4096;          // smallest subtree built as a task

struct Bvh {
    std::vector<BvhNode> nodes;
    HugeVector<Bvh4Node> wide;   // 4-wide collapse (empty when wide8 is used)
    HugeVector<Bvh8Node> wide8;  // 8-wide collapse (build_bvh(..., wide8 = true))
    std::vector<uint32_t> order;
    int depth = 0;
    uint8_t uniform_vis = 0;  // != 0: every primitive has exactly these visibility flags
    // The leaf data the traversal prefetches (set by the tracer once its slot data is final; a
    // hint only, never dereferenced here): slot s's data starts at leaf_data + s * leaf_slot_bytes.
    // nullptr: leaves are not prefetched (the top level, whose leaves are BLAS indices). It points
    // into the owner's arrays: whoever copies a Bvh with its owner must set it again (a Blas is
    // built in place behind its shared_ptr and never changed afterwards; Tracer::replica, the
    // one copy, re-points it: tracer_build.h point_leaf_data).
    // A leaf's data is read in groups of leaf_slot_group slots (4: the float32 SoA packets).
    const char *leaf_data = nullptr;
    uint32_t leaf_slot_bytes = 0, leaf_slot_group = 1;
    // Whether the single-ray traversals prefetch (prefetch_children): the wide nodes plus
    // leaf data, traversal_bytes of them, outgrow the L2 cache. Set by set_traversal_bytes.
    bool prefetch = false;
    size_t traversal_bytes = 0;
    void set_traversal_bytes(size_t leaf_bytes);  // after the collapse; leaf_bytes: 0 for a top level
    // Bytes its arrays hold (capacity), for Tracer::memory_bytes.
    size_t memory_bytes() const {
        return nodes.capacity() * sizeof(BvhNode) + wide.capacity() * sizeof(Bvh4Node) +
               wide8.capacity() * sizeof(Bvh8Node) + order.capacity() * sizeof(uint32_t);
    }
};

// One prefetch into all cache levels. An asm statement, not _mm_prefetch: with _mm_prefetch in the
// line loop below, GCC 12 -O3 built this traversal without a single prefetch instruction (objdump;
// the loop, whose only effect was prefetching, was deleted). A volatile asm is never deleted.
RC_ALWAYS_INLINE void prefetch_line(const void *p) {
#if RC_BVH_SSE && defined(__GNUC__)
    asm volatile("prefetcht0 %0" : : "m"(*static_cast<const char *>(p)));
#elif RC_BVH_SSE
    _mm_prefetch(static_cast<const char *>(p), _MM_HINT_T0);
#else
    (void)p;
#endif
}

// Every 64-byte line that [p, p + bytes) touches.
RC_ALWAYS_INLINE void prefetch_lines(const char *p, size_t bytes) {
    const uintptr_t end = uintptr_t(p) + bytes;
    for (uintptr_t q = uintptr_t(p) & ~uintptr_t(63); q < end; q += 64) prefetch_line(reinterpret_cast<const char *>(q));
}

// Software prefetch of what a single-ray traversal will read when it enters child c of wide node
// n (a node is 2 or 4 cache lines; a float32 leaf's packets up to 6, a float64 leaf's slot
// geometry up to 10): issued for every child whose box
// the ray enters, as the children are ordered, so that the misses of the pushed children overlap
// the work on the nearest one instead of stalling the ray when they are popped. perf showed the
// incoherent rays of the 1M-triangle benchmark stalled on exactly these loads; measured there
// (in-process A/B, 1 thread) 2.38 -> 3.10 Mrays/s, and 4.99 -> 5.70 at 100k (docs/benchmarks.md,
// stop 14). The packet traversal (frustum.h) does not prefetch: it measured 3 to 9 % slower with
// it. Coherent rays traced one by one pay 5 to 10 % at 100k. A prefetch never faults and changes
// no result.
//
// When everything a traversal reads stays in the L2 cache the prefetches are pure overhead (1k
// and 10k triangles: 9 to 10 % slower), so a BVH prefetches only when its wide nodes and leaf data
// together exceed l2_cache_bytes() (Bvh::set_traversal_bytes).
size_t l2_cache_bytes();  // sysconf(_SC_LEVEL2_CACHE_SIZE) where glibc has it, else 1 MiB; read once
inline void Bvh::set_traversal_bytes(size_t leaf_bytes) {
    traversal_bytes = wide.size() * sizeof(Bvh4Node) + wide8.size() * sizeof(Bvh8Node) + leaf_bytes;
    prefetch = traversal_bytes > l2_cache_bytes();
}
// Prefetches the children in `bits` of wide node n (where bvh.prefetch).
template <int W>
RC_ALWAYS_INLINE void prefetch_children(const Bvh &bvh, const BvhWideNode<W> *nodes, const BvhWideNode<W> &n, unsigned bits) {
    for (; bits; bits &= bits - 1) {
        const int c = __builtin_ctz(bits);
        if (!n.count[c]) {
            prefetch_lines(reinterpret_cast<const char *>(nodes + n.ref[c]), sizeof(BvhWideNode<W>));
        } else if (bvh.leaf_data) {
            const size_t g = bvh.leaf_slot_group, slots = (size_t(n.count[c]) + g - 1) / g * g;
            prefetch_lines(bvh.leaf_data + size_t(n.ref[c]) * bvh.leaf_slot_bytes, slots * bvh.leaf_slot_bytes);
        }
    }
}

// boxes: one per primitive (non-empty); vis: its visibility flags; threads: build workers (>= 1).
// wide8: collapse to Bvh8Node (wide8) instead of Bvh4Node (wide); leaf_cost: see kLeafCostPacked.
Bvh build_bvh(const std::vector<BBoxD> &boxes, const std::vector<uint8_t> &vis, int threads = 1, bool wide8 = false,
              double leaf_cost = kLeafCostScalar);

// Bits set in x. The baseline build (no -mpopcnt) turns __builtin_popcount into a call to libgcc;
// this is the same count inline (SWAR), for code outside the RC_TARGET_AVX2 functions.
inline unsigned popcount32(uint32_t x) {
    x = x - ((x >> 1) & 0x55555555u);
    x = (x & 0x33333333u) + ((x >> 2) & 0x33333333u);
    return (((x + (x >> 4)) & 0x0F0F0F0Fu) * 0x01010101u) >> 24;
}

// True when the CPU running this has AVX2 and POPCNT (checked once; every AVX2 CPU has POPCNT).
// The extension is compiled for the x86-64 baseline; only the functions marked RC_TARGET_AVX2
// use AVX instructions (and popcnt, which the baseline's __builtin_popcount calls a libgcc
// function for: 0.7 % of the 100k primary batch's samples).
#if RC_BVH_SSE && defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
#define RC_BVH_AVX2 1
#include <immintrin.h>
#define RC_TARGET_AVX2 __attribute__((target("avx2,popcnt")))
// RC_NO_AVX2=1 in the environment (read once) forces the baseline paths, to test them on AVX2 CPUs.
inline bool cpu_has_avx2() {
    static const bool has = [] {
        const char *off = std::getenv("RC_NO_AVX2");
        if (off && off[0] && off[0] != '0') return false;
        __builtin_cpu_init();
        return __builtin_cpu_supports("avx2") != 0 && __builtin_cpu_supports("popcnt") != 0;
    }();
    return has;
}
#else
#define RC_BVH_AVX2 0
inline bool cpu_has_avx2() { return false; }
#endif

// Per-ray constants of the child test, hoisted out of the traversal loop: near/far plane offsets
// (in floats from Bvh4Node::lo) chosen by the direction signs, and (SSE) broadcast o and 1/d.
template <typename Real>
struct WideRay {
    const RayPre<Real> &r;
    int near[3], far[3];
#if RC_BVH_SSE
    __m128 o4[3], inv4[3], tmin4;     // float rays
    __m128d o2[3], inv2[3], tmin2;    // double rays (two children per register)
#endif
    explicit WideRay(const RayPre<Real> &ray) : r(ray) {
        for (int i = 0; i < 3; ++i) {
            near[i] = ray.neg[i] ? 12 + 4 * i : 4 * i;  // hi[i] : lo[i]
            far[i] = ray.neg[i] ? 4 * i : 12 + 4 * i;
#if RC_BVH_SSE
            if constexpr (std::is_same_v<Real, float>) {
                o4[i] = _mm_set1_ps(ray.o[i]);
                inv4[i] = _mm_set1_ps(ray.inv_d[i]);
            } else {
                o2[i] = _mm_set1_pd(ray.o[i]);
                inv2[i] = _mm_set1_pd(ray.inv_d[i]);
            }
#endif
        }
#if RC_BVH_SSE
        if constexpr (std::is_same_v<Real, float>) tmin4 = _mm_set1_ps(ray.tmin);
        else tmin2 = _mm_set1_pd(ray.tmin);
#endif
    }
};

// Entry distances and hit bits of the 4 child boxes of n (bit c set: child c is entered).
// kCheckVis false: every primitive is visible to the query (Bvh::uniform_vis & mask), so only empty
// child slots must be skipped, and their boxes (lo = +inf, hi = -inf) fail the slab test anyway:
// (+-inf - o) * inv_d is +inf for the near plane and -inf for the far one, whatever the sign of d.
template <bool kCheckVis, typename Real>
inline unsigned bvh4_children(const Bvh4Node &n, const WideRay<Real> &wr, unsigned mask, Real limit, Real t_entry[4]) {
    unsigned bits = 15;
    if constexpr (kCheckVis) {
        bits = 0;
        for (int c = 0; c < 4; ++c) bits |= unsigned((n.vis[c] & mask) != 0) << c;
        if (!bits) return 0;
    }
    const float *box = &n.lo[0][0];
#if RC_BVH_SSE
    if constexpr (std::is_same_v<Real, float>) {
        // _mm_max_ps(a, b) = a > b ? a : b and _mm_min_ps(a, b) = a < b ? a : b: the same
        // NaN-keeps-the-old-bound selects as slab_test (bbox.h), lane by lane.
        const __m128 widen = _mm_set1_ps(1.0f + 2.0f * gamma<float>(3));
        __m128 t0 = wr.tmin4, t1 = _mm_set1_ps(limit);
        for (int i = 0; i < 3; ++i) {
            const __m128 tn = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(box + wr.near[i]), wr.o4[i]), wr.inv4[i]);
            const __m128 tf =
                _mm_mul_ps(_mm_mul_ps(_mm_sub_ps(_mm_load_ps(box + wr.far[i]), wr.o4[i]), wr.inv4[i]), widen);
            t0 = _mm_max_ps(tn, t0);
            t1 = _mm_min_ps(tf, t1);
        }
        _mm_storeu_ps(t_entry, t0);
        return bits & unsigned(_mm_movemask_ps(_mm_cmple_ps(t0, t1)));
    } else {
        // double rays: children (0, 1) and (2, 3), float bounds widened exactly to double.
        const __m128d widen = _mm_set1_pd(1.0 + 2.0 * gamma<double>(3));
        const __m128d lim = _mm_set1_pd(limit);
        __m128d t0a = wr.tmin2, t0b = wr.tmin2, t1a = lim, t1b = lim;
        for (int i = 0; i < 3; ++i) {
            const __m128 nr = _mm_load_ps(box + wr.near[i]), fr = _mm_load_ps(box + wr.far[i]);
            const __m128d na = _mm_cvtps_pd(nr), nb = _mm_cvtps_pd(_mm_movehl_ps(nr, nr));
            const __m128d fa = _mm_cvtps_pd(fr), fb = _mm_cvtps_pd(_mm_movehl_ps(fr, fr));
            const __m128d o = wr.o2[i], inv = wr.inv2[i];
            t0a = _mm_max_pd(_mm_mul_pd(_mm_sub_pd(na, o), inv), t0a);
            t0b = _mm_max_pd(_mm_mul_pd(_mm_sub_pd(nb, o), inv), t0b);
            t1a = _mm_min_pd(_mm_mul_pd(_mm_mul_pd(_mm_sub_pd(fa, o), inv), widen), t1a);
            t1b = _mm_min_pd(_mm_mul_pd(_mm_mul_pd(_mm_sub_pd(fb, o), inv), widen), t1b);
        }
        _mm_storeu_pd(t_entry, t0a);
        _mm_storeu_pd(t_entry + 2, t0b);
        const unsigned hit = unsigned(_mm_movemask_pd(_mm_cmple_pd(t0a, t1a))) |
                             unsigned(_mm_movemask_pd(_mm_cmple_pd(t0b, t1b))) << 2;
        return bits & hit;
    }
#endif
#if !RC_BVH_SSE
    const RayPre<Real> &ray = wr.r;
    constexpr Real widen = Real(1) + Real(2) * gamma<Real>(3);
    unsigned hit = 0;
    for (int c = 0; c < 4; ++c) {
        Real t0 = ray.tmin, t1 = limit;
        for (int i = 0; i < 3; ++i) {
            const Real tn = (Real(box[wr.near[i] + c]) - ray.o[i]) * ray.inv_d[i];
            const Real tf = (Real(box[wr.far[i] + c]) - ray.o[i]) * ray.inv_d[i] * widen;
            t0 = tn > t0 ? tn : t0;
            t1 = tf < t1 ? tf : t1;
        }
        t_entry[c] = t0;
        hit |= unsigned(t0 <= t1) << c;
    }
    return bits & hit;
#endif
}

// Orders the hit children in `bits` near to far by their entry distances te (ties: lower child
// index): the nearest becomes `cur`, the others are pushed far to near, so the stack pops them
// near to far. One child costs no stack traffic. make(c) builds child c's stack entry. Shared by
// the 4-wide (SSE/scalar), 8-wide (AVX2) and packet (frustum.h) traversals; bits != 0.
template <int W, typename Entry, typename T, typename Make>
RC_ALWAYS_INLINE void order_children(unsigned bits, const T *te, Make &&make, Entry *stack, int &sp, Entry &cur) {
    const int c0 = __builtin_ctz(bits);
    bits &= bits - 1;
    if (!bits) {
        cur = make(c0);
        return;
    }
    const int c1 = __builtin_ctz(bits);
    bits &= bits - 1;
    if (!bits) {
        const int a = te[c1] < te[c0] ? c1 : c0, b = a == c0 ? c1 : c0;
        stack[sp++] = make(b);
        cur = make(a);
        return;
    }
    // Three or more: insertion sort near to far.
    int idx[W] = {c0, c1}, k = 2;
    if (te[c1] < te[c0]) { idx[0] = c1; idx[1] = c0; }
    while (bits) {
        const int c = __builtin_ctz(bits);
        bits &= bits - 1;
        int j = k++;
        while (j > 0 && te[idx[j - 1]] > te[c]) { idx[j] = idx[j - 1]; --j; }
        idx[j] = c;
    }
    for (int j = k - 1; j > 0; --j) stack[sp++] = make(idx[j]);
    cur = make(idx[0]);
}

// Pops into cur the top stack entry that is still reachable (its entry distance not past limit),
// dropping those above it that are not; false when none is left. Shared by the traversals here
// and in frustum.h.
template <typename Entry, typename T>
RC_ALWAYS_INLINE bool pop_reachable(const Entry *stack, int &sp, T limit, Entry &cur) {
    while (sp > 0) {
        const Entry &e = stack[--sp];
        if (!(e.t > limit)) {
            cur = e;
            return true;
        }
    }
    return false;
}

template <bool kCheckVis, typename Real, typename Leaf>
inline bool bvh_traverse_wide(const Bvh &bvh, const RayPre<Real> &ray, unsigned mask, const Real &limit, Leaf &leaf) {
    const Bvh4Node *N = bvh.wide.data();
    struct Entry {
        uint32_t ref;
        uint32_t count;  // 0: interior (ref = wide node); > 0: leaf (ref = first slot)
        Real t;
    };
    Entry stack[kWideStackSize];
    int sp = 0;
    Entry cur{0, 0, ray.tmin};
    const WideRay<Real> wr(ray);
    for (;;) {
        if (cur.count) {
            if (leaf(cur.ref, unsigned(cur.count))) return true;
        } else {
            const Bvh4Node &n = N[cur.ref];
            Real te[4];
            unsigned bits = bvh4_children<kCheckVis>(n, wr, mask, limit, te);
            if (bits) {
                if (bvh.prefetch) prefetch_children(bvh, N, n, bits);
                order_children<4>(bits, te, [&](int c) { return Entry{n.ref[c], n.count[c], te[c]}; }, stack, sp, cur);
                continue;
            }
        }
        if (!pop_reachable(stack, sp, limit, cur)) return false;
    }
}

}  // namespace rc

#include "bvh8.h"  // the 8-wide (AVX2) traversal and bvh_traverse, which picks the traversal
