// The subcommands of the `grains` program. Each returns the process exit code:
// 0 success, 2 bad input (config, arguments, unreadable input files),
// 3 the simulation failed (unstable, or no equilibrium within max_steps),
// 1 any other error (e.g. an output file could not be written).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "io/config.hpp"
#include "render.hpp"

namespace grains::app {

struct PrepareOptions {
  std::string study;                  // empty: built-in default study
  std::string out;
  std::vector<std::string> overrides;  // --set key=value
  bool force = false;                  // replace an existing output directory
  bool quiet = false;
};
int prepare(const PrepareOptions& o);

struct BenchOptions {
  std::string sample;
  std::uint64_t steps = 20000;
  int threads = 1;
  int repeat = 1;
  double skin = 0.1;
  int domain_grains = 0;  // 0: the default of integration.domain_grains
  bool memory = false;    // print what each of the System's arrays holds
};
int bench(const BenchOptions& o);

struct RunOptions {
  std::string study;                   // empty: the built-in default study
  std::string out;                     // empty (default study only): results/default
  std::vector<std::string> overrides;  // --set key=value
  bool force = false;
  bool quiet = false;
  std::uint64_t interrupt_after = 0;   // testing: behave as if interrupted at that step
  double checkpoint_every = 600.0;     // wall seconds between periodic checkpoints
  bool pictures = true;                // false (--no-pictures): no snapshots/*.png at the end
};
int run(const RunOptions& o);
// The same with the study given, already checked (load_run_study, or a
// grains.Study of the Python module; o.study and o.overrides unused;
// is_default: the built-in default study, whose output may be replaced
// without force).
int run_study(io::Study study, bool is_default, const RunOptions& o);

// The study of `grains run` (a file, or the built-in default when file is
// empty) with the overrides, every key and stage checked (ParameterError).
io::Study load_run_study(const std::string& file, const std::vector<std::string>& overrides);

// `grains ensemble`: samples of one study with seeds seed, seed + 1, ...,
// each run by a child `grains run` into out/samples/<id>/ (at most jobs at a
// time); a second call with the same study resumes (finished samples kept,
// interrupted ones resumed, failed ones listed). See docs/ensembles.md.
struct EnsembleOptions {
  std::string study;                   // empty: the built-in default study
  std::string out;
  std::vector<std::string> overrides;  // --set key=value, for every sample
  std::uint64_t samples = 1;
  int jobs = 0;                        // 0: one per core
  bool force = false;                  // replace another ensemble's directory
  bool quiet = false;
  bool pictures = true;                // false: the samples run with --no-pictures
  std::string program;                 // the grains executable (argv[0] resolved)
};
int ensemble(const EnsembleOptions& o);

// `grains aggregate DIR`: per stage (SRC: series.csv; SIC, static:
// states.csv) the mean and r.m.s. deviation across the ensemble's finished
// samples of q, eps_v, z, x_s, e_c, f_2 on `points` values of eps_2 spanning
// the range every sample covers, in DIR/aggregate/stage<k>_<kind>.csv.
struct AggregateOptions {
  std::string dir;
  int points = 201;
  bool quiet = false;
};
int aggregate(const AggregateOptions& o);

struct RenderCommandOptions {
  std::string file;     // sample or snapshot (.h5)
  std::string out;      // picture (.png, .svg, .pdf); empty: the file's name with .png
  RenderOptions picture;
  bool force = false;   // replace an existing picture
  bool quiet = false;
};
int render(const RenderCommandOptions& o);

struct ResumeOptions {
  std::string dir;
  bool quiet = false;
  std::uint64_t interrupt_after = 0;
  double checkpoint_every = 600.0;
  bool pictures = true;
};
int resume(const ResumeOptions& o);

}  // namespace grains::app
