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

#include "grains/core/random.hpp"
#include "grains/protocols/preparation.hpp"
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
  g.ux()[b] = -vload * perp(n0).x;
  g.uy()[b] = -vload * perp(n0).y;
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
      g.ux()[q] = -omega * mid.y;
      g.uy()[q] = omega * mid.x;
      g.omega()[q] = alpha / dt;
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

// Objectivity of the whole model under a rotation of the frame (the contact
// law, the sheared periodic cell, its images and bins). A packing in the cell
// h = [[L_1, T], [0, L_2]], rotated by the angle that turns its side vector
// a_2 = (T, L_2) onto axis 1, is a packing in the cell of side vectors R a_2
// and -R a_1, h' = [[|a_2|, -L_1 T / |a_2|], [0, L_1 L_2 / |a_2|]]: the same
// grains and contacts, in another cell (another tilt, other sides, other bins
// and neighbour order). Its forces are the rotated forces, its stress tensor
// R sigma R^T, its pressure and energies the same; and, the cell at rest, its
// dynamics (the grains thrown at random, contacts made, broken and sliding) is
// the rotated dynamics, to the rounding of another summation order.
TEST(ObjectivityCell, RotatedShearedPackingIsTheRotatedPacking) {
  const ContactParams c = test::contact_params(1e4, 1e4, 0.3, 0.5, LeverArm::contact_point);
  System prep(make_gas(150, 0.2, 8), c, test::serial_integration());
  PreparationParams pp;
  pp.mu_prep = pp.mu_test = 0.3;  // (tilt "auto": sigma_12 held at 0, the cell ends sheared)
  ASSERT_TRUE(prepare_isotropic(prep, pp).equilibrium);
  SampleState s = prep.export_state();
  ASSERT_GT(std::abs(s.tilt), 1e-3 * s.lx);
  s.vlx = s.vly = s.vtilt = 0.0;
  for (double& y : s.y) y *= 1.0 - 2e-4;  // an axial strain: an anisotropic stress to rotate
  s.ly *= 1.0 - 2e-4;
  Random rng(5);
  for (std::size_t k = 0; k < s.size(); ++k) {  // of order 0.03 sqrt(P/m): collisions, sliding
    s.vx[k] = 0.03 * rng.uniform(-1.0, 1.0);
    s.vy[k] = 0.03 * rng.uniform(-1.0, 1.0);
    s.omega[k] = 0.03 * rng.uniform(-1.0, 1.0) / s.radius[k];
  }
  const double a2 = std::hypot(s.tilt, s.ly);
  const double cs = s.tilt / a2, sn = -s.ly / a2;  // R a_2 = (|a_2|, 0)
  const auto rot = [&](Vec2 v) { return Vec2{cs * v.x - sn * v.y, sn * v.x + cs * v.y}; };
  SampleState r = s;
  r.lx = a2;
  r.ly = s.lx * s.ly / a2;
  r.tilt = -s.lx * s.tilt / a2;
  for (std::size_t k = 0; k < s.size(); ++k) {
    const Vec2 p = rot({s.x[k], s.y[k]});
    double fy = p.y / r.ly;
    double fx = (p.x - r.tilt * fy) / r.lx;  // (fractional coordinates in h', then wrapped)
    fy -= std::floor(fy);
    fx -= std::floor(fx);
    r.x[k] = r.lx * fx + r.tilt * fy;
    r.y[k] = r.ly * fy;
    const Vec2 v = rot({s.vx[k], s.vy[k]});
    r.vx[k] = v.x;
    r.vy[k] = v.y;
  }
  const auto at_rest = [&](const SampleState& st) {
    auto sys = std::make_unique<System>(st, c, test::serial_integration());
    for (int a = 0; a < 2; ++a) {
      sys->cell().control[a] = AxisControl::strain;
      sys->cell().velocity[a] = 0.0;
    }
    sys->cell().tilt_control = AxisControl::strain;
    sys->cell().tilt_velocity = 0.0;
    sys->compute_forces();
    return sys;
  };
  auto a = at_rest(s), b = at_rest(r);
  ASSERT_EQ(a->dt(), b->dt());
  ASSERT_NE(a->cell().tilt, b->cell().tilt);
  const auto ia = a->index_of_id(), ib = b->index_of_id();
  double fscale = 0.0;
  for (double f : a->grains().fx) fscale = std::max(fscale, std::abs(f));
  // Largest misfit of the rotated forces and of the rotated real positions
  // (modulo the lattice of images of b's cell).
  const auto misfit = [&] {
    double df = 0.0, dx = 0.0;
    for (std::size_t id = 0; id < s.size(); ++id) {
      const Grains& ga = a->grains();
      const Grains& gb = b->grains();
      const std::uint32_t ka = ia[id], kb = ib[id];
      const Vec2 f = rot({ga.fx[ka], ga.fy[ka]});
      df = std::max({df, std::abs(f.x - gb.fx[kb]), std::abs(f.y - gb.fy[kb]),
                     std::abs(ga.torque[ka] - gb.torque[kb])});
      const Vec2 d = rot(test::position(*a, ka)) - test::position(*b, kb);
      double ny = d.y / b->cell().length[1];
      ny -= std::round(ny);
      double nx = (d.x - b->cell().tilt * (d.y / b->cell().length[1])) / b->cell().length[0];
      nx -= std::round(nx);
      dx = std::max(dx, std::hypot(nx * b->cell().length[0] + b->cell().tilt * ny, ny * b->cell().length[1]));
    }
    return std::pair{df / fscale, dx};
  };
  const auto [df0, dx0] = misfit();
  EXPECT_LT(df0, 1e-10);  // (1e-11: the rounding of the rotated positions, 1e-15 a, on overlaps of 1e-4 a)
  EXPECT_LT(dx0, 1e-12);
  const Measurements ma = measure(*a), mb = measure(*b);
  ASSERT_GT(ma.sigma2 - ma.sigma1, 0.1);
  const double sxx = cs * cs * ma.sigma1 - 2.0 * cs * sn * ma.sigma12 + sn * sn * ma.sigma2;
  const double syy = sn * sn * ma.sigma1 + 2.0 * cs * sn * ma.sigma12 + cs * cs * ma.sigma2;
  const double sxy = cs * sn * (ma.sigma1 - ma.sigma2) + (cs * cs - sn * sn) * ma.sigma12;
  EXPECT_NEAR(mb.sigma1, sxx, 1e-12);
  EXPECT_NEAR(mb.sigma2, syy, 1e-12);
  EXPECT_NEAR(mb.sigma12, sxy, 1e-12);
  EXPECT_NEAR(mb.p_dyn, ma.p_dyn, 1e-12);
  EXPECT_NEAR(test::kinetic_energy(*b), test::kinetic_energy(*a), 1e-12 * test::kinetic_energy(*a));
  std::size_t sliding = 0, changed = 0;
  const std::size_t contacts0 = ma.contacts;
  for (int k = 0; k < 20; ++k) {
    a->run(100);
    b->run(100);
    for (std::uint8_t sl : a->pairs().sliding) sliding += sl;
    changed = std::max(changed, static_cast<std::size_t>(std::abs(
                                    static_cast<long>(measure(*a).contacts) - static_cast<long>(contacts0))));
  }
  EXPECT_GT(sliding, 0u);
  EXPECT_GT(changed, 0u);
  ASSERT_EQ(a->flags(), 0u);
  const auto [df, dx] = misfit();
  EXPECT_LT(df, 1e-9) << "after 2000 steps";  // (7e-11: 414 sliding contact-steps, 12 contacts made or lost)
  EXPECT_LT(dx, 1e-10) << "after 2000 steps";
  EXPECT_EQ(measure(*b).contacts, measure(*a).contacts);
}

}  // namespace
}  // namespace grains
