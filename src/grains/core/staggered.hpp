// An allocator that places large arrays at staggered offsets within a page.
//
// Large blocks come from mmap, page aligned: every per-grain array then
// starts at the same offset modulo 4096, element k of each lies in the same
// L1 set (8 ways on the development VM), and the step, which reads a grain's
// entries of a dozen arrays at once, evicts its own lines. Measured on
// 1,019,200 disks (docs/performance.md, "Arrays at staggered offsets"): 11.1 M
// particle-steps/s with every array page aligned, 13.1 M at scattered
// offsets. Each large block (at least kLarge bytes) is placed at the next of
// kSlots offsets, 64 + 64 s bytes into a page-aligned allocation (s cycling
// 0, 1, ..., kSlots - 1); the allocation's start is stored just before the
// block. Small blocks are plain operator new (aligned as T asks: the grains'
// 64-byte hot records). The placement never changes a
// value: only which cache sets the arrays use.
#pragma once
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <new>
#include <vector>

namespace grains {

namespace detail {
inline std::atomic<unsigned> stagger_slot{0};
}

template <class T>
struct StaggeredAllocator {
  using value_type = T;
  static constexpr std::size_t kLarge = std::size_t{1} << 16;
  static constexpr unsigned kSlots = 61;  // < 64 lines of a page, prime
  static constexpr std::size_t kPage = 4096;

  StaggeredAllocator() noexcept = default;
  template <class U>
  StaggeredAllocator(const StaggeredAllocator<U>&) noexcept {}

  T* allocate(std::size_t n) {
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kLarge) {
      if constexpr (alignof(T) > __STDCPP_DEFAULT_NEW_ALIGNMENT__) {
        return static_cast<T*>(::operator new(bytes, std::align_val_t{alignof(T)}));
      } else {
        return static_cast<T*>(::operator new(bytes));
      }
    }
    static_assert(alignof(T) <= 64, "large blocks are aligned to 64 bytes");
    const std::size_t offset =
        64 * (1 + detail::stagger_slot.fetch_add(1, std::memory_order_relaxed) % kSlots);
    void* raw = ::operator new(bytes + offset, std::align_val_t{kPage});
    char* p = static_cast<char*>(raw) + offset;
    reinterpret_cast<void**>(p)[-1] = raw;
    return reinterpret_cast<T*>(p);
  }
  void deallocate(T* p, std::size_t n) noexcept {
    if (n * sizeof(T) < kLarge) {
      if constexpr (alignof(T) > __STDCPP_DEFAULT_NEW_ALIGNMENT__) {
        ::operator delete(p, std::align_val_t{alignof(T)});
      } else {
        ::operator delete(p);
      }
      return;
    }
    ::operator delete(reinterpret_cast<void**>(p)[-1], std::align_val_t{kPage});
  }
  template <class U>
  bool operator==(const StaggeredAllocator<U>&) const noexcept { return true; }
};

// The engine's per-grain and per-pair arrays.
template <class T>
using StaggeredVector = std::vector<T, StaggeredAllocator<T>>;

}  // namespace grains
