// Helpers of the regression tests: reading the files a run wrote, running the
// program.
#pragma once
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace grains::test {

// The whole file as bytes; empty if it cannot be read.
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

struct CommandResult {
  int code = -1;  // exit code (-1: killed by a signal)
  std::string out, err;
};

// Runs the grains program (GRAINS_BINARY) with args, a shell command line, in
// dir; stdout and stderr go through files there, removed afterwards.
inline CommandResult run_grains(const std::filesystem::path& dir, const std::string& args) {
  const std::string cmd = "cd '" + dir.string() + "' && '" + GRAINS_BINARY + "' " + args +
                          " > grains_stdout.txt 2> grains_stderr.txt";
  const int status = std::system(cmd.c_str());
  CommandResult r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = slurp(dir / "grains_stdout.txt");
  r.err = slurp(dir / "grains_stderr.txt");
  std::error_code ec;
  std::filesystem::remove(dir / "grains_stdout.txt", ec);
  std::filesystem::remove(dir / "grains_stderr.txt", ec);
  return r;
}

}  // namespace grains::test
