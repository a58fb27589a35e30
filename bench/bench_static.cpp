// Google Benchmark of the static method (docs/model.md §8) and of its sparse
// solvers, on three prepared networks (prepared once before the benchmarks):
//   periodic5600  5600 disks, periodic cell, kappa = 1e4, K_T = K_N, mu = 0.5,
//                 prepared at mu = 0.15 (about 20 s)
//   walls1024     series A (examples/static_vs_dynamic): 1024 disks between
//                 frictionless walls, kappa = 1e5, K_T = K_N / 2, mu = 0.25,
//                 prepared without friction
//   walls4900     the same with 4900 disks
// Benchmarks, each for every sparse backend (solver.hpp):
//   Factorize     the grain block of the network's linear system: factorization
//                 and one solve (counters: unknowns, entries, bytes of the
//                 factorization as allocated, bytes per grain, solve time)
//   FirstSolve    one increment (dq = 0.002) with a fresh solver: network,
//                 assembly, factorization, status iterations
//   LoadStep      a whole load step of dq = 0.002 or 0.01 (statuses iterated,
//                 corrections, rattlers settled, applied)
// Run: build/bin/bench_static --benchmark_filter=.
// GRAINS_BENCH_CACHE=dir keeps the prepared states in dir (checkpoints,
// restored bit for bit) so that later runs skip the preparations.
#include <benchmark/benchmark.h>
#include <malloc.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <string>

#include "grains/protocols/preparation.hpp"
#include "grains/static/increment.hpp"
#include "grains/system.hpp"
#include "io/checkpoint.hpp"

namespace {

struct Case {
  const char* name;
  std::size_t n;
  bool walls;
  double kappa, kt_ratio, mu, mu_prep;
  std::uint64_t seed;
};
const Case kCases[] = {
    {"periodic5600", 5600, false, 1e4, 1.0, 0.5, 0.15, 2},
    {"walls1024", 1024, true, 1e5, 0.5, 0.25, 0.0, 3},
    {"walls4900", 4900, true, 1e5, 0.5, 0.25, 0.0, 3},
};

grains::ContactParams contact(const Case& c) {
  grains::ContactParams p;
  p.kn = c.kappa;
  p.kt = c.kt_ratio * c.kappa;
  p.mu = c.mu;
  p.zeta = 1.0;
  p.wall_mu = 0.0;
  return p;
}

grains::IntegrationParams integration(int threads = 1) {
  grains::IntegrationParams ip;
  ip.threads = threads;
  return ip;
}

const grains::EngineState& prepared(int k) {
  static std::map<int, grains::EngineState> states;
  const auto found = states.find(k);
  if (found != states.end()) return found->second;
  const Case& c = kCases[k];
  std::filesystem::path cache;
  if (const char* dir = std::getenv("GRAINS_BENCH_CACHE")) {
    cache = std::filesystem::path(dir) / (std::string("bench_static_") + c.name + ".h5");
    if (std::filesystem::exists(cache)) return states[k] = grains::io::read_checkpoint(cache).engine;
  }
  grains::System sys(c.walls ? grains::make_gas_in_walls(c.n, 0.2, c.seed) : grains::make_gas(c.n, 0.2, c.seed),
                     contact(c), integration(2));
  grains::PreparationParams pp;
  pp.mu_prep = c.mu_prep;
  pp.mu_test = c.mu;
  grains::prepare_isotropic(sys, pp);
  sys.cell().hold_stress(0, 1.0);
  sys.cell().hold_stress(1, 1.0);
  sys.compute_forces();
  states[k] = sys.save();
  if (!cache.empty()) {
    grains::io::Checkpoint cp;
    cp.engine = states[k];
    grains::io::write_checkpoint(cache, cp);
  }
  return states[k];
}

const grains::SparseBackend kBackends[] = {grains::SparseBackend::sparse_lu, grains::SparseBackend::umfpack,
                                           grains::SparseBackend::klu};

void BM_Factorize(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  const grains::SparseBackend backend = kBackends[state.range(1)];
  const grains::System sys(prepared(k), contact(kCases[k]), integration());
  grains::StaticNetwork net = grains::static_network(sys);
  grains::remove_rattlers(net);
  const grains::Reduced red = grains::reduced(net);
  const Eigen::SparseMatrix<double> A = red.K.topLeftCorner(red.mg, red.mg);
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(red.mg);
  double bytes = 0.0, solve_s = 0.0, residual = 0.0;
  for (auto _ : state) {
    const auto heap = [] {  // (large blocks are mapped: hblkhd)
      const struct mallinfo2 mi = mallinfo2();
      return static_cast<double>(mi.uordblks + mi.hblkhd);
    };
    const double before = heap();
    grains::PermutedLU lu(backend);
    if (!lu.compute(A)) state.SkipWithError("factorization failed");
    bytes = heap() - before;
    const auto t0 = std::chrono::steady_clock::now();
    const Eigen::VectorXd x = lu.solve(b);
    solve_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    residual = (A * x - b).norm() / b.norm();
    benchmark::DoNotOptimize(x.data());
  }
  state.SetLabel(std::string(kCases[k].name) + " " + grains::to_string(backend));
  state.counters["unknowns"] = static_cast<double>(red.mg);
  state.counters["entries"] = static_cast<double>(A.nonZeros());
  state.counters["factor_MB"] = bytes / 1e6;
  state.counters["B_per_grain"] = bytes / static_cast<double>(kCases[k].n);
  state.counters["solve_ms"] = solve_s * 1e3;
  state.counters["residual"] = residual;
}

void BM_FirstSolve(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  const grains::SparseBackend backend = kBackends[state.range(1)];
  const grains::System sys(prepared(k), contact(kCases[k]), integration());
  const double dsigma[2] = {0.0, 0.002};
  for (auto _ : state) {
    grains::StaticSolver solver(backend);
    grains::StaticNetwork net = grains::static_network(sys);
    const grains::IncrementResult r = grains::static_increment(net, dsigma, 20, false, &solver);
    benchmark::DoNotOptimize(r.dq.data());
    state.counters["solves"] = r.iterations;
    state.counters["factorizations"] = static_cast<double>(solver.factorizations);
    state.counters["krylov"] = static_cast<double>(solver.krylov_iterations);
    state.counters["iterative"] = static_cast<double>(solver.iterative_solves);
  }
  state.SetLabel(std::string(kCases[k].name) + " " + grains::to_string(backend));
}

void BM_LoadStep(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  const grains::SparseBackend backend = kBackends[state.range(1)];
  const double dq = static_cast<double>(state.range(2)) * 1e-3;
  double solves = 0.0, parts = 0.0, steps = 0.0, factorizations = 0.0, krylov = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    auto sys = std::make_unique<grains::System>(prepared(k), contact(kCases[k]), integration());
    grains::StaticSolver solver(backend);
    const double dsigma[2] = {0.0, dq};
    state.ResumeTiming();
    const grains::IncrementResult r = grains::static_load_step(*sys, dsigma, {}, &solver);
    solves += r.iterations;
    parts += static_cast<double>(r.substeps);
    factorizations += static_cast<double>(solver.factorizations);
    krylov += static_cast<double>(solver.krylov_iterations);
    steps += 1.0;
  }
  state.SetLabel(std::string(kCases[k].name) + " " + grains::to_string(backend));
  state.counters["solves"] = solves / steps;
  state.counters["parts"] = parts / steps;
  state.counters["factorizations"] = factorizations / steps;
  state.counters["krylov"] = krylov / steps;
}

void cases(benchmark::internal::Benchmark* b) {
  for (int k = 0; k < 3; ++k) {
    for (int s = 0; s < 3; ++s) b->Args({k, s});
  }
}
void load_cases(benchmark::internal::Benchmark* b) {
  for (int k = 0; k < 3; ++k) {
    for (int s = 0; s < 3; ++s) {
      for (int dq : {2, 10}) b->Args({k, s, dq});
    }
  }
}

BENCHMARK(BM_Factorize)->Apply(cases)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_FirstSolve)->Apply(cases)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_LoadStep)->Apply(load_cases)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
