// Biaxial stages as resumable state machines; see biaxial.hpp.
//
// Every loop iteration is: control update (idempotent: a function of the
// current state), one step, the events of that step, then the stop poll. A
// stage interrupted after the poll continues at the next control update, so
// an interrupted and resumed stage takes exactly the same steps.
#include "grains/protocols/biaxial.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "grains/core/error.hpp"
#include "grains/core/random.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/static/increment.hpp"
#include "grains/system.hpp"

namespace grains {

Strains strains(double l1, double l2, const Reference& ref) {
  Strains s;
  s.eps1 = 1.0 - l1 / ref.l1;
  s.eps2 = 1.0 - l2 / ref.l2;
  s.epsv = 1.0 - (l1 * l2) / (ref.l1 * ref.l2);
  return s;
}

double shear_strain(const Measurements& m, const Reference& ref) { return (m.tilt - ref.tilt) / ref.l2; }

double effective_friction(const Measurements& m) {
  return m.sigma2 != 0.0 ? -m.sigma12 / m.sigma2 : std::numeric_limits<double>::quiet_NaN();
}

namespace {

// The strains (relative to ref) of a static increment's solution on net, a
// network of sys.
void increment_strains(const System& sys, const StaticNetwork& net, const IncrementResult& inc,
                       const Reference& ref, double (&deps)[3]) {
  const Cell& c = sys.cell();
  double dl[2] = {0.0, 0.0};
  for (int a = 0; a < 2; ++a) {
    if (net.cell_dof[a]) dl[a] = inc.dq[net.cell_index(a)] * c.length[a];
    const int lo = 2 * a, hi = 2 * a + 1;
    if (net.walls) {
      dl[a] = (net.wall_dof[hi] ? inc.dq[net.wall_index(hi)] : 0.0) -
              (net.wall_dof[lo] ? inc.dq[net.wall_index(lo)] : 0.0);
    }
  }
  const double l1 = c.box(0), l2 = c.box(1);
  deps[0] = -dl[0] / ref.l1;
  deps[1] = -dl[1] / ref.l2;
  deps[2] = -((l1 + dl[0]) * (l2 + dl[1]) - l1 * l2) / (ref.l1 * ref.l2);
}

}  // namespace

bool network_response(const System& sys, const double dsigma[2], const Reference& ref,
                      double (&deps)[3], const std::vector<double>* dforce, bool from_sticking) {
  deps[0] = deps[1] = deps[2] = 0.0;
  StaticNetwork net = static_network(sys);
  if (from_sticking) {
    for (StaticContact& c : net.contacts) c.sliding = false;  // (F_T stays where it is)
  }
  const IncrementResult inc = static_increment(net, dsigma, 20, false, nullptr, dforce);
  if (!inc.converged) return false;
  increment_strains(sys, net, inc, ref, deps);
  return std::isfinite(deps[0]) && std::isfinite(deps[1]);
}

void StageSpec::validate(const std::string& name) const {
  const auto key = [&](const char* k) { return name + "." + k; };
  check_range(PreparationParams::kPressure, pressure, "preparation.pressure");
  check_range(kEvery, record_every, key("record_every"));
  check_range(kEvery, check_every, key("check_every"));
  check_range(kMaxStepsPerState, max_steps_per_state, key("max_steps_per_state"));
  tol.validate(name);
  const auto strictly_increasing_in = [&](const std::vector<double>& v, const char* k) {
    for (std::size_t i = 0; i < v.size(); ++i) {
      check_range(kStrain, v[i], key(k));
      require(i == 0 || v[i] > v[i - 1], key(k), v[i], "in increasing order");
    }
  };
  if (lateral == LateralControl::rate) {
    require(kind == StageKind::src, key("lateral"), std::string("\"rate\""),
            "\"stress\" or \"fixed\" in a stage of kind \"" + std::string(to_name(kind)) +
                "\" (\"rate\": src only)");
  }
  if (kind == StageKind::src) {
    check_range(kGamma1, gamma1, key("gamma1"));
    check_range(kGamma, gamma, key("gamma"));
    check_range(kStrain, eps2_max, key("eps2_max"));
    strictly_increasing_in(creep_at, "creep_at");
    strictly_increasing_in(snapshot_at, "snapshot_at");
  }
  if (kind == StageKind::sic || kind == StageKind::static_method) {
    require(kDq.contains(dq) && dq != 0.0, key("dq"), dq, "nonzero, " + kDq.requirement());
    check_range(kQ, q_end(), key(dq > 0 ? "q_max" : "q_min"));
    check_range(kSnapshotEvery, snapshot_every, key("snapshot_every"));
  }
  if (kind == StageKind::sic) check_range(kRestartThreshold, restart_threshold, key("restart_threshold"));
  if (kind == StageKind::src || kind == StageKind::sic || kind == StageKind::creep) {
    check_range(kMaxStrainPerState, max_strain_per_state, key("max_strain_per_state"));
  }
  if (kind == StageKind::static_method) {
    check_range(kMaxStatusIterations, max_status_iterations, key("max_status_iterations"));
    check_range(kMaxEvents, max_events, key("max_events"));
  }
  if (kind == StageKind::shear) {
    check_range(kShearRate, shear_rate, key("shear_rate"));
    check_range(kShearStrain, gamma_max, key("gamma_max"));
  }
  if (kind == StageKind::perturb) {
    check_range(kF0, f0, key("f0"));
    check_range(kRepeats, repeats, key("repeats"));
    check_range(kSnapshotEvery, snapshot_every, key("snapshot_every"));
    check_range(kSeed, seed, key("seed"));
  }
}

void clear_external_forces(System& sys) {
  Grains& g = sys.grains();
  std::fill(g.ext_fx.begin(), g.ext_fx.end(), 0.0);
  std::fill(g.ext_fy.begin(), g.ext_fy.end(), 0.0);
}

std::vector<double> random_forces(const System& sys, double f0_ap, std::uint64_t seed,
                                  std::uint64_t repeat, const std::vector<std::uint8_t>* skip) {
  // Distinct, well-mixed streams per (seed, repeat): a splitmix64 step.
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ull + repeat;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  Random rng(z ^ (z >> 31));
  const std::vector<std::uint32_t> idx = sys.index_of_id();
  std::vector<double> f(2 * sys.grains().size(), 0.0);
  double mx = 0.0, my = 0.0;
  std::size_t forced = 0;
  for (std::uint32_t k : idx) {
    // (drawn for every grain, so that the others get the same forces)
    const double fx = rng.uniform(-f0_ap, f0_ap), fy = rng.uniform(-f0_ap, f0_ap);
    if (skip && (*skip)[k]) continue;
    f[2 * k] = fx;
    f[2 * k + 1] = fy;
    mx += fx;
    my += fy;
    ++forced;
  }
  // In a periodic cell nothing balances a net force: equilibrium needs a zero
  // resultant, so the mean is taken out (a shift of order f0 / sqrt(n)).
  mx /= static_cast<double>(std::max<std::size_t>(forced, 1));
  my /= static_cast<double>(std::max<std::size_t>(forced, 1));
  for (std::uint32_t k : idx) {
    if (skip && (*skip)[k]) continue;
    f[2 * k] -= mx;
    f[2 * k + 1] -= my;
  }
  return f;
}

void set_external_forces(System& sys, const std::vector<double>& f) {
  Grains& g = sys.grains();
  for (std::size_t k = 0; k < g.size(); ++k) {
    g.ext_fx[k] = f[2 * k];
    g.ext_fy[k] = f[2 * k + 1];
  }
}

void apply_random_forces(System& sys, double f0_ap, std::uint64_t seed, std::uint64_t repeat,
                         const std::vector<std::uint8_t>* skip) {
  set_external_forces(sys, random_forces(sys, f0_ap, seed, repeat, skip));
}

Verdict judge(const double d[3], const double pred[3], bool carried) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (!carried) return {true, kInf};
  const double scale = std::max(std::abs(pred[0]), std::abs(pred[1]));
  const double off = std::max(std::abs(d[0] - pred[0]), std::abs(d[1] - pred[1]));
  const double excess = scale > 0.0 ? off / scale : (off > 0.0 ? kInf : 0.0);
  return {off > kRearrangedShare * scale && off > kStrainNoise, excess};
}

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Of a state that has no type split (creep, perturbation).
StrainTypes no_types() {
  StrainTypes t;
  for (int a = 0; a < 3; ++a) t.eps_I[a] = t.eps_II[a] = kNaN;
  t.young = t.poisson = kNaN;
  return t;
}

// Target k (1, 2, ...) of a staircase from q_start in steps dq. When 1/|dq| is
// an integer (0.05, 1e-3, ...) and q_start a multiple of dq, the target is the
// correctly rounded (n / (1/|dq|)), so a row says 0.15 rather than
// 0.15000000000000002; otherwise q_start + k dq.
double staircase_q(double q_start, double dq, std::uint64_t k) {
  const double inv = 1.0 / std::abs(dq);
  const double steps = std::round(inv);
  const double n0 = q_start * steps;
  if (std::abs(inv - steps) < 1e-9 * inv && std::abs(n0 - std::round(n0)) < 1e-6) {
    const double n = std::round(n0) + (dq > 0 ? 1.0 : -1.0) * static_cast<double>(k);
    return n / steps;
  }
  return q_start + static_cast<double>(k) * dq;
}

// Strain rate of SRC: gamma / tau with tau = sqrt(m / P), m = 1.
double strain_rate(const StageSpec& s) { return s.gamma * std::sqrt(s.pressure); }

// Periodic cell: L_2 driven; walls: the top wall driven, the bottom one at
// rest. sign +1: compression, -1: extension.
void drive_axis2(System& sys, const StageSpec& s, const Reference& ref, double sign) {
  sys.cell().drive(1, -sign * strain_rate(s) * ref.l2);
}

// Axis 1 of a stage (LateralControl): sigma_1 = P, L_1 at rest, or (SRC
// only, StageSpec::validate) L_1 driven at -gamma1 L_1^0 / tau.
void control_lateral(System& sys, const StageSpec& s, const Reference& ref) {
  switch (s.lateral) {
    case LateralControl::stress: sys.cell().hold_stress(0, s.pressure); break;
    case LateralControl::fixed: sys.cell().drive(0, 0.0); break;
    case LateralControl::rate: sys.cell().drive(0, -s.gamma1 * std::sqrt(s.pressure) * ref.l1); break;
  }
}

// Holds both sides at stresses: a stress-controlled side keeps its target, a
// strain-controlled one is switched to stress control at its static stress;
// with lateral = fixed, axis 1 stays (or is put) at rest instead.
// With walls the current stress of a side is that of its walls' forces.
void hold_stresses(System& sys, const StageSpec& s, StageProgress& pr, const Measurements& m) {
  Cell& c = sys.cell();
  const double now[2] = {c.walls ? m.sigma1_wall : m.sigma1, c.walls ? m.sigma2_wall : m.sigma2};
  for (int a = 0; a < 2; ++a) {
    pr.hold[a] = c.control_of(a) == AxisControl::stress ? c.target_of(a) : now[a];
    if (a == 0 && s.lateral == LateralControl::fixed) {
      pr.hold[a] = now[a];
      c.drive(0, 0.0);
      continue;
    }
    c.hold_stress(a, pr.hold[a]);
  }
}

// Cauchy targets of a SIC state: sigma_1 = P, sigma_2 = P (1 + q) in the chosen
// measure; nominal stresses refer to the faces of the reference cell.
void sic_targets(const System& sys, const StageSpec& s, const Reference& ref, double q, double (&out)[2]) {
  const Cell& c = sys.cell();
  out[0] = s.pressure;
  out[1] = s.pressure * (1.0 + q);
  if (s.stress_measure == StressMeasure::nominal) {
    out[0] *= ref.l2 / c.box(1);  // force on the face normal to axis 0, over L_2^0
    out[1] *= ref.l1 / c.box(0);
  }
}
void set_sic_targets(System& sys, const StageSpec& s, const Reference& ref, double q) {
  double t[2];
  sic_targets(sys, s, ref, q, t);
  if (s.lateral == LateralControl::fixed) {
    sys.cell().drive(0, 0.0);
  } else {
    sys.cell().hold_stress(0, t[0]);
  }
  sys.cell().hold_stress(1, t[1]);
}

// The staircase's q of the current state: (sigma_2 - sigma_1) / sigma_1 in the
// chosen measure; with lateral = fixed, where sigma_1 is not controlled,
// sigma_2 / P - 1 (the target's own definition).
double measured_q(const Measurements& m, const StageSpec& s, const Reference& ref) {
  const bool nominal = s.stress_measure == StressMeasure::nominal;
  const double n2 = nominal ? m.sigma2 * m.l1 / ref.l1 : m.sigma2;
  if (s.lateral == LateralControl::fixed) return n2 / s.pressure - 1.0;
  if (!nominal) return m.q;
  const double n1 = m.sigma1 * m.l2 / ref.l2;
  return n2 / n1 - 1.0;
}

[[noreturn]] void no_equilibrium(const System& sys, const StageSpec& s, const std::string& name,
                                 const std::string& what, const Measurements& m) {
  std::ostringstream os;
  os << name << " (" << to_string(s.kind) << "): " << what << " not in equilibrium after "
     << s.max_steps_per_state << " steps (step " << sys.steps() << ", criterion "
     << to_name(s.tol.criterion) << "): " << describe_equilibrium(m, s.tol)
     << ". The state may be unstable (no equilibrium at this load: the sample fails), or it needs "
        "more steps: raise "
     << name << ".max_steps_per_state";
  throw SimulationError(os.str());
}

// The share of the network's own response d eps_2 beyond which the strain of
// the dynamic relaxation after a static increment ends the range: the state
// the network reached was no equilibrium it can hold (model.md §8).
constexpr double kRelaxShare = 0.5;

class Runner {
 public:
  Runner(System& sys, const StageSpec& s, const std::string& name, const Reference& ref,
         StageProgress& pr, StageObserver& obs)
      : sys_(sys), s_(s), name_(name), ref_(ref), pr_(pr), obs_(obs) {}

  Measurements m() const { return measure(sys_, s_.pressure); }

  // Type I / type II strains (docs/model.md §8). The current network's static
  // response to the SIC increment from q_from to q_to (Cauchy, sigma_1 held),
  // before the dynamics carries it out.
  void predict_type1(double q_from, double q_to) {
    const double dsigma[2] = {0.0, s_.pressure * (q_to - q_from)};
    predict(dsigma, nullptr, false);
  }
  void predict(const double dsigma[2], const std::vector<double>* dforce, bool from_sticking) {
    pr_.type1_ok = network_response(sys_, dsigma, ref_, pr_.type1_next, dforce, from_sticking);
  }
  // The strain since eps_state of the state just reached, as the exact
  // equilibrium near it would have it: the state meets the criterion only
  // to its tolerances (forces to 1e-4 aP, stresses to 1e-4), and what the
  // network gives relaxing the rest is added, lest it pass for type II
  // strain (it is a quarter of a SIC increment at dq = 1e-3, kappa = 1e5).
  void settled_strain(double (&d)[3]) const {
    const Strains e = eps();
    d[0] = e.eps1 - pr_.eps_state[0];
    d[1] = e.eps2 - pr_.eps_state[1];
    d[2] = e.epsv - pr_.eps_state[2];
    const double none[2] = {0.0, 0.0};
    double rest[3];
    if (network_response(sys_, none, ref_, rest)) {
      for (int a = 0; a < 3; ++a) d[a] += rest[a];
    }
  }
  // The strain of the state just reached (since eps_state) booked as type I,
  // the prediction where the network carried the increment, and type II, the
  // rest (all of it where it did not); dq_load: the increment of q. settle:
  // judge the settled strain (a dynamic state); false for a static state,
  // which the stage has already relaxed and judged (kRelaxShare).
  StrainTypes book_types(double dq_load, bool settle = true) {
    const Strains e = eps();
    const double d[3] = {e.eps1 - pr_.eps_state[0], e.eps2 - pr_.eps_state[1],
                         e.epsv - pr_.eps_state[2]};
    for (int a = 0; a < 3; ++a) {
      const double one = pr_.type1_ok ? pr_.type1_next[a] : 0.0;
      pr_.eps_I[a] += one;
      pr_.eps_II[a] += d[a] - one;
    }
    StrainTypes t = types(dq_load);
    double settled[3] = {d[0], d[1], d[2]};
    if (settle) settled_strain(settled);
    const Verdict v = judge(settled, pr_.type1_next, pr_.type1_ok);
    t.rearranged = v.rearranged ? 1 : 0;
    t.excess = v.excess;
    return t;
  }
  // The prediction of the current network for the episode or repeat under
  // way, with the verdict on the strain reached since eps_state (done) or
  // none yet.
  ResponseType response(bool done) const {
    ResponseType r;
    for (int a = 0; a < 3; ++a) r.eps_I[a] = pr_.type1_next[a];
    r.carried = pr_.type1_ok;
    if (done) {
      double d[3];
      settled_strain(d);
      r.rearranged = judge(d, pr_.type1_next, pr_.type1_ok).rearranged ? 1 : 0;
    }
    return r;
  }
  void restart_static();
  bool static_try(double next, const std::vector<double>* dforce, const std::vector<double>* forces,
                  StaticStateInfo& info, Measurements& mm);
  // A perturbation repeat reached (in steps dynamic steps): its strains, the
  // verdict, the snapshot and progress.
  void book_repeat(const Measurements& mm, std::uint64_t steps) {
    const Strains e = eps();
    const Strains inc{e.eps1 - pr_.eps_state[0], e.eps2 - pr_.eps_state[1], e.epsv - pr_.eps_state[2]};
    const Strains tot{e.eps1 - pr_.eps_stage[0], e.eps2 - pr_.eps_stage[1], e.epsv - pr_.eps_stage[2]};
    ++pr_.state;
    obs_.perturb(mm, pr_.state, inc, tot, steps, response(true));
    snapshot_if_due("repeat_");
    obs_.progress(fraction(), mm);
  }
  // The snapshot of state or repeat pr_.state, every snapshot_every of them.
  void snapshot_if_due(const char* prefix) {
    if (s_.snapshot_every > 0 && pr_.state % s_.snapshot_every == 0) {
      obs_.snapshot(prefix + std::to_string(pr_.state));
    }
  }
  // A static increment whose solve failed (a mode of the network that is not
  // local, statuses that do not settle) carried by the dynamics instead, at
  // the next target: if the strain stays within (1 + kRelaxShare) times the
  // last increment's and the state reaches equilibrium, the failure was
  // local after all and the range goes on from that state (true); else the
  // (the last increment's: the mean over the last kTrendIncrements, since a
  // state in equilibrium to the criterion's 1e-4 leaves the next increment
  // the relaxation of what is left, and two in a row then differ by 30%);
  // range ends, `end` saying why. The dynamics runs to equilibrium (the
  // strain on the way overshoots, as the cell's mass rings), or until the
  // strain passes 20 times the last increment's (a run-away), or
  // max_steps_per_state.
  bool bridge(double next, double l2_before, const std::string& why, std::string& end) {
    sys_.cell().hold_stress(1, s_.pressure * (1.0 + next));
    sys_.cell().velocity[0] = sys_.cell().velocity[1] = 0.0;
    double last = 0.0;  // the trend: the mean |d eps_2| of the last increments
    for (const double d : pr_.recent_deps2) last += std::abs(d);
    last /= static_cast<double>(std::max<std::size_t>(1, pr_.recent_deps2.size()));
    Measurements mq;
    double d2 = 0.0;
    bool eq = false;
    for (std::uint64_t k = 1; k <= s_.max_steps_per_state; ++k) {
      sys_.step();
      if (k % s_.check_every != 0) continue;
      d2 = (l2_before - sys_.cell().box(1)) / ref_.l2;
      if (std::abs(d2) > 20.0 * last) break;
      if ((eq = equilibrium(mq))) break;
    }
    if (eq && std::abs(d2) <= (1.0 + kRelaxShare) * last) return true;
    std::ostringstream os;
    os << why << "; carried by the dynamics instead, the increment ";
    if (eq || std::abs(d2) > 20.0 * last) {
      os << "rearranges the sample: d eps_2 = " << d2 << " against " << last
         << " for the last increments (mean)";
    } else {
      os << "finds no equilibrium (d eps_2 = " << d2 << ", last increments " << last << ")";
    }
    end = os.str();
    return false;
  }

  StrainTypes types(double dq_load) const {
    StrainTypes t;
    for (int a = 0; a < 3; ++a) {
      t.eps_I[a] = pr_.eps_I[a];
      t.eps_II[a] = pr_.eps_II[a];
    }
    const bool ok = pr_.type1_ok && pr_.type1_next[1] != 0.0;
    t.young = ok ? s_.pressure * dq_load / pr_.type1_next[1] : kNaN;
    t.poisson = ok ? -pr_.type1_next[0] / pr_.type1_next[1] : kNaN;
    return t;
  }
  Strains eps() const { return strains(sys_.cell().box(0), sys_.cell().box(1), ref_); }
  // The current strains into eps_stage or eps_state of the progress.
  void store_eps(double (&to)[3]) const {
    const Strains e = eps();
    to[0] = e.eps1;
    to[1] = e.eps2;
    to[2] = e.epsv;
  }
  // The current SIC state or creep episode flows: eps_1 or eps_2 moved by more
  // than max_strain_per_state since it began (eps_state).
  bool flowing() const {
    const Strains e = eps();
    return std::abs(e.eps1 - pr_.eps_state[0]) > s_.max_strain_per_state ||
           std::abs(e.eps2 - pr_.eps_state[1]) > s_.max_strain_per_state;
  }
  bool equilibrium(Measurements& out) const {
    out = m();
    return is_equilibrium(out, s_.tol);
  }

  // n steps (fewer if one raises a flag: System::run stops there) with the
  // stability check and the series row; n must not pass an event
  // (steps_to_event), so that the result is that of n single steps.
  void step(std::uint64_t n = 1) {
    const std::uint64_t done = sys_.run(n);
    pr_.steps += done;
    if (pr_.in_state) pr_.state_steps += done;
    check_stable(sys_);
    if (pr_.steps % s_.record_every == 0) {
      const Measurements mm = m();
      obs_.series(mm);
      obs_.progress(fraction(), mm);
    }
  }

  // Steps to the next event of the per-step checks: a series row, and inside
  // a state or creep episode its next row or check. With drive (SRC, axis 2
  // at a fixed rate), also half the steps to the next of snapshot_at,
  // creep_at and eps2_max: the last steps before it are single steps, and it
  // is found at the same step as with single steps throughout. (SIC with
  // nominal stresses resets its targets every step and steps one at a time.)
  std::uint64_t steps_to_event(bool drive) const {
    std::uint64_t n = s_.record_every - pr_.steps % s_.record_every;
    if (pr_.in_state) {
      n = std::min(n, s_.check_every - pr_.state_steps % s_.check_every);
      n = std::min(n, s_.record_every - pr_.state_steps % s_.record_every);
    }
    if (drive) {
      // The nearest of them ahead, in the stage's direction (sign).
      const double sign = src_sign();
      double ahead = sign * s_.eps2_max;
      if (pr_.next_snapshot < s_.snapshot_at.size()) {
        ahead = std::min(ahead, sign * in_order(s_.snapshot_at, pr_.next_snapshot));
      }
      if (pr_.next_creep < s_.creep_at.size()) {
        ahead = std::min(ahead, sign * in_order(s_.creep_at, pr_.next_creep));
      }
      const double per_step = strain_rate(s_) * sys_.dt();
      const double half = 0.5 * (ahead - sign * eps().eps2) / per_step;
      if (half < static_cast<double>(n)) n = half > 1.0 ? static_cast<std::uint64_t>(half) : 1;
    }
    return std::max<std::uint64_t>(n, 1);
  }

  // SRC: +1 for compression (eps2_max at or above the stage's starting
  // eps_2), -1 for extension; whether eps_2 has reached x that way; the k-th
  // of a list of eps_2 values (increasing) in the order the stage meets them.
  double src_sign() const { return s_.eps2_max >= pr_.eps_stage[1] ? 1.0 : -1.0; }
  bool reached(double e2, double x) const { return src_sign() > 0.0 ? e2 >= x : e2 <= x; }
  double in_order(const std::vector<double>& v, std::size_t k) const {
    return src_sign() > 0.0 ? v[k] : v[v.size() - 1 - k];
  }

  double fraction() const {
    switch (s_.kind) {
      case StageKind::src: {
        const double e0 = pr_.eps_stage[1], span = s_.eps2_max - e0;
        return span != 0.0 ? std::clamp((eps().eps2 - e0) / span, 0.0, 1.0) : 1.0;
      }
      case StageKind::sic:
      case StageKind::static_method: {
        const double total = std::floor((s_.q_end() - pr_.q_start) / s_.dq + 1e-9);
        return total > 0.0 ? std::min(1.0, static_cast<double>(pr_.state) / total) : 1.0;
      }
      case StageKind::perturb:
        return static_cast<double>(pr_.state) / static_cast<double>(s_.repeats + 1);
      case StageKind::shear: {
        const double span = s_.gamma_max - pr_.gamma_start;
        return span != 0.0 ? std::clamp((shear_strain(m(), ref_) - pr_.gamma_start) / span, 0.0, 1.0) : 1.0;
      }
      case StageKind::creep:
        return 0.0;
    }
    return 0.0;
  }

  void finish() {
    const Measurements mm = m();
    obs_.series(mm);
    obs_.progress(1.0, mm);
    obs_.snapshot("end");
    pr_.done = true;
  }

  StageStatus src();
  StageStatus sic();
  StageStatus creep();
  StageStatus perturb();
  StageStatus static_method();
  StageStatus shear();

 private:
  void start_episode();
  enum class Episode { going, equilibrium, flowing };
  Episode episode_check();

  System& sys_;
  const StageSpec& s_;
  const std::string& name_;
  const Reference& ref_;
  StageProgress& pr_;
  StageObserver& obs_;
};

void Runner::start_episode() {
  const Measurements mm = m();
  hold_stresses(sys_, s_, pr_, mm);  // axis 2 switches from strain to stress control
  ++pr_.episode;
  pr_.in_state = true;
  pr_.state_steps = 0;
  pr_.episode_t0 = sys_.time();
  store_eps(pr_.eps_state);
  // Type I: what the network gives at the held stresses, relaxing the grains'
  // out-of-balance forces (docs/model.md §8). The load stops growing: the
  // contacts that slid under it are taken as sticking, and the status checks
  // make those slide again whose slip goes on.
  const double none[2] = {0.0, 0.0};
  predict(none, nullptr, true);
  obs_.creep(mm, pr_.episode, 0.0, response(false));
}

// An episode ends in equilibrium (creep that stops), or flows: its strain since
// the start exceeds max_strain_per_state (creep that goes on; the sample fails
// under the held stresses, progress.no_equilibrium is set).
Runner::Episode Runner::episode_check() {
  const double t = sys_.time() - pr_.episode_t0;
  const bool check = pr_.state_steps % s_.check_every == 0;
  Measurements mm;
  const bool balanced = check && equilibrium(mm);
  const bool flows = check && flowing();
  const bool last = balanced || flows;
  if (pr_.state_steps % s_.record_every == 0 || last) {
    obs_.creep(last ? mm : m(), pr_.episode, t, response(last));
  }
  if (!check) return Episode::going;
  if (last) {
    pr_.in_state = false;
    if (flows && !balanced) {
      pr_.no_equilibrium = true;
      return Episode::flowing;
    }
    obs_.state(mm, pr_.state_steps, kNaN, no_types(), false);
    obs_.snapshot("creep_" + std::to_string(pr_.episode));
    return Episode::equilibrium;
  }
  if (pr_.state_steps >= s_.max_steps_per_state) {
    no_equilibrium(sys_, s_, name_, "creep episode " + std::to_string(pr_.episode), mm);
  }
  return Episode::going;
}

StageStatus Runner::src() {
  if (!pr_.started) {
    pr_.started = true;
    store_eps(pr_.eps_stage);
    control_lateral(sys_, s_, ref_);
    drive_axis2(sys_, s_, ref_, src_sign());
    obs_.series(m());
  }
  for (;;) {
    if (!pr_.in_state) {
      const double e2 = eps().eps2;
      if (pr_.next_snapshot < s_.snapshot_at.size() &&
          reached(e2, in_order(s_.snapshot_at, pr_.next_snapshot))) {
        std::ostringstream label;
        label << "eps2_" << in_order(s_.snapshot_at, pr_.next_snapshot);
        obs_.snapshot(label.str());
        ++pr_.next_snapshot;
        continue;
      }
      if (reached(e2, s_.eps2_max)) {
        finish();
        return StageStatus::done;
      }
      if (pr_.next_creep < s_.creep_at.size() && reached(e2, in_order(s_.creep_at, pr_.next_creep))) {
        start_episode();
      }
    }
    step(steps_to_event(!pr_.in_state));
    const Episode ep = pr_.in_state ? episode_check() : Episode::going;
    if (ep == Episode::flowing) {
      finish();
      return StageStatus::done;
    }
    if (ep == Episode::equilibrium) {
      // Values the episode's creep has passed are skipped: SRC never reaches them.
      const double e2 = eps().eps2;
      do {
        ++pr_.next_creep;
      } while (pr_.next_creep < s_.creep_at.size() && reached(e2, in_order(s_.creep_at, pr_.next_creep)));
      if (!s_.resume_after_creep) {
        finish();
        return StageStatus::done;
      }
      control_lateral(sys_, s_, ref_);
      drive_axis2(sys_, s_, ref_, src_sign());
    }
    if (obs_.stop_requested()) return StageStatus::interrupted;
  }
}

StageStatus Runner::sic() {
  if (!pr_.started) {
    pr_.started = true;
    pr_.q_start = pr_.q_target;  // set by run_stage from q_prev or the measurement
    obs_.series(m());
  }
  for (;;) {
    if (!pr_.in_state) {
      const double next = staircase_q(pr_.q_start, s_.dq, pr_.state + 1);
      const double slack = 1e-9 * std::abs(s_.dq);
      if (s_.dq > 0.0 ? next > s_.q_end() + slack : next < s_.q_end() - slack) {
        finish();
        return StageStatus::done;
      }
      // (the controls of the state: stress control at its target, which the
      // network's prediction needs; a sample file may bring its walls at rest)
      set_sic_targets(sys_, s_, ref_, pr_.q_target);
      store_eps(pr_.eps_state);
      pr_.static_failed = false;
      if (s_.method == StateMethod::hybrid) {
        StaticStateInfo info;
        Measurements mm;
        if (static_try(next, nullptr, nullptr, info, mm)) {
          // Reached by the static method: booked at once (its strain is the
          // network's: type I, the prediction).
          const double q_before = pr_.q_target;
          pr_.q_target = next;
          const StrainTypes t = book_types(next - q_before, false);
          obs_.static_state(mm, pr_.q_target, info, t);
          ++pr_.state;
          snapshot_if_due("state_");
          obs_.progress(fraction(), mm);
          if (obs_.stop_requested()) return StageStatus::interrupted;
          continue;
        }
        pr_.static_failed = true;
      }
      predict_type1(pr_.q_target, next);
      pr_.q_target = next;
      pr_.in_state = true;
      pr_.state_steps = 0;
    }
    set_sic_targets(sys_, s_, ref_, pr_.q_target);  // nominal: follows the faces
    // Cauchy targets stay as set: the steps up to the next check in one call.
    // Nominal targets follow the faces, so they are set before every step.
    step(s_.stress_measure == StressMeasure::cauchy ? steps_to_event(false) : 1);
    if (pr_.state_steps % s_.check_every == 0) {
      Measurements mm;
      if (flowing()) {
        pr_.no_equilibrium = true;
        pr_.in_state = false;
        finish();
        return StageStatus::done;
      }
      if (equilibrium(mm)) {
        const double q_before = pr_.state == 0 ? pr_.q_start
                                               : staircase_q(pr_.q_start, s_.dq, pr_.state);
        const StrainTypes t = book_types(pr_.q_target - q_before);
        obs_.state(mm, pr_.state_steps, pr_.q_target, t, pr_.static_failed);
        ++pr_.state;
        pr_.in_state = false;
        snapshot_if_due("state_");
        if (s_.static_restarts && t.rearranged == 1 && t.excess >= s_.restart_threshold) restart_static();
        obs_.progress(fraction(), mm);
      } else if (pr_.state_steps >= s_.max_steps_per_state) {
        // No equilibrium at this load: the stability range ends below q_target.
        pr_.no_equilibrium = true;
        pr_.in_state = false;
        finish();
        return StageStatus::done;
      }
    }
    if (obs_.stop_requested()) return StageStatus::interrupted;
  }
}

// StateMethod::hybrid: the SIC state at target `next` (from the equilibrium
// state at pr_.q_target, eps_state stored) by a static load step on the
// state's network (statuses iterated; nominal stresses: corrected until the
// targets match the faces the step moved, at most kNominalPasses load steps);
// with dforce (a perturbation repeat: next is NaN), the state under the
// increments dforce of the external forces at the held stresses, the
// external forces then set to `forces` (those on rattlers, which the network
// cannot carry, are left to the polish),
// then, where the state reached misses the equilibrium criterion, dynamic
// steps at the target (the polish). The state is kept if the statuses settle
// and it passes the criterion with a polish (at most kPolishChecks checks)
// that strains it, in eps_1 and eps_2, by at most kRelaxShare of the static
// strain (or kStrainNoise): the network carried the increment. Else the system is restored to the state
// before (false) and the caller reaches the state dynamically. A fresh solver
// each state: the solves do not depend on the states before, so that a
// resumed run gives the same bits.
bool Runner::static_try(double next, const std::vector<double>* dforce, const std::vector<double>* forces,
                        StaticStateInfo& info, Measurements& mm) {
  constexpr int kNominalPasses = 3;
  const bool sic = !dforce;
  const EngineState before = sys_.save();
  const auto give_up = [&] {
    sys_.restore(before);  // (its controls too: the targets at pr_.q_target)
    return false;
  };
  StaticSolver solver;
  IncrementResult& total = info.step;
  for (int pass = 0; pass < (sic ? kNominalPasses : 1); ++pass) {
    double dsigma[2] = {0.0, 0.0};
    if (sic) {
      double want[2];
      sic_targets(sys_, s_, ref_, next, want);
      const Cell& c = sys_.cell();
      dsigma[0] = want[0] - c.target_of(0);
      dsigma[1] = want[1] - c.target_of(1);
      if (pass > 0 && std::max(std::abs(dsigma[0]), std::abs(dsigma[1])) <= 1e-12 * s_.pressure) break;
    }
    const IncrementResult inc = static_load_step(sys_, dsigma, {}, &solver, dforce);
    total.add_counts(inc);
    total.substeps += inc.substeps;
    total.corrections += inc.corrections;
    total.sliding = inc.sliding;
    total.imbalance = inc.imbalance;
    if (!inc.converged) return give_up();
  }
  if (sic) set_sic_targets(sys_, s_, ref_, next);
  if (forces) {
    set_external_forces(sys_, *forces);
    sys_.compute_forces();
  }
  const Strains at_static = eps();
  const double d_static[2] = {at_static.eps1 - pr_.eps_state[0], at_static.eps2 - pr_.eps_state[1]};
  const double bound = std::max(kRelaxShare * std::max(std::abs(d_static[0]), std::abs(d_static[1])), kStrainNoise);
  // The polish gets at most kPolishChecks equilibrium checks: a state the
  // network carried settles within a few (at most 32 checks of 100 steps for
  // the 3769 static states of four series A samples); one that does not is
  // rearranging, however slowly, and is reached dynamically from the state
  // before.
  constexpr std::uint64_t kPolishChecks = 100;
  const std::uint64_t budget = std::min(s_.max_steps_per_state, kPolishChecks * s_.check_every);
  std::uint64_t polish = 0;
  bool eq = equilibrium(mm);
  sys_.cell().velocity[0] = sys_.cell().velocity[1] = 0.0;
  while (!eq && polish < budget) {
    if (sic && s_.stress_measure == StressMeasure::nominal) set_sic_targets(sys_, s_, ref_, next);
    sys_.step();
    ++polish;
    if (polish % s_.check_every != 0) continue;
    check_stable(sys_);
    const Strains e = eps();
    if (std::abs(e.eps1 - at_static.eps1) > bound || std::abs(e.eps2 - at_static.eps2) > bound) {
      return give_up();  // the state the network reached moves on: a rearrangement
    }
    eq = equilibrium(mm);
  }
  if (!eq) return give_up();
  const Strains e = eps();
  info.hybrid = true;
  info.relax_steps = polish;
  info.relax_deps2 = e.eps2 - at_static.eps2;
  pr_.steps += polish;
  pr_.type1_ok = true;
  pr_.type1_next[0] = d_static[0];
  pr_.type1_next[1] = d_static[1];
  pr_.type1_next[2] = at_static.epsv - pr_.eps_state[2];
  return true;
}

// The static method restarted from the SIC state just reached (static_restarts,
// docs/model.md §8): on the same system, whose state is saved before and
// restored after, so that the SIC goes on exactly as without it. Its states
// go to the observer's restart_state; nothing of it is checkpointed (it runs
// between two stop polls, start to end).
namespace {
class RestartObserver final : public StageObserver {
 public:
  RestartObserver(StageObserver& to, std::uint64_t restart, std::uint64_t from)
      : to_(to), restart_(restart), from_(from) {}
  void series(const Measurements&) override {}
  void state(const Measurements&, std::uint64_t, double, const StrainTypes&, bool) override {}
  void static_state(const Measurements& m, double q, const StaticStateInfo& info,
                    const StrainTypes&) override {
    to_.restart_state(m, restart_, from_, q, info);
    last_q = q;
    ++states;
  }
  void creep(const Measurements&, std::uint64_t, double, const ResponseType&) override {}
  void perturb(const Measurements&, std::uint64_t, const Strains&, const Strains&, std::uint64_t,
               const ResponseType&) override {}
  void restart_state(const Measurements&, std::uint64_t, std::uint64_t, double,
                     const StaticStateInfo&) override {}
  void restart_end(std::uint64_t, std::uint64_t, double, std::size_t, const std::string&) override {}
  void snapshot(const std::string&) override {}
  void progress(double, const Measurements&) override {}
  bool stop_requested() override { return false; }
  double last_q = kNaN;
  std::size_t states = 0;

 private:
  StageObserver& to_;
  std::uint64_t restart_, from_;
};
}  // namespace

void Runner::restart_static() {
  const EngineState saved = sys_.save();
  StageSpec st = s_;
  st.kind = StageKind::static_method;
  st.snapshot_every = 0;
  st.static_restarts = false;
  StageProgress p;
  ++pr_.restarts;
  RestartObserver to(obs_, pr_.restarts, pr_.state);
  // From the state's Cauchy q (the static method's measure), in steps dq.
  // (Between walls: the walls' stresses, which the static method holds.)
  const Measurements now = m();
  const double q0 = sys_.cell().walls ? now.sigma2_wall / now.sigma1_wall - 1.0 : now.q;
  to.last_q = q0;
  run_stage(sys_, st, name_, ref_, q0, p, to);
  obs_.restart_end(pr_.restarts, pr_.state, to.last_q, to.states, p.range_end);
  sys_.restore(saved);
}

StageStatus Runner::creep() {
  if (!pr_.started) {
    pr_.started = true;
    obs_.series(m());
    start_episode();
  }
  for (;;) {
    step(steps_to_event(false));
    if (episode_check() != Episode::going) {
      finish();
      return StageStatus::done;
    }
    if (obs_.stop_requested()) return StageStatus::interrupted;
  }
}

StageStatus Runner::perturb() {
  if (!pr_.started) {
    pr_.started = true;
    const Measurements mm = m();
    hold_stresses(sys_, s_, pr_, mm);
    store_eps(pr_.eps_stage);
    obs_.series(mm);
  }
  for (;;) {
    bool check_now = false;
    if (!pr_.in_state) {
      if (pr_.relaxing) {
        finish();
        return StageStatus::done;
      }
      if (pr_.state < s_.repeats) {
        // Type I: the network's response to the change of forces (docs/model.md §8).
        std::vector<std::uint8_t> rattlers;
        if (!s_.rattler_forces) rattlers = state_rattlers(sys_);
        const std::vector<std::uint8_t>* skip = s_.rattler_forces ? nullptr : &rattlers;
        const std::vector<double> f =
            random_forces(sys_, s_.f0 * s_.pressure, s_.seed, pr_.state + 1, skip);
        std::vector<double> df(f.size());
        const Grains& g = sys_.grains();
        for (std::size_t k = 0; k < g.size(); ++k) {
          df[2 * k] = f[2 * k] - g.ext_fx[k];
          df[2 * k + 1] = f[2 * k + 1] - g.ext_fy[k];
        }
        store_eps(pr_.eps_state);
        pr_.static_failed = false;
        if (s_.method == StateMethod::hybrid) {
          StaticStateInfo info;
          Measurements mm;
          if (static_try(kNaN, &df, &f, info, mm)) {
            obs_.static_state(mm, kNaN, info, no_types());
            book_repeat(mm, info.relax_steps);
            if (obs_.stop_requested()) return StageStatus::interrupted;
            continue;
          }
          pr_.static_failed = true;
        }
        const double none[2] = {0.0, 0.0};
        predict(none, &df, false);
        set_external_forces(sys_, f);
      } else {
        clear_external_forces(sys_);  // final relaxation without the forces
        pr_.relaxing = true;
        pr_.static_failed = false;
      }
      sys_.compute_forces();
      store_eps(pr_.eps_state);
      pr_.in_state = true;
      pr_.state_steps = 0;
      check_now = true;  // already in equilibrium (f0 = 0): no step at all
    } else {
      step(steps_to_event(false));
      check_now = pr_.state_steps % s_.check_every == 0;
    }
    if (check_now) {
      Measurements mm;
      if (equilibrium(mm)) {
        pr_.in_state = false;
        obs_.state(mm, pr_.state_steps, kNaN, no_types(), pr_.static_failed);
        if (!pr_.relaxing) book_repeat(mm, pr_.state_steps);
        continue;  // the next repeat starts before any further step
      }
      if (pr_.state_steps >= s_.max_steps_per_state) {
        const std::string what = pr_.relaxing ? std::string("final relaxation")
                                              : "repeat " + std::to_string(pr_.state + 1);
        no_equilibrium(sys_, s_, name_, what, mm);
      }
    }
    if (obs_.stop_requested()) return StageStatus::interrupted;
  }
}

// docs/model.md §8: q stepped by dq on the contact network without inertia, each
// increment solved with consistent statuses and applied; the stage ends at the
// last target or where the stability range ends: the matrix is singular (a
// mode that is not local), no consistent status set exists, the increment
// needs more than max_events parts, the response jumps, the dynamic
// relaxation of the state reached rearranges it (a strain beyond kRelaxShare
// of the network's), the state fails the dynamic equilibrium check, or
// (require_positive) the symmetric part of the stiffness is not positive.

StageStatus Runner::static_method() {
  Cell& c = sys_.cell();
  if (!pr_.started) {
    pr_.started = true;
    pr_.q_start = pr_.q_target;
    // Start from the current state's stresses in equilibrium at q_start.
    control_lateral(sys_, s_, ref_);
    c.hold_stress(1, s_.pressure * (1.0 + pr_.q_start));
    sys_.compute_forces();
    obs_.series(m());
  }
  for (;;) {
    const double next = staircase_q(pr_.q_start, s_.dq, pr_.state + 1);
    const double slack = 1e-9 * std::abs(s_.dq);
    if (s_.dq > 0.0 ? next > s_.q_end() + slack : next < s_.q_end() - slack) {
      finish();
      return StageStatus::done;
    }
    // Cauchy stresses: sigma_1 = P, sigma_2 = P (1 + q); the step to the next
    // target (exact decimals, as in SIC).
    const double dsigma[2] = {0.0, s_.pressure * (next - pr_.q_target)};
    const double l2_before = sys_.cell().box(1);
    store_eps(pr_.eps_state);
    double eps_static[3] = {pr_.eps_state[0], pr_.eps_state[1], pr_.eps_state[2]};
    LoadStepOptions opt;
    opt.events = s_.status_changes == StatusChanges::events;
    opt.max_iterations = s_.max_status_iterations;
    opt.max_substeps = s_.max_events;
    const EngineState before = sys_.save();
    const IncrementResult inc = static_load_step(sys_, dsigma, opt);
    std::string end;
    // (The dynamics starts from the state the increment started from, not
    // from the parts of it the solves applied before failing.)
    if (!inc.converged && pr_.state > 0) sys_.restore(before);
    const bool bridged = !inc.converged && pr_.state > 0 && bridge(next, l2_before, inc.message, end);
    if (!inc.converged && !bridged && end.empty()) end = inc.message;
    if (end.empty()) c.hold_stress(1, s_.pressure * (1.0 + next));  // the exact target
    double deps2 = 0.0, relax_deps2 = 0.0, l2_static = l2_before;
    Measurements mm;
    Stability stab;
    std::uint64_t polish = 0;
    if (end.empty()) {
      // What the corrections left (a rattler caught in a cage, a contact whose
      // statuses contradict each other) is relaxed by the dynamic code at the
      // same stresses, if it exceeds the equilibrium criterion.
      l2_static = sys_.cell().box(1);
      store_eps(eps_static);
      if (!equilibrium(mm)) {
        sys_.cell().velocity[0] = sys_.cell().velocity[1] = 0.0;
        while (polish < s_.max_steps_per_state) {
          sys_.step();
          ++polish;
          if (polish % s_.check_every == 0 && equilibrium(mm)) break;
        }
        if (!is_equilibrium(mm, s_.tol)) mm = m();
      }
      deps2 = (l2_before - sys_.cell().box(1)) / ref_.l2;
      relax_deps2 = (l2_static - sys_.cell().box(1)) / ref_.l2;
      const double static_deps2 = deps2 - relax_deps2;
      stab = stability_of(static_network(sys_));
      // A response much larger than the last one: the network is about to fail.
      if (pr_.state > 0 && std::abs(deps2) > 20.0 * std::abs(pr_.last_deps2) &&
          std::abs(deps2) > 1e-9) {
        std::ostringstream os;
        os << "the response jumps: |d eps_2| = " << std::abs(deps2) << " against "
           << std::abs(pr_.last_deps2) << " for the increment before";
        end = os.str();
      } else if (std::abs(relax_deps2) > kRelaxShare * std::abs(static_deps2) &&
                 std::abs(relax_deps2) > 1e-9) {
        // The network did not carry the increment by itself: the dynamics from
        // the state it reached moved on (a rearrangement, or grains held as
        // local that were not). docs/model.md §8.
        std::ostringstream os;
        os << "the state the network reached rearranges: its dynamic relaxation adds d eps_2 = "
           << relax_deps2 << " to the network's " << static_deps2;
        end = os.str();
      } else if (!is_equilibrium(mm, s_.tol)) {
        std::ostringstream os;
        os << "the state reached is not in equilibrium, even after " << polish
           << " steps of dynamic relaxation (" << describe_equilibrium(mm, s_.tol) << ")";
        end = os.str();
      } else if (s_.require_positive && !stab.positive) {
        std::ostringstream os;
        os << "the symmetric part of the stiffness is not positive definite (" << stab.negative
           << " modes <= 0)";
        end = os.str();
      }
    }
    if (!end.empty()) {
      std::ostringstream os;
      os << "stability range ends at q = " << pr_.q_target << " (next target " << next << "): " << end;
      pr_.range_end = os.str();
      finish();
      return StageStatus::done;
    }
    // Type I: the network's own response; type II: what the relaxation added.
    pr_.type1_ok = true;
    for (int a = 0; a < 3; ++a) pr_.type1_next[a] = eps_static[a] - pr_.eps_state[a];
    const StrainTypes state_types = book_types(next - pr_.q_target, false);
    pr_.q_target = next;
    pr_.last_deps2 = deps2;
    pr_.recent_deps2.push_back(deps2);
    if (pr_.recent_deps2.size() > StageProgress::kTrendIncrements)
      pr_.recent_deps2.erase(pr_.recent_deps2.begin());
    ++pr_.state;
    StaticStateInfo info;
    info.step = inc;
    info.relax_steps = polish;
    info.bridged = bridged;
    info.relax_deps2 = relax_deps2;
    info.stability = stab;
    obs_.static_state(mm, pr_.q_target, info, state_types);
    obs_.series(mm);
    snapshot_if_due("state_");
    obs_.progress(fraction(), mm);
    if (obs_.stop_requested()) return StageStatus::interrupted;
  }
}

// docs/model.md §7f: simple shear at a constant rate. sigma_22 = P, axis 1 by
// lateral (sigma_11 = P or L_1 at rest), the tilt strain controlled at T' =
// +-shear_rate L_2^0 / tau (tau = sqrt(m / P)): the shear strain (T - T^0) /
// L_2^0, remaps included, changes at exactly that rate, towards gamma_max
// (reversed where gamma_max is below the stage's starting strain).
StageStatus Runner::shear() {
  Cell& c = sys_.cell();
  if (c.walls) {
    throw ParameterError(name_ + ".kind = \"shear\": must be a periodic sample (a walled box does not shear)");
  }
  const auto sign = [&] { return s_.gamma_max >= pr_.gamma_start ? 1.0 : -1.0; };
  if (!pr_.started) {
    pr_.started = true;
    store_eps(pr_.eps_stage);
    pr_.gamma_start = shear_strain(m(), ref_);
    control_lateral(sys_, s_, ref_);
    c.hold_stress(1, s_.pressure);
    obs_.series(m());
  }
  // (set again on a resumed stage: the controls are part of the saved cell,
  // and these are the same values)
  c.tilt_control = AxisControl::strain;
  c.tilt_acceleration = 0.0;
  c.tilt_velocity = sign() * s_.shear_rate * std::sqrt(s_.pressure) * ref_.l2;
  const double per_step = s_.shear_rate * std::sqrt(s_.pressure) * sys_.dt();
  for (;;) {
    const double g = shear_strain(m(), ref_);
    const double ahead = sign() * (s_.gamma_max - g);
    if (ahead <= 0.0) {
      c.tilt_velocity = 0.0;
      finish();
      return StageStatus::done;
    }
    // Up to the next row, or half the way to gamma_max (single steps at the end).
    std::uint64_t n = s_.record_every - pr_.steps % s_.record_every;
    const double half = 0.5 * ahead / per_step;
    if (half < static_cast<double>(n)) n = half > 1.0 ? static_cast<std::uint64_t>(half) : 1;
    step(n);
    if (obs_.stop_requested()) return StageStatus::interrupted;
  }
}

}  // namespace

StageStatus run_stage(System& sys, const StageSpec& spec, const std::string& name,
                      const Reference& ref, double q_prev, StageProgress& progress,
                      StageObserver& observer) {
  spec.validate(name);
  if (progress.done) return StageStatus::done;
  if (!progress.started && spec.kind != StageKind::shear) {
    set_tilt_control(sys, spec.tilt, name + ".tilt");
  }
  Runner r(sys, spec, name, ref, progress, observer);
  if (!progress.started && (spec.kind == StageKind::sic || spec.kind == StageKind::static_method)) {
    // The staircase starts at the previous SIC target, else at the measured q
    // rounded to a multiple of |dq| (q = 0 after an isotropic preparation).
    double q0 = q_prev;
    if (!std::isfinite(q0)) {
      const double q = measured_q(r.m(), spec, ref);
      q0 = std::round(q / std::abs(spec.dq)) * std::abs(spec.dq);
    }
    progress.q_target = q0;
  }
  switch (spec.kind) {
    case StageKind::src: return r.src();
    case StageKind::sic: return r.sic();
    case StageKind::creep: return r.creep();
    case StageKind::perturb: return r.perturb();
    case StageKind::static_method: return r.static_method();
    case StageKind::shear: return r.shear();
  }
  return StageStatus::done;
}

}  // namespace grains
