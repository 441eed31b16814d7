// bvh.h - bounding volume hierarchy over the bounded primitives (triangles and spheres; planes
// are unbounded and tested outside it): node layout, binned-SAH build, ordered traversal.
//
// Layout (32 bytes per node, nodes in one array, root = node 0):
//   BBoxF box      24 bytes, float32 box rounded outwards (contains its primitives exactly)
//   uint32 first   interior: index of the left child; the right child is first + 1 (siblings are
//                  adjacent, so one cache line holds both boxes the traversal tests together);
//                  leaf: first slot in the primitive order array
//   uint16 count   0 = interior node; > 0 = number of primitives in the leaf (<= kMaxLeafSize)
//   uint8  vis     OR of the visibility flags of every primitive below: a query whose mask shares
//                  no bit with it skips the subtree
// Primitive slots: Bvh::order[slot] = index of the primitive in the build input; the leaf with
// (first, count) owns the slots [first, first + count). The tracer stores the primitive data in
// slot order so that a leaf reads contiguous memory.
//
// Build (bvh.cpp): top-down binned SAH (Wald 2007; pbrt-v4 BVHAggregate::buildRecursive), 16
// centroid bins on each axis, cost = 1 (traversal) + sum_i A_i/A N_i (intersections); a node
// becomes a leaf when that is no cheaper and it has <= kMaxLeafSize primitives. Deterministic:
// sequential, and std::partition only depends on its input. Depth is capped (median splits past
// kSahDepth) so the traversal stack of kStackSize entries cannot overflow.
//
// Traversal: the ray enters the root if its box is hit in [tmin, limit]; an interior node tests
// both children, descends into the nearer one and pushes the other with its entry distance;
// popped nodes whose entry distance is beyond the current limit are skipped. `limit` is a
// reference: the leaf callback shrinks it as closer hits are found (closest hit), or the callback
// returns true to stop at the first hit (any hit / occlusion).
#pragma once

#include <cstdint>
#include <vector>

#include "bbox.h"

namespace rc {

struct BvhNode {
    BBoxF box;
    uint32_t first;
    uint16_t count;
    uint8_t vis;
    uint8_t pad;
};
static_assert(sizeof(BvhNode) == 32, "BVH nodes must stay 32 bytes");

constexpr int kMaxLeafSize = 8;
constexpr int kSahBins = 16;
constexpr int kSahDepth = 48;
constexpr int kStackSize = 128;

struct Bvh {
    std::vector<BvhNode> nodes;
    std::vector<uint32_t> order;
    int depth = 0;
};

// boxes: one per primitive (non-empty); vis: its visibility flags.
Bvh build_bvh(const std::vector<BBoxD> &boxes, const std::vector<uint8_t> &vis);

template <typename Real, typename Leaf>
inline bool bvh_traverse(const std::vector<BvhNode> &nodes, const RayPre<Real> &ray, unsigned mask,
                         const Real &limit, Leaf &&leaf) {
    if (nodes.empty()) return false;
    const BvhNode *N = nodes.data();
    Real t_entry;
    if (!(N[0].vis & mask) || !slab_test(N[0].box, ray, limit, t_entry)) return false;
    uint32_t stack_node[kStackSize];
    Real stack_t[kStackSize];
    int sp = 0;
    uint32_t ni = 0;
    for (;;) {
        const BvhNode &n = N[ni];
        if (n.count) {
            if (leaf(n.first, unsigned(n.count))) return true;
        } else {
            uint32_t a = n.first, b = n.first + 1;
            Real ta, tb;
            const bool ha = (N[a].vis & mask) && slab_test(N[a].box, ray, limit, ta);
            const bool hb = (N[b].vis & mask) && slab_test(N[b].box, ray, limit, tb);
            if (ha && hb) {
                if (tb < ta) { std::swap(a, b); std::swap(ta, tb); }
                stack_node[sp] = b;
                stack_t[sp] = tb;
                ++sp;
                ni = a;
                continue;
            }
            if (ha) { ni = a; continue; }
            if (hb) { ni = b; continue; }
        }
        for (;;) {
            if (sp == 0) return false;
            --sp;
            if (!(stack_t[sp] > limit)) break;  // still reachable: its entry is not past the limit
        }
        ni = stack_node[sp];
    }
}

}  // namespace rc
