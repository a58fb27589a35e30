// Google Benchmark of the static method (docs/model.md §8) on a prepared packing of
// 5600 disks (kappa = 1e4, K_T = K_N, mu = 0.5, prepared at mu = 0.15; the
// preparation, about 20 s, is done once before the benchmarks):
//   StaticFirstSolve   one increment (dq = 0.002), a fresh solver: network,
//                      assembly, factorization, status iterations
//   StaticLoadStep     a whole load step of dq = 0.002 or 0.01 (statuses
//                      iterated, corrections, rattlers settled, applied)
// Run: build/bin/bench_static --benchmark_filter=.
#include <benchmark/benchmark.h>

#include <memory>

#include "grains/protocols/preparation.hpp"
#include "grains/static/increment.hpp"
#include "grains/system.hpp"

namespace {

grains::ContactParams contact() {
  grains::ContactParams c;
  c.kn = c.kt = 1e4;
  c.mu = 0.5;
  c.zeta = 1.0;
  return c;
}

grains::IntegrationParams integration() {
  grains::IntegrationParams ip;
  ip.threads = 1;
  return ip;
}

const grains::EngineState& prepared() {
  static const grains::EngineState state = [] {
    grains::IntegrationParams ip = integration();
    ip.threads = 2;
    grains::System sys(grains::make_gas(5600, 0.2, 2), contact(), ip);
    grains::PreparationParams pp;
    pp.mu_prep = 0.15;
    pp.mu_test = 0.5;
    grains::prepare_isotropic(sys, pp);
    sys.cell().hold_stress(0, 1.0);
    sys.cell().hold_stress(1, 1.0);
    sys.compute_forces();
    return sys.save();
  }();
  return state;
}

void BM_StaticFirstSolve(benchmark::State& state) {
  const grains::System sys(prepared(), contact(), integration());
  const double dsigma[2] = {0.0, 0.002};
  for (auto _ : state) {
    grains::StaticNetwork net = grains::static_network(sys);
    const grains::IncrementResult r = grains::static_increment(net, dsigma);
    benchmark::DoNotOptimize(r.dq.data());
    state.counters["solves"] = r.iterations;
  }
  state.counters["contacts"] = static_cast<double>(grains::static_network(sys).contacts.size());
}
BENCHMARK(BM_StaticFirstSolve)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_StaticLoadStep(benchmark::State& state) {
  const double dq = static_cast<double>(state.range(0)) * 1e-3;
  double solves = 0.0, parts = 0.0, steps = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    auto sys = std::make_unique<grains::System>(prepared(), contact(), integration());
    const double dsigma[2] = {0.0, dq};
    state.ResumeTiming();
    const grains::IncrementResult r = grains::static_load_step(*sys, dsigma);
    solves += r.iterations;
    parts += static_cast<double>(r.substeps);
    steps += 1.0;
  }
  state.counters["solves"] = solves / steps;
  state.counters["parts"] = parts / steps;
}
BENCHMARK(BM_StaticLoadStep)->Arg(2)->Arg(10)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
