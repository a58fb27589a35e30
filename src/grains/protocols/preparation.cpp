// Isotropic compression to equilibrium; see preparation.hpp.
#include "grains/protocols/preparation.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "grains/contact.hpp"
#include "grains/core/error.hpp"
#include "grains/system.hpp"

namespace grains {

void PreparationParams::validate() const {
  check_range(kPressure, pressure, "preparation.pressure");
  check_range(kMu, mu_prep, "preparation.mu");
  check_range(kMu, mu_test, "contact.mu");
  check_range(kZeta, zeta_prep, "preparation.zeta");
  check_range(kZeta, zeta_test, "contact.zeta");
  tol.validate("preparation");
  check_range(kMaxSteps, max_steps, "preparation.max_steps");
  check_range(kEvery, check_every, "preparation.check_every");
  check_range(kEvery, record_every, "preparation.record_every");
}

std::string describe_flags(unsigned flags) {
  std::string s;
  auto add = [&s](const char* t) { s += s.empty() ? t : std::string("; ") + t; };
  if (flags & kFlagNonFinite) add("a force, velocity or cell length became NaN or infinite");
  if (flags & kFlagOverlap) {
    add("an overlap exceeded max_overlap (IntegrationParams, 0.5 by default) of the smaller radius: "
        "the time step is too large or the stiffness too low for the load (lower "
        "integration.dt_factor, or raise contact.kappa)");
  }
  if (flags & kFlagCellTooSmall) add("a cell side shrank below twice the neighbour cutoff 2 (2 R_max + skin)");
  if (flags & kFlagWallOutside) {
    add("a wall came within a neighbour cutoff of its container's edge (the sample expanded far "
        "beyond its initial box: a wall was pushed out, check the stresses and cell.wall_mass_factor)");
  }
  return s;
}

void check_stable(const System& sys) {
  if (sys.flags() == 0) return;
  std::ostringstream s;
  s << "simulation unstable at step " << sys.steps() << " (t = " << sys.time()
    << ", cell " << sys.cell().length[0] << " x " << sys.cell().length[1]
    << "): " << describe_flags(sys.flags());
  // Where: the first grain with a non-finite value, the deepest listed overlap.
  const Grains& g = sys.grains();
  for (std::size_t k = 0; k < g.size(); ++k) {
    if (!std::isfinite(g.sx()[k] + g.sy()[k] + g.ux()[k] + g.uy()[k] + g.omega()[k] + g.fx[k] + g.fy[k])) {
      s << "; grain " << g.id[k] << " has a non-finite position, velocity or force";
      break;
    }
  }
  const PairList& pl = sys.pairs();
  double worst = 0.0, worst_h = 0.0;
  std::uint32_t wi = 0, wj = 0;
  for (std::uint32_t i = 0; i + 1 < pl.start.size(); ++i) {
    for (std::uint32_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
      const std::uint32_t j = pl.j[p];
      const Vec2 r = sys.branch(i, p);
      const double h = g.radius()[i] + g.radius()[j] - std::sqrt(dot(r, r));
      const double rel = h / std::min(g.radius()[i], g.radius()[j]);
      if (std::isfinite(rel) && rel > worst) {
        worst = rel;
        worst_h = h;
        wi = g.id[i];
        wj = g.id[j];
      }
    }
  }
  if (worst > 0.0) {
    s << "; deepest overlap h = " << worst_h << " between grains " << wi << " and " << wj << " ("
      << worst << " of the smaller radius)";
  }
  double min_mass = 1e300;
  for (double r : g.radius()) min_mass = std::min(min_mass, disk_mass(r));
  const double tc = contact_period(sys.contact().kn, min_mass);
  s << ". Likely cause: ";
  if (sys.flags() & (kFlagNonFinite | kFlagOverlap)) {
    s << "the time step dt = " << sys.dt() << " = " << sys.dt() / tc
      << " T_c is too large for the stiffness K_N = " << sys.contact().kn
      << " (integration.dt_factor <= 0.05 is stable; 0.02 is the default), or the load is too "
         "fast or too strong for kappa (raise contact.kappa, lower the strain rate gamma)";
  } else {
    s << "the cell was compressed far beyond the packing (a pressure much larger than kappa allows, "
         "or a strain too large for the sample)";
  }
  throw SimulationError(s.str());
}

void set_tilt_control(System& sys, TiltControl control, const std::string& key) {
  Cell& cell = sys.cell();
  if (control == TiltControl::automatic) control = cell.walls ? TiltControl::fixed : TiltControl::stress;
  if (control == TiltControl::stress) {
    require(!cell.walls, key, std::string("\"stress\""), "\"fixed\" between walls (a walled box does not shear)");
    cell.tilt_control = AxisControl::stress;
    cell.target_shear = 0.0;
    return;
  }
  cell.tilt_control = AxisControl::strain;
  cell.tilt_velocity = cell.tilt_acceleration = 0.0;
}

namespace {
// Only where it changes: a run whose zeta_prep is the test's keeps its bits.
void set_damping(System& sys, double zeta) {
  if (sys.contact().zeta != zeta) sys.set_zeta(zeta);
}
}  // namespace

PreparationResult prepare_isotropic(System& sys, const PreparationParams& params,
                                    const RecordObserver& on_record) {
  PreparationProgress progress;
  return prepare_isotropic(sys, params, on_record, progress, {});
}

PreparationResult prepare_isotropic(System& sys, const PreparationParams& params,
                                    const RecordObserver& on_record, PreparationProgress& pr,
                                    const std::function<bool()>& stop) {
  params.validate();
  if (!pr.started) {
    Cell& cell = sys.cell();
    for (int a = 0; a < 2; ++a) cell.hold_stress(a, params.pressure);  // cell sides or walls
    set_tilt_control(sys, params.tilt, "preparation.tilt");
    sys.set_mu(params.mu_prep);
    set_damping(sys, params.zeta_prep);
    sys.compute_forces();
    pr.test_mu = params.mu_test == params.mu_prep && params.zeta_test == params.zeta_prep;
    pr.steps = 0;
    pr.started = true;
    if (on_record) on_record(measure(sys, params.pressure), false);
  }
  PreparationResult res;
  while (pr.steps < params.max_steps) {
    // Up to the next check or record in one call (one parallel region); run
    // stops at the first step that raises a flag, so that the diagnosis
    // names the first bad state.
    const std::uint64_t n = std::min({params.check_every - pr.steps % params.check_every,
                                      params.record_every - pr.steps % params.record_every,
                                      params.max_steps - pr.steps});
    pr.steps += sys.run(n);
    check_stable(sys);
    const bool check = pr.steps % params.check_every == 0;
    const bool record = pr.steps % params.record_every == 0;
    if (!check && !record) continue;
    const Measurements m = measure(sys, params.pressure);
    if (record && on_record) on_record(m, false);
    if (check && is_equilibrium(m, params.tol)) {
      if (pr.test_mu) {
        res.equilibrium = true;
        break;
      }
      // The cone widens (or narrows): equilibrium holds again unless mu <
      // mu_prep (the damping does not act at rest).
      sys.set_mu(params.mu_test);
      set_damping(sys, params.zeta_test);
      sys.compute_forces();
      pr.test_mu = true;
      if (is_equilibrium(measure(sys, params.pressure), params.tol)) {
        res.equilibrium = true;
        break;
      }
    }
    if (stop && stop()) {
      res.interrupted = true;
      res.steps = pr.steps;
      return res;
    }
  }
  res.steps = pr.steps;
  if (!pr.test_mu) {
    sys.set_mu(params.mu_test);
    set_damping(sys, params.zeta_test);
    sys.compute_forces();
    pr.test_mu = true;
  }
  res.final = measure(sys, params.pressure);
  if (on_record) on_record(res.final, true);
  return res;
}

}  // namespace grains
