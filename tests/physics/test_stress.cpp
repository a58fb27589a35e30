// Love-Weber stress (docs/model.md §5a), compression positive:
//   sigma_ab = (1/A) [ sum_c F_a r_b + sum_i m_i u_ia u_ib ],
// F the force of i on j, r = r_j - r_i. Closed forms for lattices of equal disks
// (R = 0.5, so a bond of length l has h = 1 - l and F = kn h along the bond):
//   square, spacing l = 1 - delta: per grain one x bond and one y bond, area l^2:
//     sigma_11 = sigma_22 = kn delta l / l^2 = kn delta / (1 - delta)
//   rectangular, spacings l_x = 1 - delta_x, l_y = 1 - delta_y, area l_x l_y:
//     sigma_11 = kn delta_x l_x / (l_x l_y) = kn delta_x / l_y,
//     sigma_22 = kn delta_y / l_x,  sigma_12 = 0
//   hexagonal, spacing l: per grain three bonds at 0, 60, 120 degrees,
//     sum cos^2 = sum sin^2 = 3/2, area sqrt(3) l^2 / 2:
//     sigma_11 = sigma_22 = (3/2) kn delta l / (sqrt(3) l^2 / 2) = sqrt(3) kn delta / l
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "physics_helpers.hpp"

namespace grains {
namespace {

constexpr double kKn = 1e4;
constexpr double kTol = 1e-12;

ContactParams elastic() { return test::contact_params(kKn, kKn, 0.5, 0.0); }

// nx x ny grains on a rectangular lattice of spacings lx, ly (R = 0.5).
SampleState rectangular_lattice(int nx, int ny, double lx, double ly) {
  std::vector<double> x, y, r;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      x.push_back((i + 0.5) * lx);
      y.push_back((j + 0.5) * ly);
      r.push_back(0.5);
    }
  }
  return test::make_sample(nx * lx, ny * ly, x, y, r);
}

// Triangular (hexagonal) lattice: nx columns, ny rows (even), odd rows shifted by l/2.
SampleState hexagonal_lattice(int nx, int ny, double l) {
  const double row = l * std::sqrt(3.0) / 2.0;
  std::vector<double> x, y, r;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      x.push_back((i + 0.25 + 0.5 * (j % 2)) * l);
      y.push_back((j + 0.5) * row);
      r.push_back(0.5);
    }
  }
  return test::make_sample(nx * l, ny * row, x, y, r);
}

void expect_rel(double value, double expected, const char* what) {
  EXPECT_NEAR(value, expected, kTol * std::abs(expected)) << what;
}

TEST(LoveWeberStress, SquareLattice) {
  const double delta = 1e-3, l = 1.0 - delta;
  const int k = 6;
  System sys(rectangular_lattice(k, k, l, l), elastic(), test::serial_integration());
  const Measurements m = measure(sys);
  EXPECT_EQ(m.contacts, static_cast<std::size_t>(2 * k * k));
  const double sigma = kKn * delta / (1.0 - delta);
  EXPECT_GT(m.sigma1, 0.0);  // compression positive
  expect_rel(m.sigma1, sigma, "sigma1");
  expect_rel(m.sigma2, sigma, "sigma2");
  EXPECT_NEAR(m.sigma12, 0.0, kTol * sigma);
  expect_rel(m.p, sigma, "p");
  // At rest: the dynamic stress and the stress driving the cell are the same.
  expect_rel(m.sigma1_dyn, sigma, "sigma1_dyn");
  expect_rel(m.sigma2_dyn, sigma, "sigma2_dyn");
  expect_rel(sys.stress().xx, sigma, "stress().xx");
  expect_rel(sys.stress().yy, sigma, "stress().yy");
  EXPECT_NEAR(sys.stress().xy, 0.0, kTol * sigma);
  // Equilibrium: every force balances on a lattice.
  EXPECT_LT(m.fmax, 1e-9);
}

TEST(LoveWeberStress, HexagonalLattice) {
  const double delta = 2e-3, l = 1.0 - delta;
  const int nx = 4, ny = 8;  // cell aspect ratio (8 sqrt(3)/2) / 4 = sqrt(3)
  const SampleState s = hexagonal_lattice(nx, ny, l);
  EXPECT_NEAR(s.ly / s.lx, std::sqrt(3.0), 1e-14);
  System sys(s, elastic(), test::serial_integration());
  const Measurements m = measure(sys);
  EXPECT_EQ(m.contacts, static_cast<std::size_t>(3 * nx * ny));
  const double sigma = std::sqrt(3.0) * kKn * delta / l;
  expect_rel(m.sigma1, sigma, "sigma1");
  expect_rel(m.sigma2, sigma, "sigma2");
  EXPECT_NEAR(m.sigma12, 0.0, kTol * sigma);
  expect_rel(sys.stress().xx, sigma, "stress().xx");
  expect_rel(sys.stress().yy, sigma, "stress().yy");
  EXPECT_LT(m.fmax, 1e-9);
}

// Different overlaps per axis: catches a transposed F_a r_b or a wrong area.
TEST(LoveWeberStress, AnisotropicRectangularLattice) {
  const double dx = 2e-3, dy = 5e-4, lx = 1.0 - dx, ly = 1.0 - dy;
  System sys(rectangular_lattice(6, 4, lx, ly), elastic(), test::serial_integration());
  const Measurements m = measure(sys);
  EXPECT_EQ(m.contacts, 48u);
  const double s1 = kKn * dx / ly, s2 = kKn * dy / lx;
  expect_rel(m.sigma1, s1, "sigma1");
  expect_rel(m.sigma2, s2, "sigma2");
  EXPECT_NEAR(m.sigma12, 0.0, kTol * s1);
  expect_rel(m.q, (s2 - s1) / s1, "q");
  expect_rel(sys.stress().xx, s1, "stress().xx");
  expect_rel(sys.stress().yy, s2, "stress().yy");
}

// A gas without contacts: the stress is the kinetic term alone, sum m u_a u_b / A,
// positive like a pressure.
TEST(LoveWeberStress, KineticTermOfGas) {
  SampleState s = make_gas(60, 0.1, 11);
  Random rng(5);
  double kxx = 0.0, kyy = 0.0, kxy = 0.0;
  for (std::size_t k = 0; k < s.size(); ++k) {
    s.vx[k] = rng.uniform(-1.0, 1.0);
    s.vy[k] = rng.uniform(-0.5, 0.5);
    s.omega[k] = rng.uniform(-1.0, 1.0);
    const double m = disk_mass(s.radius[k]);
    kxx += m * s.vx[k] * s.vx[k];
    kyy += m * s.vy[k] * s.vy[k];
    kxy += m * s.vx[k] * s.vy[k];
  }
  const double area = s.lx * s.ly;
  System sys(s, elastic(), test::serial_integration());
  const Measurements m = measure(sys);
  ASSERT_EQ(m.contacts, 0u);
  EXPECT_EQ(m.sigma1, 0.0);
  EXPECT_EQ(m.sigma2, 0.0);
  expect_rel(m.sigma1_dyn, kxx / area, "sigma1_dyn");
  expect_rel(m.sigma2_dyn, kyy / area, "sigma2_dyn");
  expect_rel(sys.stress().xx, kxx / area, "stress().xx");
  expect_rel(sys.stress().yy, kyy / area, "stress().yy");
  expect_rel(sys.stress().xy, kxy / area, "stress().xy");
  EXPECT_GT(m.sigma2_dyn, 0.0);
}

// One approaching pair: the dynamic stress adds the viscous force (repulsive while
// approaching, hence compressive) and the kinetic term to the elastic one.
TEST(LoveWeberStress, ViscousAndKineticTermsOfApproachingPair) {
  const double zeta = 0.5, h = 2e-3, v = 0.3;
  const double r1 = 0.5, r2 = 0.35, d = r1 + r2 - h;
  const Vec2 n{std::cos(0.5), std::sin(0.5)};
  SampleState s = test::make_sample(12.0, 10.0, {5.0, 5.0 + d * n.x}, {5.0, 5.0 + d * n.y}, {r1, r2});
  s.vx = {0.5 * v * n.x, -0.5 * v * n.x};
  s.vy = {0.5 * v * n.y, -0.5 * v * n.y};
  System sys(s, test::contact_params(kKn, kKn, 0.5, zeta), test::serial_integration());
  const Measurements m = measure(sys);
  const double area = 120.0;
  const double m1 = disk_mass(r1), m2 = disk_mass(r2);
  const double c = 2.0 * zeta * std::sqrt(kKn * m1 * m2 / (m1 + m2));
  const double fel = kKn * h, fv = c * v;  // v_rel . n = -v: F_v = +c v
  const double kin_xx = (m1 + m2) * 0.25 * v * v * n.x * n.x;
  const double kin_yy = (m1 + m2) * 0.25 * v * v * n.y * n.y;
  expect_rel(m.sigma1, fel * d * n.x * n.x / area, "sigma1");
  expect_rel(m.sigma2, fel * d * n.y * n.y / area, "sigma2");
  expect_rel(m.sigma1_dyn, ((fel + fv) * d * n.x * n.x + kin_xx) / area, "sigma1_dyn");
  expect_rel(m.sigma2_dyn, ((fel + fv) * d * n.y * n.y + kin_yy) / area, "sigma2_dyn");
  expect_rel(sys.stress().xx, ((fel + fv) * d * n.x * n.x + kin_xx) / area, "stress().xx");
  expect_rel(sys.stress().xy, ((fel + fv) * d * n.x * n.y + kin_xx * n.y / n.x) / area,
             "stress().xy");
  EXPECT_GT(fv, 0.2 * fel);
}

}  // namespace
}  // namespace grains
