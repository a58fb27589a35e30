// A parsed study -> the library's parameters and samples: the one mapping
// used by `grains run`, `prepare`, `render`, `bench` (and the bindings), so
// that no driver converts keys by hand. Also the model parameters a sample
// file carries as attributes, written and read back by the same table.
#pragma once
#include <cstddef>
#include <filesystem>
#include <string>

#include "grains/params.hpp"
#include "grains/protocols/biaxial.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/sample.hpp"
#include "io/config.hpp"
#include "io/hdf5_sample.hpp"

namespace grains::io {

// K_N = kappa P, K_T = kt_ratio K_N, and the rest of [contact]; mu is the
// given friction (the preparation's or the tests').
ContactParams contact_params(const Study& s, double mu);
// The same with the tests' friction, contact.mu.
ContactParams contact_params(const Study& s);
IntegrationParams integration_params(const Study& s);
// [preparation], with mu_test = contact.mu; validated.
PreparationParams preparation_params(const Study& s);
// Stage k (from 0), with the study's pressure.
StageSpec stage_spec(const Study& s, std::size_t k);

// Root attribute of a prepared sample file: 1 if the preparation reached
// equilibrium, 0 for the last state of one that did not (prepared.failed.h5,
// sample.failed.h5). Absent (older files, snapshots): not known.
inline constexpr const char* kEquilibriumAttribute = "equilibrium";

// A .h5 or .txt sample; ParameterError naming sample.from if it does not
// exist, or if it is marked as the state of a failed preparation.
SampleState load_sample(const std::filesystem::path& from);
// The study's sample: [sample] from, else a gas at phi_gas, in a periodic cell
// or between walls ([sample] boundary).
SampleState study_sample(const Study& s);

// Memory a run of n grains needs, estimated before anything is allocated:
// kRunBytesPerGrain covers the engine's arrays, the Verlet list of a dense
// packing (about four pairs per grain within the skin) and a measurement's
// transient arrays (measured: 340 bytes per grain in a gas, the engine
// about 280 in a dense packing; a run of 10^6 disks peaks at 362, its
// snapshots and checkpoints written from the engine; 1111 before they
// stopped copying the state; docs/performance.md, "A study of 10^6
// disks"), with a margin for denser pair lists and walls.
inline constexpr std::uint64_t kRunBytesPerGrain = 700;
inline constexpr std::uint64_t kRunBaseBytes = 64ull << 20;
std::uint64_t estimated_run_bytes(std::size_t n);
// MemAvailable of /proc/meminfo in bytes; 0 where it cannot be read.
std::uint64_t available_memory_bytes();
// Throws ParameterError naming sample.n, the estimate and the memory
// available when the estimate exceeds it, unless sample.check_memory = false.
void check_memory(const Study& s, std::size_t n);

// A periodic cell's stress-controlled sides have the mass cell.mass_factor x
// the grains' total mass, and the grains' damping brakes them in a time that
// grows as mass_factor x n (docs/theory.md, the periodic cell; measured in
// docs/performance.md): beyond kRingingCellMass the sides ring, the controlled stresses
// wander from their targets and a preparation takes several times longer.
// Returns the note that says so for a run of n grains, empty below that or
// between walls (whose masses are wall_mass_factor's).
inline constexpr double kRingingCellMass = 1000.0;
std::string cell_mass_note(double mass_factor, std::size_t n, bool walls);

// The model of a run as root attributes of its sample and snapshot files
// (kappa, kt_ratio, mu, zeta, lever_arm, wall_mu, pressure, mu_prep,
// dt_factor, seed, version), plus the time step dt in force.
Attributes model_attributes(const Study& s, double dt);
// The study those attributes describe: the keys written by model_attributes,
// the defaults (default_study()) where a file has none.
Study model_from_attributes(const Attributes& a);

}  // namespace grains::io
