// Coulomb friction of the incremental tangential spring (docs/model.md §3):
//   F_T <- F_T - kt v_t dt,   |F_T| <= mu F_N^el = mu kn h  (else F_T = +-mu kn h, sliding)
// checked on the pure kernel and on a System whose two disks are driven
// kinematically (inverse mass and inertia set to 0, so the prescribed velocities
// stay constant and the geometry is known exactly at every step).
#include <gtest/gtest.h>

#include <cmath>

#include "physics_helpers.hpp"

namespace grains {
namespace {

constexpr double kKn = 1e4, kKt = 5e3, kMu = 0.3;
constexpr double kTol = 1e-12;

// Kernel: fixed overlap h, relative tangential velocity vt along t: the spring
// loads linearly (stick) until kt |sum vt dt| reaches mu kn h, then slides at the
// bound with F_T opposing the slip; reversing the slip unloads elastically.
TEST(CoulombKernel, SticksBelowThresholdThenSlidesAtMuTimesElasticNormalForce) {
  const double ri = 0.5, rj = 0.4, h = 1e-3, dt = 1e-3, vt = 5e-3;
  const Vec2 n{std::cos(0.7), std::sin(0.7)}, t = perp(n);
  const Vec2 rij = (ri + rj - h) * n;
  const Vec2 dv = vt * t;
  const double limit = kMu * kKn * h;  // 3
  double ft = 0.0, disp = 0.0;
  int stick = 0, slide = 0;
  for (int k = 0; k < 600; ++k) {
    const PairForce f =
        test::touching_contact<LeverArm::radius>(rij, ri, rj, dv, dv, 0.0, 0.0, kKn, kKt, kMu, 0.0, dt, ft);
    disp += vt * dt;
    ASSERT_TRUE(f.touching);
    EXPECT_NEAR(f.h, h, 1e-15);
    EXPECT_NEAR(f.fn_el, kKn * h, 1e-12);
    EXPECT_EQ(f.ft, ft);
    if (kKt * disp < limit * (1.0 - 1e-9)) {
      ++stick;
      EXPECT_FALSE(f.sliding) << "step " << k;
      EXPECT_NEAR(f.ft, -kKt * disp, kTol * kKt * disp) << "step " << k;
    } else if (kKt * disp > limit * (1.0 + 1e-9)) {
      ++slide;
      EXPECT_TRUE(f.sliding) << "step " << k;
      EXPECT_NEAR(f.ft, -limit, kTol * limit) << "step " << k;  // opposes vt > 0
    }
  }
  EXPECT_GT(stick, 100);
  EXPECT_GT(slide, 100);

  // Reversal: the spring unloads from -limit at once (no sliding), and slides again
  // only after a travel of 2 limit / kt.
  disp = 0.0;
  for (int k = 0; k < 600; ++k) {
    const PairForce f = test::touching_contact<LeverArm::radius>(rij, ri, rj, -1.0 * dv, -1.0 * dv, 0.0, 0.0,
                                                        kKn, kKt, kMu, 0.0, dt, ft);
    disp += vt * dt;
    if (kKt * disp < 2.0 * limit * (1.0 - 1e-9)) {
      EXPECT_FALSE(f.sliding) << "reversal step " << k;
      EXPECT_NEAR(f.ft, -limit + kKt * disp, kTol * limit) << "reversal step " << k;
    } else if (kKt * disp > 2.0 * limit * (1.0 + 1e-9)) {
      EXPECT_TRUE(f.sliding) << "reversal step " << k;
      EXPECT_NEAR(f.ft, limit, kTol * limit) << "reversal step " << k;
    }
  }
  EXPECT_NEAR(ft, limit, kTol * limit);
}

// The slip velocity includes the rotations with the selected lever arms:
// v_t = (v_j - v_i).t - (omega_i l_i + omega_j l_j).
template <LeverArm Lever>
void check_rotation_slip(double li_expected, double lj_expected) {
  const double ri = 0.5, rj = 0.4, h = 2e-3, dt = 1e-3, wi = 0.7, wj = -0.3;
  const Vec2 n{std::cos(-2.0), std::sin(-2.0)};
  const Vec2 rij = (ri + rj - h) * n;
  double ft = 0.0;
  const PairForce f =
      test::touching_contact<Lever>(rij, ri, rj, {}, {}, wi, wj, kKn, kKt, 100.0, 0.0, dt, ft);
  EXPECT_NEAR(f.li, li_expected, 1e-15);
  EXPECT_NEAR(f.lj, lj_expected, 1e-15);
  const double vt = -(wi * li_expected + wj * lj_expected);
  EXPECT_NEAR(f.ft, -kKt * vt * dt, kTol * std::abs(kKt * vt * dt));
  EXPECT_FALSE(f.sliding);
}

TEST(CoulombKernel, RotationsEnterSlipWithLeverArms) {
  check_rotation_slip<LeverArm::radius>(0.5, 0.4);
  check_rotation_slip<LeverArm::contact_point>(0.5 - 1e-3, 0.4 - 1e-3);
}

// The Coulomb bound uses kn h only, whatever the viscous force (approach or
// separation), and the viscous force is still applied in the normal direction.
TEST(CoulombKernel, BoundUsesElasticNormalForceOnly) {
  const double ri = 0.5, rj = 0.5, h = 1e-3, dt = 1e-4, c = 40.0;
  const Vec2 n{std::cos(1.1), std::sin(1.1)}, t = perp(n);
  const Vec2 rij = (ri + rj - h) * n;
  for (double vn : {-0.15, 0.15}) {  // approaching, separating
    const Vec2 dv = vn * n + (-50.0) * t;  // large slip: slides at once
    double ft = 0.0;
    const PairForce f =
        test::touching_contact<LeverArm::radius>(rij, ri, rj, dv, dv, 0.0, 0.0, kKn, kKt, kMu, c, dt, ft);
    EXPECT_NEAR(f.fn_v, -c * vn, 1e-12);
    EXPECT_GT(std::abs(f.fn_v), 0.5 * f.fn_el);  // the viscous part is not negligible
    EXPECT_TRUE(f.sliding);
    EXPECT_NEAR(f.ft, kMu * kKn * h, kTol * kMu * kKn * h);  // opposes slip along -t
  }
}

// Two disks, disk 0 spinning at omega about its fixed centre, disk 1 fixed (both
// kinematic), overlap h. Disk 0's surface drags disk 1: the contact sticks while
// kt omega l_0 t < mu kn h, then slides; every quantity is checked in the lab frame
// (no reliance on the internal pair orientation).
struct DrivenPair {
  SampleState sample;
  double r0 = 0.5, r1 = 0.4, h = 1e-3;
  Vec2 n01{std::cos(0.4), std::sin(0.4)};  // from disk 0 to disk 1
  DrivenPair() {
    const double d = r0 + r1 - h;
    sample = test::make_sample(20.0, 20.0, {10.0, 10.0 + d * n01.x}, {10.0, 10.0 + d * n01.y},
                               {r0, r1});
  }
};

void make_kinematic(System& sys) {
  for (std::size_t k = 0; k < sys.grains().size(); ++k) {
    sys.grains().inv_mass[k] = 0.0;
    sys.grains().inv_inertia[k] = 0.0;
  }
}

template <LeverArm Lever>
void check_driven_spin() {
  DrivenPair p;
  const double omega = 0.02;
  p.sample.omega = {omega, 0.0};
  System sys(p.sample, test::contact_params(kKn, kKt, kMu, 0.5, Lever), test::serial_integration());
  make_kinematic(sys);
  const auto idx = sys.index_of_id();
  const std::uint32_t a = idx[0], b = idx[1];
  const double dt = sys.dt();
  const double l0 = Lever == LeverArm::radius ? p.r0 : p.r0 - 0.5 * p.h;
  const double l1 = Lever == LeverArm::radius ? p.r1 : p.r1 - 0.5 * p.h;
  const Vec2 t01 = perp(p.n01);
  const Grains& g = sys.grains();
  int stick = 0, slide = 0;
  for (int k = 1; k <= 400; ++k) {
    sys.step();
    const Vec2 f1{g.fx[b], g.fy[b]};
    const double fn = dot(f1, p.n01), ftan = dot(f1, t01);
    EXPECT_NEAR(fn, kKn * p.h, 1e-10);  // repulsive, no normal motion: no viscous part
    EXPECT_NEAR(g.fx[a], -f1.x, 1e-13);
    EXPECT_NEAR(g.fy[a], -f1.y, 1e-13);
    const ContactData cd = contact_data(sys);
    ASSERT_EQ(cd.i.size(), 1u);
    EXPECT_NEAR(cd.h[0], p.h, 1e-14);
    const double limit = kMu * kKn * cd.h[0];
    const double load = kKt * omega * l0 * dt * k;  // kt times the accumulated slip
    if (load < limit * (1.0 - 1e-9)) {
      ++stick;
      EXPECT_FALSE(cd.sliding[0]) << "step " << k;
      EXPECT_NEAR(ftan, load, kTol * load) << "step " << k;
    } else if (load > limit * (1.0 + 1e-9)) {
      ++slide;
      EXPECT_TRUE(cd.sliding[0]) << "step " << k;
      EXPECT_NEAR(ftan, limit, kTol * limit) << "step " << k;
    }
    // Friction resists the spin of disk 0 and turns disk 1 the opposite way:
    // torques -l F_T about each centre, both negative here.
    EXPECT_NEAR(g.torque[a], -l0 * ftan, 1e-13);
    EXPECT_NEAR(g.torque[b], -l1 * ftan, 1e-13);
    EXPECT_LT(g.torque[a], 0.0);
    EXPECT_NEAR(std::abs(cd.ft[0]), ftan, 1e-12);
  }
  EXPECT_GT(stick, 50);
  EXPECT_GT(slide, 50);
}

TEST(CoulombSystem, SpinningDiskSticksThenSlidesRadiusLever) {
  check_driven_spin<LeverArm::radius>();
}

TEST(CoulombSystem, SpinningDiskSticksThenSlidesContactPointLever) {
  check_driven_spin<LeverArm::contact_point>();
}

// Disk 1 approaches disk 0 at a constant normal speed (zeta > 0, so a sizeable
// viscous force) while disk 0 spins fast enough to slide at once: the tangential
// force follows mu kn h(t), not mu (kn h + viscous), and the normal force is
// kn h + c v_n with c = 2 zeta sqrt(kn m0 m1 / (m0 + m1)).
TEST(CoulombSystem, SlidingBoundUsesElasticNormalForceDuringApproach) {
  DrivenPair p;
  const double zeta = 1.0, vn = 0.03, omega = 5.0;
  p.sample.omega = {omega, 0.0};
  p.sample.vx = {0.0, -vn * p.n01.x};
  p.sample.vy = {0.0, -vn * p.n01.y};
  System sys(p.sample, test::contact_params(kKn, kKt, kMu, zeta), test::serial_integration());
  make_kinematic(sys);
  const auto idx = sys.index_of_id();
  const std::uint32_t a = idx[0], b = idx[1];
  const double m0 = disk_mass(p.r0), m1 = disk_mass(p.r1);
  const double c = 2.0 * zeta * std::sqrt(kKn * m0 * m1 / (m0 + m1));
  const Grains& g = sys.grains();
  for (int k = 1; k <= 100; ++k) {
    sys.step();
    const double h = p.r0 + p.r1 - norm(test::position(sys, b) - test::position(sys, a));
    ASSERT_NEAR(h, p.h + vn * sys.dt() * k, 1e-12);
    ASSERT_NEAR(contact_data(sys).h.at(0), h, 1e-15);
    const Vec2 f1{g.fx[b], g.fy[b]};
    const double fn = dot(f1, p.n01), ftan = dot(f1, perp(p.n01));
    EXPECT_NEAR(fn, kKn * h + c * vn, 1e-9 * fn) << "step " << k;
    EXPECT_GT(c * vn, 0.1 * kKn * h);
    EXPECT_NEAR(ftan, kMu * kKn * h, kTol * kMu * kKn * h) << "step " << k;
    EXPECT_EQ(sys.pairs().sliding[0], 1u);
  }
}

// Lowering mu (as the preparation does when mu_test < mu_prep) clips F_T at the next step.
TEST(CoulombSystem, LoweredMuClipsStoredForce) {
  DrivenPair p;
  p.sample.omega = {0.02, 0.0};
  System sys(p.sample, test::contact_params(kKn, kKt, kMu, 0.0), test::serial_integration());
  make_kinematic(sys);
  sys.run(50);
  const double before = std::abs(sys.pairs().ft[0]);
  ASSERT_FALSE(sys.pairs().sliding[0]);
  const double mu_low = 0.5 * before / (kKn * p.h);
  sys.set_mu(mu_low);
  sys.step();
  EXPECT_TRUE(sys.pairs().sliding[0]);
  EXPECT_NEAR(std::abs(sys.pairs().ft[0]), mu_low * kKn * p.h, kTol * before);
}

}  // namespace
}  // namespace grains
