// bindings_batch.h - the parallel loop of the ray queries (intersect, intersect_ids, occluded):
// included by bindings.cpp after bindings_gil.h and bindings_arrays.h.
//
// run_windows(views, r, threads, packets, reorder, batch, stats): parallel_for over r's rays in
// windows (ray_order.h: order_chunk rays where the windows may be reordered, order_pays, else
// kChunk; at most kOrderWindow either way), with the GIL released; batch(tracer, count, idx, at,
// stats) traces one window (position j < count: ray at(j) of index idx(j), in coherent order
// where ray_order.h applies) with the worker's tracer (views.tracer(w), replicas.h), returns the
// rays it traced in packets and adds to `stats` (BatchStats &, the worker's). stats: {rays in
// packets, rays reordered, rays in wide packets, root-box misses}, summed over the windows.
// ray_order_permutation(o, d, tmin, tmax, extent, b, e) -> (e-b,) int64 ray indices or None: the
// order coherent_order gives the window [b, e) of a float32 batch (for tests).
#pragma once

namespace {

// A window holds at most kOrderWindow rays (callers size per-window buffers by it).
static_assert(kChunk <= kOrderWindow, "a window is a chunk of kChunk or order_chunk <= kOrderWindow rays");

template <typename Real, typename Batch>
void run_windows(const WorkerViews<Real> &views, const RayArrays<Real> &r, int threads, bool packets,
                 bool reorder, Batch &&batch, size_t (&stats)[4]) {
    const Tracer<Real> &tracer = views.tracer(0);
    const size_t order = reorder && packets && tracer.packets_apply() && order_pays(tracer) ? order_chunk(r.n, threads) : 0;
    reorder = order > 0;
    const size_t chunk = reorder ? order : kChunk;
    const size_t W = size_t(parallel_workers(r.n, threads, chunk));
    std::vector<size_t> in_packets(W, 0), reordered(W, 0);
    std::vector<BatchStats> batch_stats(W);
    {
        ReleaseGil release;
        parallel_for(r.n, threads, [&](size_t b, size_t e, int w) {
            BatchStats &bs = batch_stats[size_t(w)];
            in_packets[size_t(w)] += in_coherent_order(tracer, b, e, r.n, reorder, [&](size_t i) { return ray_at(r, i); },
                                                       reordered[size_t(w)], [&](size_t count, auto idx, auto at) {
                                                           return batch(views.tracer(w), count, idx, at, bs);
                                                       });
        }, chunk);
    }
    for (size_t &x : stats) x = 0;
    for (size_t w = 0; w < W; ++w) {
        stats[0] += in_packets[w];
        stats[1] += reordered[w];
        stats[2] += batch_stats[w].wide;
        stats[3] += batch_stats[w].root_misses;
    }
}

nb::object ray_order_permutation(const AnyArray &o, const AnyArray &d, const AnyArray &tmin, const AnyArray &tmax,
                                 double extent, size_t b, size_t e) {
    const RayArrays<float> r = check_rays<float>(o, d, tmin, tmax);
    if (b > e || e > r.n || e - b > kOrderWindow)
        fail("window [b, e) must lie in the batch and hold at most " + std::to_string(kOrderWindow) + " rays");
    OrderScratch s;
    if (!coherent_order(b, e, r.n, float(extent), [&](size_t i) { return ray_at(r, i); }, s)) return nb::none();
    auto perm = alloc<int64_t>(e - b, 0);
    for (size_t j = 0; j < e - b; ++j) perm[j] = int64_t(b + s.perm[j]);
    return nb::cast(to_numpy(perm, {e - b}));
}

}  // namespace
