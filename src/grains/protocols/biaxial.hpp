// Biaxial tests on a prepared sample (docs/model.md §7b-7d): strain rate controlled
// compression (SRC) with optional creep episodes, stress increment controlled
// compression and unloading (SIC), creep, and random-force perturbations.
//
// Axis 0 is the lateral direction "1", axis 1 the axial direction "2".
// Strains (docs/model.md §6) are relative to a Reference, the cell at the start of the
// first biaxial stage: eps_a = 1 - L_a / L_a^0, eps_v = 1 - A / A^0.
//
// A stage is a resumable state machine: run_stage() advances it step by step
// and returns either when it is done or, right after a completed step, when the
// observer asks it to stop. Everything a stage needs to go on is in its
// StageProgress (plain data), so a driver can checkpoint the System and the
// progress at that point and later continue with identical results.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "grains/analysis.hpp"
#include "grains/params.hpp"
#include "grains/static/increment.hpp"

namespace grains {

class System;

enum class StageKind { src, sic, creep, perturb, static_method, shear };
template <>
struct EnumNames<StageKind> {
  static constexpr std::array<std::pair<StageKind, std::string_view>, 6> values{
      {{StageKind::src, "src"},
       {StageKind::sic, "sic"},
       {StageKind::creep, "creep"},
       {StageKind::perturb, "perturb"},
       {StageKind::static_method, "static"},
       {StageKind::shear, "shear"}}};
};
inline const char* to_string(StageKind k) { return to_name(k).data(); }

// Control of the stresses in SIC (docs/model.md §7c): Cauchy (force / current face
// length) or nominal (force / face length of the reference state).
enum class StressMeasure { cauchy, nominal };
template <>
struct EnumNames<StressMeasure> {
  static constexpr std::array<std::pair<StressMeasure, std::string_view>, 2> values{
      {{StressMeasure::cauchy, "cauchy"}, {StressMeasure::nominal, "nominal"}}};
};
inline const char* to_string(StressMeasure m) { return to_name(m).data(); }

// Status changes of the static method within one increment: iterated over
// the whole increment, or cut at each change and followed part by part.
enum class StatusChanges { iterate, events };
template <>
struct EnumNames<StatusChanges> {
  static constexpr std::array<std::pair<StatusChanges, std::string_view>, 2> values{
      {{StatusChanges::events, "events"}, {StatusChanges::iterate, "iterate"}}};
};

// How a SIC state (and a perturbation repeat) is reached (docs/model.md §7c):
// dynamic, by the equations of motion from the state before; hybrid, by a
// static load step on the state's contact network first, kept if its
// statuses settle and the state it reaches passes the equilibrium criterion
// after at most a short dynamic polish that strains it by less than half the
// static strain; otherwise the state before is restored and reached
// dynamically as with dynamic.
enum class StateMethod { dynamic, hybrid };
template <>
struct EnumNames<StateMethod> {
  static constexpr std::array<std::pair<StateMethod, std::string_view>, 2> values{
      {{StateMethod::dynamic, "dynamic"}, {StateMethod::hybrid, "hybrid"}}};
};

// How a stage controls axis 1 (lateral): stress, sigma_1 = P (src, sic,
// static; creep and perturb hold the stress it has, as axis 2's); fixed,
// L_1 at rest (oedometric tests); rate (src only), L_1 driven at
// L_1' = -gamma1 L_1^0 / tau (a strain-controlled axis: gamma1 < 0
// extends it, gamma1 = -gamma keeps the area to first order).
enum class LateralControl { stress, fixed, rate };
template <>
struct EnumNames<LateralControl> {
  static constexpr std::array<std::pair<LateralControl, std::string_view>, 3> values{
      {{LateralControl::stress, "stress"}, {LateralControl::fixed, "fixed"}, {LateralControl::rate, "rate"}}};
};

struct Reference {
  double l1 = 1.0, l2 = 1.0;  // L_1^0, L_2^0
  double tilt = 0.0;          // the cell's shear displacement T + remapped tilt at the start
  bool operator==(const Reference&) const = default;
};

// The engineering shear strain of the cell since the reference: the change
// of its shear displacement (tilt, remaps included) over L_2^0.
double shear_strain(const Measurements& m, const Reference& ref);
// mu_eff = -sigma_12 / sigma_22 (positive for a forward shear; NaN at sigma_22 = 0).
double effective_friction(const Measurements& m);

struct Strains {
  double eps1 = 0.0, eps2 = 0.0, epsv = 0.0;
};
Strains strains(double l1, double l2, const Reference& ref);

// One [[stage]] of a study (io/config.cpp binds its keys here; tol_force,
// tol_torque, tol_stress are tol). Which fields a kind reads is in the key
// table's kinds column (docs/config.md).
struct StageSpec {
  StageKind kind = StageKind::src;
  // P: sigma_1 held at P; force unit aP. Not a stage key: the study's
  // preparation.pressure (set by io::stage_spec).
  double pressure = 1.0;
  std::uint64_t record_every = 1000;  // steps between series rows (all kinds)
  std::uint64_t check_every = 100;    // steps between equilibrium checks
  // States (SIC steps, creep episodes, perturbation repeats) that are not in
  // equilibrium after this many steps stop the stage with a diagnosis.
  std::uint64_t max_steps_per_state = 10'000'000;
  EquilibriumTolerances tol;
  LateralControl lateral = LateralControl::stress;  // axis 1 (all kinds; rate: src)
  // The cell's tilt during the stage (not shear: it drives the tilt), set at
  // the stage's start: fixed, or sigma_12 held at 0 (automatic: where periodic).
  TiltControl tilt = TiltControl::automatic;
  // src
  double gamma = 1e-3;                // |d eps_2/dt| in units of 1/tau, tau = sqrt(m/P)
  // The end of the stage: eps_2 grows to it (compression) or, below the
  // stage's starting eps_2, decreases to it (extension: axis 2 unloaded at
  // the same rate, creep_at and snapshot_at met from the largest down).
  double eps2_max = 0.03;
  double gamma1 = 0.0;                // lateral = rate: d eps_1/dt in units of 1/tau
  // shear (simple shear, docs/model.md §7f): sigma_22 = P, axis 1 by
  // lateral, the tilt driven at T' = +-shear_rate L_2^0 / tau until the
  // shear strain reaches gamma_max (below the stage's starting strain: in
  // reverse).
  double shear_rate = 1e-3;
  double gamma_max = 0.5;
  std::vector<double> creep_at;       // eps_2 values where a creep episode starts
  bool resume_after_creep = true;
  std::vector<double> snapshot_at;    // eps_2 values of snapshots
  // sic
  double dq = 0.01;                   // negative: unloading
  double q_max = 0.5;                 // last target of a loading stage (dq > 0)
  double q_min = 0.0;                 // last target of an unloading stage (dq < 0)
  StressMeasure stress_measure = StressMeasure::cauchy;
  StateMethod method = StateMethod::dynamic;  // sic, perturb
  // A SIC state or a creep episode whose strain increment exceeds this is
  // flowing: the sample fails under that load, and the stage ends with
  // progress.no_equilibrium set (for creep: the regime of creep that goes on).
  double max_strain_per_state = 0.05;
  std::uint64_t snapshot_every = 0;   // states (sic) or repeats (perturb); 0: none
  // sic: after every state reached by a rearrangement (StrainTypes::rearranged),
  // the static method restarted from it, on a copy of the state, until its
  // stability range ends (or q_max): the stability interval of that
  // intermediate configuration (docs/model.md §8). The SIC goes on from the
  // state itself, unchanged.
  bool static_restarts = false;
  // Only after a rearrangement whose excess (StrainTypes::excess) is at least
  // this: 1, the state strained at least twice as much as its network gives.
  double restart_threshold = 1.0;
  static constexpr RealRange kRestartThreshold = closed(0.0, 1e6);
  // static (docs/model.md §8; uses dq, q_max/q_min, snapshot_every, tol):
  // status iterations allowed per part, parts (status changes) per
  // increment, how status changes are followed, and whether the loss of
  // positive definiteness of the symmetric part ends the range
  int max_status_iterations = 20;
  int max_events = 500;
  StatusChanges status_changes = StatusChanges::iterate;
  bool require_positive = false;
  // perturb
  double f0 = 2.5e-3;                 // force components uniform in [-f0, f0] aP
  std::uint64_t repeats = 10;
  std::uint64_t seed = 1;
  // Random forces on the rattlers too (every grain, model.md §7d); false: only
  // on the grains of the network at the repeat's start. A force on a rattler
  // has nothing to balance it: the rattler crosses its cage and strikes the
  // network, which the network's own response does not include.
  bool rattler_forces = true;

  // The last target q of a SIC or static staircase.
  double q_end() const { return dq > 0 ? q_max : q_min; }

  static constexpr IntRange kEvery{1, 1'000'000'000};  // record_every, check_every
  static constexpr IntRange kMaxStepsPerState{1, 1'000'000'000'000};
  static constexpr RealRange kGamma = open_closed(0.0, 1.0);
  static constexpr RealRange kGamma1 = closed(-1.0, 1.0);
  static constexpr RealRange kShearRate = open_closed(0.0, 1.0);
  static constexpr RealRange kShearStrain = open(-1e3, 1e3);
  static constexpr RealRange kStrain = open(-1.0, 1.0);  // eps2_max, creep_at, snapshot_at
  static constexpr RealRange kDq = closed(-1.0, 1.0);    // and nonzero
  static constexpr RealRange kQ = open_closed(-1.0, 100.0);  // q_max, q_min
  static constexpr RealRange kMaxStrainPerState = open_closed(0.0, 1.0);
  static constexpr IntRange kSnapshotEvery{0, 1'000'000'000'000};
  static constexpr IntRange kMaxStatusIterations{1, 10000};
  static constexpr IntRange kMaxEvents{1, 1000000};
  static constexpr RealRange kF0 = closed(0.0, 1.0);
  static constexpr IntRange kRepeats{1, 1'000'000'000};
  static constexpr IntRange kSeed = at_least(0);

  // Every field the kind reads, in range; name: "stage.2" for messages.
  void validate(const std::string& name) const;
  bool operator==(const StageSpec&) const = default;
};

// Everything a stage needs to continue after an interruption.
struct StageProgress {
  bool started = false;
  bool done = false;
  std::uint64_t steps = 0;        // steps of this stage
  std::uint64_t state = 0;        // SIC states / perturbation repeats completed
  std::uint64_t state_steps = 0;  // steps spent on the current state or episode
  bool in_state = false;          // searching the equilibrium of a state / episode
  std::uint64_t episode = 0;      // creep episodes started
  std::uint64_t next_creep = 0;   // index into creep_at
  std::uint64_t next_snapshot = 0;
  double q_start = 0.0;           // SIC: q of state 0 (in the chosen measure)
  double q_target = 0.0;          // SIC: current target
  double hold[2] = {0.0, 0.0};    // held stresses (creep, perturb), Cauchy
  double episode_t0 = 0.0;        // time at the start of the creep episode
  double eps_stage[3] = {0, 0, 0};  // strains at the stage start (perturb)
  double eps_state[3] = {0, 0, 0};  // strains at the start of the repeat
  bool relaxing = false;          // perturb: forces removed, final equilibrium
  // SIC: a state missed equilibrium within max_steps_per_state or flowed;
  // creep: an episode flowed (strained by more than max_strain_per_state).
  // The end of the sample's stability range under stress control (the stage
  // ended there).
  bool no_equilibrium = false;
  // static: the end of the stability range, its reason, the last increment's |Δeps_2|
  std::string range_end;
  double last_deps2 = 0.0;
  // SIC and static: the type I / type II split of the strains (docs/model.md
  // §8). type1_next: the current network's static response (d eps_1, d eps_2,
  // d eps_v) to the increment under way, type1_ok whether it carries it;
  // eps_I, eps_II: the stage's cumulative type I and type II strains.
  double type1_next[3] = {0, 0, 0};
  bool type1_ok = false;
  double eps_I[3] = {0, 0, 0};
  double eps_II[3] = {0, 0, 0};
  // static: d eps_2 of the last few increments (at most kTrendIncrements),
  // the network's trend against which a bridged increment is judged.
  std::vector<double> recent_deps2;
  static constexpr std::size_t kTrendIncrements = 5;
  std::uint64_t restarts = 0;     // SIC: static restarts made (static_restarts)
  // hybrid: the current state's static try failed (it is reached dynamically)
  bool static_failed = false;
  double gamma_start = 0.0;       // shear: the shear strain at the stage start
  bool operator==(const StageProgress&) const = default;
};

// Of a SIC or static state: the stage's cumulative type I and type II strains
// (eps_1, eps_2, eps_v) and the tangent response of the network there for the
// stress path at hand (docs/model.md §8): E = d sigma_2 / d eps_2 (units of
// P) and nu = -d eps_1 / d eps_2, at fixed sigma_1; NaN where the network
// could not carry the increment.
struct StrainTypes {
  double eps_I[3] = {0, 0, 0};
  double eps_II[3] = {0, 0, 0};
  double young = 0.0;
  double poisson = 0.0;
  // Whether the state's increment involved a rearrangement (1) or stayed
  // within the network's stability range (0, type I only); -1: not judged
  // (the first static states have nothing to compare with). See judge().
  int rearranged = -1;
  // How far the state's strain went beyond the network's prediction
  // (Verdict::excess).
  double excess = 0.0;
};

// Of one perturbation repeat or creep episode (docs/model.md §8): the static
// response of the network at its start to the same load (type I: d eps_1,
// d eps_2, d eps_v; for a creep episode, the load is what the held stresses
// and the grains' out-of-balance forces leave to relax), whether the network
// carried it, and the verdict on the response the dynamics gave: 1 a
// rearrangement, 0 type I only, -1 not known yet (an episode under way).
struct ResponseType {
  double eps_I[3] = {0, 0, 0};
  bool carried = false;
  int rearranged = -1;
};

// The verdict of docs/model.md §8 on a response d (d eps_1, d eps_2, d eps_v)
// against the network's own prediction for the same load (pred, carried):
// a rearrangement where the network could not carry the load, or where d
// differs from pred, in the larger of the eps_1 and eps_2 components, by more
// than kRearrangedShare of pred's larger component and by more than
// kStrainNoise; type I only otherwise. excess: that difference over pred's
// larger component (infinite where the network could not carry the load).
inline constexpr double kRearrangedShare = 0.5;
inline constexpr double kStrainNoise = 1e-9;
struct Verdict {
  bool rearranged = false;
  double excess = 0.0;
};
Verdict judge(const double d[3], const double pred[3], bool carried);

// The static response (d eps_1, d eps_2, d eps_v relative to ref) of the
// system's contact network to the Cauchy stress increments dsigma, computed
// without applying it; false where the network cannot carry it (the
// increment's statuses do not settle, or its matrix is singular).
// dforce: increments of external forces on the grains (static_increment), or
// null. from_sticking: the status checks start from every grain-grain
// contact elastic (at its current F_T) instead of from the state's statuses.
bool network_response(const System& sys, const double dsigma[2], const Reference& ref,
                      double (&deps)[3], const std::vector<double>* dforce = nullptr,
                      bool from_sticking = false);

// Diagnostics of one static increment, reported with its state.
struct StaticStateInfo {
  IncrementResult step;           // the load step: solves, parts, status changes, imbalance
  std::uint64_t relax_steps = 0;  // dynamic steps that relaxed what the static solve left
  double relax_deps2 = 0.0;       // the strain d eps_2 of that relaxation (0 without one)
  // The solve failed and the dynamics carried the increment, on the
  // network's trend (a failure that was local after all: docs/model.md §8).
  bool bridged = false;
  Stability stability;            // of the symmetric part of the stiffness at the state
  // A SIC state (or perturbation repeat) of method = "hybrid" reached by the
  // static method (relax_steps: the dynamic polish).
  bool hybrid = false;
};

// What a stage reports; the driver writes files. Measurements carry the cell
// lengths, from which the driver computes the strains.
class StageObserver {
 public:
  virtual ~StageObserver() = default;
  virtual void series(const Measurements& m) = 0;
  // An equilibrium state: end of a SIC step, a creep episode or a perturbation
  // repeat; steps = steps it took; target q for SIC (NaN otherwise);
  // static_failed: a hybrid state whose static try failed (reached dynamically).
  virtual void state(const Measurements& m, std::uint64_t steps, double q_target,
                     const StrainTypes& types, bool static_failed) = 0;
  // A state reached by the static method (steps = 0; info.hybrid: a hybrid
  // SIC state, its dynamic polish in info.relax_steps), with its diagnostics.
  virtual void static_state(const Measurements& m, double q_target, const StaticStateInfo& info,
                            const StrainTypes& types) = 0;
  // A row of creep episode `episode` (time t_creep since its start); type:
  // its network's prediction, with the verdict on the episode's last row.
  virtual void creep(const Measurements& m, std::uint64_t episode, double t_creep,
                     const ResponseType& type) = 0;
  virtual void perturb(const Measurements& m, std::uint64_t repeat, const Strains& increment,
                       const Strains& since_stage, std::uint64_t steps, const ResponseType& type) = 0;
  // SIC with static_restarts: a state of restart `restart` (1, 2, ...) of the
  // static method from SIC state from_state; and the end of that restart (q
  // of its last state, why its range ended: empty at q_max).
  virtual void restart_state(const Measurements& m, std::uint64_t restart, std::uint64_t from_state,
                             double q_target, const StaticStateInfo& info) = 0;
  virtual void restart_end(std::uint64_t restart, std::uint64_t from_state, double q_last,
                           std::size_t states, const std::string& range_end) = 0;
  // A snapshot moment; label names it ("eps2_0.01", "state_5", "end").
  virtual void snapshot(const std::string& label) = 0;
  // fraction of the stage done (0..1), with the quantity that drives it.
  virtual void progress(double fraction, const Measurements& m) = 0;
  // Polled after every step; true: return from run_stage (the step is complete).
  virtual bool stop_requested() = 0;
};

enum class StageStatus { done, interrupted };

// Runs (or continues) one stage. q_prev: the last SIC target of an earlier
// stage (NaN if none), where a SIC stage starts its staircase. Throws
// SimulationError on instability, or when a creep episode or perturbation
// misses equilibrium within max_steps_per_state; a SIC state that misses it,
// or a SIC state or creep episode that flows, ends the stage with
// progress.no_equilibrium set (the sample fails under that load).
StageStatus run_stage(System& sys, const StageSpec& spec, const std::string& name,
                      const Reference& ref, double q_prev, StageProgress& progress,
                      StageObserver& observer);

// The forces of perturbation repeat r: components uniform in [-f0 P, f0 P],
// drawn in stable-id order from a generator seeded by (seed, r), minus their
// mean (a periodic cell has no equilibrium under a nonzero resultant).
// skip (by grain index; null: none): grains that get no force (the mean is
// taken over the others); the others get the same forces as without it.
// set_external_forces: f = (fx, fy) per grain index on the grains.
void set_external_forces(System& sys, const std::vector<double>& f);
void apply_random_forces(System& sys, double f0_ap, std::uint64_t seed, std::uint64_t repeat,
                         const std::vector<std::uint8_t>* skip = nullptr);
// The same forces, (fx, fy) per grain index, without applying them.
std::vector<double> random_forces(const System& sys, double f0_ap, std::uint64_t seed,
                                  std::uint64_t repeat, const std::vector<std::uint8_t>* skip = nullptr);
void clear_external_forces(System& sys);

}  // namespace grains
