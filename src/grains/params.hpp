// Model and run parameters of the physics library, in reduced units (docs/model.md §1):
// lengths in a (largest diameter), masses in m (mass of a disk of diameter a),
// stresses in P (2D: force per unit length). Every struct has documented
// defaults and a validate() that names the offending field and its range.
#pragma once
#include <cstdint>
#include <string>

namespace grains {

// Lever arms of the tangential force (docs/model.md §3).
enum class LeverArm {
  radius,         // l = R (LAMMPS, YADE default; no ratcheting)
  contact_point,  // l = R - h/2 (exactly objective)
};

const char* to_string(LeverArm l);
LeverArm lever_arm_from_string(const std::string& s);  // throws ParameterError

struct ContactParams {
  double kn = 1e4;    // K_N, normal stiffness (force per unit overlap)
  double kt = 1e4;    // K_T, tangential stiffness
  double mu = 0.5;    // Coulomb friction coefficient
  double zeta = 1.0;  // normal viscous damping, fraction of critical, [0, 1]
  LeverArm lever_arm = LeverArm::radius;
  double wall_mu = 0.0;  // grain-wall friction (walls only; 0: frictionless walls)
  void validate() const;
};

struct IntegrationParams {
  double dt = 0.0;          // time step; 0: dt_factor * T_c (docs/model.md §4)
  double dt_factor = 0.02;  // dt = dt_factor * T_c, T_c = 2 pi sqrt(m_min / (2 K_N))
  double skin = 0.1;        // Verlet skin, in units of a
  int threads = 0;          // OpenMP threads; 0: all cores
  int sort_every = 50;      // spatial re-sort of grains every that many list rebuilds (0: never)
  double max_overlap = 0.5; // overlap h above this fraction of the smaller radius stops the run
  double cell_mass_factor = 0.01;  // M_cell of stress-controlled sides / total grain mass
  // Mass of each wall / total grain mass. Heavier than the cell's sides: a wall
  // takes the viscous forces of all its contacts, and the explicit scheme needs
  // (sum of their damping coefficients) dt / M_wall well below 2.
  double wall_mass_factor = 0.1;
  // Grains per domain of the force stage (about; the count is a power of two).
  // Fixes the summation order, so results depend on it, never on `threads`;
  // threads beyond the number of domains idle in the force stage. The domains
  // are also the units of work the threads share out (system.cpp): 256 gives
  // 16 of them to 5600 grains, enough to balance two uneven cores (it was 512
  // before 2026-12-13: the same physics, other bits for n >= 1024).
  int domain_grains = 256;
  // Domain boundaries fall on row blocks of System::kRowBlock = 64 grains.
  static constexpr int kMinDomainGrains = 64;
  void validate() const;
};

// Equilibrium criterion (docs/model.md §7e), in units of aP, a^2 P and relative.
struct EquilibriumTolerances {
  double force = 1e-4;
  double torque = 1e-4;
  double stress = 1e-4;
  void validate() const;
};

}  // namespace grains
