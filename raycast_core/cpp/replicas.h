// replicas.h - a copy of a small scene's tracer and shader for each worker of a multi-threaded
// call beyond the first, so that the workers of one call do not trace from the same copy of the
// traversal data.
//
// In: the original tracer and its shader, and the most workers a call may use (its
// resolve_threads). Out: WorkerViews, per worker w the tracer and shader that worker traces with:
// worker 0 (the calling thread) the originals; worker w >= 1 copy (w - 1) mod C, with C copies
// (Tracer::replica, Shader::rebound) made by the first call that needs more than exist, and kept; or
// the originals for every worker where copies do not pay (copies_pay, below). A copy answers
// every query bit for bit as the original does (the same arrays, copied), so a result does not
// depend on which copy traced it.
//
// Why: on 2 threads, incoherent rays ran 8 to 14 % faster at 10k and 20k triangles with a copy
// for the second worker than with one shared tracer, 5 to 6 % at 3k, -1 to +3 % at 1k (in-process
// A/B, docs/benchmarks.md, stop 22), which brings our 2-thread rate to that of two processes of
// ours (the way Embree's 2-thread rate is measured); coherent batches within the noise (-4 to
// +3 %). The traversal data is only read, so the threads share no written line; our reading is
// that sharing read-only lines between the two cores' L2 caches costs where the working set is
// about the size of one L2 (not measured: these machines have no hardware counters).
// When (copies_pay): the tracer's traversal data (Tracer::traversal_bytes: wide nodes and leaf
// packets) fits the L2 cache, the bound below which the traversals do not prefetch (bvh.h
// l2_cache_bytes). Above it, forced copies measured slower at 100k triangles (6.4 MiB of
// traversal data): 3 to 5 % on the Xeon (two runs), incoherent 5 to 10 % on an AMD EPYC (our
// reading: the copies crowd the shared last-level cache). C = workers - 1, but fewer where their
// memory (Tracer::memory_bytes each: every array of the tracer, 3.7 to 4.0 times its traversal
// data) would pass kReplicaBudget, and at least 1; with fewer than workers - 1 copies, workers
// share them round robin. Concurrent calls (Python threads, the GIL released) share the copies
// too.
//
// Thread safety: views() takes a mutex. Copies are only added, and destroyed with the Replicas,
// so the views a call got stay valid while another call adds copies.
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

    // For tests, per copy: whether it shares BLAS memory with `original`, whether its leaf_data
    // points into its own arrays, and whether its shader traces with it.
    struct CopyCheck {
        bool shares_memory, leaf_data_own, shader_bound;
    };
    std::vector<CopyCheck> check(const Tracer<Real> &original) {
        std::lock_guard<std::mutex> lock(m_);
        std::vector<CopyCheck> out;
        for (size_t k = 0; k < tracers_.size(); ++k) {
            bool shared = tracers_[k]->shares_blas_memory_with(original);
            for (size_t j = 0; j < k; ++j) shared = shared || tracers_[k]->shares_blas_memory_with(*tracers_[j]);
            out.push_back({shared, tracers_[k]->leaf_data_is_own(), &shaders_[k]->tracer() == tracers_[k].get()});
        }
        return out;
    }

  private:
    std::mutex m_;
    std::vector<std::unique_ptr<Tracer<Real>>> tracers_;
    std::vector<std::unique_ptr<Shader<Real>>> shaders_;
};

}  // namespace rc
