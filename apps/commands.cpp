// Drivers of the subcommands: configuration -> library -> files.
#include "commands.hpp"

#include "common.hpp"
#include "snapshot.hpp"

#include <fmt/core.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "grains/analysis.hpp"
#include "grains/core/error.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/system.hpp"
#include "io/config.hpp"
#include "io/hdf5_sample.hpp"
#include "io/output.hpp"
#include "io/records.hpp"
#include "io/text_sample.hpp"

namespace fs = std::filesystem;

namespace grains::app {


int prepare(const PrepareOptions& o) {
  const io::Study study = o.study.empty() ? io::parse_study("", o.overrides, "default study")
                                          : io::load_study(o.study, o.overrides);
  if (study.sample.from.empty()) io::check_memory(study, static_cast<std::size_t>(study.sample.n));
  SampleState sample = io::study_sample(study);
  io::check_memory(study, sample.size());
  const PreparationParams pp = io::preparation_params(study);

  const fs::path out(o.out);
  prepare_output_dir(out, o.force);
  io::write_file_atomic(out / "study.toml", io::to_toml(study, GRAINS_VERSION));

  const bool walls = sample.walls;
  // The engine takes the sample's arrays as it goes (56-83 bytes per disk less at the peak).
  System sys(std::move(sample), io::contact_params(study, study.preparation.mu_prep),
             io::integration_params(study));
  release_free_memory();
  io::CsvWriter series(out / "series.csv", io::measurement_columns(walls));
  Progress progress(o.quiet);
  const auto t0 = Clock::now();
  const std::size_t n = sys.grains().size();
  if (!o.quiet) {
    std::fprintf(stderr, "%s", fmt::format("grains prepare: {} disks, dt = {}, {} thread(s), output {}\n", n,
                                           sys.dt(), sys.threads(), out.string()).c_str());
    const std::string note = io::cell_mass_note(study.integration.cell_mass_factor, n, walls);
    if (!note.empty()) std::fprintf(stderr, "grains prepare: %s\n", note.c_str());
  }
  std::uint64_t steps0 = sys.steps();
  PreparationResult res;
  std::string failure;
  // SIGINT or SIGTERM: the compression stops at its next check and the state
  // reached is written (as not in equilibrium: sample.failed.h5), nothing lost.
  const SignalScope signals(true);
  PreparationProgress prep_progress;
  try {
    res = prepare_isotropic(
        sys, pp,
        [&](const Measurements& m, bool) {
          series.row(io::measurement_row(m, walls));
          const double sec = seconds_since(t0);
          const double rate = sec > 0 ? static_cast<double>(n * (m.step - steps0)) / sec : 0.0;
          progress.update(fmt::format("prepare  step {:>9}  phi {:.4f}  p {:.4f}  fmax {:.2e}  {:.3g} p-steps/s",
                                      m.step, m.phi, m.p, m.fmax, rate));
        },
        prep_progress, [] { return signal_received() != 0; });
    if (res.interrupted) {
      failure = fmt::format("interrupted by signal {} after {} steps", signal_received(), res.steps);
      res.final = measure(sys, pp.pressure);
    }
  } catch (const SimulationError& e) {
    failure = e.what();
    res.final = measure(sys, pp.pressure);
    res.steps = sys.steps() - steps0;
  }
  progress.done();
  series.close();
  const double wall = seconds_since(t0);

  // A state that is not in equilibrium is kept under a name that says so,
  // and marked: a study refuses it as sample.from (io::load_sample).
  const bool good = failure.empty() && res.equilibrium;
  const fs::path sample_file = out / (good ? "sample.h5" : "sample.failed.h5");
  io::Attributes attrs = io::model_attributes(study, sys.dt());
  attrs[io::kEquilibriumAttribute] = std::int64_t{good ? 1 : 0};
  write_sample_h5(sample_file, sys, attrs);
  io::JsonObject summary;
  io::add_measurements(summary, res.final);
  summary.set("steps", res.steps)
      .set("wall_seconds", wall)
      .set("n", static_cast<std::int64_t>(n))
      .set("dt", sys.dt())
      .set("equilibrium", res.equilibrium)
      .set("seed", static_cast<std::int64_t>(study.sample.seed))
      .set("version", GRAINS_VERSION);
  if (!failure.empty()) summary.set("error", failure);
  io::write_file_atomic(out / "summary.json", summary.dump() + "\n");

  if (res.interrupted) {
    std::fprintf(stderr, "grains prepare: %s; the state reached (not in equilibrium) is in %s\n",
                 failure.c_str(), sample_file.string().c_str());
    return 130;
  }
  if (!failure.empty()) {
    std::fprintf(stderr, "grains prepare: %s\n", failure.c_str());
    return 3;
  }
  if (!res.equilibrium) {
    std::fprintf(stderr,
                 "grains prepare: no equilibrium after %llu steps (criterion %s: %s). Raise "
                 "preparation.max_steps or the tolerances. The last state is in %s.\n",
                 static_cast<unsigned long long>(res.steps),
                 std::string(to_name(pp.tol.criterion)).c_str(),
                 describe_equilibrium(res.final, pp.tol).c_str(), sample_file.string().c_str());
    return 3;
  }
  if (!o.quiet) {
    std::fprintf(stderr,
                 "grains prepare: equilibrium after %llu steps (%.1f s): phi = %.4f, z = %.3f, x0 = "
                 "%.3f, p = %.5f\n",
                 static_cast<unsigned long long>(res.steps), wall, res.final.phi, res.final.z,
                 res.final.x0, res.final.p);
  }
  return 0;
}

namespace {
// The engine's memory per disk, grouped (per-grain arrays, pair list,
// rebuild and re-sort buffers, the rest), and the process's peak resident set.
void report_memory(const System& sys, bool each) {
  const double n = static_cast<double>(sys.grains().size());
  double grain = 0.0, pairs = 0.0, rebuild = 0.0, other = 0.0;
  for (const System::MemoryUse& m : sys.memory_use()) {
    const std::string& s = m.name;
    const double b = static_cast<double>(m.bytes);
    if (s.starts_with("pairs.")) {
      pairs += b;
    } else if (s.starts_with("rebuild.") || s.starts_with("sort.")) {
      rebuild += b;
    } else if (s == "domains" || s == "blocks") {
      other += b;
    } else {
      grain += b;
    }
    if (each && m.bytes > 0) std::printf("  %-20s %8.1f B/disk\n", s.c_str(), b / n);
  }
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  const double peak = static_cast<double>(ru.ru_maxrss) * 1024.0;  // (kB on Linux)
  std::printf("memory: %.1f B/disk held by the engine (grains %.1f, pairs %.1f = %.2f per disk, "
              "rebuild and sort buffers %.1f, domains and blocks %.1f); peak resident set "
              "%.1f MB = %.1f B/disk\n",
              (grain + pairs + rebuild + other) / n, grain / n, pairs / n,
              static_cast<double>(sys.pairs().size()) / n, rebuild / n, other / n, peak / 1e6,
              peak / n);
}
}  // namespace

int bench(const BenchOptions& o) {
  // The workload of bench/data/README.md: K_N = K_T = 1e4, mu = 0.5, critical
  // damping, dt = 5e-4, axis 2 shortened at engineering rate 1e-4, axis 1 fixed.
  if (o.steps < 1) throw ParameterError("--steps = 0: must be >= 1");
  if (o.threads < 1) throw ParameterError("--threads = " + std::to_string(o.threads) + ": must be >= 1");
  const SampleState sample = io::load_sample(o.sample);
  // The workload's model, through the same mapping as a study (its values are
  // the workload's definition, not defaults: they stay if defaults change).
  const io::Study workload = io::parse_study(
      "[contact]\nkappa = 1e4\nkt_ratio = 1.0\nmu = 0.5\nzeta = 1.0\n[preparation]\npressure = 1.0\n",
      {}, "bench workload");
  const ContactParams c = io::contact_params(workload);
  IntegrationParams ip = io::integration_params(workload);
  ip.dt = 5e-4;
  ip.threads = o.threads;
  ip.skin = o.skin;
  if (o.domain_grains != 0) {
    check_range(IntegrationParams::kDomainGrains, o.domain_grains, "--domain-grains");
    ip.domain_grains = o.domain_grains;
  }
  double best = 0.0;
  for (int r = 0; r < o.repeat; ++r) {
    System sys(sample, c, ip);
    const double l2 = sys.cell().length[1];
    sys.cell().velocity[1] = -1e-4 * l2;  // L_2 = L_2^0 (1 - 1e-4 t)
    sys.compute_forces();
    const auto t0 = Clock::now();
    sys.run(o.steps);
    const double sec = seconds_since(t0);
    check_stable(sys);
    // p and the contact count from the engine's own state (measure() builds
    // the contact tables: memory the step does not need).
    const double p = 0.5 * (sys.stress().xx + sys.stress().yy);
    std::size_t contacts = 0;
    for (std::uint32_t i = 0; i + 1 < sys.pairs().start.size(); ++i) {
      for (std::size_t q = sys.pairs().start[i]; q < sys.pairs().start[i + 1]; ++q) {
        contacts += sys.touching(i, q);
      }
    }
    const double rate = static_cast<double>(sample.size() * o.steps) / sec;
    best = std::max(best, rate);
    std::printf("run %d: %llu steps of %zu disks in %.3f s, %d thread(s), %zu force domains, "
                "%llu rebuilds; final p (engine stress) = %.5f, contacts = %zu, L2 = %.6f\n",
                r + 1, static_cast<unsigned long long>(o.steps), sample.size(), sec, sys.threads(),
                sys.force_domains(),
                static_cast<unsigned long long>(sys.rebuilds()), p, contacts, sys.cell().length[1]);
    if (r + 1 == o.repeat) report_memory(sys, o.memory);
  }
  std::printf("particle_steps_per_second: %.6g\n", best);
  return 0;
}

}  // namespace grains::app
