// Helpers shared by the subcommands; see common.hpp.
#include "common.hpp"

#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <unistd.h>

#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <limits>

#include <fmt/format.h>

#include "grains/core/error.hpp"
#include "io/hdf5_sample.hpp"
#include "io/text_sample.hpp"

namespace fs = std::filesystem;

namespace grains::app {
namespace {
volatile std::sig_atomic_t g_signal = 0;
extern "C" void on_signal(int sig) { g_signal = sig; }
}  // namespace

SignalScope::SignalScope(bool restart) {
  g_signal = 0;
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = restart ? SA_RESTART : 0;
  sigaction(SIGINT, &sa, &old_int_);
  sigaction(SIGTERM, &sa, &old_term_);
}

SignalScope::~SignalScope() {
  sigaction(SIGINT, &old_int_, nullptr);
  sigaction(SIGTERM, &old_term_, nullptr);
}

int signal_received() { return g_signal; }

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Refuses to overwrite unless asked; creates the directory.
void prepare_output_dir(const fs::path& out, bool force) {
  if (fs::exists(out)) {
    if (!fs::is_directory(out)) throw ParameterError("--out " + out.string() + ": exists and is not a directory");
    if (!fs::is_empty(out)) {
      if (!force) {
        throw ParameterError("--out " + out.string() +
                             ": directory exists and is not empty (use --force to replace it)");
      }
      // --force replaces an earlier grains output, never an arbitrary directory.
      if (!fs::exists(out / "study.toml")) {
        throw ParameterError("--out " + out.string() +
                             ": not a grains output directory (no study.toml); --force only "
                             "replaces those, remove it yourself if that is what you want");
      }
      fs::remove_all(out);
    }
  }
  fs::create_directories(out);
}

void release_free_memory() {
#ifdef __GLIBC__
  malloc_trim(0);
#endif
}

void fix_mmap_threshold() {
#ifdef __GLIBC__
  if (std::getenv("MALLOC_MMAP_THRESHOLD_") == nullptr) mallopt(M_MMAP_THRESHOLD, kMmapThreshold);
#endif
}

std::string duration_text(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 60) return fmt::format("{:.0f}s", s);
  if (s < 3600) return fmt::format("{:.0f}m{:02.0f}s", std::floor(s / 60), std::fmod(s, 60));
  return fmt::format("{:.0f}h{:02.0f}m", std::floor(s / 3600), std::fmod(s / 60, 60));
}

double remaining_seconds(double elapsed, double fraction0, double fraction) {
  const double done = fraction - fraction0;
  if (!(done > 0.0) || !(fraction < 1.0) || !(elapsed >= 0.0)) return std::numeric_limits<double>::quiet_NaN();
  return elapsed * (1.0 - fraction) / done;
}

std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return text;
}

std::string run_python(const std::string& script, const std::vector<std::string>& args,
                       const std::filesystem::path& log_dir, bool& ok) {
  namespace fs = std::filesystem;
  const char* env = std::getenv("GRAINS_PYTHON_DIR");
  const fs::path path = fs::path(env ? env : GRAINS_PYTHON_DIR) / script;
  const char* python = fs::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
  const fs::path log = log_dir / fmt::format("{}.{}.log", script, ::getpid());
  std::string cmd;
  auto add = [&cmd](const std::string& a) {  // one shell word, single-quoted
    if (!cmd.empty()) cmd.push_back(' ');
    cmd.push_back('\'');
    for (char c : a) {
      if (c == '\'') {
        cmd.append("'\\''");
      } else {
        cmd.push_back(c);
      }
    }
    cmd.push_back('\'');
  };
  add(python);
  add(path.string());
  for (const std::string& a : args) add(a);
  cmd.append(" > ");
  add(log.string());
  cmd.append(" 2>&1");
  const int rc = std::system(cmd.c_str());
  std::ifstream in(log);
  std::string line, text;
  while (std::getline(in, line)) text += (text.empty() ? "" : ", ") + line;
  in.close();
  std::error_code ec;
  fs::remove(log, ec);
  ok = rc == 0;
  return ok ? text : fmt::format("{} ({})", text, cmd);
}

std::string run_plot_script(const std::string& script, const std::filesystem::path& dir, bool& ok) {
  return run_python(script, {dir.string()}, dir, ok);
}

}  // namespace grains::app
