// A barrier for the threads of one OpenMP team that spins instead of sleeping.
// libgomp's barrier ends with a futex wake-up system call even when every
// thread is spinning (about 1.7 us per barrier on the 2-core development VM,
// against 0.4 us for this one); the time step has two or three barriers, and
// a step of 5600 grains on two threads takes about 110 us.
//
// wait(nt) must be called by all nt threads of the team. Writes before a
// thread's wait are visible to every thread after the wait (release/acquire).
// A waiting thread yields its core after kSpins busy iterations, or after
// kFewSpins when the team has more threads than the process has cores (the
// thread it waits for may then be waiting for this core; libgomp throttles
// its spinning in the same case).
#pragma once
#include <omp.h>

#include <atomic>
#include <thread>

namespace grains {

class SpinBarrier {
 public:
  SpinBarrier() = default;
  // A System is copied and moved between steps only, when no thread waits.
  SpinBarrier(const SpinBarrier&) {}
  SpinBarrier& operator=(const SpinBarrier&) { return *this; }

  void wait(unsigned nt) {
    if (nt <= 1) return;
    const unsigned g = generation_.load(std::memory_order_acquire);
    if (count_.fetch_add(1, std::memory_order_acq_rel) == nt - 1) {
      count_.store(0, std::memory_order_relaxed);
      generation_.store(g + 1, std::memory_order_release);
      return;
    }
    const unsigned spins = nt <= cores_ ? kSpins : kFewSpins;
    for (unsigned k = 0; generation_.load(std::memory_order_acquire) == g; ++k) {
      if (k < spins) {
        cpu_relax();
      } else {
        std::this_thread::yield();
      }
    }
  }

 private:
  static void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
  }
  static constexpr unsigned kSpins = 4096;  // about 80 us of pause on the development VM
  static constexpr unsigned kFewSpins = 64;
  unsigned cores_ = static_cast<unsigned>(omp_get_num_procs());
  alignas(64) std::atomic<unsigned> count_{0};
  alignas(64) std::atomic<unsigned> generation_{0};
};

}  // namespace grains
