// tracer_build.h - construction of the tracer's acceleration structures (member definitions,
// included at the end of tracer.h): the slot data of one BVH (build_blas: packet-aligned leaf
// slots, the float32 SoA triangle packets) and the two-level build (build_two_level: one BLAS per
// run of one object's primitives, shared with a previous tracer when bit-identical, and the
// top-level BVH over their root boxes).
#pragma once

namespace rc {

template <typename Real>
bool Tracer<Real>::add_triangle(size_t i, std::vector<BBoxD> &boxes, std::vector<Real> &geom) const {
    const Vec3<Real> p0 = vertex(i, 0), p1 = vertex(i, 1), p2 = vertex(i, 2);
    const Vec3<Real> c = cross(p1 - p0, p2 - p0);
    if (c.x == 0 && c.y == 0 && c.z == 0) return false;  // degenerate in Real: never hit
    BBoxD b;
    for (const Vec3<Real> &p : {p0, p1, p2}) {
        const double q[3] = {double(p.x), double(p.y), double(p.z)};
        b.grow(q);
        geom.push_back(p.x); geom.push_back(p.y); geom.push_back(p.z);
    }
    boxes.push_back(b);
    return true;
}

template <typename Real>
void Tracer<Real>::add_sphere(size_t i, std::vector<BBoxD> &boxes, std::vector<Real> &geom) const {
    BBoxD b;
    for (int k = 0; k < 3; ++k) {
        b.lo[k] = double(sc_[3 * i + k]) - double(sr_[i]);
        b.hi[k] = double(sc_[3 * i + k]) + double(sr_[i]);
    }
    boxes.push_back(b);
    for (int k = 0; k < 3; ++k) geom.push_back(sc_[3 * i + k]);
    geom.push_back(sr_[i]);
    for (int k = 0; k < 5; ++k) geom.push_back(Real(0));
}

template <typename Real>
void Tracer<Real>::build_blas(Blas &B, const std::vector<BBoxD> &boxes, const std::vector<uint8_t> &bvis,
                const std::vector<int32_t> &ids, const std::vector<Real> &geom, size_t tri_end) const {
    B.tri_end = tri_end;
    B.bvh = build_bvh(boxes, bvis, resolve_threads(opt_.threads), std::is_same_v<Real, float> && cpu_has_avx2(),
                      std::is_same_v<Real, float> && RC_BVH_SSE ? kLeafCostPacked : kLeafCostScalar);
    Bvh &bvh = B.bvh;
    // Slot renumbering (float32 with SSE only): every leaf starts at a multiple of 4 (its last group padded with empty
    // slots), so slots [4p, 4p + 4) are triangle packet p (TriPack4) and a leaf's packets are
    // first / 4 .. (first + count + 3) / 4 with no lookup. Only the leaf refs of the wide nodes
    // change; bvh.order (build order) is kept as built.
    std::vector<uint32_t> old_slot;  // per new slot: build slot, or UINT32_MAX (padding)
    old_slot.reserve(bvh.order.size() + bvh.order.size() / 2 + 4);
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
        renumber(bvh.wide, 4);
        renumber(bvh.wide8, 8);
    } else {  // float64 / no SSE: no packets, the build's slot order unchanged
        for (uint32_t k = 0; k < uint32_t(bvh.order.size()); ++k) old_slot.push_back(k);
    }
    const size_t nslot = old_slot.size();
    B.slot_geom.assign(9 * nslot, Real(0));
    B.slot_id.assign(nslot, -1);
    B.slot_vis.assign(nslot, 0);
    for (size_t s2 = 0; s2 < nslot; ++s2) {
        if (old_slot[s2] == UINT32_MAX) continue;
        const uint32_t k = bvh.order[old_slot[s2]];
        B.slot_id[s2] = ids[k];
        B.slot_vis[s2] = bvis[k];
        std::copy(&geom[9 * size_t(k)], &geom[9 * size_t(k)] + 9, &B.slot_geom[9 * s2]);
    }
#if RC_BVH_SSE
    if constexpr (std::is_same_v<Real, float>) {
        B.packs.resize(nslot / 4);
        for (size_t s2 = 0; s2 < nslot; ++s2) {
            TriPack4 &pk = B.packs[s2 / 4];
            const int l = int(s2 % 4);
            const bool tri = B.slot_id[s2] >= 0 && size_t(B.slot_id[s2]) < tri_end;
            pk.id[l] = tri ? B.slot_id[s2] : -1;
            // Spheres and padding: NaN vertices, whose t is NaN and never inside (tmin, limit).
            for (int i = 0; i < 9; ++i) pk.v[i][l] = tri ? B.slot_geom[9 * s2 + size_t(i)] : std::numeric_limits<float>::quiet_NaN();
        }
    }
#endif
    point_leaf_data(B);
    bvh.set_traversal_bytes(nslot * bvh.leaf_slot_bytes);
}

// What the traversal prefetches for a leaf (bvh.h prefetch_children): float32, the packets,
// which the watertight test reads when every primitive is visible to the query (the common
// case; the Moeller-Trumbore test, mixed visibility and sphere slots read slot_geom instead,
// and for them the prefetch is wasted); float64, the slot geometry.
template <typename Real>
void Tracer<Real>::point_leaf_data(Blas &B) {
    Bvh &bvh = B.bvh;
#if RC_BVH_SSE
    if constexpr (std::is_same_v<Real, float>) {
        bvh.leaf_data = reinterpret_cast<const char *>(B.packs.data());
        bvh.leaf_slot_bytes = uint32_t(sizeof(TriPack4) / 4);
        bvh.leaf_slot_group = 4;
        return;
    }
#endif
    bvh.leaf_data = reinterpret_cast<const char *>(B.slot_geom.data());
    bvh.leaf_slot_bytes = uint32_t(9 * sizeof(Real));
}

template <typename Real>
size_t Tracer<Real>::traversal_bytes() const {
    size_t bytes = 0;
    for (const auto &b : blases_) bytes += b->bvh.traversal_bytes;
    return bytes;
}

template <typename Real>
size_t Tracer<Real>::memory_bytes() const {
    auto bytes = [](const auto &v) { return v.capacity() * sizeof(v[0]); };
    size_t n = bytes(pos_) + bytes(tris_) + bytes(cn_) + bytes(material_) + bytes(object_) + bytes(vis_) +
               bytes(sc_) + bytes(sr_) + bytes(pq_) + bytes(pn_) + bytes(pD_) + bytes(blases_) + bytes(blas_base_) +
               bytes(blas_vis_) + tlas_.memory_bytes() + bytes(tlas_ids_);
    for (const auto &b : blases_) {
        n += sizeof(Blas) + b->bvh.memory_bytes() + bytes(b->slot_geom) + bytes(b->slot_id) + bytes(b->slot_vis) +
             bytes(b->key);
#if RC_BVH_SSE
        n += bytes(b->packs);
#endif
    }
    return n;
}

template <typename Real>
bool Tracer<Real>::shares_blas_memory_with(const Tracer &other) const {
    auto same = [](const auto &a, const auto &b) { return !a.empty() && a.data() == b.data(); };
    for (const auto &a : blases_)
        for (const auto &b : other.blases_) {
            if (a == b || same(a->bvh.wide8, b->bvh.wide8) || same(a->bvh.wide, b->bvh.wide) ||
                same(a->slot_geom, b->slot_geom) || same(a->slot_id, b->slot_id))
                return true;
#if RC_BVH_SSE
            if (same(a->packs, b->packs)) return true;
#endif
        }
    return false;
}

template <typename Real>
bool Tracer<Real>::leaf_data_is_own() const {
    for (const auto &b : blases_) {
        const char *own = reinterpret_cast<const char *>(b->slot_geom.data());
#if RC_BVH_SSE
        if constexpr (std::is_same_v<Real, float>) own = reinterpret_cast<const char *>(b->packs.data());
#endif
        if (b->bvh.leaf_data != own) return false;
    }
    return true;
}

template <typename Real>
std::unique_ptr<Tracer<Real>> Tracer<Real>::replica() const {
    std::unique_ptr<Tracer> r(new Tracer(*this));
    for (auto &b : r->blases_) {
        auto copy = std::make_shared<Blas>(*b);
        point_leaf_data(*copy);
        b = std::move(copy);
    }
    return r;
}

template <typename Real>
uint64_t Tracer<Real>::hash_key(const std::vector<Real> &key, bool spheres) {
    uint64_t h = 0x9E3779B97F4A7C15ull ^ (spheres ? 0xA5A5u : 0x5A5Au) ^ uint64_t(key.size());
    const unsigned char *p = reinterpret_cast<const unsigned char *>(key.data());
    const size_t nb = key.size() * sizeof(Real);
    size_t i = 0;
    for (; i + 8 <= nb; i += 8) {
        uint64_t w;
        std::memcpy(&w, p + i, 8);
        h = (h ^ w) * 0xff51afd7ed558ccdull;
        h ^= h >> 29;
    }
    for (; i < nb; ++i) h = (h ^ p[i]) * 0x100000001b3ull;
    return h;
}

template <typename Real>
void Tracer<Real>::build_two_level(const SceneView &s, const Tracer *prev) {
    std::unordered_multimap<uint64_t, size_t> old;
    if (prev && prev->two_level_)
        for (size_t i = 0; i < prev->blases_.size(); ++i) old.emplace(prev->blases_[i]->hash, i);
    auto add_run = [&](bool spheres, size_t b0, size_t b1) {
        std::vector<Real> key;
        if (!spheres) {
            key.reserve(9 * (b1 - b0));
            for (size_t i = b0; i < b1; ++i)
                for (int c = 0; c < 3; ++c) {
                    const Vec3<Real> p = vertex(i, c);
                    key.push_back(p.x); key.push_back(p.y); key.push_back(p.z);
                }
        } else {
            key.reserve(4 * (b1 - b0));
            for (size_t i = b0; i < b1; ++i) {
                for (int k = 0; k < 3; ++k) key.push_back(sc_[3 * i + k]);
                key.push_back(sr_[i]);
            }
        }
        const uint64_t h = hash_key(key, spheres);
        std::shared_ptr<const Blas> found;
        for (auto [it, e] = old.equal_range(h); it != e && !found; ++it) {
            const auto &cand = prev->blases_[it->second];
            if (cand->spheres == spheres && cand->key.size() == key.size() &&
                std::memcmp(cand->key.data(), key.data(), key.size() * sizeof(Real)) == 0)
                found = cand;
        }
        const size_t base = spheres ? T_ + b0 : b0;
        if (found) {
            ++reused_;
        } else {
            std::vector<BBoxD> boxes;
            std::vector<int32_t> ids;
            std::vector<Real> geom;
            for (size_t i = b0; i < b1; ++i) {
                if (spheres) add_sphere(i, boxes, geom);
                else if (!add_triangle(i, boxes, geom)) continue;
                ids.push_back(int32_t(i - b0));
            }
            const std::vector<uint8_t> bvis(boxes.size(), uint8_t(0xFF));
            auto B = std::make_shared<Blas>();
            build_blas(*B, boxes, bvis, ids, geom, spheres ? 0 : SIZE_MAX);
            B->spheres = spheres;
            B->key = std::move(key);
            B->hash = h;
            found = std::move(B);
            ++built_;
        }
        blases_.push_back(std::move(found));
        blas_base_.push_back(int32_t(base));
        blas_vis_.push_back(vis_[base]);
    };
    for (size_t i = 0; i < s.T;) {
        size_t j = i + 1;
        while (j < s.T && s.tri_object[j] == s.tri_object[i]) ++j;
        add_run(false, i, j);
        i = j;
    }
    for (size_t i = 0; i < s.S;) {
        size_t j = i + 1;
        while (j < s.S && s.sphere_object[j] == s.sphere_object[i]) ++j;
        add_run(true, i, j);
        i = j;
    }
    std::vector<BBoxD> boxes;
    std::vector<uint8_t> bvis;
    for (size_t b = 0; b < blases_.size(); ++b) {
        const Bvh &bv = blases_[b]->bvh;
        if (bv.nodes.empty()) continue;
        BBoxD box;
        for (int k = 0; k < 3; ++k) {
            box.lo[k] = double(bv.nodes[0].box.lo[k]);
            box.hi[k] = double(bv.nodes[0].box.hi[k]);
        }
        boxes.push_back(box);
        bvis.push_back(blas_vis_[b]);
        tlas_ids_.push_back(uint32_t(b));
    }
    tlas_ = build_bvh(boxes, bvis, 1, std::is_same_v<Real, float> && cpu_has_avx2(), kLeafCostScalar);
    tlas_.set_traversal_bytes(0);
}

}  // namespace rc
