// The static method (SPEC §8), second part: one load increment on the contact
// network without inertia. From an equilibrium state, solve J Δq = −R(0) − ΔR
// for the increments of the grains' displacements and rotations and of the
// stress-controlled cell sides (rattlers left out, the rigid translation
// removed by holding one grain), then check every contact's status and
// re-solve until none changes:
//   elastic whose trial force leaves the Coulomb cone -> sliding (sign of F_T),
//   sliding whose slip would reverse (|F_T| would fall)  -> elastic,
//   a contact whose normal force would become negative  -> open (removed),
//   a listed pair whose gap would close                 -> a new elastic contact.
#pragma once
#include <string>
#include <vector>

#include "grains/static/stiffness.hpp"

namespace grains {

struct IncrementResult {
  bool converged = false;       // statuses consistent
  bool singular = false;        // the matrix could not be factorized
  int iterations = 0;           // solves made
  std::size_t sliding = 0, opened = 0, closed = 0, to_sliding = 0, to_elastic = 0;
  std::vector<double> dq;       // net.dofs() increments (0 for rattlers)
  std::string message;
};

// delta_sigma: increments of the prescribed stresses of the cell sides (only
// those that are unknowns count). net is updated: statuses and open contacts.
IncrementResult static_increment(StaticNetwork& net, const double delta_sigma[2],
                                 int max_iterations = 20);

}  // namespace grains
