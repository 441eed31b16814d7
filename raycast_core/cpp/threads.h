// threads.h - runs a batch of independent rays on several threads, chunk by chunk.
//
// parallel_for(n, threads, fn) splits [0, n) into contiguous chunks of kChunk items; each worker
// takes the next chunk from a shared counter until none is left (dynamic scheduling). A static
// round-robin split left one worker idle when the cost of a tile's rows is uneven: with 32-pixel
// tile rows (16 spp = 2 chunks per row) worker 0 got every left half and worker 1 every right
// half, and a tile at the image border whose right half sees only the background ran no faster
// on two workers than on one (measured on cornell.blend, docs/benchmarks.md, stop 13). Every
// item is computed by the same code from the same inputs whichever worker takes it, and results
// are written to per-item slots, so outputs are bitwise identical for any thread count.
// Per-worker accumulators (ray counts) are indexed by worker and summed by the caller; they are
// integer sums, so their total does not depend on which worker took which chunk.
//
// threads == 0 means std::thread::hardware_concurrency(). Small batches run on the calling thread.
// The caller releases the GIL around parallel_for (nb::gil_scoped_release in bindings.cpp); fn must
// not touch Python objects. An exception thrown by fn on a worker is rethrown on the caller.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace rc {

constexpr size_t kChunk = 256;

inline int resolve_threads(int threads) {
    if (threads > 0) return threads;
    const unsigned hw = std::thread::hardware_concurrency();
    return hw ? int(hw) : 1;
}

// fn(begin, end, worker) processes items [begin, end) on worker `worker` (0-based).
// Returns the number of workers used (the size callers give their per-worker accumulators).
template <typename Fn>
inline int parallel_for(size_t n, int threads, Fn &&fn) {
    const size_t chunks = (n + kChunk - 1) / kChunk;
    const int workers = int(std::min<size_t>(size_t(resolve_threads(threads)), std::max<size_t>(chunks, 1)));
    std::atomic<size_t> next{0};
    auto run = [&](int w) {
        for (size_t c; (c = next.fetch_add(1, std::memory_order_relaxed)) < chunks;)
            fn(c * kChunk, std::min(n, (c + 1) * kChunk), w);
    };
    if (workers <= 1) {
        run(0);
        return 1;
    }
    std::exception_ptr error;
    std::mutex error_mutex;
    std::vector<std::thread> pool;
    pool.reserve(size_t(workers - 1));
    for (int w = 1; w < workers; ++w)
        pool.emplace_back([&, w] {
            try {
                run(w);
            } catch (...) {
                std::lock_guard<std::mutex> lock(error_mutex);
                if (!error) error = std::current_exception();
            }
        });
    try {
        run(0);
    } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
    }
    for (auto &t : pool) t.join();
    if (error) std::rethrow_exception(error);
    return workers;
}

// The number of workers parallel_for(n, threads, ...) will use (to size per-worker accumulators).
inline int parallel_workers(size_t n, int threads) {
    const size_t chunks = (n + kChunk - 1) / kChunk;
    return int(std::min<size_t>(size_t(resolve_threads(threads)), std::max<size_t>(chunks, 1)));
}

}  // namespace rc
