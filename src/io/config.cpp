// Study file parsing, overrides, validation and writing.
// Every key is described once, in study_key_table(): section, name, kind,
// accessor into Study, allowed range, unit and doc line. parse_study, validate,
// to_toml, the unknown-key messages and study_keys() all read that one table,
// so a new key is one new line there (plus its struct field and docs row).
#include "io/config.hpp"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <charconv>
#include <fstream>
#include <limits>
#include <sstream>
#include <system_error>
#include <type_traits>
#include <utility>
#include <variant>

#include "grains/params.hpp"

namespace grains::io {
namespace {

// Storage of one key inside its owner (Study for the sections, StageSpec for
// the [[stage]] keys): a reference to the field, any depth of members down.
template <class T, class Owner>
struct Field {
  T& (*ref)(Owner&);
  const T& (*get)(const Owner&);
};

// An integer field of any integer type, read and written as int64 (the type
// of TOML integers); the range is checked before a value is stored.
template <class Owner>
struct IntField {
  std::int64_t (*get)(const Owner&);
  void (*set)(Owner&, std::int64_t);
};

// An enumerated field: its name (EnumNames<E>) read and written.
template <class Owner>
struct EnumField {
  std::string_view (*get)(const Owner&);
  bool (*set)(Owner&, std::string_view);  // false: not one of the names
  std::string (*choices)();               // "one of \"a\", \"b\""
};

template <class E>
bool set_enum(E& e, std::string_view text) {
  for (const auto& [value, name] : EnumNames<E>::values) {
    if (name == text) {
      e = value;
      return true;
    }
  }
  return false;
}

// The lambdas capture nothing, so they decay to the function pointers above.
#define GRAINS_FIELD(Owner, path)                                            \
  Field<std::remove_cvref_t<decltype(std::declval<Owner&>().path)>, Owner> { \
    [](Owner& o) -> auto& { return o.path; },                                \
        [](const Owner& o) -> const auto& { return o.path; }                 \
  }
#define GRAINS_INT_FIELD(Owner, path)                                                 \
  IntField<Owner> {                                                                   \
    [](const Owner& o) { return static_cast<std::int64_t>(o.path); },                 \
        [](Owner& o, std::int64_t v) {                                                \
          o.path = static_cast<std::remove_cvref_t<decltype(o.path)>>(v);             \
        }                                                                             \
  }
#define GRAINS_ENUM_FIELD(Owner, path)                                                  \
  EnumField<Owner> {                                                                    \
    [](const Owner& o) { return to_name(o.path); },                                     \
        [](Owner& o, std::string_view t) { return set_enum(o.path, t); },               \
        [] { return choices_text<std::remove_cvref_t<decltype(std::declval<Owner&>().path)>>(); } \
  }

template <class Owner>
struct IntRule {
  IntField<Owner> field;
  IntRange range;
};

template <class Owner>
struct RealRule {
  Field<double, Owner> field;
  RealRange range;
};

// A path: empty, or ending in one of the suffixes.
template <class Owner>
struct PathRule {
  Field<std::string, Owner> field;
  std::vector<std::string_view> suffixes;
};

template <class Owner>
struct EnumRule {
  EnumField<Owner> field;
};

template <class Owner>
struct BoolRule {
  Field<bool, Owner> field;
};

// A list of numbers, each in the range, in increasing order (eps_2 values).
template <class Owner>
struct ListRule {
  Field<std::vector<double>, Owner> field;
  RealRange range;
};

template <class Owner>
using Rule = std::variant<IntRule<Owner>, RealRule<Owner>, PathRule<Owner>, EnumRule<Owner>,
                          BoolRule<Owner>, ListRule<Owner>>;

// String-valued keys (paths and names): an override's raw text is a string.
template <class Owner>
bool wants_string(const Rule<Owner>& rule) {
  return std::holds_alternative<PathRule<Owner>>(rule) || std::holds_alternative<EnumRule<Owner>>(rule);
}

template <class Owner>
struct Key {
  std::string_view section;
  std::string_view name;
  Rule<Owner> rule;
  std::string_view unit;
  std::string_view doc;
};

struct Section {
  std::string_view name;
  std::string_view doc;
};

// Sections in file order. Arrays of tables ([[stage]]) have their own list.
const std::vector<Section>& study_sections() {
  static const std::vector<Section> sections = {
      {"sample", "the grains: generated from a seed, or read from a file"},
      {"contact", "grain-grain contact law during the tests"},
      {"integration", "time step and threads"},
      {"cell", "masses of the periodic cell's sides and of the walls; its remap when sheared"},
      {"preparation", "isotropic compression from a granular gas"},
      {"output", "how the files of a run are written"},
  };
  return sections;
}

// The one list of keys, in the order of docs/config.md. Each names its field
// and the library's range constant; the defaults are the fields' own.
const std::vector<Key<Study>>& study_key_table() {
  using S = Study;
  using CP = ContactParams;
  using IP = IntegrationParams;
  using PP = PreparationParams;
  constexpr RealRange kTol = EquilibriumTolerances::kTolerance;
  static const std::vector<Key<Study>> keys = {
      {"sample", "n", IntRule<S>{GRAINS_INT_FIELD(S, sample.n), kGasGrains}, "", "number of disks"},
      {"sample", "seed", IntRule<S>{GRAINS_INT_FIELD(S, sample.seed), at_least(0)}, "",
       "seed of the random generator"},
      {"sample", "from", PathRule<S>{GRAINS_FIELD(S, sample.from), {".h5", ".txt"}}, "",
       "sample file to start from (empty: generate a granular gas)"},
      {"sample", "boundary", EnumRule<S>{GRAINS_ENUM_FIELD(S, sample.boundary)}, "",
       "periodic deformable cell, or four rigid walls (generated gas only)"},
      {"sample", "check_memory", BoolRule<S>{GRAINS_FIELD(S, sample.check_memory)}, "",
       "refuse a run whose estimated memory exceeds the memory available (false: run anyway)"},

      {"contact", "kappa", RealRule<S>{GRAINS_FIELD(S, contact.kappa), ContactConfig::kKappa}, "",
       "stiffness level K_N / P"},
      {"contact", "kt_ratio", RealRule<S>{GRAINS_FIELD(S, contact.kt_ratio), ContactConfig::kKtRatio},
       "", "tangential to normal stiffness K_T / K_N"},
      {"contact", "mu", RealRule<S>{GRAINS_FIELD(S, contact.mu), CP::kMu}, "",
       "Coulomb friction coefficient during the tests"},
      {"contact", "zeta", RealRule<S>{GRAINS_FIELD(S, contact.zeta), CP::kZeta}, "",
       "normal damping, fraction of critical"},
      {"contact", "lever_arm", EnumRule<S>{GRAINS_ENUM_FIELD(S, contact.lever_arm)}, "",
       "lever arm of the tangential force: radius l = R, contact_point l = R - h/2"},
      {"contact", "wall_mu", RealRule<S>{GRAINS_FIELD(S, contact.wall_mu), CP::kWallMu}, "",
       "grain-wall friction coefficient (walls)"},

      {"integration", "dt_factor", RealRule<S>{GRAINS_FIELD(S, integration.dt_factor), IP::kDtFactor},
       "", "dt = dt_factor * T_c, T_c = 2 pi sqrt(m_min / (2 K_N))"},
      {"integration", "dt", RealRule<S>{GRAINS_FIELD(S, integration.dt), IP::kDt}, "tau",
       "exact time step; 0: dt = dt_factor * T_c. At most T_c"},
      {"integration", "threads", IntRule<S>{GRAINS_INT_FIELD(S, integration.threads), IP::kThreads},
       "", "OpenMP threads, 0: all cores"},
      {"integration", "skin", RealRule<S>{GRAINS_FIELD(S, integration.skin), IP::kSkin}, "a",
       "Verlet list skin"},
      {"integration", "domain_grains",
       IntRule<S>{GRAINS_INT_FIELD(S, integration.domain_grains), IP::kDomainGrains}, "",
       "grains per force domain, about (their summation order; results depend on it)"},

      {"cell", "mass_factor",
       RealRule<S>{GRAINS_FIELD(S, integration.cell_mass_factor), IP::kCellMassFactor}, "",
       "mass of each stress-controlled side, as a multiple of the total grain mass"},
      {"cell", "remap_tilt", RealRule<S>{GRAINS_FIELD(S, integration.remap_tilt), IP::kRemapTilt}, "",
       "a sheared cell is remapped when its tilt exceeds this fraction of L_1"},
      {"cell", "wall_mass_factor",
       RealRule<S>{GRAINS_FIELD(S, integration.wall_mass_factor), IP::kWallMassFactor}, "",
       "mass of each wall (boundary = walls), as a multiple of the total grain mass"},

      {"preparation", "mu", RealRule<S>{GRAINS_FIELD(S, preparation.mu_prep), PP::kMu}, "",
       "friction during the compression"},
      {"preparation", "zeta", RealRule<S>{GRAINS_FIELD(S, preparation.zeta_prep), PP::kZeta}, "",
       "normal damping during the compression, fraction of critical (absent: contact.zeta)"},
      {"preparation", "tilt", EnumRule<S>{GRAINS_ENUM_FIELD(S, preparation.tilt)}, "",
       "the cell's tilt: fixed (a rectangle), stress (sigma_12 held at 0; periodic samples) or auto "
       "(stress where periodic, fixed between walls)"},
      {"preparation", "phi_gas", RealRule<S>{GRAINS_FIELD(S, sample.phi_gas), kGasSolidFraction}, "",
       "solid fraction of the initial gas"},
      {"preparation", "pressure", RealRule<S>{GRAINS_FIELD(S, preparation.pressure), PP::kPressure},
       "", "confining pressure P (1 in reduced units; K_N = kappa * P)"},
      {"preparation", "tol_force", RealRule<S>{GRAINS_FIELD(S, preparation.tol.force), kTol}, "aP",
       "equilibrium: largest net force on a grain"},
      {"preparation", "tol_torque", RealRule<S>{GRAINS_FIELD(S, preparation.tol.torque), kTol},
       "a^2 P", "equilibrium: largest net torque on a grain"},
      {"preparation", "criterion", EnumRule<S>{GRAINS_ENUM_FIELD(S, preparation.tol.criterion)}, "",
       "equilibrium criterion: max_force (series A: tol_force, tol_torque) or f2_ec (series B: "
       "tol_f2, tol_ec); both with tol_stress and tol_cell_rate"},
      {"preparation", "tol_stress", RealRule<S>{GRAINS_FIELD(S, preparation.tol.stress), kTol}, "",
       "equilibrium: relative error of each controlled stress"},
      {"preparation", "tol_f2", RealRule<S>{GRAINS_FIELD(S, preparation.tol.f2), kTol}, "aP",
       "equilibrium (f2_ec): quadratic mean net force f_2"},
      {"preparation", "tol_ec", RealRule<S>{GRAINS_FIELD(S, preparation.tol.ec), kTol}, "a^2 P",
       "equilibrium (f2_ec): translational kinetic energy per grain e_c"},
      {"preparation", "tol_cell_rate", RealRule<S>{GRAINS_FIELD(S, preparation.tol.cell_rate), kTol},
       "1/tau", "equilibrium: strain rate |dL/dt|/L of each stress-controlled side or wall"},
      {"preparation", "max_steps", IntRule<S>{GRAINS_INT_FIELD(S, preparation.max_steps), PP::kMaxSteps},
       "", "the preparation fails with a diagnosis if not in equilibrium by then"},
      {"preparation", "check_every",
       IntRule<S>{GRAINS_INT_FIELD(S, preparation.check_every), PP::kEvery}, "",
       "steps between equilibrium checks"},
      {"preparation", "record_every",
       IntRule<S>{GRAINS_INT_FIELD(S, preparation.record_every), PP::kEvery}, "",
       "steps between rows of series.csv"},

      {"output", "vtp", EnumRule<S>{GRAINS_ENUM_FIELD(S, output.vtp)}, "",
       "the snapshots' ParaView files: binary (raw arrays) or ascii (text, about 2.5 times larger)"},
  };
  return keys;
}

[[noreturn]] void fail(std::string message);

struct StageKey {
  Key<StageSpec> key;
  std::string_view kinds;  // space separated, or "all"
};

bool applies(const StageKey& k, std::string_view kind) {
  if (k.kinds == "all") return true;
  std::string_view rest = k.kinds;
  while (!rest.empty()) {
    const auto sp = rest.find(' ');
    if (rest.substr(0, sp) == kind) return true;
    if (sp == std::string_view::npos) break;
    rest.remove_prefix(sp + 1);
  }
  return false;
}

bool applies(const StageKey& k, StageKind kind) { return applies(k, to_name(kind)); }

StageKey stage_key(std::string_view name, Rule<StageSpec> rule, std::string_view kinds,
                   std::string_view unit, std::string_view doc) {
  return {{"stage", name, std::move(rule), unit, doc}, kinds};
}

// The one list of [[stage]] keys, in the order of docs/config.md.
const std::vector<StageKey>& stage_key_table() {
  using C = StageSpec;
  constexpr RealRange kTol = EquilibriumTolerances::kTolerance;
  static const std::vector<StageKey> keys = {
      stage_key("kind", EnumRule<C>{GRAINS_ENUM_FIELD(C, kind)}, "all", "",
                "the test: src, sic, creep, perturb, static or shear"),
      stage_key("record_every", IntRule<C>{GRAINS_INT_FIELD(C, record_every), C::kEvery},
                "src sic creep perturb shear", "", "steps between rows of series.csv"),
      stage_key("check_every", IntRule<C>{GRAINS_INT_FIELD(C, check_every), C::kEvery},
                "src sic creep perturb static", "", "steps between equilibrium checks"),
      stage_key("max_steps_per_state",
                IntRule<C>{GRAINS_INT_FIELD(C, max_steps_per_state), C::kMaxStepsPerState},
                "src sic creep perturb static", "",
                "a state (SIC step, creep episode, perturbation) not in equilibrium after that many "
                "steps stops the run with a report"),
      stage_key("tol_force", RealRule<C>{GRAINS_FIELD(C, tol.force), kTol}, "all", "aP",
                "equilibrium: largest net force on a grain"),
      stage_key("tol_torque", RealRule<C>{GRAINS_FIELD(C, tol.torque), kTol}, "all", "a^2 P",
                "equilibrium: largest net torque on a grain"),
      stage_key("criterion", EnumRule<C>{GRAINS_ENUM_FIELD(C, tol.criterion)}, "all", "",
                "equilibrium criterion: max_force (series A: tol_force, tol_torque) or f2_ec "
                "(series B: tol_f2, tol_ec); both with tol_stress and tol_cell_rate"),
      stage_key("tol_stress", RealRule<C>{GRAINS_FIELD(C, tol.stress), kTol}, "all", "",
                "equilibrium: relative error of each controlled stress"),
      stage_key("tol_f2", RealRule<C>{GRAINS_FIELD(C, tol.f2), kTol}, "all", "aP",
                "equilibrium (f2_ec): quadratic mean net force f_2"),
      stage_key("tol_ec", RealRule<C>{GRAINS_FIELD(C, tol.ec), kTol}, "all", "a^2 P",
                "equilibrium (f2_ec): translational kinetic energy per grain e_c"),
      stage_key("tol_cell_rate", RealRule<C>{GRAINS_FIELD(C, tol.cell_rate), kTol}, "all", "1/tau",
                "equilibrium: strain rate |dL/dt|/L of each stress-controlled side or wall"),
      stage_key("lateral", EnumRule<C>{GRAINS_ENUM_FIELD(C, lateral)}, "src sic creep perturb static shear",
                "",
                "axis 1: stress (sigma_1 = P; creep, perturb: the stress it has), fixed (L_1 at "
                "rest: oedometric), rate (src: L_1 driven at gamma1)"),
      stage_key("tilt", EnumRule<C>{GRAINS_ENUM_FIELD(C, tilt)}, "src sic creep perturb static", "",
                "the cell's tilt during the stage: fixed (at rest), stress (sigma_12 held at 0; "
                "periodic samples) or auto (stress where periodic, fixed between walls)"),
      stage_key("gamma", RealRule<C>{GRAINS_FIELD(C, gamma), C::kGamma}, "src", "",
                "inertia parameter: strain rate |d eps_2/dt| times sqrt(m/P)"),
      stage_key("gamma1", RealRule<C>{GRAINS_FIELD(C, gamma1), C::kGamma1}, "src", "",
                "lateral = rate: strain rate d eps_1/dt times sqrt(m/P); negative: extension"),
      stage_key("eps2_max", RealRule<C>{GRAINS_FIELD(C, eps2_max), C::kStrain}, "src", "",
                "the stage ends when eps_2 reaches this value (below the starting eps_2: by "
                "extension)"),
      stage_key("creep_at", ListRule<C>{GRAINS_FIELD(C, creep_at), C::kStrain}, "src", "",
                "eps_2 values where a creep episode starts"),
      stage_key("resume_after_creep", BoolRule<C>{GRAINS_FIELD(C, resume_after_creep)}, "src", "",
                "after a creep episode, go on with SRC (false: the stage ends there)"),
      stage_key("snapshot_at", ListRule<C>{GRAINS_FIELD(C, snapshot_at), C::kStrain}, "src", "",
                "eps_2 values where a snapshot is written"),
      stage_key("shear_rate", RealRule<C>{GRAINS_FIELD(C, shear_rate), C::kShearRate}, "shear", "",
                "shear strain rate |d gamma/dt| times sqrt(m/P): the tilt driven at shear_rate "
                "L_2^0 / tau"),
      stage_key("gamma_max", RealRule<C>{GRAINS_FIELD(C, gamma_max), C::kShearStrain}, "shear", "",
                "the stage ends when the shear strain reaches this value (below the starting "
                "strain: sheared in reverse)"),
      stage_key("dq", RealRule<C>{GRAINS_FIELD(C, dq), C::kDq}, "sic static", "",
                "step of q = (sigma_2 - sigma_1)/sigma_1; negative: unloading; nonzero"),
      stage_key("q_max", RealRule<C>{GRAINS_FIELD(C, q_max), C::kQ}, "sic static", "",
                "last target q of a loading stage (dq > 0)"),
      stage_key("q_min", RealRule<C>{GRAINS_FIELD(C, q_min), C::kQ}, "sic static", "",
                "last target q of an unloading stage (dq < 0)"),
      stage_key("stress_measure", EnumRule<C>{GRAINS_ENUM_FIELD(C, stress_measure)}, "sic", "",
                "stresses controlled as force / current face length (cauchy) or / initial face "
                "length (nominal)"),
      stage_key("method", EnumRule<C>{GRAINS_ENUM_FIELD(C, method)}, "sic perturb", "",
                "how each state (SIC) or repeat (perturb) is reached: dynamic, by the equations "
                "of motion; hybrid, by a static load step on the contact network first, kept "
                "where the network carries the increment (its statuses settle, the state passes "
                "the criterion after a polish straining it by less than half as much), else "
                "dynamically"),
      stage_key("max_strain_per_state",
                RealRule<C>{GRAINS_FIELD(C, max_strain_per_state), C::kMaxStrainPerState},
                "src sic creep", "",
                "a SIC state or creep episode whose eps_1 or eps_2 changes by more is flowing: the "
                "sample fails, the stage and the study end there"),
      stage_key("snapshot_every", IntRule<C>{GRAINS_INT_FIELD(C, snapshot_every), C::kSnapshotEvery},
                "sic perturb static", "", "a snapshot every that many states or repeats; 0: none"),
      stage_key("max_status_iterations",
                IntRule<C>{GRAINS_INT_FIELD(C, max_status_iterations), C::kMaxStatusIterations},
                "static", "",
                "solves allowed per part of an increment until the contact statuses are consistent"),
      stage_key("max_events", IntRule<C>{GRAINS_INT_FIELD(C, max_events), C::kMaxEvents}, "static", "",
                "status changes (parts) allowed within one increment; more: the network is "
                "rearranging, the stability range ends"),
      stage_key("status_changes", EnumRule<C>{GRAINS_ENUM_FIELD(C, status_changes)}, "static", "",
                "iterate: the statuses are iterated over the whole increment, halved where they do "
                "not settle; events: each increment is cut where a contact reaches its cone, opens "
                "or closes, and followed part by part"),
      stage_key("require_positive", BoolRule<C>{GRAINS_FIELD(C, require_positive)}, "static", "",
                "also end the stability range where the symmetric part of the stiffness is not "
                "positive definite (a sufficient condition of stability, lost early once contacts "
                "slide)"),
      stage_key("static_restarts", BoolRule<C>{GRAINS_FIELD(C, static_restarts)}, "sic", "",
                "after each state reached by a rearrangement, restart the static method from it "
                "until its stability range ends: the stability intervals of the staircase "
                "(restarts.csv); the SIC goes on unchanged"),
      stage_key("restart_threshold", RealRule<C>{GRAINS_FIELD(C, restart_threshold), C::kRestartThreshold},
                "sic", "",
                "static restarts only after rearrangements whose strain beyond the network's "
                "prediction is at least this many times the prediction (1: the state strained at "
                "least twice what its network gives)"),
      stage_key("f0", RealRule<C>{GRAINS_FIELD(C, f0), C::kF0}, "perturb", "aP",
                "random force components uniform in [-f0, f0]"),
      stage_key("repeats", IntRule<C>{GRAINS_INT_FIELD(C, repeats), C::kRepeats}, "perturb", "",
                "number of random force sets, each to equilibrium"),
      stage_key("seed", IntRule<C>{GRAINS_INT_FIELD(C, seed), C::kSeed}, "perturb", "",
                "seed of the random forces"),
      stage_key("rattler_forces", BoolRule<C>{GRAINS_FIELD(C, rattler_forces)}, "perturb", "",
                "random forces on every grain, rattlers included; false: only on the grains of "
                "the network at the repeat's start (the others get the same forces)"),
  };
  return keys;
}

#undef GRAINS_FIELD
#undef GRAINS_INT_FIELD
#undef GRAINS_ENUM_FIELD

const StageKey* find_stage_key(std::string_view name) {
  for (const auto& k : stage_key_table()) {
    if (k.key.name == name) return &k;
  }
  return nullptr;
}

std::string stage_keys_for(StageKind kind) {
  std::string out;
  for (const auto& k : stage_key_table()) {
    if (applies(k, kind)) out += fmt::format("{}{}", out.empty() ? "" : ", ", k.key.name);
  }
  return out;
}

// Checks that need more than one key (dq nonzero, ...): the library's own.
void check_stage(const StageSpec& st, std::size_t index) {
  try {
    st.validate(fmt::format("stage.{}", index));
  } catch (const ParameterError& e) {
    fail(e.what());
  }
}

[[noreturn]] void fail(std::string message) {
  throw ConfigError(message);
}

template <class Owner>
std::string dotted(const Key<Owner>& key) {
  return fmt::format("{}.{}", key.section, key.name);
}


// A TOML basic string: quotes, backslashes and control characters escaped.
std::string toml_string(std::string_view text) {
  std::string out = "\"";
  for (char ch : text) {
    const auto c = static_cast<unsigned char>(ch);
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      case '\b': out += "\\b"; break;
      case '\f': out += "\\f"; break;
      default:
        if (c < 0x20 || c == 0x7f) {
          out += fmt::format("\\u{:04X}", static_cast<unsigned>(c));
        } else {
          out += ch;
        }
    }
  }
  return out + "\"";
}

// fmt "{}" is the shortest text that reads back to the same double; a ".0"
// keeps it a TOML float when it looks like an integer ("inf", "nan" have an n).
std::string toml_float(double v) {
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

std::string list_text(const std::vector<double>& v) {
  std::string out = "[";
  for (std::size_t i = 0; i < v.size(); ++i) {
    out += fmt::format("{}{}", i ? ", " : "", toml_float(v[i]));
  }
  return out + "]";
}

// A value as the user wrote it, for "key = value: must be ..." messages.
std::string node_text(const toml::node& node) {
  if (const auto* v = node.as_integer()) return fmt::format("{}", v->get());
  if (const auto* v = node.as_floating_point()) return toml_float(v->get());
  if (const auto* v = node.as_string()) return toml_string(v->get());
  if (const auto* v = node.as_boolean()) return v->get() ? "true" : "false";
  if (node.is_table()) return "{...}";
  std::ostringstream os;
  node.visit([&](const auto& n) { os << n; });
  return os.str();
}

template <class Owner>
std::string allowed_text(const Rule<Owner>& rule) {
  if (const auto* r = std::get_if<IntRule<Owner>>(&rule)) return r->range.text();
  if (const auto* r = std::get_if<RealRule<Owner>>(&rule)) return r->range.text();
  if (std::holds_alternative<BoolRule<Owner>>(rule)) return "true or false";
  if (const auto* r = std::get_if<ListRule<Owner>>(&rule)) {
    return "a list of increasing numbers, each in " + r->range.text();
  }
  if (const auto* r = std::get_if<EnumRule<Owner>>(&rule)) return r->field.choices();
  const auto& t = std::get<PathRule<Owner>>(rule);
  std::string out = "empty or a path ending in ";
  for (std::size_t i = 0; i < t.suffixes.size(); ++i) {
    out += fmt::format("{}{}", i == 0 ? "" : " or ", t.suffixes[i]);
  }
  return out;
}

// "in [1, 1e+09]" for intervals, the bare text otherwise (">= 0", "one of ...").
template <class Owner>
std::string requirement(const Rule<Owner>& rule) {
  std::string allowed = allowed_text(rule);
  return allowed.front() == '[' || allowed.front() == '(' ? "in " + allowed : allowed;
}

bool ends_with_any(std::string_view s, const std::vector<std::string_view>& suffixes) {
  for (auto suffix : suffixes) {
    if (s.size() > suffix.size() && s.ends_with(suffix)) return true;
  }
  return false;
}

// Range check of one key on an owner (RealRange fails NaN at every bound).
// where: the dotted name in messages ("contact.kappa", "stage.2.gamma").
template <class Owner>
void check_key(const Key<Owner>& key, const Owner& owner, std::string_view where) {
  const std::string range = requirement(key.rule);
  if (const auto* r = std::get_if<IntRule<Owner>>(&key.rule)) {
    const std::int64_t v = r->field.get(owner);
    if (!r->range.contains(v)) fail(fmt::format("{} = {}: must be {}", where, v, range));
  } else if (const auto* f = std::get_if<RealRule<Owner>>(&key.rule)) {
    const double v = f->field.get(owner);
    if (!f->range.contains(v)) fail(fmt::format("{} = {}: must be {}", where, v, range));
  } else if (const auto* l = std::get_if<ListRule<Owner>>(&key.rule)) {
    const std::vector<double>& v = l->field.get(owner);
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (!l->range.contains(v[i]) || (i > 0 && !(v[i] > v[i - 1]))) {
        fail(fmt::format("{} = {}: must be {}", where, list_text(v), range));
      }
    }
  } else if (const auto* t = std::get_if<PathRule<Owner>>(&key.rule)) {
    const std::string& v = t->field.get(owner);
    if (!v.empty() && !ends_with_any(v, t->suffixes)) {
      fail(fmt::format("{} = {}: must be {}", where, toml_string(v), range));
    }
  }
  // Booleans and enumerations hold only allowed values.
}

template <class Owner>
void check_key(const Key<Owner>& key, const Owner& owner) {
  check_key(key, owner, dotted(key));
}

// Type check and store one TOML value; integers are accepted for floats.
template <class Owner>
void read_key(const Key<Owner>& key, const toml::node& node, Owner& owner, std::string_view where) {
  const std::string range = requirement(key.rule);
  if (const auto* r = std::get_if<IntRule<Owner>>(&key.rule)) {
    const auto* v = node.as_integer();
    if (!v) fail(fmt::format("{} = {}: must be an integer {}", where, node_text(node), range));
    // Checked before it is stored: the field may be narrower than int64.
    if (!r->range.contains(v->get())) fail(fmt::format("{} = {}: must be {}", where, v->get(), range));
    r->field.set(owner, v->get());
  } else if (const auto* f = std::get_if<RealRule<Owner>>(&key.rule)) {
    if (const auto* i = node.as_integer()) {
      f->field.ref(owner) = static_cast<double>(i->get());
    } else if (const auto* d = node.as_floating_point()) {
      f->field.ref(owner) = d->get();
    } else {
      fail(fmt::format("{} = {}: must be a number {}", where, node_text(node), range));
    }
  } else if (const auto* b = std::get_if<BoolRule<Owner>>(&key.rule)) {
    const auto* v = node.as_boolean();
    if (!v) fail(fmt::format("{} = {}: must be true or false", where, node_text(node)));
    b->field.ref(owner) = v->get();
  } else if (const auto* l = std::get_if<ListRule<Owner>>(&key.rule)) {
    const auto* arr = node.as_array();
    std::vector<double> values;
    bool ok = arr != nullptr;
    if (arr) {
      for (const auto& item : *arr) {
        if (const auto* i = item.as_integer()) {
          values.push_back(static_cast<double>(i->get()));
        } else if (const auto* d = item.as_floating_point()) {
          values.push_back(d->get());
        } else {
          ok = false;
        }
      }
    }
    if (!ok) fail(fmt::format("{} = {}: must be {}", where, node_text(node), range));
    l->field.ref(owner) = std::move(values);
  } else if (const auto* e = std::get_if<EnumRule<Owner>>(&key.rule)) {
    const auto* s = node.as_string();
    if (!s) fail(fmt::format("{} = {}: must be a string, {}", where, node_text(node), range));
    if (!e->field.set(owner, s->get())) {
      fail(fmt::format("{} = {}: must be {}", where, toml_string(s->get()), range));
    }
  } else {
    const auto& t = std::get<PathRule<Owner>>(key.rule);
    const auto* s = node.as_string();
    if (!s) fail(fmt::format("{} = {}: must be a string, {}", where, node_text(node), range));
    t.field.ref(owner) = s->get();
  }
  check_key(key, owner, where);
}

template <class Owner>
void read_key(const Key<Owner>& key, const toml::node& node, Owner& owner) {
  read_key(key, node, owner, dotted(key));
}

// Names for the "allowed: ..." part of messages, in file order.
std::string section_list() {
  std::string out;
  for (const auto& section : study_sections()) {
    out += fmt::format("{}{}", out.empty() ? "" : ", ", section.name);
  }
  return out;
}

std::string unknown_section_message(std::string_view name) {
  return fmt::format("unknown section [{}] (allowed: {}, and [[stage]] tables)", name,
                     section_list());
}

std::string unknown_key_message(std::string_view section, std::string_view name) {
  std::string allowed;
  for (const auto& key : study_key_table()) {
    if (key.section == section)
      allowed += fmt::format("{}{}", allowed.empty() ? "" : ", ", key.name);
  }
  return fmt::format("unknown key '{}.{}' (allowed in [{}]: {})", section, name, section, allowed);
}

bool is_section(std::string_view name) {
  for (const auto& section : study_sections()) {
    if (section.name == name) return true;
  }
  return false;
}

const Key<Study>* find_key(std::string_view section, std::string_view name) {
  for (const auto& key : study_key_table()) {
    if (key.section == section && key.name == name) return &key;
  }
  return nullptr;
}

// Shells and users write "key = value" too; spaces around '=' are not part of either.
std::string_view trim(std::string_view s) {
  const auto first = s.find_first_not_of(" \t");
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(" \t");
  return s.substr(first, last - first + 1);
}

// A TOML value for an override: the text as TOML where it parses to one value
// of the right kind, else the raw text as a string.
void set_override_value(toml::table& table, std::string_view name, std::string_view value,
                        bool wants_string) {
  toml::table parsed;
  bool as_toml = false;
  try {
    const std::string line = fmt::format("v = {}", value);
    parsed = toml::parse(line, std::string_view("override"));
    const toml::node* v = parsed.get("v");
    as_toml = parsed.size() == 1 && v && (!wants_string || v->is_string());
  } catch (const toml::parse_error&) {
    as_toml = false;
  }
  if (as_toml) {
    parsed.get("v")->visit([&](const auto& node) { table.insert_or_assign(name, node); });
  } else {
    table.insert_or_assign(name, std::string(value));
  }
}

// "stage.K.key=value": K counts the [[stage]] tables from 1.
void apply_stage_override(toml::table& doc, const std::string& text, std::string_view rest,
                          std::string_view value) {
  const auto dot = rest.find('.');
  std::size_t index = 0;
  const std::string_view number = rest.substr(0, dot);
  const auto [ptr, ec] = std::from_chars(number.data(), number.data() + number.size(), index);
  if (dot == std::string_view::npos || ec != std::errc() || ptr != number.data() + number.size() ||
      index == 0) {
    fail(fmt::format("override '{}': stage keys are written stage.K.key, K = 1, 2, ...", text));
  }
  const std::string_view name = rest.substr(dot + 1);
  toml::array* arr = doc.get_as<toml::array>("stage");
  const std::size_t count = arr ? arr->size() : 0;
  if (index > count) {
    fail(fmt::format("override '{}': the study has {} stage(s), no stage {}", text, count, index));
  }
  const StageKey* key = find_stage_key(name);
  if (!key) {
    std::string all;
    for (const auto& k : stage_key_table()) all += fmt::format("{}{}", all.empty() ? "" : ", ", k.key.name);
    fail(fmt::format("override '{}': unknown stage key '{}' (stage keys: {})", text, name, all));
  }
  toml::table* table = (*arr)[index - 1].as_table();
  if (!table) fail(fmt::format("override '{}': stage {} is not a table", text, index));
  set_override_value(*table, name, value,
                     wants_string(key->key.rule));
}

// Applies "section.key=value" to the parsed document, before conversion, so
// the value goes through the same type and range checks as a file value. The
// value is read as TOML; where that fails, or a string key gets a non-string,
// the raw text is the string (so `contact.lever_arm=contact_point` works).
void apply_override(toml::table& doc, const std::string& text) {
  const auto eq = text.find('=');
  if (eq == std::string::npos) fail(fmt::format("override '{}': expected section.key=value", text));
  const std::string_view all = text;
  const std::string_view path = trim(all.substr(0, eq));
  const std::string_view value = trim(all.substr(eq + 1));
  const auto dot = path.find('.');
  if (dot == std::string_view::npos) {
    fail(fmt::format("override '{}': key '{}' must be section.key", text, path));
  }
  const std::string_view section = path.substr(0, dot);
  const std::string_view name = path.substr(dot + 1);
  if (section == "stage") {
    apply_stage_override(doc, text, name, value);
    return;
  }
  if (!is_section(section))
    fail(fmt::format("override '{}': {}", text, unknown_section_message(section)));
  const Key<Study>* key = find_key(section, name);
  if (!key) fail(fmt::format("override '{}': {}", text, unknown_key_message(section, name)));

  // A section absent from the file is created so that the override lands.
  toml::node* target = doc.get(section);
  if (!target) target = doc.insert(std::string(section), toml::table{}).first->second.as_table();
  toml::table* table = target->as_table();
  if (!table) fail(fmt::format("override '{}': [{}] in the study is not a table", text, section));
  set_override_value(*table, name, value, wants_string(key->rule));
}

// Unknown sections and keys first, then every present key in table order.
void read_stages(const toml::node& node, Study& s) {
  const toml::array* arr = node.as_array();
  if (!arr || !arr->is_array_of_tables()) {
    fail("stage must be an array of tables: write each stage as a [[stage]] table");
  }
  for (std::size_t k = 0; k < arr->size(); ++k) {
    const toml::table& t = *(*arr)[k].as_table();
    const std::size_t index = k + 1;
    StageSpec st;
    const StageKey& kind_key = stage_key_table().front();
    const toml::node* kind = t.get("kind");
    if (!kind) {
      fail(fmt::format("stage.{}.kind is missing: must be {}", index,
                       allowed_text(kind_key.key.rule)));
    }
    read_key(kind_key.key, *kind, st, fmt::format("stage.{}.kind", index));
    for (const auto& [name, value] : t) {
      const StageKey* key = find_stage_key(name.str());
      if (!key || !applies(*key, st.kind)) {
        fail(fmt::format("{} 'stage.{}.{}' (allowed in a [[stage]] of kind \"{}\": {})",
                         key ? "key not used by this kind:" : "unknown key", index, name.str(),
                         to_name(st.kind), stage_keys_for(st.kind)));
      }
      read_key(key->key, value, st, fmt::format("stage.{}.{}", index, name.str()));
    }
    check_stage(st, index);
    s.stages.push_back(std::move(st));
  }
}

void read_study(const toml::table& doc, Study& s) {
  for (const auto& [name, node] : doc) {
    if (name.str() == "stage") {
      read_stages(node, s);
      continue;
    }
    if (!is_section(name.str())) fail(unknown_section_message(name.str()));
    if (!node.is_table())
      fail(fmt::format("[{}] must be a table, got {} = {}", name.str(), name.str(),
                       node_text(node)));
  }
  // A key the file leaves out that follows another key: preparation.zeta is
  // contact.zeta unless given (files written before it existed prepared so).
  const toml::table* prep = doc.get_as<toml::table>("preparation");
  const bool prep_zeta_given = prep && prep->get("zeta");
  for (const auto& section : study_sections()) {
    const toml::table* table = doc.get_as<toml::table>(section.name);
    if (!table) continue;
    for (const auto& [name, node] : *table) {
      if (!find_key(section.name, name.str())) fail(unknown_key_message(section.name, name.str()));
    }
    for (const auto& key : study_key_table()) {
      if (key.section != section.name) continue;
      if (const toml::node* node = table->get(key.name)) read_key(key, *node, s);
    }
  }
  if (!prep_zeta_given) s.preparation.zeta_prep = s.contact.zeta;
}

template <class Owner>
std::string_view type_name(const Rule<Owner>& rule) {
  if (std::holds_alternative<IntRule<Owner>>(rule)) return "integer";
  if (std::holds_alternative<RealRule<Owner>>(rule)) return "float";
  if (std::holds_alternative<EnumRule<Owner>>(rule)) return "string";
  if (std::holds_alternative<BoolRule<Owner>>(rule)) return "boolean";
  if (std::holds_alternative<ListRule<Owner>>(rule)) return "list of floats";
  return "string";
}

template <class Owner>
std::string value_text(const Rule<Owner>& rule, const Owner& owner) {
  if (const auto* r = std::get_if<IntRule<Owner>>(&rule))
    return fmt::format("{}", r->field.get(owner));
  if (const auto* r = std::get_if<EnumRule<Owner>>(&rule)) return toml_string(r->field.get(owner));
  if (const auto* r = std::get_if<RealRule<Owner>>(&rule)) return toml_float(r->field.get(owner));
  if (const auto* r = std::get_if<BoolRule<Owner>>(&rule)) return r->field.get(owner) ? "true" : "false";
  if (const auto* r = std::get_if<ListRule<Owner>>(&rule)) return list_text(r->field.get(owner));
  return toml_string(std::get<PathRule<Owner>>(rule).field.get(owner));
}

}  // namespace

Study parse_study(std::string_view toml_text, const std::vector<std::string>& overrides,
                  std::string_view source_name) {
  toml::table doc;
  try {
    doc = toml::parse(toml_text, source_name);
  } catch (const toml::parse_error& e) {
    fail(fmt::format("{}:{}:{}: {}", source_name, e.source().begin.line, e.source().begin.column,
                     e.description()));
  }
  // Overrides edit the document in order, so the last one for a key wins.
  for (const auto& text : overrides) apply_override(doc, text);
  Study s = default_study();
  read_study(doc, s);
  return s;
}

Study load_study(const std::filesystem::path& path, const std::vector<std::string>& overrides) {
  // status() with an error code: a missing file is a message, not a filesystem_error.
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (!std::filesystem::exists(status)) {
    fail(fmt::format("cannot read study file '{}': no such file", path.string()));
  }
  if (!std::filesystem::is_regular_file(status)) {
    fail(fmt::format("cannot read study file '{}': not a regular file", path.string()));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(fmt::format("cannot read study file '{}': cannot open it", path.string()));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) fail(fmt::format("cannot read study file '{}': read error", path.string()));
  return parse_study(text.str(), overrides, path.string());
}

Study default_study() {
  return Study{};
}

std::string to_toml(const Study& s, std::string_view program_version) {
  std::string out = fmt::format("# grains study, written by grains {}\n# seed = {}\n",
                                program_version, s.sample.seed);
  out += "# Every key is written, defaults included; reference: docs/config.md\n";
  for (const auto& section : study_sections()) {
    out += fmt::format("\n# {}\n[{}]\n", section.doc, section.name);
    for (const auto& key : study_key_table()) {
      if (key.section != section.name) continue;
      const std::string line = fmt::format("{} = {}", key.name, value_text(key.rule, s));
      const std::string unit = key.unit.empty() ? "" : fmt::format(", unit {}", key.unit);
      // Comments aligned at column 32 unless the value is longer.
      out += fmt::format("{:<31} # {}{}; {}\n", line, key.doc, unit, allowed_text(key.rule));
    }
  }
  for (std::size_t k = 0; k < s.stages.size(); ++k) {
    const StageSpec& st = s.stages[k];
    out += fmt::format("\n# stage {}\n[[stage]]\n", k + 1);
    for (const auto& sk : stage_key_table()) {
      if (!applies(sk, st.kind)) continue;
      const Key<StageSpec>& key = sk.key;
      const std::string line = fmt::format("{} = {}", key.name, value_text(key.rule, st));
      const std::string unit = key.unit.empty() ? "" : fmt::format(", unit {}", key.unit);
      out += fmt::format("{:<31} # {}{}; {}\n", line, key.doc, unit, allowed_text(key.rule));
    }
  }
  return out;
}

// The same per-key checks as parsing, so messages do not depend on where a
// value came from (file, override or code).
void validate(const Study& s) {
  for (const auto& key : study_key_table()) check_key(key, s);
  for (std::size_t k = 0; k < s.stages.size(); ++k) {
    for (const auto& sk : stage_key_table()) {
      if (applies(sk, s.stages[k].kind) || sk.key.name == "kind") {
        check_key(sk.key, s.stages[k], fmt::format("stage.{}.{}", k + 1, sk.key.name));
      }
    }
    check_stage(s.stages[k], k + 1);
  }
}

// Defaults rendered exactly as to_toml writes them, so docs and files agree.
std::vector<KeyInfo> study_keys() {
  const Study defaults = default_study();
  std::vector<KeyInfo> out;
  for (const auto& key : study_key_table()) {
    out.push_back({std::string(key.section), std::string(key.name),
                   std::string(type_name(key.rule)), value_text(key.rule, defaults),
                   allowed_text(key.rule), std::string(key.unit), std::string(key.doc), ""});
  }
  const StageSpec stage_defaults;
  for (const auto& sk : stage_key_table()) {
    const Key<StageSpec>& key = sk.key;
    std::string kinds;
    if (sk.kinds == "all") {
      for (const auto& [kind, name] : EnumNames<StageKind>::values) {
        kinds += (kinds.empty() ? "" : ", ") + std::string(name);
      }
    } else {
      for (char c : sk.kinds) kinds += c == ' ' ? std::string(", ") : std::string(1, c);
    }
    out.push_back({"stage", std::string(key.name), std::string(type_name(key.rule)),
                   value_text(key.rule, stage_defaults), allowed_text(key.rule),
                   std::string(key.unit), std::string(key.doc), kinds});
  }
  return out;
}

}  // namespace grains::io
