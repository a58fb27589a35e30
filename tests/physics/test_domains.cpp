// The force stage splits the grains into domains (system.cpp): a pair whose j
// lies in a later domain is stored and added by j's domain afterwards. The split
// may change only the order of the sums: forces, torques and stresses of a dense
// compressed sample with many domains agree with those of one domain to
// round-off, Newton's third law holds across domain boundaries (the pair
// forces sum to the external forces), and so does a short run.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "physics_helpers.hpp"

namespace grains {
namespace {

// A gas squeezed affinely to phi = 0.8: a dense overlapping configuration with
// thousands of contacts, moving, spinning, and an external force on every grain.
SampleState squeezed(std::size_t n) {
  SampleState s = make_gas(n, 0.2, 77);
  const double f = std::sqrt(0.2 / 0.8);
  s.lx *= f;
  s.ly *= f;
  Random rng(4);
  for (std::size_t k = 0; k < s.size(); ++k) {
    s.x[k] *= f;
    s.y[k] *= f;
    s.vx[k] = rng.uniform(-0.2, 0.2);
    s.vy[k] = rng.uniform(-0.2, 0.2);
    s.omega[k] = rng.uniform(-0.5, 0.5);
  }
  return s;
}

std::unique_ptr<System> make(const SampleState& s, int domain_grains, int threads) {
  IntegrationParams ip;
  ip.threads = threads;
  ip.domain_grains = domain_grains;
  ip.max_overlap = 2.0;  // the squeezed gas overlaps far beyond a prepared state
  auto sys = std::make_unique<System>(s, test::contact_params(1e4, 5e3, 0.3, 0.5), ip);
  sys->cell().control[0] = AxisControl::stress;
  sys->cell().target_stress[0] = 1.0;
  sys->cell().velocity[1] = -0.01 * sys->cell().length[1];
  return sys;
}

struct Forces {
  std::vector<double> fx, fy, tq;  // by stable id
  double scale = 0.0;              // largest |F|
};
Forces forces(const System& sys) {
  const Grains& g = sys.grains();
  Forces f;
  f.fx.resize(g.size());
  f.fy.resize(g.size());
  f.tq.resize(g.size());
  for (std::size_t k = 0; k < g.size(); ++k) {
    f.fx[g.id[k]] = g.fx[k];
    f.fy[g.id[k]] = g.fy[k];
    f.tq[g.id[k]] = g.torque[k];
    f.scale = std::max(f.scale, std::hypot(g.fx[k], g.fy[k]));
  }
  return f;
}

void expect_close(const Forces& a, const Forces& b, double rel) {
  double err = 0.0;
  for (std::size_t k = 0; k < a.fx.size(); ++k) {
    err = std::max({err, std::abs(a.fx[k] - b.fx[k]), std::abs(a.fy[k] - b.fy[k]),
                    std::abs(a.tq[k] - b.tq[k])});
  }
  EXPECT_LT(err, rel * a.scale);
  EXPECT_GT(a.scale, 1.0);  // real forces, not an empty configuration
}

TEST(ForceDomains, SplitChangesOnlyTheSummationOrder) {
  const SampleState s = squeezed(600);
  auto one = make(s, 1024, 1);  // 600 grains: one domain
  auto many = make(s, 64, 1);   // eight domains
  const Forces a = forces(*one), b = forces(*many);
  expect_close(a, b, 1e-13);
  EXPECT_NEAR(one->stress().xx, many->stress().xx, 1e-13 * std::abs(one->stress().xx));
  EXPECT_NEAR(one->stress().yy, many->stress().yy, 1e-13 * std::abs(one->stress().yy));
  EXPECT_NEAR(one->stress().xy, many->stress().xy, 1e-12 * std::abs(one->stress().xx));
  // Not bitwise equal: the grains next to a domain boundary sum in another order.
  EXPECT_GT(one->export_state().contact_i.size(), 500u);
}

TEST(ForceDomains, PairForcesCancelAcrossDomainBoundaries) {
  SampleState s = squeezed(600);
  auto sys = make(s, 64, 2);
  Grains& g = sys->grains();
  for (std::size_t k = 0; k < g.size(); ++k) {
    g.ext_fx[k] = 0.01 * static_cast<double>(k % 7);
    g.ext_fy[k] = -0.02 * static_cast<double>(k % 5);
  }
  sys->compute_forces();
  double sx = 0.0, sy = 0.0, ex = 0.0, ey = 0.0, scale = 0.0;
  for (std::size_t k = 0; k < g.size(); ++k) {
    sx += g.fx[k];
    sy += g.fy[k];
    ex += g.ext_fx[k];
    ey += g.ext_fy[k];
    scale += std::hypot(g.fx[k], g.fy[k]);
  }
  // A pair force lost or counted twice at a boundary would be of order scale / n.
  EXPECT_NEAR(sx, ex, 1e-12 * scale);
  EXPECT_NEAR(sy, ey, 1e-12 * scale);
}

TEST(ForceDomains, RunsAgreeToRoundOff) {
  const SampleState s = squeezed(600);
  auto one = make(s, 1024, 1);
  auto many = make(s, 64, 2);
  one->run(200);
  many->run(200);
  ASSERT_EQ(one->flags() & ~kFlagOverlap, 0u);
  EXPECT_EQ(one->rebuilds(), many->rebuilds());
  expect_close(forces(*one), forces(*many), 1e-9);
  EXPECT_NEAR(one->cell().length[0], many->cell().length[0], 1e-12 * one->cell().length[0]);
}

}  // namespace
}  // namespace grains
