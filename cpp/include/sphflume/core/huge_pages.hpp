// An allocator for the per-particle arrays that asks Linux for transparent huge pages.
//
// At 1e6 particles a run holds some 700 MB of fields, packed rows, sums and neighbour entries
// (bench_step's resident size), most of it read or written at every step. With 4 KiB pages
// that is 170,000 pages, far beyond the TLB, and in a virtual machine a TLB miss walks two
// page tables (the guest's and the host's). Linux gives a process 2 MiB pages where the
// region is advised MADV_HUGEPAGE (or everywhere, when /sys/kernel/mm/transparent_hugepage/
// enabled is `always`; on this project's machines it is `madvise`, so nothing is given
// unasked). The advice must come before the pages are first touched: a std::vector
// zero-fills its storage at once, so it is given here, in the allocator, before the
// vector's constructor writes.
//
// Only allocations of at least kHugeFrom bytes are advised, on 2 MiB boundaries; smaller
// ones (most arrays of a small case: at 14,000 particles only the neighbour entries reach
// it) come from operator new as before. The values stored do not depend on the allocator:
// results are bitwise the same. Where the kernel has no transparent huge pages the advice is
// refused and ignored.
//
// Measured against 4 KiB pages (benchmarks/results/bench_step_ab_huge_pages.md, 10 rounds,
// fastest blocks): 1.02 at 1e5 particles on 1 and on 2 threads (1.01-1.08 per round on one),
// 1.01 / 1.03 at 1e6 on 1 / 2 threads, 1.01 at 1e4 (whose arrays are below kHugeFrom). The
// resident size at 1e6 grew by 2.4 % (713 against 696 MB).
#pragma once

#include <cstddef>
#include <cstdlib>
#include <new>
#include <vector>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace sphflume {

inline constexpr std::size_t kHugePage = std::size_t{2} << 20;  // [bytes]
inline constexpr std::size_t kHugeFrom = kHugePage;             // [bytes]

template <class T>
struct HugePageAllocator {
  using value_type = T;

  HugePageAllocator() noexcept = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U>&) noexcept {}  // NOLINT: rebinding

  T* allocate(std::size_t n) {
    if (n > static_cast<std::size_t>(-1) / sizeof(T)) throw std::bad_array_new_length();
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kHugeFrom) return static_cast<T*>(::operator new(bytes));
    const std::size_t size = (bytes + kHugePage - 1) / kHugePage * kHugePage;
    void* p = std::aligned_alloc(kHugePage, size);
    if (p == nullptr) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    madvise(p, size, MADV_HUGEPAGE);  // advice only: refused where THP is off
#endif
    return static_cast<T*>(p);
  }

  void deallocate(T* p, std::size_t n) noexcept {
    if (n * sizeof(T) < kHugeFrom) ::operator delete(p);
    else std::free(p);
  }

  template <class U>
  bool operator==(const HugePageAllocator<U>&) const noexcept { return true; }
  template <class U>
  bool operator!=(const HugePageAllocator<U>&) const noexcept { return false; }
};

// A std::vector of per-particle values whose large storage lies on huge pages.
template <class T>
using BigVector = std::vector<T, HugePageAllocator<T>>;

}  // namespace sphflume
