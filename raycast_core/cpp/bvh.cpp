// bvh.cpp - parallel binned SAH build of the binary BVH and its 4- or 8-wide collapse (bvh.h).
#include "bvh.h"

#include <algorithm>
#include <cmath>
#include <thread>

#if defined(__unix__) || defined(__APPLE__)
#include <unistd.h>
#endif

namespace rc {
namespace {

// Float box padded to 4 lanes (the 4th lane mirrors x) so that grow() compiles to minps/maxps.
// Primitive boxes are rounded outwards to float once; since outward rounding is monotone, the
// union of rounded boxes is the rounding of the exact union, i.e. the node boxes are the same as
// rounding the double union (BBoxD::to_float) at every node.
struct alignas(16) FBox {
    static constexpr float kInf = std::numeric_limits<float>::infinity();
    float lo[4] = {kInf, kInf, kInf, kInf};
    float hi[4] = {-kInf, -kInf, -kInf, -kInf};
#if RC_BVH_SSE
    // _mm_min_ps(a, b) = a < b ? a : b, the scalar selects below (no NaNs here: finite boxes).
    void grow(const FBox &b) {
        _mm_store_ps(lo, _mm_min_ps(_mm_load_ps(b.lo), _mm_load_ps(lo)));
        _mm_store_ps(hi, _mm_max_ps(_mm_load_ps(b.hi), _mm_load_ps(hi)));
    }
    void grow_point(const float *p) {
        const __m128 v = _mm_loadu_ps(p);
        _mm_store_ps(lo, _mm_min_ps(v, _mm_load_ps(lo)));
        _mm_store_ps(hi, _mm_max_ps(v, _mm_load_ps(hi)));
    }
#else
    void grow(const FBox &b) {
        for (int i = 0; i < 4; ++i) {
            lo[i] = b.lo[i] < lo[i] ? b.lo[i] : lo[i];
            hi[i] = b.hi[i] > hi[i] ? b.hi[i] : hi[i];
        }
    }
    void grow_point(const float *p) {
        for (int i = 0; i < 4; ++i) {
            lo[i] = p[i] < lo[i] ? p[i] : lo[i];
            hi[i] = p[i] > hi[i] ? p[i] : hi[i];
        }
    }
#endif
    double half_area() const {
        if (!(lo[0] <= hi[0])) return 0.0;
        const double dx = double(hi[0]) - lo[0], dy = double(hi[1]) - lo[1], dz = double(hi[2]) - lo[2];
        return dx * dy + dy * dz + dz * dx;
    }
    BBoxF to_bbox() const { return BBoxF{{lo[0], lo[1], lo[2]}, {hi[0], hi[1], hi[2]}}; }
};

// One subtree's nodes (root = nodes[0], child indices local to this array).
struct Sub {
    std::vector<BvhNode> nodes;
    int depth = 0;
};

struct Builder {
    const std::vector<uint8_t> &vis;
    std::vector<FBox> boxes;
    std::vector<float> centroid;  // 4 per primitive (x, y, z, x)
    std::vector<uint32_t> order;
    double leaf_cost = kLeafCostScalar;

    Builder(const std::vector<BBoxD> &b, const std::vector<uint8_t> &v) : vis(v) {
        boxes.resize(b.size());
        centroid.resize(4 * b.size());
        order.resize(b.size());
        for (size_t i = 0; i < b.size(); ++i) {
            const BBoxF f = b[i].to_float();
            for (int k = 0; k < 4; ++k) {
                boxes[i].lo[k] = f.lo[k % 3];
                boxes[i].hi[k] = f.hi[k % 3];
                centroid[4 * i + k] = 0.5f * f.lo[k % 3] + 0.5f * f.hi[k % 3];
            }
            order[i] = uint32_t(i);
        }
    }

    void bounds(uint32_t begin, uint32_t end, FBox &box, FBox &cbox) const {
        box = FBox();
        cbox = FBox();
        for (uint32_t s = begin; s < end; ++s) {
            box.grow(boxes[order[s]]);
            cbox.grow_point(&centroid[4 * order[s]]);
        }
    }

    uint8_t make_leaf(Sub &out, uint32_t ni, uint32_t begin, uint32_t end, const FBox &box) const {
        BvhNode &n = out.nodes[ni];
        n.box = box.to_bbox();
        n.first = begin;
        n.count = uint16_t(end - begin);
        uint8_t v = 0;
        for (uint32_t s = begin; s < end; ++s) v |= vis[order[s]];
        n.vis = v;
        n.pad = 0;
        return v;
    }

    // Bin of centroid coordinate c among nb; scale finite, so (c - lo) * scale is finite.
    static int bin_of(float c, float lo, float scale, int nb) {
        const float x = (c - lo) * scale;  // branch-free clamp to [0, nb - 1] (maxss, minss)
        return int(std::min(std::max(x, 0.0f), float(nb - 1)));
    }

    // Builds node ni of `out` over slots [begin, end) with bounds box / cbox; returns its vis.
    uint8_t build(Sub &out, uint32_t ni, uint32_t begin, uint32_t end, int depth, const FBox &box,
                  const FBox &cbox, int threads) {
        out.depth = std::max(out.depth, depth + 1);
        const uint32_t count = end - begin;
        if (count == 1) return make_leaf(out, ni, begin, end, box);

        // Best SAH split over all axes and bin boundaries (one pass bins the three axes); small
        // nodes use fewer bins (count of them), which keeps the per-node cost in proportion.
        const int nb = count <= 64 ? int(std::min<uint32_t>(8, count)) : kSahBins;
        int best_axis = -1, best_bin = 0;
        double best_cost = std::numeric_limits<double>::infinity();
        float split_lo = 0, split_scale = 0;
        FBox lbox, lcbox, rbox, rcbox;
        if (depth < kSahDepth) {
            FBox bin_box[3][kSahBins];
            uint32_t bin_n[3][kSahBins];
            float lo[3], scale[3];
            bool usable[3];
            for (int a = 0; a < 3; ++a) {
                const float ext = cbox.hi[a] - cbox.lo[a];
                scale[a] = ext > 0 ? float(nb) / ext : 0.0f;
                usable[a] = ext > 0 && std::isfinite(scale[a]);
                if (!usable[a]) scale[a] = 0.0f;
                lo[a] = cbox.lo[a];
                for (int k = 0; k < nb; ++k) {
                    bin_box[a][k] = FBox();
                    bin_n[a][k] = 0;
                }
            }
            for (uint32_t s = begin; s < end; ++s) {
                const uint32_t p = order[s];
                const float *c = &centroid[4 * p];
                const FBox &pb = boxes[p];
                for (int a = 0; a < 3; ++a) {
                    const int k = bin_of(c[a], lo[a], scale[a], nb);
                    ++bin_n[a][k];
                    bin_box[a][k].grow(pb);
                }
            }
            for (int a = 0; a < 3; ++a) {
                if (!usable[a]) continue;
                double right_cost[kSahBins];
                FBox acc;
                uint32_t acc_n = 0;
                for (int k = nb - 1; k > 0; --k) {
                    acc.grow(bin_box[a][k]);
                    acc_n += bin_n[a][k];
                    right_cost[k] = acc_n ? acc.half_area() * acc_n : 0.0;
                }
                acc = FBox();
                acc_n = 0;
                for (int k = 0; k < nb - 1; ++k) {  // boundary after bin k
                    acc.grow(bin_box[a][k]);
                    acc_n += bin_n[a][k];
                    if (acc_n == 0 || acc_n == count) continue;
                    const double cost = acc.half_area() * acc_n + right_cost[k + 1];
                    if (cost < best_cost) {
                        best_cost = cost;
                        best_axis = a;
                        best_bin = k;
                    }
                }
            }
            if (best_axis >= 0) {
                for (int k = 0; k < nb; ++k) (k <= best_bin ? lbox : rbox).grow(bin_box[best_axis][k]);
                split_lo = lo[best_axis];
                split_scale = scale[best_axis];
            }
        }

        const double parent_area = box.half_area();
        const double split_cost =
            best_axis >= 0 ? 1.0 + (parent_area > 0 ? best_cost / parent_area : double(count)) : 0.0;
        uint32_t mid;
        if (best_axis >= 0) {
            if (count <= uint32_t(kMaxLeafSize) && leaf_cost * double(count) <= split_cost)
                return make_leaf(out, ni, begin, end, box);
            const int axis = best_axis, split = best_bin;
            auto it = std::partition(order.begin() + begin, order.begin() + end, [&](uint32_t p) {
                return bin_of(centroid[4 * p + axis], split_lo, split_scale, nb) <= split;
            });
            mid = uint32_t(it - order.begin());
            for (uint32_t s = begin; s < mid; ++s) lcbox.grow_point(&centroid[4 * order[s]]);
            for (uint32_t s = mid; s < end; ++s) rcbox.grow_point(&centroid[4 * order[s]]);
        } else {
            // No usable SAH split (all centroids equal, or depth cap): leaf if small, else split
            // the slots in the middle, ordered by centroid on the widest axis.
            if (count <= uint32_t(kMaxLeafSize)) return make_leaf(out, ni, begin, end, box);
            int axis = 0;
            float ext = -1;
            for (int k = 0; k < 3; ++k)
                if (cbox.hi[k] - cbox.lo[k] > ext) { ext = cbox.hi[k] - cbox.lo[k]; axis = k; }
            mid = begin + count / 2;
            std::nth_element(order.begin() + begin, order.begin() + mid, order.begin() + end,
                             [&](uint32_t a, uint32_t b) {
                                 const float ca = centroid[4 * a + axis], cb = centroid[4 * b + axis];
                                 return ca < cb || (ca == cb && a < b);
                             });
            bounds(begin, mid, lbox, lcbox);
            bounds(mid, end, rbox, rcbox);
        }

        uint8_t v;
        uint32_t left;
        if (depth < kParDepth && count >= kParMin) {
            // Two tasks with their own node arrays, merged in a fixed order (see bvh.h).
            Sub L, R;
            L.nodes.reserve(2 * size_t(mid - begin));
            R.nodes.reserve(2 * size_t(end - mid));
            L.nodes.emplace_back();
            R.nodes.emplace_back();
            uint8_t vl = 0, vr = 0;
            if (threads > 1) {
                const int tl = threads / 2;
                std::thread worker([&] { vl = build(L, 0, begin, mid, depth + 1, lbox, lcbox, tl); });
                vr = build(R, 0, mid, end, depth + 1, rbox, rcbox, threads - tl);
                worker.join();
            } else {
                vl = build(L, 0, begin, mid, depth + 1, lbox, lcbox, 1);
                vr = build(R, 0, mid, end, depth + 1, rbox, rcbox, 1);
            }
            v = vl | vr;
            left = uint32_t(out.nodes.size());
            const uint32_t baseL = left + 2, baseR = baseL + uint32_t(L.nodes.size()) - 1;
            auto reloc = [](BvhNode n, uint32_t base) {
                if (!n.count) n.first = base + n.first - 1;  // local k >= 1 -> base + k - 1
                return n;
            };
            out.nodes.push_back(reloc(L.nodes[0], baseL));
            out.nodes.push_back(reloc(R.nodes[0], baseR));
            for (size_t k = 1; k < L.nodes.size(); ++k) out.nodes.push_back(reloc(L.nodes[k], baseL));
            for (size_t k = 1; k < R.nodes.size(); ++k) out.nodes.push_back(reloc(R.nodes[k], baseR));
            out.depth = std::max(out.depth, std::max(L.depth, R.depth));
        } else {
            left = uint32_t(out.nodes.size());
            out.nodes.emplace_back();
            out.nodes.emplace_back();
            v = build(out, left, begin, mid, depth + 1, lbox, lcbox, 1);
            v |= build(out, left + 1, mid, end, depth + 1, rbox, rcbox, 1);
        }
        BvhNode &n = out.nodes[ni];
        n.box = box.to_bbox();
        n.first = left;
        n.count = 0;
        n.vis = v;
        n.pad = 0;
        return v;
    }
};

double half_area(const BBoxF &b) {
    const double dx = double(b.hi[0]) - b.lo[0], dy = double(b.hi[1]) - b.lo[1], dz = double(b.hi[2]) - b.lo[2];
    return dx * dy + dy * dz + dz * dx;
}

// Wide node (W = 4: Bvh4Node, W = 8: Bvh8Node) for binary interior node bi (appended to wide;
// returns its index).
template <int W, typename Node>
uint32_t collapse(const std::vector<BvhNode> &nodes, uint32_t bi, HugeVector<Node> &wide) {
    uint32_t kids[W] = {nodes[bi].first, nodes[bi].first + 1};
    int k = 2;
    while (k < W) {  // open the interior child with the largest area
        int best = -1;
        double best_area = -1;
        for (int c = 0; c < k; ++c)
            if (!nodes[kids[c]].count && half_area(nodes[kids[c]].box) > best_area) {
                best = c;
                best_area = half_area(nodes[kids[c]].box);
            }
        if (best < 0) break;
        const uint32_t f = nodes[kids[best]].first;
        for (int c = k; c > best + 1; --c) kids[c] = kids[c - 1];
        kids[best] = f;
        kids[best + 1] = f + 1;
        ++k;
    }
    const uint32_t w = uint32_t(wide.size());
    wide.emplace_back();
    Node tmp{};
    for (int c = 0; c < W; ++c) {
        for (int a = 0; a < 3; ++a) {
            tmp.lo[a][c] = std::numeric_limits<float>::infinity();
            tmp.hi[a][c] = -std::numeric_limits<float>::infinity();
        }
    }
    for (int c = 0; c < k; ++c) {
        const BvhNode &n = nodes[kids[c]];
        for (int a = 0; a < 3; ++a) {
            tmp.lo[a][c] = n.box.lo[a];
            tmp.hi[a][c] = n.box.hi[a];
        }
        tmp.vis[c] = n.vis;
        tmp.count[c] = uint8_t(n.count);
        tmp.ref[c] = n.count ? n.first : collapse<W>(nodes, kids[c], wide);
    }
    wide[w] = tmp;
    return w;
}

template <int W, typename Node>
void collapse_root(const std::vector<BvhNode> &nodes, HugeVector<Node> &wide) {
    wide.reserve(nodes.size() / (W / 2) + 1);
    if (nodes[0].count) {  // a single leaf: a wide root with one child
        Node r{};
        for (int c = 0; c < W; ++c)
            for (int a = 0; a < 3; ++a) {
                r.lo[a][c] = c ? std::numeric_limits<float>::infinity() : nodes[0].box.lo[a];
                r.hi[a][c] = c ? -std::numeric_limits<float>::infinity() : nodes[0].box.hi[a];
            }
        r.ref[0] = nodes[0].first;
        r.count[0] = uint8_t(nodes[0].count);
        r.vis[0] = nodes[0].vis;
        wide.push_back(r);
    } else {
        collapse<W>(nodes, 0, wide);
    }
}

}  // namespace

size_t l2_cache_bytes() {
    static const size_t l2 = [] {
        long v = 0;
#if defined(_SC_LEVEL2_CACHE_SIZE)
        v = sysconf(_SC_LEVEL2_CACHE_SIZE);
#endif
        return v > 0 ? size_t(v) : size_t(1) << 20;
    }();
    return l2;
}

Bvh build_bvh(const std::vector<BBoxD> &boxes, const std::vector<uint8_t> &vis, int threads, bool wide8,
              double leaf_cost) {
    Bvh out;
    if (boxes.empty()) return out;
    Builder b(boxes, vis);
    b.leaf_cost = leaf_cost;
    Sub root;
    root.nodes.reserve(2 * boxes.size());
    root.nodes.emplace_back();
    FBox box, cbox;
    b.bounds(0, uint32_t(boxes.size()), box, cbox);
    b.build(root, 0, 0, uint32_t(boxes.size()), 0, box, cbox, std::max(threads, 1));
    out.nodes = std::move(root.nodes);
    out.depth = root.depth;
    out.order = std::move(b.order);
    out.uniform_vis = vis[0];
    for (uint8_t v : vis)
        if (v != vis[0]) out.uniform_vis = 0;
    if (wide8) collapse_root<8>(out.nodes, out.wide8);
    else collapse_root<4>(out.nodes, out.wide);
    return out;
}

}  // namespace rc
