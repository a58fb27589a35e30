// Regression tests of the `grains` program: exit codes and messages for bad
// input (commands.hpp: 2 bad input, 3 simulation failed), the files of a
// successful `prepare` (docs/file-formats.md) and the `bench` output line.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "common.hpp"
#include "common/test_helpers.hpp"
#include "io/config.hpp"
#include "io/hdf5_sample.hpp"

namespace grains {
namespace {
namespace fs = std::filesystem;

using test::kBenchSample;
using test::slurp;
using test::write_file;

std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, sep)) out.push_back(cell);
  return out;
}

// The number after "key": in a flat JSON object (NaN if absent).
double json_number(const std::string& json, const std::string& key) {
  const std::string pat = "\"" + key + "\":";
  const auto pos = json.find(pat);
  if (pos == std::string::npos) return std::nan("");
  return std::strtod(json.c_str() + pos + pat.size(), nullptr);
}

using Result = test::CommandResult;

// Each test in its own temporary directory, the working directory of the program.
class Cli : public ::testing::Test {
 protected:
  Result grains(const std::string& args) { return test::run_grains(dir_, args); }

  // Expects exit code 2, every part in stderr, and no output directory.
  void expect_bad_input(const std::string& args, const std::vector<std::string>& parts) {
    const Result r = grains(args);
    EXPECT_EQ(r.code, 2) << args << "\n" << r.err;
    for (const auto& p : parts) {
      EXPECT_NE(r.err.find(p), std::string::npos) << args << ": stderr lacks '" << p << "':\n" << r.err;
    }
    EXPECT_FALSE(fs::exists(dir_ / "out")) << args << ": output written despite the error";
  }

  const test::TempDir tmp_{"cli"};
  const fs::path dir_ = tmp_.path();
};

TEST_F(Cli, OutOfRangeOverridesNameKeyAndRange) {
  expect_bad_input("prepare --out out --set contact.kappa=-1",
                   {"contact.kappa = -1: must be in [1, 1e+09]"});
  expect_bad_input("prepare --out out --set contact.zeta=1.5", {"contact.zeta = 1.5: must be in [0, 1]"});
  expect_bad_input("prepare --out out --set contact.mu=-0.1", {"contact.mu = -0.1: must be in [0, 100]"});
  expect_bad_input("prepare --out out --set sample.n=1", {"sample.n = 1", "[2, 100000000]"});
  expect_bad_input("prepare --out out --set preparation.phi_gas=0.7", {"preparation.phi_gas", "(0, 0.5]"});
  expect_bad_input("prepare --out out --set contact.lever_arm=foo",
                   {"contact.lever_arm", "\"radius\", \"contact_point\""});
  expect_bad_input("prepare --out out --set contact.kapa=3", {"unknown key 'contact.kapa'", "kappa"});
  expect_bad_input("prepare --out out --set kappa", {"override 'kappa'"});
}

TEST_F(Cli, UnknownKeyInAStudyFile) {
  write_file(dir_ / "study.toml", "[sample]\nn = 100\n\n[contact]\nkapa = 3.0\n");
  expect_bad_input("prepare study.toml --out out",
                   {"unknown key 'contact.kapa'", "allowed in [contact]", "kappa"});
  write_file(dir_ / "study.toml", "[contacts]\nkappa = 3.0\n");
  expect_bad_input("prepare study.toml --out out", {"unknown section [contacts]"});
}

TEST_F(Cli, MalformedTomlGivesTheLine) {
  write_file(dir_ / "study.toml", "[sample]\nn = 100\nseed = = 3\n");
  expect_bad_input("prepare study.toml --out out", {"study.toml:3:"});
}

TEST_F(Cli, WrongTypeAndMissingStudyFile) {
  write_file(dir_ / "study.toml", "[sample]\nn = 1.5\n");
  expect_bad_input("prepare study.toml --out out", {"sample.n = 1.5", "integer"});
  expect_bad_input("prepare nosuch.toml --out out", {"nosuch.toml", "no such file"});
}

TEST_F(Cli, MissingSampleFile) {
  expect_bad_input("prepare --out out --set sample.from=/nonexistent.txt",
                   {"sample.from", "/nonexistent.txt", "does not exist"});
  expect_bad_input("prepare --out out --set sample.from=/nonexistent.h5", {"/nonexistent.h5"});
}

TEST_F(Cli, BenchWithAMissingOrBadSample) {
  Result r = grains("bench --sample missing.txt --steps 5");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("missing.txt"), std::string::npos) << r.err;
  EXPECT_EQ(r.out.find("particle_steps_per_second"), std::string::npos);
  write_file(dir_ / "bad.txt", "10 10\n1 2\n");
  r = grains("bench --sample bad.txt --steps 5");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("bad.txt"), std::string::npos) << r.err;
  r = grains("bench --steps 5");  // --sample is required
  EXPECT_EQ(r.code, 2) << r.err;
  r = grains("bench --sample " + std::string(kBenchSample) + " --steps 5 --threads 0");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("--threads"), std::string::npos) << r.err;
  r = grains("bench --sample " + std::string(kBenchSample) + " --steps 5 --domain-grains 32");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("--domain-grains = 32"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("in [64, 1000000]"), std::string::npos) << r.err;
  r = grains("frobnicate");
  EXPECT_EQ(r.code, 2) << r.err;
}

TEST_F(Cli, ExistingOutputDirectoryIsNotTouchedWithoutForce) {
  fs::create_directories(dir_ / "out" / "sub");
  write_file(dir_ / "out" / "keep.txt", "precious\n");
  write_file(dir_ / "out" / "sub" / "deep.txt", "also\n");
  const auto t0 = fs::last_write_time(dir_ / "out" / "keep.txt");
  const Result r = grains("prepare --out out --set sample.n=50 --set integration.threads=1");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("--force"), std::string::npos) << r.err;
  std::vector<std::string> names;
  for (const auto& e : fs::recursive_directory_iterator(dir_ / "out"))
    names.push_back(fs::relative(e.path(), dir_ / "out").string());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"keep.txt", "sub", "sub/deep.txt"}));
  EXPECT_EQ(slurp(dir_ / "out" / "keep.txt"), "precious\n");
  EXPECT_EQ(slurp(dir_ / "out" / "sub" / "deep.txt"), "also\n");
  EXPECT_EQ(fs::last_write_time(dir_ / "out" / "keep.txt"), t0);
  // A file in the way is refused too.
  write_file(dir_ / "file", "x");
  const Result f = grains("prepare --out file --set sample.n=50");
  EXPECT_EQ(f.code, 2) << f.err;
  EXPECT_EQ(slurp(dir_ / "file"), "x");
}

TEST_F(Cli, ForceDoesNotReplaceADirectoryThatIsNotAGrainsOutput) {
  fs::create_directories(dir_ / "out");
  write_file(dir_ / "out" / "keep.txt", "precious\n");
  const Result r = grains("prepare --out out --force --set sample.n=50 --set integration.threads=1");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("not a grains output directory"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(dir_ / "out" / "keep.txt"), "precious\n");
  EXPECT_FALSE(fs::exists(dir_ / "out" / "summary.json"));
}

constexpr const char* kSmallStudy =
    "# a small study\n"
    "[sample]\nn = 150\nseed = 3\n"
    "[contact]\nkappa = 1e4\nmu = 0.5\n"
    "[integration]\nthreads = 1\n"
    "[preparation]\nmu = 0.15\nrecord_every = 1000\n";

// A cell whose sides weigh more than kRingingCellMass grain masses in all
// (cell.mass_factor x n) is said to ring, by `run` and by `prepare`, with the
// product and the mass factor that avoids it; not for the default at this
// size, nor between walls (whose masses are wall_mass_factor's).
TEST_F(Cli, AHeavyCellIsSaidToRing) {
  write_file(dir_ / "study.toml", kSmallStudy);
  const std::string note = "cell.mass_factor x n = 4500 (cell.mass_factor = 30, 150 grains), above 1000";
  Result r = grains("run study.toml --out heavy --interrupt-after 1 --set cell.mass_factor=30");
  EXPECT_EQ(r.code, 130) << r.err;
  EXPECT_NE(r.err.find(note), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("cell.mass_factor near 0.67 (x n = 100)"), std::string::npos) << r.err;
  EXPECT_NE(slurp(dir_ / "heavy" / "log.txt").find(note), std::string::npos);
  r = grains("prepare study.toml --out heavy_prep --set cell.mass_factor=30 --set preparation.max_steps=10");
  EXPECT_EQ(r.code, 3) << r.err;
  EXPECT_NE(r.err.find("grains prepare: note: " + std::string(note)), std::string::npos) << r.err;
  r = grains("run study.toml --out light --interrupt-after 1 --set cell.mass_factor=6");  // x n = 900
  EXPECT_EQ(r.code, 130) << r.err;
  EXPECT_EQ(r.err.find("cell.mass_factor x n"), std::string::npos) << r.err;
  r = grains("run study.toml --out walls --interrupt-after 1 --set cell.mass_factor=30 "
             "--set sample.boundary=walls");
  EXPECT_EQ(r.code, 130) << r.err;
  EXPECT_EQ(r.err.find("cell.mass_factor x n"), std::string::npos) << r.err;
}

TEST_F(Cli, PrepareWritesTheFourFiles) {
  write_file(dir_ / "study.toml", kSmallStudy);
  const Result r = grains("prepare study.toml --out out --quiet");
  ASSERT_EQ(r.code, 0) << r.err;
  const fs::path out = dir_ / "out";
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(out)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"sample.h5", "series.csv", "study.toml", "summary.json"}));

  const std::string summary = slurp(out / "summary.json");
  for (const char* key : {"phi", "z", "x0", "xs", "ec", "f2", "fmax", "torque_max", "pressure", "steps",
                          "wall_seconds", "n"}) {
    EXPECT_FALSE(std::isnan(json_number(summary, key))) << key << " missing in\n" << summary;
  }
  EXPECT_EQ(json_number(summary, "n"), 150.0);
  EXPECT_NEAR(json_number(summary, "pressure"), 1.0, 1e-4);
  EXPECT_GT(json_number(summary, "phi"), 0.78);
  EXPECT_LT(json_number(summary, "phi"), 0.88);
  EXPECT_GT(json_number(summary, "z"), 3.0);
  EXPECT_LT(json_number(summary, "z"), 4.0);
  EXPECT_LT(json_number(summary, "fmax"), 1e-4);
  EXPECT_LT(json_number(summary, "torque_max"), 1e-4);
  EXPECT_GE(json_number(summary, "x0"), 0.0);
  EXPECT_LT(json_number(summary, "x0"), 0.3);
  EXPECT_GT(json_number(summary, "steps"), 1000.0);
  EXPECT_GT(json_number(summary, "wall_seconds"), 0.0);
  EXPECT_NE(summary.find("\"equilibrium\": true"), std::string::npos) << summary;

  // series.csv: header, the initial row, one row per 1000 steps, the final row.
  const std::vector<std::string> csv = lines(slurp(out / "series.csv"));
  ASSERT_GE(csv.size(), 3u);
  const std::vector<std::string> header = split(csv[0], ',');
  auto col = [&](const std::string& name) {
    return static_cast<std::size_t>(std::find(header.begin(), header.end(), name) - header.begin());
  };
  for (const char* name : {"t", "phi", "p", "z", "ec", "f2", "step"}) {
    EXPECT_LT(col(name), header.size()) << name << " not in " << csv[0];
  }
  const double steps = json_number(summary, "steps");
  EXPECT_EQ(csv.size(), 1u + 1u + static_cast<std::size_t>(steps) / 1000u + 1u);
  double last_step = -1.0;
  for (std::size_t k = 1; k < csv.size(); ++k) {
    const std::vector<std::string> row = split(csv[k], ',');
    ASSERT_EQ(row.size(), header.size()) << csv[k];
    const double step = std::stod(row[col("step")]);
    EXPECT_GE(step, last_step);
    last_step = step;
  }
  const std::vector<std::string> final_row = split(csv.back(), ',');
  EXPECT_EQ(std::stod(final_row[col("step")]), steps);
  EXPECT_EQ(std::stod(final_row[col("phi")]), json_number(summary, "phi"));
  EXPECT_EQ(std::stod(final_row[col("z")]), json_number(summary, "z"));
  EXPECT_EQ(std::stod(split(csv[1], ',')[col("phi")]), std::stod(split(csv[1], ',')[col("phi")]));
  EXPECT_NEAR(std::stod(split(csv[1], ',')[col("phi")]), 0.2, 1e-12);  // the gas

  // study.toml: every key written, the same study as the input plus defaults.
  const std::string written = slurp(out / "study.toml");
  EXPECT_NE(written.find("kappa = "), std::string::npos);
  EXPECT_NE(written.find("lever_arm = \"radius\""), std::string::npos);
  EXPECT_NE(written.find("tol_stress = "), std::string::npos);
  const io::Study expected = io::parse_study(kSmallStudy);
  EXPECT_EQ(io::parse_study(written), expected);
  EXPECT_EQ(expected.sample.n, 150);
  EXPECT_EQ(expected.preparation.record_every, 1000);
  EXPECT_EQ(expected.contact.kt_ratio, io::default_study().contact.kt_ratio);

  // sample.h5: 150 grains with their contacts, the seed among the attributes.
  const io::SampleFile f = io::read_sample_h5(out / "sample.h5");
  EXPECT_EQ(f.state.size(), 150u);
  EXPECT_GT(f.state.contact_i.size(), 150u);
  ASSERT_TRUE(f.attributes.count("seed"));
  EXPECT_EQ(std::get<std::int64_t>(f.attributes.at("seed")), 3);
  EXPECT_EQ(f.state.steps, static_cast<std::uint64_t>(steps));

  // The same command again is refused (the directory is not empty), --force replaces it.
  const std::string before = slurp(out / "summary.json");
  EXPECT_EQ(grains("prepare study.toml --out out --quiet").code, 2);
  EXPECT_EQ(slurp(out / "summary.json"), before);
  write_file(out / "stale.txt", "old");
  const Result again = grains("prepare study.toml --out out --quiet --force --set sample.n=60");
  EXPECT_EQ(again.code, 0) << again.err;
  EXPECT_FALSE(fs::exists(out / "stale.txt"));
  EXPECT_EQ(json_number(slurp(out / "summary.json"), "n"), 60.0);
}

TEST_F(Cli, NoEquilibriumWithinMaxStepsExitsWithThree) {
  const Result r = grains(
      "prepare --out out --quiet --set sample.n=60 --set integration.threads=1 --set "
      "preparation.max_steps=300");
  EXPECT_EQ(r.code, 3) << r.err;
  EXPECT_NE(r.err.find("no equilibrium after 300 steps"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("preparation.max_steps"), std::string::npos) << r.err;
  const std::string summary = slurp(dir_ / "out" / "summary.json");
  EXPECT_NE(summary.find("\"equilibrium\": false"), std::string::npos) << summary;
  EXPECT_EQ(json_number(summary, "steps"), 300.0);
  // The last state is kept, under a name that says it failed, and refused as
  // a starting sample.
  EXPECT_FALSE(fs::exists(dir_ / "out" / "sample.h5"));
  ASSERT_TRUE(fs::exists(dir_ / "out" / "sample.failed.h5"));
  const Result again = grains("run --out again --quiet --set sample.from=out/sample.failed.h5");
  EXPECT_EQ(again.code, 2) << again.err;
  EXPECT_NE(again.err.find("did not reach equilibrium"), std::string::npos) << again.err;
  EXPECT_FALSE(fs::exists(dir_ / "again"));  // refused before any output
}

TEST_F(Cli, BenchPrintsTheThroughput) {
  const Result r = grains("bench --sample " + std::string(kBenchSample) + " --steps 20 --threads 1");
  ASSERT_EQ(r.code, 0) << r.err;
  const std::vector<std::string> out = lines(r.out);
  ASSERT_FALSE(out.empty());
  const std::string prefix = "particle_steps_per_second: ";
  ASSERT_EQ(out.back().rfind(prefix, 0), 0u) << out.back();
  char* end = nullptr;
  const std::string number = out.back().substr(prefix.size());
  const double rate = std::strtod(number.c_str(), &end);
  EXPECT_EQ(*end, '\0') << out.back();
  EXPECT_GT(rate, 0.0);
  EXPECT_TRUE(std::isfinite(rate));
  EXPECT_NE(r.out.find("run 1: 20 steps of 5600 disks"), std::string::npos) << r.out;
  // 5600 disks, integration.domain_grains = 256: the power of two of about
  // n / 256 grains each (5600 / 16 = 350).
  EXPECT_NE(r.out.find("16 force domains"), std::string::npos) << r.out;
  const Result r2 = grains("bench --sample " + std::string(kBenchSample) +
                           " --steps 20 --threads 1 --domain-grains 1024");
  ASSERT_EQ(r2.code, 0) << r2.err;
  EXPECT_NE(r2.out.find("4 force domains"), std::string::npos) << r2.out;
}

TEST_F(Cli, VersionAndHelp) {
  Result r = grains("--version");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE((r.out + r.err).find("grains "), std::string::npos);
  r = grains("");
  EXPECT_EQ(r.code, 2);  // a subcommand is required
}

// The progress line's ETA is the pace of this session: a stage resumed at
// 56.9% that reached 73.8% after 540 s has 837 s to go, not the 192 s that
// the stage's whole fraction over this session's time promised (the tenth
// session's resume of the 10^6-disk study said "ETA 4m26s" with 14 minutes
// left).
TEST(ProgressLine, TheTimeLeftIsThePaceOfThisSession) {
  EXPECT_NEAR(app::remaining_seconds(540.0, 0.569, 0.738), 540.0 * 0.262 / 0.169, 1e-9);
  EXPECT_NEAR(app::remaining_seconds(100.0, 0.0, 0.25), 300.0, 1e-12);  // a fresh stage
  EXPECT_TRUE(std::isnan(app::remaining_seconds(100.0, 0.5, 0.5)));    // no progress yet
  EXPECT_TRUE(std::isnan(app::remaining_seconds(100.0, 0.5, 0.4)));    // a step back
  EXPECT_TRUE(std::isnan(app::remaining_seconds(100.0, 0.2, 1.0)));    // done
  EXPECT_EQ(app::duration_text(app::remaining_seconds(540.0, 0.569, 0.738)), "13m57s");
  EXPECT_EQ(app::duration_text(42.4), "42s");
  EXPECT_EQ(app::duration_text(9060.0), "2h31m");
  EXPECT_EQ(app::duration_text(std::nan("")), "?");
}

}  // namespace
}  // namespace grains
