// bindings.cpp - the Python module raycast_core._core: array conversion and validation only.
//
// Every array the module receives is checked (dtype, shape, C-contiguity, finite values where the
// geometry needs them, index ranges: bindings_arrays.h, the scene dict bindings_scene.h); a
// failure raises ValueError naming the array and the problem. No math lives here: tracing is
// tracer.h, shading shade.h, threading threads.h (the ray queries' loop bindings_batch.h, their
// order ray_order.h), samples sampler.h, camera rays camera_rays.h, reconstruction film.h, one
// render tile tile.h.
//
// Classes Tracer32 / Tracer64 (precision float32 / float64):
//   TracerXX(arrays: dict[str, ndarray], triangle_test: int, sphere_test: int, offset: int,
//            fixed_epsilon: float, threads: int, two_level: bool = False, reuse: TracerXX | None = None)
//     two_level: per-object bottom-level BVHs + a top-level BVH (tracer.h); reuse (implies
//     two_level): share the BLASes of that tracer whose geometry is bit-identical
//   .intersect(o, d, tmin, tmax, mask) -> (t, prim_id, object_id, material, bary, position,
//                                          position_error, geom_normal, shading_normal)
//   .intersect_ids(o, d, tmin, tmax, mask) -> (t, prim_id): the same closest hit as intersect
//                                          (bit-identical t and prim_id), without the surface
//                                          record (for shadow-type queries and benchmarks)
//   .occluded(o, d, tmin, tmax, mask) -> (N,) bool
//   .packets (bool, read/write, default True): coherent packets in the three queries above and
//                                          in shade / render_tile (camera rays; the shadow,
//                                          reflection and refraction rays of camera hits;
//                                          area-light shadow rays; tracer_packet.h, shade.h;
//                                          results identical either way);
//   .last_packet_rays (int): rays the last of those calls traced in packets (camera + shadow +
//                                          the camera hits' reflection / refraction rays)
//   .last_wide_packet_rays (int): of the rays the last intersect / intersect_ids / occluded call
//                                          traced in packets, those in 32-ray packets
//   .reorder (bool, read/write, default True): with packets, the three queries trace windows of
//                                          rays given in image rows 4 rows at a time
//                                          (ray_order.h; results identical either way);
//                                          .last_reordered_rays (int): rays the last one reordered
//   .root_cull (bool, read/write, default True): the three queries answer rays that miss the
//                                          root box as misses without tracing them (root_cull.h;
//                                          results identical either way; shade and render_tile
//                                          always do);
//                                          .last_root_miss_rays (int): how many the last one did
//   .replicas (bool, read/write, default True): multi-threaded calls give each worker beyond the
//                                          first a copy of a tracer whose traversal data
//                                          fits the L2 cache (replicas.h; results identical);
//                                          .replica_count (int): copies made so far
//   .shade(o, d, tmin, tmax, shadows, shadow_lights, reflection, refraction, max_depth)
//        -> (radiance, hit, t, position, normal, object_id, material, counts dict)
//   .render_tile(camera, x0, y0, x1, y1, samples, seed, filter_kind, filter_width, transparent,
//                shadows, shadow_lights, reflection, refraction, max_depth)
//        -> (rgba (h,w,4) f32, hit (P,), position (P,3) f64, normal (P,3) f32, object_id (P,),
//            material (P,), depth (P,) f64, counts dict, (seconds rays, trace, splat)); P = h*w
//            pixels of the tile
//   .render_tile_into(the same arguments, combined, depth, normal, object_index, object_id,
//                     material_index, pass_index, background_depth) -> (counts dict, seconds):
//            the same tile written into the frame's passes (frame_passes.h)
// Ray arrays must be in the tracer precision (the Python wrapper converts).
// thread_pool_helpers() -> int: helper threads started by the pool (threads.h).
// ray_order_permutation(...): the order ray_order.h gives one window (bindings_batch.h; tests).
// Functions (bindings_film.h): pixel_samples(x0, y0, x1, y1, samples, seed) -> (px, py, rows, cols);
//   camera_rays(camera, px, py) -> (origins, directions, tmin, tmax) float64;
//   splat(px, py, values, x0, y0, x1, y1, width, height, samples, filter_kind, filter_width) -> (h,w,4) f32.
// `camera` is the dict backend_cpp.camera_frame builds (check_camera in bindings_arrays.h).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <memory>
#include <string>

#include "camera_shading.h"
#include "ray_order.h"
#include "replicas.h"
#include "shade.h"
#include "threads.h"
#include "tile.h"

namespace nb = nanobind;
using namespace rc;

#include "bindings_gil.h"
#include "bindings_arrays.h"
#include "bindings_batch.h"
#include "bindings_scene.h"
#include "bindings_film.h"
#include "bindings_tile.h"

namespace {

template <typename Real>
class PyTracer {
public:
    PyTracer(const nb::dict &a, int triangle_test, int sphere_test, int offset, double fixed_epsilon, int threads,
             bool two_level, const PyTracer *reuse) {
        if (triangle_test < 0 || triangle_test > 1) fail("triangle_test must be 0 (watertight) or 1 (moller_trumbore)");
        if (sphere_test < 0 || sphere_test > 2) fail("sphere_test must be 0 (robust), 1 (algebraic) or 2 (geometric)");
        if (offset < 0 || offset > 3) fail("offset must be 0 (error_bounds), 1 (ulp), 2 (fixed) or 3 (mitsuba)");
        if (!(fixed_epsilon >= 0) || !std::isfinite(fixed_epsilon)) fail("fixed_epsilon must be finite and >= 0");
        if (threads < 0) fail("threads must be >= 0");
        TracerOptions opt;
        opt.triangle_test = TriangleTest(triangle_test);
        opt.sphere_test = SphereTest(sphere_test);
        opt.offset = OffsetStrategy(offset);
        opt.fixed_epsilon = fixed_epsilon;
        opt.threads = threads;

        SceneView s;
        ShadeView v;
        check_scene<Real>(a, s, v);
        objects_ = s.O;

        {
            ReleaseGil release;  // the BVH build is pure C++
            tracer_ = std::make_unique<Tracer<Real>>(s, opt, two_level || reuse, reuse ? reuse->tracer_.get() : nullptr);
            shader_ = std::make_unique<Shader<Real>>(*tracer_, v);
        }
        threads_ = threads;
    }

    nb::tuple intersect(const AnyArray &o, const AnyArray &d, const AnyArray &tmin, const AnyArray &tmax, int mask) {
        const RayArrays<Real> r = check_rays<Real>(o, d, tmin, tmax);
        const unsigned m = check_mask(mask);
        const size_t n = r.n;
        const Real inf = std::numeric_limits<Real>::infinity();
        auto t = alloc<Real>(n, inf);
        auto bary = alloc<Real>(2 * n, 0);
        auto pos = alloc<Real>(3 * n, 0);
        auto perr = alloc<Real>(3 * n, 0);
        auto ng = alloc<Real>(3 * n, 0);
        auto ns = alloc<Real>(3 * n, 0);
        auto prim = alloc<int32_t>(n, -1);
        auto obj = alloc<int32_t>(n, -1);
        auto mat = alloc<int32_t>(n, -1);
        const Switches sw = switches();
        run_windows(sw, r, [&](const Tracer<Real> &tr, size_t count, auto idx, auto at, BatchStats &bs) {
            return intersect_batch(tr, 0, count, m, sw.packets, at,
                                   [&](size_t j, const Ray<Real> &ray, const HitRecord<Real> &rec) {
                    if (rec.prim < 0) return;
                    const size_t i = idx(j);
                    const SurfaceHit<Real> h = tr.surface(ray, rec);
                    if (!h.finite()) return;                // overflowed record: a miss
                    t[i] = rec.t;
                    prim[i] = rec.prim;
                    obj[i] = h.object;
                    mat[i] = h.material;
                    bary[2 * i] = rec.b1;
                    bary[2 * i + 1] = rec.b2;
                    for (int k = 0; k < 3; ++k) {
                        pos[3 * i + k] = h.p[k];
                        perr[3 * i + k] = h.p_err[k];
                        ng[3 * i + k] = h.ng[k];
                        ns[3 * i + k] = h.ns[k];
                    }
                }, &bs, sw.root_cull);
        });
        return nb::make_tuple(to_numpy(t, {n}), to_numpy(prim, {n}), to_numpy(obj, {n}), to_numpy(mat, {n}),
                              to_numpy(bary, {n, 2}), to_numpy(pos, {n, 3}), to_numpy(perr, {n, 3}),
                              to_numpy(ng, {n, 3}), to_numpy(ns, {n, 3}));
    }

    nb::tuple intersect_ids(const AnyArray &o, const AnyArray &d, const AnyArray &tmin, const AnyArray &tmax, int mask) {
        const RayArrays<Real> r = check_rays<Real>(o, d, tmin, tmax);
        const unsigned m = check_mask(mask);
        const size_t n = r.n;
        auto t = alloc<Real>(n, std::numeric_limits<Real>::infinity());
        auto prim = alloc<int32_t>(n, -1);
        const Switches sw = switches();
        run_windows(sw, r, [&](const Tracer<Real> &tr, size_t count, auto idx, auto at, BatchStats &bs) {
            return intersect_batch(tr, 0, count, m, sw.packets, at,
                                   [&](size_t j, const Ray<Real> &, const HitRecord<Real> &rec) {
                const size_t i = idx(j);
                t[i] = rec.t;  // +inf on a miss
                prim[i] = rec.prim;
            }, &bs, sw.root_cull);
        });
        return nb::make_tuple(to_numpy(t, {n}), to_numpy(prim, {n}));
    }

    nb::ndarray<nb::numpy, bool> occluded(const AnyArray &o, const AnyArray &d, const AnyArray &tmin,
                                          const AnyArray &tmax, int mask) {
        const RayArrays<Real> r = check_rays<Real>(o, d, tmin, tmax);
        const unsigned m = check_mask(mask);
        auto out = alloc<bool>(r.n, false);
        const Switches sw = switches();
        run_windows(sw, r, [&](const Tracer<Real> &tr, size_t count, auto idx, auto at, BatchStats &bs) {
            bool hit[kOrderWindow];  // count <= kOrderWindow (order_chunk)
            const size_t np = occluded_batch(tr, 0, count, m, sw.packets, at, hit, &bs, sw.root_cull);
            for (size_t j = 0; j < count; ++j) out[idx(j)] = hit[j];
            return np;
        });
        return to_numpy(out, {r.n});
    }

    nb::tuple shade(const AnyArray &o, const AnyArray &d, const AnyArray &tmin, const AnyArray &tmax, bool shadows,
                    const AnyArray &shadow_lights, bool reflection, bool refraction, int max_depth) {
        const RayArrays<Real> r = check_rays<Real>(o, d, tmin, tmax);
        const Switches sw = switches();
        const EffectPlanC plan = check_plan(shadows, shadow_lights, reflection, refraction, max_depth, sw.packets);
        const size_t n = r.n;
        auto rad = alloc<float>(3 * n, 0.f);
        auto nrm = alloc<float>(3 * n, 0.f);
        auto hit = alloc<bool>(n, false);
        auto t = alloc<double>(n, std::numeric_limits<double>::infinity());
        auto pos = alloc<double>(3 * n, 0.0);
        auto obj = alloc<int32_t>(n, -1);
        auto mat = alloc<int32_t>(n, -1);
        std::vector<RayCounts> counts(size_t(parallel_workers(n, sw.threads)));
        std::vector<size_t> np(counts.size(), 0);
        const WorkerViews<Real> v = views(sw.threads);
        {
            ReleaseGil release;
            parallel_for(n, sw.threads, [&](size_t b, size_t e, int w) {
                // Camera rays in packets where they apply (the same hits as ray by ray).
                np[size_t(w)] += shade_camera_rays(v.tracer(w), v.shader(w), b, e, sw.packets, plan, counts[size_t(w)],
                                                   [&](size_t i) { return ray_at(r, i); },
                                                   [&](size_t i, const Vec3<Real> &L, const FirstHit<Real> &fh) {
                    for (int k = 0; k < 3; ++k) rad[3 * i + k] = float(L[k]);
                    if (!fh.hit) return;
                    hit[i] = true;
                    t[i] = double(fh.t);
                    obj[i] = fh.object;
                    mat[i] = fh.material;
                    for (int k = 0; k < 3; ++k) {
                        pos[3 * i + k] = double(fh.p[k]);
                        nrm[3 * i + k] = float(fh.nsf[k]);
                    }
                });
            });
        }
        RayCounts total;
        for (const RayCounts &c : counts) total += c;
        last_packet_rays_ = sum(np) + total.shadow_in_packets + total.secondary_in_packets;
        return nb::make_tuple(to_numpy(rad, {n, 3}), to_numpy(hit, {n}), to_numpy(t, {n}), to_numpy(pos, {n, 3}),
                              to_numpy(nrm, {n, 3}), to_numpy(obj, {n}), to_numpy(mat, {n}), counts_dict(total));
    }

    // One tile of the renderer (tile.h): samples, camera rays, shading and reconstruction in C++.
    nb::tuple render_tile(const nb::dict &camera, int64_t x0, int64_t y0, int64_t x1, int64_t y1, int samples,
                          uint64_t seed, int filter_kind, double filter_width, bool transparent, bool shadows,
                          const AnyArray &shadow_lights, bool reflection, bool refraction, int max_depth) {
        const CameraFrame cam = check_camera(camera);
        TileJob job = check_tile_job(cam, x0, y0, x1, y1, samples, seed, filter_kind, filter_width, transparent);
        const Switches sw = switches();
        job.plan = check_plan(shadows, shadow_lights, reflection, refraction, max_depth, sw.packets);
        const size_t P = job.tile.pixels();
        TileBuffers b(P);
        const WorkerViews<Real> v = views(sw.threads);
        {
            ReleaseGil release;
            rc::render_tile(v, cam, job, sw.threads, sw.packets, b.out);
        }
        last_packet_rays_ = b.out.packet_rays;
        const size_t h = size_t(job.tile.height()), w = size_t(job.tile.width());
        return nb::make_tuple(to_numpy(b.rgba, {h, w, 4}), to_numpy(b.hit, {P}), to_numpy(b.pos, {P, 3}),
                              to_numpy(b.normal, {P, 3}), to_numpy(b.object, {P}), to_numpy(b.material, {P}),
                              to_numpy(b.depth, {P}), counts_dict(b.out.counts), seconds_tuple(b.out));
    }

    // render_tile written straight into the frame's passes (frame_passes.h); -> (counts, seconds).
    nb::tuple render_tile_into(const nb::dict &camera, int64_t x0, int64_t y0, int64_t x1, int64_t y1, int samples,
                               uint64_t seed, int filter_kind, double filter_width, bool transparent, bool shadows,
                               const AnyArray &shadow_lights, bool reflection, bool refraction, int max_depth,
                               const OutArray &combined, const OutArray &depth, const OutArray &normal,
                               const OutArray &object_index, const OutArray &object_id, const OutArray &material,
                               const AnyArray &pass_index, double background_depth) {
        const CameraFrame cam = check_camera(camera);
        TileJob job = check_tile_job(cam, x0, y0, x1, y1, samples, seed, filter_kind, filter_width, transparent);
        const Switches sw = switches();
        job.plan = check_plan(shadows, shadow_lights, reflection, refraction, max_depth, sw.packets);
        const FramePasses f = check_frame_passes(job.width, job.height, combined, depth, normal, object_index,
                                                 object_id, material, pass_index, objects_);
        TileBuffers b(job.tile.pixels());
        const WorkerViews<Real> v = views(sw.threads);
        {
            ReleaseGil release;
            rc::render_tile(v, cam, job, sw.threads, sw.packets, b.out);
            write_tile_passes(job.tile, b.out, f, float(background_depth));
        }
        last_packet_rays_ = b.out.packet_rays;
        return nb::make_tuple(counts_dict(b.out.counts), seconds_tuple(b.out));
    }

    // Single-level: the BVH's figures. Two-level: nodes, leaves, primitives summed over the
    // BLASes, max_leaf_size over them, depth = top-level depth + deepest BLAS; plus blas_count,
    // tlas_nodes and the reuse counters blas_built / blas_reused (both levels report them).
    nb::dict bvh_info() const {
        const Tracer<Real> &t = *tracer_;
        size_t nodes = 0, leaves = 0, max_leaf = 0, prims = 0, prefetching = 0;
        int depth = 0;
        for (size_t i = 0; i < t.num_blas(); ++i) {
            const Bvh &b = t.blas(i);
            prefetching += b.prefetch;
            for (const BvhNode &n : b.nodes)
                if (n.count) { ++leaves; max_leaf = std::max<size_t>(max_leaf, n.count); }
            nodes += b.nodes.size();
            prims += b.order.size();
            depth = std::max(depth, b.depth);
        }
        nb::dict d;
        d["nodes"] = nodes;
        d["leaves"] = leaves;
        d["depth"] = t.two_level() ? depth + t.tlas().depth : depth;
        d["max_leaf_size"] = max_leaf;
        d["primitives"] = prims;
        d["node_bytes"] = sizeof(BvhNode);
        // Width of the traversed nodes: 8 (float32 on AVX2 CPUs: the packet path can apply) or 4.
        d["node_width"] = t.two_level() ? (t.tlas().wide8.empty() ? 4 : 8) : (t.bvh().wide8.empty() ? 4 : 8);
        d["two_level"] = t.two_level();
        d["blas_count"] = t.num_blas();
        d["tlas_nodes"] = t.tlas().nodes.size();
        d["blas_built"] = t.blas_built();
        d["blas_reused"] = t.blas_reused();
        // What the single-ray traversals read (wide nodes and leaf data, summed over the BLASes)
        // and how many BLASes prefetch it (Bvh::set_traversal_bytes: more than the L2 cache).
        d["traversal_bytes"] = t.traversal_bytes();
        d["prefetch_blas"] = prefetching;
        d["l2_bytes"] = l2_cache_bytes();  // the threshold set_traversal_bytes compares against
        d["memory_bytes"] = t.memory_bytes();  // every array of the tracer: what a replica copies
        return d;
    }

    int threads() const { return threads_; }
    void set_threads(int t) {
        if (t < 0) fail("threads must be >= 0");
        threads_ = t;
    }

    bool packets() const { return packets_; }
    void set_packets(bool p) { packets_ = p; }
    bool reorder() const { return reorder_; }
    void set_reorder(bool p) { reorder_ = p; }
    bool root_cull() const { return root_cull_; }
    void set_root_cull(bool p) { root_cull_ = p; }
    size_t last_root_miss_rays() const { return last_root_miss_rays_; }
    bool replicas() const { return replicas_on_; }
    void set_replicas(bool p) { replicas_on_ = p; }
    size_t replica_count() { return replicas_.copies(); }
    // Tests: per copy (shares BLAS memory with the original or an earlier copy, leaf_data its
    // own, shader bound to it), and the original's leaf_data check.
    nb::tuple replica_check() {
        nb::list copies;
        for (const auto &c : replicas_.check(*tracer_)) copies.append(nb::make_tuple(c.shares_memory, c.leaf_data_own, c.shader_bound));
        return nb::make_tuple(copies, tracer_->leaf_data_is_own());
    }
    size_t last_packet_rays() const { return last_packet_rays_; }
    size_t last_reordered_rays() const { return last_reordered_rays_; }
    size_t last_wide_packet_rays() const { return last_wide_packet_rays_; }

private:
    // The switches a call runs with, read once under the GIL at its start: another Python thread
    // may set them while the call runs with the GIL released, and its workers must agree (the
    // views are sized by its thread count).
    struct Switches {
        int threads;
        bool packets, reorder, root_cull;
    };
    Switches switches() const { return {threads_, packets_, reorder_, root_cull_}; }
    // The tracer and shader of each worker a call on `threads` threads may use (replicas.h);
    // called with the GIL held, before it is released; its workers are numbered below
    // resolve_threads(threads).
    WorkerViews<Real> views(int threads) {
        return replicas_.views(*tracer_, *shader_, resolve_threads(threads), replicas_on_);
    }
    template <typename Batch>
    void run_windows(const Switches &sw, const RayArrays<Real> &r, Batch &&batch) {
        size_t stats[4];
        ::run_windows(views(sw.threads), r, sw.threads, sw.packets, sw.reorder, batch, stats);
        last_packet_rays_ = stats[0];
        last_reordered_rays_ = stats[1];
        last_wide_packet_rays_ = stats[2];
        last_root_miss_rays_ = stats[3];
    }
    // packets: the call's switch (Switches), read with the others.
    EffectPlanC check_plan(bool shadows, const AnyArray &shadow_lights, bool reflection, bool refraction,
                           int max_depth, bool packets) const {
        const size_t L = shader_->num_lights();
        const bool *sl = check_array<bool>(shadow_lights, "shadow_lights", {int64_t(L)});
        if (max_depth < 0 || max_depth > 64) fail("max_depth must be in [0, 64], got " + std::to_string(max_depth));
        EffectPlanC plan;
        plan.shadows = shadows;
        plan.shadow_lights.assign(sl, sl + L);
        plan.reflection = reflection;
        plan.refraction = refraction;
        plan.max_depth = max_depth;
        plan.packets = packets;
        return plan;
    }
    static nb::tuple seconds_tuple(const TileOutput &o) { return nb::make_tuple(o.seconds[0], o.seconds[1], o.seconds[2]); }
    static nb::dict counts_dict(const RayCounts &c) {
        nb::dict cd;
        cd["camera"] = c.camera;
        cd["shadow"] = c.shadow;
        cd["reflection"] = c.reflection;
        cd["refraction"] = c.refraction;
        return cd;
    }
    static size_t sum(const std::vector<size_t> &v) {
        size_t s = 0;
        for (size_t x : v) s += x;
        return s;
    }
    std::unique_ptr<Tracer<Real>> tracer_;
    std::unique_ptr<Shader<Real>> shader_;
    Replicas<Real> replicas_;      // per-worker copies of a small tracer (replicas.h)
    bool replicas_on_ = true;
    int threads_ = 0;
    size_t objects_ = 0;           // objects of the scene (render_tile_into's pass_index has one each)
    bool packets_ = true;          // coherent packets in intersect / intersect_ids / occluded / shade
    bool reorder_ = true;          // windows of those three queries in coherent order (ray_order.h)
    size_t last_packet_rays_ = 0;  // rays the last of those calls traced in packets
    size_t last_wide_packet_rays_ = 0;  // of them, in kWidePacket packets (the three queries only)
    size_t last_reordered_rays_ = 0;  // rays the last of those three queries traced reordered
    bool root_cull_ = true;           // those three queries test rays against the root box first
    size_t last_root_miss_rays_ = 0;  // rays the last of them answered as root-box misses
};

template <typename Real>
nb::ndarray<nb::numpy, Real> py_offset(const AnyArray &p, const AnyArray &p_err, const AnyArray &n, const AnyArray &w,
                                       int strategy, double fixed_eps) {
    const Real *pp = check_array<Real>(p, "p", {-1, 3});
    const size_t N = p.shape(0);
    const Real *pe = check_array<Real>(p_err, "p_err", {int64_t(N), 3});
    const Real *pn = check_array<Real>(n, "n", {int64_t(N), 3});
    const Real *pw = check_array<Real>(w, "w", {int64_t(N), 3});
    if (strategy < 0 || strategy > 3) fail("strategy must be 0 (error_bounds), 1 (ulp), 2 (fixed) or 3 (mitsuba)");
    auto out = alloc<Real>(3 * N, 0);
    for (size_t i = 0; i < N; ++i) {
        const Vec3<Real> o = offset_ray_origin(load3<Real>(pp + 3 * i), load3<Real>(pe + 3 * i), load3<Real>(pn + 3 * i),
                                               load3<Real>(pw + 3 * i), OffsetStrategy(strategy), Real(fixed_eps));
        out[3 * i] = o.x; out[3 * i + 1] = o.y; out[3 * i + 2] = o.z;
    }
    return to_numpy(out, {N, 3});
}

template <typename Real>
void bind_tracer(nb::module_ &m, const char *name) {
    nb::class_<PyTracer<Real>>(m, name)
        .def(nb::init<const nb::dict &, int, int, int, double, int, bool, const PyTracer<Real> *>(), nb::arg("arrays"),
             nb::arg("triangle_test"), nb::arg("sphere_test"), nb::arg("offset"), nb::arg("fixed_epsilon"),
             nb::arg("threads"), nb::arg("two_level") = false, nb::arg("reuse").none() = nb::none())
        .def("intersect", &PyTracer<Real>::intersect, nb::arg("origins"), nb::arg("directions"), nb::arg("tmin"),
             nb::arg("tmax"), nb::arg("mask"))
        .def("intersect_ids", &PyTracer<Real>::intersect_ids, nb::arg("origins"), nb::arg("directions"), nb::arg("tmin"),
             nb::arg("tmax"), nb::arg("mask"))
        .def("occluded", &PyTracer<Real>::occluded, nb::arg("origins"), nb::arg("directions"), nb::arg("tmin"),
             nb::arg("tmax"), nb::arg("mask"))
        .def("shade", &PyTracer<Real>::shade, nb::arg("origins"), nb::arg("directions"), nb::arg("tmin"),
             nb::arg("tmax"), nb::arg("shadows"), nb::arg("shadow_lights"), nb::arg("reflection"),
             nb::arg("refraction"), nb::arg("max_depth"))
        .def("render_tile", &PyTracer<Real>::render_tile, nb::arg("camera"), nb::arg("x0"), nb::arg("y0"),
             nb::arg("x1"), nb::arg("y1"), nb::arg("samples"), nb::arg("seed"), nb::arg("filter_kind"),
             nb::arg("filter_width"), nb::arg("transparent"), nb::arg("shadows"), nb::arg("shadow_lights"),
             nb::arg("reflection"), nb::arg("refraction"), nb::arg("max_depth"))
        .def("render_tile_into", &PyTracer<Real>::render_tile_into, nb::arg("camera"), nb::arg("x0"), nb::arg("y0"),
             nb::arg("x1"), nb::arg("y1"), nb::arg("samples"), nb::arg("seed"), nb::arg("filter_kind"),
             nb::arg("filter_width"), nb::arg("transparent"), nb::arg("shadows"), nb::arg("shadow_lights"),
             nb::arg("reflection"), nb::arg("refraction"), nb::arg("max_depth"), nb::arg("combined"),
             nb::arg("depth"), nb::arg("normal"), nb::arg("object_index"), nb::arg("object_id"),
             nb::arg("material_index"), nb::arg("pass_index"), nb::arg("background_depth"))
        .def("bvh_info", &PyTracer<Real>::bvh_info)
        .def_prop_rw("threads", &PyTracer<Real>::threads, &PyTracer<Real>::set_threads)
        .def_prop_rw("packets", &PyTracer<Real>::packets, &PyTracer<Real>::set_packets)
        .def_prop_rw("reorder", &PyTracer<Real>::reorder, &PyTracer<Real>::set_reorder)
        .def_prop_rw("root_cull", &PyTracer<Real>::root_cull, &PyTracer<Real>::set_root_cull)
        .def_prop_ro("last_root_miss_rays", &PyTracer<Real>::last_root_miss_rays)
        .def_prop_rw("replicas", &PyTracer<Real>::replicas, &PyTracer<Real>::set_replicas)
        .def_prop_ro("replica_count", &PyTracer<Real>::replica_count)
        .def("_replica_check", &PyTracer<Real>::replica_check)
        .def_prop_ro("last_packet_rays", &PyTracer<Real>::last_packet_rays)
        .def_prop_ro("last_reordered_rays", &PyTracer<Real>::last_reordered_rays)
        .def_prop_ro("last_wide_packet_rays", &PyTracer<Real>::last_wide_packet_rays);
}

}  // namespace

NB_MODULE(_core, m) {
    m.doc() = "raycast_core C++ core: BVH ray tracing and Whitted shading (see docs/core-api.md)";
    m.def("version", []() { return "0.2.0"; });
    m.attr("MAX_FILTER_WIDTH") = kMaxFilterWidth;
    // Helper threads the pool has started (threads.h; for tests: a forked child starts with none).
    m.def("thread_pool_helpers", []() { return ThreadPool::instance().helpers(); });
    m.def("ray_order_permutation", &ray_order_permutation);  // bindings_batch.h (tests)
    bind_tracer<float>(m, "Tracer32");
    bind_tracer<double>(m, "Tracer64");
    m.def("pixel_samples", &py_pixel_samples, nb::arg("x0"), nb::arg("y0"), nb::arg("x1"), nb::arg("y1"),
          nb::arg("samples"), nb::arg("seed"));
    m.def("camera_rays", &py_camera_rays, nb::arg("camera"), nb::arg("px"), nb::arg("py"));
    m.def("splat", &py_splat, nb::arg("px"), nb::arg("py"), nb::arg("values"), nb::arg("x0"), nb::arg("y0"),
          nb::arg("x1"), nb::arg("y1"), nb::arg("width"), nb::arg("height"), nb::arg("samples"),
          nb::arg("filter_kind"), nb::arg("filter_width"));
    m.def("offset_ray_origin32", &py_offset<float>, nb::arg("p"), nb::arg("p_err"), nb::arg("n"), nb::arg("w"),
          nb::arg("strategy"), nb::arg("fixed_epsilon"));
    m.def("offset_ray_origin64", &py_offset<double>, nb::arg("p"), nb::arg("p_err"), nb::arg("n"), nb::arg("w"),
          nb::arg("strategy"), nb::arg("fixed_epsilon"));
}
