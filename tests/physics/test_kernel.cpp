// The pair kernel in its two forms (contact.hpp): contact_force for a touching
// pair, listed_pair_force for any pair of the neighbour list, which the force
// loop evaluates without branches. A touching pair must give the same bits
// either way; a pair apart must carry no elastic or tangential force, drop its
// history, and keep only the viscous share of the "Contact boundaries" rule:
// F_N^v = -c v_n max(0, 1/2 + h / (|v_n| dt)) with h = ri + rj - |rij| <= 0.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "physics_helpers.hpp"

namespace grains {
namespace {

constexpr double kKn = 1e4, kKt = 7e3, kMu = 0.4, kC = 30.0, kDt = 1e-3;

template <LeverArm Lever>
void expect_same_on_touching_pairs() {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int sliding = 0, sticking = 0, boundary = 0;
  for (int k = 0; k < 2000; ++k) {
    const double ri = 0.25 + 0.25 * std::abs(u(rng)), rj = 0.25 + 0.25 * std::abs(u(rng));
    const double h = 1e-3 * (1.0 + u(rng));  // in (0, 2e-3)
    const double a = 3.0 * u(rng);
    const Vec2 n{std::cos(a), std::sin(a)};
    const Vec2 rij = (ri + rj - h) * n;
    const Vec2 dvh{u(rng), u(rng)}, dvp{u(rng), u(rng)};
    const double wi = u(rng), wj = u(rng);
    const double ft0 = 5.0 * u(rng);
    double ft_a = ft0, ft_b = ft0;
    const PairForce fa = contact_force<Lever>(rij, dot(rij, rij), ri, rj, dvh, dvp, wi, wj, kKn,
                                              kKt, kMu, kC, kDt, ft_a);
    const PairForce fb = listed_pair_force<Lever>(rij, dot(rij, rij), ri, rj, dvh, dvp, wi, wj,
                                                  kKn, kKt, kMu, kC, kDt, ft_b);
    ASSERT_TRUE(fb.touching) << k;
    EXPECT_EQ(fa.fn_el, fb.fn_el) << k;
    EXPECT_EQ(fa.fn_v, fb.fn_v) << k;
    EXPECT_EQ(fa.ft, fb.ft) << k;
    EXPECT_EQ(ft_a, ft_b) << k;
    EXPECT_EQ(fa.n.x, fb.n.x) << k;
    EXPECT_EQ(fa.n.y, fb.n.y) << k;
    EXPECT_EQ(fa.li, fb.li) << k;
    EXPECT_EQ(fa.lj, fb.lj) << k;
    EXPECT_EQ(fa.sliding, fb.sliding) << k;
    (fa.sliding ? sliding : sticking)++;
    // Touching, so the share is 1 unless the contact ends within the step.
    const double vn = dot(dvp, fa.n);
    if (fa.h < 0.5 * std::abs(vn) * kDt) {
      ++boundary;
      EXPECT_NEAR(fa.fn_v, -kC * vn * (0.5 + fa.h / (std::abs(vn) * kDt)), 1e-12 * kC) << k;
    } else {
      EXPECT_EQ(fa.fn_v, -kC * vn) << k;
    }
  }
  // The draws cover both sides of the Coulomb cone and of the boundary rule.
  EXPECT_GT(sliding, 100);
  EXPECT_GT(sticking, 100);
  EXPECT_GT(boundary, 50);
}

TEST(PairKernel, ListedPairForceEqualsContactForceOnTouchingPairs) {
  expect_same_on_touching_pairs<LeverArm::radius>();
  expect_same_on_touching_pairs<LeverArm::contact_point>();
}

TEST(PairKernel, PairApartHasOnlyTheViscousShareOfTheContactBoundary) {
  const double ri = 0.5, rj = 0.35, gap = 2e-4;
  const Vec2 n{0.6, 0.8};
  const Vec2 rij = (ri + rj + gap) * n;  // h = -gap
  int with_share = 0, without = 0;
  for (double vn : {-1.0, -0.5, -0.41, -0.3, -0.1, 0.1, 0.5}) {  // along n: < 0 approaching
    const Vec2 dv = vn * n + Vec2{-0.8 * 0.2, 0.6 * 0.2};           // plus a tangential part
    double ft = 2.5;  // a history left from an earlier contact
    const PairForce f = listed_pair_force<LeverArm::radius>(rij, dot(rij, rij), ri, rj, dv, dv, 3.0,
                                                            -2.0, kKn, kKt, kMu, kC, kDt, ft);
    EXPECT_FALSE(f.touching);
    EXPECT_FALSE(f.sliding);
    EXPECT_EQ(f.fn_el, 0.0);
    EXPECT_EQ(f.ft, 0.0);
    EXPECT_EQ(ft, 0.0) << "the history of a pair apart is dropped";
    EXPECT_NEAR(f.h, -gap, 1e-15);
    const double w = 0.5 - gap / (std::abs(vn) * kDt);
    if (w > 0.0) {
      ++with_share;
      EXPECT_NEAR(f.fn_v, -kC * vn * w, 1e-12 * kC * std::abs(vn)) << "vn " << vn;
    } else {
      ++without;
      EXPECT_EQ(f.fn_v, 0.0) << "vn " << vn;
    }
  }
  // |vn| dt / 2 > gap for |vn| > 0.4: both cases occur, on approach and separation.
  EXPECT_EQ(with_share, 4);
  EXPECT_EQ(without, 3);
}

TEST(PairKernel, PairAtRestHasNoViscousForceAndNoNaN) {
  // |v_n| dt = 0: the share 1/2 + h/0 is never selected for h >= 0 (no 0/0) and
  // clamped to 0 for h < 0.
  const double ri = 0.5, rj = 0.5;
  const Vec2 n{1.0, 0.0};
  for (double h : {-1e-4, 0.0, 1e-4}) {
    const Vec2 rij = (ri + rj - h) * n;
    const Vec2 dv{0.0, 0.01};  // tangential only: v_n = 0
    double ft = 0.0;
    const PairForce f = listed_pair_force<LeverArm::contact_point>(
        rij, dot(rij, rij), ri, rj, dv, dv, 0.0, 0.0, kKn, kKt, kMu, kC, kDt, ft);
    EXPECT_EQ(f.fn_v, 0.0) << "h " << h;
    EXPECT_TRUE(std::isfinite(f.ft)) << "h " << h;
    EXPECT_EQ(f.touching, h > 0.0) << "h " << h;
    if (h > 0.0) {
      EXPECT_NEAR(f.ft, -kKt * 0.01 * kDt, 1e-15) << "the tangential spring of a contact at rest";
      EXPECT_FALSE(f.sliding);
    } else {
      EXPECT_EQ(f.ft, 0.0) << "h " << h;
    }
  }
}

}  // namespace
}  // namespace grains
