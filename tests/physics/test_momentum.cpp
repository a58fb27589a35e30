// Conservation laws of the pairwise contact forces (docs/model.md §3, §4).
// Linear momentum sum m u: every pair force acts with opposite signs on i and j,
// so velocity Verlet conserves it to round-off in a fixed periodic cell.
// Angular momentum L = sum (m r x u + I omega) about a fixed point, where it is
// defined (no periodic images): a contact's total torque is
//   (r_j - r_i) x F - (l_i + l_j) F_T = (|r_ij| - l_i - l_j) F_T,
// zero with l = R - h/2 (contact_point) and -h F_T with l = R (radius). The
// kicks of velocity Verlet change L by dt/2 times that torque, the drift
// (r + dt u) x u = r x u not at all, so with the radius lever
//   L_N - L_0 = dt sum_n (tau_n + tau_{n+1}) / 2,  tau_n = -sum_c h_c F_T,c  (step n).
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "physics_helpers.hpp"

namespace grains {
namespace {

TEST(Momentum, LinearMomentumOfDissipativeFrictionalGas) {
  SampleState s = make_gas(200, 0.5, 21);
  Random rng(3);
  for (std::size_t k = 0; k < s.size(); ++k) {
    s.vx[k] = rng.uniform(-1.0, 1.0);
    s.vy[k] = rng.uniform(-1.0, 1.0);
    s.omega[k] = rng.uniform(-2.0, 2.0);
  }
  IntegrationParams ip;
  ip.threads = 1;  // default re-sorting on: the ids move, the sums must not care
  ip.domain_grains = 64;  // two force domains: pairs across them must cancel too
  System sys(s, test::contact_params(1e4, 5e3, 0.5, 0.3), ip);
  const test::Momentum p0 = test::linear_momentum(sys);
  const double e0 = test::kinetic_energy(sys);
  ASSERT_GT(std::hypot(p0.px, p0.py), 1e-3 * p0.scale);  // a nonzero total to keep
  double max_err = 0.0;
  std::size_t max_sliding = 0;
  for (int block = 0; block < 20; ++block) {
    sys.run(1000);
    const test::Momentum p = test::linear_momentum(sys);
    max_err = std::max(max_err, std::hypot(p.px - p0.px, p.py - p0.py) / p0.scale);
    max_sliding = std::max(max_sliding, measure(sys).sliding);
  }
  EXPECT_EQ(sys.flags(), 0u);
  EXPECT_LT(max_err, 1e-12);
  // The run was a real test: collisions dissipated energy and friction slid.
  EXPECT_LT(test::kinetic_energy(sys), 0.5 * e0);
  EXPECT_GT(max_sliding, 0u);
  EXPECT_GT(sys.rebuilds(), 50u);
}

// Six disks of different sizes on a ring around the centre of a large cell,
// moving inwards with tangential components and spins: frictional collisions
// far from the boundaries.
SampleState cluster() {
  const double side = 40.0;
  const std::vector<double> radii{0.5, 0.3, 0.45, 0.25, 0.4, 0.35};
  std::vector<double> x, y;
  for (std::size_t k = 0; k < radii.size(); ++k) {
    const double a = 2.0 * std::numbers::pi * static_cast<double>(k) / radii.size();
    x.push_back(0.5 * side + 1.6 * std::cos(a));
    y.push_back(0.5 * side + 1.6 * std::sin(a));
  }
  SampleState s = test::make_sample(side, side, x, y, radii);
  Random rng(8);
  for (std::size_t k = 0; k < radii.size(); ++k) {
    const double a = 2.0 * std::numbers::pi * static_cast<double>(k) / radii.size();
    const double vr = -rng.uniform(0.4, 0.8), vt = rng.uniform(-0.3, 0.3);
    s.vx[k] = vr * std::cos(a) - vt * std::sin(a);
    s.vy[k] = vr * std::sin(a) + vt * std::cos(a);
    s.omega[k] = rng.uniform(-3.0, 3.0);
  }
  return s;
}

struct Angular {
  double l = 0.0, scale = 0.0;
};
// About the cell centre, from the unwrapped positions (the cluster stays far
// from the boundaries, so no grain is ever wrapped).
Angular angular_momentum(const System& sys) {
  const Grains& g = sys.grains();
  const Vec2 c{0.5 * sys.cell().length[0], 0.5 * sys.cell().length[1]};
  Angular a;
  for (std::uint32_t k = 0; k < g.size(); ++k) {
    const Vec2 r = test::position(sys, k) - c;
    const double inertia = 1.0 / g.inv_inertia[k];
    a.l += disk_mass(g.radius()[k]) * (r.x * g.uy()[k] - r.y * g.ux()[k]) + inertia * g.omega()[k];
    a.scale += disk_mass(g.radius()[k]) * norm(r) * std::hypot(g.ux()[k], g.uy()[k]) + inertia * std::abs(g.omega()[k]);
  }
  return a;
}

// Torque -sum h F_T of the contacts at the last force evaluation.
double contact_torque_imbalance(const System& sys) {
  const ContactData cd = contact_data(sys);
  double tau = 0.0;
  for (std::size_t c = 0; c < cd.h.size(); ++c) tau -= cd.h[c] * cd.ft[c];
  return tau;
}

struct ClusterRun {
  double l0 = 0.0, l_end = 0.0, scale = 0.0;
  double predicted_change = 0.0;  // dt sum (tau_n + tau_n+1) / 2 with l = R
  double max_ft = 0.0;
  int contact_steps = 0;
};

ClusterRun run_cluster(LeverArm lever) {
  System sys(cluster(), test::contact_params(1e4, 1e4, 0.5, 0.3, lever),
             test::serial_integration());
  ClusterRun out;
  const Angular a0 = angular_momentum(sys);
  out.l0 = a0.l;
  out.scale = a0.scale;
  double tau = contact_torque_imbalance(sys);
  for (int k = 0; k < 12000; ++k) {
    sys.step();
    const double tau1 = contact_torque_imbalance(sys);
    out.predicted_change += 0.5 * sys.dt() * (tau + tau1);
    tau = tau1;
    const ContactData cd = contact_data(sys);
    if (!cd.h.empty()) ++out.contact_steps;
    for (double f : cd.ft) out.max_ft = std::max(out.max_ft, std::abs(f));
  }
  EXPECT_EQ(sys.flags(), 0u);
  out.l_end = angular_momentum(sys).l;
  // The cluster stayed far from the boundaries.
  const SampleState e = sys.export_state();
  for (std::size_t k = 0; k < e.size(); ++k) {
    EXPECT_GT(std::min({e.x[k], e.y[k], e.lx - e.x[k], e.ly - e.y[k]}), 5.0);
  }
  return out;
}

TEST(Momentum, AngularMomentumConservedWithContactPointLever) {
  const ClusterRun r = run_cluster(LeverArm::contact_point);
  ASSERT_GT(r.contact_steps, 50);
  ASSERT_GT(r.max_ft, 1.0);  // friction did act
  EXPECT_LT(std::abs(r.l_end - r.l0), 1e-10 * r.scale);
  // what the radius lever's torque imbalance would have been on this history
  EXPECT_GT(std::abs(r.predicted_change), 1e-6 * r.scale);
}

TEST(Momentum, AngularMomentumNotConservedWithRadiusLever) {
  const ClusterRun r = run_cluster(LeverArm::radius);
  ASSERT_GT(r.contact_steps, 50);
  ASSERT_GT(r.max_ft, 1.0);
  // L changes, by exactly the integrated torque imbalance -h F_T of the contacts.
  EXPECT_GT(std::abs(r.l_end - r.l0), 1e-6 * r.scale);
  EXPECT_NEAR(r.l_end - r.l0, r.predicted_change, 1e-10 * r.scale);
}

}  // namespace
}  // namespace grains
