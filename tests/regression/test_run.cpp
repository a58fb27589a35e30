// Regression tests of `grains run` and `grains resume`: a run interrupted at
// several moments (by --interrupt-after and by a real SIGINT) and resumed
// writes the same bytes as an uninterrupted one; an existing directory is
// refused without --force; a run with far too large a time step stops with
// the instability diagnosis and no NaN in its tables; stage keys out of range
// are errors naming them.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "common/test_helpers.hpp"

namespace grains {
namespace {
namespace fs = std::filesystem;

using test::slurp;
using test::write_file;

// Three stages of different kinds, each with events (states, a creep episode,
// snapshots, perturbation repeats): about 540 000 steps of 120 disks, on one
// thread (two threads on 120 disks only wait at their barriers, and two such
// runs side by side under ctest -j2 took five times as long; the results do not
// depend on the thread count: Determinism.*).
const char* const kStudy = R"([sample]
n = 120
seed = 4
[integration]
threads = 1
[preparation]
record_every = 1000
# Damped less than the tests: a resume inside the preparation must take its zeta.
zeta = 0.7
[[stage]]
kind = "sic"
dq = 0.1
q_max = 0.2
snapshot_every = 1
[[stage]]
kind = "src"
gamma = 2e-3
eps2_max = 0.003
record_every = 400
creep_at = [0.002]
snapshot_at = [0.0015]
[[stage]]
kind = "perturb"
f0 = 2.5e-3
repeats = 2
)";

using Result = test::CommandResult;

class Run : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    tmp_.emplace("run");
    root_ = tmp_->path();
    write_file(root_ / "study.toml", kStudy);
    reference_ = grains("run study.toml --out ref -q");
  }
  static void TearDownTestSuite() { tmp_.reset(); }

  static Result grains(const std::string& args) { return test::run_grains(root_, args); }

  // Every file of the reference run, byte for byte, except the log and the
  // wall-clock time in summary.json.
  static void expect_same_outputs(const fs::path& dir) {
    std::set<std::string> names;
    for (const auto& e : fs::recursive_directory_iterator(root_ / "ref")) {
      if (e.is_regular_file()) names.insert(fs::relative(e.path(), root_ / "ref").string());
    }
    std::set<std::string> other;
    for (const auto& e : fs::recursive_directory_iterator(dir)) {
      if (e.is_regular_file()) other.insert(fs::relative(e.path(), dir).string());
    }
    EXPECT_EQ(names, other);
    EXPECT_TRUE(names.count("series.csv") && names.count("states.csv") &&
                names.count("creep.csv") && names.count("perturb.csv") &&
                names.count("snapshots/stage2_creep_1.h5") &&
                names.count("snapshots/stage1_end_contacts.vtp") && names.count("stage1_sic.png") &&
                names.count("snapshots/stage1_end.png") && names.count("snapshots/stage2_creep_1.png"));
    for (const std::string& n : names) {
      if (n == "log.txt") continue;
      std::string a = slurp(root_ / "ref" / n), b = slurp(dir / n);
      if (n == "summary.json") {
        auto cut = [](std::string& s) {
          const auto p = s.find("\"wall_seconds\"");
          if (p != std::string::npos) s.erase(p, s.find('\n', p) - p);
        };
        cut(a);
        cut(b);
      }
      EXPECT_TRUE(a == b) << n << " differs";
    }
  }

  static std::optional<test::TempDir> tmp_;
  static fs::path root_;
  static Result reference_;
};
std::optional<test::TempDir> Run::tmp_;
fs::path Run::root_;
Result Run::reference_;

// The number after "key": in a JSON text, from position pos on.
double json_number(const std::string& json, const std::string& key, std::size_t pos = 0) {
  const std::string pat = "\"" + key + "\": ";
  const auto at = json.find(pat, pos);
  return at == std::string::npos ? -1.0 : std::strtod(json.c_str() + at + pat.size(), nullptr);
}

// One test, so that the reference run is made once: its outputs, then the same
// study interrupted (at points inside every stage) and resumed, then a real SIGINT.
// --no-pictures leaves out the pictures of the snapshots, and nothing else.
TEST_F(Run, NoPicturesLeavesOutOnlyTheSnapshotPictures) {
  ASSERT_EQ(reference_.code, 0) << reference_.err;
  const Result r = grains("run study.toml --out nopic -q --no-pictures");
  ASSERT_EQ(r.code, 0) << r.err;
  std::size_t pictures = 0;
  for (const auto& e : fs::recursive_directory_iterator(root_ / "ref")) {
    if (!e.is_regular_file()) continue;
    const fs::path rel = fs::relative(e.path(), root_ / "ref");
    const bool snapshot_picture =
        rel.parent_path() == "snapshots" && rel.extension() == ".png";
    pictures += snapshot_picture;
    EXPECT_EQ(fs::exists(root_ / "nopic" / rel), !snapshot_picture) << rel;
  }
  EXPECT_GT(pictures, 3u);
  EXPECT_EQ(slurp(root_ / "ref" / "series.csv"), slurp(root_ / "nopic" / "series.csv"));
  EXPECT_TRUE(fs::exists(root_ / "nopic" / "stage1_sic.png"));  // the plots are still made
}

TEST_F(Run, InterruptedAndResumedRunsWriteTheSameBytes) {
  ASSERT_EQ(reference_.code, 0) << reference_.err;
  const std::string states = slurp(root_ / "ref" / "states.csv");
  EXPECT_EQ(states.rfind("stage,step,t,eps1,eps2,epsv,", 0), 0u);
  EXPECT_NE(states.find("steps_to_equilibrium,q_target,method,status_iterations,static_sliding,"
                        "to_sliding,to_elastic,opened,closed,substeps,corrections,imbalance,"
                        "negative_modes,min_pivot,frozen,held,relax_deps2,eps1_I,eps2_I,epsv_I,eps1_II,eps2_II,"
                        "epsv_II,young,poisson,rearranged\n"),
            std::string::npos);
  EXPECT_FALSE(fs::exists(root_ / "ref" / "checkpoint.h5"));  // removed at the end
  const std::string summary = slurp(root_ / "ref" / "summary.json");
  EXPECT_NE(summary.find("\"kind\": \"perturb\""), std::string::npos);

  // Steps of the preparation and of each stage, from the summary.
  const double total = json_number(summary, "steps");
  const auto st = summary.find("\"stages\"");
  ASSERT_NE(st, std::string::npos);
  std::vector<double> stage;
  for (std::size_t pos = st; stage.size() < 3;) {
    pos = summary.find("\"steps\": ", pos + 1);
    ASSERT_NE(pos, std::string::npos);
    stage.push_back(json_number(summary, "steps", pos));
  }
  const double prep = total - stage[0] - stage[1] - stage[2];
  ASSERT_GT(prep, 0.0);
  // Inside the SIC stage, twice in SRC (around the creep episode), in the perturbation.
  const std::vector<long> points = {
      static_cast<long>(prep + 0.5 * stage[0]), static_cast<long>(prep + stage[0] + stage[1] / 3),
      static_cast<long>(prep + stage[0] + 2 * stage[1] / 3),
      static_cast<long>(prep + stage[0] + stage[1] + stage[2] / 2)};
  // First twice inside the preparation (its checkpoint carries its progress
  // and preparation.csv goes on where it stopped), the second time with
  // periodic checkpoints on the way.
  ASSERT_GT(prep, 8000.0);
  Result r = grains("run study.toml --out cut -q --interrupt-after 2000");
  ASSERT_EQ(r.code, 130) << r.err;
  EXPECT_NE(r.err.find("the preparation; checkpoint written"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(root_ / "cut" / "checkpoint.h5"));
  EXPECT_TRUE(fs::exists(root_ / "cut" / "preparation.csv.partial"));
  r = grains("resume cut -q --checkpoint-every 0.05 --interrupt-after " +
             std::to_string(static_cast<long>(prep / 2)));
  ASSERT_EQ(r.code, 130) << r.err;
  EXPECT_NE(r.err.find("the preparation; checkpoint written"), std::string::npos) << r.err;
  r = grains("resume cut -q --interrupt-after " + std::to_string(points[0]));
  ASSERT_EQ(r.code, 130) << r.err;
  EXPECT_NE(r.err.find("grains resume cut"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(root_ / "cut" / "checkpoint.h5"));
  EXPECT_TRUE(fs::exists(root_ / "cut" / "series.csv.partial"));
  r = grains("run study.toml --out cut -q");  // not over an interrupted run
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("grains resume cut"), std::string::npos) << r.err;
  for (std::size_t k = 1; k < points.size(); ++k) {
    // Periodic checkpoints (every 0.2 s here) must not change the run either.
    r = grains("resume cut -q --checkpoint-every 0.2 --interrupt-after " + std::to_string(points[k]));
    ASSERT_EQ(r.code, 130) << points[k] << ": " << r.err;
  }
  r = grains("resume cut -q");
  ASSERT_EQ(r.code, 0) << r.err;
  expect_same_outputs(root_ / "cut");
  r = grains("resume cut -q");
  EXPECT_EQ(r.code, 2);  // nothing left to resume

  // A real SIGINT while the stages run.
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    if (::chdir(root_.c_str()) != 0) ::_exit(99);
    if (!std::freopen("/dev/null", "w", stderr)) ::_exit(97);
    ::execl(GRAINS_BINARY, GRAINS_BINARY, "run", "study.toml", "--out", "sig", "-q", nullptr);
    ::_exit(98);
  }
  for (int k = 0; k < 1500 && slurp(root_ / "sig" / "log.txt").find("stage 2") == std::string::npos;
       ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(pid, SIGINT);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  if (WEXITSTATUS(status) == 0) GTEST_SKIP() << "the run ended before the signal arrived";
  ASSERT_EQ(WEXITSTATUS(status), 130);
  EXPECT_NE(slurp(root_ / "sig" / "log.txt").find("interrupted (signal 2)"), std::string::npos);
  r = grains("resume sig -q");
  ASSERT_EQ(r.code, 0) << r.err;
  expect_same_outputs(root_ / "sig");
}

// Tests that need no reference run.
class RunInput : public Run {
 protected:
  static void SetUpTestSuite() {
    tmp_.emplace("run_input");
    root_ = tmp_->path();
    write_file(root_ / "study.toml", kStudy);
  }
};

// The same with walls (docs/model.md §5b): an interrupted and resumed run writes the
// bytes of an uninterrupted one, wall columns and wall snapshots included.
TEST_F(RunInput, WalledRunInterruptedAndResumedWritesTheSameBytes) {
  write_file(root_ / "walls.toml", R"([sample]
n = 100
seed = 2
boundary = "walls"
[contact]
mu = 0.3
wall_mu = 0.1
[preparation]
mu = 0.0
record_every = 1000
[[stage]]
kind = "sic"
dq = 0.1
q_max = 0.2
[[stage]]
kind = "src"
gamma = 2e-3
eps2_max = 0.002
record_every = 400
)");
  Result r = grains("run walls.toml --out wref -q");
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string summary = slurp(root_ / "wref" / "summary.json");
  const double total = json_number(summary, "steps");
  const std::string series = slurp(root_ / "wref" / "series.csv");
  EXPECT_NE(series.find(",sigma1_wall,sigma2_wall\n"), std::string::npos);
  EXPECT_TRUE(fs::exists(root_ / "wref" / "snapshots" / "stage2_end_walls.vtp"));
  r = grains("run walls.toml --out wcut -q --interrupt-after " +
             std::to_string(static_cast<long>(0.8 * total)));
  ASSERT_EQ(r.code, 130) << r.err;
  r = grains("resume wcut -q --interrupt-after " + std::to_string(static_cast<long>(0.95 * total)));
  ASSERT_EQ(r.code, 130) << r.err;
  r = grains("resume wcut -q");
  ASSERT_EQ(r.code, 0) << r.err;
  for (const auto& e : fs::recursive_directory_iterator(root_ / "wref")) {
    if (!e.is_regular_file()) continue;
    const fs::path rel = fs::relative(e.path(), root_ / "wref");
    if (rel == "log.txt" || rel == "summary.json") continue;
    EXPECT_TRUE(slurp(e.path()) == slurp(root_ / "wcut" / rel)) << rel << " differs";
  }
}

// [sample] from: the stages start on a prepared sample, without a preparation.
// A static stage from a study file: its states in states.csv (method 1, a
// state per target), and in summary.json the load where the stability range
// ended (q1) with the reason.
TEST_F(RunInput, StaticStageWritesItsStatesAndTheEndOfTheRange) {
  write_file(root_ / "static.toml", R"([sample]
n = 100
seed = 2
[integration]
threads = 1
[[stage]]
kind = "static"
dq = 0.05
q_max = 20
)");
  const Result r = grains("run static.toml --out st -q");
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string states = slurp(root_ / "st" / "states.csv");
  std::istringstream lines(states);
  std::string header, line;
  std::getline(lines, header);
  // The column "method": 1, the static method; 2 where a static increment's
  // solve failed and the dynamics carried it (docs/file-formats.md).
  const auto fields = [](const std::string& row) {
    std::vector<std::string> out;
    std::istringstream in(row);
    for (std::string f; std::getline(in, f, ',');) out.push_back(f);
    return out;
  };
  const std::vector<std::string> names = fields(header);
  const std::size_t col = static_cast<std::size_t>(
      std::find(names.begin(), names.end(), "method") - names.begin());
  ASSERT_LT(col, names.size()) << header;
  std::size_t rows = 0, by_static = 0;
  while (std::getline(lines, line)) {
    ++rows;
    const std::string method = fields(line).at(col);
    EXPECT_TRUE(method == "1" || method == "2") << line;
    by_static += method == "1";
  }
  EXPECT_GE(rows, 1u);
  EXPECT_GE(by_static, rows - rows / 4) << "most states by the static method itself";
  const std::string summary = slurp(root_ / "st" / "summary.json");
  EXPECT_NE(summary.find("\"range_end\": \"stage 1 (static): stability range ends at q = "),
            std::string::npos)
      << summary;
  const double q1 = json_number(summary, "q1");
  EXPECT_NEAR(q1, 0.05 * static_cast<double>(rows), 1e-9);
  EXPECT_TRUE(fs::exists(root_ / "st" / "stage1_static.png"));
}

TEST_F(RunInput, StagesStartFromASampleFile) {
  Result r = grains("prepare --out prep -q --set sample.n=100");
  ASSERT_EQ(r.code, 0) << r.err;
  write_file(root_ / "from.toml",
             "[sample]\nfrom = \"prep/sample.h5\"\n"
             "[[stage]]\nkind = \"sic\"\ndq = 0.05\nq_max = 0.1\n");
  r = grains("run from.toml --out fromrun -q");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_FALSE(fs::exists(root_ / "fromrun" / "preparation.csv"));
  const std::string states = slurp(root_ / "fromrun" / "states.csv");
  EXPECT_EQ(std::count(states.begin(), states.end(), '\n'), 3);  // header + q = 0.05, 0.1
  EXPECT_NE(slurp(root_ / "fromrun" / "summary.json").find("\"n\": 100"), std::string::npos);
}

TEST_F(RunInput, ExistingDirectoryIsRefusedWithoutForce) {
  fs::create_directories(root_ / "taken");
  write_file(root_ / "taken" / "notes.txt", "mine\n");
  Result r = grains("run study.toml --out taken -q");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--force"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(root_ / "taken" / "notes.txt"), "mine\n");
  r = grains("run study.toml --out taken -q --force");  // not a grains output: still refused
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(fs::exists(root_ / "taken" / "notes.txt"));
}

TEST_F(RunInput, FarTooLargeTimeStepStopsWithTheDiagnosis) {
  const Result r = grains("run study.toml --out unstable -q --set integration.dt_factor=0.6");
  EXPECT_EQ(r.code, 3) << r.err;
  for (const char* part : {"simulation unstable at step", "between grains", "dt_factor",
                           "too large for the stiffness"}) {
    EXPECT_NE(r.err.find(part), std::string::npos) << part << "\n" << r.err;
  }
  for (const auto& e : fs::directory_iterator(root_ / "unstable")) {
    if (e.path().extension() == ".csv" || e.path().string().ends_with(".partial")) {
      const std::string text = slurp(e.path());
      EXPECT_EQ(text.find("nan"), std::string::npos) << e.path();
      EXPECT_EQ(text.find("inf"), std::string::npos) << e.path();
    }
  }
  EXPECT_NE(slurp(root_ / "unstable" / "summary.json").find("\"error\""), std::string::npos);
  // It failed in the preparation, whose table stays incomplete (.partial).
  EXPECT_NE(r.err.find("failed in the preparation"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(root_ / "unstable" / "preparation.csv.partial"));
  EXPECT_FALSE(fs::exists(root_ / "unstable" / "preparation.csv"));
}

TEST_F(RunInput, StageKeysOutOfRangeNameTheKey) {
  struct Case {
    const char* set;
    const char* message;
  };
  const Case cases[] = {
      {"stage.2.gamma=2", "stage.2.gamma = 2: must be in (0, 1]"},
      {"stage.1.dq=0", "stage.1.dq = 0: must be nonzero"},
      {"stage.3.f0=-1", "stage.3.f0 = -1: must be in [0, 1]"},
      {"stage.3.repeats=0", "stage.3.repeats = 0: must be in [1, 1000000000]"},
      {"stage.1.stress_measure=true_stress", "stage.1.stress_measure = \"true_stress\""},
      {"stage.4.gamma=1e-3", "the study has 3 stage(s), no stage 4"},
      {"stage.1.gamma=1e-3", "key not used by this kind: 'stage.1.gamma'"},
  };
  for (const Case& c : cases) {
    const Result r = grains(std::string("run study.toml --out bad -q --set ") + c.set);
    EXPECT_EQ(r.code, 2) << c.set;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.set << "\n" << r.err;
    EXPECT_FALSE(fs::exists(root_ / "bad")) << c.set;
  }
}

}  // namespace
}  // namespace grains
