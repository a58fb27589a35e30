// Binary collisions of frictionless disks (docs/model.md §3, §4): the linear
// spring-dashpot with an unclipped viscous force has the restitution coefficient
//   e = exp(-pi zeta / sqrt(1 - zeta^2))  (zeta < 1),  e = 0  (zeta = 1),
// with zeta the fraction of the critical damping 2 sqrt(kn m*) of the reduced
// mass m* = m_i m_j / (m_i + m_j). The discrete contact starts and ends at an
// arbitrary phase of a time step, so each case is run for gaps spread over one
// step of travel and the worst case is compared. The error of e is second
// order in dt with a phase-dependent part. Relative to e, the worst case over
// 50 phases at dt = T_c/50 is about 0.31% for zeta <= 0.5 and 0.56% at
// zeta = 0.9, where e = 1.52e-3 is a small remainder of the incoming speed and
// the systematic O(dt^2) error of the Verlet scheme is amplified by
// d ln e / d zeta = -pi / (1 - zeta^2)^(3/2) = -38: that case is held to 0.6%
// relative (9e-6 of the impact speed); dt = T_c/200 gives 0.014% at zeta = 0.5.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "grains/core/error.hpp"
#include "physics_helpers.hpp"

namespace grains {
namespace {

constexpr double kKn = 1e4;
constexpr double kVin = 0.1;   // relative approach speed
constexpr double kSide = 20.0;
constexpr int kPhases = 50;

double expected_restitution(double zeta) {
  return zeta < 1.0 ? std::exp(-std::numbers::pi * zeta / std::sqrt(1.0 - zeta * zeta)) : 0.0;
}

struct Collision {
  double e = 0.0;                // outgoing / incoming normal relative speed
  double momentum_error = 0.0;   // |P - P0| / sum m |u| at t = 0
  double max_late_speed = 0.0;   // largest |v_n| / v_in over the last 2 T_c
  double final_h = 0.0;          // normal deflection at the end (< 0: apart)
  double final_ft = 0.0;
};

// Disks of radii r1, r2 approaching along a generic direction n at relative
// speed kVin, with a nonzero total momentum; the gap at t = 0 is
// 0.01 + phase * kVin * dt, phase in [0, 1).
Collision collide(double r1, double r2, double zeta, double dt_factor, double phase) {
  const Vec2 n{std::cos(0.3), std::sin(0.3)};
  const double m1 = disk_mass(r1), m2 = disk_mass(r2);
  const double tc = contact_period(kKn, std::min(m1, m2));
  const double dt = dt_factor * tc;
  const double gap = 0.01 + phase * kVin * dt;
  const double d = r1 + r2 + gap;
  const Vec2 c{0.5 * kSide, 0.5 * kSide};
  SampleState s = test::make_sample(kSide, kSide, {c.x - 0.5 * d * n.x, c.x + 0.5 * d * n.x},
                                    {c.y - 0.5 * d * n.y, c.y + 0.5 * d * n.y}, {r1, r2});
  // Grain 1 carries 3/4 of the approach, so the pair has a net momentum.
  s.vx = {0.75 * kVin * n.x, -0.25 * kVin * n.x};
  s.vy = {0.75 * kVin * n.y, -0.25 * kVin * n.y};
  System sys(s, test::contact_params(kKn, kKn, 0.0, zeta), test::serial_integration(dt_factor));
  EXPECT_DOUBLE_EQ(sys.dt(), dt);
  const test::Momentum p0 = test::linear_momentum(sys);

  const auto idx = sys.index_of_id();
  const std::uint32_t a = idx[0], b = idx[1];
  const Grains& g = sys.grains();
  auto vn = [&] { return (g.ux()[b] - g.ux()[a]) * n.x + (g.uy()[b] - g.uy()[a]) * n.y; };
  const auto steps = static_cast<std::uint64_t>((gap / kVin + 4.0 * tc) / dt);
  const auto late = static_cast<std::uint64_t>((gap / kVin + 2.0 * tc) / dt);
  Collision out;
  for (std::uint64_t k = 0; k < steps; ++k) {
    sys.step();
    if (k >= late) out.max_late_speed = std::max(out.max_late_speed, std::abs(vn()) / kVin);
  }
  EXPECT_EQ(sys.flags(), 0u);
  out.e = vn() / kVin;
  const test::Momentum p = test::linear_momentum(sys);
  out.momentum_error = std::hypot(p.px - p0.px, p.py - p0.py) / p0.scale;
  const Vec2 rab = test::position(sys, b) - test::position(sys, a);
  out.final_h = r1 + r2 - norm(rab);
  out.final_ft = sys.pairs().size() ? sys.pairs().ft[0] : 0.0;
  return out;
}

// Largest relative error of e over the phases (absolute error for zeta = 1).
double tolerance(double zeta) { return zeta <= 0.5 ? 5e-3 : 6e-3; }

struct Worst {
  double error = 0.0;
  double momentum = 0.0;
  double late_speed = 0.0;
};
Worst worst_case(double r1, double r2, double zeta, double dt_factor) {
  const double e_th = expected_restitution(zeta);
  Worst w;
  for (int k = 0; k < kPhases; ++k) {
    const Collision c = collide(r1, r2, zeta, dt_factor, static_cast<double>(k) / kPhases);
    const double err = zeta < 1.0 ? std::abs(c.e - e_th) / e_th : std::abs(c.e);
    w.error = std::max(w.error, err);
    w.momentum = std::max(w.momentum, c.momentum_error);
    w.late_speed = std::max(w.late_speed, c.max_late_speed);
    if (zeta < 1.0) {
      EXPECT_LT(c.final_h, 0.0) << "zeta " << zeta << " phase " << k << ": still in contact";
      EXPECT_GT(c.e, 0.0) << "zeta " << zeta << " phase " << k << ": not separating";
    }
    EXPECT_EQ(c.final_ft, 0.0);
  }
  return w;
}

class Restitution : public ::testing::TestWithParam<double> {};

TEST_P(Restitution, EqualDisksMatchClosedFormAtDefaultStep) {
  const double zeta = GetParam();
  const Worst w = worst_case(0.5, 0.5, zeta, 0.02);
  std::printf("zeta %.1f: worst error of e over the phases %.3g%s\n", zeta,
              zeta < 1.0 ? 100.0 * w.error : w.error, zeta < 1.0 ? "%" : " (absolute)");
  if (zeta < 1.0) {
    EXPECT_LT(w.error, tolerance(zeta)) << "zeta " << zeta << ": e_th = " << expected_restitution(zeta);
  } else {
    // Critical damping: no rebound, and the pair does not drift apart afterwards.
    EXPECT_LT(w.error, 1e-3);
    EXPECT_LT(w.late_speed, 1e-3);
  }
  EXPECT_LT(w.momentum, 1e-14);
}

TEST_P(Restitution, UnequalDisksUseReducedMass) {
  const double zeta = GetParam();
  const Worst w = worst_case(0.5, 0.3, zeta, 0.02);
  if (zeta < 1.0) {
    EXPECT_LT(w.error, tolerance(zeta)) << "zeta " << zeta << ": e_th = " << expected_restitution(zeta);
  } else {
    EXPECT_LT(w.error, 1e-3);
    EXPECT_LT(w.late_speed, 1e-3);
  }
  EXPECT_LT(w.momentum, 1e-14);
}

INSTANTIATE_TEST_SUITE_P(Zeta, Restitution, ::testing::Values(0.0, 0.1, 0.5, 0.9, 1.0));

TEST(Restitution, ErrorShrinksWithTimeStep) {
  const double coarse = worst_case(0.5, 0.5, 0.5, 0.02).error;
  const double fine = worst_case(0.5, 0.5, 0.5, 0.005).error;
  std::printf("zeta 0.5: worst error %.3g%% at T_c/50, %.3g%% at T_c/200\n", 100.0 * coarse, 100.0 * fine);
  EXPECT_GT(coarse, 0.0);
  EXPECT_LT(4.0 * fine, coarse) << "coarse " << coarse << " fine " << fine;
}

}  // namespace
}  // namespace grains

namespace grains {
namespace {

// The explicit viscous force is evaluated with a predicted velocity (system.cpp,
// docs/theory.md). A light disk caged between two heavy ones along x (a
// periodic chain, both contacts along the motion) has C dt / m = 0.79 at
// zeta = 1 and dt = 0.045 T_c: a linear extrapolation of the acceleration from
// two steps (stable up to about 0.57) sustains a period-2 oscillation there,
// the least-squares predictor of three steps (stable up to about 1.08) damps
// it, as the physics does.
TEST(Damping, LightDiskCagedByHeavyOnesComesToRest) {
  // Heavy, light, heavy, light along x (the cell must exceed 4 R).
  const double R = 2.5, r = 0.25, d = R + r - 1e-3;
  SampleState s = test::make_sample(4.0 * d, 11.0, {1.0, 1.0 + d, 1.0 + 2.0 * d, 1.0 + 3.0 * d},
                                    {5.0, 5.0, 5.0, 5.0}, {R, r, R, r});
  s.vx[1] = 1e-3;
  System sys(s, test::contact_params(kKn, 0.0, 0.0, 1.0), test::serial_integration(0.045));
  std::uint32_t light = 0;
  while (sys.grains().id[light] != 1) ++light;
  double early = 0.0;
  for (int k = 0; k < 4000; ++k) {
    sys.step();
    if (k < 50) early = std::max(early, std::abs(sys.grains().fx[light]));
  }
  EXPECT_GT(early, 0.0);
  // At rest relative to the chain, which carries the initial momentum.
  const test::Momentum p = test::linear_momentum(sys);
  double mass = 0.0;
  for (double r : sys.grains().radius()) mass += disk_mass(r);
  EXPECT_LT(std::abs(sys.grains().ux()[light] - p.px / mass), 1e-12);
  EXPECT_LT(std::abs(sys.grains().fx[light]), 1e-9 * early);
}

}  // namespace
}  // namespace grains

namespace grains {
namespace {

// integration.dt: an exact time step, used as written bit for bit (not
// dt_factor's), up to T_c included; above T_c refused, naming the key and T_c.
TEST(TimeStep, ExactTimeStepIsUsedAsWrittenAndBoundedByTheContactPeriod) {
  SampleState s;
  s.lx = s.ly = kSide;
  s.resize(2);
  s.x = {5.0, 6.0};
  s.y = {5.0, 5.0};
  s.radius = {0.5, 0.5};
  const double tc = contact_period(kKn, disk_mass(0.5));
  IntegrationParams ip = test::serial_integration(0.02);
  ip.dt = 0.02 * tc + 1e-9;
  const System exact(s, test::contact_params(kKn, kKn, 0.0, 0.5), ip);
  EXPECT_EQ(exact.dt(), 0.02 * tc + 1e-9);
  ip.dt = 0.0;
  EXPECT_EQ(System(s, test::contact_params(kKn, kKn, 0.0, 0.5), ip).dt(), 0.02 * tc);
  ip.dt = tc;
  EXPECT_EQ(System(s, test::contact_params(kKn, kKn, 0.0, 0.5), ip).dt(), tc);
  ip.dt = std::nextafter(tc, 1.0);
  try {
    System bad(s, test::contact_params(kKn, kKn, 0.0, 0.5), ip);
    ADD_FAILURE() << "dt above T_c accepted";
  } catch (const ParameterError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("integration.dt = ", 0), 0u) << msg;
    EXPECT_NE(msg.find("at most the contact period T_c = " + format_value(tc)), std::string::npos) << msg;
  }
}

}  // namespace
}  // namespace grains
