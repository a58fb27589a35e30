// Unit tests of the study file: defaults, parsing, overrides, round trip
// through to_toml, and the exact text of every kind of error (src/io/config.*).
#include <gmock/gmock.h>
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <sstream>
#include <set>
#include <string>
#include <vector>

#include "common/test_helpers.hpp"
#include "io/config.hpp"
#include "io/study_params.hpp"
#include "io/sweep.hpp"

namespace grains::io {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

// Message of the ConfigError thrown by f; fails the test if none is thrown.
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a ConfigError: " << e.what();
    return {};
  }
  ADD_FAILURE() << "no ConfigError thrown";
  return {};
}

std::string parse_error(const std::string& text, const std::vector<std::string>& overrides = {}) {
  return error_of([&] { parse_study(text, overrides); });
}

// Field-by-field comparison, so a failure names the field (operator== is checked too).
void expect_same(const Study& a, const Study& b) {
  EXPECT_EQ(a.sample.n, b.sample.n);
  EXPECT_EQ(a.sample.seed, b.sample.seed);
  EXPECT_EQ(a.sample.from, b.sample.from);
  EXPECT_EQ(a.contact.kappa, b.contact.kappa);
  EXPECT_EQ(a.contact.kt_ratio, b.contact.kt_ratio);
  EXPECT_EQ(a.contact.mu, b.contact.mu);
  EXPECT_EQ(a.contact.zeta, b.contact.zeta);
  EXPECT_EQ(a.contact.lever_arm, b.contact.lever_arm);
  EXPECT_EQ(a.integration.dt_factor, b.integration.dt_factor);
  EXPECT_EQ(a.integration.threads, b.integration.threads);
  EXPECT_EQ(a.integration.skin, b.integration.skin);
  EXPECT_EQ(a.integration.cell_mass_factor, b.integration.cell_mass_factor);
  EXPECT_EQ(a.preparation.mu_prep, b.preparation.mu_prep);
  EXPECT_EQ(a.sample.phi_gas, b.sample.phi_gas);
  EXPECT_EQ(a.preparation.pressure, b.preparation.pressure);
  EXPECT_EQ(a.preparation.tol.force, b.preparation.tol.force);
  EXPECT_EQ(a.preparation.tol.torque, b.preparation.tol.torque);
  EXPECT_EQ(a.preparation.tol.stress, b.preparation.tol.stress);
  EXPECT_EQ(a.preparation.max_steps, b.preparation.max_steps);
  EXPECT_EQ(a.preparation.check_every, b.preparation.check_every);
  EXPECT_EQ(a.preparation.record_every, b.preparation.record_every);
  EXPECT_TRUE(a == b);
}

TEST(ConfigDefaults, EqualDocumentedValues) {
  const Study s = default_study();
  EXPECT_EQ(s.sample.n, 1400);
  EXPECT_EQ(s.sample.seed, 1);
  EXPECT_EQ(s.sample.from, "");
  EXPECT_EQ(s.contact.kappa, 1e4);
  EXPECT_EQ(s.contact.kt_ratio, 1.0);
  EXPECT_EQ(s.contact.mu, 0.5);
  EXPECT_EQ(s.contact.zeta, 1.0);
  EXPECT_EQ(s.contact.lever_arm, LeverArm::radius);
  EXPECT_EQ(s.integration.dt_factor, 0.02);
  EXPECT_EQ(s.integration.threads, 0);
  EXPECT_EQ(s.integration.skin, 0.1);
  EXPECT_EQ(s.integration.domain_grains, 256);
  EXPECT_EQ(s.integration.cell_mass_factor, 0.01);
  EXPECT_EQ(s.preparation.mu_prep, 0.15);
  EXPECT_EQ(s.sample.phi_gas, 0.2);
  EXPECT_EQ(s.preparation.pressure, 1.0);
  EXPECT_EQ(s.preparation.tol.force, 1e-4);
  EXPECT_EQ(s.preparation.tol.torque, 1e-4);
  EXPECT_EQ(s.preparation.tol.stress, 1e-4);
  EXPECT_EQ(s.preparation.max_steps, 20000000);
  EXPECT_EQ(s.preparation.check_every, 200);
  EXPECT_EQ(s.preparation.record_every, 2000);
  EXPECT_NO_THROW(validate(s));
}

TEST(ConfigParse, EmptyTextGivesDefaults) {
  expect_same(parse_study(""), default_study());
  expect_same(parse_study("[contact]\n"), default_study());
}

TEST(ConfigParse, FullStudy) {
  const Study s = parse_study(R"(
[sample]
n = 5600
seed = 42
from = "samples/dense.h5"

[contact]
kappa = 1e5
kt_ratio = 0.5
mu = 0.25
zeta = 0.0
lever_arm = "contact_point"

[integration]
dt_factor = 0.01
threads = 8
skin = 0.2

[cell]
mass_factor = 0.5

[preparation]
mu = 0.0
phi_gas = 0.3
pressure = 2.5
tol_force = 1e-5
tol_torque = 2e-5
tol_stress = 3e-5
max_steps = 1_000_000
check_every = 100
record_every = 500
)");
  EXPECT_EQ(s.sample.n, 5600);
  EXPECT_EQ(s.sample.seed, 42);
  EXPECT_EQ(s.sample.from, "samples/dense.h5");
  EXPECT_EQ(s.contact.kappa, 1e5);
  EXPECT_EQ(s.contact.kt_ratio, 0.5);
  EXPECT_EQ(s.contact.mu, 0.25);
  EXPECT_EQ(s.contact.zeta, 0.0);
  EXPECT_EQ(s.contact.lever_arm, LeverArm::contact_point);
  EXPECT_EQ(s.integration.dt_factor, 0.01);
  EXPECT_EQ(s.integration.threads, 8);
  EXPECT_EQ(s.integration.skin, 0.2);
  EXPECT_EQ(s.integration.cell_mass_factor, 0.5);
  EXPECT_EQ(s.preparation.mu_prep, 0.0);
  EXPECT_EQ(s.sample.phi_gas, 0.3);
  EXPECT_EQ(s.preparation.pressure, 2.5);
  EXPECT_EQ(s.preparation.tol.force, 1e-5);
  EXPECT_EQ(s.preparation.tol.torque, 2e-5);
  EXPECT_EQ(s.preparation.tol.stress, 3e-5);
  EXPECT_EQ(s.preparation.max_steps, 1000000);
  EXPECT_EQ(s.preparation.check_every, 100);
  EXPECT_EQ(s.preparation.record_every, 500);
  // Left out: the preparation is damped as the tests are (as before the key existed).
  EXPECT_EQ(s.preparation.zeta_prep, 0.0);
  EXPECT_EQ(s.integration.dt, 0.0);  // dt from dt_factor
}

// preparation.zeta: its own value where given (file or override), else
// contact.zeta's; written back explicitly, so that the file reads the same.
TEST(ConfigParse, PreparationZetaFollowsContactZetaUnlessGiven) {
  EXPECT_EQ(parse_study("[contact]\nzeta = 0.25\n").preparation.zeta_prep, 0.25);
  EXPECT_EQ(parse_study("").preparation.zeta_prep, 1.0);
  const Study own = parse_study("[contact]\nzeta = 0.0\n[preparation]\nzeta = 1.0\n");
  EXPECT_EQ(own.contact.zeta, 0.0);
  EXPECT_EQ(own.preparation.zeta_prep, 1.0);
  const Study over = parse_study("[contact]\nzeta = 0.0\n", {"preparation.zeta=0.5"});
  EXPECT_EQ(over.preparation.zeta_prep, 0.5);
  const std::string text = to_toml(own, "0.1.0");
  EXPECT_NE(text.find("\nzeta = 1.0 "), std::string::npos) << text;
  expect_same(parse_study(text), own);
  // The library's preparation gets both dampings.
  const PreparationParams pp = preparation_params(own);
  EXPECT_EQ(pp.zeta_prep, 1.0);
  EXPECT_EQ(pp.zeta_test, 0.0);
  EXPECT_EQ(parse_error("[preparation]\nzeta = 1.5\n"), "preparation.zeta = 1.5: must be in [0, 1]");
}

TEST(ConfigParse, ExactTimeStep) {
  const Study s = parse_study("[integration]\ndt = 0.0031415926535897933\n");
  EXPECT_EQ(s.integration.dt, 0.0031415926535897933);
  expect_same(parse_study(to_toml(s, "0.1.0")), s);
  EXPECT_EQ(parse_error("[integration]\ndt = -1e-3\n"), "integration.dt = -0.001: must be in [0, 1000]");
}

TEST(ConfigParse, IntegerAcceptedForFloatKey) {
  const Study s = parse_study("[contact]\nkappa = 10000\nzeta = 0\n");
  EXPECT_EQ(s.contact.kappa, 10000.0);
  EXPECT_EQ(s.contact.zeta, 0.0);
}

TEST(ConfigParse, InlineTableAndTextSampleAccepted) {
  const Study s = parse_study("sample = { n = 64, from = \"gas.txt\" }\n");
  EXPECT_EQ(s.sample.n, 64);
  EXPECT_EQ(s.sample.from, "gas.txt");
}

TEST(ConfigRoundTrip, DefaultStudy) {
  const Study s = default_study();
  expect_same(parse_study(to_toml(s, "0.1.0")), s);
}

TEST(ConfigRoundTrip, EveryFieldChanged) {
  Study s;
  s.sample.n = 99999999;
  s.sample.seed = 9007199254740993;  // not representable as a double
  s.sample.from = "dir with \"quotes\"\\and\ttab #not a comment.h5";
  s.contact.kappa = 123456.789;
  s.contact.kt_ratio = 1.0 / 3.0;
  s.contact.mu = 0.1 + 0.2;  // 0.30000000000000004
  s.contact.zeta = 0.7071067811865476;
  s.contact.lever_arm = LeverArm::contact_point;
  s.integration.dt_factor = 1e-7;
  s.integration.dt = 1.0 / 7.0;
  s.preparation.zeta_prep = 0.1 + 0.2;
  s.integration.threads = 1024;
  s.integration.skin = std::nextafter(0.25, 1.0);
  s.integration.domain_grains = 1000000;
  s.integration.cell_mass_factor = 1e6;
  s.integration.remap_tilt = 0.75;
  s.preparation.mu_prep = 100.0;
  s.sample.phi_gas = 0.5;
  s.preparation.pressure = 5e-324;  // smallest subnormal
  s.preparation.tol.force = 2.2250738585072014e-308;
  s.preparation.tol.torque = 0.123456789012345678;
  s.preparation.tol.stress = 1.0;
  s.preparation.max_steps = 1000000000000;
  s.preparation.check_every = 7;
  s.preparation.record_every = 1000000000;
  ASSERT_NO_THROW(validate(s));
  ASSERT_FALSE(s == default_study());
  const std::string text = to_toml(s, "0.1.0");
  expect_same(parse_study(text), s);
}

TEST(ConfigToToml, HeaderGivesVersionAndSeedAndEveryKeyIsWritten) {
  Study s;
  s.sample.seed = 31337;
  const std::string text = to_toml(s, "9.8.7");
  std::istringstream lines(text);
  std::string first, second;
  std::getline(lines, first);
  std::getline(lines, second);
  EXPECT_THAT(first, StartsWith("#"));
  EXPECT_THAT(first, HasSubstr("9.8.7"));
  EXPECT_EQ(second, "# seed = 31337");
  EXPECT_THAT(text, HasSubstr("[contact]\n"));
  EXPECT_THAT(text, HasSubstr("kappa = 10000.0 "));  // a TOML float, not an integer
  EXPECT_THAT(text, HasSubstr("lever_arm = \"radius\""));
  EXPECT_THAT(text, HasSubstr("from = \"\""));
  for (const KeyInfo& key : study_keys()) {
    if (key.section == "stage") continue;  // no [[stage]] tables in this study
    EXPECT_THAT(text, HasSubstr("\n" + key.name + " = ")) << key.section << "." << key.name;
  }
}

TEST(ConfigErrors, NegativeKappa) {
  EXPECT_EQ(parse_error("[contact]\nkappa = -1\n"), "contact.kappa = -1: must be in [1, 1e+09]");
}

TEST(ConfigErrors, ZetaAboveOne) {
  const std::string msg = parse_error("[contact]\nzeta = 1.5\n");
  EXPECT_EQ(msg, "contact.zeta = 1.5: must be in [0, 1]");
}

TEST(ConfigErrors, NegativeMu) {
  EXPECT_EQ(parse_error("[contact]\nmu = -0.1\n"), "contact.mu = -0.1: must be in [0, 100]");
  EXPECT_EQ(parse_error("[preparation]\nmu = -0.1\n"),
            "preparation.mu = -0.1: must be in [0, 100]");
}

TEST(ConfigErrors, TooFewDisks) {
  EXPECT_EQ(parse_error("[sample]\nn = 1\n"), "sample.n = 1: must be in [2, 100000000]");
}

TEST(ConfigErrors, NonIntegerDiskCount) {
  EXPECT_EQ(parse_error("[sample]\nn = 2.5\n"),
            "sample.n = 2.5: must be an integer in [2, 100000000]");
  // A float that happens to be whole is still not a TOML integer, and says so.
  EXPECT_EQ(parse_error("[sample]\nn = 100.0\n"),
            "sample.n = 100.0: must be an integer in [2, 100000000]");
}

TEST(ConfigErrors, WrongTypes) {
  EXPECT_EQ(parse_error("[contact]\nkappa = \"stiff\"\n"),
            "contact.kappa = \"stiff\": must be a number in [1, 1e+09]");
  EXPECT_EQ(parse_error("[contact]\nlever_arm = 3\n"),
            "contact.lever_arm = 3: must be a string, one of \"radius\", \"contact_point\"");
  EXPECT_EQ(parse_error("[sample]\nseed = -1\n"), "sample.seed = -1: must be >= 0");
  EXPECT_EQ(parse_error("contact = 3\n"), "[contact] must be a table, got contact = 3");
}

TEST(ConfigErrors, OpenBounds) {
  EXPECT_EQ(parse_error("[integration]\ndt_factor = 0\n"),
            "integration.dt_factor = 0: must be in (0, 1]");
  EXPECT_EQ(parse_error("[preparation]\nphi_gas = 0.6\n"),
            "preparation.phi_gas = 0.6: must be in (0, 0.5]");
  EXPECT_EQ(parse_error("[cell]\nmass_factor = 0.0\n"),
            "cell.mass_factor = 0: must be in (0, 1e+06]");
}

TEST(ConfigErrors, NotANumberIsOutOfRange) {
  EXPECT_EQ(parse_error("[contact]\nmu = nan\n"), "contact.mu = nan: must be in [0, 100]");
  EXPECT_EQ(parse_error("[contact]\nkappa = inf\n"), "contact.kappa = inf: must be in [1, 1e+09]");
}

TEST(ConfigErrors, UnknownKey) {
  EXPECT_EQ(
      parse_error("[contact]\nkapa = 1e4\n"),
      "unknown key 'contact.kapa' (allowed in [contact]: kappa, kt_ratio, mu, zeta, lever_arm, wall_mu)");
}

TEST(ConfigErrors, UnknownSection) {
  EXPECT_EQ(parse_error("[foo]\nx = 1\n"),
            "unknown section [foo] (allowed: sample, contact, integration, cell, preparation, output, and [[stage]] tables)");
  EXPECT_THAT(parse_error("n = 5\n"), HasSubstr("unknown section [n]"));
}

TEST(ConfigErrors, MalformedTomlGivesLineAndColumn) {
  const std::string msg =
      error_of([] { parse_study("[sample]\nn = 10\nseed = = 3\n", {}, "bad.toml"); });
  EXPECT_THAT(msg, StartsWith("bad.toml:3:"));
  EXPECT_GT(msg.size(), std::string("bad.toml:3:8: ").size());
}

TEST(ConfigErrors, BadLeverArm) {
  EXPECT_EQ(parse_error("[contact]\nlever_arm = \"foo\"\n"),
            "contact.lever_arm = \"foo\": must be one of \"radius\", \"contact_point\"");
}

TEST(ConfigErrors, BadSampleFile) {
  EXPECT_EQ(parse_error("[sample]\nfrom = \"dense.csv\"\n"),
            "sample.from = \"dense.csv\": must be empty or a path ending in .h5 or .txt");
  EXPECT_THAT(parse_error("[sample]\nfrom = \".h5\"\n"), HasSubstr("sample.from = \".h5\""));
}

TEST(ConfigErrors, OverrideWithoutEquals) {
  EXPECT_EQ(parse_error("", {"contact.kappa"}),
            "override 'contact.kappa': expected section.key=value");
  EXPECT_EQ(parse_error("", {"kappa=3"}), "override 'kappa=3': key 'kappa' must be section.key");
}

TEST(ConfigErrors, OverrideOfUnknownKey) {
  EXPECT_EQ(parse_error("", {"contact.kapa=1e5"}),
            "override 'contact.kapa=1e5': unknown key 'contact.kapa' "
            "(allowed in [contact]: kappa, kt_ratio, mu, zeta, lever_arm, wall_mu)");
  EXPECT_EQ(parse_error("", {"foo.x=1"}),
            "override 'foo.x=1': unknown section [foo] "
            "(allowed: sample, contact, integration, cell, preparation, output, and [[stage]] tables)");
}

TEST(ConfigErrors, OverrideValuesAreChecked) {
  EXPECT_EQ(parse_error("", {"contact.zeta=2"}), "contact.zeta = 2: must be in [0, 1]");
  EXPECT_EQ(parse_error("", {"sample.n=2.5"}),
            "sample.n = 2.5: must be an integer in [2, 100000000]");
  EXPECT_EQ(parse_error("", {"contact.kappa=stiff"}),
            "contact.kappa = \"stiff\": must be a number in [1, 1e+09]");
  EXPECT_EQ(parse_error("", {"contact.lever_arm=true"}),
            "contact.lever_arm = \"true\": must be one of \"radius\", \"contact_point\"");
}

TEST(ConfigErrors, AreParameterErrors) {
  EXPECT_THROW(parse_study("[contact]\nkappa = 0\n"), grains::ParameterError);
  EXPECT_THROW(parse_study("[contact]\nkappa = 0\n"), std::invalid_argument);
}

TEST(ConfigOverrides, Apply) {
  const Study s =
      parse_study("", {"contact.kappa=1e5", "contact.lever_arm=contact_point", "sample.n=100"});
  EXPECT_EQ(s.contact.kappa, 1e5);
  EXPECT_EQ(s.contact.lever_arm, LeverArm::contact_point);
  EXPECT_EQ(s.sample.n, 100);
  EXPECT_EQ(s.contact.mu, 0.5);  // untouched keys keep their defaults
}

TEST(ConfigOverrides, BeatFileValues) {
  const std::string file = "[sample]\nn = 5600\n[contact]\nkappa = 1e3\nlever_arm = \"radius\"\n";
  const Study s = parse_study(file, {"sample.n=100", "contact.lever_arm=\"contact_point\""});
  EXPECT_EQ(s.sample.n, 100);
  EXPECT_EQ(s.contact.lever_arm, LeverArm::contact_point);
  EXPECT_EQ(s.contact.kappa, 1e3);
}

TEST(ConfigOverrides, LaterOverrideWinsAndSpacesAreTrimmed) {
  const Study s =
      parse_study("", {"contact.mu=0.1", " contact.mu = 0.3 ", "sample.from=run/a b.h5"});
  EXPECT_EQ(s.contact.mu, 0.3);
  EXPECT_EQ(s.sample.from, "run/a b.h5");
}

TEST(ConfigOverrides, CreateMissingSection) {
  const Study s = parse_study("[sample]\nn = 10\n", {"preparation.max_steps=1000"});
  EXPECT_EQ(s.sample.n, 10);
  EXPECT_EQ(s.preparation.max_steps, 1000);
}

// The equilibrium criterion and its thresholds, per preparation and per stage.
TEST(ConfigCriterion, SeriesBCriterionPerPreparationAndStage) {
  const Study s = parse_study(
      "[preparation]\ncriterion = \"f2_ec\"\ntol_f2 = 2e-5\ntol_ec = 3e-8\n"
      "tol_cell_rate = 1e-7\n[[stage]]\nkind = \"sic\"\ncriterion = \"f2_ec\"\n"
      "[[stage]]\nkind = \"src\"\n");
  EXPECT_EQ(s.preparation.tol.criterion, EquilibriumCriterion::f2_ec);
  EXPECT_EQ(s.preparation.tol.f2, 2e-5);
  EXPECT_EQ(s.preparation.tol.ec, 3e-8);
  EXPECT_EQ(s.preparation.tol.cell_rate, 1e-7);
  EXPECT_EQ(s.stages[0].tol.criterion, EquilibriumCriterion::f2_ec);
  EXPECT_EQ(s.stages[0].tol.f2, 1e-5);  // each stage its own, with the defaults
  EXPECT_EQ(s.stages[1].tol.criterion, EquilibriumCriterion::max_force);
  EXPECT_EQ(parse_study(to_toml(s, "test")), s);
  EXPECT_EQ(parse_error("[preparation]\ncriterion = \"energy\"\n"),
            "preparation.criterion = \"energy\": must be one of \"max_force\", \"f2_ec\"");
}

TEST(ConfigValidate, NamesTheFirstBadField) {
  Study s;
  s.integration.skin = 0.0;
  s.preparation.tol.force = 2.0;
  EXPECT_EQ(error_of([&] { validate(s); }), "integration.skin = 0: must be in (0, 1]");
  s.integration.skin = 0.1;
  EXPECT_EQ(error_of([&] { validate(s); }), "preparation.tol_force = 2: must be in (0, 1]");
  s.preparation.tol.force = 1e-4;
  s.integration.threads = 2000;
  EXPECT_EQ(error_of([&] { validate(s); }), "integration.threads = 2000: must be in [0, 1024]");
  s.integration.threads = 0;
  s.contact.zeta = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(error_of([&] { validate(s); }), "contact.zeta = nan: must be in [0, 1]");
}

TEST(ConfigLoad, MissingFileNamesThePath) {
  const std::filesystem::path path = "/nonexistent/dir/study_that_is_not_there.toml";
  const std::string msg = error_of([&] { load_study(path); });
  EXPECT_THAT(msg, HasSubstr("/nonexistent/dir/study_that_is_not_there.toml"));
  EXPECT_THAT(msg, HasSubstr("no such file"));
}

TEST(ConfigLoad, ReadsFileWithOverridesAndNamesItInSyntaxErrors) {
  const grains::test::TempDir dir("config");
  const auto good = dir / "good.toml";
  const auto bad = dir / "bad.toml";
  grains::test::write_file(good, "[sample]\nn = 300\nseed = 7\n");
  grains::test::write_file(bad, "[sample]\nn = \n");
  const Study s = load_study(good, {"sample.seed=8"});
  EXPECT_EQ(s.sample.n, 300);
  EXPECT_EQ(s.sample.seed, 8);
  EXPECT_THAT(error_of([&] { load_study(bad); }), StartsWith(bad.string() + ":2:"));
  EXPECT_THAT(error_of([&] { load_study(dir.path()); }), HasSubstr("not a regular file"));
}

TEST(ConfigKeys, TableDescribesEveryKey) {
  const std::vector<KeyInfo> keys = study_keys();
  ASSERT_EQ(keys.size(), 35u + 38u);  // sections, then [[stage]] keys
  EXPECT_EQ(keys[0].section, "sample");
  EXPECT_EQ(keys[0].name, "n");
  EXPECT_EQ(keys[0].type, "integer");
  EXPECT_EQ(keys[0].default_value, "1400");
  EXPECT_EQ(keys[0].allowed, "[2, 100000000]");
  EXPECT_EQ(keys[4].name, "check_memory");
  EXPECT_EQ(keys[4].type, "boolean");
  EXPECT_EQ(keys[4].default_value, "true");
  EXPECT_EQ(keys[5].name, "kappa");
  EXPECT_EQ(keys[5].type, "float");
  EXPECT_EQ(keys[5].default_value, "10000.0");
  EXPECT_EQ(keys[5].allowed, "[1, 1e+09]");
  EXPECT_EQ(keys[9].name, "lever_arm");
  EXPECT_EQ(keys[9].type, "string");
  EXPECT_EQ(keys[9].default_value, "\"radius\"");
  const auto dg = std::find_if(keys.begin(), keys.end(),
                               [](const KeyInfo& k) { return k.name == "domain_grains"; });
  ASSERT_NE(dg, keys.end());
  EXPECT_EQ(dg->section, "integration");
  EXPECT_EQ(dg->default_value, "256");
  EXPECT_EQ(dg->allowed, "[64, 1000000]");
}

TEST(ConfigStages, ParsedInOrderWithKindSpecificKeys) {
  const Study s = parse_study(R"(
[[stage]]
kind = "src"
gamma = 1e-4
creep_at = [0.01, 0.02]
resume_after_creep = false
[[stage]]
kind = "sic"
dq = -0.01
q_min = 0.1
stress_measure = "nominal"
[[stage]]
kind = "perturb"
f0 = 1e-3
repeats = 3
)");
  ASSERT_EQ(s.stages.size(), 3u);
  EXPECT_EQ(s.stages[0].kind, StageKind::src);
  EXPECT_EQ(s.stages[0].gamma, 1e-4);
  EXPECT_EQ(s.stages[0].creep_at, (std::vector<double>{0.01, 0.02}));
  EXPECT_FALSE(s.stages[0].resume_after_creep);
  EXPECT_EQ(s.stages[1].dq, -0.01);
  EXPECT_EQ(s.stages[1].q_min, 0.1);
  EXPECT_EQ(s.stages[1].stress_measure, StressMeasure::nominal);
  EXPECT_EQ(s.stages[2].repeats, 3);
  // Written back and read again: the same study, stage keys included.
  EXPECT_EQ(parse_study(to_toml(s, "1")), s);
  // Overrides address a stage by its number.
  const Study o = parse_study(to_toml(s, "1"), {"stage.1.gamma=1e-5", "stage.3.seed=9"});
  EXPECT_EQ(o.stages[0].gamma, 1e-5);
  EXPECT_EQ(o.stages[2].seed, 9);
}

TEST(ConfigStages, ErrorsNameTheStageAndKey) {
  EXPECT_EQ(parse_error("[[stage]]\ngamma = 1e-3\n"),
            "stage.1.kind is missing: must be one of \"src\", \"sic\", \"creep\", \"perturb\", "
            "\"static\", \"shear\"");
  EXPECT_EQ(parse_error("[[stage]]\nkind = \"twist\"\n"),
            "stage.1.kind = \"twist\": must be one of \"src\", \"sic\", \"creep\", \"perturb\", "
            "\"static\", \"shear\"");
  EXPECT_THAT(parse_error("[[stage]]\nkind = \"src\"\n[[stage]]\nkind = \"sic\"\ngamma = 1e-3\n"),
              HasSubstr("key not used by this kind: 'stage.2.gamma'"));
  EXPECT_THAT(parse_error("[[stage]]\nkind = \"src\"\nspeed = 1\n"),
              HasSubstr("unknown key 'stage.1.speed'"));
  EXPECT_EQ(parse_error("[[stage]]\nkind = \"src\"\ncreep_at = [0.02, 0.01]\n"),
            "stage.1.creep_at = [0.02, 0.01]: must be a list of increasing numbers, each in (-1, 1)");
  EXPECT_EQ(parse_error("[[stage]]\nkind = \"src\"\nresume_after_creep = 1\n"),
            "stage.1.resume_after_creep = 1: must be true or false");
  EXPECT_EQ(parse_error("[[stage]]\nkind = \"sic\"\ndq = 0\n"),
            "stage.1.dq = 0: must be nonzero, in [-1, 1]");
  EXPECT_EQ(parse_error("[[stage]]\nkind = \"static\"\ndq = 0\n"),
            "stage.1.dq = 0: must be nonzero, in [-1, 1]");
  EXPECT_THAT(parse_error("[[stage]]\nkind = \"static\"\ngamma = 1e-3\n"),
              HasSubstr("key not used by this kind: 'stage.1.gamma'"));
  EXPECT_THAT(parse_error("[[stage]]\nkind = \"static\"\nrecord_every = 10\n"),
              HasSubstr("key not used by this kind: 'stage.1.record_every'"));
  EXPECT_THAT(parse_error("[stage]\nkind = \"src\"\n"), HasSubstr("[[stage]]"));
}

// Every [[stage]] key rejects a value outside its range, naming the key.
TEST(ConfigStages, EveryStageKeyOutOfRangeIsAnError) {
  struct Case {
    const char* kind;
    const char* key;
    const char* value;
  };
  const Case cases[] = {
      {"src", "record_every", "0"},          {"src", "check_every", "0"},
      {"src", "max_steps_per_state", "0"},   {"src", "tol_force", "0"},
      {"src", "tol_torque", "2"},            {"src", "tol_stress", "-1"},
      {"src", "gamma", "0"},                 {"src", "eps2_max", "1"},
      {"src", "creep_at", "[2]"},            {"src", "snapshot_at", "[-1]"},
      {"sic", "dq", "1.5"},                  {"sic", "q_max", "-1"},
      {"sic", "q_min", "101"},               {"sic", "stress_measure", "\"true\""},
      {"sic", "max_strain_per_state", "0"},
      {"sic", "snapshot_every", "-1"},       {"perturb", "f0", "1.5"},
      {"perturb", "repeats", "0"},           {"perturb", "seed", "-3"},
      {"src", "resume_after_creep", "\"yes\""}, {"src", "kind", "\"x\""},
      {"static", "max_status_iterations", "0"}, {"static", "max_events", "0"},
      {"static", "require_positive", "1"},     {"static", "status_changes", "\"exact\""},
      {"sic", "criterion", "\"series_b\""},   {"sic", "tol_f2", "0"},
      {"sic", "tol_ec", "1.5"},                {"creep", "tol_cell_rate", "-1e-6"},
      {"sic", "static_restarts", "0"},         {"sic", "restart_threshold", "-1"},
      {"perturb", "rattler_forces", "\"no\""},   {"sic", "method", "\"static\""},
      {"src", "lateral", "\"free\""},           {"sic", "lateral", "\"rate\""},
      {"src", "gamma1", "-1.5"},                {"shear", "shear_rate", "0"},
      {"shear", "gamma_max", "1e4"},             {"sic", "tilt", "\"free\""},
  };
  std::set<std::string> covered;
  for (const Case& c : cases) {
    const std::string text =
        std::string_view(c.key) == "kind"
            ? fmt::format("[[stage]]\nkind = {}\n", c.value)
            : fmt::format("[[stage]]\nkind = \"{}\"\n{} = {}\n", c.kind, c.key, c.value);
    const std::string msg = parse_error(text);
    EXPECT_THAT(msg, HasSubstr(fmt::format("stage.1.{} = ", c.key))) << text;
    covered.insert(c.key);
  }
  for (const KeyInfo& key : study_keys()) {
    if (key.section == "stage") EXPECT_TRUE(covered.count(key.name)) << key.name << " untested";
  }
}

#ifdef GRAINS_SOURCE_DIR
// Every study shipped in examples/ parses, at every point of its sweep, and
// the studies of the original's series use that series' criterion
// (docs/reproduction.md): series A (walls) max_force, series B (periodic)
// f2_ec, and SIC on nominal stresses.
TEST(ConfigExamples, EveryExampleStudyParses) {
  const std::filesystem::path root = std::filesystem::path(GRAINS_SOURCE_DIR) / "examples";
  int files = 0;
  for (const auto& e : std::filesystem::recursive_directory_iterator(root)) {
    if (e.path().extension() != ".toml") continue;
    ++files;
    const SweptStudy swept = split_sweep(grains::test::slurp(e.path()), e.path().string());
    for (std::size_t p = 0; p < swept.sweep.points(); ++p) {
      Study st;
      EXPECT_NO_THROW(st = parse_study(swept.study, swept.sweep.overrides(p))) << e.path();
      if (e.path().parent_path().filename() == "paper" ||
          e.path().parent_path().filename() == "full") {
        const bool walls = st.sample.boundary == Boundary::walls;
        const auto series = walls ? EquilibriumCriterion::max_force : EquilibriumCriterion::f2_ec;
        // (rate.toml starts from sic.toml's prepared sample, given by --set.)
        if (swept.study.find("[preparation]") != std::string::npos)
          EXPECT_EQ(st.preparation.tol.criterion, series) << e.path();
        for (const StageSpec& stage : st.stages) {
          if (stage.kind != StageKind::sic) continue;
          EXPECT_EQ(stage.tol.criterion, series) << e.path();
          EXPECT_EQ(stage.stress_measure, StressMeasure::nominal) << e.path();
        }
      }
    }
  }
  EXPECT_GE(files, 15);
}

// docs/config.md must keep a row for every key with its type, default and range.
TEST(ConfigKeys, DocumentedInConfigMd) {
  const std::string doc = grains::test::slurp(std::filesystem::path(GRAINS_SOURCE_DIR) / "docs" / "config.md");
  ASSERT_FALSE(doc.empty()) << "docs/config.md not found";
  for (const KeyInfo& key : study_keys()) {
    const auto begin = doc.find("## [" + key.section + "]");
    ASSERT_NE(begin, std::string::npos) << "no section " << key.section;
    const auto end = doc.find("\n## ", begin + 1);
    const std::string section = doc.substr(begin, end == std::string::npos ? end : end - begin);
    const auto row_begin = section.find("| `" + key.name + "` |");
    ASSERT_NE(row_begin, std::string::npos) << key.section << "." << key.name;
    const std::string row = section.substr(row_begin, section.find('\n', row_begin) - row_begin);
    EXPECT_THAT(row, HasSubstr("| " + key.type + " |")) << row;
    EXPECT_THAT(row, HasSubstr("`" + key.default_value + "`")) << row;
    EXPECT_THAT(row, HasSubstr(key.allowed)) << row;
  }
}
#endif

}  // namespace
}  // namespace grains::io
