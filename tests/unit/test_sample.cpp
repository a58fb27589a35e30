// Unit tests of sample generation (docs/model.md §2, §7a): random diameters, the
// granular gas, and SampleState::validate.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <string>
#include <vector>

#include "grains/core/error.hpp"
#include "grains/core/random.hpp"
#include "grains/sample.hpp"

namespace grains {
namespace {

// Bitwise equality of two arrays (so -0.0 / 0.0 or a last-bit change is caught).
bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (std::bit_cast<std::uint64_t>(a[k]) != std::bit_cast<std::uint64_t>(b[k])) return false;
  }
  return true;
}

// Runs f, expects a ParameterError whose message contains every part.
template <class F>
::testing::AssertionResult throws_parameter_error(F&& f, const std::vector<std::string>& parts) {
  try {
    f();
  } catch (const ParameterError& e) {
    const std::string what = e.what();
    for (const auto& p : parts) {
      if (what.find(p) == std::string::npos)
        return ::testing::AssertionFailure() << "message '" << what << "' lacks '" << p << "'";
    }
    return ::testing::AssertionSuccess();
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "wrong exception type: " << e.what();
  }
  return ::testing::AssertionFailure() << "nothing thrown";
}

// Largest relative overlap h / (R_i + R_j) over all pairs, minimum image.
double worst_overlap(const SampleState& s) {
  double worst = -1.0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    for (std::size_t j = i + 1; j < s.size(); ++j) {
      double dx = s.x[j] - s.x[i], dy = s.y[j] - s.y[i];
      dx -= s.lx * std::round(dx / s.lx);
      dy -= s.ly * std::round(dy / s.ly);
      const double rs = s.radius[i] + s.radius[j];
      worst = std::max(worst, (rs - std::sqrt(dx * dx + dy * dy)) / rs);
    }
  }
  return worst;
}

double solid_fraction(const SampleState& s) {
  double solid = 0.0;
  for (double r : s.radius) solid += std::numbers::pi * r * r;
  return solid / (s.lx * s.ly);
}

TEST(RandomRadii, BoundsMeanAndVarianceOfUniformDiameters) {
  // d uniform on [a/2, a] with a = 1: R uniform on [0.25, 0.5], mean 0.375,
  // variance 0.25^2 / 12.
  const std::size_t n = 200000;
  Random rng(12345);
  const std::vector<double> r = random_radii(n, rng);
  ASSERT_EQ(r.size(), n);
  const double lo = *std::min_element(r.begin(), r.end());
  const double hi = *std::max_element(r.begin(), r.end());
  EXPECT_GE(lo, 0.25);
  EXPECT_LE(hi, 0.5);
  // With 2e5 draws the extremes are within ~1e-5 of the ends (P(miss 1e-4) ~ e^-80).
  EXPECT_LT(lo, 0.25 + 1e-4);
  EXPECT_GT(hi, 0.5 - 1e-4);

  double mean = 0.0;
  for (double v : r) mean += v;
  mean /= static_cast<double>(n);
  const double var_exact = 0.25 * 0.25 / 12.0;
  const double sigma = std::sqrt(var_exact);
  EXPECT_NEAR(mean, 0.375, 3.0 * sigma / std::sqrt(static_cast<double>(n)));

  double var = 0.0;
  for (double v : r) var += (v - mean) * (v - mean);
  var /= static_cast<double>(n - 1);
  // Var of the sample variance: (mu4 - sigma^4) / n, mu4 = w^4 / 80 for a uniform of width w.
  const double mu4 = std::pow(0.25, 4) / 80.0;
  const double sd_var = std::sqrt((mu4 - var_exact * var_exact) / static_cast<double>(n));
  EXPECT_NEAR(var, var_exact, 4.0 * sd_var);
  // A uniform distribution, not e.g. a uniform in area: the quartiles sit at 0.3125, 0.4375.
  std::vector<double> sorted = r;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_NEAR(sorted[n / 4], 0.3125, 2e-3);
  EXPECT_NEAR(sorted[3 * n / 4], 0.4375, 2e-3);
}

TEST(RandomRadii, SameGeneratorStateSameRadii) {
  Random a(7), b(7), c(8);
  const auto ra = random_radii(1000, a), rb = random_radii(1000, b), rc = random_radii(1000, c);
  EXPECT_TRUE(same_bits(ra, rb));
  EXPECT_FALSE(same_bits(ra, rc));
}

TEST(MakeGas, CountSquareCellPhiAndNoOverlaps) {
  for (std::uint64_t seed : {1u, 2u, 99u}) {
    const SampleState s = make_gas(500, 0.2, seed);
    ASSERT_EQ(s.size(), 500u);
    ASSERT_EQ(s.x.size(), 500u);
    ASSERT_EQ(s.y.size(), 500u);
    EXPECT_EQ(s.lx, s.ly);
    EXPECT_GT(s.lx, 0.0);
    EXPECT_NEAR(solid_fraction(s), 0.2, 1e-12);
    EXPECT_LT(worst_overlap(s), 0.0) << "seed " << seed;
    for (std::size_t k = 0; k < s.size(); ++k) {
      EXPECT_GE(s.x[k], 0.0);
      EXPECT_LT(s.x[k], s.lx);
      EXPECT_GE(s.y[k], 0.0);
      EXPECT_LT(s.y[k], s.ly);
      EXPECT_GE(s.radius[k], 0.25);
      EXPECT_LE(s.radius[k], 0.5);
      EXPECT_EQ(s.vx[k], 0.0);
      EXPECT_EQ(s.omega[k], 0.0);
    }
    EXPECT_TRUE(s.contact_i.empty());
    EXPECT_NO_THROW(s.validate());
  }
}

TEST(MakeGas, DenseLimitOfTheDocumentedRange) {
  // phi = 0.5 is inside (0, 0.5] and below the random-sequential-addition jamming limit.
  const SampleState s = make_gas(200, 0.5, 3);
  EXPECT_NEAR(solid_fraction(s), 0.5, 1e-12);
  EXPECT_LT(worst_overlap(s), 0.0);
}

TEST(MakeGas, SameSeedSameBitsOtherSeedDiffers) {
  const SampleState a = make_gas(300, 0.2, 42), b = make_gas(300, 0.2, 42);
  const SampleState c = make_gas(300, 0.2, 43);
  EXPECT_TRUE(same_bits(a.x, b.x));
  EXPECT_TRUE(same_bits(a.y, b.y));
  EXPECT_TRUE(same_bits(a.radius, b.radius));
  EXPECT_EQ(std::bit_cast<std::uint64_t>(a.lx), std::bit_cast<std::uint64_t>(b.lx));
  EXPECT_FALSE(same_bits(a.x, c.x));
  EXPECT_FALSE(same_bits(a.radius, c.radius));
}

TEST(MakeGas, ErrorsNameTheKey) {
  EXPECT_TRUE(throws_parameter_error([] { make_gas(1, 0.2, 1); }, {"sample.n", "1", "in [2, 100000000]"}));
  EXPECT_TRUE(throws_parameter_error([] { make_gas(0, 0.2, 1); }, {"sample.n"}));
  EXPECT_TRUE(throws_parameter_error([] { make_gas(10, 0.75, 1); },
                                     {"preparation.phi_gas", "0.75", "(0, 0.5]"}));
  EXPECT_TRUE(throws_parameter_error([] { make_gas(10, 0.0, 1); }, {"preparation.phi_gas"}));
  EXPECT_TRUE(throws_parameter_error([] { make_gas(10, -0.1, 1); }, {"preparation.phi_gas"}));
  EXPECT_TRUE(throws_parameter_error([] { make_gas(10, std::nan(""), 1); }, {"preparation.phi_gas"}));
  EXPECT_NO_THROW(make_gas(2, 0.2, 1));
}

// A valid 4-grain sample to break one field at a time.
SampleState valid_sample() {
  SampleState s;
  s.lx = 4.0;
  s.ly = 5.0;
  s.resize(4);
  s.x = {0.5, 1.5, 2.5, 3.5};
  s.y = {1.0, 2.0, 3.0, 4.0};
  s.radius = {0.4, 0.5, 0.3, 0.45};
  s.contact_i = {0};
  s.contact_j = {1};
  s.contact_ft = {0.1};
  return s;
}

TEST(SampleValidate, AcceptsAValidSample) { EXPECT_NO_THROW(valid_sample().validate()); }

TEST(SampleValidate, ResizeZeroesVelocitiesAndContacts) {
  SampleState s = valid_sample();
  s.vx[2] = 3.0;
  s.resize(6);
  EXPECT_EQ(s.size(), 6u);
  EXPECT_EQ(s.vx.size(), 6u);
  EXPECT_EQ(s.vx[2], 0.0);
  EXPECT_EQ(s.theta.size(), 6u);
  EXPECT_TRUE(s.contact_i.empty());
  EXPECT_TRUE(s.contact_ft.empty());
  EXPECT_EQ(s.x[1], 1.5);  // positions untouched
}

TEST(SampleValidate, ErrorsNameTheField) {
  auto broken = [](auto&& edit) {
    SampleState s = valid_sample();
    edit(s);
    return [s] { s.validate(); };
  };
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.resize(1); }), {"sample.n", ">= 2"}));
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.lx = 0.0; }), {"sample.lx", "> 0"}));
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.ly = -3.0; }), {"sample.ly"}));
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.lx = INFINITY; }), {"sample.lx"}));
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.vy.pop_back(); }),
                                     {"per-grain arrays", "4"}));
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.x.push_back(1.0); }),
                                     {"per-grain arrays"}));
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.contact_ft.clear(); }),
                                     {"contact_i, contact_j and contact_ft"}));
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.radius[2] = 0.0; }),
                                     {"sample.radius[2]", "> 0"}));
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.radius[3] = -0.1; }),
                                     {"sample.radius[3]"}));
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.y[1] = std::nan(""); }),
                                     {"sample.position[1]"}));
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.contact_j[0] = 4; }),
                                     {"sample.contact[0]"}));
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) { s.contact_j[0] = 0; }),
                                     {"sample.contact[0]"}));
  // 4 R_max = 2 > min(L) = 1.9.
  EXPECT_TRUE(throws_parameter_error(broken([](SampleState& s) {
                                       s.lx = 1.9;
                                       s.x = {0.1, 0.5, 1.0, 1.5};
                                     }),
                                     {"sample.cell", "4 times the largest radius"}));
}

TEST(SampleValidate, GrainOutsideTheCellIsAnError) {
  // sample.hpp: validate() "throws ParameterError for ... a grain outside the cell".
  auto outside = [](double x, double y) {
    SampleState s = valid_sample();
    s.x[2] = x;
    s.y[2] = y;
    return [s] { s.validate(); };
  };
  EXPECT_TRUE(throws_parameter_error(outside(-0.5, 3.0), {"sample.position[2]"}));
  EXPECT_TRUE(throws_parameter_error(outside(4.0, 3.0), {"sample.position[2]"}));
  EXPECT_TRUE(throws_parameter_error(outside(2.5, 7.5), {"sample.position[2]"}));
}

}  // namespace
}  // namespace grains
