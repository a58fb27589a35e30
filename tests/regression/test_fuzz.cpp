// Fuzz test of the readers of user files (docs/testing.md, "Fuzz"): thousands
// of seeded random mutations of valid study files, text samples and HDF5
// samples (bytes flipped, lines cut or repeated, files truncated, values
// swapped for strings, NaN, infinities, 1e308, -1, huge integers, keys and
// sections duplicated; HDF5 datasets of the wrong shape or type, with NaN or
// out-of-range values, attributes changed) are read
//  - in-process, through the library entry points `grains` uses
//    (io::parse_study + validation of every stage, io::read_text_sample,
//    io::read_sample_h5): each must either succeed or throw the documented
//    error (ParameterError / io::ConfigError for studies, io::IoError naming
//    the file for samples) with a message; never another exception, a crash
//    or a hang. The cases run in forked children (a crash or a hang is caught
//    and reported with its case, the child's address space is capped);
//  - a few hundred through the program (`grains prepare`, `grains run`,
//    `grains bench`, `grains render`): exit code 0 or 2 (bench: 3 for a
//    sample that reads but whose step fails), a message on stderr with 2 (the
//    in-process reader's one when it rejected the input), no signal, no hang,
//    no partial output.
// Seeded: GRAINS_FUZZ_SEED=<n> changes the seed, GRAINS_FUZZ_CASE=<k> runs
// only case k of each family, GRAINS_KEEP_TEST_DIRS=1 keeps the mutated files.
// A failure prints the seed, the case, the mutation and the input.
#include <cxxabi.h>
#include <gtest/gtest.h>
#include <hdf5.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <csignal>
#include <cstdio>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <typeinfo>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "common/test_helpers.hpp"
#include "grains/core/error.hpp"
#include "grains/sample.hpp"
#include "io/config.hpp"
#include "io/hdf5_sample.hpp"
#include "io/study_params.hpp"
#include "io/text_sample.hpp"

namespace grains {
namespace {
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using namespace std::string_literals;

// ---------------------------------------------------------------------------
// Seeds and cases

constexpr std::uint64_t kDefaultSeed = 20261215;

std::uint64_t master_seed() {
  const char* v = std::getenv("GRAINS_FUZZ_SEED");
  return v != nullptr && *v != '\0' ? std::strtoull(v, nullptr, 0) : kDefaultSeed;
}

// The cases of a family: all of [0, count), or the one of GRAINS_FUZZ_CASE.
std::vector<std::size_t> cases_of(std::size_t count) {
  std::vector<std::size_t> out;
  if (const char* v = std::getenv("GRAINS_FUZZ_CASE"); v != nullptr && *v != '\0') {
    const std::size_t k = std::strtoull(v, nullptr, 10);
    if (k < count) out.push_back(k);
    return out;
  }
  for (std::size_t k = 0; k < count; ++k) out.push_back(k);
  return out;
}

std::uint64_t splitmix(std::uint64_t& s) {
  std::uint64_t z = (s += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// A small generator with a fixed algorithm (std distributions differ between
// libraries): the same seed gives the same mutations everywhere.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : s_(seed) {}
  std::uint64_t next() { return splitmix(s_); }
  std::size_t below(std::size_t n) { return n == 0 ? 0 : static_cast<std::size_t>(next() % n); }
  bool chance(double p) { return static_cast<double>(next() >> 11) * 0x1p-53 < p; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * static_cast<double>(next() >> 11) * 0x1p-53; }
  template <class T>
  const T& pick(const std::vector<T>& v) { return v[below(v.size())]; }

 private:
  std::uint64_t s_;
};

enum class Family : std::uint64_t { study = 1, text = 2, hdf5 = 3, program = 4 };

std::uint64_t case_seed(Family f, std::size_t k) {
  std::uint64_t s = master_seed() ^ (static_cast<std::uint64_t>(f) << 56);
  splitmix(s);
  s ^= 0xD1B54A32D192ED03ULL * (static_cast<std::uint64_t>(k) + 1);
  return splitmix(s);
}

std::string replay_hint(const char* test, std::size_t k) {
  return fmt::format("replay: GRAINS_FUZZ_SEED={} GRAINS_FUZZ_CASE={} GRAINS_KEEP_TEST_DIRS=1 "
                     "regression_tests --gtest_filter=Fuzz.{}",
                     master_seed(), k, test);
}

// Printable excerpt of an input: control bytes escaped, at most max bytes
// (around `at` if given).
std::string excerpt(std::string_view s, std::size_t max = 3000, std::size_t at = 0) {
  std::size_t begin = 0;
  if (s.size() > max) begin = at > max / 2 ? std::min(at - max / 2, s.size() - max) : 0;
  std::string out = begin > 0 ? fmt::format("[... {} bytes]\n", begin) : "";
  for (std::size_t i = begin; i < s.size() && i < begin + max; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c == '\n' || c == '\t' || (c >= 0x20 && c < 0x7f)) {
      out += static_cast<char>(c);
    } else {
      out += fmt::format("\\x{:02x}", c);
    }
  }
  if (begin + max < s.size()) out += fmt::format("\n[... {} more bytes]", s.size() - begin - max);
  return out;
}

std::string type_name(const std::exception& e) {
  int status = 0;
  std::unique_ptr<char, void (*)(void*)> name(abi::__cxa_demangle(typeid(e).name(), nullptr, nullptr, &status),
                                             std::free);
  return status == 0 && name ? name.get() : typeid(e).name();
}

// The part of a message that survives printing with %s.
std::string printable_prefix(const std::string& s) { return s.substr(0, s.find('\0')); }

// ---------------------------------------------------------------------------
// Sandbox: cases in forked children, so that a crash or a hang is a reported
// failure of one case instead of the end of the test.

struct Verdict {
  bool passed = false;  // the case behaved as documented
  // passed: kAccepted, kSkipped or the reader's error message (program
  // cases: the command and its exit code); else what went wrong.
  std::string text;
};

constexpr const char* kAccepted = "accepted";
constexpr const char* kSkipped = "edit not applicable";

void write_all(int fd, const std::string& s) {
  std::size_t done = 0;
  while (done < s.size()) {
    const ssize_t n = ::write(fd, s.data() + done, s.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) ::_exit(90);
    done += static_cast<std::size_t>(n);
  }
}

// Runs fn(cases[i]) for every i in forked children (one after the other, a
// new child after a crash or hang), each case given `per_case` of wall time.
// Record framing on the pipe: "B <i>\n" when case i begins, then "E <i> <passed>
// <bytes>\n<text>" when it ends.
std::vector<Verdict> sandboxed(const std::vector<std::size_t>& cases,
                               const std::function<Verdict(std::size_t)>& fn,
                               std::chrono::seconds per_case = 20s) {
  // The children's address space: what the process has now (threads of
  // earlier tests reserve a lot) plus 2 GiB.
  std::uint64_t pages = 0;
  std::ifstream("/proc/self/statm") >> pages;
  const rlim_t limit = static_cast<rlim_t>(pages * static_cast<std::uint64_t>(::sysconf(_SC_PAGESIZE))) +
                       (rlim_t{2} << 30);
  std::vector<Verdict> out(cases.size());
  std::vector<bool> done(cases.size(), false);
  std::size_t next = 0;
  while (next < cases.size()) {
    int p[2];
    if (::pipe(p) != 0) throw std::runtime_error("pipe failed");
    std::fflush(nullptr);
    const pid_t pid = ::fork();
    if (pid < 0) throw std::runtime_error("fork failed");
    if (pid == 0) {
      ::close(p[0]);
      // A reader that allocates without bound must fail, not take the machine.
      const rlimit as{limit, limit};
      ::setrlimit(RLIMIT_AS, &as);
      for (std::size_t i = next; i < cases.size(); ++i) {
        write_all(p[1], fmt::format("B {}\n", i));
        Verdict v;
        try {
          v = fn(cases[i]);
        } catch (const std::exception& e) {
          v = {false, fmt::format("the test's own code threw {}: {}", type_name(e), e.what())};
        } catch (...) {
          v = {false, "the test's own code threw a non-standard exception"};
        }
        write_all(p[1], fmt::format("E {} {} {}\n", i, v.passed ? 1 : 0, v.text.size()) + v.text);
      }
      ::close(p[1]);
      ::_exit(0);
    }
    ::close(p[1]);
    std::string buf;
    std::optional<std::size_t> running;
    bool hung = false;
    while (true) {
      pollfd fd{p[0], POLLIN, 0};
      const int ready = ::poll(&fd, 1, static_cast<int>(per_case.count() * 1000));
      if (ready == 0) {
        hung = true;
        ::kill(pid, SIGKILL);
        break;
      }
      if (ready < 0) {
        if (errno == EINTR) continue;
        break;
      }
      char chunk[65536];
      const ssize_t n = ::read(p[0], chunk, sizeof chunk);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;
      buf.append(chunk, static_cast<std::size_t>(n));
      // Parse complete records.
      while (true) {
        const auto eol = buf.find('\n');
        if (eol == std::string::npos) break;
        std::size_t i = 0, bytes = 0;
        int passed = 0;
        if (buf[0] == 'B') {
          i = std::strtoull(buf.c_str() + 2, nullptr, 10);
          running = i;
          buf.erase(0, eol + 1);
          continue;
        }
        if (std::sscanf(buf.c_str(), "E %zu %d %zu", &i, &passed, &bytes) != 3)
          throw std::runtime_error("sandbox: bad record " + buf.substr(0, eol));
        if (buf.size() < eol + 1 + bytes) break;  // text not complete yet
        out[i] = {passed == 1, buf.substr(eol + 1, bytes)};
        done[i] = true;
        running.reset();
        next = i + 1;
        buf.erase(0, eol + 1 + bytes);
      }
    }
    ::close(p[0]);
    int status = 0;
    ::waitpid(pid, &status, 0);
    if (running) {
      const std::size_t i = *running;
      std::string why;
      if (hung) {
        why = fmt::format("no result within {} s (a hang)", per_case.count());
      } else if (WIFSIGNALED(status)) {
        why = fmt::format("crashed: signal {} ({})", WTERMSIG(status), ::strsignal(WTERMSIG(status)));
      } else {
        why = fmt::format("the process ended (exit code {}) inside the case",
                          WIFEXITED(status) ? WEXITSTATUS(status) : -1);
      }
      out[i] = {false, why};
      done[i] = true;
      next = i + 1;
    } else if (next < cases.size() && !done[next]) {
      // The child ended between cases without finishing: should not happen.
      out[next] = {false, "the sandbox child ended without running the case"};
      done[next] = true;
      ++next;
    }
  }
  return out;
}

// ---------------------------------------------------------------------------
// Text mutations (study files and text samples)

struct Mutant {
  std::string bytes;  // the file's content
  std::string how;    // what was done to the base, for the failure message
  std::size_t where = 0;  // a byte offset near the mutation, for the excerpt
  // HDF5 cases: an edit with the HDF5 C API on the written file; false if it did not apply.
  std::function<bool(const fs::path&)> edit;
  std::string ext = ".txt";
};

std::vector<std::size_t> line_starts(const std::string& s) {
  std::vector<std::size_t> starts{0};
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '\n' && i + 1 < s.size()) starts.push_back(i + 1);
  }
  return starts;
}

// [begin, end) of line k, end at its '\n' (excluded) or the end of the text.
std::pair<std::size_t, std::size_t> line_range(const std::string& s, std::size_t begin) {
  const auto eol = s.find('\n', begin);
  return {begin, eol == std::string::npos ? s.size() : eol};
}

const std::vector<std::string> kOddBytes = {"\0"s, "\xff", "\x80", "\"", "'", "[", "]", "=", "\n", "\r",
                                            "#", ".", ",", "\\", "{", "}", " ", "\t", "e", "-", "+",
                                            "0", "9", "\xc3\xa9", "\xef\xbb\xbf"};

void mutate_bytes(std::string& s, Rng& r, Mutant& m) {
  const std::size_t times = 1 + r.below(4);
  for (std::size_t t = 0; t < times && !s.empty(); ++t) {
    const std::size_t pos = r.below(s.size());
    m.where = pos;
    switch (r.below(4)) {
      case 0: {
        const int bit = static_cast<int>(r.below(8));
        s[pos] = static_cast<char>(s[pos] ^ (1 << bit));
        m.how += fmt::format("bit {} of byte {} flipped; ", bit, pos);
        break;
      }
      case 1: {
        const std::string& b = r.pick(kOddBytes);
        s.replace(pos, 1, b);
        m.how += fmt::format("byte {} replaced by '{}'; ", pos, excerpt(b));
        break;
      }
      case 2: {
        const std::string& b = r.pick(kOddBytes);
        s.insert(pos, b);
        m.how += fmt::format("'{}' inserted at byte {}; ", excerpt(b), pos);
        break;
      }
      default:
        s.erase(pos, 1 + r.below(3));
        m.how += fmt::format("bytes deleted at {}; ", pos);
    }
  }
}

void mutate_lines(std::string& s, Rng& r, Mutant& m) {
  const auto starts = line_starts(s);
  const std::size_t k = r.below(starts.size());
  const auto [b, e] = line_range(s, starts[k]);
  m.where = b;
  switch (r.below(6)) {
    case 0:
      s.erase(b, std::min(e + 1, s.size()) - b);
      m.how += fmt::format("line {} deleted; ", k + 1);
      break;
    case 1: {
      const std::size_t cut = b + r.below(e - b + 1);
      s.erase(cut, e - cut);
      m.how += fmt::format("line {} cut after {} bytes; ", k + 1, cut - b);
      break;
    }
    case 2: {
      const std::string line = s.substr(b, e - b) + "\n";
      const std::size_t at = starts[r.below(starts.size())];
      s.insert(at, line);
      m.how += fmt::format("line {} repeated before byte {}; ", k + 1, at);
      break;
    }
    case 3: {
      const std::size_t k2 = r.below(starts.size());
      const auto [b2, e2] = line_range(s, starts[k2]);
      if (b2 == b) break;
      const std::string l1 = s.substr(b, e - b), l2 = s.substr(b2, e2 - b2);
      if (b < b2) {
        s.replace(b2, e2 - b2, l1);
        s.replace(b, e - b, l2);
      } else {
        s.replace(b, e - b, l2);
        s.replace(b2, e2 - b2, l1);
      }
      m.how += fmt::format("lines {} and {} swapped; ", k + 1, k2 + 1);
      break;
    }
    case 4:
      if (e < s.size()) {
        s.erase(e, 1);
        m.how += fmt::format("lines {} and {} joined; ", k + 1, k + 2);
      }
      break;
    default:
      s.insert(b, "\r\n\n  \t\n");
      m.how += fmt::format("blank lines inserted before line {}; ", k + 1);
  }
}

void truncate_text(std::string& s, Rng& r, Mutant& m) {
  const std::size_t at = r.below(s.size() + 1);
  s.resize(at);
  m.where = at;
  m.how += fmt::format("truncated to {} bytes; ", at);
}

// ---------------------------------------------------------------------------
// Study files

const std::vector<std::string> kStudyValues = {
    "\"text\"", "\"\"", "nan", "-nan", "+nan", "inf", "-inf", "+inf", "1e308", "-1e308",
    "1.7976931348623157e308", "1e309", "-1e309", "1e-320", "5e-324", "-1", "0", "-0.0", "1", "2",
    "0.5", "1.5", "-0.5", "9223372036854775807", "-9223372036854775808", "9223372036854775808",
    "99999999999999999999", "0x7fffffffffffffff", "0b1", "0o7", "1_000", "true", "false", "[]",
    "[nan]", "[inf]", "[1e308, 1e309]", "[0.01, 0.005]", "[0.01, 0.01]", "[-1]", "[1, \"a\"]",
    "[[1]]", "{}", "{ a = 1 }", "1979-05-27T07:32:00Z", "07:32:00", "'literal'",
    "\"\"\"multi\nline\"\"\"", "\"x.h5\"", "\"x.txt\"", "\"/nonexistent/x.h5\"", "\"a.csv\"",
    "\"walls\"", "\"periodic\"", "\"contact_point\"", "\"radius\"", "\"src\"", "\"sic\"", "\"creep\"",
    "\"perturb\"", "\"static\"", "\"nominal\"", "\"cauchy\"", "\"events\"", "\"iterate\"",
    "\"\\u0000\"", "\"\\u00e9\"", "\"tab\\there\"", "\"" + std::string(5000, 'a') + "\"", "1e9",
    "1e12", "1000000000001", "100000001", "1e6", "1e-300", "100", "101", "1024", "1025", "63",
    "1000000", "1000001"};

// Every key and kind, for keys added at random (valid names in the wrong place too).
const std::vector<std::string> kSections = {"sample", "contact", "integration", "cell", "preparation"};
const std::vector<std::string> kKeys = {
    "n", "seed", "from", "boundary", "kappa", "kt_ratio", "mu", "zeta", "lever_arm", "wall_mu",
    "dt_factor", "threads", "skin", "domain_grains", "mass_factor", "wall_mass_factor", "phi_gas",
    "pressure", "tol_force", "tol_torque", "tol_stress", "max_steps", "check_every", "record_every",
    "kind", "max_steps_per_state", "gamma", "eps2_max", "creep_at", "resume_after_creep",
    "snapshot_at", "dq", "q_max", "q_min", "stress_measure", "max_strain_per_state",
    "snapshot_every", "max_status_iterations", "max_events", "require_positive", "status_changes",
    "f0", "repeats", "kapa", "N", "", "stage", "sample"};

// Every key written (to_toml) and five stages, one of each kind.
std::string full_study() {
  const io::Study s = io::parse_study(R"([sample]
n = 300
seed = 9
[contact]
lever_arm = "contact_point"
[[stage]]
kind = "src"
gamma = 2e-3
eps2_max = 0.01
creep_at = [0.002, 0.004]
snapshot_at = [0.001]
resume_after_creep = false
[[stage]]
kind = "sic"
dq = -0.05
q_min = -0.2
stress_measure = "nominal"
snapshot_every = 2
[[stage]]
kind = "creep"
[[stage]]
kind = "perturb"
f0 = 1e-3
repeats = 3
seed = 5
[[stage]]
kind = "static"
dq = 0.01
q_max = 0.3
status_changes = "events"
require_positive = true
max_events = 50
)");
  return io::to_toml(s, "fuzz");
}

const std::vector<std::string>& base_studies() {
  static const std::vector<std::string> bases = {
      full_study(),
      "# a small study\n[sample]\nn = 150\nseed = 3\n[contact]\nkappa = 1e4\nmu = 0.5\n"
      "[integration]\nthreads = 1\n[preparation]\nmu = 0.15\nrecord_every = 1000\n",
      "[sample]\nn = 120\nseed = 4\n[integration]\nthreads = 2\n[preparation]\nrecord_every = 1000\n"
      "[[stage]]\nkind = \"sic\"\ndq = 0.1\nq_max = 0.2\nsnapshot_every = 1\n"
      "[[stage]]\nkind = \"src\"\ngamma = 2e-3\neps2_max = 0.003\nrecord_every = 400\n"
      "creep_at = [0.002]\nsnapshot_at = [0.0015]\n"
      "[[stage]]\nkind = \"perturb\"\nf0 = 2.5e-3\nrepeats = 2\n",
      "[sample]\nn = 100\nseed = 2\nboundary = \"walls\"\n[contact]\nmu = 0.3\nwall_mu = 0.1\n"
      "[cell]\nwall_mass_factor = 0.2\n[preparation]\nmu = 0.0\nrecord_every = 1000\n"
      "[[stage]]\nkind = \"sic\"\ndq = 0.1\nq_max = 0.2\n",
      "[sample]\nfrom = \"prep/sample.h5\"\n[integration]\nthreads = 1\ndomain_grains = 64\n"
      "[[stage]]\nkind = \"static\"\ndq = 0.05\nq_max = 20\n",
  };
  return bases;
}

// A value that may well be valid: the old one scaled or written another way.
std::string plausible_value(const std::string& old, Rng& r) {
  char* end = nullptr;
  const double v = std::strtod(old.c_str(), &end);
  if (end == old.c_str() || (*end != '\0' && *end != ' ')) return old;  // a string, a list: as it is
  const bool integer = old.find_first_of(".eE") == std::string::npos;
  switch (r.below(5)) {
    case 0: return integer ? fmt::format("{}", static_cast<long long>(v) + 1) : fmt::format("{}", v * 2);
    case 1: return integer ? fmt::format("{}", static_cast<long long>(v) * 2) : fmt::format("{}", v / 3);
    case 2: return integer ? fmt::format("+{}", static_cast<long long>(v)) : fmt::format("{:e}", v);
    case 3: return integer ? fmt::format("{}", static_cast<long long>(v) / 2) : fmt::format("{:.17g}", v * 1.000001);
    default: return integer ? fmt::format("{}.0", static_cast<long long>(v)) : fmt::format("{:.3f}", v);
  }
}

// Replaces the value of a random `key = value` line.
void replace_study_value(std::string& s, Rng& r, Mutant& m) {
  std::vector<std::size_t> assignments;
  for (std::size_t b : line_starts(s)) {
    const auto [lb, le] = line_range(s, b);
    const std::string_view line(s.data() + lb, le - lb);
    const auto eq = line.find(" = ");
    if (eq != std::string_view::npos && line.find('#') > eq) assignments.push_back(b);
  }
  if (assignments.empty()) return mutate_bytes(s, r, m);
  const std::size_t b = r.pick(assignments);
  const auto [lb, le] = line_range(s, b);
  const std::size_t eq = s.find(" = ", lb);
  auto old_end = s.find('#', eq);
  old_end = std::min(old_end == std::string::npos ? le : old_end, le);
  const std::string old = s.substr(eq + 3, old_end - eq - 3);
  const std::string v = r.chance(0.35) ? plausible_value(old, r) : r.pick(kStudyValues);
  m.how += fmt::format("'{}' set to {}; ", s.substr(lb, eq - lb), excerpt(v, 60));
  m.where = lb;
  s.replace(eq + 3, le - eq - 3, v);
}

void mutate_study_structure(std::string& s, Rng& r, Mutant& m) {
  const auto starts = line_starts(s);
  const std::size_t at = starts[r.below(starts.size())];
  m.where = at;
  std::string insert;
  switch (r.below(7)) {
    case 0:
      insert = fmt::format("[{}]\n", r.pick(kSections));
      break;  // a section again (or first)
    case 1:
      insert = fmt::format("{} = {}\n", r.pick(kKeys), r.pick(kStudyValues));
      break;  // a key anywhere (duplicate, unknown, wrong place)
    case 2:
      insert = fmt::format("[[stage]]\nkind = {}\n{} = {}\n", r.pick(kStudyValues), r.pick(kKeys),
                           r.pick(kStudyValues));
      break;
    case 3:
      insert = r.chance(0.5) ? "stage = 3\n" : "[stage]\nkind = \"src\"\n";
      break;
    case 4:
      insert = fmt::format("[{}.{}]\n", r.pick(kSections), r.pick(kKeys));
      break;  // a sub-table
    case 5:
      insert = fmt::format("{}.{} = {}\n", r.pick(kSections), r.pick(kKeys), r.pick(kStudyValues));
      break;  // a dotted key
    default:
      insert = fmt::format("[[{}]]\n", r.pick(kSections));
  }
  m.how += fmt::format("'{}' inserted at byte {}; ", excerpt(insert, 80), at);
  s.insert(at, insert);
}

std::vector<std::string> random_overrides(Rng& r) {
  std::vector<std::string> out;
  const std::size_t count = r.chance(0.8) ? 0 : 1 + r.below(2);
  for (std::size_t k = 0; k < count; ++k) {
    switch (r.below(4)) {
      case 0:
        out.push_back(fmt::format("{}.{}={}", r.pick(kSections), r.pick(kKeys), r.pick(kStudyValues)));
        break;
      case 1:
        out.push_back(fmt::format("stage.{}.{}={}", r.below(7), r.pick(kKeys), r.pick(kStudyValues)));
        break;
      case 2:
        out.push_back(r.pick(std::vector<std::string>{"=", "a", "a.b", ".=1", "stage.=1", "stage.x.dq=1",
                                                      "stage.1=1", "stage.-1.dq=1", "sample.n",
                                                      " sample.n = 5 ", "sample..n=3", "stage.1.kind="}));
        break;
      default:
        out.push_back(fmt::format("{}.{}={}", r.pick(kSections), r.pick(kKeys),
                                  r.pick(std::vector<std::string>{"foo", "1e", "[", "\"", "nan", "x.h5",
                                                                  "1 2", "inf", "-", ""})));
    }
  }
  return out;
}

struct StudyCase {
  Mutant m;
  std::vector<std::string> overrides;
};

StudyCase make_study_case(std::uint64_t seed) {
  Rng r(seed);
  StudyCase c;
  const std::size_t base = r.below(base_studies().size());
  c.m.bytes = base_studies()[base];
  c.m.ext = ".toml";
  c.m.how = fmt::format("study base {}: ", base);
  const std::size_t times = 1 + r.below(3);
  for (std::size_t t = 0; t < times; ++t) {
    const std::size_t kind = r.below(100);
    if (kind < 40) {
      replace_study_value(c.m.bytes, r, c.m);
    } else if (kind < 55) {
      mutate_bytes(c.m.bytes, r, c.m);
    } else if (kind < 75) {
      mutate_lines(c.m.bytes, r, c.m);
    } else if (kind < 80) {
      truncate_text(c.m.bytes, r, c.m);
    } else {
      mutate_study_structure(c.m.bytes, r, c.m);
    }
  }
  c.overrides = random_overrides(r);
  for (const auto& o : c.overrides) c.m.how += fmt::format("--set '{}'; ", excerpt(o, 80));
  return c;
}

// What `grains run` checks before it starts: the study (parse_study) and each
// stage. Returns the error message, "" if the study is accepted; a failure
// (another exception, an empty message, a study whose written-back form reads
// as another one) is thrown as Failure.
struct Failure {
  std::string what;
};

std::string study_verdict(const std::string& text, const std::vector<std::string>& overrides,
                          std::string_view source = "study.toml") {
  io::Study s;
  try {
    s = io::parse_study(text, overrides, source);
    io::validate(s);  // as load_run_study (apps/run.cpp)
    // Each stage as the run starts it.
    for (std::size_t k = 0; k < s.stages.size(); ++k)
      io::stage_spec(s, k).validate(fmt::format("stage.{}", k + 1));
  } catch (const ParameterError& e) {  // io::ConfigError is one
    if (std::string_view(e.what()).empty()) throw Failure{type_name(e) + " with an empty message"};
    return e.what();
  } catch (const std::exception& e) {
    throw Failure{fmt::format("undocumented exception {}: {}", type_name(e), e.what())};
  } catch (...) {
    throw Failure{"a non-standard exception"};
  }
  // Accepted: the study as written back (study.toml of a run) reads as the same study.
  std::string back;
  try {
    back = io::to_toml(s, "fuzz");
    if (!(io::parse_study(back) == s)) throw Failure{"written back, it reads as another study:\n" + back};
  } catch (const Failure&) {
    throw;
  } catch (const std::exception& e) {
    throw Failure{fmt::format("written back, it does not read ({}: {}):\n{}", type_name(e), e.what(), back)};
  }
  return "";
}

// ---------------------------------------------------------------------------
// Text samples

const std::vector<std::string> kSampleValues = {
    "nan", "NaN", "-nan", "inf", "-inf", "infinity", "1e308", "-1e308", "1.8e308", "1e309", "-1e309",
    "5e-324", "1e-320", "0", "-0", "-1", "-0.5", "1e-300", "abc", "1,5", "0x10", "0x1p3", "+1", "++1",
    "+-1", "-+1", "1e", "e5", ".", "-", "+", "1.2.3", "123456789012345678901234567890", "1e400",
    "99999999999999999999999", "\"1\"", "#", "1#", "\0"s, "\xff", "1e-5", "100", "1e6", "55.72",
    "true", "1e15", "-1e15", "4.9e-324", "2.5", "0.25"};

std::string small_gas_text() {
  SampleState s = make_gas(40, 0.3, 5);
  std::string out = fmt::format("{:.17g} {:.17g}\n", s.lx, s.ly);
  for (std::size_t k = 0; k < s.size(); ++k)
    out += fmt::format("{:.17g} {:.17g} {:.17g}\n", s.x[k], s.y[k], 2.0 * s.radius[k]);
  return out;
}

const std::vector<std::string>& base_texts() {
  static const std::vector<std::string> bases = {
      test::slurp(test::kBenchSample),
      small_gas_text(),
      "# a hand-made sample\r\n 10\t10 # the cell\r\n\r\n1 1 1\r\n+2 -3.5 0.9\n 11 12 1 # wrapped\n"
      "4 4 1e0\n\n# end\n",
  };
  return bases;
}

void replace_sample_field(std::string& s, Rng& r, Mutant& m) {
  const auto starts = line_starts(s);
  // The cell line is the first one that holds fields; it gets 1 in 5.
  std::size_t k = 0;
  if (!r.chance(0.2)) k = r.below(std::min<std::size_t>(starts.size(), 200));
  const auto [b, e] = line_range(s, starts[k]);
  // Fields of the line (positions), comments included: a field is a run of non-blanks.
  std::vector<std::pair<std::size_t, std::size_t>> fields;
  for (std::size_t i = b; i < e;) {
    while (i < e && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r')) ++i;
    const std::size_t f = i;
    while (i < e && !(s[i] == ' ' || s[i] == '\t' || s[i] == '\r')) ++i;
    if (i > f) fields.emplace_back(f, i);
  }
  m.where = b;
  if (fields.empty()) return mutate_lines(s, r, m);
  const auto [fb, fe] = fields[r.below(fields.size())];
  switch (r.below(6)) {
    case 0:
      m.how += fmt::format("field '{}' of line {} removed; ", excerpt(s.substr(fb, fe - fb)), k + 1);
      s.erase(fb, fe - fb);
      break;
    case 1: {
      const std::string& v = r.pick(kSampleValues);
      s.insert(e, " " + v);
      m.how += fmt::format("field '{}' added to line {}; ", excerpt(v), k + 1);
      break;
    }
    default: {
      const std::string& v = r.pick(kSampleValues);
      m.how += fmt::format("field '{}' of line {} set to '{}'; ", s.substr(fb, fe - fb), k + 1, excerpt(v));
      s.replace(fb, fe - fb, v);
    }
  }
}

Mutant make_text_case(std::uint64_t seed) {
  Rng r(seed);
  Mutant m;
  // The reference packing (5600 lines) in 1 case of 4, the small ones otherwise.
  const std::size_t base = r.chance(0.25) ? 0 : 1 + r.below(base_texts().size() - 1);
  m.bytes = base_texts()[base];
  m.how = fmt::format("text base {}: ", base);
  const std::size_t times = 1 + r.below(3);
  for (std::size_t t = 0; t < times; ++t) {
    const std::size_t kind = r.below(100);
    if (kind < 45) {
      replace_sample_field(m.bytes, r, m);
    } else if (kind < 65) {
      mutate_bytes(m.bytes, r, m);
    } else if (kind < 90) {
      mutate_lines(m.bytes, r, m);
    } else {
      truncate_text(m.bytes, r, m);
    }
  }
  return m;
}

// The documented invariants of an accepted sample.
std::string check_sample(const SampleState& s, bool text) {
  try {
    s.validate();
  } catch (const ParameterError& e) {
    return std::string("accepted, but it fails SampleState::validate: ") + e.what();
  }
  const std::size_t n = s.size();
  auto finite = [](const std::vector<double>& v) {
    return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
  };
  if (!finite(s.vx) || !finite(s.vy) || !finite(s.omega) || !finite(s.theta) || !finite(s.contact_ft) ||
      !finite(s.wall_ft) || !std::isfinite(s.vlx) || !std::isfinite(s.vly) || !std::isfinite(s.time) ||
      !std::isfinite(s.tilt) || !std::isfinite(s.vtilt))
    return "accepted with a non-finite velocity, angle, history or time";
  for (int w = 0; w < 4; ++w) {
    if (!std::isfinite(s.wall_velocity[w])) return "accepted with a non-finite wall velocity";
  }
  if (text) {
    for (std::size_t k = 0; k < n; ++k) {
      // (into its row of a sheared cell: x - T y / L_y in [0, L_x))
      const double x = s.x[k] - s.tilt * (s.y[k] / s.ly);
      if (!(x >= 0 && x < s.lx && s.y[k] >= 0 && s.y[k] < s.ly))
        return fmt::format("grain {} not wrapped into the cell", k);
    }
    if (s.vx != std::vector<double>(n, 0.0) || !s.contact_i.empty() || s.walls)
      return "a text sample with velocities, contacts or walls";
  }
  return "";
}

// read_text_sample on the file: "" if accepted, the message if rejected;
// Failure for anything else.
std::string text_verdict(const fs::path& p) {
  SampleState s;
  try {
    s = io::read_text_sample(p);
  } catch (const io::IoError& e) {
    const std::string what = e.what();
    if (what.rfind(p.string() + ":", 0) != 0) throw Failure{"IoError not naming the file: " + what};
    if (what.size() <= p.string().size() + 2) throw Failure{"IoError without a reason: " + what};
    return what;
  } catch (const std::exception& e) {
    throw Failure{fmt::format("undocumented exception {}: {}", type_name(e), e.what())};
  } catch (...) {
    throw Failure{"a non-standard exception"};
  }
  if (const std::string bad = check_sample(s, true); !bad.empty()) throw Failure{bad};
  return "";
}

// ---------------------------------------------------------------------------
// HDF5 samples

// Edits of a written sample with the raw HDF5 C API (errors: the edit does not apply).
class H5Edit {
 public:
  explicit H5Edit(const fs::path& p) : f_(H5Fopen(p.c_str(), H5F_ACC_RDWR, H5P_DEFAULT)) {}
  ~H5Edit() {
    if (f_ >= 0) H5Fclose(f_);
  }
  H5Edit(const H5Edit&) = delete;
  H5Edit& operator=(const H5Edit&) = delete;
  bool ok() const { return f_ >= 0; }
  hid_t file() const { return f_; }

  bool exists(const std::string& name) const { return H5Lexists(f_, name.c_str(), H5P_DEFAULT) > 0; }
  bool remove(const std::string& name) const {
    return exists(name) && H5Ldelete(f_, name.c_str(), H5P_DEFAULT) >= 0;
  }
  // The dataset as doubles, and its shape; false if absent (or of more than 10^6 entries).
  bool read(const std::string& name, std::vector<double>& v, std::vector<hsize_t>& dims) const {
    if (!exists(name)) return false;
    const hid_t d = H5Dopen2(f_, name.c_str(), H5P_DEFAULT);
    if (d < 0) return false;
    const hid_t sp = H5Dget_space(d);
    const int rank = H5Sget_simple_extent_ndims(sp);
    dims.assign(static_cast<std::size_t>(std::max(rank, 0)), 0);
    if (rank > 0) H5Sget_simple_extent_dims(sp, dims.data(), nullptr);
    hsize_t count = 1;
    for (hsize_t x : dims) count = x > 1'000'000 ? 1'000'001 : count * x;
    herr_t st = -1;
    if (count <= 1'000'000) {
      v.assign(count, 0.0);
      st = count > 0 ? H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) : 0;
    }
    H5Sclose(sp);
    H5Dclose(d);
    return st >= 0;
  }
  // Replaces (or creates) name with values of file type `type`, converted from doubles.
  bool write(const std::string& name, const std::vector<double>& v, const std::vector<hsize_t>& dims,
             hid_t type = H5T_IEEE_F64LE) const {
    remove(name);
    const hid_t sp = dims.empty() ? H5Screate(H5S_SCALAR)
                                  : H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
    const hid_t d = H5Dcreate2(f_, name.c_str(), type, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    herr_t st = d < 0 ? -1 : 0;
    if (d >= 0 && !v.empty()) st = H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    if (d >= 0) H5Dclose(d);
    H5Sclose(sp);
    return st >= 0;
  }
  // A dataset of the given extent whose data were never written (chunked or contiguous).
  bool write_unallocated(const std::string& name, const std::vector<hsize_t>& dims, bool chunked) const {
    remove(name);
    const hid_t sp = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
    const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    if (chunked) {
      std::vector<hsize_t> chunk(dims.size(), 1);
      chunk[0] = 1024;
      H5Pset_chunk(dcpl, static_cast<int>(chunk.size()), chunk.data());
    }
    const hid_t d = H5Dcreate2(f_, name.c_str(), H5T_IEEE_F64LE, sp, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    if (d >= 0) H5Dclose(d);
    H5Pclose(dcpl);
    H5Sclose(sp);
    return d >= 0;
  }
  bool write_string_dataset(const std::string& name, hsize_t count) const {
    remove(name);
    const hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, 8);
    const hid_t sp = H5Screate_simple(1, &count, nullptr);
    const hid_t d = H5Dcreate2(f_, name.c_str(), type, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    std::vector<char> data(8 * count, 'x');
    herr_t st = d < 0 ? -1 : 0;
    if (d >= 0 && count > 0) st = H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data());
    if (d >= 0) H5Dclose(d);
    H5Sclose(sp);
    H5Tclose(type);
    return st >= 0;
  }
  bool set_attribute(const std::string& name, const io::AttributeValue& value) const {
    if (H5Aexists(f_, name.c_str()) > 0) H5Adelete(f_, name.c_str());
    const hid_t sp = H5Screate(H5S_SCALAR);
    hid_t a = -1;
    herr_t st = -1;
    if (const auto* d = std::get_if<double>(&value)) {
      a = H5Acreate2(f_, name.c_str(), H5T_IEEE_F64LE, sp, H5P_DEFAULT, H5P_DEFAULT);
      if (a >= 0) st = H5Awrite(a, H5T_NATIVE_DOUBLE, d);
    } else if (const auto* i = std::get_if<std::int64_t>(&value)) {
      a = H5Acreate2(f_, name.c_str(), H5T_STD_I64LE, sp, H5P_DEFAULT, H5P_DEFAULT);
      if (a >= 0) st = H5Awrite(a, H5T_NATIVE_INT64, i);
    } else {
      const std::string& s = std::get<std::string>(value);
      const hid_t type = H5Tcopy(H5T_C_S1);
      H5Tset_size(type, std::max<std::size_t>(s.size(), 1));
      a = H5Acreate2(f_, name.c_str(), type, sp, H5P_DEFAULT, H5P_DEFAULT);
      std::string buf = s;
      buf.resize(std::max<std::size_t>(s.size(), 1), '\0');
      if (a >= 0) st = H5Awrite(a, type, buf.data());
      H5Tclose(type);
    }
    if (a >= 0) H5Aclose(a);
    H5Sclose(sp);
    return st >= 0;
  }
  bool set_array_attribute(const std::string& name) const {
    if (H5Aexists(f_, name.c_str()) > 0) H5Adelete(f_, name.c_str());
    const hsize_t two = 2;
    const hid_t sp = H5Screate_simple(1, &two, nullptr);
    const hid_t a = H5Acreate2(f_, name.c_str(), H5T_IEEE_F64LE, sp, H5P_DEFAULT, H5P_DEFAULT);
    const double v[2] = {1.0, 2.0};
    const herr_t st = a >= 0 ? H5Awrite(a, H5T_NATIVE_DOUBLE, v) : -1;
    if (a >= 0) H5Aclose(a);
    H5Sclose(sp);
    return st >= 0;
  }

 private:
  hid_t f_;
};

// The three valid base samples: periodic with velocities, contacts and the
// model attributes of a run; walled with wall histories; a gas without contacts.
struct H5Base {
  std::string bytes;
  std::size_t n = 0;
};

io::Attributes run_attributes() {
  return {{"kappa", 1e4},     {"kt_ratio", 1.0},  {"mu", 0.5},        {"zeta", 1.0},
          {"lever_arm", std::string("radius")},   {"wall_mu", 0.0},   {"pressure", 1.0},
          {"mu_prep", 0.15},  {"dt", 1e-3},       {"dt_factor", 0.02}, {"seed", std::int64_t{3}},
          {"version", std::string("fuzz")},       {"stage", std::int64_t{1}},
          {"label", std::string("end")},          {"ref_l1", 12.0},    {"ref_l2", 12.5}};
}

const std::vector<H5Base>& base_h5() {
  static const std::vector<H5Base> bases = [] {
    const test::TempDir dir("fuzz_h5_base");
    std::vector<H5Base> out;
    auto add = [&](SampleState s, const io::Attributes& a) {
      const fs::path p = dir / "base.h5";
      io::write_sample_h5(p, s, a);
      out.push_back({test::slurp(p), s.size()});
    };
    Rng r(77);
    SampleState s = make_gas(30, 0.45, 3);
    for (std::size_t k = 0; k < s.size(); ++k) {
      s.vx[k] = r.uniform(-1, 1);
      s.vy[k] = r.uniform(-1, 1);
      s.omega[k] = r.uniform(-1, 1);
      s.theta[k] = r.uniform(-10, 10);
    }
    for (std::uint32_t i = 0; i + 1 < 30; i += 2) {
      s.contact_i.push_back(i);
      s.contact_j.push_back(i + 1);
      s.contact_ft.push_back(r.uniform(-1e-3, 1e-3));
    }
    s.vlx = -0.01;
    s.time = 12.5;
    s.steps = 4321;
    add(s, run_attributes());
    SampleState w = make_gas_in_walls(30, 0.3, 2);
    w.wall_ft.assign(4 * w.size(), 0.0);
    for (double& v : w.wall_ft) v = r.chance(0.2) ? r.uniform(-1e-3, 1e-3) : 0.0;
    w.wall_velocity[3] = -0.02;
    add(w, {{"kappa", 1e4}, {"wall_mu", 0.1}, {"pressure", 1.0}});
    add(make_gas(12, 0.2, 4), {});
    return out;
  }();
  return bases;
}

const std::vector<std::string> kFloatDatasets = {"position", "radius", "velocity", "omega", "theta",
                                                 "cell_lengths", "cell_velocity", "contact_ft",
                                                 "wall_position", "wall_velocity", "wall_ft"};
const std::vector<std::string> kAllDatasets = {"position", "radius", "velocity", "omega", "theta",
                                               "cell_lengths", "cell_velocity", "contact_i", "contact_j",
                                               "contact_ft", "wall_position", "wall_velocity", "wall_ft"};
const std::vector<double> kBadNumbers = {std::numeric_limits<double>::quiet_NaN(),
                                         std::numeric_limits<double>::infinity(),
                                         -std::numeric_limits<double>::infinity(),
                                         1e308,
                                         -1e308,
                                         -1.0,
                                         0.0,
                                         -0.0,
                                         5e-324,
                                         1e-300,
                                         1e300,
                                         9007199254740993.0,
                                         1e30,
                                         0.49,
                                         100.0};

std::string number_text(double v) { return fmt::format("{}", v); }

// One structured edit, described in m.how; applied later by m.edit.
void add_h5_edit(Mutant& m, Rng& r, std::size_t n) {
  using Edit = std::function<bool(H5Edit&)>;
  Edit e;
  switch (r.below(9)) {
    case 0: {  // a bad value in a float dataset
      const std::string ds = r.pick(kFloatDatasets);
      const double v = r.pick(kBadNumbers);
      const bool all = r.chance(0.1);
      const std::uint64_t pick = r.next();
      m.how += fmt::format("{} {} set to {}; ", ds, all ? "all entries" : "one entry", number_text(v));
      e = [=](H5Edit& h) {
        std::vector<double> data;
        std::vector<hsize_t> dims;
        if (!h.read(ds, data, dims) || data.empty()) return false;
        if (all) {
          std::fill(data.begin(), data.end(), v);
        } else {
          data[pick % data.size()] = v;
        }
        return h.write(ds, data, dims);
      };
      break;
    }
    case 1: {  // a contact index out of range or equal to its partner
      const bool first = r.chance(0.5);
      const std::uint64_t pick = r.next();
      const std::vector<double> values = {double(n), double(n + 1), 4294967295.0, 2147483648.0, -1.0, 0.5};
      const std::size_t which = r.below(values.size() + 1);
      m.how += fmt::format("one {} entry set to {}; ", first ? "contact_i" : "contact_j",
                           which < values.size() ? number_text(values[which]) : "its partner");
      e = [=](H5Edit& h) {
        std::vector<double> ci, cj;
        std::vector<hsize_t> di, dj;
        if (!h.read("contact_i", ci, di) || !h.read("contact_j", cj, dj) || ci.empty() ||
            ci.size() != cj.size())
          return false;
        const std::size_t c = pick % ci.size();
        std::vector<double>& t = first ? ci : cj;
        t[c] = which < values.size() ? values[which] : (first ? cj[c] : ci[c]);
        // Stored as the file's type (u32; -1 and 0.5 through the conversion) or i64 to keep -1.
        return h.write(first ? "contact_i" : "contact_j", t, first ? di : dj,
                       t[c] < 0 ? H5T_STD_I64LE : H5T_STD_U32LE);
      };
      break;
    }
    case 2: {  // a dataset of another shape
      const std::string ds = r.pick(kAllDatasets);
      const std::vector<std::vector<hsize_t>> shapes = {{n + 1}, {n - 1}, {0}, {n, 3}, {n, 1}, {2 * n},
                                                        {}, {1}, {n, 2, 1}, {5}, {3}, {4}, {2}, {n, 4},
                                                        {n + 1, 2}, {n - 1, 4}, {0, 2}};
      const std::vector<hsize_t> dims = shapes[r.below(shapes.size())];
      const std::uint64_t fill = r.next();
      std::string shape = "(";
      for (std::size_t k = 0; k < dims.size(); ++k) shape += (k ? ", " : "") + std::to_string(dims[k]);
      m.how += fmt::format("{} replaced by a {} dataset; ", ds, shape + ")");
      e = [=](H5Edit& h) {
        hsize_t count = 1;
        for (hsize_t d : dims) count *= d;
        std::vector<double> v(count);
        Rng values(fill);
        for (double& x : v) x = values.uniform(0.1, 0.4);
        return h.write(ds, v, dims);
      };
      break;
    }
    case 3: {  // a dataset removed
      const std::string ds = r.pick(kAllDatasets);
      m.how += fmt::format("{} removed; ", ds);
      e = [=](H5Edit& h) { return h.remove(ds); };
      break;
    }
    case 4: {  // a dataset of another type
      const std::string ds = r.pick(kAllDatasets);
      const std::size_t t = r.below(5);
      const char* names[] = {"int32", "float32", "uint8", "8-byte strings", "int64"};
      m.how += fmt::format("{} stored as {}; ", ds, names[t]);
      e = [=](H5Edit& h) {
        std::vector<double> data;
        std::vector<hsize_t> dims;
        if (!h.read(ds, data, dims)) return false;
        if (t == 3) return h.write_string_dataset(ds, data.size());
        const hid_t types[] = {H5T_STD_I32LE, H5T_IEEE_F32LE, H5T_STD_U8LE, 0, H5T_STD_I64LE};
        return h.write(ds, data, dims, types[t]);
      };
      break;
    }
    case 5: {  // a reserved or model attribute changed
      const std::vector<std::string> names = {"n", "steps", "time", "format", "format_version", "kappa",
                                              "pressure", "mu", "zeta", "kt_ratio", "lever_arm",
                                              "wall_mu", "dt_factor", "ref_l2", "label"};
      const std::string a = r.pick(names);
      const std::size_t kind = r.below(6);
      const double v = r.pick(kBadNumbers);
      const std::vector<std::int64_t> ints = {-1, 0, 1, 2, std::int64_t(n) + 1, std::int64_t(n) - 1,
                                              std::numeric_limits<std::int64_t>::max(),
                                              std::numeric_limits<std::int64_t>::min()};
      const std::int64_t i = ints[r.below(ints.size())];
      const std::string text = r.pick(std::vector<std::string>{"", "grains-sample", "x", "foo", "1",
                                                               std::string(3000, 'z'), "contact_point"});
      switch (kind) {
        case 0: m.how += fmt::format("attribute {} set to {}; ", a, number_text(v)); break;
        case 1: m.how += fmt::format("attribute {} set to the integer {}; ", a, i); break;
        case 2: m.how += fmt::format("attribute {} set to the string '{}'; ", a, excerpt(text, 40)); break;
        case 3: m.how += fmt::format("attribute {} made an array of 2; ", a); break;
        default: m.how += fmt::format("attribute {} removed; ", a);
      }
      e = [=](H5Edit& h) {
        switch (kind) {
          case 0: return h.set_attribute(a, v);
          case 1: return h.set_attribute(a, i);
          case 2: return h.set_attribute(a, text);
          case 3: return h.set_array_attribute(a);
          default: return H5Aexists(h.file(), a.c_str()) > 0 && H5Adelete(h.file(), a.c_str()) >= 0;
        }
      };
      break;
    }
    case 6: {  // walls added to or taken from a sample
      const std::size_t kind = r.below(4);
      const double lx = r.uniform(-1, 20);
      const char* what[] = {"wall_position added (valid box)", "wall_position added (random)",
                            "wall_ft added alone", "wall_position removed"};
      m.how += fmt::format("{}; ", what[kind]);
      e = [=](H5Edit& h) {
        std::vector<double> cell;
        std::vector<hsize_t> dims;
        if (!h.read("cell_lengths", cell, dims) || cell.size() != 2) return false;
        switch (kind) {
          case 0: return h.write("wall_position", {0.01, cell[0] - 0.01, 0.01, cell[1] - 0.01}, {4});
          case 1: return h.write("wall_position", {lx, lx + 1, 0.5 * lx, 2 * lx}, {4});
          case 2: return h.write("wall_ft", std::vector<double>(4 * n, 0.0), {n, 4});
          default: return h.remove("wall_position");
        }
      };
      break;
    }
    case 7: {  // a dataset whose data were never written, of a huge extent
      const std::string ds = r.pick(std::vector<std::string>{"radius", "contact_i", "contact_ft", "omega"});
      const bool chunked = r.chance(0.5);
      const hsize_t extent = chunked ? hsize_t{1} << 40 : hsize_t{1} << 28;
      m.how += fmt::format("{} replaced by an unwritten {} dataset of {} entries; ", ds,
                           chunked ? "chunked" : "contiguous", extent);
      e = [=](H5Edit& h) { return h.write_unallocated(ds, {extent}, chunked); };
      break;
    }
    default: {  // everything copied into a group: the root holds no dataset
      m.how += "every dataset moved into a group; ";
      e = [](H5Edit& h) {
        const hid_t g = H5Gcreate2(h.file(), "old", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
        if (g < 0) return false;
        H5Gclose(g);
        for (const std::string& ds : kAllDatasets) {
          if (h.exists(ds)) H5Lmove(h.file(), ds.c_str(), h.file(), ("old/" + ds).c_str(), H5P_DEFAULT, H5P_DEFAULT);
        }
        return true;
      };
    }
  }
  auto previous = std::move(m.edit);
  m.edit = [previous, e](const fs::path& p) {
    if (previous && !previous(p)) return false;
    H5Edit h(p);
    return h.ok() && e(h);
  };
}

void mutate_h5_bytes(std::string& s, Rng& r, Mutant& m) {
  switch (r.below(5)) {
    case 0:
    case 1: {  // bits flipped, often in the first kilobytes (superblock, object headers)
      const std::size_t times = 1 + r.below(8);
      for (std::size_t t = 0; t < times; ++t) {
        const std::size_t range = r.chance(0.5) ? std::min<std::size_t>(s.size(), 2048) : s.size();
        const std::size_t pos = r.below(range);
        const int bit = static_cast<int>(r.below(8));
        s[pos] = static_cast<char>(s[pos] ^ (1 << bit));
        m.how += fmt::format("bit {} of byte {} flipped; ", bit, pos);
      }
      break;
    }
    case 2: {  // truncated
      const std::size_t at = r.chance(0.3) ? r.below(std::min<std::size_t>(s.size(), 4096)) : r.below(s.size());
      s.resize(at);
      m.how += fmt::format("truncated to {} bytes; ", at);
      break;
    }
    case 3: {  // a run of bytes overwritten
      const std::size_t pos = r.below(s.size());
      const std::size_t len = std::min<std::size_t>(1 + r.below(64), s.size() - pos);
      const char c = r.chance(0.5) ? '\0' : '\xff';
      std::fill(s.begin() + static_cast<std::ptrdiff_t>(pos), s.begin() + static_cast<std::ptrdiff_t>(pos + len), c);
      m.how += fmt::format("{} bytes at {} set to 0x{:02x}; ", len, pos, static_cast<unsigned char>(c));
      break;
    }
    default: {  // a block copied from elsewhere in the file
      const std::size_t from = r.below(s.size()), to = r.below(s.size());
      const std::size_t len = std::min({std::size_t{8} + r.below(256), s.size() - from, s.size() - to});
      std::copy_n(s.begin() + static_cast<std::ptrdiff_t>(from), len, s.begin() + static_cast<std::ptrdiff_t>(to));
      m.how += fmt::format("{} bytes copied from {} to {}; ", len, from, to);
    }
  }
}

Mutant make_h5_case(std::uint64_t seed) {
  Rng r(seed);
  Mutant m;
  m.ext = ".h5";
  const std::size_t base = r.below(base_h5().size());
  const std::size_t n = base_h5()[base].n;
  m.bytes = base_h5()[base].bytes;
  m.how = fmt::format("HDF5 base {} ({} grains): ", base, n);
  if (r.chance(0.4)) {
    mutate_h5_bytes(m.bytes, r, m);
    if (r.chance(0.2)) mutate_h5_bytes(m.bytes, r, m);
  } else {
    add_h5_edit(m, r, n);
    if (r.chance(0.3)) add_h5_edit(m, r, n);
  }
  return m;
}

ssize_t open_hdf5_objects() { return H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL); }

// Writes the mutant to p (and applies its HDF5 edit); false if the edit did not apply.
bool materialize(const Mutant& m, const fs::path& p) {
  test::write_file(p, m.bytes);
  if (!m.edit) return true;
  const bool applied = m.edit(p);
  H5Eclear2(H5E_DEFAULT);
  return applied;
}

// read_sample_h5 on the file: "" if accepted, the message if rejected;
// Failure for anything else, also for HDF5 objects left open.
std::string h5_verdict(const fs::path& p) {
  std::string verdict;
  try {
    const io::SampleFile f = io::read_sample_h5(p);
    verdict = check_sample(f.state, false);
    if (!verdict.empty()) throw Failure{verdict};
  } catch (const io::IoError& e) {
    const std::string what = e.what();
    if (what.rfind(p.string() + ":", 0) != 0) throw Failure{"IoError not naming the file: " + what};
    if (what.size() <= p.string().size() + 2) throw Failure{"IoError without a reason: " + what};
    verdict = what;
  } catch (const Failure&) {
    throw;
  } catch (const std::exception& e) {
    throw Failure{fmt::format("undocumented exception {}: {}", type_name(e), e.what())};
  } catch (...) {
    throw Failure{"a non-standard exception"};
  }
  if (const ssize_t open = open_hdf5_objects(); open != 0)
    throw Failure{fmt::format("{} HDF5 object(s) left open after reading", open)};
  return verdict;
}

// ---------------------------------------------------------------------------
// Reporting

struct Tally {
  std::size_t accepted = 0, rejected = 0, failed = 0, skipped = 0;
};

// Adds a failure for each failed verdict (the first 15 in full), prints the tally.
void report(const char* test, const std::vector<std::size_t>& cases, const std::vector<Verdict>& verdicts,
            const std::function<Mutant(std::size_t)>& describe, Tally& t) {
  std::size_t shown = 0;
  // GRAINS_FUZZ_VERBOSE=1: every case, its mutation and its outcome.
  if (const char* v = std::getenv("GRAINS_FUZZ_VERBOSE"); v != nullptr && *v != '\0' && *v != '0') {
    for (std::size_t i = 0; i < cases.size(); ++i) {
      std::printf("[fuzz] %s case %zu: %s\n    -> %s%s\n", test, cases[i], describe(cases[i]).how.c_str(),
                  verdicts[i].passed ? "" : "FAILED: ", excerpt(verdicts[i].text, 300).c_str());
    }
  }
  for (std::size_t i = 0; i < cases.size(); ++i) {
    if (verdicts[i].passed) continue;
    ++t.failed;
    if (++shown > 15) continue;
    const Mutant m = describe(cases[i]);
    ADD_FAILURE() << "case " << cases[i] << " (seed " << master_seed() << "): " << verdicts[i].text
                  << "\nmutation: " << m.how << "\ninput:\n"
                  << (m.ext == ".h5" ? std::string("(binary HDF5 file)") : excerpt(m.bytes, 3000, m.where))
                  << "\n" << replay_hint(test, cases[i]);
  }
  if (shown > 15) ADD_FAILURE() << shown - 15 << " more failed cases not shown";
  std::printf("[fuzz] %s: %zu cases (seed %llu): %zu accepted, %zu rejected with a message, %zu failed, "
              "%zu edits not applicable\n",
              test, cases.size(), static_cast<unsigned long long>(master_seed()), t.accepted, t.rejected,
              t.failed, t.skipped);
}

// Both outcomes must be common, or the mutations test little.
void expect_mixed(const Tally& t, std::size_t cases) {
  if (cases < 100) return;  // a replayed case
  EXPECT_GT(t.accepted, cases / 20) << "too few mutations are accepted";
  EXPECT_GT(t.rejected, cases / 5) << "too few mutations are rejected";
}

void count(const std::vector<Verdict>& verdicts, Tally& t) {
  for (const Verdict& v : verdicts) {
    if (!v.passed) continue;
    if (v.text == kAccepted) {
      ++t.accepted;
    } else if (v.text == kSkipped) {
      ++t.skipped;
    } else {
      ++t.rejected;
    }
  }
}

// ---------------------------------------------------------------------------
// In-process families

constexpr std::size_t kStudyCases = 3000;
constexpr std::size_t kTextCases = 2000;
constexpr std::size_t kHdf5Cases = 2000;
constexpr std::size_t kProgramCases = 300;

TEST(Fuzz, StudyFilesInProcess) {
  const auto cases = cases_of(kStudyCases);
  for (std::size_t b = 0; b < base_studies().size(); ++b) {  // built before the fork, and valid
    try {
      EXPECT_EQ(study_verdict(base_studies()[b], {}), "") << "base study " << b << ":\n" << base_studies()[b];
    } catch (const Failure& f) {
      ADD_FAILURE() << "base study " << b << ": " << f.what;
    }
  }
  const auto verdicts = sandboxed(cases, [](std::size_t k) -> Verdict {
    const StudyCase c = make_study_case(case_seed(Family::study, k));
    try {
      const std::string v = study_verdict(c.m.bytes, c.overrides);
      return {true, v.empty() ? kAccepted : v};
    } catch (const Failure& f) {
      return {false, f.what};
    }
  });
  Tally t;
  count(verdicts, t);
  report("StudyFilesInProcess", cases, verdicts, [](std::size_t k) { return make_study_case(case_seed(Family::study, k)).m; }, t);
  expect_mixed(t, cases.size());
}

TEST(Fuzz, TextSamplesInProcess) {
  const auto cases = cases_of(kTextCases);
  const test::TempDir dir("fuzz_text");
  for (std::size_t b = 0; b < base_texts().size(); ++b) {
    test::write_file(dir / "base.txt", base_texts()[b]);
    try {
      EXPECT_EQ(text_verdict(dir / "base.txt"), "") << "base text " << b;
    } catch (const Failure& f) {
      ADD_FAILURE() << "base text " << b << ": " << f.what;
    }
  }
  const auto verdicts = sandboxed(cases, [&](std::size_t k) -> Verdict {
    const Mutant m = make_text_case(case_seed(Family::text, k));
    const fs::path p = dir / fmt::format("case{}.txt", k);
    test::write_file(p, m.bytes);
    try {
      const std::string v = text_verdict(p);
      if (!test::keep_test_dirs()) fs::remove(p);
      return {true, v.empty() ? kAccepted : v};
    } catch (const Failure& f) {
      return {false, f.what};
    }
  });
  Tally t;
  count(verdicts, t);
  report("TextSamplesInProcess", cases, verdicts, [](std::size_t k) { return make_text_case(case_seed(Family::text, k)); }, t);
  expect_mixed(t, cases.size());
}

TEST(Fuzz, Hdf5SamplesInProcess) {
  const auto cases = cases_of(kHdf5Cases);
  const test::TempDir dir("fuzz_h5");
  for (std::size_t b = 0; b < base_h5().size(); ++b) {
    test::write_file(dir / "base.h5", base_h5()[b].bytes);
    try {
      EXPECT_EQ(h5_verdict(dir / "base.h5"), "") << "base HDF5 sample " << b;
    } catch (const Failure& f) {
      ADD_FAILURE() << "base HDF5 sample " << b << ": " << f.what;
    }
  }
  const auto verdicts = sandboxed(cases, [&](std::size_t k) -> Verdict {
    const Mutant m = make_h5_case(case_seed(Family::hdf5, k));
    const fs::path p = dir / fmt::format("case{}.h5", k);
    if (!materialize(m, p)) {
      fs::remove(p);
      return {true, kSkipped};
    }
    try {
      const std::string v = h5_verdict(p);
      if (!test::keep_test_dirs()) fs::remove(p);
      return {true, v.empty() ? kAccepted : v};
    } catch (const Failure& f) {
      return {false, f.what};
    }
  });
  Tally t;
  count(verdicts, t);
  report("Hdf5SamplesInProcess", cases, verdicts, [](std::size_t k) { return make_h5_case(case_seed(Family::hdf5, k)); }, t);
  expect_mixed(t, cases.size());
}

// ---------------------------------------------------------------------------
// Through the program

// prepare / run_study: a study, with --set sample.from=absent.txt (the
// program stops after its checks); bench / run_sample / render: a sample.
enum class Command { prepare, run_study, bench, run_sample, render };

struct ProgramCase {
  Command command;
  Mutant m;
  std::vector<std::string> overrides;
};

// `grains render` runs python3 (the stub below); without one, bench reads the HDF5 samples.
bool have_python() {
  static const bool yes = test::run_command("command -v python3").code == 0;
  return yes;
}

ProgramCase make_program_case(std::size_t k) {
  const std::uint64_t seed = case_seed(Family::program, k);
  // A third each: studies (prepare, run), text samples (bench, run from the
  // file) and HDF5 samples (render; bench and run from the file for 1 in 3).
  switch (k % 3) {
    case 0: {
      StudyCase c = make_study_case(seed);
      return {k % 2 == 0 ? Command::prepare : Command::run_study, std::move(c.m), std::move(c.overrides)};
    }
    case 1:
      return {k % 2 == 0 ? Command::bench : Command::run_sample, make_text_case(seed), {}};
    default:
      return {k % 9 == 2 || !have_python() ? Command::bench
              : k % 9 == 8                 ? Command::run_sample
                                           : Command::render,
              make_h5_case(seed), {}};
  }
}

// Stand-ins for python/render.py and python/plot_stage.py: the C++ side
// (reading, the System, the picture's data) is what is tested here; the
// drawing has its own tests.
constexpr const char* kRenderStub = R"(import os, sys
args, files, i = sys.argv[1:], [], 0
while i < len(args):
    if args[i] in ("--color-by", "--size"):
        i += 2
        continue
    if not args[i].startswith("--"):
        files.append(args[i])
    i += 1
for data, out in zip(files[0::2], files[1::2]):
    if not os.path.isfile(data):
        sys.exit("no data file " + data)
    with open(out, "wb") as f:
        f.write(b"stub picture")
print("stub")
)";
constexpr const char* kPlotStub = "\n";

std::vector<std::string> files_under(const fs::path& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    names.push_back(fs::relative(it->path(), dir).string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

// The outcome the program must have given the in-process verdict (kAccepted or
// the message, naming the file as the program is given it); "" if it had it.
std::string judge(const ProgramCase& c, const std::string& expected, const test::CommandResult& r,
                  const std::vector<std::string>& before, const std::vector<std::string>& after) {
  const bool rejected = expected != kAccepted;
  const bool study = c.command == Command::prepare || c.command == Command::run_study;
  if (r.timed_out) return "no exit within 60 s (a hang)";
  if (r.signal != 0) return fmt::format("killed by signal {} ({})", r.signal, ::strsignal(r.signal));
  if (r.code == 2) {
    if (r.err.rfind("grains: error: ", 0) != 0 || r.err.size() <= 16) return "exit code 2 without a message";
    if (rejected && r.err.find(printable_prefix(expected)) == std::string::npos)
      return "exit code 2, but not with the reader's message '" + expected + "'";
    if (!rejected && study && r.err.find("sample.from = \"absent.txt\": file does not exist") == std::string::npos)
      return "a study the library accepts was refused";
  } else if (rejected) {
    return fmt::format("exit code {}, but the reader rejects the input ({})", r.code, expected);
  } else if (study) {
    return fmt::format("exit code {} with a sample file that does not exist", r.code);
  } else if (!(r.code == 0 || (c.command == Command::bench && r.code == 3 &&
                               r.err.find("simulation failed") != std::string::npos))) {
    return fmt::format("exit code {}", r.code);
  }
  // No partial output: nothing new but the picture of a render, or the
  // complete outputs of a run (no table left .partial, no checkpoint).
  std::vector<std::string> added;
  std::set_difference(after.begin(), after.end(), before.begin(), before.end(), std::back_inserter(added));
  std::string list;
  for (const auto& f : added) list += " " + f;
  const bool complete_run = r.code == 0 && c.command == Command::run_sample;
  if (complete_run) {
    for (const char* f : {"out", "out/study.toml", "out/log.txt", "out/summary.json", "out/series.csv"}) {
      if (!std::binary_search(added.begin(), added.end(), std::string(f)))
        return fmt::format("exit code 0 without {}; new files:{}", f, list);
    }
    for (const auto& f : added) {
      if (f.ends_with(".partial") || f.find("checkpoint") != std::string::npos || f.find(".tmp-") != std::string::npos)
        return fmt::format("exit code 0 leaving {}; new files:{}", f, list);
    }
    return "";
  }
  const std::vector<std::string> allowed =
      c.command == Command::render && r.code == 0 ? std::vector<std::string>{"picture.png"} : std::vector<std::string>{};
  if (added != allowed) return fmt::format("exit code {} left the files:{}", r.code, list);
  return "";
}

TEST(Fuzz, ThroughTheProgram) {
  const auto cases = cases_of(kProgramCases);
  const test::TempDir dir("fuzz_program");
  fs::create_directories(dir / "python");
  test::write_file(dir / "python" / "render.py", kRenderStub);
  test::write_file(dir / "python" / "plot_stage.py", kPlotStub);
  base_studies();
  base_texts();
  base_h5();
  have_python();
  // The inputs and the in-process verdicts (in the sandbox: the readers may crash).
  const auto verdicts = sandboxed(cases, [&](std::size_t k) -> Verdict {
    const ProgramCase c = make_program_case(k);
    const fs::path cd = dir / fmt::format("case{}", k);
    fs::create_directories(cd / "tmp");
    const fs::path input = cd / ("input" + c.m.ext);
    if (!materialize(c.m, input)) return {true, kSkipped};
    if (c.command == Command::run_sample)
      test::write_file(cd / "from.toml", "[sample]\nfrom = \"input" + c.m.ext + "\"\n");
    try {
      std::string v;
      if (c.command == Command::prepare || c.command == Command::run_study) {
        std::vector<std::string> ov = c.overrides;
        ov.push_back("sample.from=absent.txt");
        if (c.command == Command::run_study) {
          v = study_verdict(c.m.bytes, ov, "input.toml");  // every check of `grains run`
        } else {
          try {
            io::parse_study(c.m.bytes, ov, "input.toml");  // what `grains prepare` checks
          } catch (const ParameterError& e) {
            v = e.what();
          }
        }
      } else {
        v = c.m.ext == ".h5" ? h5_verdict(input) : text_verdict(input);
      }
      return {true, v.empty() ? kAccepted : v};
    } catch (const Failure& f) {
      return {false, f.what};
    }
  });
  Tally t;
  count(verdicts, t);
  std::vector<Verdict> program(cases.size());
  // Two at a time (the machine has two cores).
  std::atomic<std::size_t> next{0};
  auto worker = [&] {
    for (std::size_t i = next++; i < cases.size(); i = next++) {
      const std::size_t k = cases[i];
      if (!verdicts[i].passed || verdicts[i].text == kSkipped) {
        program[i] = {true, kSkipped};
        continue;
      }
      const ProgramCase c = make_program_case(k);
      const fs::path cd = dir / fmt::format("case{}", k);
      const std::string input = "input" + c.m.ext;
      std::string args;
      switch (c.command) {
        case Command::prepare:
        case Command::run_study:
          args = std::string(c.command == Command::prepare ? "prepare " : "run ") + input +
                 " --out out -q --set sample.from=absent.txt";
          for (const auto& o : c.overrides) args += " --set " + test::shell_quote(o);
          break;
        case Command::bench:
          args = "bench --sample " + input + " --steps 1 --threads 1";
          break;
        case Command::run_sample:
          args = "run from.toml --out out -q --no-pictures";
          break;
        case Command::render:
          args = "render " + input + " --out picture.png -q";
      }
      const std::string env = "TMPDIR=" + test::shell_quote((cd / "tmp").string()) +
                              " GRAINS_PYTHON_DIR=" + test::shell_quote((dir / "python").string()) +
                              " OMP_NUM_THREADS=1";
      const std::vector<std::string> before = files_under(cd);
      const test::CommandResult r =
          test::run_command("ulimit -v 4194304; " + env + " exec " + test::grains_command(args), cd, 60s);
      std::string expected = verdicts[i].text;
      if (const auto at = expected.find((cd / input).string()); at != std::string::npos)
        expected.replace(at, (cd / input).string().size(), input);
      const std::string bad = judge(c, expected, r, before, files_under(cd));
      program[i] = bad.empty() ? Verdict{true, fmt::format("`grains {}`: exit code {}", args, r.code)}
                               : Verdict{false, fmt::format("`grains {}`: {}\nstdout: {}\nstderr: {}", args, bad,
                                                            excerpt(r.out, 2000), excerpt(r.err, 2000))};
      if (bad.empty() && !test::keep_test_dirs()) {
        std::error_code ec;
        fs::remove_all(cd, ec);
      }
    }
  };
  std::thread other(worker);
  worker();
  other.join();
  // Crashes and undocumented exceptions of the readers, then the program's own failures.
  std::vector<Verdict> all(cases.size());
  for (std::size_t i = 0; i < cases.size(); ++i) all[i] = verdicts[i].passed ? program[i] : verdicts[i];
  report("ThroughTheProgram", cases, all, [](std::size_t k) { return make_program_case(k).m; }, t);
  expect_mixed(t, cases.size());
}

// `grains run` with a `[sample] from` file that is missing or that the reader
// refuses: exit code 2 with the message and no output directory (it used to
// create it, with study.toml and an empty log.txt, before loading the sample).
TEST(Fuzz, RunWithAnUnreadableSampleLeavesNoOutput) {
  const test::TempDir dir("fuzz_run");
  test::write_file(dir / "bad.txt", "10 10\n1 1 1\n");  // one disk: refused by read_text_sample
  for (const char* from : {"absent.txt", "bad.txt"}) {
    test::write_file(dir / "study.toml",
                     fmt::format("[sample]\nfrom = \"{}\"\n[[stage]]\nkind = \"sic\"\n", from));
    const test::CommandResult r = test::run_grains(dir, "run study.toml --out out -q", 60s);
    EXPECT_EQ(r.code, 2) << from << ": " << r.err;
    EXPECT_EQ(r.err.rfind("grains: error: ", 0), 0u) << from << ": " << r.err;
    std::string left;
    for (const auto& f : files_under(dir / "out")) left += " " + f;
    EXPECT_FALSE(fs::exists(dir / "out")) << from << ": the output directory was left with:" << left;
    fs::remove_all(dir / "out");
  }
}

}  // namespace
}  // namespace grains
