// Unit tests of the measurements of docs/model.md §6 and the equilibrium criterion of
// docs/model.md §7e on hand-built networks and configurations with known answers.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <vector>

#include "grains/analysis.hpp"
#include "grains/core/random.hpp"
#include "grains/params.hpp"
#include "grains/sample.hpp"
#include "grains/system.hpp"

namespace grains {
namespace {

using Flags = std::vector<std::uint8_t>;

Flags rattlers_of(std::size_t n, const std::vector<std::pair<std::uint32_t, std::uint32_t>>& c) {
  std::vector<std::uint32_t> ci, cj;
  for (auto [a, b] : c) {
    ci.push_back(a);
    cj.push_back(b);
  }
  return find_rattlers(n, ci, cj);
}

TEST(FindRattlers, TrianglePlusDanglingGrain) {
  EXPECT_EQ(rattlers_of(4, {{0, 1}, {1, 2}, {2, 0}, {3, 0}}), (Flags{0, 0, 0, 1}));
}

TEST(FindRattlers, ChainIsRemovedIteratively) {
  // Ends have 1 contact; removing them leaves new ends, until nothing is left.
  EXPECT_EQ(rattlers_of(5, {{0, 1}, {1, 2}, {2, 3}, {3, 4}}), (Flags{1, 1, 1, 1, 1}));
  // Order of the pair members and of the contacts does not matter.
  EXPECT_EQ(rattlers_of(5, {{4, 3}, {1, 0}, {3, 2}, {2, 1}}), (Flags{1, 1, 1, 1, 1}));
}

TEST(FindRattlers, IsolatedGrainsAndNoContacts) {
  EXPECT_EQ(rattlers_of(5, {{0, 1}, {1, 2}, {2, 0}}), (Flags{0, 0, 0, 1, 1}));
  EXPECT_EQ(rattlers_of(3, {}), (Flags{1, 1, 1}));
}

TEST(FindRattlers, SquareWithOneDiagonalHasNone) {
  EXPECT_EQ(rattlers_of(4, {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {0, 2}}), (Flags{0, 0, 0, 0}));
}

TEST(FindRattlers, TwoContactsInARingAreEnough) {
  // The rule is "fewer than 2": every grain of a ring has exactly 2.
  EXPECT_EQ(rattlers_of(6, {{0, 1}, {1, 2}, {2, 3}, {3, 4}, {4, 5}, {5, 0}}), Flags(6, 0));
  // A grain with 2 contacts bridging two triangles stays.
  EXPECT_EQ(rattlers_of(7, {{0, 1}, {1, 2}, {2, 0}, {3, 4}, {4, 5}, {5, 3}, {2, 6}, {6, 3}}),
            Flags(7, 0));
}

TEST(FindRattlers, Cascade) {
  // 4 hangs on 3 only; 3 has contacts with 0 and 4. Removing 4 leaves 3 with 1.
  EXPECT_EQ(rattlers_of(5, {{0, 1}, {1, 2}, {2, 0}, {0, 3}, {3, 4}}), (Flags{0, 0, 0, 1, 1}));
  // A tree hanging from a triangle: 3 carries 4 and 5 (leaves) and touches 0.
  // Removing the leaves drops 3 from 3 contacts to 1.
  EXPECT_EQ(rattlers_of(6, {{0, 1}, {1, 2}, {2, 0}, {0, 3}, {3, 4}, {3, 5}}),
            (Flags{0, 0, 0, 1, 1, 1}));
  // Deep cascade into the core: a triangle whose grain 2 is its only link to a
  // square with a diagonal; a chain through 2 -> the chain goes, the rest stays.
  EXPECT_EQ(rattlers_of(8, {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {0, 2}, {2, 4}, {4, 5}, {5, 6}, {6, 7}}),
            (Flags{0, 0, 0, 0, 1, 1, 1, 1}));
  // A path between two triangles through a grain with 3 contacts of which one is a
  // dangling chain: the chain goes, the bridge (2 left) stays.
  EXPECT_EQ(rattlers_of(9, {{0, 1}, {1, 2}, {2, 0}, {3, 4}, {4, 5}, {5, 3}, {2, 6}, {6, 3}, {6, 7},
                            {7, 8}}),
            (Flags{0, 0, 0, 0, 0, 0, 0, 1, 1}));
}

// Square lattice of m x m disks of radius 1/2 at spacing d < 1: each grain
// touches its 4 neighbours with h = 1 - d.
constexpr int kM = 6;
constexpr double kSpacing = 31.0 / 32.0;
constexpr double kH = 1.0 - kSpacing;

SampleState square_lattice() {
  SampleState s;
  s.lx = s.ly = kM * kSpacing;
  s.resize(kM * kM);
  for (int r = 0; r < kM; ++r) {
    for (int c = 0; c < kM; ++c) {
      const int k = r * kM + c;
      s.x[k] = (c + 0.5) * kSpacing;
      s.y[k] = (r + 0.5) * kSpacing;
      s.radius[k] = 0.5;
    }
  }
  return s;
}

SampleState without(const SampleState& in, std::size_t drop) {
  SampleState s;
  s.lx = in.lx;
  s.ly = in.ly;
  s.resize(in.size() - 1);
  for (std::size_t k = 0, o = 0; k < in.size(); ++k) {
    if (k == drop) continue;
    s.x[o] = in.x[k];
    s.y[o] = in.y[k];
    s.radius[o] = in.radius[k];
    ++o;
  }
  return s;
}

ContactParams contact(double kn, double mu) {
  ContactParams c;
  c.kn = kn;
  c.kt = kn;
  c.mu = mu;
  c.zeta = 0.5;
  return c;
}

IntegrationParams serial() {
  IntegrationParams ip;
  ip.threads = 1;
  return ip;
}

TEST(Measure, SquareLatticeCoordinationStressAndPhi) {
  const SampleState s = square_lattice();
  const double kn = 1000.0;
  System sys(s, contact(kn, 0.5), serial());
  const Measurements m = measure(sys);
  const double n = kM * kM;
  EXPECT_EQ(m.contacts, 2u * kM * kM);
  EXPECT_EQ(m.rattlers, 0u);
  EXPECT_DOUBLE_EQ(m.z, 4.0);
  EXPECT_EQ(m.x0, 0.0);
  EXPECT_EQ(m.sliding, 0u);
  EXPECT_EQ(m.xs, 0.0);
  const double area = s.lx * s.ly;
  EXPECT_NEAR(m.phi, n * std::numbers::pi * 0.25 / area, 1e-15);
  // Each grain has one horizontal and one vertical contact: sigma = kn h d / d^2.
  EXPECT_NEAR(m.sigma1, kn * kH / kSpacing, 1e-10);
  EXPECT_NEAR(m.sigma2, kn * kH / kSpacing, 1e-10);
  EXPECT_NEAR(m.sigma12, 0.0, 1e-10);
  EXPECT_NEAR(m.p, kn * kH / kSpacing, 1e-10);
  EXPECT_NEAR(m.q, 0.0, 1e-12);
  // Forces balance on every grain of the perfect lattice.
  EXPECT_LT(m.fmax, 1e-10);
  EXPECT_EQ(m.torque_max, 0.0);
  EXPECT_EQ(m.ec, 0.0);
  EXPECT_EQ(m.l1, s.lx);
  EXPECT_EQ(m.l2, s.ly);
}

TEST(Measure, LatticeWithAVacancyHasNoRattlers) {
  const SampleState s = without(square_lattice(), 14);
  System sys(s, contact(1000.0, 0.5), serial());
  const Measurements m = measure(sys);
  // The 4 neighbours of the hole keep 3 contacts each.
  EXPECT_EQ(m.contacts, 2u * kM * kM - 4u);
  EXPECT_EQ(m.rattlers, 0u);
  EXPECT_EQ(m.x0, 0.0);
  EXPECT_DOUBLE_EQ(m.z, 2.0 * 68.0 / 35.0);
}

TEST(Measure, ShrunkGrainIsARattler) {
  SampleState s = square_lattice();
  s.radius[20] = 0.25;  // 0.25 + 0.5 < spacing: touches nobody
  System sys(s, contact(1000.0, 0.5), serial());
  const Measurements m = measure(sys);
  EXPECT_EQ(m.contacts, 68u);
  EXPECT_EQ(m.rattlers, 1u);
  EXPECT_DOUBLE_EQ(m.x0, 1.0 / 36.0);
  EXPECT_DOUBLE_EQ(m.z, 2.0 * 68.0 / 35.0);
}

TEST(Measure, GrainsWithOneContactAreRattlersAndTheirContactsLeaveZ) {
  // Three shrunk grains (R 1/4), each moved by 1/4 towards one neighbour: at
  // 0.71875 < 0.75 from it, at >= 1.0005 from the others. The neighbours lie
  // right of, below and above them, so the rattler is the first grain of its
  // contact pair for some and the second for others, whatever the internal order.
  SampleState s = square_lattice();
  for (int k : {20, 9, 27}) s.radius[k] = 0.25;
  s.x[20] += 0.25;  // touches 21
  s.y[9] -= 0.25;   // touches 3
  s.y[27] += 0.25;  // touches 33
  System sys(s, contact(1000.0, 0.5), serial());
  const Measurements m = measure(sys);
  EXPECT_EQ(m.contacts, 72u - 12u + 3u);
  EXPECT_EQ(m.rattlers, 3u);
  EXPECT_DOUBLE_EQ(m.x0, 3.0 / 36.0);
  EXPECT_DOUBLE_EQ(m.z, 2.0 * 60.0 / 33.0);  // the rattlers' contacts are not counted
}

// Tangential histories on 12 horizontal lattice contacts: 5 above the Coulomb
// limit mu kn h, 7 below, the other 60 contacts without history.
SampleState lattice_with_history() {
  SampleState s = square_lattice();
  for (int k = 0; k < 12; ++k) {
    const int row = k / 2, col = 2 * (k % 2) + (k / 2) % 2;  // distinct (k, k+1) pairs
    const std::uint32_t a = row * kM + col;
    s.contact_i.push_back(a);
    s.contact_j.push_back(a + 1);
    const double sign = (k % 3 == 0) ? -1.0 : 1.0;
    s.contact_ft.push_back(sign * (k < 5 ? 20.0 : 5.0));
  }
  return s;
}

TEST(Measure, SlidingFractionCountsContactsAtTheCoulombLimit) {
  // kn h = 1000/32 = 31.25, mu = 0.4: limit 12.5; |ft| = 20 is projected, 5 is not.
  const SampleState s = lattice_with_history();
  System sys(s, contact(1000.0, 0.4), serial());
  const Measurements m = measure(sys);
  EXPECT_EQ(m.contacts, 72u);
  EXPECT_EQ(m.sliding, 5u);
  EXPECT_DOUBLE_EQ(m.xs, 5.0 / 72.0);
  // The projection keeps the sign; the others are untouched (dt = 0 in compute_forces).
  const SampleState e = sys.export_state();
  std::size_t at_limit = 0, kept = 0;
  for (std::size_t c = 0; c < e.contact_i.size(); ++c) {
    for (std::size_t k = 0; k < s.contact_i.size(); ++k) {
      if (e.contact_i[c] != s.contact_i[k] || e.contact_j[c] != s.contact_j[k]) continue;
      if (std::abs(s.contact_ft[k]) == 20.0) {
        EXPECT_NEAR(e.contact_ft[c], std::copysign(0.4 * 1000.0 * kH, s.contact_ft[k]), 1e-9);
        ++at_limit;
      } else {
        EXPECT_EQ(e.contact_ft[c], s.contact_ft[k]);
        ++kept;
      }
    }
  }
  EXPECT_EQ(at_limit, 5u);
  EXPECT_EQ(kept, 7u);
}

TEST(Measure, FrictionlessContactsAllSlide) {
  // mu = 0: the cone is F_T = 0 and every contact is on it (docs/model.md §3):
  // those with a history are projected to 0, those without (at rest, trial 0)
  // are there already; all 72 slide, X_s = 1, as the static method counts
  // them (no tangential stiffness) and as a frictionless wall's contacts do.
  const SampleState s = lattice_with_history();
  System sys(s, contact(1000.0, 0.0), serial());
  const Measurements m = measure(sys);
  EXPECT_EQ(m.contacts, 72u);
  EXPECT_EQ(m.sliding, 72u);
  EXPECT_EQ(m.xs, 1.0);
  for (double ft : sys.export_state().contact_ft) EXPECT_EQ(ft, 0.0);
  EXPECT_EQ(m.torque_max, 0.0);
  // mu > 0 at rest without history: inside the cone, not sliding.
  System rough(square_lattice(), contact(1000.0, 0.4), serial());
  EXPECT_EQ(measure(rough).sliding, 0u);
}

TEST(Measure, KineticEnergyPerGrainOfAGas) {
  SampleState s = make_gas(150, 0.2, 5);
  Random rng(77);
  double ekin = 0.0, erot = 0.0, kxx = 0.0, kyy = 0.0;
  for (std::size_t k = 0; k < s.size(); ++k) {
    s.vx[k] = rng.uniform(-1.0, 1.0);
    s.vy[k] = rng.uniform(-1.0, 1.0);
    s.omega[k] = rng.uniform(-3.0, 3.0);
    const double r = s.radius[k];
    const double m = 4.0 * r * r;      // (d/a)^2
    const double inertia = m * r * r / 2.0;  // m d^2 / 8
    ekin += 0.5 * m * (s.vx[k] * s.vx[k] + s.vy[k] * s.vy[k]);  // translation only
    erot += 0.5 * inertia * s.omega[k] * s.omega[k];
    kxx += m * s.vx[k] * s.vx[k];
    kyy += m * s.vy[k] * s.vy[k];
  }
  System sys(s, contact(1e4, 0.5), serial());
  const Measurements m1 = measure(sys);
  const double n = static_cast<double>(s.size());
  EXPECT_EQ(m1.contacts, 0u);
  EXPECT_NEAR(m1.ec, ekin / n, 1e-14 * ekin / n);
  EXPECT_EQ(m1.erot, 0.0);  // every grain of a gas is a rattler
  EXPECT_NEAR(m1.erot_rattlers, erot / n, 1e-14 * erot / n);
  const Measurements m2 = measure(sys, 2.5);
  EXPECT_NEAR(m2.ec, ekin / n / 2.5, 1e-14 * ekin / n);
  // No contacts: the static stress is zero, the dynamic one is the kinetic term.
  const double area = s.lx * s.ly;
  EXPECT_EQ(m1.sigma1, 0.0);
  EXPECT_EQ(m1.p, 0.0);
  EXPECT_NEAR(m1.sigma1_dyn, kxx / area, 1e-13 * kxx / area);
  EXPECT_NEAR(m1.sigma2_dyn, kyy / area, 1e-13 * kyy / area);
  EXPECT_NEAR(m1.phi, 0.2, 1e-12);
  // Every grain is a rattler.
  EXPECT_EQ(m1.rattlers, s.size());
  EXPECT_EQ(m1.x0, 1.0);
  EXPECT_EQ(m1.z, 0.0);
}

// Three disks, all numbers exact in binary: A (R 1/2) at (4, 4) touches
// B (R 1/2) at (4.875, 4) and C (R 3/8) at (4, 4.75), both with h = 1/8.
// kn = 8 gives F_N = 1; histories ft_AB = 1/4, ft_AC = -1/8.
SampleState three_disks() {
  SampleState s;
  s.lx = s.ly = 8.0;
  s.resize(3);
  s.x = {4.0, 4.875, 4.0};
  s.y = {4.0, 4.0, 4.75};
  s.radius = {0.5, 0.5, 0.375};
  s.contact_i = {0, 0};
  s.contact_j = {1, 2};
  s.contact_ft = {0.25, -0.125};
  return s;
}

TEST(Measure, NetForcesAndTorquesOfThreeDisks) {
  // Force of i on j: F_N n + F_T t, t = (-n_y, n_x); torques -l F_T on both.
  //   AB: n = (1, 0), t = (0, 1): on B (1, 1/4), on A (-1, -1/4); torques -1/8, -1/8
  //   AC: n = (0, 1), t = (-1, 0): on C (1/8, 1), on A (-1/8, -1); torques +1/16 (A), +3/64 (C)
  // Net: A (-9/8, -5/4), B (1, 1/4), C (1/8, 1); torques A -1/16, B -1/8, C 3/64.
  const SampleState s = three_disks();
  System sys(s, contact(8.0, 1.0), serial());
  const double fa2 = 81.0 / 64.0 + 25.0 / 16.0, fb2 = 1.0 + 1.0 / 16.0, fc2 = 1.0 / 64.0 + 1.0;
  for (double pressure : {1.0, 2.0}) {
    const Measurements m = measure(sys, pressure);
    EXPECT_EQ(m.contacts, 2u);
    EXPECT_NEAR(m.f2, std::sqrt((fa2 + fb2 + fc2) / 3.0) / pressure, 1e-14);
    EXPECT_NEAR(m.fmax, std::sqrt(fa2) / pressure, 1e-14);
    EXPECT_NEAR(m.torque_max, 0.125 / pressure, 1e-15);
    // sigma_ab = (1/A) sum F_a r_b: AB r = (7/8, 0), AC r = (0, 3/4).
    EXPECT_NEAR(m.sigma1, 0.875 / 64.0, 1e-15);
    EXPECT_NEAR(m.sigma2, 0.75 / 64.0, 1e-15);
    EXPECT_NEAR(m.sigma12, 0.5 * (0.25 * 0.875 + 0.125 * 0.75) / 64.0, 1e-15);
    EXPECT_NEAR(m.phi, std::numbers::pi * (0.25 + 0.25 + 0.140625) / 64.0, 1e-16);
    EXPECT_EQ(m.rattlers, 3u);  // A has 2 contacts, B and C one: the chain goes
  }
}

TEST(Measure, ContactPointLeverArms) {
  // l = R - h/2: AB l_A = l_B = 7/16; AC l_A = 7/16, l_C = 5/16.
  // Torques: A -7/64 + 7/128 = -7/128, B -7/64, C +5/128.
  ContactParams c = contact(8.0, 1.0);
  c.lever_arm = LeverArm::contact_point;
  System sys(three_disks(), c, serial());
  const Measurements m = measure(sys);
  EXPECT_NEAR(m.torque_max, 7.0 / 64.0, 1e-15);
}

TEST(Measure, LeverArmsOfBothGrainsOfAPair) {
  // Two disks, R_L = 1/2 and R_S = 3/8 at distance 3/4 (h = 1/8), F_N = 1, F_T = 1/4.
  // Torques -l F_T on both grains; the large one first or second in the pair.
  for (bool large_left : {true, false}) {
    for (LeverArm lever : {LeverArm::radius, LeverArm::contact_point}) {
      SampleState s;
      s.lx = s.ly = 8.0;
      s.resize(2);
      s.x = {large_left ? 2.0 : 2.75, large_left ? 2.75 : 2.0};
      s.y = {4.0, 4.0};
      s.radius = {0.5, 0.375};
      s.contact_i = {0};
      s.contact_j = {1};
      s.contact_ft = {0.25};
      ContactParams c = contact(8.0, 1.0);
      c.lever_arm = lever;
      System sys(s, c, serial());
      const bool cp = lever == LeverArm::contact_point;
      const double l_large = cp ? 0.4375 : 0.5, l_small = cp ? 0.3125 : 0.375;
      const Measurements m = measure(sys);
      EXPECT_NEAR(m.torque_max, l_large * 0.25, 1e-15) << large_left << " " << cp;
      EXPECT_NEAR(m.fmax, std::sqrt(1.0 + 1.0 / 16.0), 1e-14);
      EXPECT_NEAR(m.f2, std::sqrt(1.0 + 1.0 / 16.0), 1e-14);
      // The force stage of the System agrees, with the sign of docs/model.md §3.
      const std::vector<std::uint32_t> idx = sys.index_of_id();
      EXPECT_NEAR(sys.grains().torque[idx[0]], -l_large * 0.25, 1e-15) << large_left << " " << cp;
      EXPECT_NEAR(sys.grains().torque[idx[1]], -l_small * 0.25, 1e-15) << large_left << " " << cp;
    }
  }
}

TEST(Measure, ExternalForcesEnterTheNetForce) {
  System sys(three_disks(), contact(8.0, 1.0), serial());
  const std::uint32_t c = sys.index_of_id()[2], a = sys.index_of_id()[0];
  sys.grains().ext_fx[c] = -0.125;
  sys.grains().ext_fy[c] = -1.0;  // C is balanced now
  sys.grains().ext_fx[a] = 1.125;
  sys.grains().ext_fy[a] = 1.25;  // and A
  const Measurements m = measure(sys);
  EXPECT_NEAR(m.fmax, std::sqrt(1.0625), 1e-14);  // B is left
  EXPECT_NEAR(m.f2, std::sqrt(1.0625 / 3.0), 1e-14);
}

TEST(Measure, StressErrorOfStressControlledSides) {
  System sys(three_disks(), contact(8.0, 1.0), serial());
  EXPECT_EQ(measure(sys).stress_error, 0.0);  // strain controlled: no misfit
  sys.cell().control[1] = AxisControl::stress;
  sys.cell().target_stress[1] = 0.01;
  EXPECT_NEAR(measure(sys).stress_error, std::abs(0.75 / 64.0 - 0.01) / 0.01, 1e-13);
  sys.cell().control[0] = AxisControl::stress;
  sys.cell().target_stress[0] = 0.02;
  EXPECT_NEAR(measure(sys).stress_error, std::abs(0.875 / 64.0 - 0.02) / 0.02, 1e-13);
}

TEST(IsEquilibrium, StrictThresholdsOnEachTolerance) {
  EquilibriumTolerances tol;
  tol.force = 1e-4;
  tol.torque = 2e-4;
  tol.stress = 3e-4;
  Measurements ok;
  ok.fmax = 0.99e-4;
  ok.torque_max = 1.99e-4;
  ok.stress_error = 2.99e-4;
  EXPECT_TRUE(is_equilibrium(ok, tol));
  const double up = 1.0 + 1e-12;
  {
    Measurements m = ok;
    m.fmax = 1e-4 * up;
    EXPECT_FALSE(is_equilibrium(m, tol));
    m.fmax = 1e-4 / up;
    EXPECT_TRUE(is_equilibrium(m, tol));
  }
  {
    Measurements m = ok;
    m.torque_max = 2e-4 * up;
    EXPECT_FALSE(is_equilibrium(m, tol));
    m.torque_max = 2e-4 / up;
    EXPECT_TRUE(is_equilibrium(m, tol));
  }
  {
    Measurements m = ok;
    m.stress_error = 3e-4 * up;
    EXPECT_FALSE(is_equilibrium(m, tol));
    m.stress_error = 3e-4 / up;
    EXPECT_TRUE(is_equilibrium(m, tol));
  }
  // "Below" the tolerance: equal is not enough.
  for (int k = 0; k < 3; ++k) {
    Measurements m = ok;
    (k == 0 ? m.fmax : k == 1 ? m.torque_max : m.stress_error) = k == 0 ? 1e-4 : k == 1 ? 2e-4 : 3e-4;
    EXPECT_FALSE(is_equilibrium(m, tol)) << k;
  }
  Measurements nan = ok;
  nan.fmax = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(is_equilibrium(nan, tol));
}

TEST(IsEquilibrium, DefaultsAreSpecValues) {
  const EquilibriumTolerances tol;
  EXPECT_EQ(tol.criterion, EquilibriumCriterion::max_force);
  EXPECT_EQ(tol.force, 1e-4);
  EXPECT_EQ(tol.torque, 1e-4);
  EXPECT_EQ(tol.stress, 1e-4);
  EXPECT_EQ(tol.f2, 1e-5);  // series B: f_2 <= 1e-5 aP, e_c <= 1e-8 a^2 P
  EXPECT_EQ(tol.ec, 1e-8);
}

// Series B (f2_ec): f_2 and e_c at most their tolerances, whatever the
// largest force; the stresses on target and the cell at rest in both criteria.
TEST(IsEquilibrium, SeriesBCriterionOnF2AndEc) {
  EquilibriumTolerances tol;
  tol.criterion = EquilibriumCriterion::f2_ec;
  Measurements m;
  m.f2 = 1e-5;
  m.ec = 1e-8;
  m.fmax = 0.5;        // one grain far out: not part of this criterion
  m.torque_max = 0.5;
  EXPECT_TRUE(is_equilibrium(m, tol));
  const double up = 1.0 + 1e-12;
  Measurements a = m;
  a.f2 = 1e-5 * up;
  EXPECT_FALSE(is_equilibrium(a, tol));
  a = m;
  a.ec = 1e-8 * up;
  EXPECT_FALSE(is_equilibrium(a, tol));
  a = m;
  a.ec = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(is_equilibrium(a, tol));
  // The same state under series A fails on fmax.
  tol.criterion = EquilibriumCriterion::max_force;
  EXPECT_FALSE(is_equilibrium(m, tol));
}

TEST(IsEquilibrium, TheCellMustBeAtRestInBothCriteria) {
  for (const auto c : {EquilibriumCriterion::max_force, EquilibriumCriterion::f2_ec}) {
    EquilibriumTolerances tol;
    tol.criterion = c;
    tol.cell_rate = 1e-6;
    Measurements m;  // all zero: in equilibrium
    EXPECT_TRUE(is_equilibrium(m, tol));
    m.cell_rate = 0.99e-6;
    EXPECT_TRUE(is_equilibrium(m, tol));
    m.cell_rate = 1e-6;
    EXPECT_FALSE(is_equilibrium(m, tol)) << to_name(c);
    m.cell_rate = 0.0;
    m.stress_error = 2e-4;
    EXPECT_FALSE(is_equilibrium(m, tol)) << to_name(c);
  }
}

// e_c is the translational energy; the spin goes to erot (network grains)
// or erot_rattlers: a lattice whose grains all spin, plus a lone spinning
// grain (a rattler), at rest otherwise, has e_c = 0.
TEST(Measure, SpinIsNotKineticEnergyOfTranslation) {
  SampleState s = square_lattice();
  s.lx = s.ly = kM * kSpacing + 2.0;  // room for a lone grain at the corner
  s.resize(kM * kM + 1);
  s.x.back() = s.y.back() = kM * kSpacing + 1.0;
  s.radius.back() = 0.5;
  for (std::size_t k = 0; k < s.size(); ++k) s.omega[k] = k + 1 == s.size() ? 4.0 : 2.0;
  System sys(s, contact(1000.0, 0.5), serial());
  const Measurements m = measure(sys);
  const double n = static_cast<double>(s.size());
  const double inertia = 1.0 * 0.25 / 2.0;  // m d^2 / 8, m = 1, d = 1
  EXPECT_EQ(m.ec, 0.0);
  EXPECT_EQ(m.rattlers, 1u);
  EXPECT_NEAR(m.erot, (n - 1.0) * 0.5 * inertia * 4.0 / n, 1e-14);
  EXPECT_NEAR(m.erot_rattlers, 0.5 * inertia * 16.0 / n, 1e-14);
  // A translation of the lone grain is e_c, whatever it is.
  SampleState t = s;
  t.vx.back() = 0.3;
  t.vy.back() = -0.4;
  System sys2(t, contact(1000.0, 0.5), serial());
  EXPECT_NEAR(measure(sys2).ec, 0.5 * 1.0 * 0.25 / n, 1e-15);
  EXPECT_NEAR(measure(sys2, 2.0).ec, 0.5 * 1.0 * 0.25 / n / 2.0, 1e-15);
}

// The cell's strain rate of the stress-controlled sides, in 1/tau.
TEST(Measure, CellRateOfStressControlledSides) {
  System sys(three_disks(), contact(8.0, 1.0), serial());
  sys.cell().velocity[0] = 0.16;  // strain controlled: not counted
  sys.cell().velocity[1] = -0.04;
  EXPECT_EQ(measure(sys).cell_rate, 0.0);
  sys.cell().control[1] = AxisControl::stress;
  sys.cell().target_stress[1] = 0.01;
  EXPECT_NEAR(measure(sys).cell_rate, 0.04 / 8.0, 1e-15);
  // tau = sqrt(m / P): at P = 4 a rate of 1/tau is 2 per unit time.
  EXPECT_NEAR(measure(sys, 4.0).cell_rate, 0.04 / 8.0 / 2.0, 1e-15);
  sys.cell().control[0] = AxisControl::stress;
  EXPECT_NEAR(measure(sys).cell_rate, 0.16 / 8.0, 1e-15);
}

}  // namespace
}  // namespace grains
