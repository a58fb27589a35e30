// Objectivity of the tangential spring (docs/model.md §3) under a rigid rotation of a
// loaded pair at angular velocity omega: v_j - v_i = omega x r_ij and both disks
// spin at omega, so the slip velocity is
//   v_t = omega |r_ij| - omega (l_i + l_j)
//       = 0                 with l = R - h/2 (contact_point: l_i + l_j = |r_ij|)
//       = -omega h          with l = R       (radius: l_i + l_j = |r_ij| + h)
// and the radius choice makes F_T creep by kt omega h per unit time.
//
// A free rigid rotation of a pair in contact is not a solution of the dynamics
// (the contact pushes the disks apart, nothing provides the centripetal force),
// so the rotation is imposed: (1) on the kernel, evaluated on the exactly
// rotated geometry with the exact rigid velocity field; (2) on a System whose
// disks are kinematic (inverse mass and inertia 0), with the velocities reset
// before each step to the rigid field at the midpoint of the step (Cayley
// rotation), so that the drift of the integrator rotates the pair rigidly.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "physics_helpers.hpp"

namespace grains {
namespace {

constexpr double kKn = 1e4, kKt = 1e4, kMu = 10.0;  // mu large: no sliding
constexpr double kRi = 0.5, kRj = 0.4, kH = 2e-3;

Vec2 rotate(Vec2 v, double a) {
  return {std::cos(a) * v.x - std::sin(a) * v.y, std::sin(a) * v.x + std::cos(a) * v.y};
}

struct KernelTurn {
  double ft0 = 0.0;
  double max_ft_change = 0.0;     // over the turn
  double max_force_misfit = 0.0;  // |F(theta) - R(theta) F(0)| / |F(0)|
  double ft_end = 0.0;
  double time = 0.0;
};

// The pair loaded first by a small tangential displacement at fixed geometry,
// then turned once around at omega by nsteps kernel evaluations.
template <LeverArm Lever>
KernelTurn kernel_turn(double omega, int nsteps) {
  const double dt = 2.0 * std::numbers::pi / (std::abs(omega) * nsteps);
  const Vec2 r0 = (kRi + kRj - kH) * Vec2{std::cos(0.3), std::sin(0.3)};
  double ft = 0.0;
  for (int k = 0; k < 20; ++k) {  // slip along -t: F_T = kn h / 2 > 0
    const Vec2 dv = (-0.5 * kKn * kH / (20 * kKt * dt)) * perp((1.0 / norm(r0)) * r0);
    test::touching_contact<Lever>(r0, kRi, kRj, dv, dv, 0.0, 0.0, kKn, kKt, kMu, 0.0, dt, ft);
  }
  KernelTurn out;
  out.ft0 = ft;
  double ft_probe = ft;  // force vector of the loaded pair at theta = 0 (no slip: dt = 0)
  const PairForce f0 =
      test::touching_contact<Lever>(r0, kRi, kRj, {}, {}, 0.0, 0.0, kKn, kKt, kMu, 0.0, 0.0, ft_probe);
  const Vec2 force0 = f0.fn_el * f0.n + f0.ft * perp(f0.n);
  for (int k = 1; k <= nsteps; ++k) {
    const double theta = omega * dt * k;
    const Vec2 r = rotate(r0, theta);
    const Vec2 dv = omega * perp(r);  // omega x r_ij
    const PairForce f =
        test::touching_contact<Lever>(r, kRi, kRj, dv, dv, omega, omega, kKn, kKt, kMu, 0.0, dt, ft);
    EXPECT_FALSE(f.sliding);
    const Vec2 force = f.fn_el * f.n + f.ft * perp(f.n);
    out.max_ft_change = std::max(out.max_ft_change, std::abs(ft - out.ft0));
    out.max_force_misfit =
        std::max(out.max_force_misfit, norm(force - rotate(force0, theta)) / norm(force0));
  }
  out.ft_end = ft;
  out.time = nsteps * dt;
  return out;
}

TEST(ObjectivityKernel, ContactPointLeverKeepsTangentialForceOverFullTurn) {
  for (double omega : {0.5, -3.0}) {
    const KernelTurn t = kernel_turn<LeverArm::contact_point>(omega, 20000);
    ASSERT_NEAR(t.ft0, 0.5 * kKn * kH, 1e-9);
    EXPECT_LT(t.max_ft_change, 1e-10 * t.ft0) << "omega " << omega;
    // The force turns with the pair (F_T is a scalar along the rotating t).
    EXPECT_LT(t.max_force_misfit, 1e-10) << "omega " << omega;
  }
}

TEST(ObjectivityKernel, RadiusLeverCreepsByKtOmegaHt) {
  for (double omega : {0.5, -3.0}) {
    const KernelTurn t = kernel_turn<LeverArm::radius>(omega, 20000);
    const double expected = kKt * omega * kH * t.time;  // = 2 pi kt h sign(omega)
    EXPECT_NEAR(t.ft_end - t.ft0, expected, 1e-9 * std::abs(expected)) << "omega " << omega;
    EXPECT_GT(std::abs(t.ft_end - t.ft0), 0.1 * t.ft0);  // far from negligible
  }
}

// System version. Pair centre c at rest; each disk at c + rho_k; before each
// step the velocities are set to omega x (rho_mid) with rho_mid the midpoint of
// the step under the Cayley rotation, which maps rho to
// rho' = rho + dt omega x (rho + rho')/2 exactly (|rho'| = |rho|), by an angle
// alpha = 2 atan(omega dt / 2). The spins are set to alpha / dt, the rotation
// rate of the discrete motion. The slip seen by the kernel (midpoint velocity
// projected on the end-of-step tangent) is then -(2/3) omega |r| (omega dt/2)^2
// + O(dt^4) for the contact_point lever, a second-order discretisation error,
// and -omega h plus the same term for the radius lever.
struct SystemTurn {
  double ft0 = 0.0, ft_end = 0.0, time = 0.0;
  double max_h_change = 0.0;
  double max_angle_misfit = 0.0;  // angle of F_on_j relative to n, change over the turn
};

template <LeverArm Lever>
SystemTurn system_turn(double omega, double dt_factor) {
  const Vec2 c{10.0, 10.0};
  const Vec2 n0{std::cos(0.3), std::sin(0.3)};
  const double d = kRi + kRj - kH;
  // Centre of mass at c (any point on the line would do for kinematic disks).
  const double mi = disk_mass(kRi), mj = disk_mass(kRj);
  const Vec2 rho_i = (-d * mj / (mi + mj)) * n0, rho_j = (d * mi / (mi + mj)) * n0;
  SampleState s = test::make_sample(20.0, 20.0, {c.x + rho_i.x, c.x + rho_j.x},
                                    {c.y + rho_i.y, c.y + rho_j.y}, {kRi, kRj});
  System sys(s, test::contact_params(kKn, kKt, kMu, 0.0, Lever),
             test::serial_integration(dt_factor));
  for (std::size_t k = 0; k < 2; ++k) {
    sys.grains().inv_mass[k] = 0.0;
    sys.grains().inv_inertia[k] = 0.0;
  }
  const auto idx = sys.index_of_id();
  const std::uint32_t a = idx[0], b = idx[1];
  Grains& g = sys.grains();
  const double dt = sys.dt();
  // Load the contact to F_T = kn h / 2: 20 steps of a slip of disk b along -t of
  // n0 (a displacement of 1e-3; the straight motion changes h by 6e-7, and h is
  // measured after it).
  const double vload = 0.5 * kKn * kH / (20 * kKt * dt);
  g.ux[b] = -vload * perp(n0).x;
  g.uy[b] = -vload * perp(n0).y;
  sys.run(20);
  const double alpha = 2.0 * std::atan(0.5 * omega * dt);
  const int nsteps = static_cast<int>(std::lround(2.0 * std::numbers::pi / std::abs(alpha)));
  auto angle_of_force = [&] {
    const Vec2 f{g.fx[b], g.fy[b]};
    const Vec2 n = (1.0 / norm(test::position(sys, b) - test::position(sys, a))) *
                   (test::position(sys, b) - test::position(sys, a));
    return std::atan2(dot(f, perp(n)), dot(f, n));
  };
  auto current_h = [&] { return kRi + kRj - norm(test::position(sys, b) - test::position(sys, a)); };
  SystemTurn out;
  out.ft0 = sys.pairs().ft.at(0);
  const double h0 = current_h(), angle0 = angle_of_force();
  for (int k = 0; k < nsteps; ++k) {
    for (std::uint32_t q : {a, b}) {
      const Vec2 rho = test::position(sys, q) - c;
      // Cayley: rho' = M rho with M = (I - W dt/2)^-1 (I + W dt/2); midpoint (rho + rho')/2.
      const double e = 0.5 * omega * dt, den = 1.0 + e * e;
      const Vec2 rho1{((1.0 - e * e) * rho.x - 2.0 * e * rho.y) / den,
                      (2.0 * e * rho.x + (1.0 - e * e) * rho.y) / den};
      const Vec2 mid = 0.5 * (rho + rho1);
      g.ux[q] = -omega * mid.y;
      g.uy[q] = omega * mid.x;
      g.omega[q] = alpha / dt;
    }
    sys.step();
    out.max_h_change = std::max(out.max_h_change, std::abs(current_h() - h0));
    out.max_angle_misfit = std::max(out.max_angle_misfit, std::abs(angle_of_force() - angle0));
  }
  EXPECT_EQ(sys.flags(), 0u);
  EXPECT_EQ(sys.pairs().sliding.at(0), 0u);
  out.ft_end = sys.pairs().ft.at(0);
  out.time = nsteps * dt;
  return out;
}

TEST(ObjectivitySystem, DrivenRotationContactPointVersusRadius) {
  const double omega = 2.0;
  const SystemTurn cp = system_turn<LeverArm::contact_point>(omega, 0.02);
  const SystemTurn cp_fine = system_turn<LeverArm::contact_point>(omega, 0.01);
  const SystemTurn rad = system_turn<LeverArm::radius>(omega, 0.02);
  ASSERT_GT(std::abs(cp.ft0), 0.4 * kKn * kH);
  EXPECT_DOUBLE_EQ(cp.ft0, rad.ft0);
  // The rotation is rigid: h constant.
  EXPECT_LT(cp.max_h_change, 1e-12);
  EXPECT_LT(rad.max_h_change, 1e-12);
  // Radius lever: creep kt omega h t, positive for omega > 0 (to O(alpha^2 |r| / h)).
  const double creep = kKt * omega * kH * rad.time;
  EXPECT_NEAR(rad.ft_end - rad.ft0, creep, 1e-3 * creep);
  EXPECT_GT(rad.max_angle_misfit, 0.1);
  // Contact-point lever: no creep, only the second-order slip of the discrete rotation.
  const double drift = cp.ft_end - cp.ft0, drift_fine = cp_fine.ft_end - cp_fine.ft0;
  EXPECT_LT(std::abs(drift), 1e-3 * creep);
  EXPECT_GT(std::abs(drift_fine), 0.0);
  EXPECT_GT(drift / drift_fine, 3.0);
  EXPECT_LT(drift / drift_fine, 5.0);
  // and the force turns with the pair (its angle to the normal is kept).
  EXPECT_LT(cp.max_angle_misfit, 2e-3);  // 7.6e-4 from the O(dt^2) drift above
}

}  // namespace
}  // namespace grains
