// Periodic boundary (docs/model.md §5a): a contact through the boundary is the same
// contact as one inside the cell. Three copies of one colliding pair in one cell:
// A across x = 0, C across the corner (x = 0 and y = 0), B in the interior, all
// with the same branch vector (the same fractional offset), the same
// fluctuating velocities and spins. The pairs translate fast enough that the
// Verlet list is rebuilt (positions wrapped, image shifts changed, tangential
// history carried) while they touch, and grains of A and C cross the boundary.
// With a deforming cell (docs/model.md §5a: v = u + D r) the absolute velocities of the
// copies differ, but the relative affine velocity D r_ij is the same for all.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "physics_helpers.hpp"

namespace grains {
namespace {

constexpr double kL1 = 6.0, kL2 = 5.0;
constexpr double kR1 = 0.5, kR2 = 0.45;
constexpr int kSteps = 200;

// First grains of the three pairs; the second grain sits at first + (-0.8, 0.5)
// (|r| = 0.943, h = 6.6e-3), wrapped into the cell.
const Vec2 kFirst[3] = {{0.02, 1.5}, {3.4, 3.0}, {0.02, kL2 - 0.2}};
const Vec2 kOffset{-0.8, 0.5};

SampleState three_pairs() {
  std::vector<double> x, y, r;
  for (const Vec2& f : kFirst) {
    const Vec2 s{f.x + kOffset.x, f.y + kOffset.y};
    x.push_back(f.x);
    y.push_back(f.y);
    x.push_back(s.x - kL1 * std::floor(s.x / kL1));
    y.push_back(s.y - kL2 * std::floor(s.y / kL2));
    r.push_back(kR1);
    r.push_back(kR2);
  }
  SampleState s = test::make_sample(kL1, kL2, x, y, r);
  // Common translation (-3, 1.2) plus relative motion: approach and slip, spins.
  for (int p = 0; p < 3; ++p) {
    s.vx[2 * p] = -3.0 - 0.3;
    s.vy[2 * p] = 1.2 + 0.1;
    s.omega[2 * p] = 2.0;
    s.vx[2 * p + 1] = -3.0 + 0.2;
    s.vy[2 * p + 1] = 1.2 - 0.25;
    s.omega[2 * p + 1] = -4.0;
  }
  return s;
}

// Snapshot of one pair after a step: force and torque on both grains, ft,
// branch vector (minimum image).
struct PairState {
  Vec2 f1, f2;
  double t1 = 0.0, t2 = 0.0, ft = 0.0;
  Vec2 r;
  bool listed = false;
};

struct PeriodicRun {
  std::vector<std::vector<PairState>> pairs{3};  // [pair][step]
  double force_scale = 0.0;                       // largest |F| seen
  std::uint64_t rebuilds_in_contact = 0;
  bool shift_changed_in_contact = false;  // pair A's image shift changed while touching
  bool wrapped = false;                   // first grain of A crossed x = 0
};

PeriodicRun run_pairs(bool deform, double skin = 0.1) {
  SampleState s = three_pairs();
  ContactParams c = test::contact_params(1e4, 5e3, 0.5, 0.3);
  IntegrationParams ip = test::serial_integration();
  ip.skin = skin;
  System sys(s, c, ip);
  if (deform) {
    sys.cell().velocity[0] = 0.01 * kL1;
    sys.cell().velocity[1] = -0.01 * kL2;
  }
  const auto idx = sys.index_of_id();
  const Grains& g = sys.grains();
  PeriodicRun out;
  std::uint64_t rebuilds = sys.rebuilds();
  int shift_a = -2;
  for (int k = 0; k < kSteps; ++k) {
    sys.step();
    bool touching = false;
    for (int p = 0; p < 3; ++p) {
      const std::uint32_t a = idx[2 * p], b = idx[2 * p + 1];
      PairState ps;
      ps.f1 = {g.fx[a], g.fy[a]};
      ps.f2 = {g.fx[b], g.fy[b]};
      ps.t1 = g.torque[a];
      ps.t2 = g.torque[b];
      const PairList& pl = sys.pairs();
      const std::uint32_t i = std::min(a, b), j = std::max(a, b);
      for (std::uint32_t q = pl.start[i]; q < pl.start[i + 1]; ++q) {
        if (pl.j[q] != j) continue;
        ps.listed = true;
        ps.ft = pl.ft[q];
        if (p == 0) {
          if (shift_a != -2 && shift_a != pl.shift_x[q] && ps.ft != 0.0) {
            out.shift_changed_in_contact = true;
          }
          shift_a = pl.shift_x[q];
        }
      }
      // Minimum-image branch vector from a to b.
      ps.r = test::position(sys, b) - test::position(sys, a);
      const double l1 = sys.cell().length[0], l2 = sys.cell().length[1];
      ps.r = {ps.r.x - l1 * std::round(ps.r.x / l1), ps.r.y - l2 * std::round(ps.r.y / l2)};
      touching = touching || norm(ps.r) < kR1 + kR2;
      out.force_scale = std::max(out.force_scale, norm(ps.f1));
      out.pairs[p].push_back(ps);
    }
    if (touching && sys.rebuilds() > rebuilds) ++out.rebuilds_in_contact;
    rebuilds = sys.rebuilds();
  }
  EXPECT_EQ(sys.flags(), 0u);
  out.wrapped = sys.export_state().x[0] > 0.5 * kL1;
  return out;
}

// Largest difference between pair p and the interior pair B, relative to the
// force scale for forces and torques, absolute for the branch vectors.
struct Misfit {
  double force = 0.0, branch = 0.0;
};
Misfit compare(const PeriodicRun& r, int p) {
  Misfit m;
  for (int k = 0; k < kSteps; ++k) {
    const PairState& x = r.pairs[p][k];
    const PairState& b = r.pairs[1][k];
    EXPECT_EQ(x.listed, b.listed);
    m.force = std::max({m.force, norm(x.f1 - b.f1), norm(x.f2 - b.f2), std::abs(x.t1 - b.t1),
                        std::abs(x.t2 - b.t2), std::abs(x.ft - b.ft)});
    m.branch = std::max(m.branch, norm(x.r - b.r));
  }
  m.force /= r.force_scale;
  return m;
}

void expect_copies_agree(const PeriodicRun& r) {
  ASSERT_GT(r.force_scale, 10.0);
  EXPECT_GE(r.rebuilds_in_contact, 1u);
  EXPECT_TRUE(r.shift_changed_in_contact);
  EXPECT_TRUE(r.wrapped);
  // The contact had friction (the slip loads ft) and ended during the run.
  double ftmax = 0.0;
  for (const PairState& ps : r.pairs[1]) ftmax = std::max(ftmax, std::abs(ps.ft));
  EXPECT_GT(ftmax, 1.0);
  EXPECT_GT(norm(r.pairs[1].back().r), kR1 + kR2);
  for (int p : {0, 2}) {
    const Misfit m = compare(r, p);
    EXPECT_LT(m.force, 1e-12) << "pair " << p;
    EXPECT_LT(m.branch, 1e-12) << "pair " << p;
  }
}

TEST(Periodic, ContactAcrossBoundaryEqualsInteriorContact) {
  const PeriodicRun r = run_pairs(false);
  expect_copies_agree(r);
  // A skin so large that the list is not rebuilt during the contact gives the same
  // history: the rebuilds (wrapping, new image shifts) carry F_T intact.
  const PeriodicRun wide = run_pairs(false, 1.0);
  EXPECT_EQ(wide.rebuilds_in_contact, 0u);
  double diff = 0.0;
  for (int k = 0; k < kSteps; ++k) {
    diff = std::max(diff, norm(wide.pairs[0][k].f1 - r.pairs[0][k].f1));
    diff = std::max(diff, std::abs(wide.pairs[0][k].ft - r.pairs[0][k].ft));
  }
  EXPECT_LT(diff, 1e-12 * r.force_scale);
}

TEST(Periodic, ContactAcrossBoundaryEqualsInteriorContactInDeformingCell) {
  const PeriodicRun fixed = run_pairs(false);
  const PeriodicRun deformed = run_pairs(true);
  expect_copies_agree(deformed);
  // The affine relative velocity D r_ij changes the collision.
  double diff = 0.0;
  for (int k = 0; k < kSteps; ++k) {
    diff = std::max(diff, norm(deformed.pairs[0][k].f1 - fixed.pairs[0][k].f1));
    diff = std::max(diff, std::abs(deformed.pairs[0][k].ft - fixed.pairs[0][k].ft));
  }
  EXPECT_GT(diff, 1e-3 * fixed.force_scale);
}

// Grains carried by the cell deformation alone (u = 0, kinematic) see the
// relative velocity D r_ij: the tangential spring loads by -kt (D r_ij . t) dt per
// step and the viscous force is -c (D r_ij . n), for a pair inside the cell and
// for a pair across the corner alike.
TEST(Periodic, AffineVelocityEntersContact) {
  const double lx = 6.0, ly = 5.0, r1 = 0.5, r2 = 0.4, h = 3e-3, zeta = 0.5;
  const Vec2 n{std::cos(0.6), std::sin(0.6)};
  const double d = r1 + r2 - h;
  // Pair 0 inside, pair 1 across the corner (first grain near (L1, L2)).
  SampleState s = test::make_sample(
      lx, ly, {2.0, 2.0 + d * n.x, lx - 0.1, lx - 0.1 + d * n.x - lx},
      {2.0, 2.0 + d * n.y, ly - 0.1, ly - 0.1 + d * n.y - ly}, {r1, r2, r1, r2});
  System sys(s, test::contact_params(1e4, 1e4, 100.0, zeta), test::serial_integration());
  for (std::size_t k = 0; k < 4; ++k) {
    sys.grains().inv_mass[k] = 0.0;
    sys.grains().inv_inertia[k] = 0.0;
  }
  sys.cell().velocity[0] = 0.05 * lx;
  sys.cell().velocity[1] = -0.05 * ly;
  const double m1 = disk_mass(r1), m2 = disk_mass(r2);
  const double c = 2.0 * zeta * std::sqrt(1e4 * m1 * m2 / (m1 + m2));
  const auto idx = sys.index_of_id();
  const Grains& g = sys.grains();
  double expected_ft[2] = {0.0, 0.0};
  double ft_scale = 0.0;
  for (int k = 0; k < 100; ++k) {
    sys.step();
    const double d0 = sys.cell().velocity[0] / sys.cell().length[0];
    const double d1 = sys.cell().velocity[1] / sys.cell().length[1];
    for (int p = 0; p < 2; ++p) {
      const std::uint32_t a = idx[2 * p], b = idx[2 * p + 1];
      Vec2 r = test::position(sys, b) - test::position(sys, a);
      r = {r.x - sys.cell().length[0] * std::round(r.x / sys.cell().length[0]),
           r.y - sys.cell().length[1] * std::round(r.y / sys.cell().length[1])};
      const Vec2 nn = (1.0 / norm(r)) * r, t = perp(nn);
      const Vec2 dv{d0 * r.x, d1 * r.y};  // relative velocity v_b - v_a
      expected_ft[p] -= 1e4 * dot(dv, t) * sys.dt();
      const Vec2 f{g.fx[b], g.fy[b]};
      const double hh = r1 + r2 - norm(r);
      // Force on b: (kn h + F_v) n + F_T t, with F_T along t of the pair a -> b.
      EXPECT_NEAR(dot(f, t), expected_ft[p], 1e-10 * std::abs(expected_ft[p]) + 1e-12)
          << "pair " << p << " step " << k;
      EXPECT_NEAR(dot(f, nn), 1e4 * hh - c * dot(dv, nn), 1e-9) << "pair " << p << " step " << k;
      ft_scale = std::max(ft_scale, std::abs(expected_ft[p]));
    }
  }
  EXPECT_GT(ft_scale, 1.0);
  EXPECT_NEAR(expected_ft[0], expected_ft[1], 1e-12 * ft_scale);
}

}  // namespace
}  // namespace grains
