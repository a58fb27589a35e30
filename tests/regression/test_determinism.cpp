// Determinism (STYLE.md, Tests): the same seed and inputs give the same bits,
// whatever the number of threads; another seed gives another run.
#include <gtest/gtest.h>
#include <omp.h>

#include <bit>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "grains/analysis.hpp"
#include "grains/core/random.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/sample.hpp"
#include "grains/system.hpp"

namespace grains {
namespace {

template <class T>
::testing::AssertionResult same_bits(const std::vector<T>& a, const std::vector<T>& b,
                                     const char* name) {
  if (a.size() != b.size())
    return ::testing::AssertionFailure() << name << ": sizes " << a.size() << " vs " << b.size();
  if (!a.empty() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) != 0) {
    for (std::size_t k = 0; k < a.size(); ++k) {
      if (std::memcmp(&a[k], &b[k], sizeof(T)) != 0)
        return ::testing::AssertionFailure() << name << "[" << k << "]: " << a[k] << " vs " << b[k];
    }
  }
  return ::testing::AssertionSuccess();
}

bool same_double(double a, double b) {
  return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
}

void expect_identical(const SampleState& a, const SampleState& b) {
  EXPECT_TRUE(same_double(a.lx, b.lx)) << a.lx << " vs " << b.lx;
  EXPECT_TRUE(same_double(a.ly, b.ly)) << a.ly << " vs " << b.ly;
  EXPECT_TRUE(same_double(a.vlx, b.vlx));
  EXPECT_TRUE(same_double(a.vly, b.vly));
  EXPECT_TRUE(same_double(a.time, b.time));
  EXPECT_EQ(a.steps, b.steps);
  EXPECT_TRUE(same_bits(a.x, b.x, "x"));
  EXPECT_TRUE(same_bits(a.y, b.y, "y"));
  EXPECT_TRUE(same_bits(a.radius, b.radius, "radius"));
  EXPECT_TRUE(same_bits(a.vx, b.vx, "vx"));
  EXPECT_TRUE(same_bits(a.vy, b.vy, "vy"));
  EXPECT_TRUE(same_bits(a.omega, b.omega, "omega"));
  EXPECT_TRUE(same_bits(a.theta, b.theta, "theta"));
  EXPECT_TRUE(same_bits(a.contact_i, b.contact_i, "contact_i"));
  EXPECT_TRUE(same_bits(a.contact_j, b.contact_j, "contact_j"));
  EXPECT_TRUE(same_bits(a.contact_ft, b.contact_ft, "contact_ft"));
}

ContactParams contact() {
  ContactParams c;
  c.kn = 1e4;
  c.kt = 1e4;
  c.mu = 0.15;
  c.zeta = 1.0;
  return c;
}

// Small force-stage domains (64 grains: 4 domains for 300-400 grains), so that
// pairs across domains and threads owning several domains are exercised.
IntegrationParams integration(int threads, int sort_every = 50) {
  IntegrationParams ip;
  ip.threads = threads;
  ip.sort_every = sort_every;
  ip.domain_grains = 64;
  return ip;
}

struct Prepared {
  SampleState state;
  PreparationResult result;
  std::uint64_t rebuilds = 0;
};

// The preparation of docs/model.md §7a from a gas; max_steps = 0: until equilibrium.
Prepared compress(std::size_t n, std::uint64_t seed, int threads, std::uint64_t max_steps = 0) {
  System sys(make_gas(n, 0.2, seed), contact(), integration(threads, 5));
  PreparationParams pp;
  if (max_steps > 0) pp.max_steps = max_steps;
  const PreparationResult r = prepare_isotropic(sys, pp);
  return {sys.export_state(), r, sys.rebuilds()};
}

TEST(Determinism, SameSeedSameBits) {
  const Prepared a = compress(200, 9, 1);
  const Prepared b = compress(200, 9, 1);
  EXPECT_TRUE(a.result.equilibrium);
  EXPECT_GT(a.rebuilds, 20u);
  EXPECT_GT(a.state.contact_i.size(), 250u);  // compressed, with contacts
  EXPECT_EQ(a.result.steps, b.result.steps);
  expect_identical(a.state, b.state);
  EXPECT_TRUE(same_double(a.result.final.p, b.result.final.p));
  EXPECT_TRUE(same_double(a.result.final.f2, b.result.final.f2));
  EXPECT_EQ(a.result.final.contacts, b.result.final.contacts);
}

TEST(Determinism, OtherSeedDiffers) {
  const Prepared a = compress(200, 9, 1, 3000);
  const Prepared c = compress(200, 10, 1, 3000);
  EXPECT_FALSE(same_bits(a.state.x, c.state.x, "x"));
  EXPECT_FALSE(same_bits(a.state.radius, c.state.radius, "radius"));
  EXPECT_FALSE(same_double(a.state.lx, c.state.lx));
}

TEST(Determinism, CompressionIsIndependentOfTheThreadCount) {
  // 300 grains: 4 force domains, 5 row blocks, 2 grain blocks of the kicks.
  const Prepared a = compress(300, 12, 1, 20000);
  EXPECT_GT(a.rebuilds, 5u);
  for (int threads : {2, 3}) {  // 3: one thread owns two domains
    const Prepared b = compress(300, 12, threads, 20000);
    EXPECT_EQ(a.result.steps, b.result.steps) << threads << " threads";
    expect_identical(a.state, b.state);
  }
}

// A dense sample, then strain-rate-controlled biaxial deformation with a
// stress-controlled side and stirred grains, so that many rebuilds and re-sorts
// happen within the steps compared.
SampleState make_dense_sample() {
  System sys(make_gas(400, 0.2, 31), contact(), integration(1));
  PreparationParams pp;
  pp.max_steps = 1'000'000;
  EXPECT_TRUE(prepare_isotropic(sys, pp).equilibrium);
  SampleState s = sys.export_state();
  Random rng(5);
  for (std::size_t k = 0; k < s.size(); ++k) {
    s.vx[k] = rng.uniform(-0.5, 0.5);
    s.vy[k] = rng.uniform(-0.5, 0.5);
    s.omega[k] = rng.uniform(-0.5, 0.5);
  }
  return s;
}

const SampleState& dense_sample() {
  static const SampleState s = make_dense_sample();
  return s;
}

struct Deformed {
  SampleState state;
  std::uint64_t rebuilds = 0;
  std::size_t resorted = 0;  // grains whose internal index changed
  double fx_sum = 0.0;
};

// run: System::run (one parallel region for all the steps), else step() 5000 times.
Deformed deform(const SampleState& s, int threads, bool run = true) {
  ContactParams c = contact();
  c.mu = 0.5;
  System sys(s, c, integration(threads, 2));
  EXPECT_EQ(sys.threads(), threads);
  const std::vector<std::uint32_t> idx0 = sys.index_of_id();
  const std::uint64_t r0 = sys.rebuilds(), s0 = sys.steps();
  sys.cell().control[0] = AxisControl::stress;
  sys.cell().target_stress[0] = 1.0;
  sys.cell().velocity[1] = -0.05 * sys.cell().length[1];
  if (run) {
    EXPECT_EQ(sys.run(5000), 5000u);
  } else {
    for (int k = 0; k < 5000; ++k) sys.step();
  }
  EXPECT_EQ(sys.steps() - s0, 5000u);
  EXPECT_EQ(sys.flags(), 0u);
  Deformed d;
  d.state = sys.export_state();
  d.rebuilds = sys.rebuilds() - r0;
  const std::vector<std::uint32_t> idx1 = sys.index_of_id();
  for (std::size_t k = 0; k < idx0.size(); ++k) d.resorted += idx0[k] != idx1[k];
  for (double f : sys.grains().fx) d.fx_sum += f;
  return d;
}

TEST(Determinism, OneAndTwoThreadsGiveTheSameBitsOnADenseSample) {
  const SampleState s = dense_sample();
  ASSERT_GT(s.contact_i.size(), 500u);
  const Deformed a = deform(s, 1);
  EXPECT_GT(a.rebuilds, 10u);
  EXPECT_GT(a.resorted, 50u);
  // 8: more threads than force domains; 2 P + 1 (P the cores this process
  // may use): more threads than cores, spinning and yielding at the barriers
  // (and one thread, the reference, closes each domain right after its pairs).
  for (int threads : {2, 8, 2 * omp_get_num_procs() + 1}) {
    const Deformed b = deform(s, threads);
    EXPECT_EQ(a.rebuilds, b.rebuilds) << threads << " threads";
    expect_identical(a.state, b.state);
  }
  // And the run did something: the cell moved.
  EXPECT_LT(a.state.ly, s.ly * 0.9999);
}

TEST(Determinism, RunOfManyStepsEqualsSingleSteps) {
  const SampleState& s = dense_sample();
  for (int threads : {1, 2}) {
    const Deformed a = deform(s, threads, false);
    const Deformed b = deform(s, threads, true);
    EXPECT_GT(a.rebuilds, 10u);  // rebuilds inside the region of run
    EXPECT_EQ(a.rebuilds, b.rebuilds) << threads << " threads";
    expect_identical(a.state, b.state);
  }
}

// run stops after the first step that raises a flag: here an overlap beyond
// integration.max_overlap, reached after some steps of a fast compression.
TEST(Determinism, RunStopsAtTheFirstFlaggedStep) {
  const SampleState& s = dense_sample();
  IntegrationParams ip = integration(1, 2);
  ip.max_overlap = 0.05;  // exceeded after about 700 steps
  ContactParams c = contact();
  c.mu = 0.5;
  std::uint64_t first = 0;
  {
    System sys(s, c, ip);
    sys.cell().velocity[1] = -0.05 * sys.cell().length[1];
    while (sys.flags() == 0 && first < 5000) {
      sys.step();
      ++first;
    }
  }
  ASSERT_GT(first, 10u);
  ASSERT_LT(first, 5000u);
  for (int threads : {1, 2}) {
    ip.threads = threads;
    System sys(s, c, ip);
    sys.cell().velocity[1] = -0.05 * sys.cell().length[1];
    const std::uint64_t s0 = sys.steps(), r0 = sys.rebuilds();
    EXPECT_EQ(sys.run(5000), first) << threads << " threads";
    EXPECT_EQ(sys.steps() - s0, first);
    EXPECT_GT(sys.rebuilds(), r0);  // the list was rebuilt inside the run
    EXPECT_EQ(sys.flags(), kFlagOverlap);
  }
}

}  // namespace
}  // namespace grains
