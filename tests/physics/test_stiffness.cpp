// The static method's tangent (docs/model.md §8): the closed-form Jacobian of the net
// contact forces and torques equals the finite-difference Jacobian of the
// dynamic code's own contact kernel (network_forces) to 1e-6 relative, on a
// prepared packing, with elastic and with sliding contacts, for both lever
// arms; and a hand-made pair gives the hand-computed entries.
// GCC 12 reports maybe-uninitialized inside Eigen's AVX-512 kernels with
// -march=native (a false positive in the library's code, not ours).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "grains/protocols/preparation.hpp"
#include "grains/static/increment.hpp"
#include "grains/static/stiffness.hpp"
#include "physics_helpers.hpp"

namespace grains {
namespace {

Eigen::MatrixXd finite_differences(const StaticNetwork& net, double eps) {
  const std::size_t dim = net.dofs();
  Eigen::MatrixXd J(dim, dim);
  std::vector<double> q(dim, 0.0);
  for (std::size_t c = 0; c < dim; ++c) {
    q[c] = eps;
    const std::vector<double> fp = network_forces(net, q);
    q[c] = -eps;
    const std::vector<double> fm = network_forces(net, q);
    q[c] = 0.0;
    for (std::size_t r = 0; r < dim; ++r) J(r, c) = (fp[r] - fm[r]) / (2.0 * eps);
  }
  return J;
}

double relative_difference(const Eigen::SparseMatrix<double>& a, const Eigen::MatrixXd& b) {
  const Eigen::MatrixXd d = Eigen::MatrixXd(a) - b;
  return d.cwiseAbs().maxCoeff() / b.cwiseAbs().maxCoeff();
}

class StiffnessOfAPacking : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    IntegrationParams ip;
    ip.threads = 1;
    sys_ = std::make_unique<System>(make_gas(120, 0.2, 21), test::contact_params(1e4, 5e3, 0.3, 1.0), ip);
    PreparationParams pp;
    pp.mu_prep = 0.3;
    pp.mu_test = 0.3;
    pp.tilt = TiltControl::fixed;  // a rectangle: the two sides' unknowns (the tilt's: ShearUnknown...)
    ok_ = prepare_isotropic(*sys_, pp).equilibrium;
  }
  static void TearDownTestSuite() { sys_.reset(); }
  static StaticNetwork network(LeverArm lever, bool some_sliding, bool with_cell = false) {
    StaticNetwork net = static_network(*sys_);
    net.lever = lever;
    if (!with_cell) net.cell_dof[0] = net.cell_dof[1] = false;
    if (some_sliding) {
      for (std::size_t c = 0; c < net.contacts.size(); c += 3) net.contacts[c].sliding = true;
    }
    return net;
  }
  static std::unique_ptr<System> sys_;
  static bool ok_;
};
std::unique_ptr<System> StiffnessOfAPacking::sys_;
bool StiffnessOfAPacking::ok_ = false;

TEST_F(StiffnessOfAPacking, EqualsFiniteDifferencesOfTheContactKernel) {
  ASSERT_TRUE(ok_);
  for (LeverArm lever : {LeverArm::radius, LeverArm::contact_point}) {
    for (bool sliding : {false, true}) {
      const StaticNetwork net = network(lever, sliding);
      ASSERT_GT(net.contacts.size(), 150u);
      const Eigen::SparseMatrix<double> J = force_jacobian(net);
      const Eigen::MatrixXd fd = finite_differences(net, 1e-7);
      EXPECT_LT(relative_difference(J, fd), 1e-6)
          << (lever == LeverArm::radius ? "radius" : "contact_point") << (sliding ? ", sliding" : "");
      // Symmetric exactly when no contact slides.
      const Eigen::MatrixXd dense(J);
      const double asym = (dense - dense.transpose()).cwiseAbs().maxCoeff() / dense.cwiseAbs().maxCoeff();
      if (sliding) {
        EXPECT_GT(asym, 1e-3);
      } else if (lever == LeverArm::radius) {
        // (the geometric terms of F_T leave a small asymmetry: -F_T/d n tᵀ)
        EXPECT_LT(asym, 0.05);
      }
    }
  }
}

// With the two stress-controlled sides of the cell as unknowns.
TEST_F(StiffnessOfAPacking, CellUnknownsEqualFiniteDifferences) {
  ASSERT_TRUE(ok_);
  for (LeverArm lever : {LeverArm::radius, LeverArm::contact_point}) {
    for (bool sliding : {false, true}) {
      const StaticNetwork net = network(lever, sliding, true);
      ASSERT_TRUE(net.cell_dof[0] && net.cell_dof[1]);
      ASSERT_EQ(net.dofs(), 3 * net.grains + 2);
      const Eigen::SparseMatrix<double> J = force_jacobian(net);
      const Eigen::MatrixXd fd = finite_differences(net, 1e-7);
      // Cell rows and columns are of order K_N L^2: compare them on their own scale.
      const Eigen::Index c0 = static_cast<Eigen::Index>(3 * net.grains);
      const Eigen::MatrixXd dense(J);
      const double scale = fd.bottomRows(2).cwiseAbs().maxCoeff();
      EXPECT_LT((dense.bottomRows(2) - fd.bottomRows(2)).cwiseAbs().maxCoeff(), 1e-6 * scale);
      const double cscale = fd.rightCols(2).cwiseAbs().maxCoeff();
      EXPECT_LT((dense.rightCols(2) - fd.rightCols(2)).cwiseAbs().maxCoeff(), 1e-6 * cscale);
      EXPECT_LT((dense.topLeftCorner(c0, c0) - fd.topLeftCorner(c0, c0)).cwiseAbs().maxCoeff(),
                1e-6 * fd.topLeftCorner(c0, c0).cwiseAbs().maxCoeff());
    }
  }
  // At the prepared state the cell residuals vanish (equilibrium at P = 1).
  const StaticNetwork net = network(LeverArm::radius, false, true);
  const std::vector<double> r = network_forces(net, std::vector<double>(net.dofs(), 0.0));
  EXPECT_LT(std::abs(r[3 * net.grains]), 1e-3 * net.area);
  EXPECT_LT(std::abs(r[3 * net.grains + 1]), 1e-3 * net.area);
}

// A sheared cell (tilt T != 0 after a shear, the tilt stress controlled):
// the shear unknown tau = ΔT / L_2 and its row R_12, and the sides' columns
// with r̃_x = r0_x - T r0_y / L_2, equal finite differences of the kernel.
TEST_F(StiffnessOfAPacking, ShearUnknownEqualsFiniteDifferences) {
  ASSERT_TRUE(ok_);
  System sheared(sys_->save(), sys_->contact(), sys_->integration());
  sheared.cell().tilt_velocity = 0.02 * sheared.cell().length[1];
  sheared.run(3000);
  sheared.cell().tilt_velocity = 0.0;
  sheared.cell().tilt_control = AxisControl::stress;
  sheared.cell().target_shear = 0.01;
  sheared.compute_forces();
  ASSERT_GT(std::abs(sheared.cell().tilt), 0.01);
  for (LeverArm lever : {LeverArm::radius, LeverArm::contact_point}) {
    for (bool sliding : {false, true}) {
      StaticNetwork net = static_network(sheared);
      net.lever = lever;
      if (sliding) {
        for (std::size_t c = 0; c < net.contacts.size(); c += 3) net.contacts[c].sliding = true;
      }
      ASSERT_TRUE(net.shear_dof && net.cell_dof[0] && net.cell_dof[1]);
      ASSERT_EQ(net.dofs(), 3 * net.grains + 3);
      ASSERT_EQ(net.shear_index(), 3 * net.grains + 2);
      const Eigen::MatrixXd dense(force_jacobian(net));
      const Eigen::MatrixXd fd = finite_differences(net, 1e-7);
      const Eigen::Index c0 = static_cast<Eigen::Index>(3 * net.grains);
      const double scale = fd.bottomRows(3).cwiseAbs().maxCoeff();
      EXPECT_LT((dense.bottomRows(3) - fd.bottomRows(3)).cwiseAbs().maxCoeff(), 1e-6 * scale);
      const double cscale = fd.rightCols(3).cwiseAbs().maxCoeff();
      EXPECT_LT((dense.rightCols(3) - fd.rightCols(3)).cwiseAbs().maxCoeff(), 1e-6 * cscale);
      EXPECT_LT((dense.topLeftCorner(c0, c0) - fd.topLeftCorner(c0, c0)).cwiseAbs().maxCoeff(),
                1e-6 * fd.topLeftCorner(c0, c0).cwiseAbs().maxCoeff());
      // The shear row is not empty: the sheared packing couples it to all.
      EXPECT_GT(dense.row(net.shear_index()).cwiseAbs().maxCoeff(), 1.0);
    }
  }
  // The residual of the shear row is the Love-Weber sigma_12 A against the target.
  const StaticNetwork net = static_network(sheared);
  const std::vector<double> r = network_forces(net, std::vector<double>(net.dofs(), 0.0));
  const Measurements m = measure(sheared);
  EXPECT_NEAR(r[net.shear_index()], (m.sigma12 - 0.01) * net.area, 1e-9 * net.area);
}

TEST_F(StiffnessOfAPacking, RigidTranslationsAreZeroModes) {
  ASSERT_TRUE(ok_);
  const Eigen::SparseMatrix<double> J = force_jacobian(network(LeverArm::radius, true));
  for (int a = 0; a < 2; ++a) {
    Eigen::VectorXd u = Eigen::VectorXd::Zero(J.cols());
    for (Eigen::Index k = 0; k < J.cols() / 3; ++k) u(3 * k + a) = 1.0;
    EXPECT_LT((J * u).cwiseAbs().maxCoeff(), 1e-9 * Eigen::MatrixXd(J).cwiseAbs().maxCoeff());
  }
}

// Two disks touching along x (R = 0.5 each, overlap h), F_T0 = 0: the entries of
// df_j/dδ are -K_N along x and F_N/d - K_T along y; rotations couple through K_T R.
TEST(Stiffness, HandMadePairAlongX) {
  StaticNetwork net;
  net.grains = 2;
  net.kn = 1e4;
  net.kt = 4e3;
  net.mu = 0.5;
  const double h = 1e-3, d = 1.0 - h;
  net.contacts.push_back({0, 1, 0, Vec2{d, 0.0}, 0.5, 0.5, 0.0, false, 0.0, false});
  const Eigen::MatrixXd J(force_jacobian(net));
  const double fn = net.kn * h;
  // rows/cols: grain 1 (j) x = 3, y = 4, theta = 5; grain 0 (i) x = 0, y = 1, theta = 2
  EXPECT_NEAR(J(3, 3), -net.kn, 1e-9);
  EXPECT_NEAR(J(4, 4), fn / d - net.kt, 1e-9);
  EXPECT_NEAR(J(3, 4), 0.0, 1e-12);
  EXPECT_NEAR(J(4, 5), net.kt * 0.5, 1e-9);  // t = (0, 1): d f_y / d theta_j = K_T l_j
  EXPECT_NEAR(J(5, 4), -0.5 * -net.kt, 1e-9);  // torque on j: -l_j dF_T/d delta_y
  EXPECT_NEAR(J(5, 5), -0.5 * net.kt * 0.5, 1e-9);
  EXPECT_NEAR(J(0, 3), net.kn, 1e-9);  // equal and opposite on i
  // Sliding: the tangential row becomes ±mu times the normal row.
  net.contacts[0].sliding = true;
  net.contacts[0].ft0 = -1.0;  // negative: s = -1
  const Eigen::MatrixXd S(force_jacobian(net));
  EXPECT_NEAR(S(4, 3), -(-1.0) * net.mu * net.kn, 1e-9);  // t (dF_T/dδ_x) = s mu kn... on y
  EXPECT_NEAR(S(4, 5), 0.0, 1e-12);  // no rotational stiffness while sliding
}

// Between four walls, all four stress controlled, with frictional walls (all
// four positions are unknowns: friction holds the rigid translation, and the
// side walls' friction enters the lower walls' balance):
// the closed form equals finite differences of the dynamic code's kernels
// (pairs and walls), with elastic and sliding contacts, for both lever arms.
class StiffnessInWalls : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ContactParams c = test::contact_params(1e4, 5e3, 0.3, 1.0);
    c.wall_mu = 0.3;
    sys_ = std::make_unique<System>(make_gas_in_walls(100, 0.2, 5), c, test::serial_integration());
    PreparationParams pp;
    pp.mu_prep = 0.3;
    pp.mu_test = 0.3;
    ok_ = prepare_isotropic(*sys_, pp).equilibrium;
    sys_->cell().hold_stress(0, 1.0);
    sys_->cell().hold_stress(1, 1.0);
    sys_->compute_forces();
  }
  static void TearDownTestSuite() { sys_.reset(); }
  static std::unique_ptr<System> sys_;
  static bool ok_;
};
std::unique_ptr<System> StiffnessInWalls::sys_;
bool StiffnessInWalls::ok_ = false;

TEST_F(StiffnessInWalls, EqualsFiniteDifferencesOfTheContactKernels) {
  ASSERT_TRUE(ok_);
  for (LeverArm lever : {LeverArm::radius, LeverArm::contact_point}) {
    for (bool sliding : {false, true}) {
      StaticNetwork net = static_network(*sys_);
      net.lever = lever;
      ASSERT_TRUE(net.walls);
      ASSERT_TRUE(net.wall_dof[kLeft] && net.wall_dof[kRight] && net.wall_dof[kBottom] &&
                  net.wall_dof[kTop]);
      ASSERT_EQ(net.dofs(), 3 * net.grains + 4);
      ASSERT_GT(net.wall_contacts.size(), 10u);
      for (std::size_t k = 0; k < net.wall_contacts.size(); ++k) {
        net.wall_contacts[k].sliding = sliding && k % 2 == 0;
        if (!net.wall_contacts[k].sliding) net.wall_contacts[k].ft0 = 0.01 * static_cast<double>(k % 3);
      }
      if (sliding) {
        for (std::size_t c = 0; c < net.contacts.size(); c += 3) net.contacts[c].sliding = true;
      }
      const Eigen::MatrixXd dense(force_jacobian(net));
      const Eigen::MatrixXd fd = finite_differences(net, 1e-7);
      const Eigen::Index g = static_cast<Eigen::Index>(3 * net.grains);
      EXPECT_LT((dense.topLeftCorner(g, g) - fd.topLeftCorner(g, g)).cwiseAbs().maxCoeff(),
                1e-6 * fd.topLeftCorner(g, g).cwiseAbs().maxCoeff());
      // Wall rows and columns on their own scale.
      EXPECT_LT((dense.bottomRows(4) - fd.bottomRows(4)).cwiseAbs().maxCoeff(),
                1e-6 * fd.bottomRows(4).cwiseAbs().maxCoeff());
      EXPECT_LT((dense.rightCols(4) - fd.rightCols(4)).cwiseAbs().maxCoeff(),
                1e-6 * fd.rightCols(4).cwiseAbs().maxCoeff());
      EXPECT_GT(fd.rightCols(4).cwiseAbs().maxCoeff(), 0.0);
    }
  }
  // At the prepared state each moving wall is in balance with its load.
  const StaticNetwork net = static_network(*sys_);
  const std::vector<double> r = network_forces(net, std::vector<double>(net.dofs(), 0.0));
  for (int w : {kLeft, kRight, kBottom, kTop}) {
    EXPECT_LT(std::abs(r[net.wall_index(w)]), 1e-3 * net.wall_face(w)) << w;
  }
}

// A static increment of the axial stress between walls: the walls move to
// balance it, and the state applied is in equilibrium for the dynamic code
// (the wall stresses and the targets included).
TEST_F(StiffnessInWalls, IncrementMovesTheWallsToAnEquilibrium) {
  ASSERT_TRUE(ok_);
  System sys = *sys_;
  const double top0 = sys.cell().wall[kTop].position, right0 = sys.cell().wall[kRight].position;
  const double dsigma[2] = {0.0, 0.01};
  const IncrementResult inc = static_load_step(sys, dsigma);
  ASSERT_TRUE(inc.converged) << inc.message;
  // The box gets shorter and wider.
  EXPECT_LT(sys.cell().wall[kTop].position - sys.cell().wall[kBottom].position,
            top0 - sys_->cell().wall[kBottom].position);
  EXPECT_GT(sys.cell().wall[kRight].position - sys.cell().wall[kLeft].position,
            right0 - sys_->cell().wall[kLeft].position);
  EXPECT_NEAR(sys.cell().wall[kTop].target_stress, 1.01, 1e-12);
  EXPECT_NEAR(sys.cell().wall[kBottom].target_stress, 1.01, 1e-12);
  const Measurements m = measure(sys, 1.0);
  EXPECT_TRUE(is_equilibrium(m, EquilibriumTolerances{})) << m.fmax << " " << m.stress_error;
  EXPECT_NEAR(m.sigma2_wall, 1.01, 1e-4);
  EXPECT_NEAR(m.sigma1_wall, 1.0, 1e-4);
}

// An n x n square lattice of equal disks (diameter 1) at spacings dx, dy in a
// periodic cell, each touching its four neighbours, both sides stress
// controlled at the stresses that balance the contact forces:
//   sigma_1 = K_N (1 - dx) / dy,  sigma_2 = K_N (1 - dy) / dx.
// A stress increment d sigma_1 compresses the horizontal chains only; from
// R_1 = n^2 (F_x dx - sigma_1 dx dy), R_2 = n^2 (F_y dy - sigma_2 dx dy):
//   dR_1/d eps_1 = -n^2 K_N dx^2,  dR_2/d eps_1 = -n^2 sigma_2 dx dy,
//   dR_2/d eps_2 = -n^2 K_N dy^2,  dR_a/d sigma_a = -n^2 dx dy,
// so eps_1 = -d sigma_1 dy / (K_N dx) and eps_2 = -sigma_2 dx eps_1 / (K_N dy)
// (cell strains, extension positive), to first order in d sigma_1.
class SquareLattice : public ::testing::Test {
 protected:
  static constexpr int kSide = 4;
  static constexpr double kKn = 1e4, kDx = 1.0 - 1e-4, kDy = 1.0 - 2e-4;
  static std::unique_ptr<System> lattice(double mu = 0.5, int side = kSide) {
    std::vector<double> x, y, r;
    for (int a = 0; a < side; ++a) {
      for (int b = 0; b < side; ++b) {
        x.push_back((a + 0.5) * kDx);
        y.push_back((b + 0.5) * kDy);
        r.push_back(0.5);
      }
    }
    auto sys = std::make_unique<System>(test::make_sample(side * kDx, side * kDy, x, y, r),
                                        test::contact_params(kKn, 0.5 * kKn, mu, 1.0),
                                        test::serial_integration());
    sys->cell().hold_stress(0, kKn * (1.0 - kDx) / kDy);
    sys->cell().hold_stress(1, kKn * (1.0 - kDy) / kDx);
    sys->compute_forces();
    return sys;
  }
};

TEST_F(SquareLattice, StressIncrementCompressesTheLoadedChainsAsComputedByHand) {
  auto sys = lattice();
  StaticNetwork net = static_network(*sys);
  ASSERT_EQ(net.contacts.size(), 2u * kSide * kSide);
  ASSERT_TRUE(net.cell_dof[0] && net.cell_dof[1]);
  // The state is in equilibrium: no residual anywhere.
  const std::vector<double> r0 = network_forces(net, std::vector<double>(net.dofs(), 0.0));
  for (double v : r0) EXPECT_NEAR(v, 0.0, 1e-9);
  const double ds1 = 1e-3;
  const double dsigma[2] = {ds1, 0.0};
  const IncrementResult inc = static_increment(net, dsigma);
  ASSERT_TRUE(inc.converged) << inc.message;
  EXPECT_EQ(inc.opened + inc.closed + inc.to_sliding, 0u);
  const double eps1 = inc.dq[net.cell_index(0)], eps2 = inc.dq[net.cell_index(1)];
  const double sigma2 = kKn * (1.0 - kDy) / kDx;
  const double e1 = -ds1 * kDy / (kKn * kDx);
  EXPECT_NEAR(eps1, e1, 1e-6 * std::abs(e1));
  EXPECT_NEAR(eps2, -sigma2 * kDx * e1 / (kKn * kDy), 1e-6 * std::abs(e1));
  // No grain moves relative to the affine field, none rotates.
  for (std::size_t k = 0; k < 3 * net.grains; ++k) EXPECT_NEAR(inc.dq[k], 0.0, 1e-12);
  // Applied, the state is in equilibrium at the new stress, with the chains'
  // overlap grown by d sigma_1 dy / K_N.
  apply_increment(*sys, net, inc.dq, dsigma);
  const Measurements m = measure(*sys, 1.0);
  EXPECT_LT(m.fmax, 1e-9);
  EXPECT_NEAR(sys->cell().target_stress[0], kKn * (1.0 - kDx) / kDy + ds1, 1e-12);
  EXPECT_NEAR(sys->cell().length[0], kSide * kDx * (1.0 + eps1), 1e-12);
}

// Frictionless (every contact sliding at the start, mu = 0), the lattice
// still carries an axial stress increment: no contact needs to slip. Each
// disk is free to spin with all its contacts sliding, none of which can
// stick without friction: a local mechanism (docs/model.md §8), its rotation
// held; the response is the frictional one.
TEST_F(SquareLattice, FrictionlessLatticeCarriesAnAxialIncrementWithoutSlip) {
  auto sys = lattice(0.0);
  StaticNetwork net = static_network(*sys);
  for (StaticContact& c : net.contacts) c.sliding = true;
  const double ds1 = 1e-3;
  const double dsigma[2] = {ds1, 0.0};
  const IncrementResult inc = static_increment(net, dsigma);
  ASSERT_TRUE(inc.converged) << inc.message;
  EXPECT_EQ(inc.to_elastic, 0u);  // no contact made to stick
  EXPECT_EQ(inc.held, static_cast<std::size_t>(kSide * kSide));  // every rotation held
  const double e1 = -ds1 * kDy / (kKn * kDx);
  EXPECT_NEAR(inc.dq[net.cell_index(0)], e1, 1e-6 * std::abs(e1));
  for (std::size_t k = 0; k < 3 * net.grains; ++k) EXPECT_NEAR(inc.dq[k], 0.0, 1e-12);
}

// External forces as the load: random forces (components uniform in
// [-f0, f0], mean removed) on the grains of a prepared packing, the cell
// stresses held. The state reached is in equilibrium with them for the
// dynamic code; without them the same state is not.
TEST_F(StiffnessOfAPacking, ExternalForcesAreALoad) {
  ASSERT_TRUE(ok_);
  System sys = *sys_;
  const std::size_t n = sys.grains().size();
  const double f0 = 1e-3;
  std::vector<double> df(2 * n);
  std::uint64_t x = 12345;
  for (std::size_t k = 0; k < df.size(); ++k) {
    x = x * 6364136223846793005ull + 1442695040888963407ull;
    df[k] = f0 * (2.0 * static_cast<double>(x >> 11) / 9007199254740992.0 - 1.0);
  }
  // Only on grains held by three contacts or more, none weak (a force on a
  // grain that loses its contacts cannot be balanced statically), with the
  // mean removed (a periodic cell balances no resultant).
  {
    const StaticNetwork net = static_network(sys);
    std::vector<int> strong(n, 0), weak(n, 0);
    for (const StaticContact& c : net.contacts) {
      const double h = c.ri + c.rj - std::sqrt(dot(c.r0, c.r0));
      (h > 1e-5 ? strong : weak)[c.i]++;
      (h > 1e-5 ? strong : weak)[c.j]++;
    }
    double mean[2] = {0.0, 0.0};
    std::size_t count = 0;
    for (std::size_t k = 0; k < n; ++k) {
      if (strong[k] < 3 || weak[k] > 0) {
        df[2 * k] = df[2 * k + 1] = 0.0;
        continue;
      }
      mean[0] += df[2 * k];
      mean[1] += df[2 * k + 1];
      ++count;
    }
    for (std::size_t k = 0; k < n; ++k) {
      if (df[2 * k] == 0.0 && df[2 * k + 1] == 0.0) continue;
      df[2 * k] -= mean[0] / static_cast<double>(count);
      df[2 * k + 1] -= mean[1] / static_cast<double>(count);
    }
  }
  const double no_stress[2] = {0.0, 0.0};
  const IncrementResult inc = static_load_step(sys, no_stress, {}, nullptr, &df);
  ASSERT_TRUE(inc.converged) << inc.message;
  std::size_t loaded = 0;
  for (std::size_t k = 0; k < n; ++k) loaded += sys.grains().ext_fx[k] != 0.0;
  EXPECT_GT(loaded, n / 3);
  EquilibriumTolerances tight;
  tight.force = tight.torque = 1e-6;
  tight.stress = 1e-6;
  Measurements m = measure(sys, 1.0);
  EXPECT_TRUE(is_equilibrium(m, tight)) << m.fmax << " " << m.torque_max << " " << m.stress_error
                                        << " imbalance " << inc.imbalance << " corrections "
                                        << inc.corrections << " parts " << inc.substeps;
  std::fill(sys.grains().ext_fx.begin(), sys.grains().ext_fx.end(), 0.0);
  std::fill(sys.grains().ext_fy.begin(), sys.grains().ext_fy.end(), 0.0);
  sys.compute_forces();
  m = measure(sys, 1.0);
  EXPECT_GT(m.fmax, 0.3 * f0);
}

// The direct solve and the iterative solve preconditioned with an earlier
// factorization give the same increments.
TEST_F(StiffnessOfAPacking, PreconditionedSolveMatchesTheDirectOne) {
  ASSERT_TRUE(ok_);
  StaticNetwork net = static_network(*sys_);
  const double dsigma[2] = {0.0, 0.01};
  StaticNetwork a = net, b = net;
  const IncrementResult direct = static_increment(a, dsigma);
  StaticSolver solver;
  StaticNetwork warm = net;
  const double other[2] = {0.0, 0.005};
  ASSERT_TRUE(static_increment(warm, other, 20, false, &solver).converged);
  const std::size_t factorizations = solver.factorizations;
  const IncrementResult iterative = static_increment(b, dsigma, 20, false, &solver);
  ASSERT_TRUE(direct.converged && iterative.converged);
  EXPECT_GT(solver.iterative_solves, 0u);
  EXPECT_EQ(solver.factorizations, factorizations);  // no new factorization needed
  double scale = 0.0, diff = 0.0;
  for (std::size_t k = 0; k < direct.dq.size(); ++k) {
    scale = std::max(scale, std::abs(direct.dq[k]));
    diff = std::max(diff, std::abs(direct.dq[k] - iterative.dq[k]));
  }
  EXPECT_LT(diff, 1e-8 * scale);
}

// The symmetric part of the stiffness of a prepared packing (all contacts
// elastic) is positive definite; with most contacts forced to slide, not.
TEST_F(StiffnessOfAPacking, StabilityOfTheSymmetricPart) {
  ASSERT_TRUE(ok_);
  StaticNetwork net = static_network(*sys_);
  for (StaticContact& c : net.contacts) c.sliding = false;
  const Stability elastic = stability_of(net);
  EXPECT_TRUE(elastic.positive);
  EXPECT_EQ(elastic.negative, 0u);
  EXPECT_GT(elastic.min_pivot, 0.0);
  for (std::size_t c = 0; c < net.contacts.size(); ++c) net.contacts[c].sliding = c % 4 != 0;
  const Stability sliding = stability_of(net);
  EXPECT_FALSE(sliding.positive);
  EXPECT_GT(sliding.negative, 0u);
}

}  // namespace
}  // namespace grains
