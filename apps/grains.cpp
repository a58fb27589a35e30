// The `grains` command line: parses arguments, dispatches to a subcommand and
// turns exceptions into messages and exit codes (see commands.hpp).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <filesystem>

#include "commands.hpp"
#include "common.hpp"
#include "grains/core/error.hpp"
#include "io/output.hpp"

namespace {
constexpr const char* kNoPictures =
    "no pictures of the snapshots (snapshots/*.png) at the end; draw them later with grains render";
}  // namespace

int main(int argc, char** argv) {
  grains::app::fix_mmap_threshold();
  CLI::App app{"grains: discrete element simulation of dense granular materials"};
  app.set_version_flag("--version", std::string("grains ") + GRAINS_VERSION);
  app.require_subcommand(1);

  grains::app::PrepareOptions prep;
  auto* cmd_prep = app.add_subcommand(
      "prepare", "isotropic compression of a granular gas to equilibrium (docs/model.md §7a)");
  cmd_prep->add_option("study", prep.study, "study file (TOML); omitted: the built-in default study");
  cmd_prep->add_option("--out,-o", prep.out, "output directory")->required();
  cmd_prep->add_option("--set", prep.overrides, "override a study key: section.key=value (repeatable)");
  cmd_prep->add_flag("--force", prep.force, "replace an existing, non-empty output directory");
  cmd_prep->add_flag("--quiet,-q", prep.quiet, "no progress line");

  grains::app::RunOptions run;
  auto* cmd_run = app.add_subcommand(
      "run", "a whole study: preparation, then its [[stage]] tables (SRC, SIC, creep, perturb, static)");
  cmd_run->add_option("study", run.study,
                      "study file (TOML); omitted: the built-in default study, output in "
                      "results/default");
  cmd_run->add_option("--out,-o", run.out, "output directory (required with a study file)");
  cmd_run->add_option("--set", run.overrides,
                      "override a study key: section.key=value or stage.K.key=value (repeatable)");
  cmd_run->add_flag("--force", run.force, "replace an existing grains output directory");
  cmd_run->add_flag("--quiet,-q", run.quiet, "no progress line (log.txt still gets it)");
  cmd_run->add_flag("!--no-pictures", run.pictures, kNoPictures);
  cmd_run->add_option("--interrupt-after", run.interrupt_after,
                      "testing: stop as on SIGINT once the run reaches that step");
  cmd_run->add_option("--checkpoint-every", run.checkpoint_every,
                      "wall-clock seconds between periodic checkpoints")->default_val(600);

  grains::app::ResumeOptions resume;
  auto* cmd_resume = app.add_subcommand("resume", "continue an interrupted run from its checkpoint");
  cmd_resume->add_option("dir", resume.dir, "the run's output directory")->required();
  cmd_resume->add_flag("--quiet,-q", resume.quiet, "no progress line");
  cmd_resume->add_flag("!--no-pictures", resume.pictures, kNoPictures);
  cmd_resume->add_option("--interrupt-after", resume.interrupt_after,
                         "testing: stop as on SIGINT once the run reaches that step");
  cmd_resume->add_option("--checkpoint-every", resume.checkpoint_every,
                         "wall-clock seconds between periodic checkpoints")->default_val(600);

  grains::app::EnsembleOptions ens;
  auto* cmd_ens = app.add_subcommand(
      "ensemble", "independent samples of a study (seeds seed, seed + 1, ...), several at a time");
  cmd_ens->add_option("study", ens.study, "study file (TOML); omitted: the built-in default study");
  cmd_ens->add_option("--out,-o", ens.out, "output directory")->required();
  cmd_ens->add_option("--samples", ens.samples, "number of samples")->required();
  cmd_ens->add_option("--jobs", ens.jobs, "samples run at once (0: one per core)")->default_val(0);
  cmd_ens->add_option("--set", ens.overrides, "override a study key for every sample (repeatable)");
  cmd_ens->add_flag("--force", ens.force, "replace a directory holding another ensemble");
  cmd_ens->add_flag("--quiet,-q", ens.quiet, "no progress line");
  cmd_ens->add_flag("!--no-pictures", ens.pictures, kNoPictures);

  grains::app::AggregateOptions agg;
  auto* cmd_agg = app.add_subcommand("aggregate", "mean and r.m.s. deviation of an ensemble's samples");
  cmd_agg->add_option("dir", agg.dir, "the ensemble's output directory")->required();
  cmd_agg->add_option("--points", agg.points, "values of eps_2 on the common grid")->default_val(201);
  cmd_agg->add_flag("--quiet,-q", agg.quiet, "no message");

  grains::app::RenderCommandOptions rend;
  auto* cmd_render = app.add_subcommand(
      "render", "picture of a sample or snapshot: disks, force network, sliding contacts, rattlers");
  cmd_render->add_option("file", rend.file, "sample or snapshot file (.h5)")->required();
  cmd_render->add_option("--out,-o", rend.out,
                         "picture: .png, .svg or .pdf (default: the file's name with .png)");
  cmd_render->add_option("--color-by", rend.picture.color_by,
                         "force (the contacts by normal force), rotation (the disks by their "
                         "rotation angle), velocity (the disks by their speed) or none")
      ->default_val("force");
  cmd_render->add_flag("--no-contacts", [&rend](std::int64_t) { rend.picture.contacts = false; },
                       "disks only");
  cmd_render->add_option("--size", rend.picture.size,
                         "W or WxH in pixels (default 1000 wide, the height from the cell)");
  cmd_render->add_flag("--force", rend.force, "replace an existing picture");
  cmd_render->add_flag("--quiet,-q", rend.quiet, "no summary line");

  grains::app::BenchOptions bench;
  auto* cmd_bench = app.add_subcommand("bench", "throughput on a packing (the reference workload: bench/data/README.md)");
  cmd_bench->add_option("--sample", bench.sample, "packing (.txt: 'Lx Ly' then 'x y d' lines, or .h5)")->required();
  cmd_bench->add_option("--steps", bench.steps, "time steps")->default_val(20000);
  cmd_bench->add_option("--threads", bench.threads, "OpenMP threads")->default_val(1);
  cmd_bench->add_option("--repeat", bench.repeat, "runs; the best is reported")->default_val(1);
  cmd_bench->add_option("--skin", bench.skin, "Verlet skin")->default_val(0.1);
  cmd_bench->add_flag("--memory", bench.memory,
                      "print the bytes per disk of each of the engine's arrays");
  cmd_bench->add_option("--domain-grains", bench.domain_grains,
                        "grains per force domain (default: that of integration.domain_grains)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    if (*cmd_prep) return grains::app::prepare(prep);
    if (*cmd_run) return grains::app::run(run);
    if (*cmd_resume) return grains::app::resume(resume);
    if (*cmd_bench) return grains::app::bench(bench);
    if (*cmd_agg) return grains::app::aggregate(agg);
    if (*cmd_render) return grains::app::render(rend);
    if (*cmd_ens) {
      ens.program = std::filesystem::canonical("/proc/self/exe").string();
      return grains::app::ensemble(ens);
    }
  } catch (const grains::ParameterError& e) {
    std::fprintf(stderr, "grains: error: %s\n", e.what());
    return 2;
  } catch (const grains::io::IoError& e) {
    std::fprintf(stderr, "grains: error: %s\n", e.what());
    return 2;
  } catch (const grains::SimulationError& e) {
    std::fprintf(stderr, "grains: simulation failed: %s\n", e.what());
    return 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "grains: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
