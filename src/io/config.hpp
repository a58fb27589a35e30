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
#include "grains/params.hpp"
#include "grains/protocols/biaxial.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/sample.hpp"
#include "io/vtk.hpp"

namespace grains::io {

// A study is made of the library's own parameter structs wherever one exists
// ([integration] and [cell] are IntegrationParams, [preparation] is
// PreparationParams, each [[stage]] is a StageSpec): their defaults and the
// ranges beside them (grains/params.hpp, protocols/*.hpp) are the only ones.
// The sections without a library twin take their defaults and ranges
// from the library too. Every key is bound to its field in config.cpp's key
// table; io/study_params.hpp turns a study into what the library runs.

// [sample]: the grains, generated from a seed or read from a file; with
// preparation.phi_gas (stored here: it describes the generated gas).
struct SampleConfig {
  std::int64_t n = kGasGrainsDefault;  // number of disks (kGasGrains)
  std::int64_t seed = 1;               // random generator seed, >= 0
  std::string from;                    // .h5 or .txt sample to start from; empty: generate a gas
  Boundary boundary = Boundary::periodic;  // deformable periodic cell or four walls (docs/model.md §5b)
  double phi_gas = kGasSolidFractionDefault;  // solid fraction of the generated gas
  // Refuse a study whose estimated memory exceeds the memory available
  // (io::check_memory); false: run anyway.
  bool check_memory = true;
  bool operator==(const SampleConfig&) const = default;
};

// [contact]: the contact law during the tests (docs/model.md §3), in the
// dimensionless form of the study file: K_N = kappa P, K_T = kt_ratio K_N.
// Defaults are the library's (ContactParams at the default pressure).
struct ContactConfig {
  double kappa = ContactParams{}.kn / PreparationParams{}.pressure;  // K_N / P
  double kt_ratio = ContactParams{}.kt / ContactParams{}.kn;          // K_T / K_N
  double mu = ContactParams{}.mu;  // Coulomb friction during the tests
  double zeta = ContactParams{}.zeta;
  LeverArm lever_arm = ContactParams{}.lever_arm;
  double wall_mu = ContactParams{}.wall_mu;
  static constexpr RealRange kKappa = closed(1.0, 1e9);
  static constexpr RealRange kKtRatio = closed(0.0, 10.0);
  bool operator==(const ContactConfig&) const = default;
};

// [output]: how the files of a run are written (docs/file-formats.md).
struct OutputConfig {
  VtpEncoding vtp = VtpEncoding::binary;  // the snapshots' ParaView files
  bool operator==(const OutputConfig&) const = default;
};

// One study file. Three library fields are not keys and keep their defaults
// here: each stage's pressure and the preparation's mu_test and zeta_test,
// which io/study_params.hpp sets from preparation.pressure, contact.mu and
// contact.zeta.
struct Study {
  SampleConfig sample;
  ContactConfig contact;
  IntegrationParams integration;    // [integration] and [cell]
  PreparationParams preparation;    // [preparation]
  OutputConfig output;              // [output]
  std::vector<StageSpec> stages;    // [[stage]] tables, run in order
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
