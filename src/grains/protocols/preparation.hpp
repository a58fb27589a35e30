// Isotropic compression of a granular gas under a constant pressure (docs/model.md §7a).
//
// Both sides of the cell are stress controlled at sigma^ext = P; the friction
// coefficient is mu_prep and the damping zeta_prep until the equilibrium
// criterion (docs/model.md §7e) holds, then the test values mu and zeta replace them. If mu < mu_prep some contacts leave the Coulomb
// cone, so the compression goes on with mu until equilibrium holds again.
#pragma once
#include <cstdint>
#include <functional>

#include "grains/analysis.hpp"
#include "grains/params.hpp"

namespace grains {

class System;

// The study file's [preparation] (io/config.cpp binds its keys here; mu is
// mu_prep, the tolerances tol_force, tol_torque, tol_stress).
struct PreparationParams {
  double pressure = 1.0;   // P
  double mu_prep = 0.15;   // friction during the compression
  double mu_test = ContactParams{}.mu;  // friction set at the end: the study's contact.mu
  // Normal damping during the compression, and the one set with mu_test (the
  // study's contact.zeta).
  double zeta_prep = ContactParams{}.zeta;
  double zeta_test = ContactParams{}.zeta;
  EquilibriumTolerances tol;
  TiltControl tilt = TiltControl::automatic;  // the cell's tilt: sigma_12 = 0 where periodic
  std::uint64_t max_steps = 20'000'000;
  std::uint64_t check_every = 200;   // steps between equilibrium checks
  std::uint64_t record_every = 2000; // steps between recorded measurements
  static constexpr RealRange kPressure = open_closed(0.0, 1e6);
  static constexpr RealRange kMu = ContactParams::kMu;  // mu_prep and mu_test
  static constexpr RealRange kZeta = ContactParams::kZeta;  // zeta_prep and zeta_test
  static constexpr IntRange kMaxSteps{1, 1'000'000'000'000};
  static constexpr IntRange kEvery{1, 1'000'000'000};  // check_every, record_every
  void validate() const;
  bool operator==(const PreparationParams&) const = default;
};

struct PreparationResult {
  bool equilibrium = false;
  bool interrupted = false;  // stopped on request (resumable), not finished
  std::uint64_t steps = 0;   // steps taken by this protocol
  Measurements final;        // (not set when interrupted)
};

// What a preparation has done so far: with the System's saved state, all a
// resumed preparation needs to go on as if never stopped.
struct PreparationProgress {
  bool started = false;     // controls and mu_prep set, first record made
  std::uint64_t steps = 0;  // steps made
  bool test_mu = false;     // mu_test and zeta_test in force (after the first equilibrium)
  bool operator==(const PreparationProgress&) const = default;
};

// Called with every recorded measurement (and the final one); the flag says
// whether it is the final state.
using RecordObserver = std::function<void(const Measurements&, bool final)>;

// Runs the compression on sys. Throws SimulationError with a diagnosis if the
// system goes unstable; returns equilibrium = false if max_steps ran out.
PreparationResult prepare_isotropic(System& sys, const PreparationParams& params,
                                    const RecordObserver& on_record = {});

// The same, resumable: starts from progress (a fresh one: the beginning) and
// keeps it current. stop is called between steps after every check or
// record, once the measurement is recorded; when it returns true the
// preparation returns with interrupted = true, and calling this again with
// the System (or one rebuilt from its save()) and the progress continues
// exactly where it stopped.
PreparationResult prepare_isotropic(System& sys, const PreparationParams& params,
                                    const RecordObserver& on_record, PreparationProgress& progress,
                                    const std::function<bool()>& stop);

// The tilt of sys's cell fixed (at rest) or stress controlled at sigma_12 =
// 0, or automatic (stress where periodic, fixed between walls); key names the
// parameter in the message refusing "stress" for a walled box.
void set_tilt_control(System& sys, TiltControl control, const std::string& key);

// Text describing the step flags raised (empty if none).
std::string describe_flags(unsigned flags);

// Throws SimulationError naming the problem and the state if sys raised flags.
void check_stable(const System& sys);

}  // namespace grains
