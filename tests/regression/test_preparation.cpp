// Regression tests of the preparation (docs/model.md §7a): isotropic compression of a
// granular gas under a constant pressure reaches mechanical equilibrium (docs/model.md
// §7e) at the prescribed pressure, in the library and through the `grains
// prepare` program, whose written sample is checked again after reloading.
//
// Declared tolerances: the equilibrium tolerances of the run (1e-4 by default);
// phi of a 2D polydisperse packing prepared with mu = 0.15 in [0.80, 0.86]; z in (3, 4).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "common/test_helpers.hpp"
#include "grains/analysis.hpp"
#include "grains/core/error.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/sample.hpp"
#include "grains/system.hpp"
#include "io/hdf5_sample.hpp"

namespace grains {
namespace {
namespace fs = std::filesystem;

using test::slurp;

struct PrepRun {
  PreparationResult result;
  Measurements fresh;  // measure() of the final state, recomputed
  std::size_t records = 0, finals = 0;
  Measurements last_record;
  std::uint64_t steps_before = 0, steps_after = 0;
  double mu_after = -1.0;
  AxisControl control[2];
  double target[2];
};

PrepRun prepare(std::size_t n, std::uint64_t seed, double pressure, const EquilibriumTolerances& tol) {
  ContactParams c;
  const double kappa = 1e4;
  c.kn = kappa * pressure;
  c.kt = c.kn;
  c.mu = 0.15;
  c.zeta = 1.0;
  IntegrationParams ip;
  ip.threads = 1;
  System sys(make_gas(n, 0.2, seed), c, ip);
  PreparationParams pp;
  pp.pressure = pressure;
  pp.mu_prep = 0.15;
  pp.mu_test = 0.5;
  pp.tol = tol;
  pp.max_steps = 2'000'000;
  PrepRun run;
  run.steps_before = sys.steps();
  run.result = prepare_isotropic(sys, pp, [&](const Measurements& m, bool final) {
    ++run.records;
    run.finals += final;
    run.last_record = m;
  });
  run.steps_after = sys.steps();
  run.fresh = measure(sys, pressure);
  run.mu_after = sys.contact().mu;
  for (int a = 0; a < 2; ++a) {
    run.control[a] = sys.cell().control[a];
    run.target[a] = sys.cell().target_stress[a];
  }
  return run;
}

void expect_prepared(const PrepRun& run, double pressure, const EquilibriumTolerances& tol) {
  const Measurements& m = run.result.final;
  ASSERT_TRUE(run.result.equilibrium) << "fmax " << m.fmax << " torque " << m.torque_max
                                      << " stress error " << m.stress_error;
  EXPECT_LT(std::abs(m.p - pressure) / pressure, tol.stress);
  EXPECT_LT(std::abs(m.sigma1 - pressure) / pressure, tol.stress);
  EXPECT_LT(std::abs(m.sigma2 - pressure) / pressure, tol.stress);
  EXPECT_LT(m.stress_error, tol.stress);
  EXPECT_LT(m.fmax, tol.force);
  EXPECT_LT(m.torque_max, tol.torque);
  EXPECT_LT(m.f2, m.fmax + 1e-300);
  EXPECT_GT(m.phi, 0.80);
  EXPECT_LT(m.phi, 0.86);
  EXPECT_GT(m.z, 3.0);
  EXPECT_LT(m.z, 4.0);
  EXPECT_LT(m.x0, 0.25);
  EXPECT_EQ(m.sliding, 0u);  // mu 0.15 -> 0.5 widens the cone: nobody slides
  EXPECT_LT(m.ec, 1e-3);
  // The reported final state is the state left in the system.
  EXPECT_EQ(m.p, run.fresh.p);
  EXPECT_EQ(m.phi, run.fresh.phi);
  EXPECT_EQ(m.fmax, run.fresh.fmax);
  EXPECT_TRUE(is_equilibrium(run.fresh, tol));
  EXPECT_EQ(run.result.steps, run.steps_after - run.steps_before);
  EXPECT_GT(run.result.steps, 1000u);
  EXPECT_EQ(m.step, run.steps_after);
  EXPECT_EQ(run.mu_after, 0.5);
  for (int a = 0; a < 2; ++a) {
    EXPECT_EQ(run.control[a], AxisControl::stress);
    EXPECT_EQ(run.target[a], pressure);
  }
  // Initial record, one every record_every = 2000 steps, and the final one.
  EXPECT_EQ(run.records, 2u + run.result.steps / 2000u);
  EXPECT_EQ(run.finals, 1u);
  EXPECT_EQ(run.last_record.p, m.p);
}

TEST(Preparation, ReachesThePrescribedPressureInEquilibrium) {
  const EquilibriumTolerances tol;
  const PrepRun run = prepare(300, 7, 1.0, tol);
  expect_prepared(run, 1.0, tol);
}

TEST(Preparation, PressureTwoWithStiffnessScaledByKappa) {
  // kn = kappa P: the same dimensionless problem, the stresses twice as large.
  const EquilibriumTolerances tol;
  const PrepRun run2 = prepare(300, 7, 2.0, tol);
  expect_prepared(run2, 2.0, tol);
  const PrepRun run1 = prepare(300, 7, 1.0, tol);
  // In reduced units the two runs differ only by rounding; phi of the two
  // equilibrium states agrees to well within the sample-to-sample scatter.
  EXPECT_NEAR(run2.result.final.phi, run1.result.final.phi, 0.01);
}

TEST(Preparation, TighterTolerancesAreMet) {
  EquilibriumTolerances tol;
  tol.force = tol.torque = tol.stress = 1e-5;
  const PrepRun run = prepare(200, 3, 1.0, tol);
  expect_prepared(run, 1.0, tol);
}

TEST(Preparation, LowerTestFrictionRestoresEquilibrium) {
  // mu_test < mu_prep: contacts beyond the narrower cone slide, the compression
  // goes on until equilibrium holds with mu_test (preparation.hpp).
  ContactParams c;
  c.kn = c.kt = 1e4;
  IntegrationParams ip;
  ip.threads = 1;
  System sys(make_gas(200, 0.2, 8), c, ip);
  PreparationParams pp;
  pp.mu_prep = 0.4;
  pp.mu_test = 0.05;
  const PreparationResult r = prepare_isotropic(sys, pp);
  ASSERT_TRUE(r.equilibrium);
  EXPECT_EQ(sys.contact().mu, 0.05);
  const Measurements m = measure(sys);
  EXPECT_TRUE(is_equilibrium(m, pp.tol));
  EXPECT_LT(std::abs(m.p - 1.0), 1e-4);
  const ContactData cd = contact_data(sys);
  ASSERT_GT(cd.i.size(), 200u);
  for (std::size_t k = 0; k < cd.i.size(); ++k) {
    EXPECT_LE(std::abs(cd.ft[k]), 0.05 * cd.fn_el[k] * (1.0 + 1e-12));
  }
}

// preparation.zeta: the compression runs with zeta_prep, the test's zeta is
// set with mu_test. Prepared at zeta_prep = 1 for tests at zeta = 0, the
// sample is the bits of a preparation at zeta = 1 throughout (mu_test >
// mu_prep: it ends at the first equilibrium), and the system leaves it with
// the pairs' damping 0; prepared at zeta = 0.5 it is another sample.
TEST(Preparation, OwnDampingThenTheTestsDamping) {
  IntegrationParams ip;
  ip.threads = 1;
  const SampleState gas = make_gas(150, 0.2, 5);
  const auto run = [&](double zeta_system, double zeta_prep, double zeta_test) {
    ContactParams c;
    c.kn = c.kt = 1e4;
    c.zeta = zeta_system;
    auto sys = std::make_unique<System>(gas, c, ip);
    PreparationParams pp;
    pp.mu_prep = 0.15;
    pp.mu_test = 0.5;
    pp.zeta_prep = zeta_prep;
    pp.zeta_test = zeta_test;
    pp.max_steps = 3'000'000;
    EXPECT_TRUE(prepare_isotropic(*sys, pp).equilibrium);
    return sys;
  };
  const auto damped = run(1.0, 1.0, 1.0);
  const auto split = run(0.0, 1.0, 0.0);
  EXPECT_EQ(split->grains().sx(), damped->grains().sx());
  EXPECT_EQ(split->grains().uy(), damped->grains().uy());
  EXPECT_EQ(split->steps(), damped->steps());
  EXPECT_EQ(split->contact().zeta, 0.0);
  EXPECT_EQ(damped->contact().zeta, 1.0);
  ASSERT_GT(split->pairs().size(), 150u);
  for (std::size_t p = 0; p < split->pairs().size(); ++p) EXPECT_EQ(split->pair_damping(p), 0.0);
  double damp_sum = 0.0;
  for (std::size_t p = 0; p < damped->pairs().size(); ++p) damp_sum += damped->pair_damping(p);
  EXPECT_GT(damp_sum, 0.0);
  const auto half = run(1.0, 0.5, 1.0);
  EXPECT_NE(half->steps(), damped->steps());
  EXPECT_NE(half->grains().sx(), damped->grains().sx());
  EXPECT_EQ(half->contact().zeta, 1.0);
}

// preparation.tilt: the rectangle ("fixed") keeps the residual shear stress
// the compression froze in (of order 10^-2 P for a few hundred disks); with
// the tilt stress controlled (the default "auto" in a periodic cell)
// sigma_12 is brought within tol_stress of 0 (and the criterion asks it),
// the cell ending sheared. Between walls only the rectangle ("auto" gives it).
TEST(Preparation, StressControlledTiltHoldsSigma12AtZero) {
  IntegrationParams ip;
  ip.threads = 1;
  ContactParams c;
  c.kn = c.kt = 1e4;
  PreparationParams pp;
  pp.max_steps = 3'000'000;
  pp.tilt = TiltControl::fixed;
  System fixed(make_gas(300, 0.2, 4), c, ip);
  ASSERT_TRUE(prepare_isotropic(fixed, pp).equilibrium);
  const double residual = std::abs(measure(fixed).sigma12);
  EXPECT_GT(residual, 1e-3);
  EXPECT_EQ(fixed.cell().tilt, 0.0);
  pp.tilt = TiltControl::automatic;  // the default: stress in a periodic cell
  System held(make_gas(300, 0.2, 4), c, ip);
  const PreparationResult r = prepare_isotropic(held, pp);
  ASSERT_TRUE(r.equilibrium);
  EXPECT_LT(std::abs(r.final.sigma12), pp.tol.stress);
  EXPECT_NE(held.cell().tilt, 0.0);
  EXPECT_EQ(held.cell().tilt_control, AxisControl::stress);
  System walled(make_gas_in_walls(100, 0.2, 4), c, ip);
  set_tilt_control(walled, TiltControl::automatic, "preparation.tilt");  // auto between walls: fixed
  EXPECT_EQ(walled.cell().tilt_control, AxisControl::strain);
  pp.tilt = TiltControl::stress;
  try {
    prepare_isotropic(walled, pp);
    ADD_FAILURE() << "a walled box prepared with a stress-controlled tilt";
  } catch (const ParameterError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("preparation.tilt = \"stress\": must be", 0), 0u) << e.what();
  }
}

// Stopped every 7th poll and rebuilt from save() each time, as a resumed run
// does: the same records, steps and final bits as without stops (with the
// switch to a lower mu_test on the way, so that some stops fall after it).
TEST(Preparation, StoppedAndResumedEndsWithTheSameBits) {
  ContactParams c;
  c.kn = c.kt = 1e4;
  IntegrationParams ip;
  ip.threads = 2;
  PreparationParams pp;
  pp.mu_prep = 0.4;
  pp.mu_test = 0.05;
  pp.record_every = 600;
  const SampleState gas = make_gas(200, 0.2, 8);
  System a(gas, c, ip);
  std::vector<Measurements> ra;
  const PreparationResult r = prepare_isotropic(
      a, pp, [&](const Measurements& m, bool) { ra.push_back(m); });
  ASSERT_TRUE(r.equilibrium);

  auto b = std::make_unique<System>(gas, c, ip);
  std::vector<Measurements> rb;
  PreparationProgress progress;
  int polls = 0, stops = 0;
  bool stopped_after_switch = false;
  PreparationResult q;
  for (;;) {
    q = prepare_isotropic(*b, pp, [&](const Measurements& m, bool) { rb.push_back(m); }, progress,
                          [&] { return ++polls % 7 == 0; });
    if (!q.interrupted) break;
    ++stops;
    stopped_after_switch = stopped_after_switch || progress.test_mu;
    EXPECT_EQ(q.steps, progress.steps);
    b = std::make_unique<System>(b->save(), c, ip);
  }
  EXPECT_GT(stops, 3);
  EXPECT_TRUE(stopped_after_switch);
  EXPECT_TRUE(q.equilibrium);
  EXPECT_EQ(q.steps, r.steps);
  ASSERT_EQ(rb.size(), ra.size());
  for (std::size_t k = 0; k < ra.size(); ++k) {
    EXPECT_EQ(ra[k].step, rb[k].step);
    EXPECT_EQ(ra[k].p, rb[k].p);
  }
  EXPECT_EQ(a.grains().sx(), b->grains().sx());
  EXPECT_EQ(a.grains().omega(), b->grains().omega());
  EXPECT_EQ(b->contact().mu, 0.05);
}

TEST(Preparation, MaxStepsRunOutWithoutEquilibrium) {
  ContactParams c;
  IntegrationParams ip;
  ip.threads = 1;
  System sys(make_gas(100, 0.2, 1), c, ip);
  PreparationParams pp;
  pp.max_steps = 500;
  const PreparationResult r = prepare_isotropic(sys, pp);
  EXPECT_FALSE(r.equilibrium);
  EXPECT_EQ(r.steps, 500u);
  EXPECT_EQ(sys.contact().mu, 0.5);  // mu_test is set at the end in any case
  EXPECT_LT(r.final.phi, 0.5);        // still a gas
}

TEST(Preparation, InvalidParametersNameTheKey) {
  ContactParams c;
  IntegrationParams ip;
  ip.threads = 1;
  System sys(make_gas(50, 0.2, 1), c, ip);
  PreparationParams pp;
  pp.pressure = -1.0;
  try {
    prepare_isotropic(sys, pp);
    FAIL() << "no exception";
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("preparation.pressure"), std::string::npos) << e.what();
  }
  pp = PreparationParams{};
  pp.tol.force = 0.0;
  EXPECT_THROW(prepare_isotropic(sys, pp), ParameterError);
}

// --- the prepared sample written by `grains prepare` ---

// The number after "key": in a flat JSON object (NaN if absent).
double json_number(const std::string& json, const std::string& key) {
  const std::string pat = "\"" + key + "\":";
  const auto pos = json.find(pat);
  if (pos == std::string::npos) return std::nan("");
  return std::strtod(json.c_str() + pos + pat.size(), nullptr);
}

double attr_double(const io::Attributes& a, const std::string& key) {
  const auto it = a.find(key);
  if (it == a.end()) {
    ADD_FAILURE() << "attribute " << key << " missing";
    return std::nan("");
  }
  if (const double* d = std::get_if<double>(&it->second)) return *d;
  if (const auto* i = std::get_if<std::int64_t>(&it->second)) return static_cast<double>(*i);
  ADD_FAILURE() << "attribute " << key << " is a string";
  return std::nan("");
}

std::string attr_string(const io::Attributes& a, const std::string& key) {
  const auto it = a.find(key);
  if (it == a.end() || !std::holds_alternative<std::string>(it->second)) {
    ADD_FAILURE() << "string attribute " << key << " missing";
    return "";
  }
  return std::get<std::string>(it->second);
}

class PreparedFile : public ::testing::Test {
 protected:
  test::CommandResult run_prepare(const std::string& study_text, const std::string& out) {
    test::write_file(dir_ / "study.toml", study_text);
    return test::run_grains(dir_, "prepare study.toml --out " + test::shell_quote(out) + " --quiet");
  }
  const test::TempDir tmp_{"prep"};
  const fs::path dir_ = tmp_.path();
};

TEST_F(PreparedFile, ReloadedSampleIsInEquilibriumAtThePressureOfItsAttributes) {
  // P = 2 so that a reader forgetting K_N = kappa P would see a stress error of 1.
  const std::string study =
      "[sample]\nn = 200\nseed = 4\n"
      "[contact]\nkappa = 5000\nkt_ratio = 0.5\nmu = 0.4\nzeta = 0.7\nlever_arm = \"contact_point\"\n"
      "[integration]\nthreads = 1\n"
      "[preparation]\npressure = 2.0\nmu = 0.15\n";
  const test::CommandResult prepared = run_prepare(study, "out");
  ASSERT_EQ(prepared.code, 0) << prepared.err;
  const io::SampleFile f = io::read_sample_h5(dir_ / "out" / "sample.h5");
  const double pressure = attr_double(f.attributes, "pressure");
  EXPECT_EQ(pressure, 2.0);
  EXPECT_EQ(attr_double(f.attributes, "kappa"), 5000.0);
  EXPECT_EQ(attr_double(f.attributes, "mu"), 0.4);
  ContactParams c;
  c.kn = attr_double(f.attributes, "kappa") * pressure;
  c.kt = attr_double(f.attributes, "kt_ratio") * c.kn;
  c.mu = attr_double(f.attributes, "mu");
  c.zeta = attr_double(f.attributes, "zeta");
  c.lever_arm = parse_name<LeverArm>(attr_string(f.attributes, "lever_arm"), "lever_arm");
  EXPECT_EQ(c.lever_arm, LeverArm::contact_point);
  IntegrationParams ip;
  ip.threads = 1;
  ASSERT_EQ(f.state.size(), 200u);
  EXPECT_GT(f.state.contact_i.size(), 200u);  // the tangential histories travel
  System sys(f.state, c, ip);
  for (int a = 0; a < 2; ++a) {
    sys.cell().control[a] = AxisControl::stress;
    sys.cell().target_stress[a] = pressure;
  }
  sys.compute_forces();
  const Measurements m = measure(sys, pressure);
  EXPECT_LT(m.fmax, 1e-4);
  EXPECT_LT(m.torque_max, 1e-4);
  EXPECT_LT(m.stress_error, 1e-4);
  EXPECT_NEAR(m.p, pressure, 1e-4 * pressure);
  EXPECT_EQ(m.sliding, 0u);

  const std::string summary = slurp(dir_ / "out" / "summary.json");
  EXPECT_NEAR(json_number(summary, "phi"), m.phi, 1e-9);
  EXPECT_NEAR(json_number(summary, "z"), m.z, 1e-9);
  EXPECT_NEAR(json_number(summary, "x0"), m.x0, 1e-9);
  EXPECT_NEAR(json_number(summary, "pressure"), m.p, 1e-9);
  EXPECT_EQ(json_number(summary, "n"), 200.0);
  EXPECT_NE(summary.find("\"equilibrium\": true"), std::string::npos) << summary;
  EXPECT_GT(m.phi, 0.80);
  EXPECT_LT(m.phi, 0.86);
}

}  // namespace
}  // namespace grains
