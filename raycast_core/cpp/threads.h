// threads.h - runs a batch of independent rays on several threads, chunk by chunk.
//
// parallel_for(n, threads, fn[, chunk]) splits [0, n) into contiguous chunks of kChunk (or chunk)
// items, and the chunks into one contiguous part per worker. Each worker takes the next chunk of
// its own part from that part's counter until it is used up, then the next chunks of the other
// parts (dynamic scheduling: a worker that finishes early helps the others). Contiguous parts keep each core's
// caches on its own region of a batch, as N processes each tracing 1/N of it do: with one shared
// counter both cores worked on neighbouring chunks of the same rows, and so on the same BVH
// nodes, one cached copy in each core's L2. Measured on 2 threads (in-process A/B, vs_embree
// batches): 1M-triangle reflection +4 %, 100k reflection +3.5 to 5 %, primary and shadow +1 to
// 2.5 % (docs/benchmarks.md, stop 17). A static
// round-robin split left one worker idle when the cost of a tile's rows is uneven: with 32-pixel
// tile rows (16 spp = 2 chunks per row) worker 0 got every left half and worker 1 every right
// half, and a tile at the image border whose right half sees only the background ran no faster
// on two workers than on one (measured on cornell.blend, docs/benchmarks.md, stop 13). Every
// item is computed by the same code from the same inputs whichever worker takes it, and results
// are written to per-item slots, so outputs are bitwise identical for any thread count.
// Per-worker accumulators (ray counts) are indexed by worker and summed by the caller; they are
// integer sums, so their total does not depend on which worker took which chunk.
//
// Worker 0 is the calling thread; the others are helpers borrowed from a persistent pool
// (ThreadPool below), not threads started per call. threads == 0 means
// std::thread::hardware_concurrency(). Small batches run on the calling thread alone.
// The caller releases the GIL around parallel_for (ReleaseGil, bindings_gil.h); fn must
// not touch Python objects. An exception thrown by fn stops the other workers at their next chunk
// and is rethrown on the caller.
#pragma once

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <new>
#include <thread>
#include <vector>

#include <pthread.h>

namespace rc {

constexpr size_t kChunk = 256;

inline int resolve_threads(int threads) {
    if (threads > 0) return threads;
    const unsigned hw = std::thread::hardware_concurrency();
    return hw ? int(hw) : 1;
}

// The number of workers parallel_for(n, threads, ...) will use (to size per-worker accumulators).
inline int parallel_workers(size_t n, int threads, size_t chunk = kChunk) {
    if (chunk == 0) chunk = kChunk;
    const size_t chunks = (n + chunk - 1) / chunk;
    return int(std::min<size_t>(size_t(resolve_threads(threads)), std::max<size_t>(chunks, 1)));
}

// The helper threads parallel_for borrows (one pool per loaded copy of the extension, so one
// per process in practice; grown on demand, never shrunk, never destroyed: the threads spin, then
// sleep on a condition variable between batches and end with the process). Only as many helpers
// as the machine has other cores spin; those beyond (threads > cores) sleep at once. A render
// calls parallel_for four times per tile, and a thread costs 33 to 38 us to start and join on
// these machines: about 11 ms (320 calls) of the 50 ms that the 640x480 Whitted render spent
// tracing and shading on 2 threads when every call started its own (docs/benchmarks.md, stop 16).
//
// A Job lives on the calling thread's stack. Helpers join it under the pool mutex while it is
// open and has places left (worker indices 1 .. workers - 1, handed out in joining order); the
// caller works on it too (worker 0), then closes it and waits for the helpers that joined to
// leave. Which helpers join, and when, changes only who computes which chunk, never a result.
// Several callers at once (Python threads with the GIL released) each get the helpers that are
// free; one that gets none does all its chunks itself. fn may call parallel_for again: the
// inner call's caller is busy, so it runs inline or on other free helpers (no deadlock: nobody
// waits for a helper that has not joined).
class ThreadPool {
  public:
    struct Job {
        void (*run)(void *, int);  // run(ctx, worker): takes chunks until none is left
        void *ctx;
        int places;                // helper places still free
        int next_worker = 1;
        bool open = true;
        bool waiting = false;          // the caller sleeps on left_ until inside is 0
        std::atomic<int> inside{0};    // helpers working on it now (read by the spinning caller)
    };

    static ThreadPool &instance() {
        static ThreadPool *pool = [] {
            ThreadPool *p = new ThreadPool;  // never destroyed: helpers may outlive statics
            // The handler reaches the pool through for_fork(), set before it is registered: a
            // fork during this initialisation must not wait on instance()'s guard.
            for_fork() = p;
            pthread_atfork(nullptr, nullptr, [] { for_fork()->after_fork_in_child(); });
            return p;
        }();
        return *pool;
    }

    // Helper threads started so far (tests: a forked child starts with none).
    int helpers() {
        std::lock_guard<std::mutex> lock(m_);
        return helpers_;
    }

    // Runs job.run on the caller (worker 0) and on up to job.places helpers; returns when every
    // helper that joined has left.
    void run(Job &job) {
        bool sleepers;
        {
            std::lock_guard<std::mutex> lock(m_);
            for (; helpers_ < job.places; ++helpers_) {
                const int spin = helpers_ < spinners_ ? kSpin : 0;
                std::thread([this, spin] { helper(spin); }).detach();
            }
            jobs_.push_back(&job);
            generation_.fetch_add(1, std::memory_order_release);
            sleepers = sleeping_ > 0;
        }
        if (sleepers) wake_.notify_all();
        job.run(job.ctx, 0);
        {
            std::lock_guard<std::mutex> lock(m_);
            job.open = false;
            jobs_.erase(std::find(jobs_.begin(), jobs_.end(), &job));
        }
        // The helpers still inside are on their last chunk: wait for them spinning first.
        for (int i = 0; i < kSpin && job.inside.load(std::memory_order_acquire); ++i) cpu_relax();
        if (job.inside.load(std::memory_order_acquire)) {
            std::unique_lock<std::mutex> lock(m_);
            job.waiting = true;
            left_.wait(lock, [&] { return job.inside.load(std::memory_order_relaxed) == 0; });
        }
    }

  private:
    // Spin iterations before a thread sleeps: a pause takes 11 ns on these machines, so about
    // 0.2 ms, longer than the Python work between two tiles. A helper woken from its sleep
    // instead started a tile 10 to 30 us late (a virtual CPU woken from idle). The 640x480
    // Whitted render on 2 threads took 65.0 ms with 0 spins, 59.5 with 4000 and 55.6 with 20000
    // (whole render, best of 15, in-process A/B, docs/benchmarks.md stop 16). The caller spins
    // as long for the helpers' last chunks.
    static constexpr int kSpin = 20000;
    static void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
        __builtin_ia32_pause();
#endif
    }

    static ThreadPool *&for_fork() {
        static ThreadPool *p = nullptr;
        return p;
    }

    Job *open_job() const {  // under m_
        for (Job *j : jobs_)
            if (j->open && j->places > 0) return j;
        return nullptr;
    }

    // A forked child has none of the parent's threads (multiprocessing's fork start method): it
    // starts with an empty pool. The mutex and condition variables are built afresh (the old ones
    // may record the parent's helpers as waiters or, at worst, a holder) and the old ones leaked.
    void after_fork_in_child() {
        new (&m_) std::mutex;
        new (&wake_) std::condition_variable;
        new (&left_) std::condition_variable;
        new (&jobs_) std::vector<Job *>;
        helpers_ = 0;
        sleeping_ = 0;
    }

    // spin: kSpin, or 0 for the helpers beyond the machine's other cores.
    void helper(int spin) {
        std::unique_lock<std::mutex> lock(m_);
        for (;;) {
            Job *job = open_job();
            if (!job) {
                // Spin until a new job is posted, then sleep; open_job is asked again under the
                // lock before sleeping, so a job posted meanwhile is never missed.
                const uint64_t seen = generation_.load(std::memory_order_relaxed);
                lock.unlock();
                for (int i = 0; i < spin && generation_.load(std::memory_order_acquire) == seen; ++i) cpu_relax();
                lock.lock();
                job = open_job();
                if (!job) {
                    ++sleeping_;
                    wake_.wait(lock, [&] { return (job = open_job()) != nullptr; });
                    --sleeping_;
                }
            }
            --job->places;
            job->inside.fetch_add(1, std::memory_order_relaxed);
            const int w = job->next_worker++;
            lock.unlock();
            job->run(job->ctx, w);
            lock.lock();
            // Leaving is the helper's last touch of the job: the caller may return right after.
            const bool waiting = job->waiting;
            if (job->inside.fetch_sub(1, std::memory_order_release) == 1 && waiting) left_.notify_all();
        }
    }

    std::mutex m_;
    std::condition_variable wake_, left_;
    std::vector<Job *> jobs_;
    std::atomic<uint64_t> generation_{0};  // jobs posted so far (the spinning helpers watch it)
    int helpers_ = 0;   // helper threads started (detached; they live as long as the process)
    // Helpers that spin: one per other core (hardware_concurrency - 1; all of them if unknown).
    const int spinners_ = std::thread::hardware_concurrency() ? int(std::thread::hardware_concurrency()) - 1
                                                              : 1 << 30;
    int sleeping_ = 0;  // helpers waiting on wake_
};

// fn(begin, end, worker) processes items [begin, end) on worker `worker` (0-based), in chunks of
// `chunk` items (the last one shorter). Returns the number of workers used (the size callers give
// their per-worker accumulators: parallel_workers(n, threads, chunk)).
template <typename Fn>
inline int parallel_for(size_t n, int threads, Fn &&fn, size_t chunk = kChunk) {
    if (chunk == 0) chunk = kChunk;
    const size_t chunks = (n + chunk - 1) / chunk;
    const int workers = parallel_workers(n, threads, chunk);
    // One part of the chunks per worker, in order: worker w starts on part w, then takes the next
    // chunks of parts w + 1, w + 2, ... (cyclically) when its own is done. A counter may run past
    // its part's end (every worker that finds it used up adds one); each part has its own cache
    // line, so the workers' counters do not share one.
    struct alignas(64) Part {
        std::atomic<size_t> next{0};
        size_t end = 0;
    };
    struct Ctx {
        Fn &fn;
        size_t n, chunk;
        int parts;
        Part *part;
        std::exception_ptr error;
        std::mutex error_mutex;
    };
    constexpr int kLocalParts = 8;
    Part local[kLocalParts];
    std::unique_ptr<Part[]> heap;
    Part *part = local;
    if (workers > kLocalParts) {
        heap.reset(new Part[size_t(workers)]);
        part = heap.get();
    }
    for (int p = 0; p < workers; ++p) {
        part[p].next.store(chunks * size_t(p) / size_t(workers), std::memory_order_relaxed);
        part[p].end = chunks * size_t(p + 1) / size_t(workers);
    }
    Ctx ctx{fn, n, chunk, workers, part, {}, {}};
    auto run = [](void *p, int w) {
        Ctx &c = *static_cast<Ctx *>(p);
        try {
            for (int i = 0; i < c.parts; ++i) {
                Part &q = c.part[(w + i) % c.parts];
                for (size_t k; (k = q.next.fetch_add(1, std::memory_order_relaxed)) < q.end;)
                    c.fn(k * c.chunk, std::min(c.n, (k + 1) * c.chunk), w);
            }
        } catch (...) {
            // Stop the others at their next chunk; the first error is rethrown on the caller.
            for (int i = 0; i < c.parts; ++i) c.part[i].next.store(c.part[i].end, std::memory_order_relaxed);
            std::lock_guard<std::mutex> lock(c.error_mutex);
            if (!c.error) c.error = std::current_exception();
        }
    };
    if (workers <= 1) {
        run(&ctx, 0);
    } else {
        ThreadPool::Job job;
        job.run = run;
        job.ctx = &ctx;
        job.places = workers - 1;
        ThreadPool::instance().run(job);
    }
    if (ctx.error) std::rethrow_exception(ctx.error);
    return workers;
}

}  // namespace rc
