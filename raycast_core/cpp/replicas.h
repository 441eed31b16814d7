// replicas.h - a copy of a small scene's tracer and shader for each worker of a multi-threaded
// call, so that two cores never trace from the same copy of the traversal data.
//
// In: the original tracer and its shader, and the most workers a call may use (its
// resolve_threads). Out: WorkerViews, per worker w the tracer and shader that worker traces with:
// worker 0 (the calling thread) the originals; worker w >= 1 copy (w - 1) mod C, C >= 1 copies
// made on first use (Tracer::replica, Shader::rebound) and kept; or the originals for every
// worker where copies do not pay (copies_pay, below). A copy answers every query bit for bit as
// the original does (the same arrays, copied), so a result does not depend on which copy traced it.
//
// Why: two threads tracing one tracer were slower than two threads with a tracer each, and as
// slow as the two processes of the Embree comparison were fast (docs/benchmarks.md, stop 22:
// 2 threads, incoherent rays, one tracer shared vs copied, in-process A/B). The hot data is only
// read, so the threads share no written line; the cost is what sharing read-only lines between
// the two cores' L2 caches does where the working set is about the size of one L2 (our reading,
// not a measurement: the project machines have no hardware counters).
// When (copies_pay): the tracer's traversal data (Tracer::traversal_bytes: wide nodes and leaf
// packets) fits the L2 cache, the bound below which the traversals do not prefetch (bvh.h
// l2_cache_bytes). Above it a copy per core crowds the shared last-level cache instead: at
// 100k triangles (6.4 MB) the copies measured 3 % slower. C: at most workers - 1, and no more
// than kReplicaBudget bytes of copies in all (Tracer::memory_bytes each: every array of the
// tracer, about 4 times its traversal data).
//
// Thread safety: views() takes a mutex. Copies are only added, and destroyed with the Replicas,
// so the views a call got stay valid while another call (another Python thread, the GIL
// released) adds copies.
#pragma once

#include <algorithm>
#include <memory>
#include <mutex>
#include <vector>

#include "shade.h"

namespace rc {

constexpr size_t kReplicaBudget = size_t(64) << 20;

// The tracer and shader each worker w of a call traces with.
template <typename Real>
struct WorkerViews {
    std::vector<const Tracer<Real> *> tracers;
    std::vector<const Shader<Real> *> shaders;
    const Tracer<Real> &tracer(int w) const { return *tracers[size_t(w)]; }
    const Shader<Real> &shader(int w) const { return *shaders[size_t(w)]; }
};

template <typename Real>
class Replicas {
  public:
    using Views = WorkerViews<Real>;

    static bool copies_pay(const Tracer<Real> &t) { return t.traversal_bytes() <= l2_cache_bytes(); }

    // Views for workers 0 .. workers - 1 of a call; enabled false: the originals for all.
    Views views(const Tracer<Real> &tracer, const Shader<Real> &shader, int workers, bool enabled) {
        workers = std::max(workers, 1);
        Views v;
        v.tracers.assign(size_t(workers), &tracer);
        v.shaders.assign(size_t(workers), &shader);
        if (!enabled || workers == 1 || !copies_pay(tracer)) return v;
        std::lock_guard<std::mutex> lock(m_);
        const size_t each = std::max<size_t>(tracer.memory_bytes(), 1);
        const size_t want = std::min(size_t(workers - 1), std::max<size_t>(kReplicaBudget / each, 1));
        while (tracers_.size() < want) {
            tracers_.push_back(tracer.replica());
            shaders_.push_back(std::make_unique<Shader<Real>>(shader.rebound(*tracers_.back())));
        }
        const size_t C = std::min(want, tracers_.size());
        for (size_t w = 1; w < size_t(workers); ++w) {
            v.tracers[w] = tracers_[(w - 1) % C].get();
            v.shaders[w] = shaders_[(w - 1) % C].get();
        }
        return v;
    }

    size_t copies() {
        std::lock_guard<std::mutex> lock(m_);
        return tracers_.size();
    }

  private:
    std::mutex m_;
    std::vector<std::unique_ptr<Tracer<Real>>> tracers_;
    std::vector<std::unique_ptr<Shader<Real>>> shaders_;
};

}  // namespace rc
