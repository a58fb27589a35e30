// Study -> library parameters; see study_params.hpp.
#include "io/study_params.hpp"

#include <fmt/format.h>

#include <fstream>

#include "grains/core/error.hpp"
#include "io/text_sample.hpp"

namespace grains::io {

ContactParams contact_params(const Study& s, double mu) {
  ContactParams c;
  c.kn = s.contact.kappa * s.preparation.pressure;
  c.kt = s.contact.kt_ratio * c.kn;
  c.mu = mu;
  c.zeta = s.contact.zeta;
  c.lever_arm = s.contact.lever_arm;
  c.wall_mu = s.contact.wall_mu;
  return c;
}

ContactParams contact_params(const Study& s) { return contact_params(s, s.contact.mu); }

IntegrationParams integration_params(const Study& s) { return s.integration; }

PreparationParams preparation_params(const Study& s) {
  PreparationParams pp = s.preparation;
  pp.mu_test = s.contact.mu;
  pp.zeta_test = s.contact.zeta;
  pp.validate();
  return pp;
}

StageSpec stage_spec(const Study& s, std::size_t k) {
  StageSpec spec = s.stages.at(k);
  spec.pressure = s.preparation.pressure;
  return spec;
}

SampleState load_sample(const std::filesystem::path& from) {
  if (!std::filesystem::exists(from)) {
    throw ParameterError(fmt::format("sample.from = \"{}\": file does not exist", from.string()));
  }
  if (from.extension() != ".h5") return read_text_sample(from);
  SampleFile f = read_sample_h5(from);
  const auto it = f.attributes.find(kEquilibriumAttribute);
  if (it != f.attributes.end() && std::holds_alternative<std::int64_t>(it->second) &&
      std::get<std::int64_t>(it->second) == 0) {
    throw ParameterError(fmt::format(
        "sample.from = \"{}\": the last state of a preparation that did not reach equilibrium "
        "(attribute {} = 0), not a prepared sample; prepare it again (raise preparation.max_steps "
        "or the tolerances)",
        from.string(), kEquilibriumAttribute));
  }
  return std::move(f.state);
}

SampleState study_sample(const Study& s) {
  if (!s.sample.from.empty()) return load_sample(s.sample.from);
  const auto n = static_cast<std::size_t>(s.sample.n);
  const auto seed = static_cast<std::uint64_t>(s.sample.seed);
  return s.sample.boundary == Boundary::walls ? make_gas_in_walls(n, s.sample.phi_gas, seed)
                                              : make_gas(n, s.sample.phi_gas, seed);
}

std::uint64_t estimated_run_bytes(std::size_t n) {
  return kRunBaseBytes + kRunBytesPerGrain * static_cast<std::uint64_t>(n);
}

std::uint64_t available_memory_bytes() {
  std::ifstream in("/proc/meminfo");
  std::string key, unit;
  std::uint64_t value = 0;
  while (in >> key >> value >> unit) {
    if (key == "MemAvailable:") return value * 1024;  // kB
  }
  return 0;
}

void check_memory(const Study& s, std::size_t n) {
  if (!s.sample.check_memory) return;
  const std::uint64_t need = estimated_run_bytes(n);
  const std::uint64_t have = available_memory_bytes();
  if (have == 0 || need <= have) return;
  const auto gib = [](std::uint64_t b) { return static_cast<double>(b) / (1ull << 30); };
  throw ParameterError(fmt::format(
      "sample.n = {}: a run of {} grains needs about {:.1f} GiB ({} bytes per grain), more than the "
      "{:.1f} GiB of memory available; use fewer grains, or set sample.check_memory = false if you "
      "know better",
      n, n, gib(need), kRunBytesPerGrain, gib(have)));
}

std::string cell_mass_note(double mass_factor, std::size_t n, bool walls) {
  const double fn = mass_factor * static_cast<double>(n);
  if (walls || !(fn > kRingingCellMass)) return {};
  return fmt::format(
      "note: cell.mass_factor x n = {:.4g} (cell.mass_factor = {:g}, {} grains), above {:g}: the "
      "grains' damping brakes the cell's stress-controlled sides slowly at this size, so the "
      "controlled stresses ring about their targets and equilibrium takes longer (10^6 disks in "
      "SRC at gamma = 1e-4: sigma_1 off by 16% rms with 0.01, 0.17% with 1e-4); equilibrium "
      "states do not depend on the cell's mass, and cell.mass_factor near {:.2g} (x n = 100) "
      "avoids it (docs/theory.md)",
      fn, mass_factor, n, kRingingCellMass, 100.0 / static_cast<double>(n));
}

namespace {

// A real attribute of the model: its name in the file and its field in a Study.
struct ModelAttribute {
  const char* name;
  double* (*real)(Study&);
};

const ModelAttribute kReals[] = {
    {"kappa", [](Study& s) { return &s.contact.kappa; }},
    {"kt_ratio", [](Study& s) { return &s.contact.kt_ratio; }},
    {"mu", [](Study& s) { return &s.contact.mu; }},
    {"zeta", [](Study& s) { return &s.contact.zeta; }},
    {"wall_mu", [](Study& s) { return &s.contact.wall_mu; }},
    {"pressure", [](Study& s) { return &s.preparation.pressure; }},
    {"mu_prep", [](Study& s) { return &s.preparation.mu_prep; }},
    {"zeta_prep", [](Study& s) { return &s.preparation.zeta_prep; }},
    {"dt_factor", [](Study& s) { return &s.integration.dt_factor; }},
};

}  // namespace

Attributes model_attributes(const Study& s, double dt) {
  Attributes a;
  Study copy = s;
  for (const ModelAttribute& m : kReals) a[m.name] = *m.real(copy);
  a["lever_arm"] = std::string(to_name(s.contact.lever_arm));
  a["dt"] = dt;
  a["seed"] = static_cast<std::int64_t>(s.sample.seed);
  a["version"] = std::string(GRAINS_VERSION);
  return a;
}

Study model_from_attributes(const Attributes& a) {
  Study s = default_study();
  for (const ModelAttribute& m : kReals) {
    const auto it = a.find(m.name);
    if (it == a.end()) continue;
    if (const double* d = std::get_if<double>(&it->second)) *m.real(s) = *d;
    if (const std::int64_t* i = std::get_if<std::int64_t>(&it->second)) {
      *m.real(s) = static_cast<double>(*i);
    }
  }
  if (const auto it = a.find("lever_arm"); it != a.end()) {
    if (const std::string* t = std::get_if<std::string>(&it->second)) {
      s.contact.lever_arm = parse_name<LeverArm>(*t, "lever_arm attribute");
    }
  }
  if (const auto it = a.find("seed"); it != a.end()) {
    if (const std::int64_t* i = std::get_if<std::int64_t>(&it->second)) s.sample.seed = *i;
  }
  s.preparation.mu_test = s.contact.mu;
  s.preparation.zeta_test = s.contact.zeta;
  // A file written before the attribute existed was prepared with contact.zeta.
  if (a.find("zeta_prep") == a.end()) s.preparation.zeta_prep = s.contact.zeta;
  return s;
}

}  // namespace grains::io
