// SpinBarrier (core/spin_barrier.hpp): no thread passes a wait before every
// thread of the team has reached it, and what a thread wrote before its wait
// is seen by all after it; also with more threads than cores (the waits then
// yield their core instead of spinning forever).
#include <gtest/gtest.h>
#include <omp.h>

#include <atomic>
#include <vector>

#include "grains/core/spin_barrier.hpp"

namespace grains {
namespace {

// Each round every thread writes its slot (plain stores), waits, then checks
// that all slots hold this round's value, and waits again before the next
// round overwrites them. Returns the number of stale slots seen.
long stale_reads(int threads, int rounds) {
  SpinBarrier barrier;
  std::vector<long> slot(static_cast<std::size_t>(threads), -1);
  std::atomic<long> stale{0};
  int team = 0;
#pragma omp parallel num_threads(threads)
  {
    const unsigned nt = static_cast<unsigned>(omp_get_num_threads());
    const std::size_t t = static_cast<std::size_t>(omp_get_thread_num());
#pragma omp single
    team = static_cast<int>(nt);
    long bad = 0;
    for (long r = 0; r < rounds; ++r) {
      slot[t] = r;
      barrier.wait(nt);
      for (std::size_t k = 0; k < nt; ++k) bad += slot[k] != r;
      barrier.wait(nt);
    }
    stale += bad;
  }
  EXPECT_EQ(team, threads);
  return stale.load();
}

TEST(SpinBarrier, EveryThreadSeesEveryWriteBeforeTheWait) {
  EXPECT_EQ(stale_reads(2, 20000), 0);
  EXPECT_EQ(stale_reads(3, 5000), 0);
}

TEST(SpinBarrier, MoreThreadsThanCoresStillProgress) {
  EXPECT_EQ(stale_reads(8, 300), 0);
}

TEST(SpinBarrier, OneThreadDoesNotWait) {
  SpinBarrier barrier;
  for (int k = 0; k < 10; ++k) barrier.wait(1);
  SUCCEED();
}

}  // namespace
}  // namespace grains
