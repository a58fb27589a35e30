// Unit tests of the [sweep] table of an ensemble's study (src/io/sweep.*):
// keys in the file's order, values as --set text, the points (the product of
// the lists, the last key fastest), the study without the table, and the
// exact text of every error.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "io/config.hpp"
#include "io/sweep.hpp"

namespace grains::io {
namespace {

const std::string kStudy = R"([sample]
n = 50
seed = 3

[contact]
mu = 0.4
)";

// Message of the ConfigError thrown by split_sweep; fails the test if none.
std::string error_of(const std::string& text) {
  try {
    split_sweep(text, "s.toml");
  } catch (const ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a ConfigError: " << e.what();
    return {};
  }
  ADD_FAILURE() << "no ConfigError thrown for\n" << text;
  return {};
}

// (Any dotted key: the sweep does not know the study's keys, see below.)
TEST(Sweep, KeysInTheFilesOrderAndValuesAsSetText) {
  const SweptStudy s = split_sweep(kStudy + R"([sweep]
"sample.n" = [40, 60, 80]
"contact.mu" = [0.3, 5e-1]
"stage.1.kind" = ["sic", "src"]
"preparation.tol_force" = [1e-5]
"cell.flag" = [true, false]
)",
                                   "s.toml");
  EXPECT_FALSE(s.sweep.empty());
  // Not sorted: toml++ keeps a table's keys sorted, the sweep keeps the file's order.
  EXPECT_EQ(s.sweep.keys, (std::vector<std::string>{"sample.n", "contact.mu", "stage.1.kind",
                                                     "preparation.tol_force", "cell.flag"}));
  ASSERT_EQ(s.sweep.values.size(), 5u);
  EXPECT_EQ(s.sweep.values[0], (std::vector<std::string>{"40", "60", "80"}));
  EXPECT_EQ(s.sweep.values[1], (std::vector<std::string>{"0.3", "0.5"}));
  EXPECT_EQ(s.sweep.values[2], (std::vector<std::string>{"\"sic\"", "\"src\""}));
  EXPECT_EQ(s.sweep.values[3], (std::vector<std::string>{"1e-05"}));
  EXPECT_EQ(s.sweep.values[4], (std::vector<std::string>{"true", "false"}));
}

TEST(Sweep, AStringValueIsQuotedWithItsQuotesAndBackslashesEscaped) {
  const SweptStudy s = split_sweep("[sweep]\n\"sample.from\" = ['a\"b\\c.h5']\n", "s.toml");
  ASSERT_EQ(s.sweep.values.size(), 1u);
  EXPECT_EQ(s.sweep.values[0], (std::vector<std::string>{R"("a\"b\\c.h5")"}));
}

// Lists of different lengths are allowed: the points are their product.
TEST(Sweep, PointsAreTheProductOfTheListsWithTheLastKeyFastest) {
  const SweptStudy s = split_sweep(R"([sweep]
"sample.n" = [40, 60, 80]
"contact.mu" = [0.3, 0.5]
)",
                                   "s.toml");
  ASSERT_EQ(s.sweep.points(), 6u);
  EXPECT_EQ(s.sweep.overrides(0), (std::vector<std::string>{"sample.n=40", "contact.mu=0.3"}));
  EXPECT_EQ(s.sweep.overrides(1), (std::vector<std::string>{"sample.n=40", "contact.mu=0.5"}));
  EXPECT_EQ(s.sweep.overrides(2), (std::vector<std::string>{"sample.n=60", "contact.mu=0.3"}));
  EXPECT_EQ(s.sweep.overrides(5), (std::vector<std::string>{"sample.n=80", "contact.mu=0.5"}));
}

TEST(Sweep, WithoutASweepTableOnePointAndTheTextAsGiven) {
  const SweptStudy s = split_sweep(kStudy, "s.toml");
  EXPECT_TRUE(s.sweep.empty());
  EXPECT_EQ(s.sweep.points(), 1u);
  EXPECT_TRUE(s.sweep.overrides(0).empty());
  EXPECT_EQ(s.study, kStudy);
}

// The study without its [sweep] table is a study (parse_study rejects an
// unknown table such as [sweep]), with the file's values.
TEST(Sweep, TheStudyWithoutTheTableParses) {
  const std::string text = kStudy + "[sweep]\n\"sample.n\" = [40, 60]\n\"contact.mu\" = [0.3, 0.5]\n";
  EXPECT_THROW(parse_study(text, {}, "s.toml"), ConfigError);
  const SweptStudy s = split_sweep(text, "s.toml");
  EXPECT_EQ(s.study.find("sweep"), std::string::npos) << s.study;
  const Study st = parse_study(s.study, {}, "s.toml");
  EXPECT_EQ(st.sample.n, 50);
  EXPECT_EQ(st.sample.seed, 3);
  EXPECT_EQ(st.contact.mu, 0.4);
  // A point is the study with the point's overrides.
  const Study p3 = parse_study(s.study, s.sweep.overrides(3), "s.toml");
  EXPECT_EQ(p3.sample.n, 60);
  EXPECT_EQ(p3.contact.mu, 0.5);
  EXPECT_EQ(p3.sample.seed, 3);
}

// The keys are checked by parsing the study with a point's overrides (the
// ensemble does so for every point): an unknown key passes the sweep's
// syntax and fails there, naming it.
TEST(Sweep, AnUnknownKeyFailsWhereThePointIsParsed) {
  const SweptStudy s = split_sweep(kStudy + "[sweep]\n\"contact.kapa\" = [1e4, 1e5]\n", "s.toml");
  ASSERT_EQ(s.sweep.keys, (std::vector<std::string>{"contact.kapa"}));
  try {
    parse_study(s.study, s.sweep.overrides(0), "s.toml");
    ADD_FAILURE() << "an unknown key was accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown key 'contact.kapa'"), std::string::npos) << e.what();
  }
}

TEST(Sweep, ErrorsNameTheKeyAndWhatIsAllowed) {
  EXPECT_EQ(error_of("sweep = 3\n"), "sweep must be a table: [sweep] with \"section.key\" = [values]");
  EXPECT_EQ(error_of("sweep = [1, 2]\n"),
            "sweep must be a table: [sweep] with \"section.key\" = [values]");
  EXPECT_EQ(error_of("[sweep]\n\"sample.n\" = 40\n"), "sweep.\"sample.n\": must be a non-empty list of values");
  EXPECT_EQ(error_of("[sweep]\n\"sample.n\" = []\n"), "sweep.\"sample.n\": must be a non-empty list of values");
  // Unquoted, sample.n is a table "sample" inside [sweep], not a key.
  EXPECT_EQ(error_of("[sweep]\nsample.n = [40, 60]\n"), "sweep.\"sample\": must be a non-empty list of values");
  EXPECT_EQ(error_of("[sweep]\n\"n\" = [40, 60]\n"), "sweep.\"n\": the key must be section.key or stage.K.key");
  EXPECT_EQ(error_of("[sweep]\n\"sample.n\" = [[40], [60]]\n"),
            "sweep.\"sample.n\": each value must be a number, a boolean or a string");
  EXPECT_EQ(error_of("[sweep]\n\"sample.n\" = [40, {a = 1}]\n"),
            "sweep.\"sample.n\": each value must be a number, a boolean or a string");
}

TEST(Sweep, MalformedTomlIsAnErrorNamingTheSource) {
  const std::string e = error_of("[sweep]\n\"sample.n\" = [40, \n");
  EXPECT_EQ(e.rfind("s.toml: ", 0), 0u) << e;
  EXPECT_GT(e.size(), std::string("s.toml: ").size()) << e;
}

}  // namespace
}  // namespace grains::io
