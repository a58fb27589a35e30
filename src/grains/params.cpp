// Validation of the library parameters (names are the library field names;
// the config layer checks user keys with their own names first).
#include "grains/params.hpp"

#include <cmath>
#include <string>

#include "grains/core/error.hpp"

namespace grains {

void ContactParams::validate() const {
  require(std::isfinite(kn) && kn > 0.0, "contact.kn", kn, "> 0");
  require(std::isfinite(kt) && kt >= 0.0, "contact.kt", kt, ">= 0");
  check_range(kMu, mu, "contact.mu");
  check_range(kZeta, zeta, "contact.zeta");
  check_range(kWallMu, wall_mu, "contact.wall_mu");
}

void IntegrationParams::validate() const {
  check_range(kDt, dt, "integration.dt");
  check_range(kDtFactor, dt_factor, "integration.dt_factor");
  check_range(kSkin, skin, "integration.skin");
  check_range(kThreads, threads, "integration.threads");
  check_range(kSortEvery, sort_every, "integration.sort_every");
  check_range(kMaxOverlap, max_overlap, "integration.max_overlap");
  check_range(kDomainGrains, domain_grains, "integration.domain_grains");
  check_range(kRemapTilt, remap_tilt, "cell.remap_tilt");
  check_range(kWallMassFactor, wall_mass_factor, "cell.wall_mass_factor");
  check_range(kCellMassFactor, cell_mass_factor, "cell.mass_factor");
}

void EquilibriumTolerances::validate(const std::string& prefix) const {
  check_range(kTolerance, force, prefix + ".tol_force");
  check_range(kTolerance, torque, prefix + ".tol_torque");
  check_range(kTolerance, stress, prefix + ".tol_stress");
  check_range(kTolerance, f2, prefix + ".tol_f2");
  check_range(kTolerance, ec, prefix + ".tol_ec");
  check_range(kTolerance, cell_rate, prefix + ".tol_cell_rate");
}

}  // namespace grains
