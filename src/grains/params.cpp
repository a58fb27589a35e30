// Validation of the library parameters (names are the library field names;
// the config layer checks user keys with their own names first).
#include "grains/params.hpp"

#include <cmath>
#include <string>

#include "grains/core/error.hpp"

namespace grains {

const char* to_string(LeverArm l) {
  return l == LeverArm::radius ? "radius" : "contact_point";
}

LeverArm lever_arm_from_string(const std::string& s) {
  if (s == "radius") return LeverArm::radius;
  if (s == "contact_point") return LeverArm::contact_point;
  throw ParameterError("contact.lever_arm = \"" + s + "\": must be one of \"radius\", \"contact_point\"");
}

void ContactParams::validate() const {
  require(std::isfinite(kn) && kn > 0.0, "contact.kn", kn, "> 0");
  require(std::isfinite(kt) && kt >= 0.0, "contact.kt", kt, ">= 0");
  require(std::isfinite(mu) && mu >= 0.0, "contact.mu", mu, ">= 0");
  require(zeta >= 0.0 && zeta <= 1.0, "contact.zeta", zeta, "in [0, 1]");
  require(std::isfinite(wall_mu) && wall_mu >= 0.0, "contact.wall_mu", wall_mu, ">= 0");
}

void IntegrationParams::validate() const {
  require(std::isfinite(dt) && dt >= 0.0, "integration.dt", dt, ">= 0 (0: from dt_factor)");
  require(dt_factor > 0.0 && dt_factor <= 1.0, "integration.dt_factor", dt_factor, "in (0, 1]");
  require(skin > 0.0 && skin <= 1.0, "integration.skin", skin, "in (0, 1]");
  require(threads >= 0 && threads <= 1024, "integration.threads", threads, "in [0, 1024]");
  require(sort_every >= 0, "integration.sort_every", sort_every, ">= 0");
  require(max_overlap > 0.0 && max_overlap <= 2.0, "integration.max_overlap", max_overlap, "in (0, 2]");
  require(domain_grains >= kMinDomainGrains, "integration.domain_grains", domain_grains,
          ">= " + std::to_string(kMinDomainGrains));
  require(wall_mass_factor > 0.0 && wall_mass_factor <= 1e6, "cell.wall_mass_factor", wall_mass_factor, "in (0, 1e6]");
  require(cell_mass_factor > 0.0 && cell_mass_factor <= 1e6, "cell.mass_factor", cell_mass_factor, "in (0, 1e6]");
}

void EquilibriumTolerances::validate() const {
  require(force > 0.0 && force <= 1.0, "preparation.tol_force", force, "in (0, 1]");
  require(torque > 0.0 && torque <= 1.0, "preparation.tol_torque", torque, "in (0, 1]");
  require(stress > 0.0 && stress <= 1.0, "preparation.tol_stress", stress, "in (0, 1]");
}

}  // namespace grains
