// The tables and log of a study run; see run_tables.hpp.
#include "run_tables.hpp"

#include <fmt/format.h>

#include <cerrno>
#include <cmath>
#include <numbers>
#include <cstring>
#include <limits>

#include "io/records.hpp"

namespace fs = std::filesystem;

namespace grains::app {

std::vector<std::string> stage_columns(bool walls, std::vector<std::string> first,
                                       std::vector<std::string> last) {
  std::vector<std::string> cols = std::move(first);
  for (const char* c : {"step", "t", "eps1", "eps2", "epsv"}) cols.emplace_back(c);
  const auto m = io::measurement_columns(walls);
  cols.insert(cols.end(), m.begin() + 2, m.end());  // after step, t
  cols.insert(cols.end(), last.begin(), last.end());
  return cols;
}

std::vector<double> stage_row(bool walls, std::vector<double> first, const Measurements& m,
                              const Reference& ref, std::vector<double> last) {
  const Strains e = strains(m.l1, m.l2, ref);
  std::vector<double> row = std::move(first);
  row.insert(row.end(), {static_cast<double>(m.step), m.time, e.eps1, e.eps2, e.epsv});
  const std::vector<double> mr = io::measurement_row(m, walls);
  row.insert(row.end(), mr.begin() + 2, mr.end());
  row.insert(row.end(), last.begin(), last.end());
  return row;
}

namespace {

const std::vector<std::string> kStateColumns = {
    "steps_to_equilibrium", "q_target", "method", "status_iterations", "static_sliding",
    "to_sliding", "to_elastic", "opened", "closed", "substeps", "corrections", "imbalance",
    "negative_modes", "min_pivot", "frozen", "held", "relax_deps2", "eps1_I", "eps2_I", "epsv_I",
    "eps1_II", "eps2_II", "epsv_II", "young", "poisson", "rearranged"};
// Where the type columns start in kStateColumns.
constexpr std::size_t kTypeColumns = 17;
const std::vector<std::string> kPerturbColumns = {
    "deps1", "deps2", "depsv", "eps1_stage", "eps2_stage", "epsv_stage", "steps_to_equilibrium",
    "deps1_I", "deps2_I", "depsv_I", "rearranged"};
// Of creep.csv: the episode's type I prediction and (on its last row) the verdict.
const std::vector<std::string> kCreepColumns = {"deps1_I", "deps2_I", "depsv_I", "rearranged"};
// Of restarts.csv, after the measurements (as the static states of states.csv).
const std::vector<std::string> kRestartColumns = {"q_target", "status_iterations", "static_sliding",
                                                  "opened", "closed", "held", "relax_deps2", "bridged"};

// Of shear.csv (the rows of shear stages, as series.csv's): the shear strain,
// the effective friction -sigma_12 / sigma_22 (positive for a positive
// shear), the inertial number, the shear displacement T and the shear rate.
// Then the principal stresses of the static stress tensor (sigma_I >=
// sigma_II, compression positive) and the direction of sigma_I, in degrees
// from axis 1 towards axis 2, in (-90, 90].
const std::vector<std::string> kShearColumns = {"gamma", "mu_eff", "inertial", "tilt", "shear_rate",
                                                "sigma_I", "sigma_II", "theta_I"};

// A verdict (-1: none yet) as a table value.
double verdict(int v) { return v < 0 ? std::numeric_limits<double>::quiet_NaN() : v; }
std::vector<double> response_values(const ResponseType& t) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  return {t.carried ? t.eps_I[0] : nan, t.carried ? t.eps_I[1] : nan, t.carried ? t.eps_I[2] : nan,
          verdict(t.rearranged)};
}

double d(std::uint64_t v) { return static_cast<double>(v); }

}  // namespace

RunTables::RunTables(fs::path out, bool walls, const std::vector<StageSpec>& stages)
    : out_(std::move(out)), walls_(walls) {
  for (const StageSpec& s : stages) {
    creep_ = creep_ || s.kind == StageKind::creep || (s.kind == StageKind::src && !s.creep_at.empty());
    perturb_ = perturb_ || s.kind == StageKind::perturb;
    restarts_ = restarts_ || (s.kind == StageKind::sic && s.static_restarts);
    shear_ = shear_ || s.kind == StageKind::shear;
  }
}

std::vector<std::optional<io::CsvWriter>*> RunTables::all() {
  return {&series_, &states_, &creep_table_, &perturb_table_, &restarts_table_, &shear_table_, &prep_};
}

void RunTables::open_preparation(std::optional<std::uint64_t> bytes) {
  auto cols = io::measurement_columns(walls_);
  if (bytes) {
    prep_.emplace(io::CsvWriter::resume(out_ / "preparation.csv", std::move(cols), *bytes));
  } else {
    prep_.emplace(out_ / "preparation.csv", std::move(cols));
  }
}

void RunTables::preparation_row(const Measurements& m) { prep_->row(io::measurement_row(m, walls_)); }

void RunTables::close_preparation() {
  prep_->close();
  prep_.reset();
}

void RunTables::open_stages(const std::map<std::string, std::uint64_t>* bytes) {
  auto open = [&](std::optional<io::CsvWriter>& w, const char* name, std::vector<std::string> cols) {
    if (!bytes) {
      w.emplace(out_ / name, std::move(cols));
      return;
    }
    const auto it = bytes->find(name);
    if (it == bytes->end()) throw io::IoError(fmt::format("checkpoint has no length of {}", name));
    w.emplace(io::CsvWriter::resume(out_ / name, std::move(cols), it->second));
  };
  open(series_, "series.csv", stage_columns(walls_, {"stage"}));
  open(states_, "states.csv", stage_columns(walls_, {"stage"}, kStateColumns));
  if (creep_) {
    open(creep_table_, "creep.csv", stage_columns(walls_, {"stage", "episode", "t_creep"}, kCreepColumns));
  }
  if (restarts_) {
    open(restarts_table_, "restarts.csv",
         stage_columns(walls_, {"stage", "restart", "from_state"}, kRestartColumns));
  }
  if (perturb_) open(perturb_table_, "perturb.csv", stage_columns(walls_, {"stage", "repeat"}, kPerturbColumns));
  if (shear_) open(shear_table_, "shear.csv", stage_columns(walls_, {"stage"}, kShearColumns));
}

void RunTables::shear(std::size_t stage, const Measurements& m, const Reference& ref) {
  const double c = 0.5 * (m.sigma1 + m.sigma2), dev = 0.5 * (m.sigma1 - m.sigma2);
  const double rad = std::hypot(dev, m.sigma12);
  double theta = 0.5 * std::atan2(m.sigma12, dev) * 180.0 / std::numbers::pi;
  if (theta <= -90.0) theta += 180.0;
  shear_table_->row(stage_row(walls_, {d(stage)}, m, ref,
                              {shear_strain(m, ref), effective_friction(m), m.inertial, m.tilt, m.shear_rate, c + rad, c - rad, theta}));
}

void RunTables::series(std::size_t stage, const Measurements& m, const Reference& ref) {
  series_->row(stage_row(walls_, {d(stage)}, m, ref));
}

namespace {

void put_types(std::vector<double>& last, const StrainTypes& t) {
  for (int a = 0; a < 3; ++a) {
    last[kTypeColumns + a] = t.eps_I[a];
    last[kTypeColumns + 3 + a] = t.eps_II[a];
  }
  last[kTypeColumns + 6] = t.young;
  last[kTypeColumns + 7] = t.poisson;
  last[kTypeColumns + 8] = verdict(t.rearranged);
}

}  // namespace

void RunTables::state(std::size_t stage, const Measurements& m, const Reference& ref,
                      std::uint64_t steps, double q_target, const StrainTypes& types,
                      bool static_failed) {
  std::vector<double> last(kStateColumns.size(), 0.0);
  last[0] = d(steps);
  last[1] = q_target;
  last[2] = static_failed ? 4.0 : 0.0;  // dynamic (4: after a failed hybrid static try)
  put_types(last, types);
  states_->row(stage_row(walls_, {d(stage)}, m, ref, last));
}

void RunTables::static_state(std::size_t stage, const Measurements& m, const Reference& ref,
                             double q_target, const StaticStateInfo& i, const StrainTypes& types) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  // (A hybrid SIC state: no stability check; method 3.)
  const double negative = i.hybrid ? nan : d(i.stability.negative), pivot = i.hybrid ? nan : i.stability.min_pivot;
  std::vector<double> last = {d(i.relax_steps), q_target, i.hybrid ? 3.0 : i.bridged ? 2.0 : 1.0, d(i.step.iterations),
                              d(i.step.sliding), d(i.step.to_sliding), d(i.step.to_elastic),
                              d(i.step.opened), d(i.step.closed), d(i.step.substeps),
                              d(i.step.corrections), i.step.imbalance, negative,
                              pivot, d(i.step.frozen), d(i.step.held), i.relax_deps2};
  last.resize(kStateColumns.size(), 0.0);
  put_types(last, types);
  states_->row(stage_row(walls_, {d(stage)}, m, ref, last));
}

void RunTables::creep(std::size_t stage, const Measurements& m, const Reference& ref,
                      std::uint64_t episode, double t_creep, const ResponseType& type) {
  creep_table_->row(stage_row(walls_, {d(stage), d(episode), t_creep}, m, ref, response_values(type)));
}

void RunTables::restart_state(std::size_t stage, const Measurements& m, const Reference& ref,
                              std::uint64_t restart, std::uint64_t from_state, double q_target,
                              const StaticStateInfo& i) {
  restarts_table_->row(stage_row(walls_, {d(stage), d(restart), d(from_state)}, m, ref,
                                 {q_target, d(i.step.iterations), d(i.step.sliding), d(i.step.opened),
                                  d(i.step.closed), d(i.step.held), i.relax_deps2, i.bridged ? 1.0 : 0.0}));
}

void RunTables::perturb(std::size_t stage, const Measurements& m, const Reference& ref,
                        std::uint64_t repeat, const Strains& inc, const Strains& tot,
                        std::uint64_t steps, const ResponseType& type) {
  std::vector<double> last = {inc.eps1, inc.eps2, inc.epsv, tot.eps1, tot.eps2, tot.epsv, d(steps)};
  const std::vector<double> r = response_values(type);
  last.insert(last.end(), r.begin(), r.end());
  perturb_table_->row(stage_row(walls_, {d(stage), d(repeat)}, m, ref, last));
}

std::map<std::string, std::uint64_t> RunTables::bytes() {
  std::map<std::string, std::uint64_t> out;
  for (auto* w : all()) {
    if (*w) out[(*w)->path().filename().string()] = (*w)->bytes();
  }
  return out;
}

void RunTables::suspend() {
  for (auto* w : all()) {
    if (*w) (*w)->suspend();
  }
}

void RunTables::close() {
  for (auto* w : {&series_, &states_, &creep_table_, &perturb_table_, &restarts_table_}) {
    if (*w) (*w)->close();
  }
}

void RunLog::open(bool append) {
  const fs::path p = out_ / "log.txt";
  file_ = std::fopen(p.c_str(), append ? "a" : "w");
  if (!file_) throw io::IoError(fmt::format("{}: cannot open: {}", p.string(), std::strerror(errno)));
}

void RunLog::close() {
  if (file_) std::fclose(file_);
  file_ = nullptr;
}

void RunLog::log(const std::string& line) {
  if (!file_) return;
  std::fprintf(file_, "%s\n", line.c_str());
  std::fflush(file_);
}

void RunLog::say(const std::string& line) {
  progress_.done();
  if (!quiet_) std::fprintf(stderr, "grains run: %s\n", line.c_str());
  log(line);
}

void RunLog::shout(const std::string& line) {
  progress_.done();
  std::fprintf(stderr, "grains run: %s\n", line.c_str());
  log(line);
}

void RunLog::progress(const std::string& line, bool last) {
  progress_.update(line);
  if ((seconds_since(last_log_) > 10.0 || last) && line != last_line_) {
    log(line);
    last_log_ = Clock::now();
    last_line_ = line;
  }
}

}  // namespace grains::app
