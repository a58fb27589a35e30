// The contact law's shared pieces (contact.hpp): one Coulomb projection and
// "sliding" rule, one viscous share of the contact boundary, one grain-wall
// geometry. The wall kernel must be the pair kernel with a partner of zero
// radius and no rotation, bit for bit, touching, at the boundary and apart,
// frictional or not; and the static method's wall geometry must be the time
// step's: the same contacts and distances, the same forces at the state, and
// a Jacobian whose wall rows are the derivatives of the time step's forces.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <random>

#include "grains/static/stiffness.hpp"
#include "physics_helpers.hpp"

namespace grains {
namespace {

constexpr double kKn = 1e4, kKt = 7e3, kC = 30.0, kDt = 1e-3;

TEST(ContactPieces, CoulombProjectionIsTheConditionOfTheModel) {
  // |F_T| <= mu F_N^el is kept (the cone is closed), beyond it F_T = +-mu F_N^el;
  // on the cone the force is kept and the contact slides (docs/model.md §3).
  EXPECT_EQ(coulomb_projection(0.3, 0.5, 1.0), 0.3);
  EXPECT_FALSE(coulomb_slides(0.3, 0.5, 1.0));
  EXPECT_EQ(coulomb_projection(0.5, 0.5, 1.0), 0.5);
  EXPECT_TRUE(coulomb_slides(0.5, 0.5, 1.0));
  EXPECT_FALSE(coulomb_slides(std::nextafter(0.5, 0.0), 0.5, 1.0));
  EXPECT_EQ(coulomb_projection(0.7, 0.5, 1.0), 0.5);
  EXPECT_TRUE(coulomb_slides(0.7, 0.5, 1.0));
  EXPECT_EQ(coulomb_projection(-0.7, 0.5, 1.0), -0.5);
  EXPECT_TRUE(coulomb_slides(-0.7, 0.5, 1.0));
  // Frictionless: every tangential increment is projected away, and every
  // contact slides, at rest too (its F_T = 0 is on the cone F_T = 0).
  EXPECT_EQ(coulomb_projection(1e-9, 0.0, 1.0), 0.0);
  EXPECT_TRUE(coulomb_slides(1e-9, 0.0, 1.0));
  EXPECT_TRUE(coulomb_slides(-1e-9, 0.0, 1.0));
  EXPECT_TRUE(coulomb_slides(0.0, 0.0, 1.0));
  EXPECT_EQ(coulomb_projection(0.0, 0.0, 1.0), 0.0);
  EXPECT_EQ(coulomb_limit(0.5, 3.0), 1.5);
}

TEST(ContactPieces, BoundaryShareOfTheViscousForce) {
  const double avn = 0.4;  // |v_n| dt
  EXPECT_EQ(boundary_share(0.3, avn), 1.0);
  EXPECT_EQ(boundary_share(0.2, avn), 1.0);          // h = avn / 2: the whole step
  EXPECT_EQ(boundary_share(0.1, avn), 0.5 + 0.1 / avn);
  EXPECT_EQ(boundary_share(-0.1, avn), 0.5 - 0.1 / avn);
  EXPECT_EQ(boundary_share(-0.2, avn), 0.0);
  EXPECT_EQ(boundary_share(-0.3, avn), 0.0);
  // At rest: no share apart, the whole of it touching, no NaN at h = 0.
  EXPECT_EQ(boundary_share(-1e-3, 0.0), 0.0);
  EXPECT_EQ(boundary_share(0.0, 0.0), 1.0);
  EXPECT_EQ(boundary_share(1e-3, 0.0), 1.0);
  EXPECT_EQ(viscous_normal_force(kC, -2.0, 0.1, 0.2), -kC * -2.0 * (0.5 + 0.1 / 0.4));
}

// A wall contact against the pair kernel with partner i of zero radius at the
// foot of the grain on the wall: rij = d nw with d a power of two, so that
// n = rij / |rij| is exactly nw. Without spin every intermediate value is the
// same in both kernels, so every result must have the same bits.
template <LeverArm Lever>
void expect_wall_kernel_is_the_pair_kernel() {
  std::mt19937_64 rng(23);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int sliding = 0, frictionless_sliding = 0, sticking = 0, boundary = 0, apart_share = 0,
      apart_none = 0;
  for (int k = 0; k < 8000; ++k) {
    const int w = k % 4;
    const Vec2 nw = wall_normal(w);
    const double d = (k / 4) % 2 == 0 ? 0.25 : 0.5;
    const double r = d + 2e-3 * u(rng);  // touching or apart by up to 2e-3
    const double mu = (k / 8) % 3 == 0 ? 0.0 : 0.4;
    const Vec2 dvh{u(rng), u(rng)}, dvp{2.0 * u(rng), 2.0 * u(rng)};
    const double ft0 = (k / 8) % 5 == 0 ? 0.0 : 5.0 * u(rng);
    double ft_wall = ft0, ft_pair = ft0;
    const PairForce fw =
        wall_force<Lever, true>(nw, d, r, dvh, dvp, 0.0, kKn, kKt, mu, kC, kDt, ft_wall);
    const Vec2 rij = d * nw;
    const PairForce fp = listed_pair_force<Lever>(rij, dot(rij, rij), 0.0, r, dvh, dvp, 0.0, 0.0,
                                                  kKn, kKt, mu, kC, kDt, ft_pair);
    ASSERT_EQ(fp.n.x, nw.x) << k;
    ASSERT_EQ(fp.n.y, nw.y) << k;
    EXPECT_EQ(fw.touching, fp.touching) << k;
    EXPECT_EQ(fw.touching, d < r) << k;
    EXPECT_EQ(fw.h, fp.h) << k;
    EXPECT_EQ(fw.fn_el, fp.fn_el) << k;
    EXPECT_EQ(fw.fn_v, fp.fn_v) << k;
    EXPECT_EQ(fw.ft, fp.ft) << k;
    EXPECT_EQ(ft_wall, ft_pair) << k;
    EXPECT_EQ(fw.sliding, fp.sliding) << k;
    EXPECT_EQ(fw.lj, fp.lj) << k;
    EXPECT_EQ(fw.li, 0.0) << k;
    const double avn = std::abs(dot(dvp, nw)) * kDt;
    if (fw.touching) {
      if (fw.sliding) {
        ++sliding;
        frictionless_sliding += mu == 0.0;
        EXPECT_EQ(std::abs(fw.ft), coulomb_limit(mu, kKn * fw.h)) << k;
      } else {
        ++sticking;
      }
      boundary += fw.h < 0.5 * avn;
    } else {
      EXPECT_EQ(fw.fn_el, 0.0) << k;
      EXPECT_EQ(ft_wall, 0.0) << k;
      EXPECT_FALSE(fw.sliding) << k;
      (fw.fn_v != 0.0 ? apart_share : apart_none)++;
    }
  }
  // Both sides of the cone (frictionless contacts sliding as frictional ones
  // do), of the boundary rule touching, and of it apart.
  EXPECT_GT(sliding, 500);
  EXPECT_GT(frictionless_sliding, 300);
  EXPECT_GT(sticking, 500);
  EXPECT_GT(boundary, 100);
  EXPECT_GT(apart_share, 100);
  EXPECT_GT(apart_none, 100);
}

TEST(ContactPieces, WallKernelIsThePairKernelWithAZeroRadiusPartner) {
  expect_wall_kernel_is_the_pair_kernel<LeverArm::radius>();
  expect_wall_kernel_is_the_pair_kernel<LeverArm::contact_point>();
}

// With a spinning grain the two kernels round omega l differently (a sum of
// two products in the pair kernel): the same law to rounding.
TEST(ContactPieces, WallKernelWithSpinIsThePairKernel) {
  std::mt19937_64 rng(29);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 2000; ++k) {
    const Vec2 nw = wall_normal(k % 4);
    const double d = 0.5, r = d + 2e-3 * u(rng), omega = 3.0 * u(rng);
    const Vec2 dvh{u(rng), u(rng)}, dvp{u(rng), u(rng)};
    const double ft0 = 2.0 * u(rng);
    double ft_wall = ft0, ft_pair = ft0;
    const PairForce fw = wall_force<LeverArm::contact_point, true>(nw, d, r, dvh, dvp, omega, kKn,
                                                                   kKt, 0.4, kC, kDt, ft_wall);
    const Vec2 rij = d * nw;
    const PairForce fp = listed_pair_force<LeverArm::contact_point>(
        rij, dot(rij, rij), 0.0, r, dvh, dvp, 0.0, omega, kKn, kKt, 0.4, kC, kDt, ft_pair);
    EXPECT_EQ(fw.touching, fp.touching) << k;
    EXPECT_EQ(fw.fn_v, fp.fn_v) << k;
    EXPECT_NEAR(fw.ft, fp.ft, 1e-12 * (1.0 + std::abs(fp.ft))) << k;
    if (std::abs(std::abs(fp.ft) - 0.4 * kKn * fp.h) > 1e-9) {
      EXPECT_EQ(fw.sliding, fp.sliding) << k;  // (away from the cone's rounding)
    }
  }
}

// Four grains, each touching one wall of a box (left, right, bottom, top)
// and nothing else; walls stress controlled; frictional walls with loaded
// tangential springs inside their cones, or frictionless walls.
std::unique_ptr<System> boxed_grains(LeverArm lever, double wall_mu) {
  SampleState s = test::make_sample(40.0, 40.0, {5.42, 34.63, 20.0, 12.0},
                                    {20.0, 15.0, 5.37, 34.68}, {0.5, 0.45, 0.4, 0.35});
  s.walls = true;
  s.wall_position[kLeft] = 5.0;
  s.wall_position[kRight] = 35.0;
  s.wall_position[kBottom] = 5.0;
  s.wall_position[kTop] = 35.0;
  const int wall_of[4] = {kLeft, kRight, kBottom, kTop};
  s.wall_ft.assign(16, 0.0);
  if (wall_mu > 0.0) {
    for (int k = 0; k < 4; ++k) s.wall_ft[4 * k + wall_of[k]] = (k % 2 == 0 ? 40.0 : -25.0);
  }
  ContactParams c = test::contact_params(kKn, kKt, 0.5, 0.5, lever);
  c.wall_mu = wall_mu;
  auto sys = std::make_unique<System>(s, c, test::serial_integration());
  sys->cell().hold_stress(0, 1.0);
  sys->cell().hold_stress(1, 1.0);
  sys->compute_forces();
  return sys;
}

struct Response {
  double fx, fy, torque;
};
Response response(System& sys, std::uint32_t k) {
  sys.compute_forces();
  return {sys.grains().fx[k], sys.grains().fy[k], sys.grains().torque[k]};
}

void expect_static_wall_geometry_is_the_time_steps(LeverArm lever, double wall_mu) {
  const std::unique_ptr<System> owned = boxed_grains(lever, wall_mu);
  System& sys = *owned;
  const StaticNetwork net = static_network(sys);
  const WallContactData wd = wall_contact_data(sys);
  ASSERT_EQ(net.wall_contacts.size(), 4u);
  ASSERT_EQ(wd.grain.size(), 4u);
  ASSERT_TRUE(net.contacts.empty());
  const std::vector<double> zero(net.dofs(), 0.0);
  const std::vector<double> f0 = network_forces(net, zero);
  const Eigen::SparseMatrix<double> J = force_jacobian(net);
  for (std::size_t c = 0; c < 4; ++c) {
    const StaticWallContact& sc = net.wall_contacts[c];
    const std::uint32_t k = sc.k;
    const int w = sc.w, a = wall_axis(w);
    // The same contact, distance and status as the measurement's.
    EXPECT_EQ(wd.grain[c], k);
    EXPECT_EQ(wd.wall[c], w);
    EXPECT_EQ(sc.d0, wd.d[c]);
    EXPECT_EQ(sc.sliding, wd.sliding[c] != 0) << "wall " << w;
    EXPECT_EQ(sc.sliding, wall_mu == 0.0) << "wall " << w;
    const double x = sys.cell().length[a] * (a == 0 ? sys.grains().sx()[k] : sys.grains().sy()[k]);
    EXPECT_EQ(sc.d0, wall_sign(w) * (x - sys.cell().wall[w].position));  // docs/model.md §5b, by hand
    const WallMotion m = wall_motion(net, sc, zero);
    EXPECT_EQ(m.d, sc.d0);
    EXPECT_EQ(m.nw.x, wall_normal(w).x);
    EXPECT_EQ(m.nw.y, wall_normal(w).y);
    // The static residual at the state is the time step's force, bit for bit.
    const Response r0 = response(sys, k);
    EXPECT_EQ(f0[3 * k], r0.fx) << "wall " << w;
    EXPECT_EQ(f0[3 * k + 1], r0.fy) << "wall " << w;
    EXPECT_EQ(f0[3 * k + 2], r0.torque) << "wall " << w;
    EXPECT_NE((a == 0 ? r0.fx : r0.fy), 0.0);
    // Jacobian columns of the grain's normal displacement and of the wall's
    // position against central differences of the time step's forces
    // (moving a grain by hand changes its overlap, not its tangential history).
    const double eps = 1e-6;
    Grains& g = sys.grains();
    double& s_a = a == 0 ? g.sx()[k] : g.sy()[k];
    const double s0 = s_a;
    s_a = s0 + eps / sys.cell().length[a];
    const Response up = response(sys, k);
    s_a = s0 - eps / sys.cell().length[a];
    const Response down = response(sys, k);
    s_a = s0;
    const double moved = sys.cell().length[a] * (s0 + eps / sys.cell().length[a]) -
                         sys.cell().length[a] * (s0 - eps / sys.cell().length[a]);
    const double dfa = ((a == 0 ? up.fx : up.fy) - (a == 0 ? down.fx : down.fy)) / moved;
    const double dtq = (up.torque - down.torque) / moved;
    EXPECT_NEAR(J.coeff(3 * k + a, 3 * k + a), dfa, 1e-6 * kKn) << "wall " << w;
    EXPECT_NEAR(J.coeff(3 * k + a, 3 * k + a), -kKn, 1e-9 * kKn) << "wall " << w;
    EXPECT_NEAR(J.coeff(3 * k + 2, 3 * k + a), dtq, 1e-6 * (1.0 + std::abs(dtq))) << "wall " << w;
    if (lever == LeverArm::contact_point && wall_mu > 0.0) EXPECT_NE(dtq, 0.0) << "wall " << w;
    if (net.wall_dof[w]) {
      double& p = sys.cell().wall[w].position;
      const double p0 = p;
      p = p0 + eps;
      const Response wup = response(sys, k);
      p = p0 - eps;
      const Response wdown = response(sys, k);
      p = p0;
      const double dfp = ((a == 0 ? wup.fx : wup.fy) - (a == 0 ? wdown.fx : wdown.fy)) /
                         ((p0 + eps) - (p0 - eps));
      const auto col = static_cast<Eigen::Index>(net.wall_index(w));
      EXPECT_NEAR(J.coeff(3 * k + a, col), dfp, 1e-6 * kKn) << "wall " << w;
      EXPECT_NEAR(J.coeff(3 * k + a, col), kKn, 1e-9 * kKn) << "wall " << w;
    }
  }
}

TEST(ContactPieces, StaticWallGeometryIsTheTimeStepsOne) {
  for (LeverArm lever : {LeverArm::radius, LeverArm::contact_point}) {
    for (double wall_mu : {0.0, 0.3}) {
      SCOPED_TRACE(testing::Message() << (lever == LeverArm::radius ? "radius" : "contact_point")
                                      << ", wall_mu " << wall_mu);
      expect_static_wall_geometry_is_the_time_steps(lever, wall_mu);
    }
  }
}

}  // namespace
}  // namespace grains
