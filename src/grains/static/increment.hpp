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
  // With events: the fraction of the increment at which the first gradual status
  // change happens (an elastic contact reaching the cone, a contact opening, a
  // gap closing); dq is valid up to it. 1 if none.
  double event_fraction = 1.0;
  std::string message;
};

// delta_sigma: increments of the prescribed stresses of the cell sides (only
// those that are unknowns count). net is updated: statuses and open contacts.
// events = false: every status change applies to the whole increment.
// events = true: only the immediate ones do (a sliding contact whose slip would
// reverse, a change at fraction ~0); the first gradual one is reported as
// event_fraction, for the caller to apply that fraction and go on from there.
IncrementResult static_increment(StaticNetwork& net, const double delta_sigma[2],
                                 int max_iterations = 20, bool events = false);

// A whole load increment on the system, sub-divided at every status change
// (event by event, at most max_substeps), each part solved, checked and
// applied. Counts add up over the parts; dq is left empty.
IncrementResult static_load_step(System& sys, const double delta_sigma[2], int max_iterations = 20,
                                 int max_substeps = 500);

}  // namespace grains
