// tracer_packet.h - the tracer's coherent-packet queries (frustum.h) and the batch loops that use
// them: intersect_batch / occluded_batch run rays [b, e) in packets of kWidePacket or kPacket
// rays where the packet path applies and ray by ray elsewhere, with identical results either way.
//
// The packet path applies to float32 tracers with 8-wide BVHs (AVX2) and the watertight triangle
// test, one level or two (the top level is traversed by the same frustum test, its leaves hand the
// rays that enter them to each BLAS), for packets whose rays are all valid and coherent
// (make_packet).
// Objects with different visibility flags are handled as in bvh8_traverse<true>: children and
// slots whose flags miss the query mask are skipped. Per ray it runs the
// same leaf tests, the same acceptance rule and the same plane tests as closest_impl / any_impl;
// frustum.h explains why the set of leaves each ray tests can only grow. Included at the end of
// tracer.h (member definitions).
#pragma once

namespace rc {

#if RC_BVH_AVX2
// One triangle at a time against 8 rays per register (watertight8.h: the scalar watertight test
// lane by lane). hit(k, t, id, b0, b1, b2, slot) for every hit; kAny: a ray that hit leaves
// ray_bits. Returns the rays that hit.
template <typename Real>
template <int K, bool kAny, typename Hit>
RC_TARGET_AVX2 uint32_t Tracer<Real>::leaf_packet_avx2(const Blas &B, uint32_t first, unsigned count, uint32_t ray_bits,
                                                       const Packet<K> &P, unsigned vis_mask, Hit &hit) const {
    const auto &sh = P.sh;
    const int kx = P.kx, ky = P.ky, kz = P.kz;
    uint32_t hits = 0;
    // Rays of the leaf spread over several registers but no more than 8 in all: gathered into one
    // register (lane c = ray idx[c]; unused lanes repeat a ray and are masked off), so each
    // triangle is tested once instead of once per register.
    const int n_rays = __builtin_popcount(ray_bits);
    const bool compact = K > 8 && n_rays <= 8 && (ray_bits & 0xFFu) != ray_bits;
    alignas(32) int32_t idx[8];
    Watertight8Ray cray;
    unsigned lanes = 0;
    if (compact) {
        int m = 0;
        for (uint32_t b = ray_bits; b; b &= b - 1) idx[m++] = __builtin_ctz(b);
        lanes = (1u << m) - 1u;
        for (; m < 8; ++m) idx[m] = idx[0];
        const __m256i vi = _mm256_load_si256(reinterpret_cast<const __m256i *>(idx));
        cray = Watertight8Ray{_mm256_i32gather_ps(sh[0], vi, 4), _mm256_i32gather_ps(sh[1], vi, 4),
                              _mm256_i32gather_ps(sh[2], vi, 4), _mm256_i32gather_ps(sh[3], vi, 4),
                              _mm256_i32gather_ps(sh[4], vi, 4), _mm256_i32gather_ps(sh[5], vi, 4),
                              _mm256_i32gather_ps(P.tmin, vi, 4), _mm256_i32gather_ps(P.limit, vi, 4)};
    }
    for (uint32_t s = first; s < first + count && ray_bits; ++s) {
        const TriPack4 &pk = B.packs[s / 4];
        const unsigned l = s % 4;
        const int32_t id = pk.id[l];
        if (id < 0) continue;  // a sphere slot (tested by the caller) or padding
        if (vis_mask && !(B.slot_vis[s] & vis_mask)) continue;
        Watertight8Tri tri;
        for (int c = 0; c < 3; ++c) {
            tri.x[c] = _mm256_set1_ps(pk.v[3 * c + kx][l]);
            tri.y[c] = _mm256_set1_ps(pk.v[3 * c + ky][l]);
            tri.z[c] = _mm256_set1_ps(pk.v[3 * c + kz][l]);
        }
        alignas(32) float tt[8], b0[8], b1[8], b2[8];
        Watertight8Hit h;
        if (compact) {
            unsigned ok = watertight8(tri, cray, lanes, h);
            if (!ok) continue;
            _mm256_store_ps(tt, h.t);
            _mm256_store_ps(b0, h.b0);
            _mm256_store_ps(b1, h.b1);
            _mm256_store_ps(b2, h.b2);
            if constexpr (kAny) lanes &= ~ok;
            for (; ok; ok &= ok - 1) {
                const int c = __builtin_ctz(ok), k = idx[c];
                hits |= 1u << k;
                if constexpr (kAny) ray_bits &= ~(1u << k);
                hit(k, tt[c], id, b0[c], b1[c], b2[c], s);
            }
            // The hits lowered those rays' limits (closest hit): reload them.
            if constexpr (!kAny)
                cray.limit = _mm256_i32gather_ps(P.limit, _mm256_load_si256(reinterpret_cast<const __m256i *>(idx)), 4);
            continue;
        }
        for (int j = 0; j < K; j += 8) {
            unsigned ok = (ray_bits >> j) & 0xFFu;
            if (!ok) continue;
            const Watertight8Ray ray{_mm256_load_ps(sh[0] + j), _mm256_load_ps(sh[1] + j), _mm256_load_ps(sh[2] + j),
                                     _mm256_load_ps(sh[3] + j), _mm256_load_ps(sh[4] + j), _mm256_load_ps(sh[5] + j),
                                     _mm256_load_ps(P.tmin + j), _mm256_load_ps(P.limit + j)};
            ok = watertight8(tri, ray, ok, h);
            if (!ok) continue;
            _mm256_store_ps(tt, h.t);
            _mm256_store_ps(b0, h.b0);
            _mm256_store_ps(b1, h.b1);
            _mm256_store_ps(b2, h.b2);
            hits |= uint32_t(ok) << j;
            if constexpr (kAny) ray_bits &= ~(uint32_t(ok) << j);
            for (; ok; ok &= ok - 1) {
                const int c = __builtin_ctz(ok);
                hit(j + c, tt[c], id, b0[c], b1[c], b2[c], s);
            }
        }
    }
    return hits;
}
#endif

template <typename Real>
bool Tracer<Real>::packets_apply() const {
#if RC_BVH_AVX2
    if constexpr (std::is_same_v<Real, float>) {
        if (opt_.triangle_test != TriangleTest::watertight) return false;
        const Bvh &top = two_level_ ? tlas_ : blases_[0]->bvh;
        return !top.wide8.empty() && !top.nodes.empty();
    }
#endif
    return false;
}

template <typename Real>
float Tracer<Real>::packet_extent() const {
    if (!packets_apply()) return 0.0f;
    const BBoxF &root = (two_level_ ? tlas_ : blases_[0]->bvh).nodes[0].box;
    return std::max({root.hi[0] - root.lo[0], root.hi[1] - root.lo[1], root.hi[2] - root.lo[2]});
}

// Common to both packet queries: the tracer qualifies (packets_apply) and make_packet accepts the
// rays (the origin spread is judged against the scene's root box).
template <typename Real>
template <int K>
bool Tracer<Real>::packet_setup(const Ray<Real> *rays, unsigned mask, Packet<K> &P) const {
#if RC_BVH_AVX2
    if constexpr (std::is_same_v<Real, float>) {
        (void)mask;
        if (!packets_apply()) return false;
        return make_packet(rays, packet_extent(), P);
    }
#endif
    (void)rays; (void)mask; (void)P;
    return false;
}

// Per-ray RayPre / WatertightRay, built only where a leaf needs them: spheres (spheres_in_leaf)
// and rays that do not share the dominant axis (test_pack or the slot loop, ray by ray).
// Shared-axis packets test triangles with leaf_packet_avx2, or ray by ray with test_pack on a
// PackRay built from the packet's sh rows; both read only the packet. The quotients come from
// the packet (make_packet's 1 / d and, shared axes, its shear rows: the same IEEE divisions, so
// the same values as the RayPre and WatertightRay constructors); only rays of a packet without
// shared axes divide again, for their shear. Dividing for every ray of every packet cost the
// Whitted scene (spheres: every packet needs these) 7 % of its render (perf).
template <typename Real>
template <int K>
void Tracer<Real>::per_ray_setup(const Ray<Real> *rays, const Packet<K> &P, RayPre<Real> *pre,
                                 WatertightRay<Real> *wr) const {
    static_assert(std::is_same_v<Real, float>, "packets are float32 only (packet_setup)");
    if (!S_ && P.shared_axes) return;
    for (int k = 0; k < K; ++k) {
        RayPre<float> &r = pre[k];
        r.o = rays[k].o;
        r.d = rays[k].d;
        r.inv_d = {P.inv[0][k], P.inv[1][k], P.inv[2][k]};
        for (int i = 0; i < 3; ++i) r.neg[i] = std::signbit(r.inv_d[i]);
        r.tmin = rays[k].tmin;
        if (P.shared_axes) {
            WatertightRay<float> &w = wr[k];
            w.kx = P.kx;
            w.ky = P.ky;
            w.kz = P.kz;
            w.ox = P.sh[0][k];
            w.oy = P.sh[1][k];
            w.oz = P.sh[2][k];
            w.Sx = P.sh[3][k];
            w.Sy = P.sh[4][k];
            w.Sz = P.sh[5][k];
        } else {
            wr[k] = WatertightRay<float>(rays[k].o, rays[k].d);
        }
    }
}

// The packet (its rays in P.active) through one BLAS; kAny: returns the rays that hit (and
// leave P.active), else the closest hits go to accept(k, t, global id, b0, b1, b2, slot, blas).
// Per leaf: the AVX2 packet test when the rays share their dominant axis and enough of them
// reach the leaf (see `lanes`); otherwise, ray by ray, test_pack (every slot visible) or
// closest_impl's slot loop with the visibility check.
template <typename Real>
template <int K, bool kAny, typename Accept>
uint32_t Tracer<Real>::packet_blas(size_t bi, Packet<K> &P, const RayPre<Real> *pre, const WatertightRay<Real> *wr,
                                   unsigned mask, Accept &accept) const {
#if RC_BVH_AVX2
    if constexpr (std::is_same_v<Real, float>) {
        const Blas &B = *blases_[bi];
        // Every float32 BVH has 8-wide nodes on an AVX2 CPU (build_blas), which packet_setup's
        // check of the top BVH implies; an empty one would hold no primitives.
        if (B.bvh.wide8.empty()) return 0;
        const int32_t base = blas_base_[bi];
        // Objects differ in visibility and the mask excludes some: check per child and per slot.
        const bool check_vis = !(B.bvh.uniform_vis & mask);
        const unsigned vis_mask = check_vis ? mask : 0u;
        const Slots S(B);
        uint32_t hits = 0;
        auto hit_k = [&](int k, float t, int32_t id, float b0, float b1, float b2, uint32_t slot) {
            if constexpr (!kAny) accept(k, t, base + id, b0, b1, b2, slot, uint32_t(bi));
            else (void)t, (void)id, (void)b0, (void)b1, (void)b2, (void)slot, (void)k;
        };
        // AVX2, as its only caller bvh8_traverse_packet, so that test_pack<Edge4Avx> inlines (edge4.h).
        auto leaf = [&](uint32_t first, unsigned count, uint32_t ray_bits) RC_TARGET_AVX2 -> uint32_t {
            uint32_t done = 0;
            // Rays in the lanes (one 8-lane test per triangle) or ray by ray (test_pack: one test
            // per 4 triangles), whichever takes fewer tests: few rays reach each small leaf of a
            // fine mesh (1M triangles: 2.1 rays per leaf of 4 triangles). The arithmetic is
            // test_pack's either way. With visibility checks per slot the lanes are kept (the
            // ray-by-ray slot loop would need RayPre / WatertightRay per ray).
            const unsigned nr = popcount32(ray_bits);
            const bool lanes = P.shared_axes && (check_vis || nr * ((count + 3) / 4) >= count * ((nr + 7) / 8));
            if (lanes) {
                done = leaf_packet_avx2<K, kAny>(B, first, count, ray_bits, P, vis_mask, hit_k);
                if constexpr (kAny) ray_bits &= ~done;
                if (!S_) ray_bits = 0;  // triangles done; no spheres to test ray by ray
            }
            for (; ray_bits; ray_bits &= ray_bits - 1) {
                const int k = __builtin_ctz(ray_bits);
                bool hit = false;
                // The rest of kAny stops at the first hit; closest hit tests everything.
                auto one = [&](float t, int32_t id, float b0, float b1, float b2, uint32_t slot) {
                    hit = true;
                    hit_k(k, t, id, b0, b1, b2, slot);
                    return kAny;
                };
                if (!P.shared_axes && check_vis) {
                    for (size_t s = first; s < size_t(first) + count && !(kAny && hit); ++s) {
                        TriHit<float> h;
                        if ((S.vis[s] & mask) && test_slot<TriangleTest::watertight>(S, s, pre[k], wr[k], P.limit[k], h))
                            one(h.t, S.id[s], h.b0, h.b1, h.b2, uint32_t(s));
                    }
                } else {
                    if (!lanes) {
                        const PackRay pr = P.shared_axes ? PackRay(P, k) : PackRay(wr[k], pre[k].tmin);
                        for (size_t p = first / 4, pe = (size_t(first) + count + 3) / 4; p < pe && !(kAny && hit); ++p)
                            test_pack<Edge4Avx>(B, p, pr, P.limit[k], one);
                    }
                    if (S_ && !(kAny && hit))
                        spheres_in_leaf(B, first, count, pre[k], P.limit[k], mask, [&](float t, int32_t id) {
                            return one(t, id, 0, 0, 0, UINT32_MAX);
                        });
                }
                if (kAny && hit) done |= 1u << k;
            }
            hits |= done;
            return kAny ? done : 0u;
        };
        if (check_vis) bvh8_traverse_packet<K, true>(B.bvh, P, mask, leaf);
        else bvh8_traverse_packet<K, false>(B.bvh, P, mask, leaf);
        return hits;
    }
#endif
    (void)bi; (void)P; (void)pre; (void)wr; (void)mask; (void)accept;
    return 0;
}

// The packet through every BLAS it may reach: the single BLAS, or (two-level) a frustum traversal
// of the top-level BVH whose leaves run packet_blas for their visible BLASes with the rays that
// enter the leaf box. kAny: returns the rays that hit.
template <typename Real>
template <int K, bool kAny, typename Accept>
uint32_t Tracer<Real>::packet_scene(Packet<K> &P, const RayPre<Real> *pre, const WatertightRay<Real> *wr, unsigned mask,
                                    Accept &accept) const {
#if RC_BVH_AVX2
    if constexpr (std::is_same_v<Real, float>) {
        if (!two_level_) return packet_blas<K, kAny>(0, P, pre, wr, mask, accept);
        uint32_t hits = 0;
        auto leaf = [&](uint32_t first, unsigned count, uint32_t ray_bits) -> uint32_t {
            uint32_t done = 0;
            for (uint32_t s = first; s < first + count && ray_bits; ++s) {
                const uint32_t bi = tlas_ids_[tlas_.order[s]];
                if (!(blas_vis_[bi] & mask)) continue;
                const uint32_t saved = P.active;
                P.active = ray_bits;
                const uint32_t h = packet_blas<K, kAny>(bi, P, pre, wr, mask, accept);
                P.active = saved;
                if constexpr (kAny) {
                    done |= h;
                    ray_bits &= ~h;
                }
            }
            hits |= done;
            return done;
        };
        if (tlas_.uniform_vis & mask) bvh8_traverse_packet<K, false>(tlas_, P, mask, leaf);
        else bvh8_traverse_packet<K, true>(tlas_, P, mask, leaf);
        return hits;
    }
#endif
    (void)P; (void)pre; (void)wr; (void)mask; (void)accept;
    return 0;
}

template <typename Real>
template <int K>
bool Tracer<Real>::intersect_packet(const Ray<Real> *rays, unsigned mask, HitRecord<Real> *out) const {
#if RC_BVH_AVX2
    if constexpr (std::is_same_v<Real, float>) {
        Packet<K> P;
        if (!packet_setup(rays, mask, P)) return false;
        RayPre<float> pre[K];
        WatertightRay<float> wr[K];
        per_ray_setup(rays, P, pre, wr);
        HitRecord<float> best[K];
        auto accept = [&](int k, float t, int32_t id, float b0, float b1, float b2, uint32_t slot, uint32_t bi) {
            HitRecord<float> &h = best[k];
            if (t < h.t || (t == h.t && id < h.prim)) {
                h.t = t; h.prim = id; h.b0 = b0; h.b1 = b1; h.b2 = b2; h.slot = slot; h.blas = bi;
                P.limit[k] = next_float_up(t);
            }
        };
        packet_scene<K, false>(P, pre, wr, mask, accept);
        for (int k = 0; k < K; ++k) {
            auto acc = [&](float t, int32_t id, float b0, float b1, float b2) { accept(k, t, id, b0, b1, b2, UINT32_MAX, 0); };
            planes_closest(rays[k], mask, P.limit[k], acc);
            out[k] = best[k];
        }
        return true;
    }
#endif
    (void)rays; (void)mask; (void)out;
    return false;
}

template <typename Real>
template <int K>
bool Tracer<Real>::occluded_packet(const Ray<Real> *rays, unsigned mask, bool *out) const {
#if RC_BVH_AVX2
    if constexpr (std::is_same_v<Real, float>) {
        Packet<K> P;
        if (!packet_setup(rays, mask, P)) return false;
        // Planes first, as any_impl does; rays they occlude leave the packet.
        for (int k = 0; k < K; ++k) {
            out[k] = planes_occlude(rays[k], mask);
            if (out[k]) P.active &= ~(1u << k);
        }
        if (!P.active) return true;
        RayPre<float> pre[K];
        WatertightRay<float> wr[K];
        per_ray_setup(rays, P, pre, wr);
        int none = 0;
        for (uint32_t h = packet_scene<K, true>(P, pre, wr, mask, none); h; h &= h - 1) out[__builtin_ctz(h)] = true;
        return true;
    }
#endif
    (void)rays; (void)mask; (void)out;
    return false;
}

// rays[k] = ray_at(i + k) for k < n, one ray at a time. The empty asm statement on k keeps GCC from
// vectorising the loop: GCC 12 -O3 turned the copy of 32 rays out of (N,3) arrays into a network of
// shuffles and 8-byte stores, two rays per iteration and about 30 instructions per ray (perf
// annotate, 5 % of the samples of an incoherent batch and 15 % of one whose rays miss the mesh's
// root box). Measured at 1k / 10k triangles (docs/benchmarks.md, stop 21), in-process and
// cross-process A/B: root-box misses +8 to 9 % and +7 to 11 %, incoherent +2 to 6 % and +2 to 4 %,
// reflection +4 to 7 % and +4 to 6 %.
template <typename Real, typename RayAt>
RC_ALWAYS_INLINE void copy_rays(Ray<Real> *rays, RayAt &ray_at, size_t i, size_t n) {
    for (size_t k = 0; k < n; ++k) {
        rays[k] = ray_at(i + k);
#if defined(__GNUC__)
        asm("" : "+r"(k));
#endif
    }
}

// What a batch loop counts besides the rays it traced in packets (statistics: the answers do not
// depend on them).
struct BatchStats {
    size_t wide = 0;         // rays traced in kWidePacket packets
    size_t root_misses = 0;  // rays answered as misses without a traversal (Tracer::root_misses)
};

// The schedule both batch loops below share: rays [b, e) are loaded kWidePacket at a time
// (ray_at(i) -> Ray<Real>) and tried as one wide packet, then each kPacket half as its own
// packet, then ray by ray; whole kPacket groups after the last wide one start at the halves; the
// rest, and every ray without `packets`, go ray by ray. Rays that go ray by ray in a group of
// kPacket or more are first tested 8 at a time against the root box where root_cull
// (Tracer::root_misses, root_cull.h): those that miss it are answered as misses. Measured at
// 1k / 10k / 100k / 1M triangles, 1 thread, in-process A/B, one to three runs (docs/benchmarks.md,
// stop 22): incoherent rays (52 % of them miss the root box) +10 to 14 / +7 to 9 / +5 to 9 / +5 %,
// a batch whose rays all miss it 3.4 to 3.7x; primary, shadow and reflection batches (in packets,
// none culled) within the noise (-3 to +5 %).
// In the callbacks, rays[j] is the ray of batch index i: packet(std::integral_constant<int, K>,
// rays, j, i) traces rays [j, j + K) as one packet, or returns false having written nothing
// where the packet path does not take them; single(rays, j, i) traces ray j alone; miss(rays, j,
// i) answers ray j as a miss; group(rays, i, n) runs after each loaded group of n rays (batch
// indices i ..). Returns the rays traced in packets and adds to *stats where given.
template <typename Real, typename RayAt, typename Packet, typename Single, typename Miss, typename Group>
size_t packet_schedule(const Tracer<Real> &tr, size_t b, size_t e, bool packets, bool root_cull, RayAt &&ray_at,
                       Packet &&packet, Single &&single, Miss &&miss, Group &&group, BatchStats *stats) {
    constexpr size_t W = size_t(kWidePacket), K = size_t(kPacket);
    static_assert(K % 8 == 0 && W <= 32, "root_misses takes groups of 8 rays, at most 32");
    Ray<Real> rays[W];
    size_t i = b, in_packets = 0, wide = 0, culled_rays = 0;
    // Rays [h, h + n) of the group one by one, those that miss the root box answered as misses.
    auto singles = [&](size_t h, size_t n) {
        const uint32_t culled = root_cull ? tr.root_misses(rays + h, n) : 0;
        culled_rays += popcount32(culled);
        for (size_t k = h; k < h + n; ++k) {
            if (culled >> (k - h) & 1u) miss(rays, k, i + k);
            else single(rays, k, i + k);
        }
    };
    auto halves = [&](size_t n) {
        for (size_t h = 0; h < n; h += K) {
            if (packet(std::integral_constant<int, kPacket>(), rays, h, i + h)) in_packets += K;
            else singles(h, K);
        }
    };
    for (; i + W <= e; i += W) {
        copy_rays(rays, ray_at, i, W);
        if (!packets) singles(0, W);
        else if (packet(std::integral_constant<int, kWidePacket>(), rays, 0, i)) wide += W;
        else halves(W);
        group(rays, i, W);
    }
    for (; i + K <= e; i += K) {
        copy_rays(rays, ray_at, i, K);
        if (packets) halves(K);
        else singles(0, K);
        group(rays, i, K);
    }
    for (; i < e; ++i) {
        rays[0] = ray_at(i);
        single(rays, 0, i);
        group(rays, i, 1);
    }
    if (stats) {
        stats->wide += wide;
        stats->root_misses += culled_rays;
    }
    return in_packets + wide;
}

// Closest hits of rays [b, e): ray_at(i) -> Ray<Real>; f(i, ray, rec) for every ray, in index
// order, traced by packet_schedule. Returns the rays traced in packets and adds to *stats where
// given; root_cull: packet_schedule's root-box test (results are the same without it).
template <typename Real, typename RayAt, typename F>
size_t intersect_batch(const Tracer<Real> &tr, size_t b, size_t e, unsigned mask, bool packets, RayAt &&ray_at, F &&f,
                       BatchStats *stats = nullptr, bool root_cull = true) {
    HitRecord<Real> recs[kWidePacket];
    return packet_schedule<Real>(
        tr, b, e, packets, root_cull, ray_at,
        [&](auto kc, const Ray<Real> *rays, size_t j, size_t) {
            return tr.template intersect_packet<decltype(kc)::value>(rays + j, mask, recs + j);
        },
        [&](const Ray<Real> *rays, size_t j, size_t) { recs[j] = tr.intersect(rays[j], mask); },
        [&](const Ray<Real> *, size_t j, size_t) { recs[j] = HitRecord<Real>(); },
        [&](const Ray<Real> *rays, size_t i, size_t n) {
            for (size_t k = 0; k < n; ++k) f(i + k, rays[k], recs[k]);
        },
        stats);
}

// Occlusion of rays [b, e) into out[i], traced by packet_schedule; returns the rays traced in
// packets and adds to *stats where given (root_cull as in intersect_batch).
template <typename Real, typename RayAt>
size_t occluded_batch(const Tracer<Real> &tr, size_t b, size_t e, unsigned mask, bool packets, RayAt &&ray_at, bool *out,
                      BatchStats *stats = nullptr, bool root_cull = true) {
    return packet_schedule<Real>(
        tr, b, e, packets, root_cull, ray_at,
        [&](auto kc, const Ray<Real> *rays, size_t j, size_t i) {
            return tr.template occluded_packet<decltype(kc)::value>(rays + j, mask, out + i);
        },
        [&](const Ray<Real> *rays, size_t j, size_t i) { out[i] = tr.occluded(rays[j], mask); },
        [&](const Ray<Real> *, size_t, size_t i) { out[i] = false; },
        [](const Ray<Real> *, size_t, size_t) {}, stats);
}

}  // namespace rc
