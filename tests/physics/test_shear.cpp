// The sheared periodic cell (docs/model.md §5a, h = [[L_1, T], [0, L_2]]):
// closed forms and invariances. A lattice in a cell tilted by one lattice
// spacing is the same lattice (same forces, no shear stress); an affinely
// sheared lattice has the closed-form contact forces and stress tensor; a
// pair across the tilted boundary feels what the same pair inside does;
// momentum is conserved under steady shear through many remaps; a remap
// changes nothing but rounding; sigma_12 is brought to its target and held by
// the stress-controlled tilt.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <utility>
#include <vector>

#include "grains/core/error.hpp"
#include "grains/static/increment.hpp"
#include "grains/static/stiffness.hpp"
#include "physics_helpers.hpp"

namespace grains {
namespace {

constexpr double kKn = 1e3;

// m x m disks of diameter 1 on a square lattice of spacing d, sheared
// affinely by gamma (x -> x + gamma y; tilt T = gamma m d), each x wrapped
// into its row of the cell.
SampleState sheared_lattice(int m, double d, double gamma) {
  const double l = m * d;
  std::vector<double> x, y, r;
  for (int row = 0; row < m; ++row) {
    for (int col = 0; col < m; ++col) {
      const double yy = (row + 0.5) * d;
      double xx = (col + 0.5) * d + gamma * yy;
      const double x0 = gamma * l * (yy / l);
      xx -= l * std::floor((xx - x0) / l);
      x.push_back(xx);
      y.push_back(yy);
      r.push_back(0.5);
    }
  }
  SampleState s = test::make_sample(l, l, x, y, r);
  s.tilt = gamma * l;
  return s;
}

// A sample's x wrapped into the rows of a cell of tilt T (the same points
// modulo the lattice of images).
void wrap_into_rows(SampleState& s) {
  for (std::size_t k = 0; k < s.size(); ++k) {
    const double x0 = s.tilt * (s.y[k] / s.ly);
    s.x[k] -= s.lx * std::floor((s.x[k] - x0) / s.lx);
  }
}

// Contact forces keyed by stable id pair.
std::map<std::pair<std::uint32_t, std::uint32_t>, std::pair<double, double>> forces_by_pair(
    const System& sys) {
  const ContactData cd = contact_data(sys);
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::pair<double, double>> out;
  for (std::size_t c = 0; c < cd.i.size(); ++c) {
    std::uint32_t a = sys.grains().id[cd.i[c]], b = sys.grains().id[cd.j[c]];
    if (a > b) std::swap(a, b);
    out[{a, b}] = {cd.fn_el[c], cd.ft[c]};
  }
  return out;
}

TEST(ShearedCell, LatticeTiltedByOneSpacingIsTheSameLattice) {
  const int m = 6;
  const double d = 0.96;
  SampleState flat = sheared_lattice(m, d, 0.0);
  SampleState tilted = flat;
  tilted.tilt = d;  // images of the row above shifted by one spacing: the same lattice
  wrap_into_rows(tilted);
  const ContactParams c = test::contact_params(kKn, kKn, 0.5, 0.0);
  const System a(flat, c, test::serial_integration());
  const System b(tilted, c, test::serial_integration());
  const Measurements ma = measure(a), mb = measure(b);
  EXPECT_EQ(ma.contacts, 2u * m * m);
  EXPECT_EQ(mb.contacts, 2u * m * m);
  EXPECT_NEAR(mb.sigma1, ma.sigma1, 1e-12 * ma.sigma1);
  EXPECT_NEAR(mb.sigma2, ma.sigma2, 1e-12 * ma.sigma2);
  EXPECT_NEAR(mb.sigma12, 0.0, 1e-12 * ma.sigma1);
  EXPECT_NEAR(mb.fmax, 0.0, 1e-9);
  // (the bonds across the top join other grains: compare the forces as a set)
  std::vector<double> fa = contact_data(a).fn_el, fb = contact_data(b).fn_el;
  ASSERT_EQ(fa.size(), fb.size());
  std::sort(fa.begin(), fa.end());
  std::sort(fb.begin(), fb.end());
  for (std::size_t k = 0; k < fa.size(); ++k) EXPECT_NEAR(fb[k], fa[k], 1e-9);
  EXPECT_NEAR(fa.front(), kKn * (1.0 - d), 1e-9);
  EXPECT_NEAR(fa.back(), kKn * (1.0 - d), 1e-9);
}



// Horizontal bonds (d, 0), vertical bonds (gamma d, d): F = K_N h n with h =
// 1 - |r|; sigma_ab = (1/A) sum F_a r_b over the 2 m^2 bonds.
TEST(ShearedCell, AffinelyShearedLatticeHasTheClosedFormStress) {
  const int m = 6;
  const double d = 0.95, gamma = 0.1;
  const SampleState s = sheared_lattice(m, d, gamma);
  const System sys(s, test::contact_params(kKn, kKn, 0.5, 0.0), test::serial_integration());
  const double lv = d * std::hypot(1.0, gamma);
  const double hh = 1.0 - d, hv = 1.0 - lv;
  const double area = m * d * m * d, n = m * m;
  const double sxx = n * (kKn * hh * d + kKn * hv * (gamma * d) * (gamma * d) / lv) / area;
  const double syy = n * kKn * hv * d * d / lv / area;
  const double sxy = n * kKn * hv * gamma * d * d / lv / area;
  const Measurements mm = measure(sys);
  EXPECT_EQ(mm.contacts, 2u * m * m);
  EXPECT_NEAR(mm.sigma1, sxx, 1e-11 * sxx);
  EXPECT_NEAR(mm.sigma2, syy, 1e-11 * syy);
  EXPECT_NEAR(mm.sigma12, sxy, 1e-11 * sxy);
  EXPECT_NEAR(sys.stress().xy, sxy, 1e-11 * sxy);  // the step's own (contact + kinetic 0)
  EXPECT_NEAR(sys.stress().xx, sxx, 1e-11 * sxx);
  EXPECT_LT(mm.fmax, 1e-9);  // every grain balanced by symmetry
  const ContactData cd = contact_data(sys);
  for (std::size_t c = 0; c < cd.i.size(); ++c) {
    const double h = cd.h[c];
    EXPECT_TRUE(std::abs(h - hh) < 1e-12 || std::abs(h - hv) < 1e-12) << h;
  }
}

// Two disks touching across the top of a sheared, shearing cell, and the same
// two (the same relative position and velocities) inside it: the same forces
// after the same steps (Lees-Edwards consistency of the affine velocity).
TEST(ShearedCell, PairAcrossTheTiltedBoundaryFeelsWhatAnInteriorPairFeels) {
  const double l = 10.0, tilt = 2.5, rate = 0.05;
  const double gap_dx = 0.3, gap_dy = 0.945;  // r_ij, |r| = 0.9915 < 1: touching
  const auto run = [&](double yi) {
    // i at height yi, j at yi + gap_dy (wrapped into the cell: its image above).
    double yj = yi + gap_dy, xi = 4.0, xj = xi + gap_dx;
    if (yj >= l) {  // j's copy in the cell is its image below: r - a_2
      yj -= l;
      xj -= tilt;
    }
    SampleState s = test::make_sample(l, l, {xi, xj}, {yi, yj}, {0.5, 0.5});
    s.tilt = tilt;
    s.vtilt = rate * l;
    s.vx = {0.01, -0.02};
    s.vy = {0.0, 0.015};
    System sys(s, test::contact_params(kKn, 0.5 * kKn, 0.5, 0.3), test::serial_integration());
    for (int k = 0; k < 5; ++k) sys.step();
    const ContactData cd = contact_data(sys);
    EXPECT_EQ(cd.i.size(), 1u);
    return std::make_pair(cd.fn_el.empty() ? 0.0 : cd.fn_el[0], cd.ft.empty() ? 0.0 : cd.ft[0]);
  };
  const auto across = run(9.6), inside = run(4.0);
  ASSERT_GT(inside.first, 0.5);
  ASSERT_NE(inside.second, 0.0);  // the shear loads the tangential spring
  EXPECT_NEAR(across.first, inside.first, 1e-9 * inside.first);
  EXPECT_NEAR(across.second, inside.second, 1e-9 * std::abs(inside.second));
}

// A packing of 200 disks prepared at P = 1 (kappa = 1e3, so that the tests
// shear it in few steps), made once.
const EngineState& packing() {
  static const EngineState state = [] {
    System sys(make_gas(200, 0.2, 5), test::contact_params(kKn, kKn, 0.3, 1.0), test::serial_integration());
    for (int a = 0; a < 2; ++a) sys.cell().hold_stress(a, 1.0);
    sys.compute_forces();
    for (int k = 0; k < 400 && !is_equilibrium(measure(sys), EquilibriumTolerances{}); ++k) sys.run(500);
    EXPECT_TRUE(is_equilibrium(measure(sys), EquilibriumTolerances{}));
    return sys.save();
  }();
  return state;
}

// The packing sheared at T' = rate with both sides fixed (simple shear).
std::unique_ptr<System> shearing(double rate, const IntegrationParams& ip) {
  auto sys = std::make_unique<System>(packing(), test::contact_params(kKn, kKn, 0.3, 1.0), ip);
  for (int a = 0; a < 2; ++a) sys->cell().drive(a, 0.0);
  sys->cell().tilt_velocity = rate;
  return sys;
}

// Steady simple shear of the packing at T' = const: the fluctuating
// momentum sum m u stays 0 to rounding through several remaps, every remap
// takes the tilt back within +-L_1/2, and tilt + tilt_remapped is T' t as
// integrated; the sheared packing resists (sigma_12 of the sign opposing T').
TEST(ShearedCell, MomentumIsConservedUnderSteadyShearThroughRemaps) {
  IntegrationParams ip = test::serial_integration();
  ip.sort_every = 5;
  auto sys = shearing(2.0, ip);
  const double l = sys->cell().length[0];
  int remaps = 0;
  double last_tilt = sys->cell().tilt, stress = 0.0;
  const double t0 = sys->time(), tilt0 = sys->cell().tilt;
  const int steps = static_cast<int>(3.3 * l / 2.0 / sys->dt());
  for (int k = 0; k < steps; ++k) {
    sys->step();
    ASSERT_EQ(sys->flags(), 0u);
    if (sys->cell().tilt < last_tilt) ++remaps;
    last_tilt = sys->cell().tilt;
    // (remapped at the start of a step, then moved by one step)
    ASSERT_LE(std::abs(sys->cell().tilt), 0.5 * l + 2.0 * sys->dt() + 1e-12);
    if (k > steps / 3) stress += sys->stress().xy / (steps - steps / 3);
  }
  EXPECT_EQ(remaps, 3);
  const test::Momentum p = test::linear_momentum(*sys);
  ASSERT_GT(p.scale, 1.0);
  EXPECT_LT(std::abs(p.px), 1e-11 * p.scale);
  EXPECT_LT(std::abs(p.py), 1e-11 * p.scale);
  EXPECT_NEAR(sys->cell().tilt + sys->cell().tilt_remapped - tilt0, 2.0 * (sys->time() - t0), 1e-9);
  EXPECT_GT(measure(*sys).contacts, 200u);
  // The packing resists the shear: with soil mechanics signs (compression
  // positive, sigma_ab = (1/A) sum F_a r_b) a shear at T' > 0 (the image
  // above moving along +x) carries sigma_12 < 0.
  EXPECT_LT(stress, -0.05);
}

// A remap changes nothing physical: from a state sheared to T = 0.48 L_1,
// the same run with remaps at |T| > L_1/2 and at |T| > L_1 (none in this
// run) gives the same contact forces, pair by pair, to rounding, and the
// same stresses and real positions (modulo the images).
TEST(ShearedCell, RemapChangesOnlyTheRounding) {
  const IntegrationParams half = test::serial_integration();
  auto pre = shearing(1.0, half);
  const double l = pre->cell().length[0];
  while (pre->cell().tilt < 0.48 * l) pre->step();
  const EngineState at = pre->save();
  IntegrationParams whole = half;
  whole.remap_tilt = 1.0;
  const ContactParams c = test::contact_params(kKn, kKn, 0.3, 1.0);
  System a(at, c, half), b(at, c, whole);
  const int steps = static_cast<int>(0.1 * l / pre->dt());
  for (int k = 0; k < steps; ++k) {
    a.step();
    b.step();
  }
  ASSERT_LT(a.cell().tilt, 0.0);      // remapped
  ASSERT_GT(b.cell().tilt, 0.5 * l);  // not
  EXPECT_NEAR(a.cell().tilt + a.cell().tilt_remapped, b.cell().tilt + b.cell().tilt_remapped, 1e-12 * l);
  const Measurements ma = measure(a), mb = measure(b);
  EXPECT_EQ(ma.contacts, mb.contacts);
  EXPECT_NEAR(ma.sigma12, mb.sigma12, 1e-9 * mb.p);
  EXPECT_NEAR(ma.sigma1, mb.sigma1, 1e-9 * mb.p);
  const auto fa = forces_by_pair(a), fb = forces_by_pair(b);
  ASSERT_EQ(fa.size(), fb.size());
  ASSERT_GT(fa.size(), 200u);
  for (const auto& [key, f] : fa) {
    ASSERT_TRUE(fb.count(key));
    EXPECT_NEAR(fb.at(key).first, f.first, 1e-8 * (1.0 + std::abs(f.first)));
    EXPECT_NEAR(fb.at(key).second, f.second, 1e-8 * (1.0 + std::abs(f.first)));
  }
  const std::vector<std::uint32_t> ia = a.index_of_id(), ib = b.index_of_id();
  const double l2 = b.cell().length[1];
  for (std::uint32_t id = 0; id < a.grains().size(); ++id) {
    const Vec2 pa = test::position(a, ia[id]), pb = test::position(b, ib[id]);
    const double ny = std::round((pb.y - pa.y) / l2);
    const double dx = pb.x - pa.x - ny * b.cell().tilt;
    EXPECT_NEAR(dx - l * std::round(dx / l), 0.0, 1e-9) << id;
    EXPECT_NEAR(pb.y - pa.y - ny * l2, 0.0, 1e-9) << id;
  }
}

// A prepared packing keeps a residual sigma_12 (the rectangle cannot shear);
// with the tilt stress controlled at 0 the cell shears until sigma_12 = 0
// within the stress tolerance, and stays there; the static method, with the
// tilt as an unknown, follows a load increment on it as the dynamics does.
TEST(ShearedCell, StressControlledTiltBringsSigma12ToZero) {
  IntegrationParams ip = test::serial_integration();
  System sys(make_gas(200, 0.2, 5), test::contact_params(1e4, 1e4, 0.3, 1.0), ip);
  for (int a = 0; a < 2; ++a) sys.cell().hold_stress(a, 1.0);
  sys.compute_forces();
  EquilibriumTolerances tol;
  std::uint64_t steps = 0;
  while (!is_equilibrium(measure(sys), tol) && steps < 3'000'000) {
    sys.run(200);
    steps += 200;
  }
  const Measurements before = measure(sys);
  ASSERT_TRUE(is_equilibrium(before, tol));
  ASSERT_GT(std::abs(before.sigma12), 3e-4) << "no residual shear stress to remove";
  sys.cell().tilt_control = AxisControl::stress;
  sys.cell().target_shear = 0.0;
  const Measurements start = measure(sys);
  EXPECT_GT(start.stress_error, 3e-4);  // the criterion now sees sigma_12
  EXPECT_FALSE(is_equilibrium(start, tol));
  steps = 0;
  while (!is_equilibrium(measure(sys), tol) && steps < 3'000'000) {
    sys.run(200);
    steps += 200;
  }
  const Measurements after = measure(sys);
  ASSERT_TRUE(is_equilibrium(after, tol)) << describe_equilibrium(after, tol);
  EXPECT_LT(std::abs(after.sigma12), tol.stress);
  EXPECT_NE(sys.cell().tilt, 0.0);
  sys.run(20000);
  EXPECT_LT(std::abs(measure(sys).sigma12), 2.0 * tol.stress);

  // The static method with the shear unknown: one increment of sigma_22 on
  // this sheared state keeps sigma_12 at 0 and lands where the dynamics,
  // from the same state at the same load, comes to equilibrium. (mu = 1,
  // lest the dynamics' overshoot make contacts slide, which the network's
  // response does not include: at mu = 0.3 that alone is 2% on the
  // rectangle; the state first relaxed to 1e-7, lest the comparison count
  // the relaxation of what the default tolerances leave.)
  sys.set_mu(1.0);
  sys.compute_forces();
  EquilibriumTolerances tight;
  tight.force = tight.torque = 1e-7;
  tight.stress = 1e-7;
  steps = 0;
  while (!is_equilibrium(measure(sys), tight) && steps < 3'000'000) {
    sys.run(200);
    steps += 200;
  }
  ASSERT_TRUE(is_equilibrium(measure(sys), tight));
  System dyn(sys.save(), sys.contact(), sys.integration());
  StaticNetwork net = static_network(sys);
  ASSERT_TRUE(net.shear_dof);
  const double dsigma[2] = {0.0, 0.001};  // (0.01: a contact changes status, 0.6% apart)
  const IncrementResult inc = static_increment(net, dsigma);
  ASSERT_TRUE(inc.converged) << inc.message;
  const double tilt0 = sys.cell().tilt, l2 = sys.cell().length[1];
  apply_increment(sys, net, inc.dq, dsigma);
  const Measurements st = measure(sys);
  EXPECT_NEAR(st.sigma2, 1.001, 1e-6);
  EXPECT_LT(std::abs(st.sigma12), 1e-6);
  dyn.cell().hold_stress(1, 1.001);
  steps = 0;
  while (!is_equilibrium(measure(dyn), tight) && steps < 3'000'000) {
    dyn.run(200);
    steps += 200;
  }
  ASSERT_TRUE(is_equilibrium(measure(dyn), tight));
  const double d_dyn = (dyn.cell().length[1] - l2) / l2, d_st = (sys.cell().length[1] - l2) / l2;
  ASSERT_LT(d_dyn, -1e-7);
  EXPECT_NEAR(d_st, d_dyn, 1e-3 * std::abs(d_dyn));
  const double g_dyn = (dyn.cell().tilt - tilt0) / l2, g_st = (sys.cell().tilt - tilt0) / l2;
  EXPECT_NEAR(g_st, g_dyn, 1e-3 * std::abs(d_dyn));
  EXPECT_GT(std::abs(g_dyn), 1e-3 * std::abs(d_dyn));  // the sheared packing shears under sigma_22
}

}  // namespace
}  // namespace grains
