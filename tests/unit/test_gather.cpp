// The pair loop's gather (core/gather.hpp): out[f][q] is field f of record
// idx[q], for every count (whole vectors of 8 or 4 records and the scalar
// tail), repeated and unsorted indices, and the stride of the chunks.
#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <vector>

#include "grains/core/gather.hpp"
#include "grains/core/staggered.hpp"
#include "grains/state.hpp"

namespace grains {
#if defined(GRAINS_GATHER_X86_PATHS)
namespace test {  // gather_isa.cpp, one per instruction set (x86-64 builds)
void gather_scalar(const double*, const std::uint32_t*, std::size_t, double*, std::size_t);
void gather_avx2(const double*, const std::uint32_t*, std::size_t, double*, std::size_t);
void gather_avx512(const double*, const std::uint32_t*, std::size_t, double*, std::size_t);
}  // namespace test
#endif
namespace {

using GatherFn = void (*)(const double*, const std::uint32_t*, std::size_t, double*, std::size_t);

void check_gather(GatherFn gather) {
  constexpr std::size_t kRecords = 300, kStride = 64;
  StaggeredVector<GrainHot> rec(kRecords);  // 64-byte aligned, as the engine's
  for (std::size_t k = 0; k < kRecords; ++k) {
    double* p = &rec[k].sx;
    for (int f = 0; f < 8; ++f) p[f] = 1000.0 * k + f + 0.25;  // each value names its record and field
  }
  std::mt19937 rng(7);
  std::uniform_int_distribution<std::uint32_t> pick(0, kRecords - 1);
  for (std::size_t m = 0; m <= kStride; ++m) {
    std::vector<std::uint32_t> idx(m);
    for (std::size_t q = 0; q < m; ++q) idx[q] = q % 5 == 3 && q > 0 ? idx[q - 1] : pick(rng);
    alignas(64) double out[8 * kStride];
    for (double& v : out) v = -1.0;
    gather(&rec.data()->sx, idx.data(), m, out, kStride);
    for (std::size_t q = 0; q < m; ++q) {
      for (std::size_t f = 0; f < 8; ++f) {
        ASSERT_EQ(out[f * kStride + q], 1000.0 * idx[q] + f + 0.25) << "m " << m << ", pair " << q << ", field " << f;
      }
    }
    for (std::size_t f = 0; f < 8; ++f) {  // nothing written beyond the m pairs of each field
      for (std::size_t q = m; q < kStride; ++q) ASSERT_EQ(out[f * kStride + q], -1.0) << "m " << m;
    }
  }
}

TEST(Gather, TransposesRecordsOfAnyCountAndIndicesAsBuiltForTheEngine) {
  check_gather(gather_records8);
}
#if defined(GRAINS_GATHER_X86_PATHS)
TEST(Gather, ScalarPathTransposes) { check_gather(test::gather_scalar); }
TEST(Gather, Avx2PathTransposes) {
  if (!__builtin_cpu_supports("avx2")) GTEST_SKIP() << "no AVX2 on this machine";
  check_gather(test::gather_avx2);
}
TEST(Gather, Avx512PathTransposes) {
  if (!__builtin_cpu_supports("avx512f")) GTEST_SKIP() << "no AVX-512 on this machine";
  check_gather(test::gather_avx512);
}
#endif

TEST(Gather, FieldPlacesAreThoseOfTheRecord) {
  GrainHot h{1, 2, 3, 4, 5, 6, 7, 8};
  const double* p = &h.sx;
  EXPECT_EQ(p[kHotSx], h.sx);
  EXPECT_EQ(p[kHotSy], h.sy);
  EXPECT_EQ(p[kHotUx], h.ux);
  EXPECT_EQ(p[kHotUy], h.uy);
  EXPECT_EQ(p[kHotVpx], h.vpx);
  EXPECT_EQ(p[kHotVpy], h.vpy);
  EXPECT_EQ(p[kHotOmega], h.omega);
  EXPECT_EQ(p[kHotRadius], h.radius);
}

}  // namespace
}  // namespace grains
