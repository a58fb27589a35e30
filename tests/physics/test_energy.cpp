// Energy conservation of velocity Verlet (docs/model.md §4) for zeta = 0, mu = 0 in a
// dense periodic packing in a fixed cell:
//   E = sum_i (m_i u_i^2 / 2 + I_i omega_i^2 / 2) + sum_c kn h_c^2 / 2.
// The scheme is symplectic: E shows no secular drift, and its bounded
// fluctuation about E_0 scales as dt^2. The packing is a prepared isotropic
// state at P = 1 (kappa = 1e4) with small random velocities added, so that
// contacts open and close only rarely (each such event is a kink of the force
// law, smaller than the dt^2 fluctuation at this amplitude).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "grains/protocols/preparation.hpp"
#include "physics_helpers.hpp"

namespace grains {
namespace {

class EnergyConservation : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    SampleState gas = make_gas(300, 0.2, 17);
    IntegrationParams ip;
    ip.threads = 1;
    System sys(gas, test::contact_params(1e4, 1e4, 0.0, 0.7), ip);
    PreparationParams pp;
    pp.mu_prep = 0.0;
    pp.mu_test = 0.0;
    pp.tol.force = pp.tol.torque = pp.tol.stress = 1e-3;
    const PreparationResult res = prepare_isotropic(sys, pp);
    prepared_ok_ = res.equilibrium;
    packing_ = std::make_unique<SampleState>(sys.export_state());
  }
  static void TearDownTestSuite() { packing_.reset(); }

  // The packing in a fixed cell with zeta = 0, mu = 0 and random velocities of
  // amplitude amp sqrt(P/m) (and spins of amp sqrt(P/m)/R).
  static std::unique_ptr<System> make_system(double dt_factor, double amp) {
    SampleState s = *packing_;
    s.vlx = s.vly = s.vtilt = 0.0;  // a fixed cell (the preparation held sigma_12 = 0)
    Random rng(99);
    for (std::size_t k = 0; k < s.size(); ++k) {
      s.vx[k] = amp * rng.uniform(-1.0, 1.0);
      s.vy[k] = amp * rng.uniform(-1.0, 1.0);
      s.omega[k] = amp * rng.uniform(-1.0, 1.0) / s.radius[k];
    }
    IntegrationParams ip;
    ip.threads = 1;
    ip.dt_factor = dt_factor;
    auto sys = std::make_unique<System>(s, test::contact_params(1e4, 1e4, 0.0, 0.0), ip);
    for (int a = 0; a < 2; ++a) {
      sys->cell().control[a] = AxisControl::strain;
      sys->cell().velocity[a] = 0.0;
    }
    sys->compute_forces();
    return sys;
  }

  static double energy(const System& sys) {
    return test::kinetic_energy(sys) + test::elastic_energy(sys);
  }

  static bool prepared_ok_;
  static std::unique_ptr<SampleState> packing_;
};

bool EnergyConservation::prepared_ok_ = false;
std::unique_ptr<SampleState> EnergyConservation::packing_;

constexpr double kAmp = 1e-3;

std::string sci(double v) {
  std::ostringstream s;
  s << std::scientific << std::setprecision(3) << v;
  return s.str();
}

TEST_F(EnergyConservation, PackingIsDense) {
  ASSERT_TRUE(prepared_ok_);
  auto sys = make_system(0.02, 0.0);
  const Measurements m = measure(*sys);
  EXPECT_GT(m.phi, 0.8);
  EXPECT_NEAR(m.p, 1.0, 2e-3);
  EXPECT_GT(m.contacts, 300u);
}

// 1e5 steps at the default dt: the mean energy of the last 10% equals that of
// the first 10% to 1e-6 E_0.
TEST_F(EnergyConservation, NoDriftOver1e5Steps) {
  ASSERT_TRUE(prepared_ok_);
  auto sys = make_system(0.02, kAmp);
  const double e0 = energy(*sys);
  const std::uint64_t n = 100000, tenth = n / 10, every = 10;
  double first = 0.0, last = 0.0, max_dev = 0.0;
  std::uint64_t nf = 0, nl = 0;
  const std::size_t contacts0 = contact_data(*sys).h.size();
  std::size_t changes = 0, contacts = contacts0;
  for (std::uint64_t k = 1; k <= n; ++k) {
    sys->step();
    if (k % every != 0) continue;
    const double e = energy(*sys);
    max_dev = std::max(max_dev, std::abs(e - e0));
    if (k <= tenth) {
      first += e;
      ++nf;
    } else if (k > n - tenth) {
      last += e;
      ++nl;
    }
    const std::size_t c = contact_data(*sys).h.size();
    changes += c != contacts;
    contacts = c;
  }
  EXPECT_EQ(sys->flags(), 0u);
  first /= static_cast<double>(nf);
  last /= static_cast<double>(nl);
  EXPECT_LT(std::abs(last - first) / e0, 1e-6)
      << "first " << first << " last " << last << " E0 " << e0 << " max dev " << max_dev / e0;
  EXPECT_GT(max_dev, 0.0);
  // The test exercises contact changes (rarely) and genuine motion.
  EXPECT_GT(changes, 0u);
  RecordProperty("relative_drift", sci(std::abs(last - first) / e0));
  RecordProperty("max_fluctuation", sci(max_dev / e0));
  RecordProperty("samples_with_contact_change", std::to_string(changes));
}

// max |E - E_0| / E_0 over the same physical time at dt and dt/2: ratio ~ 4.
TEST_F(EnergyConservation, FluctuationScalesAsDtSquared) {
  ASSERT_TRUE(prepared_ok_);
  double dev[2] = {0.0, 0.0};
  const double factors[2] = {0.02, 0.01};
  const std::uint64_t n = 10000;
  for (int f = 0; f < 2; ++f) {
    auto sys = make_system(factors[f], kAmp);
    const double e0 = energy(*sys);
    const std::uint64_t steps = n << f;
    for (std::uint64_t k = 1; k <= steps; ++k) {
      sys->step();
      dev[f] = std::max(dev[f], std::abs(energy(*sys) - e0) / e0);
    }
    EXPECT_EQ(sys->flags(), 0u);
  }
  const double ratio = dev[0] / dev[1];
  EXPECT_GE(ratio, 3.0) << "dt " << dev[0] << " dt/2 " << dev[1];
  EXPECT_LE(ratio, 5.0) << "dt " << dev[0] << " dt/2 " << dev[1];
  RecordProperty("fluctuation_dt", sci(dev[0]));
  RecordProperty("fluctuation_dt_half", sci(dev[1]));
}

}  // namespace
}  // namespace grains
