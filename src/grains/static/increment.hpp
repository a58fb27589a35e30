// The static method (docs/model.md §8), second part: one load increment on the contact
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

#include "grains/static/solver.hpp"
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
  // What that first gradual change is (with events).
  enum class Event { none, to_sliding, opening, closing } event = Event::none;
  std::size_t frozen = 0;       // contacts left in a status after changing back and forth
  // Grains held as local mechanisms (docs/model.md §8): a grain free to spin
  // (its rotation), the grains of a local zero mode of the stiffness (all of
  // their unknowns). Not the end of the range; summed over the parts of a
  // load step (static_load_step).
  std::size_t held = 0;
  std::size_t substeps = 0;     // parts solved and applied (static_load_step)
  int corrections = 0;          // of them, increments at constant load (static_load_step)
  double imbalance = 0.0;       // left at the end, relative (static_load_step)
  std::string message;
  // Adds the counts of another increment (solves, status changes, frozen, held).
  void add_counts(const IncrementResult& o) {
    iterations += o.iterations;
    to_sliding += o.to_sliding;
    to_elastic += o.to_elastic;
    opened += o.opened;
    closed += o.closed;
    frozen += o.frozen;
    held += o.held;
  }
};

// Leaves out the rattlers of net (net.rattler: grains that carry no force) and
// their contacts.
void remove_rattlers(StaticNetwork& net);

// The linear system of an increment on net (rattlers removed): the kept
// unknowns and rows, the grains' (a rattler's decoupled: a diagonal entry),
// less the translation of one grain in a periodic cell, then the cell (or
// wall) unknowns.
struct Reduced {
  std::vector<Eigen::Index> keep;  // net.dofs() entries: row/column kept, or -1
  Eigen::Index m = 0, mg = 0;      // kept unknowns, of which grain unknowns
  Eigen::SparseMatrix<double> K;   // dR/dq on them
  std::size_t pinned = 0;          // the grain whose translation is held
};
Reduced reduced(const StaticNetwork& net);

// Whether the symmetric part of the stiffness (−dR/dq) on the admissible
// modes (rattlers and their contacts left out, the rigid translation
// removed; the cell unknowns included) is positive definite: counted from the
// pivots of its LDLᵀ factorization (Sylvester's law of inertia).
struct Stability {
  bool positive = true;
  std::size_t negative = 0;  // eigenvalues <= 0
  double min_pivot = 1.0;    // smallest pivot of the grain block / the largest
};
Stability stability_of(const StaticNetwork& net);

// delta_sigma: increments of the prescribed stresses of the cell sides (only
// those that are unknowns count). net is updated: statuses and open contacts.
// events = false: every status change applies to the whole increment.
// events = true: only the immediate ones do (a sliding contact whose slip would
// reverse, a change at fraction ~0); the first gradual one is reported as
// event_fraction, for the caller to apply that fraction and go on from there.
// shared: a solver kept from solve to solve (its factorization preconditions
// the next systems); null: one of its own.
// dforce (fx, fy per grain; null: none): increments of external forces on
// the grains, the other kind of load (forces on rattlers cannot be carried
// and are left out; in a periodic cell their resultant must be zero).
IncrementResult static_increment(StaticNetwork& net, const double delta_sigma[2],
                                 int max_iterations = 20, bool events = false,
                                 StaticSolver* shared = nullptr,
                                 const std::vector<double>* dforce = nullptr);

struct LoadStepOptions {
  // true: the step is cut at every gradual status change (event by event),
  // each part solved, checked and applied: the path of the network exactly.
  // false: the statuses are iterated over the whole step (a change counts
  // from its start), which is cut in halves where they do not settle.
  bool events = false;
  int max_iterations = 20;  // solves per part until the statuses are consistent
  int max_substeps = 500;   // parts per step
  // Afterwards, while the largest out-of-balance force (or torque / radius)
  // exceeds tolerance x the mean normal force (or a cell balance tolerance x
  // A sigma), at most max_corrections increments at constant load.
  double tolerance = 1e-7;
  int max_corrections = 5;
};

// A whole load increment on the system, as options say. Counts add up over
// the parts; dq is left empty.
IncrementResult static_load_step(System& sys, const double delta_sigma[2],
                                 const LoadStepOptions& options = {},
                                 StaticSolver* shared = nullptr,
                                 const std::vector<double>* dforce = nullptr);

}  // namespace grains
