// huge_pages.h - the allocator of the large arrays every traversal step reads (wide BVH nodes,
// triangle packets, slot geometry).
//
// An allocation of at least kHugePageMin bytes is aligned to 2 MiB, rounded up to whole 2 MiB
// pages and marked MADV_HUGEPAGE, so that Linux can back it with transparent huge pages where its
// mode is "madvise" (as on the project machine) as well as "always". A 1M-triangle BVH is about
// 55 MB: 13,000 4 KiB pages, far more than the TLB holds, so an incoherent ray paid a TLB miss at
// almost every node; with 2 MiB pages 28 entries cover it. Smaller allocations, and every
// allocation on systems without MADV_HUGEPAGE (non-Linux), get ordinary aligned memory. The hint
// changes no value, only where the bytes live. Measured: docs/benchmarks.md, stop 14.
#pragma once

#include <cstddef>
#include <cstdlib>
#include <new>
#include <vector>

#if defined(__linux__)
#include <sys/mman.h>
#endif
#if defined(__linux__) && defined(MADV_HUGEPAGE)
#define RC_HUGE_PAGES 1
#else
#define RC_HUGE_PAGES 0
#endif

namespace rc {

constexpr size_t kHugePage = size_t(2) << 20;
constexpr size_t kHugePageMin = size_t(4) << 20;  // below this the rounding would waste too much

template <typename T>
struct HugePageAllocator {
    using value_type = T;
    HugePageAllocator() = default;
    template <typename U>
    HugePageAllocator(const HugePageAllocator<U> &) {}

    static bool huge(size_t bytes) { return RC_HUGE_PAGES && bytes >= kHugePageMin; }
    T *allocate(size_t n) {
        if (n > size_t(-1) / sizeof(T)) throw std::bad_alloc();
        const size_t bytes = n * sizeof(T);
#if RC_HUGE_PAGES
        if (huge(bytes)) {
            const size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
            void *p = std::aligned_alloc(kHugePage, rounded);
            if (!p) throw std::bad_alloc();
            madvise(p, rounded, MADV_HUGEPAGE);  // a hint: its failure changes nothing
            return static_cast<T *>(p);
        }
#endif
        return static_cast<T *>(::operator new(bytes, std::align_val_t(alignof(T))));
    }
    void deallocate(T *p, size_t n) noexcept {
        if (huge(n * sizeof(T))) std::free(p);
        else ::operator delete(p, std::align_val_t(alignof(T)));
    }
    template <typename U>
    bool operator==(const HugePageAllocator<U> &) const { return true; }
    template <typename U>
    bool operator!=(const HugePageAllocator<U> &) const { return false; }
};

template <typename T>
using HugeVector = std::vector<T, HugePageAllocator<T>>;

}  // namespace rc
