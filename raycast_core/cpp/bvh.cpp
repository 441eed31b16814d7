// bvh.cpp - binned SAH build of the BVH described in bvh.h.
#include "bvh.h"

#include <algorithm>

namespace rc {
namespace {

struct Builder {
    const std::vector<BBoxD> &boxes;
    const std::vector<uint8_t> &vis;
    std::vector<double> centroid;  // 3 per primitive
    Bvh out;

    Builder(const std::vector<BBoxD> &b, const std::vector<uint8_t> &v) : boxes(b), vis(v) {
        centroid.resize(3 * b.size());
        for (size_t i = 0; i < b.size(); ++i)
            for (int k = 0; k < 3; ++k) centroid[3 * i + k] = 0.5 * (b[i].lo[k] + b[i].hi[k]);
    }

    void make_leaf(uint32_t ni, uint32_t begin, uint32_t end, const BBoxD &box) {
        BvhNode &n = out.nodes[ni];
        n.box = box.to_float();
        n.first = begin;
        n.count = uint16_t(end - begin);
        uint8_t v = 0;
        for (uint32_t s = begin; s < end; ++s) v |= vis[out.order[s]];
        n.vis = v;
        n.pad = 0;
    }

    // Builds node ni over slots [begin, end); returns its visibility union.
    uint8_t build(uint32_t ni, uint32_t begin, uint32_t end, int depth) {
        out.depth = std::max(out.depth, depth + 1);
        BBoxD box, cbox;
        for (uint32_t s = begin; s < end; ++s) {
            const uint32_t p = out.order[s];
            box.grow(boxes[p]);
            cbox.grow(&centroid[3 * p]);
        }
        const uint32_t count = end - begin;
        if (count == 1) {
            make_leaf(ni, begin, end, box);
            return out.nodes[ni].vis;
        }

        // Best SAH split over all axes and bin boundaries.
        int best_axis = -1, best_bin = 0;
        double best_cost = std::numeric_limits<double>::infinity();
        if (depth < kSahDepth) {
            for (int axis = 0; axis < 3; ++axis) {
                const double lo = cbox.lo[axis], ext = cbox.hi[axis] - cbox.lo[axis];
                if (!(ext > 0)) continue;
                BBoxD bin_box[kSahBins];
                uint32_t bin_count[kSahBins] = {};
                const double scale = kSahBins / ext;
                for (uint32_t s = begin; s < end; ++s) {
                    const uint32_t p = out.order[s];
                    int b = int((centroid[3 * p + axis] - lo) * scale);
                    b = std::min(std::max(b, 0), kSahBins - 1);
                    ++bin_count[b];
                    bin_box[b].grow(boxes[p]);
                }
                // Right-to-left sweep: cost of the right part for each boundary.
                double right_cost[kSahBins];
                BBoxD acc;
                uint32_t acc_n = 0;
                for (int b = kSahBins - 1; b > 0; --b) {
                    acc.grow(bin_box[b]);
                    acc_n += bin_count[b];
                    right_cost[b] = acc_n ? acc.half_area() * acc_n : 0.0;
                }
                acc = BBoxD();
                acc_n = 0;
                for (int b = 0; b < kSahBins - 1; ++b) {  // boundary after bin b
                    acc.grow(bin_box[b]);
                    acc_n += bin_count[b];
                    if (acc_n == 0 || acc_n == count) continue;
                    const double cost = acc.half_area() * acc_n + right_cost[b + 1];
                    if (cost < best_cost) {
                        best_cost = cost;
                        best_axis = axis;
                        best_bin = b;
                    }
                }
            }
        }

        const double parent_area = box.half_area();
        const double split_cost =
            best_axis >= 0 ? 1.0 + (parent_area > 0 ? best_cost / parent_area : double(count)) : 0.0;
        uint32_t mid;
        if (best_axis >= 0) {
            if (count <= uint32_t(kMaxLeafSize) && double(count) <= split_cost) {
                make_leaf(ni, begin, end, box);
                return out.nodes[ni].vis;
            }
            const double lo = cbox.lo[best_axis];
            const double scale = kSahBins / (cbox.hi[best_axis] - lo);
            const int axis = best_axis, split = best_bin;
            auto it = std::partition(out.order.begin() + begin, out.order.begin() + end, [&](uint32_t p) {
                int b = int((centroid[3 * p + axis] - lo) * scale);
                b = std::min(std::max(b, 0), kSahBins - 1);
                return b <= split;
            });
            mid = uint32_t(it - out.order.begin());
        } else {
            // No usable SAH split (all centroids equal, or depth cap): leaf if small, else split
            // the slots in the middle, ordered by centroid on the widest axis.
            if (count <= uint32_t(kMaxLeafSize)) {
                make_leaf(ni, begin, end, box);
                return out.nodes[ni].vis;
            }
            int axis = 0;
            double ext = -1;
            for (int k = 0; k < 3; ++k)
                if (cbox.hi[k] - cbox.lo[k] > ext) { ext = cbox.hi[k] - cbox.lo[k]; axis = k; }
            mid = begin + count / 2;
            std::nth_element(out.order.begin() + begin, out.order.begin() + mid, out.order.begin() + end,
                             [&](uint32_t a, uint32_t b) {
                                 const double ca = centroid[3 * a + axis], cb = centroid[3 * b + axis];
                                 return ca < cb || (ca == cb && a < b);
                             });
        }

        const uint32_t left = uint32_t(out.nodes.size());
        out.nodes.emplace_back();
        out.nodes.emplace_back();
        const uint8_t v = build(left, begin, mid, depth + 1) | build(left + 1, mid, end, depth + 1);
        BvhNode &n = out.nodes[ni];
        n.box = box.to_float();
        n.first = left;
        n.count = 0;
        n.vis = v;
        n.pad = 0;
        return v;
    }
};

}  // namespace

Bvh build_bvh(const std::vector<BBoxD> &boxes, const std::vector<uint8_t> &vis) {
    Builder b(boxes, vis);
    if (boxes.empty()) return std::move(b.out);
    b.out.order.resize(boxes.size());
    for (size_t i = 0; i < boxes.size(); ++i) b.out.order[i] = uint32_t(i);
    b.out.nodes.reserve(2 * boxes.size());
    b.out.nodes.emplace_back();
    b.build(0, 0, uint32_t(boxes.size()), 0);
    return std::move(b.out);
}

}  // namespace rc
