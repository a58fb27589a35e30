// Helpers shared by every test tier (docs/testing.md, "Helpers"): a temporary
// directory per test, whole files in and out, running the `grains` program or
// any shell command (exit code, stdout, stderr, optional timeout), and the path
// of the reference packing.
//
// Needs GRAINS_SOURCE_DIR (the source tree) and, for run_grains, GRAINS_BINARY
// (the program), both defined by tests/CMakeLists.txt.
#pragma once
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>

#include <gtest/gtest.h>

#ifndef GRAINS_SOURCE_DIR
#error "GRAINS_SOURCE_DIR must name the source tree (tests/CMakeLists.txt defines it)"
#endif

namespace grains::test {

// The reference packing (5600 disks, bench/data/README.md), a text sample.
inline constexpr const char* kBenchSample = GRAINS_SOURCE_DIR "/bench/data/dense_5600.txt";

// True if GRAINS_KEEP_TEST_DIRS is set to anything but "" or "0": temporary
// directories are then left in place (and their paths printed) for inspection.
inline bool keep_test_dirs() {
  const char* v = std::getenv("GRAINS_KEEP_TEST_DIRS");
  return v != nullptr && v[0] != '\0' && std::string_view(v) != "0";
}

// A fresh, unique directory under the system's temporary directory
// ($TMPDIR, else /tmp), created by the constructor and removed with
// everything in it by the destructor (unless keep_test_dirs()). Its name
// holds the label, the running test's name (if any) and the process id, so a
// kept one is easy to find: grains_test_<label>_<test>_<pid>_XXXXXX.
class TempDir {
 public:
  explicit TempDir(std::string_view label = "") {
    std::string name = "grains_test_";
    name += label.empty() ? std::string("dir") : sanitized(label);
    if (const auto* info = ::testing::UnitTest::GetInstance()->current_test_info()) {
      name += "_" + sanitized(info->name());
    }
    name += "_" + std::to_string(::getpid()) + "_XXXXXX";
    std::string templ = (std::filesystem::temp_directory_path() / name).string();
    if (::mkdtemp(templ.data()) == nullptr) {
      throw std::runtime_error("TempDir: cannot create " + templ + ": " + std::strerror(errno));
    }
    path_ = templ;
  }
  ~TempDir() {
    if (path_.empty()) return;
    if (keep_test_dirs()) {
      std::fprintf(stderr, "GRAINS_KEEP_TEST_DIRS: kept %s\n", path_.c_str());
      return;
    }
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }
  std::string string() const { return path_.string(); }
  std::filesystem::path operator/(const std::filesystem::path& p) const { return path_ / p; }
  operator const std::filesystem::path&() const { return path_; }  // NOLINT: a directory is a path

 private:
  static std::string sanitized(std::string_view s) {
    std::string out(s);
    for (char& c : out) {
      const bool plain = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                         c == '_' || c == '-';
      if (!plain) c = '_';
    }
    return out.substr(0, 80);
  }
  std::filesystem::path path_;
};

// The whole file as bytes; empty if it cannot be read.
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Writes content to p exactly (binary), replacing it; throws
// std::runtime_error if it cannot be written.
inline void write_file(const std::filesystem::path& p, std::string_view content) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(content.data(), static_cast<std::streamsize>(content.size()));
  out.close();
  if (!out) throw std::runtime_error("write_file: cannot write " + p.string());
}

// One word for /bin/sh: single-quoted, inner quotes escaped.
inline std::string shell_quote(std::string_view s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}

struct CommandResult {
  int code = -1;           // exit code; -1 if killed by a signal (or the timeout)
  int signal = 0;          // the signal that ended it, 0 if it exited
  bool timed_out = false;  // killed (SIGKILL, with its process group) at the timeout
  std::string out, err;    // everything it wrote to stdout and stderr
};

// Runs `/bin/sh -c command` in dir (the current directory if empty), stdin
// from /dev/null, stdout and stderr captured through pipes (no files left in
// dir). A timeout > 0 puts the command in a process group of its own that is
// killed, whole, when the time is up (timed_out). Note that a shell reports a
// command it ran that died of signal n as exit code 128 + n; prefix the last
// command with `exec` (as run_grains does) to see the signal itself.
inline CommandResult run_command(const std::string& command, const std::filesystem::path& dir = {},
                                 std::chrono::milliseconds timeout = std::chrono::milliseconds{0}) {
  CommandResult r;
  int out_pipe[2], err_pipe[2];
  if (::pipe2(out_pipe, O_CLOEXEC) != 0) throw std::runtime_error("run_command: pipe failed");
  if (::pipe2(err_pipe, O_CLOEXEC) != 0) {
    ::close(out_pipe[0]);
    ::close(out_pipe[1]);
    throw std::runtime_error("run_command: pipe failed");
  }
  // Everything the child needs is prepared before fork (only async-signal-safe
  // calls after it: the test process may have threads).
  const std::string directory = dir.string();
  const bool own_group = timeout.count() > 0;
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("run_command: fork failed");
  if (pid == 0) {
    if (own_group) ::setpgid(0, 0);
    const int null_in = ::open("/dev/null", O_RDONLY);
    if (null_in < 0 || ::dup2(null_in, 0) < 0 || ::dup2(out_pipe[1], 1) < 0 ||
        ::dup2(err_pipe[1], 2) < 0)
      ::_exit(126);
    if (!directory.empty() && ::chdir(directory.c_str()) != 0) ::_exit(126);
    ::execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  if (own_group) ::setpgid(pid, pid);  // also in the parent: no race with the kill below
  ::close(out_pipe[1]);
  ::close(err_pipe[1]);
  using Clock = std::chrono::steady_clock;
  const auto deadline = Clock::now() + timeout;
  pollfd fds[2] = {{out_pipe[0], POLLIN, 0}, {err_pipe[0], POLLIN, 0}};
  std::string* sinks[2] = {&r.out, &r.err};
  int open_fds = 2;
  Clock::time_point killed_at;
  auto kill_all = [&] {
    r.timed_out = true;
    killed_at = Clock::now();
    ::kill(-pid, SIGKILL);
    ::kill(pid, SIGKILL);
  };
  while (open_fds > 0) {
    int wait_ms = -1;
    if (own_group) {
      if (!r.timed_out && Clock::now() >= deadline) kill_all();
      // After the kill, what is left in the pipes is read for a few seconds at most
      // (a process that left the group could hold them open).
      if (r.timed_out && Clock::now() - killed_at > std::chrono::seconds(5)) break;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      wait_ms = r.timed_out ? 100 : static_cast<int>(std::clamp<long long>(left.count(), 1, 1000));
    }
    const int ready = ::poll(fds, 2, wait_ms);
    if (ready < 0 && errno != EINTR) break;
    if (ready <= 0) continue;
    for (int k = 0; k < 2; ++k) {
      if (fds[k].fd < 0 || (fds[k].revents & (POLLIN | POLLHUP | POLLERR)) == 0) continue;
      char buf[65536];
      const ssize_t n = ::read(fds[k].fd, buf, sizeof buf);
      if (n > 0) {
        sinks[k]->append(buf, static_cast<std::size_t>(n));
      } else if (n == 0 || errno != EINTR) {
        ::close(fds[k].fd);
        fds[k].fd = -1;
        --open_fds;
      }
    }
  }
  for (const pollfd& f : fds) {
    if (f.fd >= 0) ::close(f.fd);
  }
  int status = 0;
  while (true) {
    const pid_t w = ::waitpid(pid, &status, own_group && !r.timed_out ? WNOHANG : 0);
    if (w == pid) break;
    if (w < 0 && errno != EINTR) throw std::runtime_error("run_command: waitpid failed");
    if (w == 0) {  // the pipes are closed but it still runs
      if (Clock::now() >= deadline) {
        kill_all();
      } else {
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
    }
  }
  if (WIFEXITED(status)) {
    r.code = WEXITSTATUS(status);
  } else if (WIFSIGNALED(status)) {
    r.signal = WTERMSIG(status);
  }
  if (own_group) ::kill(-pid, SIGKILL);  // leftovers of the group, if any
  return r;
}

// The shell words that start the grains program (GRAINS_BINARY) with args.
inline std::string grains_command(const std::string& args) {
  return shell_quote(GRAINS_BINARY) + " " + args;
}

// Runs the grains program with args (shell words, e.g. "run study.toml --out
// out -q") in dir; exit code, signal, stdout and stderr as run_command.
inline CommandResult run_grains(const std::filesystem::path& dir, const std::string& args,
                                std::chrono::milliseconds timeout = std::chrono::milliseconds{0}) {
  return run_command("exec " + grains_command(args), dir, timeout);
}

}  // namespace grains::test
