// The biaxial stages of docs/model.md §7b-7d on a small prepared sample: SRC holds
// sigma_1 at P and drives eps_2 at exactly the prescribed rate; every SIC state
// is an equilibrium state at its target q, and unloading lowers q; creep ends
// in equilibrium at the held stresses; a perturbation with f0 = 0 does nothing
// and with f0 > 0 ends in equilibrium with the applied forces.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <sstream>
#include <vector>

#include "grains/analysis.hpp"
#include "grains/core/vec2.hpp"
#include "grains/protocols/biaxial.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/static/increment.hpp"
#include "grains/system.hpp"

namespace grains {
namespace {

struct Recorder : StageObserver {
  std::vector<Measurements> rows, states, creeps, perturbs;
  std::vector<double> targets;
  std::vector<std::uint64_t> state_steps;
  std::vector<Strains> increments, totals;
  std::vector<std::string> snapshots;
  std::uint64_t stop_after = 0;  // > 0: ask to stop after that many polls
  std::uint64_t polls = 0;
  void series(const Measurements& m) override { rows.push_back(m); }
  void state(const Measurements& m, std::uint64_t steps, double q, const StrainTypes& t,
             bool static_failed) override {
    failed_tries += static_failed;
    types.push_back(t);
    states.push_back(m);
    state_steps.push_back(steps);
    targets.push_back(q);
  }
  void static_state(const Measurements& m, double q, const StaticStateInfo& i,
                    const StrainTypes& t) override {
    types.push_back(t);
    states.push_back(m);
    targets.push_back(q);
    state_steps.push_back(0);
    statics.push_back(i);
  }
  std::vector<StaticStateInfo> statics;
  std::size_t failed_tries = 0;  // hybrid states whose static try failed
  std::vector<StrainTypes> types;
  void creep(const Measurements& m, std::uint64_t, double, const ResponseType& t) override {
    creeps.push_back(m);
    creep_types.push_back(t);
  }
  void perturb(const Measurements& m, std::uint64_t, const Strains& inc, const Strains& tot,
               std::uint64_t, const ResponseType& t) override {
    perturbs.push_back(m);
    increments.push_back(inc);
    totals.push_back(tot);
    perturb_types.push_back(t);
  }
  std::vector<ResponseType> creep_types, perturb_types;
  struct Restart {
    std::uint64_t from = 0;
    std::vector<Measurements> states;
    std::vector<double> targets;
    std::string end;
  };
  std::vector<Restart> restarts;
  void restart_state(const Measurements& m, std::uint64_t r, std::uint64_t from, double q,
                     const StaticStateInfo&) override {
    if (restarts.size() < r) restarts.resize(r);
    restarts[r - 1].from = from;
    restarts[r - 1].states.push_back(m);
    restarts[r - 1].targets.push_back(q);
  }
  void restart_end(std::uint64_t r, std::uint64_t from, double, std::size_t,
                   const std::string& end) override {
    if (restarts.size() < r) restarts.resize(r);
    restarts[r - 1].from = from;
    restarts[r - 1].end = end;
  }
  void snapshot(const std::string& label) override { snapshots.push_back(label); }
  void progress(double, const Measurements&) override {}
  bool stop_requested() override { return stop_after > 0 && ++polls % stop_after == 0; }
};

ContactParams contact() {
  ContactParams c;
  c.kn = 1e4;
  c.kt = 1e4;
  c.mu = 0.5;
  c.zeta = 1.0;
  return c;
}

IntegrationParams integration() {
  IntegrationParams ip;
  ip.threads = 1;
  return ip;
}

// q as the stage's messages print it (an ostream, default precision).
std::string fmt_q(double q) {
  std::ostringstream os;
  os << q;
  return os.str();
}

class Stages : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    engine_ = prepare(TiltControl::automatic);  // sigma_12 held at 0
    ok_ = engine_ != nullptr;
  }
  static void TearDownTestSuite() {
    engine_.reset();
    rest_.reset();
    rectangle_.reset();
  }

  // The fixture's gas of 200 disks prepared (mu 0.15, then 0.5) with the
  // cell's tilt so controlled; null if it missed equilibrium.
  static std::unique_ptr<EngineState> prepare(TiltControl tilt) {
    System sys(make_gas(200, 0.2, 3), contact(), integration());
    PreparationParams pp;
    pp.mu_prep = 0.15;
    pp.mu_test = 0.5;
    pp.tilt = tilt;
    if (!prepare_isotropic(sys, pp).equilibrium) return nullptr;
    return std::make_unique<EngineState>(sys.save());
  }

  // sys after a perturbation of no force run to tol (null if it missed it).
  static std::unique_ptr<System> rested(std::unique_ptr<System> sys, const EquilibriumTolerances& tol) {
    StageSpec rest;
    rest.kind = StageKind::perturb;
    rest.f0 = 0.0;
    rest.repeats = 1;
    rest.tol = tol;
    Recorder rec;
    StageProgress pr;
    if (run(*sys, rest, reference(*sys), rec, pr) != StageStatus::done) return nullptr;
    return sys;
  }

  // The prepared state relaxed to force, torque and stress tolerances of
  // 1e-6 (the comparisons' own equilibrium).
  std::unique_ptr<System> relaxed() const {
    EquilibriumTolerances tol;
    tol.force = tol.torque = tol.stress = 1e-6;
    return rested(prepared(), tol);
  }

  // The same gas prepared in a rectangle (tilt = "fixed"), with the residual
  // sigma_12 its compression froze in.
  std::unique_ptr<System> rectangle() const {
    if (!rectangle_) rectangle_ = prepare(TiltControl::fixed);
    return rectangle_ ? std::make_unique<System>(*rectangle_, contact(), integration()) : nullptr;
  }

  std::unique_ptr<System> prepared() const {
    return std::make_unique<System>(*engine_, contact(), integration());
  }
  // The prepared state brought to rest (f_2 <= 1e-9 aP, e_c <= 1e-10 a^2 P,
  // stresses within 1e-7): nothing moving in it, not even the rattlers.
  std::unique_ptr<System> at_rest() const {
    if (!rest_) {
      EquilibriumTolerances tol;
      tol.criterion = EquilibriumCriterion::f2_ec;
      tol.f2 = 1e-9;
      tol.ec = 1e-10;
      tol.stress = 1e-7;
      const auto sys = rested(prepared(), tol);
      if (!sys) return nullptr;
      rest_ = std::make_unique<EngineState>(sys->save());
    }
    return std::make_unique<System>(*rest_, contact(), integration());
  }
  static Reference reference(const System& s) {
    return {s.cell().length[0], s.cell().length[1], s.cell().tilt + s.cell().tilt_remapped};
  }
  static StageStatus run(System& sys, const StageSpec& spec, const Reference& ref,
                         Recorder& rec, StageProgress& pr, double q_prev = NAN) {
    return run_stage(sys, spec, "stage.1", ref, q_prev, pr, rec);
  }

  static bool ok_;
  static std::unique_ptr<EngineState> engine_;
  static std::unique_ptr<EngineState> rest_;
  static std::unique_ptr<EngineState> rectangle_;
};
bool Stages::ok_ = false;
std::unique_ptr<EngineState> Stages::engine_;
std::unique_ptr<EngineState> Stages::rest_;
std::unique_ptr<EngineState> Stages::rectangle_;

TEST_F(Stages, SrcHoldsLateralStressAndDrivesAxialStrainExactly) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::src;
  spec.gamma = 1e-4;
  spec.eps2_max = 0.004;
  spec.record_every = 500;
  Recorder rec;
  StageProgress pr;
  const double t0 = sys->time();
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  ASSERT_GT(rec.rows.size(), 50u);
  double mean = 0.0, max_rate_err = 0.0;
  for (const Measurements& m : rec.rows) {
    mean += m.sigma1;
    const Strains e = strains(m.l1, m.l2, ref);
    max_rate_err = std::max(max_rate_err, std::abs(e.eps2 - spec.gamma * (m.time - t0)));
  }
  mean /= static_cast<double>(rec.rows.size());
  EXPECT_NEAR(mean, 1.0, 1e-3);
  EXPECT_LT(max_rate_err, 1e-10);  // round-off of L += dt L' over 10^4 steps
  const Strains last = strains(rec.rows.back().l1, rec.rows.back().l2, ref);
  EXPECT_GE(last.eps2, spec.eps2_max);
  EXPECT_LT(last.eps2, spec.eps2_max + 1e-6);
  EXPECT_GT(rec.rows.back().q, 0.05);  // the deviator rose
  EXPECT_EQ(rec.snapshots.back(), "end");
}

// Oedometric SRC (lateral = "fixed"): L_1 never moves (bit for bit), eps_2
// follows the rate exactly, and sigma_1 rises with sigma_2 (the lateral
// stress of a confined compression); then an extension back (eps2_max below
// the start): eps_2 goes down at the same rate, the snapshots met from the
// largest value down, and the stresses fall.
TEST_F(Stages, OedometricSrcHoldsL1AndReversesByExtension) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec load;
  load.kind = StageKind::src;
  load.lateral = LateralControl::fixed;
  load.gamma = 1e-4;
  load.eps2_max = 0.002;
  load.record_every = 500;
  Recorder rec;
  StageProgress pr;
  const double t0 = sys->time();
  ASSERT_EQ(run(*sys, load, ref, rec, pr), StageStatus::done);
  ASSERT_GT(rec.rows.size(), 20u);
  double rate_err = 0.0;
  for (const Measurements& m : rec.rows) {
    EXPECT_EQ(m.l1, ref.l1);
    rate_err = std::max(rate_err, std::abs(strains(m.l1, m.l2, ref).eps2 - load.gamma * (m.time - t0)));
  }
  EXPECT_LT(rate_err, 1e-10);
  const Measurements top = rec.rows.back();
  EXPECT_GT(top.sigma1, 1.05);             // confined: the lateral stress grows
  EXPECT_GT(top.sigma2, top.sigma1 + 0.05);  // and less than the axial one
  EXPECT_EQ(sys->cell().control[0], AxisControl::strain);

  StageSpec back = load;
  back.eps2_max = 0.0005;
  back.snapshot_at = {0.0008, 0.0015};
  Recorder rec2;
  StageProgress pr2;
  const double t1 = sys->time();
  const double e1 = strains(sys->cell().length[0], sys->cell().length[1], ref).eps2;
  ASSERT_EQ(run(*sys, back, ref, rec2, pr2), StageStatus::done);
  const Strains end = strains(rec2.rows.back().l1, rec2.rows.back().l2, ref);
  EXPECT_LE(end.eps2, back.eps2_max);
  EXPECT_GT(end.eps2, back.eps2_max - 1e-6);
  for (const Measurements& m : rec2.rows) {
    EXPECT_EQ(m.l1, ref.l1);
    EXPECT_NEAR(strains(m.l1, m.l2, ref).eps2, e1 - back.gamma * (m.time - t1), 1e-10);
  }
  ASSERT_EQ(rec2.snapshots.size(), 3u);
  EXPECT_EQ(rec2.snapshots[0], "eps2_0.0015");
  EXPECT_EQ(rec2.snapshots[1], "eps2_0.0008");
  EXPECT_EQ(rec2.snapshots[2], "end");
  EXPECT_LT(rec2.rows.back().sigma2, top.sigma2 - 0.1);
}

// lateral = "rate": axis 1 strain controlled too, L_1' = -gamma1 L_1^0 / tau
// (here gamma1 = -gamma: extended as axis 2 is shortened, the area kept to
// first order); lateral = "rate" is refused outside SRC, naming the key.
TEST_F(Stages, SrcWithBothAxesStrainControlled) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::src;
  spec.lateral = LateralControl::rate;
  spec.gamma = 1e-4;
  spec.gamma1 = -1e-4;
  spec.eps2_max = 0.001;
  spec.record_every = 500;
  Recorder rec;
  StageProgress pr;
  const double t0 = sys->time();
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  for (const Measurements& m : rec.rows) {
    const Strains e = strains(m.l1, m.l2, ref);
    EXPECT_NEAR(e.eps1, spec.gamma1 * (m.time - t0), 1e-10);
    EXPECT_NEAR(e.epsv, e.eps1 + e.eps2 - e.eps1 * e.eps2, 1e-15);
    EXPECT_LT(std::abs(e.epsv), 2e-6);  // eps_1 eps_2 only
  }
  StageSpec sic;
  sic.kind = StageKind::sic;
  sic.lateral = LateralControl::rate;
  try {
    sic.validate("stage.3");
    ADD_FAILURE() << "lateral = rate accepted in a sic stage";
  } catch (const ParameterError& e) {
    EXPECT_EQ(std::string(e.what()),
              "stage.3.lateral = \"rate\": must be \"stress\" or \"fixed\" in a stage of kind \"sic\" "
              "(\"rate\": src only)");
  }
}

// Oedometric SIC (lateral = "fixed"): sigma_2 = P (1 + q) stepped with L_1 at
// rest; every state an equilibrium with eps_1 = 0 exactly, the measured
// sigma_2 on its target, sigma_1 free (it rises); the static stage on the
// same path and sample reaches the same first state (the network's
// response with one cell unknown).
TEST_F(Stages, OedometricSicStepsSigma2WithL1AtRest) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::sic;
  spec.lateral = LateralControl::fixed;
  spec.dq = 0.05;
  spec.q_max = 0.15;
  spec.tol.force = spec.tol.torque = 1e-6;
  spec.tol.stress = 1e-6;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  ASSERT_EQ(rec.states.size(), 3u);
  for (std::size_t k = 0; k < 3; ++k) {
    const Measurements& m = rec.states[k];
    EXPECT_TRUE(is_equilibrium(m, spec.tol)) << k;
    EXPECT_EQ(m.l1, ref.l1);
    EXPECT_NEAR(m.sigma2, 1.0 + rec.targets[k], 1e-5) << k;
    EXPECT_GT(m.sigma1, 1.0 + 1e-3);
    EXPECT_LT(m.sigma1, m.sigma2);
  }
  auto st = prepared();
  StageSpec stat = spec;
  stat.kind = StageKind::static_method;
  stat.q_max = 0.05;
  Recorder rs;
  StageProgress ps;
  ASSERT_EQ(run(*st, stat, ref, rs, ps), StageStatus::done);
  ASSERT_EQ(rs.states.size(), 1u) << ps.range_end;
  EXPECT_EQ(rs.states[0].l1, ref.l1);
  const double d_dyn = strains(rec.states[0].l1, rec.states[0].l2, ref).eps2;
  const double d_st = strains(rs.states[0].l1, rs.states[0].l2, ref).eps2;
  ASSERT_GT(d_dyn, 1e-6);
  EXPECT_NEAR(d_st, d_dyn, 0.02 * d_dyn);
  EXPECT_NEAR(rs.states[0].sigma1, rec.states[0].sigma1, 1e-3);
}

// Simple shear (kind = "shear", docs/model.md §7f): sigma_22 = P held, the
// shear strain gamma = (T - T^0) / L_2^0 at exactly the rate, through a
// remap; in the steady part the packing resists with mu_eff = -sigma_12 /
// sigma_22 > 0 and the inertial number is the rate's (I = gamma_dot d_mean
// sqrt(rho / P), L_2 varying little); sheared back (gamma_max below the
// start) mu_eff turns negative. With lateral = "fixed" L_1 never moves.
TEST_F(Stages, SimpleShearHoldsSigma22AndDrivesTheShearStrainExactly) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::shear;
  spec.shear_rate = 1e-2;
  spec.gamma_max = 0.6;
  spec.record_every = 1000;
  Recorder rec;
  StageProgress pr;
  const double t0 = sys->time();
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  ASSERT_GT(rec.rows.size(), 30u);
  double rate_err = 0.0, s22 = 0.0, mu = 0.0, inertial = 0.0;
  std::size_t steady = 0;
  for (const Measurements& m : rec.rows) {
    const double g = shear_strain(m, ref);
    rate_err = std::max(rate_err, std::abs(g - spec.shear_rate * (m.time - t0)));
    if (g < 0.2) continue;
    ++steady;
    s22 += m.sigma2;
    mu += -m.sigma12 / m.sigma2;
    inertial += m.inertial;
  }
  ASSERT_GT(steady, 10u);
  s22 /= steady;
  mu /= steady;
  inertial /= steady;
  EXPECT_LT(rate_err, 1e-9);
  EXPECT_NEAR(s22, 1.0, 0.03);
  EXPECT_GT(mu, 0.1);
  EXPECT_LT(mu, 0.6);
  double dsum = 0.0;
  for (double r : sys->grains().radius()) dsum += 2.0 * r;
  const double expected_i = spec.shear_rate * dsum / sys->grains().size() * std::sqrt(4.0 / M_PI);
  EXPECT_NEAR(inertial, expected_i, 0.1 * expected_i);
  EXPECT_NE(sys->cell().tilt_remapped, 0.0);  // remapped on the way
  const double g_end = shear_strain(rec.rows.back(), ref);
  EXPECT_GE(g_end, spec.gamma_max);
  EXPECT_LT(g_end, spec.gamma_max + 1e-6);
  EXPECT_EQ(sys->cell().tilt_velocity, 0.0);  // stopped at the end

  StageSpec back = spec;
  back.gamma_max = 0.45;
  Recorder rec2;
  StageProgress pr2;
  ASSERT_EQ(run(*sys, back, ref, rec2, pr2), StageStatus::done);
  EXPECT_LE(shear_strain(rec2.rows.back(), ref), back.gamma_max);
  EXPECT_LT(-rec2.rows.back().sigma12 / rec2.rows.back().sigma2, 0.0);

  auto fixed = prepared();
  StageSpec oedo = spec;
  oedo.lateral = LateralControl::fixed;
  oedo.gamma_max = 0.05;
  Recorder rec3;
  StageProgress pr3;
  ASSERT_EQ(run(*fixed, oedo, ref, rec3, pr3), StageStatus::done);
  for (const Measurements& m : rec3.rows) EXPECT_EQ(m.l1, ref.l1);
}

// tilt = "stress" in a SIC stage: every state holds sigma_12 = 0 within
// tol_stress (the prepared rectangle's residual shear stress relaxed by the
// first state's shear), and the hybrid method's static steps take the tilt
// as an unknown (their states pass the same criterion).
TEST_F(Stages, SicWithTheTiltStressControlledHoldsSigma12AtZero) {
  ASSERT_TRUE(ok_);
  for (StateMethod method : {StateMethod::dynamic, StateMethod::hybrid}) {
    auto sys = rectangle();
    ASSERT_TRUE(sys);
    const Reference ref = reference(*sys);
    const double residual = std::abs(measure(*sys).sigma12);
    ASSERT_GT(residual, 1e-3);
    StageSpec spec;
    spec.kind = StageKind::sic;
    spec.tilt = TiltControl::stress;
    spec.method = method;
    spec.dq = 0.05;
    spec.q_max = 0.15;
    Recorder rec;
    StageProgress pr;
    ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
    ASSERT_EQ(rec.states.size(), 3u);
    for (const Measurements& m : rec.states) {
      EXPECT_LT(std::abs(m.sigma12), spec.tol.stress);
      EXPECT_TRUE(is_equilibrium(m, spec.tol));
    }
    EXPECT_NE(sys->cell().tilt, 0.0);
    if (method == StateMethod::hybrid) {
      std::size_t statically = 0;
      for (const StaticStateInfo& i : rec.statics) statically += i.hybrid;
      EXPECT_GE(statically, 1u);
    }
  }
}

TEST_F(Stages, SicStatesAreEquilibriaAtTheirTargetsAndUnloadingLowersQ) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec load;
  load.kind = StageKind::sic;
  load.dq = 0.05;
  load.q_max = 0.15;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, load, ref, rec, pr), StageStatus::done);
  ASSERT_EQ(rec.states.size(), 3u);
  StageSpec unload = load;
  unload.dq = -0.05;
  unload.q_min = 0.05;
  StageProgress pr2;
  ASSERT_EQ(run(*sys, unload, ref, rec, pr2, pr.q_target), StageStatus::done);
  ASSERT_EQ(rec.states.size(), 5u);
  const double expected[] = {0.05, 0.10, 0.15, 0.10, 0.05};
  for (std::size_t k = 0; k < rec.states.size(); ++k) {
    const Measurements& m = rec.states[k];
    EXPECT_TRUE(is_equilibrium(m, load.tol)) << "state " << k;
    EXPECT_NEAR(rec.targets[k], expected[k], 1e-12);
    EXPECT_NEAR(m.q, expected[k], 3e-4 * (1 + expected[k])) << "state " << k;
  }
  EXPECT_LT(rec.states[3].q, rec.states[2].q);
  EXPECT_LT(rec.states[4].q, rec.states[3].q);
  // Targets are the decimal values, not accumulated sums (3 x 0.05 = 0.15000000000000002).
  EXPECT_EQ(rec.targets[2], 0.15);
  EXPECT_EQ(rec.targets[3], 0.1);
}

// Series B's criterion (f2_ec): every state has f_2 <= 1e-5 and e_c <= 1e-8
// (translational), the cell at rest; the states of max_force on the same
// sample do not all meet it (so the criterion is the one applied), and both
// reach the same strains to well within the increment's response.
TEST_F(Stages, SicWithTheSeriesBCriterionReachesItsThresholds) {
  ASSERT_TRUE(ok_);
  StageSpec spec;
  spec.kind = StageKind::sic;
  spec.dq = 0.05;
  spec.q_max = 0.15;
  Recorder a;
  {
    auto sys = prepared();
    StageProgress pr;
    ASSERT_EQ(run(*sys, spec, reference(*sys), a, pr), StageStatus::done);
  }
  spec.tol.criterion = EquilibriumCriterion::f2_ec;
  Recorder b;
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, b, pr), StageStatus::done);
  ASSERT_EQ(b.states.size(), 3u);
  ASSERT_EQ(a.states.size(), 3u);
  bool a_meets_b = true;
  for (std::size_t k = 0; k < 3; ++k) {
    const Measurements& m = b.states[k];
    EXPECT_LE(m.f2, 1e-5) << k;
    EXPECT_LE(m.ec, 1e-8) << k;
    EXPECT_LT(m.cell_rate, 1e-6) << k;
    EXPECT_LT(m.stress_error, 1e-4) << k;
    a_meets_b = a_meets_b && a.states[k].f2 <= 1e-5 && a.states[k].ec <= 1e-8;
    const Strains ea = strains(a.states[k].l1, a.states[k].l2, ref);
    const Strains eb = strains(m.l1, m.l2, ref);
    EXPECT_NEAR(eb.eps2, ea.eps2, 0.02 * std::abs(ea.eps2) + 1e-7) << k;
  }
  EXPECT_FALSE(a_meets_b) << "max_force states already meet f2_ec: the test shows nothing";
}

// Type I / type II (docs/model.md §8): the strain of each SIC state splits
// into the previous state's network response (type I) and the rest; the two
// add up to the state's strain, exactly. In the strictly quasistatic range
// (small increments from a tightly balanced state) type II is a small share;
// in big increments (dq = 0.2, which rearrange the network) it is large.
// The tangent response is that of a solid: E > 0, 0 < nu < 1.
TEST_F(Stages, SicStrainSplitsIntoTypeIAndTypeII) {
  ASSERT_TRUE(ok_);
  for (const double dq : {0.01, 0.2}) {
    auto sys = prepared();
    const Reference ref = reference(*sys);
    StageSpec spec;
    spec.kind = StageKind::sic;
    spec.dq = dq;
    spec.q_max = 3 * dq;
    spec.tol.force = spec.tol.torque = spec.tol.stress = 1e-6;
    Recorder rec;
    StageProgress pr;
    ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
    ASSERT_EQ(rec.types.size(), rec.states.size());
    ASSERT_GE(rec.states.size(), 2u);
    double most_ii = 0.0;
    for (std::size_t k = 0; k < rec.states.size(); ++k) {
      const Strains e = strains(rec.states[k].l1, rec.states[k].l2, ref);
      const StrainTypes& t = rec.types[k];
      EXPECT_NEAR(t.eps_I[1] + t.eps_II[1], e.eps2, 1e-12) << dq << " " << k;
      EXPECT_NEAR(t.eps_I[0] + t.eps_II[0], e.eps1, 1e-12) << dq << " " << k;
      EXPECT_GT(t.eps_I[1], 0.0) << dq << " " << k;
      if (dq < 0.1) {
        EXPECT_GT(t.young, 0.0) << k;
        EXPECT_GT(t.poisson, 0.0) << k;
        EXPECT_LT(t.poisson, 1.0) << k;
      }
      most_ii = std::max(most_ii, std::abs(t.eps_II[1]) / std::abs(e.eps2));
    }
    if (dq < 0.1) {
      EXPECT_LT(most_ii, 0.05) << "type II share in the quasistatic range";
    } else {
      EXPECT_GT(most_ii, 0.2) << "type II share of big increments";
    }
  }
}

// The verdict on each SIC state (docs/model.md §8) and the static restarts
// after the rearrangements (static_restarts): the SIC itself is the same bit
// for bit with or without them (each restart runs on the saved state, which
// is restored); there is one restart per state judged a rearrangement,
// starting there; and where the next SIC state was type I only, the
// restart's first increment is the type I part of that SIC increment (the
// same network carrying the same load), to 5% (the static load step corrects
// what the one-shot prediction leaves).
TEST_F(Stages, SicJudgesEachStateAndRestartsTheStaticMethodAfterRearrangements) {
  ASSERT_TRUE(ok_);
  StageSpec spec;
  spec.kind = StageKind::sic;
  spec.dq = 0.025;
  spec.q_max = 0.5;
  spec.tol.force = spec.tol.torque = spec.tol.stress = 1e-6;
  auto a = prepared();
  const Reference ref = reference(*a);
  Recorder ra;
  StageProgress pa;
  ASSERT_EQ(run(*a, spec, ref, ra, pa), StageStatus::done);
  spec.static_restarts = true;
  spec.restart_threshold = 0.0;  // after every rearrangement
  auto b = prepared();
  Recorder rb;
  StageProgress pb;
  ASSERT_EQ(run(*b, spec, ref, rb, pb), StageStatus::done);
  ASSERT_EQ(ra.states.size(), rb.states.size());
  std::vector<std::size_t> rearranged;
  for (std::size_t k = 0; k < ra.states.size(); ++k) {
    EXPECT_EQ(ra.states[k].l2, rb.states[k].l2) << k;
    EXPECT_EQ(ra.states[k].l1, rb.states[k].l1) << k;
    ASSERT_GE(rb.types[k].rearranged, 0) << k;
    if (rb.types[k].rearranged == 1) rearranged.push_back(k + 1);  // (states count from 1)
  }
  EXPECT_EQ(a->steps(), b->steps());
  ASSERT_GE(rearranged.size(), 1u);
  ASSERT_LT(rearranged.size(), ra.states.size());  // some type I only
  ASSERT_EQ(rb.restarts.size(), rearranged.size());
  EXPECT_EQ(pb.restarts, rearranged.size());
  std::size_t compared = 0;
  for (std::size_t r = 0; r < rb.restarts.size(); ++r) {
    const auto& rs = rb.restarts[r];
    EXPECT_EQ(rs.from, rearranged[r]);
    const Measurements& from = rb.states[rs.from - 1];
    if (rs.states.empty()) {  // its range ended at once, or it started at q_max
      EXPECT_TRUE(!rs.end.empty() || from.q + spec.dq > spec.q_max) << r;
      continue;
    }
    // The staircase from the state's measured q (staircase_q): the grid value
    // where q lies within 1e-6 dq of it (an equilibrium state at its target,
    // within the stress tolerance), else q + dq.
    EXPECT_NEAR(rs.targets[0], from.q + spec.dq, 1e-6 * spec.dq + 1e-12) << r;
    const std::size_t next = rs.from;  // index of SIC state from + 1
    if (next < rb.states.size() && rb.types[next].rearranged == 0) {
      const double de_static = strains(rs.states[0].l1, rs.states[0].l2, ref).eps2 -
                               strains(from.l1, from.l2, ref).eps2;
      const double de_sic = rb.types[next].eps_I[1] - rb.types[next - 1].eps_I[1];
      EXPECT_NEAR(de_static, de_sic, 0.05 * std::abs(de_sic)) << r;
      ++compared;
    }
  }
  EXPECT_GE(compared, 1u) << ::testing::PrintToString(rearranged) << " of " << ra.states.size();
}

// method = "hybrid" (docs/model.md §7c). Where the network carries every
// increment, the static method gives the quasistatic path of the network;
// the dynamics adds what its overshoot makes slide at each step, which
// depends on the cell mass (8% of eps_2 at q = 0.4 between cell masses of
// 0.01 and 0.1 times the grains' on this 200-disk sample, at dq = 0.01 as at
// dq = 0.0025). The hybrid states lie below the dynamic ones by less than
// that spread (2% and 10% below at q = 0.4) and within 1% of them over the
// first states, every one an equilibrium at its target reached without
// dynamic steps. Measured in a rectangle (tilt = "fixed", as before
// 2026-12-18): the same gas prepared and tested with sigma_12 held at 0
// (the default since) takes another path, whose dynamics depends far less on
// the cell mass (0.7%), with the hybrid states up to 1.6% below.
TEST_F(Stages, HybridSicStatesLieWithinTheDynamicSensitivityToTheCellMass) {
  ASSERT_TRUE(ok_);
  StageSpec spec;
  spec.kind = StageKind::sic;
  spec.tilt = TiltControl::fixed;
  spec.dq = 0.01;
  spec.q_max = 0.4;
  spec.tol.force = spec.tol.torque = spec.tol.stress = 1e-6;
  const auto dynamic = [&](double cell_mass, Recorder& rec) {
    auto sys = rectangle();
    double total = 0.0;
    for (double r : sys->grains().radius()) total += disk_mass(r);
    sys->cell().mass = cell_mass * total;
    StageProgress pr;
    ASSERT_EQ(run(*sys, spec, reference(*sys), rec, pr), StageStatus::done);
  };
  Recorder light, heavy;
  dynamic(0.01, light);  // (the default cell mass)
  dynamic(0.1, heavy);
  spec.method = StateMethod::hybrid;
  auto b = rectangle();
  const Reference ref = reference(*b);
  Recorder rb;
  StageProgress pb;
  ASSERT_EQ(run(*b, spec, ref, rb, pb), StageStatus::done);
  ASSERT_EQ(rb.states.size(), 40u);
  ASSERT_EQ(light.states.size(), rb.states.size());
  ASSERT_EQ(heavy.states.size(), rb.states.size());
  EXPECT_EQ(rb.failed_tries, 0u);
  ASSERT_EQ(rb.statics.size(), rb.states.size());
  const auto eps2 = [&](const Measurements& m) { return strains(m.l1, m.l2, ref).eps2; };
  // The dynamics' own sensitivity to the cell mass: the largest relative
  // difference between the two cell masses over the range.
  double spread = 0.0;
  for (std::size_t k = 0; k < rb.states.size(); ++k) {
    spread = std::max(spread, std::abs(eps2(light.states[k]) - eps2(heavy.states[k])) / eps2(rb.states[k]));
  }
  EXPECT_GT(spread, 0.05);  // the dynamics does depend on the cell mass here
  std::uint64_t polish = 0;
  for (std::size_t k = 0; k < rb.states.size(); ++k) {
    EXPECT_TRUE(rb.statics[k].hybrid) << k;
    polish += rb.statics[k].relax_steps;
    EXPECT_TRUE(is_equilibrium(rb.states[k], spec.tol)) << k << ": " << describe_equilibrium(rb.states[k], spec.tol);
    EXPECT_NEAR(rb.states[k].q, rb.targets[k], 1e-6) << k;
    EXPECT_EQ(rb.types[k].rearranged, 0) << k;
    const double e = eps2(rb.states[k]), lo = std::min(eps2(light.states[k]), eps2(heavy.states[k])),
                 hi = std::max(eps2(light.states[k]), eps2(heavy.states[k]));
    if (k < 5) EXPECT_NEAR(e, eps2(light.states[k]), 0.01 * e) << k;
    // Not above the dynamic states (their overshoot adds slip), and below
    // them by less than the dynamics' own spread.
    EXPECT_LE(e, hi + 0.01 * e) << k;
    EXPECT_GE(e, lo - (spread + 0.01) * e) << k;
  }
  // A few polishing steps at most: against 5e5 dynamic ones.
  EXPECT_EQ(b->steps() - rectangle()->steps(), polish);
  EXPECT_LT(polish, 2000u);
}

// Where the network cannot carry an increment (a rearrangement), a hybrid
// state is reached dynamically from the state before, as by method =
// "dynamic"; every state is an equilibrium at its target either way.
TEST_F(Stages, HybridSicFallsBackToTheDynamicsWhereTheNetworkRearranges) {
  ASSERT_TRUE(ok_);
  StageSpec spec;
  spec.kind = StageKind::sic;
  spec.dq = 0.05;
  spec.q_max = 0.9;
  spec.tol.force = spec.tol.torque = spec.tol.stress = 1e-6;
  spec.method = StateMethod::hybrid;
  auto b = rectangle();
  const Reference ref = reference(*b);
  Recorder rb;
  StageProgress pb;
  ASSERT_EQ(run(*b, spec, ref, rb, pb), StageStatus::done);
  ASSERT_FALSE(pb.no_equilibrium);
  ASSERT_EQ(rb.states.size(), 18u);
  std::size_t statically = 0, rearranged = 0;
  for (const StaticStateInfo& i : rb.statics) statically += i.hybrid;
  EXPECT_EQ(statically + rb.failed_tries, rb.states.size());
  EXPECT_GE(statically, 3u);
  EXPECT_GE(rb.failed_tries, 3u);  // this sample rearranges within q <= 0.9
  for (std::size_t k = 0; k < rb.states.size(); ++k) {
    EXPECT_TRUE(is_equilibrium(rb.states[k], spec.tol)) << k << ": " << describe_equilibrium(rb.states[k], spec.tol);
    EXPECT_NEAR(rb.states[k].q, rb.targets[k], 1e-5) << k;
    rearranged += rb.types[k].rearranged == 1;
  }
  EXPECT_GE(rearranged, 3u);
}

// A hybrid SIC run that is interrupted (between states, and in the dynamic
// fallback's steps) and resumed gives the same states bit for bit.
TEST_F(Stages, InterruptedHybridSicContinuesWithTheSameStates) {
  ASSERT_TRUE(ok_);
  StageSpec spec;
  spec.kind = StageKind::sic;
  spec.dq = 0.05;
  spec.q_max = 0.5;
  spec.method = StateMethod::hybrid;
  auto a = prepared();
  const Reference ref = reference(*a);
  Recorder ra;
  StageProgress pa;
  ASSERT_EQ(run(*a, spec, ref, ra, pa), StageStatus::done);
  Recorder rb;
  rb.stop_after = 3;
  StageProgress pb;
  int interruptions = 0;
  std::unique_ptr<System> cur = prepared();
  while (run(*cur, spec, ref, rb, pb) == StageStatus::interrupted) {
    ++interruptions;
    cur = std::make_unique<System>(cur->save(), contact(), integration());
  }
  EXPECT_GT(interruptions, 3);
  ASSERT_EQ(ra.states.size(), rb.states.size());
  EXPECT_EQ(ra.failed_tries, rb.failed_tries);
  for (std::size_t k = 0; k < ra.states.size(); ++k) {
    EXPECT_EQ(ra.states[k].l1, rb.states[k].l1) << k;
    EXPECT_EQ(ra.states[k].l2, rb.states[k].l2) << k;
  }
  EXPECT_EQ(a->grains().sx(), cur->grains().sx());
}

TEST_F(Stages, SicBeyondThePeakEndsTheStageWhereEquilibriumIsLost) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::sic;
  spec.dq = 0.4;
  spec.q_max = 4.0;  // far beyond the strength of the sample (mu = 0.5)
  spec.max_steps_per_state = 100000;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  EXPECT_TRUE(pr.no_equilibrium);
  ASSERT_GE(rec.states.size(), 1u);
  EXPECT_LT(rec.states.size(), 10u);
  for (const Measurements& m : rec.states) EXPECT_TRUE(is_equilibrium(m, spec.tol));
  EXPECT_NEAR(pr.q_target, 0.4 * static_cast<double>(rec.states.size() + 1), 1e-12);
  EXPECT_EQ(rec.snapshots.back(), "end");
}

// docs/model.md §8: inside the stable range the static increment of a small load step
// matches the dynamic SIC increment from the same state.
TEST_F(Stages, StaticIncrementMatchesTheDynamicSicIncrement) {
  ASSERT_TRUE(ok_);
  const double dq = 0.01;
  // From the prepared state relaxed to the comparison's own tolerances (the
  // dynamic SIC would otherwise carry that relaxation too, 2% of this step:
  // the sigma_12 the preparation left within tol_stress).
  auto sys = relaxed();
  ASSERT_TRUE(sys);
  const Reference ref = reference(*sys);
  StaticNetwork net = static_network(*sys);
  ASSERT_TRUE(net.cell_dof[0] && net.cell_dof[1]);
  ASSERT_TRUE(net.shear_dof);
  const double dsigma[2] = {0.0, dq};
  const IncrementResult st = static_increment(net, dsigma);
  ASSERT_TRUE(st.converged) << st.message;
  const double s_eps1 = -st.dq[net.cell_index(0)], s_eps2 = -st.dq[net.cell_index(1)];

  StageSpec spec;
  spec.kind = StageKind::sic;
  spec.dq = dq;
  spec.q_max = dq;
  spec.tol.force = spec.tol.torque = 1e-6;  // a tight equilibrium for the comparison
  spec.tol.stress = 1e-6;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  ASSERT_EQ(rec.states.size(), 1u);
  const Strains d = strains(rec.states[0].l1, rec.states[0].l2, ref);
  ASSERT_GT(d.eps2, 1e-6);
  EXPECT_NEAR(s_eps2, d.eps2, 0.01 * std::abs(d.eps2));
  EXPECT_NEAR(s_eps1, d.eps1, 0.01 * std::abs(d.eps2));
  EXPECT_LT(s_eps1, 0.0);  // lateral extension under axial loading

  // The static increment applied to the state: the dynamic code finds it in
  // equilibrium at the new load (to the default tolerances).
  auto moved = relaxed();
  StaticNetwork net2 = static_network(*moved);
  const IncrementResult st2 = static_increment(net2, dsigma);
  ASSERT_TRUE(st2.converged);
  apply_increment(*moved, net2, st2.dq, dsigma);
  const Measurements m = measure(*moved);
  EXPECT_TRUE(is_equilibrium(m, EquilibriumTolerances{})) << "fmax " << m.fmax << " torque "
                                                          << m.torque_max << " stress error "
                                                          << m.stress_error;
  EXPECT_NEAR(m.q, dq, 2e-4);
  EXPECT_NEAR(strains(m.l1, m.l2, ref).eps2, s_eps2, 1e-12);
}

// The static stage's first increment: a state in equilibrium for the dynamic
// code at the new load, recorded with its diagnostics.
TEST_F(Stages, StaticStageIncrementIsAnEquilibriumState) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::static_method;
  spec.dq = 0.02;
  spec.q_max = 0.02;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  ASSERT_TRUE(pr.range_end.empty()) << pr.range_end;
  ASSERT_EQ(rec.states.size(), 1u);
  ASSERT_EQ(rec.statics.size(), 1u);
  EXPECT_TRUE(is_equilibrium(rec.states[0], spec.tol)) << rec.states[0].fmax;
  EXPECT_NEAR(rec.states[0].q, 0.02, 3e-4);
  EXPECT_GE(rec.statics[0].step.iterations, 1);
  EXPECT_GT(strains(rec.states[0].l1, rec.states[0].l2, ref).eps2, 0.0);
}

// Loading far beyond the sample's strength: the static method reports the end
// of the stability range, with states only where the network holds.
TEST_F(Stages, StaticStageReportsTheEndOfTheStabilityRange) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::static_method;
  spec.dq = 0.01;
  spec.q_max = 5.0;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  EXPECT_FALSE(pr.range_end.empty());
  EXPECT_LT(rec.states.size(), 499u);
  ASSERT_GE(rec.states.size(), 1u);
  EXPECT_LT(rec.states.front().fmax, 1e-4);  // the first increment is exact to the tolerance
  EXPECT_EQ(rec.snapshots.back(), "end");
}

// Loading until contacts slide, then unloading: sliding contacts stick again,
// so the first unloading step is stiffer (|dq / d eps_2| larger) than the last
// loading step. Every static state is an equilibrium state for the dynamic code.
TEST_F(Stages, StaticUnloadingIsSteeperThanLoading) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec load;
  load.kind = StageKind::static_method;
  load.dq = 0.02;
  load.q_max = 0.2;
  Recorder rl;
  StageProgress pl;
  ASSERT_EQ(run(*sys, load, ref, rl, pl), StageStatus::done);
  ASSERT_TRUE(pl.range_end.empty()) << pl.range_end;
  ASSERT_EQ(rl.states.size(), 10u);
  EXPECT_GT(rl.statics.back().step.sliding, 0u);  // the loading made contacts slide
  StageSpec unload = load;
  unload.dq = -0.02;
  unload.q_min = 0.1;
  Recorder ru;
  StageProgress pu;
  ASSERT_EQ(run(*sys, unload, ref, ru, pu, pl.q_target), StageStatus::done);
  ASSERT_EQ(ru.states.size(), 5u);
  EXPECT_NEAR(ru.targets.front(), 0.18, 1e-12);
  const auto eps2 = [&](const Measurements& m) { return strains(m.l1, m.l2, ref).eps2; };
  const double de_load = eps2(rl.states[9]) - eps2(rl.states[8]);
  const double de_unload = eps2(rl.states[9]) - eps2(ru.states[0]);
  ASSERT_GT(de_load, 0.0);
  ASSERT_GT(de_unload, 0.0);
  EXPECT_GT(0.02 / de_unload, 1.02 * (0.02 / de_load));
  EXPECT_LT(ru.statics.front().step.sliding, rl.statics.back().step.sliding);
  for (const auto* rec : {&rl, &ru}) {
    for (std::size_t k = 0; k < rec->states.size(); ++k) {
      EXPECT_TRUE(is_equilibrium(rec->states[k], load.tol)) << k << ": " << rec->states[k].fmax;
      EXPECT_NEAR(rec->states[k].q, rec->targets[k], 2e-4);
    }
  }
}

// A local event inside a stable packing (docs/model.md §8): a rattler moved to
// touch two grains of the network with a negligible force (an overlap of
// 1e-9 a: 1e-5 aP, below the equilibrium criterion) either leaves them again
// (its contacts open, or the grain is held) or, wedged between two grains
// that the load brings together, joins the network: either way the static
// stage goes on, the same five increments as the packing without it, each
// within 1% of its strain (here it joins: 0.1% stiffer, one strut more in
// 200 grains). (The other local events are in test_stiffness.cpp, frictionless
// lattice, and FrictionlessStages below; the ends of the range in
// StaticStageReportsTheEndOfTheStabilityRange and ...MadeUnstableOnPurpose.)
TEST_F(Stages, RattlerClosingAGapWithANegligibleForceDoesNotEndTheStaticRange) {
  ASSERT_TRUE(ok_);
  auto host = at_rest();
  ASSERT_TRUE(host);
  auto guest = std::make_unique<System>(host->save(), contact(), integration());
  const Grains& g = guest->grains();
  const double l[2] = {guest->cell().length[0], guest->cell().length[1]};
  const double tilt = guest->cell().tilt;  // (the cell is sheared: sigma_12 held at 0)
  const std::size_t n = g.size();
  const std::vector<std::uint8_t> rattler =
      state_rattlers(*guest, contact_data(*guest), wall_contact_data(*guest));
  // (the real separation b - a, nearest periodic image: r = h s)
  const auto sep = [&](double ax, double ay, std::size_t b) {
    double dx = g.sx()[b] - ax, dy = g.sy()[b] - ay;
    dy -= std::round(dy);
    dx -= std::round(dx + tilt * dy / l[0]);
    return Vec2{dx * l[0] + tilt * dy, dy * l[1]};
  };
  const double delta = 1e-9;
  bool placed = false;
  for (std::size_t k = 0; k < n && !placed; ++k) {
    if (!rattler[k]) continue;
    for (std::size_t i = 0; i < n && !placed; ++i) {
      if (rattler[i] || i == k) continue;
      for (std::size_t j = i + 1; j < n && !placed; ++j) {
        if (rattler[j] || j == k) continue;
        const Vec2 dij = sep(g.sx()[i], g.sy()[i], j);
        const double d = std::sqrt(dot(dij, dij));
        const double ri = g.radius()[i] + g.radius()[k] - delta, rj = g.radius()[j] + g.radius()[k] - delta;
        if (d >= ri + rj || d <= std::abs(ri - rj)) continue;
        // The two points at distances ri from i and rj from j; the one nearer k.
        const double a = (ri * ri - rj * rj + d * d) / (2.0 * d), h = std::sqrt(ri * ri - a * a);
        const Vec2 e{dij.x / d, dij.y / d}, nrm{-e.y, e.x};
        const Vec2 dik = sep(g.sx()[i], g.sy()[i], k);
        Vec2 best{0.0, 0.0};
        double best_d = 1e300;
        for (const double side : {1.0, -1.0}) {
          const Vec2 p{a * e.x + side * h * nrm.x, a * e.y + side * h * nrm.y};
          const double dk = (p.x - dik.x) * (p.x - dik.x) + (p.y - dik.y) * (p.y - dik.y);
          if (dk < best_d) {
            best_d = dk;
            best = p;
          }
        }
        if (best_d > 0.25 * g.radius()[k] * g.radius()[k]) continue;  // near where it rattles
        const double py = g.sy()[i] + best.y / l[1], px = g.sx()[i] + (best.x - tilt * best.y / l[1]) / l[0];
        bool free = true;
        for (std::size_t m = 0; m < n && free; ++m) {
          if (m == k || m == i || m == j) continue;
          const Vec2 dm = sep(px, py, m);
          free = std::sqrt(dot(dm, dm)) > g.radius()[m] + g.radius()[k];
        }
        if (!free) continue;
        Grains& gw = guest->grains();
        gw.sx()[k] = px;
        gw.sy()[k] = py;
        gw.ux()[k] = gw.uy()[k] = gw.omega()[k] = 0.0;
        placed = true;
      }
    }
  }
  ASSERT_TRUE(placed) << "no rattler could be placed against two grains";
  guest->invalidate_neighbors();
  guest->compute_forces();
  ASSERT_LT(measure(*guest, 1.0).rattlers, measure(*host, 1.0).rattlers);  // one rattler fewer
  const Reference ref = reference(*host);
  StageSpec spec;
  spec.kind = StageKind::static_method;
  spec.dq = 0.01;
  spec.q_max = 0.05;
  Recorder rh, rg;
  StageProgress ph, pg;
  ASSERT_EQ(run(*host, spec, ref, rh, ph), StageStatus::done);
  ASSERT_TRUE(ph.range_end.empty()) << ph.range_end;
  ASSERT_EQ(run(*guest, spec, ref, rg, pg), StageStatus::done);
  EXPECT_TRUE(pg.range_end.empty()) << pg.range_end;
  ASSERT_EQ(rg.states.size(), rh.states.size());
  ASSERT_EQ(rh.states.size(), 5u);
  double before_h = 0.0, before_g = 0.0;
  for (std::size_t k = 0; k < rh.states.size(); ++k) {
    const double eh = strains(rh.states[k].l1, rh.states[k].l2, ref).eps2;
    const double eg = strains(rg.states[k].l1, rg.states[k].l2, ref).eps2;
    EXPECT_NEAR(eg - before_g, eh - before_h, 0.01 * (eh - before_h)) << k;
    before_h = eh;
    before_g = eg;
  }
}

// A frictionless packing (prepared and tested at mu = 0): every grain slides
// at every contact and is free to spin, a local mechanism each (docs/model.md
// §8), which once ended the static method at its first increment ("a grain
// slides at every contact and none can stick"). Their rotations are held,
// and the network carries the load by its normal forces: the static
// increment is the dynamic SIC one, to 1%, for dq = 0.002 (at dq = 0.01 they
// differ by 7%: a frictionless network changes its contacts within that
// step, and the static load step takes it as one linear increment).
TEST(FrictionlessStages, EveryGrainFreeToSpinIsHeldAndStaticEqualsDynamic) {
  ContactParams c = contact();
  c.mu = 0.0;
  System prep(make_gas(200, 0.2, 3), c, integration());
  PreparationParams pp;
  pp.mu_prep = 0.0;
  pp.mu_test = 0.0;
  pp.tol.force = pp.tol.torque = pp.tol.stress = 1e-6;
  ASSERT_TRUE(prepare_isotropic(prep, pp).equilibrium);
  const EngineState start = prep.save();
  const double dq = 0.002;
  System st_sys(start, c, integration());
  const Reference ref{st_sys.cell().length[0], st_sys.cell().length[1]};
  const double dsigma[2] = {0.0, dq};
  const IncrementResult st = static_load_step(st_sys, dsigma);
  ASSERT_TRUE(st.converged) << st.message;
  EXPECT_GT(st.held, 100u);  // (nearly) every grain of the network
  const Strains se = strains(st_sys.cell().length[0], st_sys.cell().length[1], ref);

  System dyn(start, c, integration());
  StageSpec spec;
  spec.kind = StageKind::sic;
  spec.dq = dq;
  spec.q_max = dq;
  spec.tol.force = spec.tol.torque = spec.tol.stress = 1e-6;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run_stage(dyn, spec, "stage.1", ref, NAN, pr, rec), StageStatus::done);
  ASSERT_EQ(rec.states.size(), 1u);
  const Strains d = strains(rec.states[0].l1, rec.states[0].l2, ref);
  ASSERT_GT(d.eps2, 1e-6);
  EXPECT_NEAR(se.eps2, d.eps2, 0.01 * std::abs(d.eps2));
  EXPECT_NEAR(se.eps1, d.eps1, 0.01 * std::abs(d.eps2));
}

// Friction all but removed from the prepared packing (mu = 1e-3): its
// network, built at mu = 0.15 with fewer contacts than a frictionless one
// needs, cannot carry a deviatoric load. The static stage reports the end of
// the stability range at the start, with no state.
TEST_F(Stages, StaticStageReportsANetworkMadeUnstableOnPurpose) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  sys->set_mu(1e-3);
  sys->compute_forces();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::static_method;
  spec.dq = 0.01;
  spec.q_max = 0.1;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  // (the start: q measured after the change of mu, rounded to a multiple of dq)
  EXPECT_EQ(pr.range_end.rfind("stability range ends at q = " + fmt_q(pr.q_start) + " ", 0), 0u)
      << pr.range_end;
  EXPECT_NE(pr.range_end.find("singular"), std::string::npos) << pr.range_end;
  EXPECT_TRUE(rec.states.empty());
}

TEST_F(Stages, NominalControlHoldsNominalStresses) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::sic;
  spec.dq = 0.1;
  spec.q_max = 0.1;
  spec.stress_measure = StressMeasure::nominal;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  ASSERT_EQ(rec.states.size(), 1u);
  const Measurements& m = rec.states[0];
  const double n1 = m.sigma1 * m.l2 / ref.l2, n2 = m.sigma2 * m.l1 / ref.l1;
  EXPECT_NEAR(n1, 1.0, 2e-4);
  EXPECT_NEAR(n2, 1.1, 2e-4);
  EXPECT_GT(std::abs(m.sigma1 - n1), 1e-6);  // the faces moved: Cauchy differs from nominal
}

TEST_F(Stages, CreepEpisodeInsideSrcEndsInEquilibriumAtTheHeldStress) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::src;
  spec.gamma = 1e-3;
  spec.eps2_max = 0.004;
  spec.creep_at = {0.002};
  spec.record_every = 200;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  ASSERT_EQ(rec.states.size(), 1u);  // the end of the episode
  EXPECT_FALSE(pr.no_equilibrium);
  ASSERT_GT(rec.creeps.size(), 2u);
  const double held = rec.creeps.front().sigma2;
  const Measurements& end = rec.states.front();
  EXPECT_TRUE(is_equilibrium(end, spec.tol));
  EXPECT_NEAR(end.sigma2, held, 1e-4 * held);
  EXPECT_NEAR(end.sigma1, 1.0, 1e-4);
  // eps_2 crept past the value where the episode started, then SRC went on.
  const double crept = strains(end.l1, end.l2, ref).eps2;
  EXPECT_GT(crept, 0.002);
  EXPECT_GE(strains(rec.rows.back().l1, rec.rows.back().l2, ref).eps2, std::max(0.004, crept));
  EXPECT_EQ(rec.snapshots.front(), "creep_1");
  // The episode's verdict (model.md §8) comes with its last row only.
  ASSERT_EQ(rec.creep_types.size(), rec.creeps.size());
  std::size_t judged = 0;
  for (const ResponseType& t : rec.creep_types) judged += t.rearranged >= 0;
  EXPECT_EQ(judged, 1u);
  // SRC at gamma = 1e-3 keeps the network rearranging: it cannot carry the
  // relaxation by itself (its stiffness is singular there), a rearrangement.
  EXPECT_EQ(rec.creep_types.back().rearranged, 1);

  // Again from the same state, with a value inside the crept interval (skipped:
  // SRC never reaches it) and one beyond it: a second episode starts there
  // (it may stop or flow), none at the end of the first.
  auto again = prepared();
  spec.creep_at = {0.002, 0.5 * (0.002 + crept), crept + 5e-4};
  spec.eps2_max = crept + 1e-3;
  Recorder rec2;
  StageProgress pr2;
  ASSERT_EQ(run(*again, spec, ref, rec2, pr2), StageStatus::done);
  EXPECT_EQ(pr2.episode, 2u);
  ASSERT_FALSE(rec2.states.empty());
  EXPECT_EQ(strains(rec2.states[0].l1, rec2.states[0].l2, ref).eps2, crept);  // the same first episode
  std::size_t second = 0;
  for (const Measurements& c : rec2.creeps) {
    const double e = strains(c.l1, c.l2, ref).eps2;
    EXPECT_TRUE(e <= crept + 1e-5 || e >= crept + 5e-4) << e;  // (episode 1 overshoots a little)
    second += e >= crept + 5e-4;
  }
  EXPECT_GT(second, 0u);
}

// A creep episode that the network carries by itself (type I only, docs/model.md
// §8): from a packing at rest, out of balance by small forces on the grains
// of its network (and nothing moving), the episode relaxes them at the held
// stresses to the network's own static response, to 2%. Inside SRC
// (gamma = 1e-4, eps_2 = 1e-4), the grains' and the cell's motion at the
// start carry the sample on, several times beyond what the network gives:
// a rearrangement.
TEST_F(Stages, CreepEpisodeIsTypeIOnlyAtRestAndARearrangementInsideSrc) {
  ASSERT_TRUE(ok_);
  auto sys = at_rest();
  ASSERT_TRUE(sys);
  const Reference ref = reference(*sys);
  const std::vector<std::uint8_t> rattlers =
      state_rattlers(*sys, contact_data(*sys), wall_contact_data(*sys));
  apply_random_forces(*sys, 1e-4, 7, 1, &rattlers);
  sys->compute_forces();
  StageSpec spec;
  spec.kind = StageKind::creep;
  spec.tol.force = 1e-7;
  spec.tol.stress = 1e-7;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  ASSERT_FALSE(pr.no_equilibrium);
  const ResponseType& t = rec.creep_types.back();
  ASSERT_TRUE(t.carried);
  EXPECT_EQ(t.rearranged, 0);
  const Strains d = strains(rec.creeps.back().l1, rec.creeps.back().l2, ref);
  const double scale = std::max(std::abs(t.eps_I[0]), std::abs(t.eps_I[1]));
  ASSERT_GT(scale, 1e-10);
  EXPECT_NEAR(d.eps1, t.eps_I[0], 0.02 * scale);
  EXPECT_NEAR(d.eps2, t.eps_I[1], 0.02 * scale);

  auto src = prepared();
  StageSpec s2;
  s2.kind = StageKind::src;
  s2.gamma = 1e-4;
  s2.eps2_max = 2e-4;
  s2.creep_at = {1e-4};
  s2.resume_after_creep = false;
  const Reference ref2 = reference(*src);
  Recorder r2;
  StageProgress p2;
  ASSERT_EQ(run(*src, s2, ref2, r2, p2), StageStatus::done);
  const ResponseType& t2 = r2.creep_types.back();
  ASSERT_TRUE(t2.carried);
  EXPECT_EQ(t2.rearranged, 1);
  const Measurements& a = r2.creeps.front();
  const Measurements& b = r2.creeps.back();
  const Strains ea = strains(a.l1, a.l2, ref2), eb = strains(b.l1, b.l2, ref2);
  EXPECT_GT(std::abs(eb.eps2 - ea.eps2), 2.0 * std::abs(t2.eps_I[1]));
}

// The second regime: an episode that strains by more than max_strain_per_state
// flows. A tiny threshold makes the episode above (which creeps by more than
// 1e-5 before its equilibrium) a flowing one: the stage ends, flagged, with
// no equilibrium state, and SRC does not go on.
TEST_F(Stages, CreepEpisodeBeyondTheStrainLimitFlowsAndEndsTheStage) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::src;
  spec.gamma = 1e-3;
  spec.eps2_max = 0.004;
  spec.creep_at = {0.002, 0.003};
  spec.max_strain_per_state = 1e-5;
  spec.record_every = 200;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  EXPECT_TRUE(pr.no_equilibrium);
  EXPECT_EQ(pr.episode, 1u);
  EXPECT_TRUE(rec.states.empty());
  ASSERT_GT(rec.creeps.size(), 1u);
  const double e0 = strains(rec.creeps.front().l1, rec.creeps.front().l2, ref).eps2;
  const double e1 = strains(rec.creeps.back().l1, rec.creeps.back().l2, ref).eps2;
  EXPECT_GT(e1 - e0, 1e-5);
  EXPECT_LT(e1, 0.004);  // SRC did not go on
  EXPECT_EQ(rec.snapshots, std::vector<std::string>{"end"});
}

TEST_F(Stages, PerturbationWithoutForceChangesNothing) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::perturb;
  spec.f0 = 0.0;
  spec.repeats = 2;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  ASSERT_EQ(rec.increments.size(), 2u);
  for (const Strains& e : rec.increments) {
    EXPECT_EQ(e.eps1, 0.0);
    EXPECT_EQ(e.eps2, 0.0);
    EXPECT_EQ(e.epsv, 0.0);
  }
}

TEST_F(Stages, PerturbedStatesAreEquilibriaWithTheAppliedForces) {
  ASSERT_TRUE(ok_);
  auto sys = prepared();
  const Reference ref = reference(*sys);
  StageSpec spec;
  spec.kind = StageKind::perturb;
  spec.f0 = 5e-3;
  spec.repeats = 2;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  ASSERT_EQ(rec.perturbs.size(), 2u);
  for (const Measurements& m : rec.perturbs) EXPECT_TRUE(is_equilibrium(m, spec.tol));
  // The forces moved the grains: strain increments, and the perturbed state
  // balances them (without them the grains would not be in equilibrium).
  EXPECT_GT(std::abs(rec.increments[0].epsv) + std::abs(rec.increments[0].eps2), 0.0);
  EXPECT_EQ(sys->grains().ext_fx[0], 0.0);  // removed at the end of the stage
  EXPECT_EQ(rec.states.size(), 3u);          // two repeats and the final relaxation
  EXPECT_TRUE(is_equilibrium(rec.states.back(), spec.tol));
  // Without the applied forces the perturbed state is not in equilibrium: the
  // final relaxation had to move the grains.
  EXPECT_GT(rec.state_steps.back(), 0u);
  EXPECT_GT(rec.state_steps[0], 0u);
}

// Type I only, or a rearrangement (docs/model.md §8), for perturbations: the
// random forces on the grains of the network alone (rattler_forces = false),
// f0 = 1e-4 aP at q = 0 on a packing at rest, each repeat to a tight
// equilibrium: the dynamics gives the network's own static response to the
// change of forces, to 2% (type I only). At f0 = 1e-3 most repeats are
// still type I (within kRearrangedShare of it; the dynamics' overshoot
// makes a few more contacts slip), a repeat may be a rearrangement. The same forces on every grain, rattlers
// included: a rattler has nothing to balance its force, crosses its cage
// and strikes the network, and the response is many times the network's (a
// rearrangement), however small f0.
// method = "hybrid" for perturbation repeats: forces on the network alone are
// carried statically (the same increments as the dynamics gives, to 2%);
// forces on the rattlers are not (they strike the network): those repeats
// are reached dynamically, and judged rearrangements as with "dynamic".
TEST_F(Stages, HybridPerturbationIsTheStaticResponseUnlessRattlersStrike) {
  ASSERT_TRUE(ok_);
  StageSpec spec;
  spec.kind = StageKind::perturb;
  spec.repeats = 2;
  spec.f0 = 1e-4;
  spec.tol.force = 1e-7;
  spec.tol.stress = 1e-7;
  spec.rattler_forces = false;
  auto quiet = at_rest();
  ASSERT_TRUE(quiet);
  const EngineState start = quiet->save();
  const Reference ref = reference(*quiet);
  const auto perturb = [&](StateMethod method, bool rattlers, Recorder& rec) {
    auto sys = std::make_unique<System>(start, contact(), integration());
    spec.method = method;
    spec.rattler_forces = rattlers;
    StageProgress pr;
    EXPECT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
    return sys->steps() - start.steps;
  };
  Recorder dyn, hyb;
  const std::uint64_t dyn_steps = perturb(StateMethod::dynamic, false, dyn);
  const std::uint64_t hyb_steps = perturb(StateMethod::hybrid, false, hyb);
  ASSERT_EQ(hyb.increments.size(), 2u);
  ASSERT_EQ(dyn.increments.size(), 2u);
  std::size_t statically = 0;
  for (const StaticStateInfo& i : hyb.statics) statically += i.hybrid;
  EXPECT_EQ(statically, 2u);
  for (std::size_t k = 0; k < 2; ++k) {
    const double scale = std::max(std::abs(dyn.increments[k].eps1), std::abs(dyn.increments[k].eps2));
    ASSERT_GT(scale, 1e-10) << k;
    EXPECT_NEAR(hyb.increments[k].eps1, dyn.increments[k].eps1, 0.02 * scale) << k;
    EXPECT_NEAR(hyb.increments[k].eps2, dyn.increments[k].eps2, 0.02 * scale) << k;
    EXPECT_EQ(hyb.perturb_types[k].rearranged, 0) << k;
    EXPECT_TRUE(is_equilibrium(hyb.perturbs[k], spec.tol)) << k;
  }
  EXPECT_LT(hyb_steps, dyn_steps / 2);  // (the final relaxation stays dynamic)
  Recorder struck;
  spec.repeats = 1;
  perturb(StateMethod::hybrid, true, struck);
  ASSERT_EQ(struck.perturb_types.size(), 1u);
  EXPECT_EQ(struck.failed_tries, 1u);
  EXPECT_TRUE(is_equilibrium(struck.perturbs[0], spec.tol));
  EXPECT_EQ(struck.perturb_types[0].rearranged, 1);
}

TEST_F(Stages, PerturbationOfTheNetworkIsItsStaticResponseAndRattlersStrikeIt) {
  ASSERT_TRUE(ok_);
  StageSpec spec;
  spec.kind = StageKind::perturb;
  spec.repeats = 3;
  spec.tol.force = 1e-7;
  spec.tol.stress = 1e-7;
  spec.rattler_forces = false;
  // (at rest: the rattlers still moving in the prepared state would strike the network too)
  auto quiet = at_rest();
  ASSERT_TRUE(quiet);
  const EngineState start = quiet->save();
  for (double f0 : {1e-4, 1e-3}) {
    auto sys = std::make_unique<System>(start, contact(), integration());
    const Reference ref = reference(*sys);
    spec.f0 = f0;
    Recorder rec;
    StageProgress pr;
    ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
    ASSERT_EQ(rec.perturb_types.size(), 3u);
    std::size_t type1 = 0;
    for (std::size_t k = 0; k < 3; ++k) {
      const ResponseType& t = rec.perturb_types[k];
      const Strains& d = rec.increments[k];
      ASSERT_TRUE(t.carried) << k;
      const double scale = std::max(std::abs(t.eps_I[0]), std::abs(t.eps_I[1]));
      ASSERT_GT(scale, f0 * 1e-6) << k;  // a response of order f0 / K_N, not noise
      type1 += t.rearranged == 0;
      if (f0 > 1e-4) continue;
      EXPECT_EQ(t.rearranged, 0) << k;
      EXPECT_NEAR(d.eps1, t.eps_I[0], 0.02 * scale) << k;
      EXPECT_NEAR(d.eps2, t.eps_I[1], 0.02 * scale) << k;
    }
    EXPECT_GE(type1, 2u) << f0;
  }

  auto sys = std::make_unique<System>(start, contact(), integration());
  const Reference ref = reference(*sys);
  ASSERT_GT(measure(*sys, 1.0).x0, 0.05);  // the sample has rattlers
  spec.f0 = 1e-4;
  spec.repeats = 1;
  spec.rattler_forces = true;
  Recorder rec;
  StageProgress pr;
  ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
  ASSERT_EQ(rec.perturb_types.size(), 1u);
  const ResponseType& t = rec.perturb_types[0];
  EXPECT_EQ(t.rearranged, 1);
  const double scale = std::max(std::abs(t.eps_I[0]), std::abs(t.eps_I[1]));
  EXPECT_GT(std::max(std::abs(rec.increments[0].eps1), std::abs(rec.increments[0].eps2)), 5.0 * scale);
}

// Cauchy targets: the steps up to each check run in one call, so the stop
// is polled once per check (every 7th poll stops); nominal targets: one step
// per call, polled every step (every 777th poll stops, off any check).
TEST_F(Stages, InterruptedStageContinuesWithTheSameSteps) {
  ASSERT_TRUE(ok_);
  for (const auto& [measure, stop_after] :
       {std::pair{StressMeasure::cauchy, 7}, std::pair{StressMeasure::nominal, 777}}) {
    StageSpec spec;
    spec.kind = StageKind::sic;
    spec.dq = 0.05;
    spec.q_max = 0.1;
    spec.stress_measure = measure;
    auto a = prepared();
    const Reference ref = reference(*a);
    Recorder ra;
    StageProgress pa;
    ASSERT_EQ(run(*a, spec, ref, ra, pa), StageStatus::done);

    auto b = prepared();
    Recorder rb;
    rb.stop_after = static_cast<std::uint64_t>(stop_after);
    StageProgress pb;
    int interruptions = 0;
    std::unique_ptr<System> cur = std::move(b);
    while (run(*cur, spec, ref, rb, pb) == StageStatus::interrupted) {
      ++interruptions;
      cur = std::make_unique<System>(cur->save(), contact(), integration());  // as a restart does
    }
    EXPECT_GT(interruptions, 3);
    ASSERT_EQ(ra.states.size(), rb.states.size());
    EXPECT_EQ(a->steps(), cur->steps());
    for (std::size_t k = 0; k < ra.states.size(); ++k) {
      EXPECT_EQ(ra.states[k].step, rb.states[k].step);
      EXPECT_EQ(ra.states[k].q, rb.states[k].q);
    }
    EXPECT_EQ(a->grains().sx(), cur->grains().sx());
  }
}

// Between walls (docs/model.md §5b): SRC drives the top wall at exactly the prescribed
// rate with the bottom one at rest, and the lateral walls keep sigma_1 = P.
class WallStages : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ContactParams c = contact();
    c.mu = 0.25;
    System sys(make_gas_in_walls(150, 0.2, 12), c, integration());
    PreparationParams pp;
    pp.mu_prep = 0.0;
    pp.mu_test = 0.25;
    ok_ = prepare_isotropic(sys, pp).equilibrium;
    engine_ = std::make_unique<EngineState>(sys.save());
  }
  static void TearDownTestSuite() { engine_.reset(); }
  static bool ok_;
  static std::unique_ptr<EngineState> engine_;
};
bool WallStages::ok_ = false;
std::unique_ptr<EngineState> WallStages::engine_;

TEST_F(WallStages, SrcDrivesTheTopWallAndHoldsTheLateralStress) {
  ASSERT_TRUE(ok_);
  ContactParams c = contact();
  c.mu = 0.25;
  System sys(*engine_, c, integration());
  ASSERT_TRUE(sys.cell().walls);
  const Reference ref{sys.cell().box(0), sys.cell().box(1)};
  const double top0 = sys.cell().wall[kTop].position, bottom0 = sys.cell().wall[kBottom].position;
  StageSpec spec;
  spec.kind = StageKind::src;
  spec.gamma = 1e-4;
  spec.eps2_max = 0.002;
  spec.record_every = 200;
  Recorder rec;
  StageProgress pr;
  const double t0 = sys.time();
  ASSERT_EQ(run_stage(sys, spec, "stage.1", ref, NAN, pr, rec), StageStatus::done);
  EXPECT_EQ(sys.cell().wall[kBottom].position, bottom0);
  const double expected_top = top0 - spec.gamma * ref.l2 * (sys.time() - t0);
  EXPECT_NEAR(sys.cell().wall[kTop].position, expected_top, 1e-10);
  ASSERT_GT(rec.rows.size(), 20u);
  double wall = 0.0, grains = 0.0;
  for (const Measurements& m : rec.rows) {
    wall += m.sigma1_wall;
    grains += m.sigma1;
  }
  wall /= static_cast<double>(rec.rows.size());
  grains /= static_cast<double>(rec.rows.size());
  EXPECT_NEAR(wall, 1.0, 1e-3);
  EXPECT_NEAR(grains, 1.0, 5e-3);
  EXPECT_GT(rec.rows.back().q, 0.05);
  EXPECT_GT(rec.rows.back().wall_contacts, 10u);
}

// docs/model.md §5a: results do not depend on the cell mass within reason. The first
// SIC state (small load: a nearly elastic response) reached with a light and a
// heavy cell has the same strains.
// The static stage between walls (frictionless, as prepared): the stress
// controlled walls are unknowns; every state is an equilibrium at its target
// by the wall stresses, and the first increment gives the SIC strain (to 3%:
// the sample is prepared to the default 1e-4 only).
// A single grain free to spin inside a stable packing (docs/model.md §8): a
// rattler, made small enough to fit the emptiest corner of the box and put
// there touching both frictionless walls with a negligible force (overlaps of
// 1e-9 a), has no contact that can stick: its rotation is held (counted in
// `held`) and the static stage goes on, five increments as the packing
// without it, each within 1% of its strain.
TEST_F(WallStages, GrainSpinningFreelyInACornerDoesNotEndTheStaticRange) {
  ASSERT_TRUE(ok_);
  ContactParams c = contact();
  c.mu = 0.25;
  System host(*engine_, c, integration());
  EngineState st = *engine_;
  const double lx = st.cell.length[0], ly = st.cell.length[1];
  const std::size_t n = st.grains.size();
  const auto x = [&](std::size_t k) { return st.grains.sx()[k] * lx; };
  const auto y = [&](std::size_t k) { return st.grains.sy()[k] * ly; };
  // The largest disk that fits each corner, touching both walls there.
  double best_rho = 0.0, bx = 0.0, by = 0.0;
  int best_sx = 1, best_sy = 1;
  for (const int cx : {kLeft, kRight}) {
    for (const int cy : {kBottom, kTop}) {
      const double wx = st.cell.wall[cx].position, wy = st.cell.wall[cy].position;
      const double sx = cx == kLeft ? 1.0 : -1.0, sy = cy == kBottom ? 1.0 : -1.0;
      const auto fits = [&](double rho) {
        for (std::size_t m = 0; m < n; ++m) {
          const double dx = wx + sx * rho - x(m), dy = wy + sy * rho - y(m);
          if (std::sqrt(dx * dx + dy * dy) < rho + st.grains.radius()[m]) return false;
        }
        return true;
      };
      double lo = 0.0, hi = 1.0;
      for (int it = 0; it < 60; ++it) (fits(0.5 * (lo + hi)) ? lo : hi) = 0.5 * (lo + hi);
      if (lo > best_rho) {
        best_rho = lo;
        bx = wx;
        by = wy;
        best_sx = static_cast<int>(sx);
        best_sy = static_cast<int>(sy);
      }
    }
  }
  ASSERT_GT(best_rho, 0.02);
  const std::vector<std::uint8_t> rattler =
      state_rattlers(host, contact_data(host), wall_contact_data(host));
  std::size_t k = n;
  for (std::size_t m = 0; m < n && k == n; ++m) {
    if (rattler[m]) k = m;
  }
  ASSERT_LT(k, n) << "no rattler";
  const double rho = 0.95 * best_rho, delta = 1e-9;
  st.grains.radius()[k] = rho;
  st.grains.sx()[k] = (bx + best_sx * (rho - delta)) / lx;
  st.grains.sy()[k] = (by + best_sy * (rho - delta)) / ly;
  st.grains.ux()[k] = st.grains.uy()[k] = st.grains.omega()[k] = 0.0;
  st.force_rebuild = true;
  System guest(st, c, integration());
  guest.compute_forces();
  const WallContactData wd = wall_contact_data(guest);
  std::size_t touching = 0;
  for (std::size_t w = 0; w < wd.grain.size(); ++w) touching += wd.grain[w] == k;
  ASSERT_EQ(touching, 2u);  // the two walls, and nothing else
  ASSERT_FALSE(state_rattlers(guest, contact_data(guest), wd)[k]);

  const Reference ref{host.cell().box(0), host.cell().box(1)};
  StageSpec spec;
  spec.kind = StageKind::static_method;
  spec.dq = 0.02;
  spec.q_max = 0.1;
  Recorder rh, rg;
  StageProgress ph, pg;
  ASSERT_EQ(run_stage(host, spec, "stage.1", ref, NAN, ph, rh), StageStatus::done);
  ASSERT_TRUE(ph.range_end.empty()) << ph.range_end;
  ASSERT_EQ(run_stage(guest, spec, "stage.1", ref, NAN, pg, rg), StageStatus::done);
  EXPECT_TRUE(pg.range_end.empty()) << pg.range_end;
  ASSERT_EQ(rg.states.size(), rh.states.size());
  EXPECT_GT(rg.statics[0].step.held, rh.statics[0].step.held);  // its rotation held
  double before_h = 0.0, before_g = 0.0;
  for (std::size_t s = 0; s < rh.states.size(); ++s) {
    const double eh = strains(rh.states[s].l1, rh.states[s].l2, ref).eps2;
    const double eg = strains(rg.states[s].l1, rg.states[s].l2, ref).eps2;
    EXPECT_NEAR(eg - before_g, eh - before_h, 0.01 * std::abs(eh - before_h)) << s;
    before_h = eh;
    before_g = eg;
  }
}

TEST_F(WallStages, StaticStageBetweenWallsMatchesSic) {
  ASSERT_TRUE(ok_);
  ContactParams c = contact();
  c.mu = 0.25;
  System st(*engine_, c, integration());
  const Reference ref{st.cell().box(0), st.cell().box(1)};
  StageSpec spec;
  spec.kind = StageKind::static_method;
  spec.dq = 0.02;
  spec.q_max = 0.1;
  Recorder rs;
  StageProgress ps;
  ASSERT_EQ(run_stage(st, spec, "stage.1", ref, NAN, ps, rs), StageStatus::done);
  ASSERT_TRUE(ps.range_end.empty()) << ps.range_end;
  ASSERT_EQ(rs.states.size(), 5u);
  for (std::size_t k = 0; k < rs.states.size(); ++k) {
    EXPECT_TRUE(is_equilibrium(rs.states[k], spec.tol)) << k << ": " << rs.states[k].fmax << " "
                                                        << rs.states[k].stress_error;
    EXPECT_NEAR(rs.states[k].sigma2_wall / rs.states[k].sigma1_wall - 1.0, rs.targets[k], 1e-4);
  }
  System dyn(*engine_, c, integration());
  StageSpec sic = spec;
  sic.kind = StageKind::sic;
  sic.q_max = 0.02;
  sic.tol.force = sic.tol.torque = sic.tol.stress = 1e-6;
  Recorder rd;
  StageProgress pd;
  ASSERT_EQ(run_stage(dyn, sic, "stage.1", ref, NAN, pd, rd), StageStatus::done);
  ASSERT_EQ(rd.states.size(), 1u);
  const double e_static = strains(rs.states[0].l1, rs.states[0].l2, ref).eps2;
  const double e_sic = strains(rd.states[0].l1, rd.states[0].l2, ref).eps2;
  ASSERT_GT(e_sic, 0.0);
  EXPECT_NEAR(e_static, e_sic, 0.03 * e_sic);  // (1.2% apart on this sample)
}

TEST_F(Stages, EquilibriumStatesDoNotDependOnTheCellMass) {
  ASSERT_TRUE(ok_);
  std::vector<Strains> got;
  for (double factor : {0.003, 0.1}) {
    auto sys = prepared();
    double total = 0.0;
    for (double r : sys->grains().radius()) total += disk_mass(r);
    sys->cell().mass = factor * total;
    const Reference ref = reference(*sys);
    StageSpec spec;
    spec.kind = StageKind::sic;
    spec.dq = 0.05;
    spec.q_max = 0.05;
    Recorder rec;
    StageProgress pr;
    ASSERT_EQ(run(*sys, spec, ref, rec, pr), StageStatus::done);
    ASSERT_EQ(rec.states.size(), 1u);
    got.push_back(strains(rec.states[0].l1, rec.states[0].l2, ref));
  }
  ASSERT_GT(got[0].eps2, 5e-6);  // the load did deform the sample (about 1e-5 at dq = 0.05)
  EXPECT_NEAR(got[1].eps2, got[0].eps2, 0.05 * got[0].eps2);
  EXPECT_NEAR(got[1].eps1, got[0].eps1, 0.05 * got[0].eps2);
}

}  // namespace
}  // namespace grains
