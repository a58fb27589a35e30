// Model and run parameters of the physics library, in reduced units (docs/model.md §1):
// lengths in a (largest diameter), masses in m (mass of a disk of diameter a),
// stresses in P (2D: force per unit length). Every struct has documented
// defaults and a validate() that names the offending field and its range.
// The allowed range of each user-facing field is a constant beside it (kX),
// read by validate() and by the study file's key table alike.
#pragma once
#include <cstdint>
#include <string>

#include "grains/core/range.hpp"

namespace grains {

// Lever arms of the tangential force (docs/model.md §3).
enum class LeverArm {
  radius,         // l = R (LAMMPS, YADE default; no ratcheting)
  contact_point,  // l = R - h/2 (exactly objective)
};

template <>
struct EnumNames<LeverArm> {
  static constexpr std::array<std::pair<LeverArm, std::string_view>, 2> values{
      {{LeverArm::radius, "radius"}, {LeverArm::contact_point, "contact_point"}}};
};

struct ContactParams {
  double kn = 1e4;    // K_N, normal stiffness (force per unit overlap)
  double kt = 1e4;    // K_T, tangential stiffness
  double mu = 0.5;    // Coulomb friction coefficient
  double zeta = 1.0;  // normal viscous damping, fraction of critical, [0, 1]
  LeverArm lever_arm = LeverArm::radius;
  double wall_mu = 0.0;  // grain-wall friction (walls only; 0: frictionless walls)
  static constexpr RealRange kMu = closed(0.0, 100.0);
  static constexpr RealRange kZeta = closed(0.0, 1.0);
  static constexpr RealRange kWallMu = closed(0.0, 100.0);
  void validate() const;
  bool operator==(const ContactParams&) const = default;
};

struct IntegrationParams {
  double dt = 0.0;          // exact time step; 0: dt_factor * T_c (docs/model.md §4)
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
  // A sheared periodic cell is remapped (its tilt T moved by L_1 towards 0,
  // System::remap) whenever |T| exceeds this fraction of L_1 (0.5: the least
  // sheared cell of the lattice; up to 1, fewer remaps of a cell whose
  // neighbour bins then narrow, as LAMMPS's box flips allow).
  double remap_tilt = 0.5;
  static constexpr RealRange kRemapTilt = closed(0.5, 1.0);
  // Domain boundaries fall on row blocks of System::kRowBlock = 64 grains.
  static constexpr int kMinDomainGrains = 64;
  static constexpr RealRange kDt = closed(0.0, 1e3);  // 0: from dt_factor; at most T_c (System)
  static constexpr RealRange kDtFactor = open_closed(0.0, 1.0);
  static constexpr IntRange kThreads{0, 1024};
  static constexpr RealRange kSkin = open_closed(0.0, 1.0);
  static constexpr IntRange kSortEvery = at_least(0);
  static constexpr RealRange kMaxOverlap = open_closed(0.0, 2.0);
  static constexpr IntRange kDomainGrains{kMinDomainGrains, 1000000};
  static constexpr RealRange kCellMassFactor = open_closed(0.0, 1e6);
  static constexpr RealRange kWallMassFactor = open_closed(0.0, 1e6);
  void validate() const;
  bool operator==(const IntegrationParams&) const = default;
};

// The control of a periodic cell's tilt (its shear, docs/model.md §5a) in a
// preparation or a stage: fixed (strain controlled at rest: the rectangle of
// the biaxial tests keeps its shape) or stress (sigma_12 held at 0 by the
// tilt's equation of motion; the equilibrium criterion then includes it), or
// automatic, the default: stress in a periodic cell, fixed between walls (a
// walled box does not shear).
enum class TiltControl { automatic, fixed, stress };

template <>
struct EnumNames<TiltControl> {
  static constexpr std::array<std::pair<TiltControl, std::string_view>, 3> values{
      {{TiltControl::automatic, "auto"}, {TiltControl::fixed, "fixed"}, {TiltControl::stress, "stress"}}};
};

// Equilibrium criterion (docs/model.md §7e): the two of the original studies.
enum class EquilibriumCriterion {
  max_force,  // series A: every grain's net force < tol_force aP, net torque < tol_torque a^2 P
  f2_ec,      // series B: f_2 <= tol_f2 aP and e_c <= tol_ec a^2 P
};

template <>
struct EnumNames<EquilibriumCriterion> {
  static constexpr std::array<std::pair<EquilibriumCriterion, std::string_view>, 2> values{
      {{EquilibriumCriterion::max_force, "max_force"}, {EquilibriumCriterion::f2_ec, "f2_ec"}}};
};

// Both criteria also ask every stress-controlled component within tol_stress
// (relative) of its target and the cell at rest: every stress-controlled side
// (or wall) moving at a strain rate |dL/dt| / L below tol_cell_rate / tau.
struct EquilibriumTolerances {
  EquilibriumCriterion criterion = EquilibriumCriterion::max_force;
  double force = 1e-4;   // aP, max_force
  double torque = 1e-4;  // a^2 P, max_force
  double f2 = 1e-5;      // aP, f2_ec
  double ec = 1e-8;      // a^2 P, f2_ec
  double stress = 1e-4;  // relative, both
  double cell_rate = 1e-6;  // 1/tau, both
  static constexpr RealRange kTolerance = open_closed(0.0, 1.0);  // each of them
  // prefix: "preparation" or "stage.2", for the keys of the messages
  void validate(const std::string& prefix = "preparation") const;
  bool operator==(const EquilibriumTolerances&) const = default;
};

}  // namespace grains
