// Helpers shared by the subcommands: output directories, signals, the terminal progress line, the Python scripts. (A study becomes
// library parameters through io/study_params.hpp.)
#pragma once
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "grains/params.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/sample.hpp"
#include "grains/system.hpp"
#include "io/config.hpp"
#include "io/hdf5_sample.hpp"
#include "io/study_params.hpp"

namespace grains::app {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0);

// A progress line on stderr, nothing when quiet. On a terminal, one line
// rewritten in place; otherwise (a log file, a
// pipe) the line as a new line at most once a minute, so that a long run
// written to a file still shows that it goes on.
class Progress {
 public:
  explicit Progress(bool quiet) : on_(!quiet), tty_(isatty(fileno(stderr)) != 0) {}
  void update(const std::string& line) {
    if (!on_) return;
    if (!tty_) {
      const auto now = std::chrono::steady_clock::now();
      if (printed_ && now - last_ < std::chrono::seconds(60)) return;
      std::fprintf(stderr, "%s\n", line.c_str());
      std::fflush(stderr);
      last_ = now;
      printed_ = true;
      return;
    }
    std::fprintf(stderr, "\r%-100s", line.c_str());
    std::fflush(stderr);
    dirty_ = true;
  }
  void done() {
    if (on_ && tty_ && dirty_) std::fprintf(stderr, "\n");
    dirty_ = false;
  }

 private:
  bool on_, tty_;
  bool dirty_ = false;
  bool printed_ = false;
  std::chrono::steady_clock::time_point last_{};
};

// SIGINT and SIGTERM recorded for the lifetime of a command (the handler only
// stores the signal number; the command polls signal_received()). With
// restart = false, blocking calls (waitpid, sleep) return early with EINTR, so
// a waiting loop sees the signal at once; with true they are restarted.
class SignalScope {
 public:
  explicit SignalScope(bool restart);
  ~SignalScope();
  SignalScope(const SignalScope&) = delete;
  SignalScope& operator=(const SignalScope&) = delete;

 private:
  struct sigaction old_int_ {}, old_term_ {};
};
// The last signal received inside a SignalScope (0: none).
int signal_received();

// Refuses to overwrite a non-empty directory unless force, and then only an
// earlier grains output (one with a study.toml); creates the directory.
void prepare_output_dir(const std::filesystem::path& out, bool force);

// Gives the heap's free pages back to the system (glibc's malloc_trim;
// nothing elsewhere). After a large sample has been loaded and handed to
// the engine, its freed arrays (below glibc's mmap threshold, which the
// first large free raises) would otherwise stay resident: about 70 MB at
// 10^6 disks on top of what comes next (docs/performance.md, "What a run
// holds besides the engine").
void release_free_memory();
// Every block of kMmapThreshold bytes or more from its own mapping, returned
// to the system when freed (glibc's M_MMAP_THRESHOLD, fixed; unless the
// environment sets MALLOC_MMAP_THRESHOLD_). glibc's default threshold
// rises, up to 32 MB, with the first large block freed, after which the
// engine's arrays of a 10^6-disk sample rebuilt at every neighbour-list
// build (pair list, carried histories, sort buffers: 4-27 MB) come from
// the heap and fragment it: an 8000-step run peaked at 398 B/disk against
// 347 with the threshold fixed (docs/performance.md, "A study of 10^6
// disks"). Called first in main.
inline constexpr int kMmapThreshold = 1 << 20;
void fix_mmap_threshold();

// A duration for a progress line: "42s", "3m07s", "2h31m"; "?" if not finite
// or negative.
std::string duration_text(double seconds);
// The time left to a fraction of 1 at the pace since a reference: elapsed
// seconds since the fraction was fraction0, now fraction. The reference is
// where this session started (a resumed stage starts at its checkpoint's
// fraction, not 0, so the stage's whole fraction over this session's time
// would promise the rest far too soon). NaN where the pace cannot be told:
// no progress since the reference (or a step back), or done.
double remaining_seconds(double elapsed, double fraction0, double fraction);

// The whole content of a file ("" if it cannot be read).
std::string read_file(const std::filesystem::path& path);

// Runs python/<script> DIR with Debian's /usr/bin/python3 (the directory of
// the scripts from GRAINS_PYTHON_DIR if set, else the source tree's): ok is
// its success; returns its output lines joined by ", " (the paths it wrote,
// or what went wrong, with the command).
std::string run_plot_script(const std::string& script, const std::filesystem::path& dir, bool& ok);
// The same with any arguments (each quoted for the shell); its output is
// collected in log_dir, then removed.
std::string run_python(const std::string& script, const std::vector<std::string>& args,
                       const std::filesystem::path& log_dir, bool& ok);

}  // namespace grains::app
