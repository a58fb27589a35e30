// Google Benchmark of the time step on the reference packing of
// bench/data (the workload of `grains bench`), and of the neighbour rebuild.
// Run: build/bin/bench_step --benchmark_filter=.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "grains/system.hpp"
#include "io/text_sample.hpp"

namespace {

const grains::SampleState& reference_sample() {
  static const grains::SampleState s = grains::io::read_text_sample(
      std::filesystem::path(GRAINS_SOURCE_DIR) / "bench" / "data" / "dense_5600.txt");
  return s;
}

grains::System make_system(int threads) {
  grains::ContactParams c;
  c.kn = c.kt = 1e4;
  c.mu = 0.5;
  c.zeta = 1.0;
  grains::IntegrationParams ip;
  ip.dt = 5e-4;
  ip.threads = threads;
  grains::System sys(reference_sample(), c, ip);
  sys.cell().velocity[1] = -1e-4 * sys.cell().length[1];
  return sys;
}

void BM_Step(benchmark::State& state) {
  grains::System sys = make_system(static_cast<int>(state.range(0)));
  for (auto _ : state) sys.step();
  state.counters["particle_steps_per_second"] = benchmark::Counter(
      static_cast<double>(sys.grains().size()), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_Step)->Arg(1)->Arg(2)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
