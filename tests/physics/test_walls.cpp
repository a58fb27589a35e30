// Rigid walls (docs/model.md §5b): a disk hitting a wall head on rebounds with the
// restitution of docs/model.md §3 computed with its own mass; energy is conserved in a
// box of fixed walls with zeta = 0 and mu = 0; a wall-controlled isotropic
// compression ends with each wall's force equal to its applied force, and
// there the wall stresses equal the Love-Weber stress of the grains.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <numbers>

#include "grains/protocols/preparation.hpp"
#include "physics_helpers.hpp"

namespace grains {
namespace {

// Two disks in a 40 x 40 container with walls at 5 and 35: disk 0 (radius R)
// moves towards the left wall at speed v, disk 1 rests far away.
SampleState wall_shot(double radius, double v) {
  SampleState s = test::make_sample(40.0, 40.0, {10.0, 25.0}, {20.0, 20.0}, {radius, 0.5});
  s.walls = true;
  s.wall_position[kLeft] = 5.0;
  s.wall_position[kRight] = 35.0;
  s.wall_position[kBottom] = 5.0;
  s.wall_position[kTop] = 35.0;
  s.vx[0] = -v;
  return s;
}

double wall_restitution(double zeta, double radius, double dt_factor = 0.02) {
  const double v = 0.5;
  IntegrationParams ip = test::serial_integration(dt_factor);
  System sys(wall_shot(radius, v), test::contact_params(1e4, 1e4, 0.0, zeta), ip);
  // Until the disk has left the wall again (contact time ~ pi sqrt(m / kn)).
  while (sys.time() < 20.0) sys.step();
  EXPECT_EQ(sys.flags(), 0u);
  EXPECT_NEAR(sys.grains().uy()[0], 0.0, 1e-14);  // head on: no sideways motion
  return sys.grains().ux()[0] / v;
}

TEST(Walls, HeadOnRestitutionUsesTheGrainMass) {
  for (double zeta : {0.0, 0.1, 0.5, 0.9}) {
    const double expected = std::exp(-std::numbers::pi * zeta / std::sqrt(1.0 - zeta * zeta));
    for (double radius : {0.5, 0.3}) {  // two masses: the law depends only on zeta
      const double e = wall_restitution(zeta, radius);
      EXPECT_NEAR(e, expected, 0.006 * expected + 1e-9) << "zeta " << zeta << " R " << radius;
    }
  }
  EXPECT_NEAR(wall_restitution(1.0, 0.5), 0.0, 1e-3);
}

TEST(Walls, RestitutionErrorShrinksWithTheTimeStep) {
  const double zeta = 0.5;
  const double expected = std::exp(-std::numbers::pi * zeta / std::sqrt(1.0 - zeta * zeta));
  const double coarse = std::abs(wall_restitution(zeta, 0.5, 0.08) - expected);
  const double fine = std::abs(wall_restitution(zeta, 0.5, 0.02) - expected);
  EXPECT_LT(fine, coarse);
}

// A gas of 80 disks with random velocities in a fixed box: elastic collisions
// with each other and with the four walls.
std::unique_ptr<System> boxed_gas(double dt_factor) {
  SampleState s = make_gas_in_walls(80, 0.35, 11);
  Random rng(6);
  for (std::size_t k = 0; k < s.size(); ++k) {
    s.vx[k] = rng.uniform(-1.0, 1.0);
    s.vy[k] = rng.uniform(-1.0, 1.0);
  }
  // Move the walls out by half a radius: no grain starts in contact.
  s.wall_position[kLeft] -= 0.25;
  s.wall_position[kBottom] -= 0.25;
  s.wall_position[kRight] += 0.25;
  s.wall_position[kTop] += 0.25;
  IntegrationParams ip = test::serial_integration(dt_factor);
  return std::make_unique<System>(s, test::contact_params(1e4, 1e4, 0.0, 0.0), ip);
}

double energy_with_walls(const System& sys) {
  double e = test::kinetic_energy(sys) + test::elastic_energy(sys);
  for (double h : wall_contact_data(sys).h) e += 0.5 * sys.contact().kn * h * h;
  return e;
}

TEST(Walls, EnergyIsConservedInABoxOfFixedWalls) {
  auto sys = boxed_gas(0.02);
  const double e0 = energy_with_walls(*sys);
  double worst = 0.0;
  std::size_t wall_hits = 0;
  for (int block = 0; block < 100; ++block) {
    sys->run(1000);
    worst = std::max(worst, std::abs(energy_with_walls(*sys) - e0) / e0);
    wall_hits += wall_contact_data(*sys).grain.size();
  }
  EXPECT_EQ(sys->flags(), 0u);
  EXPECT_GT(wall_hits, 5u);  // the walls were hit
  EXPECT_LT(worst, 1e-3);
  // and the error is that of the scheme: smaller with a smaller step
  auto fine = boxed_gas(0.01);
  double worst_fine = 0.0;
  for (int block = 0; block < 100; ++block) {
    fine->run(2000);
    worst_fine = std::max(worst_fine, std::abs(energy_with_walls(*fine) - e0) / e0);
  }
  EXPECT_LT(worst_fine, 0.5 * worst);
}

class WallCompression : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    IntegrationParams ip;
    ip.threads = 1;
    sys_ = std::make_unique<System>(make_gas_in_walls(300, 0.2, 8),
                                    test::contact_params(1e4, 1e4, 0.15, 1.0), ip);
    PreparationParams pp;
    pp.mu_prep = 0.15;
    pp.mu_test = 0.5;
    result_ = prepare_isotropic(*sys_, pp);
  }
  static void TearDownTestSuite() { sys_.reset(); }
  static std::unique_ptr<System> sys_;
  static PreparationResult result_;
};
std::unique_ptr<System> WallCompression::sys_;
PreparationResult WallCompression::result_;

TEST_F(WallCompression, EachWallForceEqualsItsAppliedForce) {
  ASSERT_TRUE(result_.equilibrium);
  const Cell& c = sys_->cell();
  const WallContactData wd = wall_contact_data(*sys_);
  double force[4] = {0.0, 0.0, 0.0, 0.0};
  for (std::size_t k = 0; k < wd.grain.size(); ++k) force[wd.wall[k]] += wd.fn_el[k];
  for (int w = 0; w < 4; ++w) {
    const double applied = 1.0 * c.box(1 - wall_axis(w));
    EXPECT_NEAR(force[w], applied, 1e-4 * applied) << "wall " << w;
    EXPECT_EQ(c.wall[w].control, AxisControl::stress);
  }
  const Measurements m = measure(*sys_);
  EXPECT_LT(m.stress_error, 1e-4);
  EXPECT_GT(m.phi, 0.78);  // a dense packing
  EXPECT_GT(m.wall_contacts, 20u);
  EXPECT_GT(m.z, m.z_inner);  // wall contacts count for the grains touching the walls
}

TEST_F(WallCompression, WallStressesEqualTheLoveWeberStressInEquilibrium) {
  ASSERT_TRUE(result_.equilibrium);
  const Measurements m = measure(*sys_);
  EXPECT_NEAR(m.sigma1_wall, 1.0, 1e-4);
  EXPECT_NEAR(m.sigma2_wall, 1.0, 1e-4);
  EXPECT_NEAR(m.sigma1, m.sigma1_wall, 1e-3 * m.sigma1_wall);
  EXPECT_NEAR(m.sigma2, m.sigma2_wall, 1e-3 * m.sigma2_wall);
  // (sigma_12 need not vanish: walls that cannot turn take a moment.)
}

}  // namespace
}  // namespace grains
