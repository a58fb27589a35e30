// Study file (TOML) <-> plain config structs: parse with `--set key=value`
// overrides, validate against the documented ranges, and write every key back.
// Reduced units throughout (docs/model.md §1): a = largest diameter, m = mass of a disk
// of diameter a, P = confining pressure. docs/config.md is the user reference.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "grains/core/error.hpp"

namespace grains::io {

// [sample]: the grains, generated from a seed or read from a file.
struct SampleConfig {
  std::int64_t n = 1400;  // number of disks, [2, 1e8]
  std::int64_t seed = 1;  // random generator seed, >= 0
  std::string from;       // .h5 or .txt sample to start from; empty: generate a gas
  std::string boundary = "periodic";  // "periodic" (deformable cell) or "walls" (docs/model.md §5b)
  bool operator==(const SampleConfig&) const = default;
};

// [contact]: grain-grain contact law during the tests (docs/model.md §3).
struct ContactConfig {
  double kappa = 1e4;                // K_N / P, [1, 1e9]
  double kt_ratio = 1.0;             // K_T / K_N, [0, 10]
  double mu = 0.5;                   // Coulomb friction during tests, [0, 100]
  double zeta = 1.0;                 // normal damping, fraction of critical, [0, 1]
  std::string lever_arm = "radius";  // "radius" (l = R) or "contact_point" (l = R - h/2)
  double wall_mu = 0.0;              // grain-wall friction (walls only), [0, 100]
  bool operator==(const ContactConfig&) const = default;
};

// [integration]: time step and parallel run settings (docs/model.md §4).
struct IntegrationConfig {
  double dt_factor = 0.02;   // dt = dt_factor * T_c, T_c = 2 pi sqrt(m_min / (2 K_N)), (0, 0.2]
  std::int64_t threads = 0;  // OpenMP threads, 0: all cores, [0, 1024]
  double skin = 0.1;         // Verlet skin in units of a, (0, 1]
  std::int64_t domain_grains = 256;  // grains per force domain (fixes the summation order), [64, 1e6]
  bool operator==(const IntegrationConfig&) const = default;
};

// [cell]: the periodic deformable cell (docs/model.md §5a).
struct CellConfig {
  double mass_factor = 0.01;      // M_cell / total grain mass, (0, 1e6]
  double wall_mass_factor = 0.1;  // mass of each wall / total grain mass, (0, 1e6]
  bool operator==(const CellConfig&) const = default;
};

// [preparation]: isotropic compression of a granular gas (docs/model.md §7a, §7e).
struct PreparationConfig {
  double mu = 0.15;                   // friction during the compression, [0, 100]
  double phi_gas = 0.2;               // solid fraction of the initial gas, (0, 0.5]
  double pressure = 1.0;              // confining pressure P, (0, 1e6]
  double tol_force = 1e-4;            // largest net force at equilibrium, units of aP, (0, 1]
  double tol_torque = 1e-4;           // largest net torque, units of a^2 P, (0, 1]
  double tol_stress = 1e-4;           // relative stress error, (0, 1]
  std::int64_t max_steps = 20000000;  // give up (with a diagnosis) after that many, [1, 1e12]
  std::int64_t check_every = 200;     // steps between equilibrium checks, [1, 1e9]
  std::int64_t record_every = 2000;   // steps between rows of series.csv, [1, 1e9]
  bool operator==(const PreparationConfig&) const = default;
};

// One [[stage]] table (docs/model.md §7b-7d). Which keys apply depends on `kind`; the
// others keep their defaults and are not written back.
struct StageConfig {
  std::string kind = "src";  // "src", "sic", "creep", "perturb" or "static"
  // every kind
  std::int64_t record_every = 1000;            // steps between rows of series.csv
  std::int64_t check_every = 100;              // steps between equilibrium checks
  std::int64_t max_steps_per_state = 10000000; // a state not in equilibrium by then stops the run
  double tol_force = 1e-4;                     // equilibrium: largest net force, aP
  double tol_torque = 1e-4;                    // equilibrium: largest net torque, a^2 P
  double tol_stress = 1e-4;                    // equilibrium: relative stress error
  // src
  double gamma = 1e-3;             // inertia parameter d eps_2/dt sqrt(m/P)
  double eps2_max = 0.03;          // the stage ends at this eps_2
  std::vector<double> creep_at;    // eps_2 values where a creep episode starts
  bool resume_after_creep = true;  // go on with SRC after each creep episode
  std::vector<double> snapshot_at; // eps_2 values of snapshots
  // sic
  double dq = 0.01;                      // step of q; negative: unloading
  double q_max = 0.5;                    // last q of a loading stage (dq > 0)
  double q_min = 0.0;                    // last q of an unloading stage (dq < 0)
  std::string stress_measure = "cauchy"; // "cauchy" or "nominal"
  double max_strain_per_state = 0.05;    // a SIC state straining more flows: the stage ends
  std::int64_t snapshot_every = 0;       // snapshot every that many states / repeats; 0: none
  // static (uses dq, q_max, q_min, snapshot_every, tol_*)
  std::int64_t max_status_iterations = 20; // solves per part until the statuses are consistent
  std::int64_t max_events = 500;           // parts (status changes) per increment
  bool require_positive = false;           // end the range where the symmetric part is not PD
  std::string status_changes = "iterate";  // "iterate" (over the whole increment) or "events"
  // perturb
  double f0 = 2.5e-3;        // force components uniform in [-f0, f0], aP
  std::int64_t repeats = 10; // number of random force sets
  std::int64_t seed = 1;     // seed of the random forces
  bool operator==(const StageConfig&) const = default;
};

// One study file.
struct Study {
  SampleConfig sample;
  ContactConfig contact;
  IntegrationConfig integration;
  CellConfig cell;
  PreparationConfig preparation;
  std::vector<StageConfig> stages;  // [[stage]] tables, run in order
  bool operator==(const Study&) const = default;
};

// Every user error in a study file or an override: unknown key, wrong type,
// out of range, malformed TOML, unreadable file. The message is complete.
class ConfigError : public grains::ParameterError {
 public:
  using ParameterError::ParameterError;
};

// Parses a study from TOML text, applies the overrides ("section.key=value",
// later ones win, file values lose) and checks every value. Keys absent from
// the text keep their defaults. source_name prefixes TOML syntax errors.
Study parse_study(std::string_view toml_text, const std::vector<std::string>& overrides = {},
                  std::string_view source_name = "study");

// Reads and parses a study file; a missing or unreadable file is a ConfigError
// naming the path.
Study load_study(const std::filesystem::path& path, const std::vector<std::string>& overrides = {});

// All defaults (the values documented in docs/config.md).
Study default_study();

// Every key, defaults included, in section order; the first lines are comments
// giving the program version and the seed. parse_study(to_toml(s, v)) == s.
std::string to_toml(const Study& s, std::string_view program_version);

// Throws ConfigError for the first value out of its range, in key order.
void validate(const Study& s);

// Description of one key, from the same table that parse and validate use
// (for documentation, `--help`-style listings and the docs test).
struct KeyInfo {
  std::string section;        // "contact"; "stage" for [[stage]] keys
  std::string name;           // "kappa"
  std::string type;           // "integer", "float" or "string"
  std::string default_value;  // as written by to_toml, e.g. "10000.0", "\"radius\""
  std::string allowed;        // e.g. "[1, 1e+09]", ">= 0", "one of \"radius\", \"contact_point\""
  std::string unit;           // e.g. "a", "aP"; empty for dimensionless
  std::string doc;            // one line
  std::string kinds;          // [[stage]] keys: the kinds they apply to ("src, sic"); else empty
};

// Every key of a study file, in the order to_toml writes them, then the
// [[stage]] keys.
std::vector<KeyInfo> study_keys();

}  // namespace grains::io
