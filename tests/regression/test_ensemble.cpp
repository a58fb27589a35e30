// Regression tests of `grains ensemble`: three small samples run two at a
// time give, sample by sample, the outputs of `grains run` with the same
// seeds; a second call finishes only what is missing (a removed sample, an
// interrupted one from its checkpoint) and leaves finished samples alone; an
// invalid key fails before any sample starts; another study's directory is
// refused.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <signal.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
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

const char* const kStudy = R"([sample]
n = 80
seed = 11
[[stage]]
kind = "sic"
dq = 0.1
q_max = 0.3
)";

class Ensemble : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    tmp_.emplace("ensemble");
    root_ = tmp_->path();
    write_file(root_ / "study.toml", kStudy);
    code_ = grains("ensemble study.toml --samples 3 --jobs 2 --out ens -q");
    // The same samples one by one (one thread each, as two jobs on two cores
    // get; the engine gives the same bits for any thread count anyway).
    for (int k = 0; k < 3; ++k) {
      grains("run study.toml -q --out single" + std::to_string(k) + " --set integration.threads=1" +
             " --set sample.seed=" + std::to_string(11 + k));
    }
  }
  static void TearDownTestSuite() { tmp_.reset(); }
  // The exit code; its stderr in err_.
  static int grains(const std::string& args) {
    const test::CommandResult r = test::run_grains(root_, args);
    err_ = r.err;
    return r.code;
  }
  // Every file of a, byte for byte in b, except the log and the wall-clock
  // time and output path in summary.json.
  static void expect_same_run(const fs::path& a, const fs::path& b) {
    std::set<std::string> na, nb;
    for (const auto& e : fs::recursive_directory_iterator(a)) {
      if (e.is_regular_file()) na.insert(fs::relative(e.path(), a).string());
    }
    for (const auto& e : fs::recursive_directory_iterator(b)) {
      if (e.is_regular_file()) nb.insert(fs::relative(e.path(), b).string());
    }
    EXPECT_EQ(na, nb) << a << " vs " << b;
    EXPECT_TRUE(na.count("states.csv") && na.count("summary.json") && na.count("study.toml"));
    for (const std::string& n : na) {
      if (n == "log.txt") continue;
      std::string x = slurp(a / n), y = slurp(b / n);
      if (n == "summary.json") {
        for (std::string* s : {&x, &y}) {
          const auto p = s->find("\"wall_seconds\"");
          if (p != std::string::npos) s->erase(p, s->find('\n', p) - p);
        }
      }
      EXPECT_TRUE(x == y) << n << " differs between " << a << " and " << b;
    }
  }
  static std::optional<test::TempDir> tmp_;
  static fs::path root_;
  static int code_;
  static std::string err_;  // stderr of the last grains()
};
std::optional<test::TempDir> Ensemble::tmp_;
fs::path Ensemble::root_;
int Ensemble::code_ = -1;
std::string Ensemble::err_;

TEST_F(Ensemble, SamplesAreTheRunsOfTheirSeeds) {
  ASSERT_EQ(code_, 0) << err_;
  const std::string state = slurp(root_ / "ens" / "ensemble.json");
  for (const char* id : {"\"id\": \"000\"", "\"id\": \"001\"", "\"id\": \"002\"", "\"seed\": 13"}) {
    EXPECT_NE(state.find(id), std::string::npos) << state;
  }
  EXPECT_EQ(state.find("\"status\": \"pending\""), std::string::npos);
  for (int k = 0; k < 3; ++k) {
    expect_same_run(root_ / ("single" + std::to_string(k)), root_ / "ens" / "samples" / ("00" + std::to_string(k)));
  }
}

// --no-pictures reaches the samples: their snapshots are written, not drawn.
TEST_F(Ensemble, NoPicturesReachesTheSamples) {
  ASSERT_EQ(code_, 0);
  const fs::path drawn = root_ / "ens" / "samples" / "000" / "snapshots";
  ASSERT_TRUE(fs::exists(drawn / "stage1_end.png"));
  ASSERT_EQ(grains("ensemble study.toml --samples 1 --out nopic -q --no-pictures"), 0)
      << err_;
  const fs::path snaps = root_ / "nopic" / "samples" / "000" / "snapshots";
  EXPECT_TRUE(fs::exists(snaps / "stage1_end.h5"));
  EXPECT_FALSE(fs::exists(snaps / "stage1_end.png"));
  EXPECT_EQ(slurp(root_ / "nopic" / "samples" / "000" / "states.csv"),
            slurp(root_ / "ens" / "samples" / "000" / "states.csv"));
}

// A removed sample and an interrupted one (a checkpoint left by a run stopped
// on purpose): the same command again runs the first, resumes the second, and
// does not touch the third.
TEST_F(Ensemble, RunningItAgainFinishesOnlyWhatIsMissing) {
  ASSERT_EQ(code_, 0);
  const fs::path s = root_ / "ens" / "samples";
  const std::string aggregate = slurp(root_ / "ens" / "aggregate" / "stage1_sic.csv");
  ASSERT_FALSE(aggregate.empty());
  fs::remove_all(s / "000");
  ASSERT_NE(grains("run study.toml -q --out ens/samples/001 --force --set integration.threads=1 "
                   "--set sample.seed=12 --interrupt-after 26000"),
            0);
  ASSERT_TRUE(fs::exists(s / "001" / "checkpoint.h5"));
  const auto untouched = fs::last_write_time(s / "002" / "summary.json");
  ASSERT_EQ(grains("ensemble study.toml --samples 3 --jobs 2 --out ens -q"), 0)
      << err_;
  EXPECT_EQ(fs::last_write_time(s / "002" / "summary.json"), untouched);
  EXPECT_FALSE(fs::exists(s / "001" / "checkpoint.h5"));
  for (int k = 0; k < 3; ++k) {
    expect_same_run(root_ / ("single" + std::to_string(k)), s / ("00" + std::to_string(k)));
  }
  // The aggregate equals that of the uninterrupted ensemble.
  EXPECT_EQ(slurp(root_ / "ens" / "aggregate" / "stage1_sic.csv"), aggregate);
}

// SIGINT to the ensemble process alone (kill, a batch system's signal; not
// the terminal's, which reaches the whole process group): it reaches the
// samples, which checkpoint, and the ensemble exits 130 at once instead of
// waiting for them to finish (each would take about a minute).
TEST_F(Ensemble, SignalToTheEnsembleAloneStopsItsSamples) {
  write_file(root_ / "slow.toml",
             "[sample]\nn = 100\nseed = 3\n[[stage]]\nkind = \"src\"\n"
             "gamma = 1e-5\neps2_max = 0.05\nrecord_every = 100000\n");
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    if (::chdir(root_.c_str()) != 0) ::_exit(99);
    if (!std::freopen("/dev/null", "w", stderr)) ::_exit(97);
    ::execl(GRAINS_BINARY, GRAINS_BINARY, "ensemble", "slow.toml", "--samples", "2", "--jobs", "2",
            "--out", "slow", "-q", nullptr);
    ::_exit(98);
  }
  const fs::path s = root_ / "slow" / "samples";
  for (int k = 0; k < 3000 && !(fs::exists(s / "000" / "checkpoint.h5") &&
                                fs::exists(s / "001" / "checkpoint.h5"));
       ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(fs::exists(s / "000" / "checkpoint.h5"));  // both past their preparation
  const auto t0 = std::chrono::steady_clock::now();
  ::kill(pid, SIGINT);
  int status = 0;
  ::waitpid(pid, &status, 0);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 130);
  EXPECT_LT(took, 20.0);
  const std::string state = slurp(root_ / "slow" / "ensemble.json");
  EXPECT_EQ(state.find("\"status\": \"done\""), std::string::npos) << state;
  EXPECT_EQ(state.find("\"status\": \"running\""), std::string::npos) << state;
  EXPECT_NE(state.find("\"status\": \"pending\""), std::string::npos) << state;  // to be resumed
  for (const char* id : {"000", "001"}) {
    EXPECT_TRUE(fs::exists(s / id / "checkpoint.h5")) << id;  // resumable, not finished
  }
  fs::remove_all(root_ / "slow");
}

// The identity of an ensemble is its parsed study: comments and layout of the
// file may change, and more samples extend it; finished samples stay.
TEST_F(Ensemble, EditedCommentsAndMoreSamplesKeepTheEnsemble) {
  ASSERT_EQ(code_, 0);
  fs::remove_all(root_ / "grow");
  fs::copy(root_ / "ens", root_ / "grow", fs::copy_options::recursive);
  write_file(root_ / "commented.toml",
             std::string("# the same study, commented and spaced\n\n") + kStudy + "\n# end\n");
  const fs::path s = root_ / "grow" / "samples";
  const auto untouched = fs::last_write_time(s / "002" / "summary.json");
  ASSERT_EQ(grains("ensemble commented.toml --samples 4 --jobs 2 --out grow -q"), 0)
      << err_;
  EXPECT_EQ(fs::last_write_time(s / "002" / "summary.json"), untouched);
  EXPECT_TRUE(fs::exists(s / "003" / "summary.json"));
  EXPECT_NE(slurp(root_ / "grow" / "ensemble.json").find("\"seed\": 14"), std::string::npos);
  // Another value is another ensemble, however it is written.
  EXPECT_EQ(grains("ensemble commented.toml --samples 4 --out grow -q --set contact.mu=0.3"), 2);
  EXPECT_EQ(grains("ensemble commented.toml --samples 4 --out grow -q --set contact.mu=0.50"), 0)
      << err_;
  fs::remove_all(root_ / "grow");
}

TEST_F(Ensemble, InvalidKeyFailsBeforeAnySampleStarts) {
  EXPECT_EQ(grains("ensemble study.toml --samples 2 --out bad -q --set contact.kappa=-1"), 2);
  EXPECT_NE(err_.find("contact.kappa = -1"), std::string::npos);
  EXPECT_FALSE(fs::exists(root_ / "bad"));
}

TEST_F(Ensemble, AnotherStudysDirectoryIsRefused) {
  ASSERT_EQ(code_, 0);
  EXPECT_EQ(grains("ensemble study.toml --samples 3 --out ens -q --set contact.mu=0.3"), 2);
  EXPECT_NE(err_.find("holds an ensemble of another study"), std::string::npos);
  EXPECT_TRUE(fs::exists(root_ / "ens" / "samples" / "002" / "summary.json"));
}

// Aggregation on synthetic curves: q_k = 1 + c_k eps_2 with c = 1, 2, 3, 4
// (mean 1 + 2.5 eps_2, r.m.s. deviation sqrt(1.25) eps_2), eps_v_k = k (mean
// 1.5, r.m.s. sqrt(1.25)), sampled at different eps_2 by each sample and over
// different ranges; a failed sample is left out.
TEST_F(Ensemble, AggregateGivesTheMeanAndDeviationOfSyntheticCurves) {
  const fs::path d = root_ / "synthetic";
  fs::remove_all(d);
  for (int k = 0; k < 5; ++k) {
    const fs::path s = d / "samples" / ("00" + std::to_string(k));
    fs::create_directories(s);
    write_file(s / "summary.json",
               std::string(k == 4 ? "{\n  \"error\": \"unstable\",\n" : "{\n") +
                   "  \"stages\": [\n    {\n      \"index\": 1,\n      \"kind\": \"src\"\n    }\n  ]\n}\n");
    std::ofstream csv(s / "series.csv");
    csv.precision(17);
    csv << "stage,eps2,q,epsv\n";
    const double c = 1.0 + k, top = 0.01 + 0.001 * k;  // each its own range and spacing
    for (int r = 0; r <= 40 + 7 * k; ++r) {
      const double e = top * r / (40 + 7 * k);
      csv << 1 << "," << e << "," << 1.0 + c * e << "," << (k == 4 ? 100.0 : static_cast<double>(k)) << "\n";
    }
  }
  ASSERT_EQ(grains("aggregate synthetic --points 11 -q"), 0) << err_;
  std::ifstream in(d / "aggregate" / "stage1_src.csv");
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line.rfind("eps2,samples,q_mean,q_rms,epsv_mean,epsv_rms,", 0), 0u) << line;
  int rows = 0;
  double last = 0.0;
  while (std::getline(in, line)) {
    std::vector<double> v;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) v.push_back(std::strtod(c.c_str(), nullptr));
    ASSERT_GE(v.size(), 6u);
    const double e = v[0];
    EXPECT_EQ(v[1], 4.0);
    EXPECT_NEAR(v[2], 1.0 + 2.5 * e, 1e-12);
    EXPECT_NEAR(v[3], std::sqrt(1.25) * e, 1e-12);
    EXPECT_NEAR(v[4], 1.5, 1e-12);
    EXPECT_NEAR(v[5], std::sqrt(1.25), 1e-12);
    last = e;
    ++rows;
  }
  EXPECT_EQ(rows, 11);
  EXPECT_NEAR(last, 0.01, 1e-15);  // the range every finished sample covers
}

// A [sweep]: the product of its lists times the samples, each point's
// samples p<pp>_<id> with the point's values and the same seeds; a sample is
// `grains run` with those values; every point aggregated, with the band width
// per point and its fit against N.
TEST_F(Ensemble, SweepRunsTheProductOfItsListsTimesTheSamples) {
  write_file(root_ / "sweep.toml", std::string(kStudy) + R"([sweep]
"sample.n" = [40, 60]
"contact.mu" = [0.3, 0.5]
)");
  ASSERT_EQ(grains("ensemble sweep.toml --samples 2 --jobs 2 --out sw -q"), 0) << err_;
  const fs::path d = root_ / "sw";
  for (int p = 0; p < 4; ++p) {
    for (int k = 0; k < 2; ++k) {
      const fs::path s = d / "samples" / ("p0" + std::to_string(p) + "_00" + std::to_string(k));
      ASSERT_TRUE(fs::exists(s / "summary.json")) << s;
      const std::string study = slurp(s / "study.toml");
      // The last key varies fastest: p = 2 n-index + mu-index.
      EXPECT_NE(study.find(p < 2 ? "n = 40" : "n = 60"), std::string::npos) << s;
      EXPECT_NE(study.find(p % 2 == 0 ? "mu = 0.3" : "mu = 0.5"), std::string::npos) << s;
      EXPECT_NE(study.find("seed = " + std::to_string(11 + k)), std::string::npos) << s;
    }
    EXPECT_TRUE(fs::exists(d / "aggregate" / ("p0" + std::to_string(p)) / "stage1_sic.csv")) << p;
  }
  ASSERT_EQ(grains("run study.toml -q --out single_p2 --set integration.threads=1 --set sample.n=60 "
                   "--set contact.mu=0.3 --set sample.seed=12"),
            0);
  expect_same_run(root_ / "single_p2", d / "samples" / "p02_001");
  const std::string band = slurp(d / "aggregate" / "band_width.csv");
  EXPECT_EQ(std::count(band.begin(), band.end(), '\n'), 5) << band;
  EXPECT_NE(slurp(d / "aggregate" / "band_width_fit.json").find("\"exponent\""), std::string::npos);
}

TEST_F(Ensemble, SweepWithAnInvalidKeyOrValueFailsBeforeAnySampleStarts) {
  write_file(root_ / "badsweep.toml", std::string(kStudy) + "[sweep]\n\"contact.kapa\" = [1e4, 1e5]\n");
  EXPECT_EQ(grains("ensemble badsweep.toml --samples 2 --out bs -q"), 2);
  EXPECT_NE(err_.find("unknown key 'contact.kapa'"), std::string::npos)
      << err_;
  EXPECT_FALSE(fs::exists(root_ / "bs"));
  write_file(root_ / "badvalue.toml", std::string(kStudy) + "[sweep]\n\"contact.kappa\" = [1e4, -5]\n");
  EXPECT_EQ(grains("ensemble badvalue.toml --samples 2 --out bv -q"), 2);
  EXPECT_NE(err_.find("sweep point 1 (contact.kappa=-5): contact.kappa = -5"),
            std::string::npos)
      << err_;
  EXPECT_FALSE(fs::exists(root_ / "bv"));
}

}  // namespace
}  // namespace grains
