// `grains run` and `grains resume`: a whole study (preparation, then the
// [[stage]] tables in order) with its outputs, checkpoints and progress.
//
// Outputs (docs/file-formats.md): study.toml, log.txt, preparation.csv,
// prepared.h5, series.csv, states.csv, creep.csv, perturb.csv, snapshots/,
// stage<k>_<kind>.png, summary.json. Tables are written as "<name>.partial" and
// renamed when the run ends; checkpoint.h5 holds the engine state, the stage
// progress and the byte length of every table, so a resumed run cuts the
// tables back to the checkpoint and writes exactly what the uninterrupted run
// would have written.
#include <fmt/format.h>

#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <optional>

#include "commands.hpp"
#include "common.hpp"
#include "render.hpp"
#include "grains/analysis.hpp"
#include "grains/core/error.hpp"
#include "grains/protocols/biaxial.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/system.hpp"
#include "io/checkpoint.hpp"
#include "io/config.hpp"
#include "io/hdf5_sample.hpp"
#include "io/output.hpp"
#include "io/records.hpp"
#include "io/vtk.hpp"

namespace fs = std::filesystem;

namespace grains::app {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The built-in study of `grains run` without a file (and `make run`).
io::Study default_run_study(const std::vector<std::string>& overrides) {
  std::string text = R"(# the built-in default study of `grains run`
[sample]
n = 1400
[contact]
kappa = 1e4
mu = 0.5
zeta = 1.0
[preparation]
mu = 0.15
[[stage]]
kind = "src"
gamma = 1e-3
eps2_max = 0.03
record_every = 500
snapshot_at = [0.01, 0.02]
)";
  return io::parse_study(text, overrides, "default study");
}

StageSpec stage_spec(const io::Study& study, std::size_t k) {
  const io::StageConfig& c = study.stages[k];
  StageSpec s;
  if (c.kind == "src") s.kind = StageKind::src;
  if (c.kind == "sic") s.kind = StageKind::sic;
  if (c.kind == "creep") s.kind = StageKind::creep;
  if (c.kind == "perturb") s.kind = StageKind::perturb;
  if (c.kind == "static") s.kind = StageKind::static_method;
  s.pressure = study.preparation.pressure;
  s.record_every = static_cast<std::uint64_t>(c.record_every);
  s.check_every = static_cast<std::uint64_t>(c.check_every);
  s.max_steps_per_state = static_cast<std::uint64_t>(c.max_steps_per_state);
  s.tol = {c.tol_force, c.tol_torque, c.tol_stress};
  s.gamma = c.gamma;
  s.eps2_max = c.eps2_max;
  s.creep_at = c.creep_at;
  s.resume_after_creep = c.resume_after_creep;
  s.snapshot_at = c.snapshot_at;
  s.dq = c.dq;
  s.q_end = c.dq > 0 ? c.q_max : c.q_min;
  s.stress_measure = c.stress_measure == "nominal" ? StressMeasure::nominal : StressMeasure::cauchy;
  s.max_strain_per_state = c.max_strain_per_state;
  s.snapshot_every = static_cast<std::uint64_t>(c.snapshot_every);
  s.f0 = c.f0;
  s.repeats = static_cast<std::uint64_t>(c.repeats);
  s.seed = static_cast<std::uint64_t>(c.seed);
  s.max_status_iterations = static_cast<int>(c.max_status_iterations);
  s.max_events = static_cast<int>(c.max_events);
  s.require_positive = c.require_positive;
  s.events = c.status_changes == "events";
  return s;
}

// Columns of series.csv, states.csv, creep.csv and perturb.csv.
std::vector<std::string> stage_columns(bool walls, std::vector<std::string> first,
                                       std::vector<std::string> last = {}) {
  std::vector<std::string> cols = std::move(first);
  for (const char* c : {"step", "t", "eps1", "eps2", "epsv"}) cols.emplace_back(c);
  const auto m = io::measurement_columns(walls);
  cols.insert(cols.end(), m.begin() + 2, m.end());  // after step, t
  cols.insert(cols.end(), last.begin(), last.end());
  return cols;
}

std::vector<double> stage_row(bool walls, std::vector<double> first, const Measurements& m,
                              const Reference& ref, std::vector<double> last = {}) {
  const Strains e = strains(m.l1, m.l2, ref);
  std::vector<double> row = std::move(first);
  row.insert(row.end(), {static_cast<double>(m.step), m.time, e.eps1, e.eps2, e.epsv});
  const std::vector<double> mr = io::measurement_row(m, walls);
  row.insert(row.end(), mr.begin() + 2, mr.end());
  row.insert(row.end(), last.begin(), last.end());
  return row;
}

std::string duration_text(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 60) return fmt::format("{:.0f}s", s);
  if (s < 3600) return fmt::format("{:.0f}m{:02.0f}s", std::floor(s / 60), std::fmod(s, 60));
  return fmt::format("{:.0f}h{:02.0f}m", std::floor(s / 3600), std::fmod(s / 60, 60));
}

// One of the driver's entries of a checkpoint (attribute or array), checked.
template <class T, class Map>
const T& checkpoint_entry(const Map& map, const char* key, const fs::path& file) {
  const auto it = map.find(key);
  if (it == map.end() || !std::holds_alternative<T>(it->second)) {
    throw io::IoError(
        fmt::format("{}: checkpoint entry '{}' is missing or of the wrong type", file.string(), key));
  }
  return std::get<T>(it->second);
}

class Runner final : public StageObserver {
 public:
  Runner(fs::path out, io::Study study, bool quiet, std::uint64_t interrupt_after,
         double checkpoint_every, bool pictures)
      : out_(std::move(out)),
        study_(std::move(study)),
        quiet_(quiet),
        pictures_(pictures),
        interrupt_after_(interrupt_after),
        progress_(quiet),
        checkpoint_seconds_(checkpoint_every) {
    if (!(checkpoint_every > 0.0)) {
      throw ParameterError(fmt::format("--checkpoint-every = {}: must be > 0 (seconds)", checkpoint_every));
    }
  }

  int fresh();
  int resume();
  bool walls() const { return sys_ ? sys_->cell().walls : study_.sample.boundary == "walls"; }

  // StageObserver
  void series(const Measurements& m) override {
    series_->row(stage_row(walls(), {static_cast<double>(stage_ + 1)}, m, ref_));
  }
  void state(const Measurements& m, std::uint64_t steps, double q_target) override {
    ++states_written_;
    states_->row(stage_row(walls(), {static_cast<double>(stage_ + 1)}, m, ref_,
                           {static_cast<double>(steps), q_target, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0}));
  }
  void static_state(const Measurements& m, double q_target, const StaticStateInfo& i) override {
    ++states_written_;
    states_->row(stage_row(walls(), {static_cast<double>(stage_ + 1)}, m, ref_,
                           {static_cast<double>(i.relax_steps), q_target, 1.0,
                            static_cast<double>(i.step.iterations),
                            static_cast<double>(i.step.sliding), static_cast<double>(i.step.to_sliding),
                            static_cast<double>(i.step.to_elastic), static_cast<double>(i.step.opened),
                            static_cast<double>(i.step.closed), static_cast<double>(i.step.substeps),
                            static_cast<double>(i.step.corrections), i.step.imbalance,
                            static_cast<double>(i.stability.negative), i.stability.min_pivot,
                            static_cast<double>(i.step.frozen)}));
  }
  void creep(const Measurements& m, std::uint64_t episode, double t_creep) override {
    creep_->row(stage_row(walls(), {static_cast<double>(stage_ + 1), static_cast<double>(episode), t_creep},
                          m, ref_));
  }
  void perturb(const Measurements& m, std::uint64_t repeat, const Strains& inc,
               const Strains& tot, std::uint64_t steps) override {
    perturb_->row(stage_row(walls(), {static_cast<double>(stage_ + 1), static_cast<double>(repeat)}, m, ref_,
                            {inc.eps1, inc.eps2, inc.epsv, tot.eps1, tot.eps2, tot.epsv,
                             static_cast<double>(steps)}));
  }
  void snapshot(const std::string& label) override {
    write_snapshot(fmt::format("stage{}_{}", stage_ + 1, label));
  }
  void progress(double fraction, const Measurements& m) override;
  // Interrupted (signal, --interrupt-after), or a periodic checkpoint is due.
  bool stop_requested() override {
    return interrupted() || seconds_since(last_checkpoint_) > checkpoint_seconds_;
  }

 private:
  void open_log(bool append);
  void log(const std::string& line);
  void say(const std::string& line);  // stderr (unless quiet) and log
  void open_tables(bool resume, const io::Checkpoint* cp);
  int prepare();
  int after_preparation();
  int stages();
  void write_checkpoint();
  void write_snapshot(const std::string& name);
  int finish();
  bool interrupted() const { return signal_received() != 0 || (interrupt_after_ > 0 && sys_->steps() >= interrupt_after_); }
  int stop_for_resume();
  int failed(const SimulationError& e);
  int guarded(int (Runner::*f)());
  void write_summary(const std::string& error);

  fs::path out_;
  io::Study study_;
  bool quiet_;
  bool pictures_;
  std::uint64_t interrupt_after_;
  Progress progress_;
  std::unique_ptr<System> sys_;
  std::FILE* log_ = nullptr;
  std::optional<io::CsvWriter> series_, states_, creep_, perturb_;
  Reference ref_;
  bool have_ref_ = false;
  std::size_t stage_ = 0;
  StageProgress pr_;
  double q_prev_ = kNaN;
  std::uint64_t states_written_ = 0;
  std::vector<std::vector<double>> stage_final_;  // measurement row at the end of each stage
  std::vector<std::int64_t> stage_steps_;
  double wall_before_ = 0.0;  // wall seconds of earlier sessions of this run
  Clock::time_point t0_ = Clock::now();
  Clock::time_point last_checkpoint_ = Clock::now();
  double checkpoint_seconds_;
  Clock::time_point last_log_ = Clock::now() - std::chrono::hours(1);
  std::string last_line_;
  std::string no_equilibrium_;  // why the study ended early (SIC), or empty
  std::string range_end_;       // static stage: why its stability range ended
  double q1_ = std::numeric_limits<double>::quiet_NaN();
  bool preparing_ = false;
  bool resuming_prep_ = false;  // prepare() continues a checkpointed preparation
  PreparationProgress prep_;
  std::optional<io::CsvWriter> prep_table_;  // preparation.csv while preparing
  std::uint64_t rate_steps0_ = 0;
  Clock::time_point rate_t0_ = Clock::now();
};

void Runner::open_log(bool append) {
  const fs::path p = out_ / "log.txt";
  log_ = std::fopen(p.c_str(), append ? "a" : "w");
  if (!log_) throw io::IoError(fmt::format("{}: cannot open: {}", p.string(), std::strerror(errno)));
}

void Runner::log(const std::string& line) {
  if (!log_) return;
  std::fprintf(log_, "%s\n", line.c_str());
  std::fflush(log_);
}

void Runner::say(const std::string& line) {
  progress_.done();
  if (!quiet_) std::fprintf(stderr, "grains run: %s\n", line.c_str());
  log(line);
}

void Runner::progress(double fraction, const Measurements& m) {
  const double sec = seconds_since(rate_t0_);
  const double rate = sec > 0 ? static_cast<double>(sys_->grains().size() *
                                                    (sys_->steps() - rate_steps0_)) / sec
                              : 0.0;
  const io::StageConfig& c = study_.stages[stage_];
  const Strains e = strains(m.l1, m.l2, ref_);
  std::string what = c.kind == "sic" || c.kind == "perturb" || c.kind == "static"
                         ? fmt::format("q {:.4f}", m.q)
                         : fmt::format("eps2 {:.5f}", e.eps2);
  if (c.kind == "creep" || pr_.in_state) what += fmt::format("  fmax {:.1e}", m.fmax);
  const double eta = fraction > 0.0 && fraction < 1.0
                         ? seconds_since(rate_t0_) * (1.0 - fraction) / fraction
                         : kNaN;
  const std::string line =
      fmt::format("stage {}/{} {:<7} {:5.1f}%  {}  {:.3g} p-steps/s  ETA {}", stage_ + 1,
                  study_.stages.size(), c.kind, 100.0 * fraction, what, rate,
                  c.kind == "creep" ? "?" : duration_text(eta));
  progress_.update(line);
  if ((seconds_since(last_log_) > 10.0 || fraction >= 1.0) && line != last_line_) {
    log(line);
    last_log_ = Clock::now();
    last_line_ = line;
  }
}

void Runner::open_tables(bool resume, const io::Checkpoint* cp) {
  bool creep = false, perturb = false;
  for (const auto& s : study_.stages) {
    creep = creep || s.kind == "creep" || (s.kind == "src" && !s.creep_at.empty());
    perturb = perturb || s.kind == "perturb";
  }
  auto open = [&](std::optional<io::CsvWriter>& w, const char* name, std::vector<std::string> cols) {
    if (!resume) {
      w.emplace(out_ / name, std::move(cols));
      return;
    }
    const std::string key = fmt::format("bytes_{}", name);
    const auto it = cp->attributes.find(key);
    if (it == cp->attributes.end()) throw io::IoError(fmt::format("checkpoint has no {}", key));
    w.emplace(io::CsvWriter::resume(out_ / name, std::move(cols),
                                    static_cast<std::uint64_t>(std::get<std::int64_t>(it->second))));
  };
  open(series_, "series.csv", stage_columns(walls(), {"stage"}));
  open(states_, "states.csv",
       stage_columns(walls(), {"stage"},
                     {"steps_to_equilibrium", "q_target", "method", "status_iterations",
                      "static_sliding", "to_sliding", "to_elastic", "opened", "closed",
                      "substeps", "corrections", "imbalance", "negative_modes", "min_pivot",
                      "frozen"}));
  if (creep) open(creep_, "creep.csv", stage_columns(walls(), {"stage", "episode", "t_creep"}));
  if (perturb) {
    open(perturb_, "perturb.csv",
         stage_columns(walls(), {"stage", "repeat"}, {"deps1", "deps2", "depsv", "eps1_stage",
                                             "eps2_stage", "epsv_stage", "steps_to_equilibrium"}));
  }
}

void Runner::write_snapshot(const std::string& name) {
  fs::create_directories(out_ / "snapshots");
  const SampleState st = sys_->export_state();
  io::Attributes attrs = model_attributes(study_, *sys_);
  attrs["stage"] = static_cast<std::int64_t>(stage_ + 1);
  attrs["label"] = name;
  attrs["ref_l1"] = ref_.l1;
  attrs["ref_l2"] = ref_.l2;
  io::write_sample_h5(out_ / "snapshots" / (name + ".h5"), st, attrs);

  // VTK: grains in id order, contacts between ids, rattlers from the network.
  const Grains& g = sys_->grains();
  const ContactData cd = contact_data(*sys_);
  const std::vector<std::uint8_t> internal = state_rattlers(*sys_, cd, wall_contact_data(*sys_));
  const std::size_t n = g.size();
  std::vector<std::uint8_t> rattler(n);
  for (std::size_t k = 0; k < n; ++k) rattler[g.id[k]] = internal[k];
  io::VtkGrains vg;
  vg.lx = st.lx;
  vg.ly = st.ly;
  vg.x = st.x;
  vg.y = st.y;
  vg.radius = st.radius;
  vg.vx = st.vx;
  vg.vy = st.vy;
  vg.omega = st.omega;
  vg.fx.resize(n);
  vg.fy.resize(n);
  vg.id.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    vg.fx[g.id[k]] = g.fx[k];
    vg.fy[g.id[k]] = g.fy[k];
    vg.id[k] = static_cast<std::uint32_t>(k);
  }
  vg.rattler = rattler;
  io::VtkContacts vc;
  for (std::size_t c = 0; c < cd.i.size(); ++c) {
    const double d = g.radius[cd.i[c]] + g.radius[cd.j[c]] - cd.h[c];
    vc.i.push_back(g.id[cd.i[c]]);
    vc.j.push_back(g.id[cd.j[c]]);
    vc.rx.push_back(cd.nx[c] * d);
    vc.ry.push_back(cd.ny[c] * d);
    vc.fn.push_back(cd.fn_el[c]);
    vc.ft.push_back(cd.ft[c]);
    vc.sliding.push_back(cd.sliding[c]);
  }
  io::write_vtp(out_ / "snapshots" / name, vg, vc);
  if (sys_->cell().walls) {
    const Cell& c = sys_->cell();
    double pos[4], force[4];
    for (int w = 0; w < 4; ++w) {
      pos[w] = c.wall[w].position;
      force[w] = c.wall[w].force;
    }
    io::write_walls_vtp(out_ / "snapshots" / name, st.lx, st.ly, pos, force);
  }
}

void Runner::write_checkpoint() {
  io::Checkpoint cp;
  cp.engine = sys_->save();
  auto& a = cp.attributes;
  const auto i64 = [](auto v) { return static_cast<std::int64_t>(v); };
  a["run_stage"] = i64(stage_);
  a["run_have_ref"] = i64(have_ref_ ? 1 : 0);
  a["run_ref_l1"] = ref_.l1;
  a["run_ref_l2"] = ref_.l2;
  a["run_q_prev"] = q_prev_;
  a["run_states_written"] = i64(states_written_);
  a["run_wall_seconds"] = wall_before_ + seconds_since(t0_);
  a["pr_started"] = i64(pr_.started);
  a["pr_done"] = i64(pr_.done);
  a["pr_steps"] = i64(pr_.steps);
  a["pr_state"] = i64(pr_.state);
  a["pr_state_steps"] = i64(pr_.state_steps);
  a["pr_in_state"] = i64(pr_.in_state);
  a["pr_episode"] = i64(pr_.episode);
  a["pr_next_creep"] = i64(pr_.next_creep);
  a["pr_next_snapshot"] = i64(pr_.next_snapshot);
  a["pr_relaxing"] = i64(pr_.relaxing);
  a["pr_range_end"] = pr_.range_end;
  a["pr_last_deps2"] = pr_.last_deps2;
  a["pr_no_equilibrium"] = i64(pr_.no_equilibrium);
  cp.arrays["pr_values"] = std::vector<double>{
      pr_.q_start,      pr_.q_target,     pr_.hold[0],      pr_.hold[1],      pr_.episode_t0,
      pr_.eps_stage[0], pr_.eps_stage[1], pr_.eps_stage[2], pr_.eps_state[0], pr_.eps_state[1],
      pr_.eps_state[2]};
  cp.arrays["run_stage_steps"] = stage_steps_;
  std::vector<double> finals;
  for (const auto& r : stage_final_) finals.insert(finals.end(), r.begin(), r.end());
  cp.arrays["run_stage_final"] = finals;
  a["run_preparing"] = i64(preparing_ ? 1 : 0);
  a["prep_started"] = i64(prep_.started);
  a["prep_steps"] = i64(prep_.steps);
  a["prep_test_mu"] = i64(prep_.test_mu);
  for (auto* w : {&series_, &states_, &creep_, &perturb_, &prep_table_}) {
    if (*w) a[fmt::format("bytes_{}", (*w)->path().filename().string())] = i64((*w)->bytes());
  }
  io::write_checkpoint(out_ / "checkpoint.h5", cp);
  last_checkpoint_ = Clock::now();
}

int Runner::stop_for_resume() {
  write_checkpoint();
  for (auto* w : {&series_, &states_, &creep_, &perturb_, &prep_table_}) {
    if (*w) (*w)->suspend();
  }
  const std::string why = signal_received() != 0 ? fmt::format("signal {}", signal_received())
                                        : fmt::format("--interrupt-after {}", interrupt_after_);
  const std::string where =
      preparing_ ? std::string("the preparation") : fmt::format("stage {}", stage_ + 1);
  const std::string msg =
      fmt::format("interrupted ({}) at step {}, {}; checkpoint written. Continue with:\n"
                  "  grains resume {}",
                  why, sys_->steps(), where, out_.string());
  progress_.done();
  std::fprintf(stderr, "grains run: %s\n", msg.c_str());  // even with --quiet
  log(msg);
  if (log_) std::fclose(log_);
  log_ = nullptr;
  return 130;
}

// A simulation failure: the diagnosis goes to stderr, log.txt and summary.json;
// the tables stay ".partial" (incomplete) and the last checkpoint stays.
int Runner::failed(const SimulationError& e) {
  progress_.done();
  const std::string where =
      preparing_ ? std::string("the preparation")
      : stage_ < study_.stages.size()
          ? fmt::format("stage {} ({})", stage_ + 1, study_.stages[stage_].kind)
          : std::string("the end of the run");
  log(fmt::format("simulation failed in {}: {}", where, e.what()));
  std::fprintf(stderr, "grains run: simulation failed in %s: %s\n", where.c_str(), e.what());
  for (auto* w : {&series_, &states_, &creep_, &perturb_, &prep_table_}) {
    if (*w) (*w)->suspend();
  }
  if (sys_) write_summary(e.what());
  if (fs::exists(out_ / "checkpoint.h5")) {
    std::fprintf(stderr, "grains run: the last checkpoint is %s\n",
                 (out_ / "checkpoint.h5").string().c_str());
  }
  if (log_) std::fclose(log_);
  log_ = nullptr;
  return 3;
}

int Runner::guarded(int (Runner::*f)()) {
  try {
    return (this->*f)();
  } catch (const SimulationError& e) {
    return failed(e);
  }
}

int Runner::prepare() {
  const io::Study& s = study_;
  if (!resuming_prep_ && !s.sample.from.empty()) {
    // A given sample is taken as it is (e.g. the sample.h5 of `grains prepare`).
    const SampleState sample = load_sample(s.sample.from);
    sys_ = std::make_unique<System>(sample, contact_params(s, s.contact.mu), integration_params(s));
    say(fmt::format("{} disks from {}, dt = {:.4g}, {} thread(s)", sys_->grains().size(),
                    s.sample.from, sys_->dt(), sys_->threads()));
    return 0;
  }
  preparing_ = true;
  if (!resuming_prep_) {
    const SampleState gas = study_sample(s);
    sys_ = std::make_unique<System>(gas, contact_params(s, s.preparation.mu), integration_params(s));
    say(fmt::format("preparation of {} disks, dt = {:.4g}, {} thread(s), output {}",
                    sys_->grains().size(), sys_->dt(), sys_->threads(), out_.string()));
    prep_table_.emplace(out_ / "preparation.csv", io::measurement_columns(walls()));
  }
  const PreparationParams pp = preparation_params(s);
  const auto t0 = Clock::now();
  const std::uint64_t step0 = sys_->steps();
  const auto record = [&](const Measurements& m, bool) {
    prep_table_->row(io::measurement_row(m, walls()));
    const double sec = seconds_since(t0);
    const double rate = sec > 0 ? static_cast<double>(sys_->grains().size() * (m.step - step0)) / sec : 0.0;
    progress_.update(fmt::format("prepare  step {:>9}  phi {:.4f}  p {:.4f}  fmax {:.2e}  {:.3g} p-steps/s",
                                 m.step, m.phi, m.p, m.fmax, rate));
  };
  // Between steps after each check or record: stop for a resume, or write a
  // periodic checkpoint and go on.
  const auto stop = [&] {
    if (interrupted()) return true;
    if (seconds_since(last_checkpoint_) > checkpoint_seconds_) write_checkpoint();
    return false;
  };
  const PreparationResult res = prepare_isotropic(*sys_, pp, record, prep_, stop);
  if (res.interrupted) return stop_for_resume();
  prep_table_->close();
  prep_table_.reset();
  io::write_sample_h5(out_ / "prepared.h5", sys_->export_state(), model_attributes(s, *sys_));
  if (!res.equilibrium) {
    throw SimulationError(fmt::format(
        "preparation: no equilibrium after {} steps (fmax = {:.3g} aP, torque_max = {:.3g} a^2P, "
        "stress error {:.3g}); raise preparation.max_steps or the tolerances",
        res.steps, res.final.fmax, res.final.torque_max, res.final.stress_error));
  }
  preparing_ = false;
  say(fmt::format("prepared after {} steps: phi = {:.4f}, z = {:.3f}, x0 = {:.3f}, p = {:.5f}",
                  res.steps, res.final.phi, res.final.z, res.final.x0, res.final.p));
  return 0;
}

int Runner::stages() {
  for (; stage_ < study_.stages.size(); ++stage_) {
    const StageSpec spec = stage_spec(study_, stage_);
    const std::string name = fmt::format("stage.{}", stage_ + 1);
    if (!have_ref_) {
      ref_ = {sys_->cell().box(0), sys_->cell().box(1)};
      have_ref_ = true;
    }
    if (!pr_.started) say(fmt::format("stage {}: {}", stage_ + 1, to_string(spec.kind)));
    rate_steps0_ = sys_->steps();
    rate_t0_ = Clock::now();
    for (;;) {
      const StageStatus st = run_stage(*sys_, spec, name, ref_, q_prev_, pr_, *this);
      if (st == StageStatus::done) break;
      if (interrupted()) return stop_for_resume();
      write_checkpoint();  // periodic: the run goes on
    }
    progress_.done();
    if (spec.kind == StageKind::sic || spec.kind == StageKind::static_method) q_prev_ = pr_.q_target;
    const Measurements m = measure(*sys_, study_.preparation.pressure);
    stage_final_.push_back(stage_row(walls(), {static_cast<double>(stage_ + 1)}, m, ref_));
    stage_steps_.push_back(static_cast<std::int64_t>(pr_.steps));
    const Strains e = strains(m.l1, m.l2, ref_);
    if (!pr_.range_end.empty()) {
      range_end_ = fmt::format("stage {} (static): {}", stage_ + 1, pr_.range_end);
      q1_ = pr_.q_target;
      say(range_end_);
    }
    if (pr_.no_equilibrium && spec.kind != StageKind::sic) {
      no_equilibrium_ = fmt::format(
          "stage {} ({}): creep episode {} flows: the sample strained by more than {} under the "
          "held stresses (q = {:.6g}; now eps2 = {:.6g}, measured q = {:.6g}, fmax = {:.3g} aP): "
          "creep that goes on, the sample fails under this load, the stage and the study end here",
          stage_ + 1, to_string(spec.kind), pr_.episode, spec.max_strain_per_state,
          pr_.hold[1] / pr_.hold[0] - 1.0, e.eps2, m.q, m.fmax);
      say(no_equilibrium_);
    } else if (pr_.no_equilibrium) {
      no_equilibrium_ = fmt::format(
          "stage {} (sic): no equilibrium at q = {:.6g} (within {} steps, or the state strained "
          "by more than {}; last equilibrium q = {:.6g}; now fmax = {:.3g} aP, stress error "
          "{:.3g}): the sample fails under this load, the stage and the study end here",
          stage_ + 1, pr_.q_target, spec.max_steps_per_state, spec.max_strain_per_state,
          pr_.q_target - spec.dq, m.fmax, m.stress_error);
      say(no_equilibrium_);
    }
    if (spec.kind == StageKind::sic && pr_.state == 0 && !pr_.no_equilibrium) {
      say(fmt::format("note: stage {} had no state to reach: it starts at q = {:.4g}, already "
                      "beyond its last target {} = {:.4g}",
                      stage_ + 1, pr_.q_start, spec.dq > 0 ? "q_max" : "q_min", spec.q_end));
    }
    say(fmt::format("stage {} done after {} steps: eps2 = {:.5f}, epsv = {:.5f}, q = {:.5f}, z = {:.3f}",
                    stage_ + 1, pr_.steps, e.eps2, e.epsv, m.q, m.z));
    const bool stop = pr_.no_equilibrium;
    pr_ = StageProgress{};
    if (stop) {
      ++stage_;
      break;  // later stages would start from a failing sample
    }
    if (stage_ + 1 < study_.stages.size()) {
      ++stage_;
      write_checkpoint();  // at the boundary: the next stage starts from here
      --stage_;
    }
  }
  return finish();
}

void Runner::write_summary(const std::string& error) {
  io::JsonObject summary;
  const Measurements m = measure(*sys_, study_.preparation.pressure);
  io::add_measurements(summary, m);
  const Strains e = strains(m.l1, m.l2, ref_);
  summary.set("eps1", e.eps1).set("eps2", e.eps2).set("epsv", e.epsv);
  summary.set("n", static_cast<std::int64_t>(sys_->grains().size()))
      .set("kappa", study_.contact.kappa)
      .set("steps", sys_->steps())
      .set("wall_seconds", wall_before_ + seconds_since(t0_))
      .set("seed", static_cast<std::int64_t>(study_.sample.seed))
      .set("version", GRAINS_VERSION);
  std::vector<io::JsonObject> stages;
  const std::vector<std::string> cols = stage_columns(walls(), {"stage"});
  for (std::size_t k = 0; k < study_.stages.size(); ++k) {
    io::JsonObject st;
    st.set("index", static_cast<std::int64_t>(k + 1)).set("kind", study_.stages[k].kind);
    if (k < stage_final_.size()) {
      st.set("steps", stage_steps_[k]);
      for (const char* c : {"eps1", "eps2", "epsv", "q", "p", "phi", "z", "x0", "xs"}) {
        const auto it = std::find(cols.begin(), cols.end(), c);
        st.set(c, stage_final_[k][static_cast<std::size_t>(it - cols.begin())]);
      }
      st.set("done", true);
    } else {
      st.set("done", false);
    }
    stages.push_back(std::move(st));
  }
  summary.set("stages", std::move(stages));
  if (!no_equilibrium_.empty()) summary.set("ended_early", no_equilibrium_);
  if (!range_end_.empty()) summary.set("q1", q1_).set("range_end", range_end_);
  if (!error.empty()) summary.set("error", error);
  io::write_file_atomic(out_ / "summary.json", summary.dump() + "\n");
}

// The stage plots, with Debian's matplotlib; a missing Python is a warning.
void plot(const fs::path& out, const std::function<void(const std::string&)>& say) {
  bool ok = false;
  const std::string text = run_plot_script("plot_stage.py", out, ok);
  if (!ok) {
    say(fmt::format("warning: the plots were not made: {}", text));
  } else if (!text.empty()) {
    say("plots: " + text);
  }
}

// A picture of every snapshot (snapshots/<name>.png), drawn by python/render.py.
void render_snapshots(const fs::path& out, const std::function<void(const std::string&)>& say) {
  std::vector<std::pair<fs::path, fs::path>> jobs;
  if (fs::is_directory(out / "snapshots")) {
    for (const auto& e : fs::directory_iterator(out / "snapshots")) {
      if (e.path().extension() == ".h5") {
        jobs.emplace_back(e.path(), fs::path(e.path()).replace_extension(".png"));
      }
    }
  }
  std::sort(jobs.begin(), jobs.end());
  if (jobs.empty()) return;
  bool ok = false;
  std::string text;
  try {
    text = render_pictures(jobs, RenderOptions{}, ok);
  } catch (const std::exception& e) {
    text = e.what();
  }
  if (!ok) {
    say(fmt::format("warning: the pictures of the snapshots were not drawn: {}", text));
  } else {
    say(fmt::format("pictures: {} in {}", jobs.size(), (out / "snapshots").string()));
  }
}

int Runner::finish() {
  for (auto* w : {&series_, &states_, &creep_, &perturb_}) {
    if (*w) (*w)->close();
  }
  write_summary("");
  plot(out_, [this](const std::string& s) { say(s); });
  if (pictures_) render_snapshots(out_, [this](const std::string& s) { say(s); });
  std::error_code ec;
  fs::remove(out_ / "checkpoint.h5", ec);
  say(fmt::format("done in {:.1f} s; outputs in {}", wall_before_ + seconds_since(t0_),
                  out_.string()));
  for (std::size_t k = 0; k < study_.stages.size(); ++k) {
    const fs::path png = out_ / fmt::format("stage{}_{}.png", k + 1, study_.stages[k].kind);
    if (fs::exists(png)) say(fmt::format("plot of stage {}: {}", k + 1, png.string()));
  }
  if (log_) std::fclose(log_);
  log_ = nullptr;
  return 0;
}

int Runner::fresh() {
  open_log(false);
  io::write_file_atomic(out_ / "study.toml", io::to_toml(study_, GRAINS_VERSION));
  return after_preparation();
}

// The preparation (from the start, or resumed), then the stages.
int Runner::after_preparation() {
  if (const int rc = guarded(&Runner::prepare); rc != 0) return rc;
  open_tables(false, nullptr);
  if (study_.stages.empty()) return finish();
  write_checkpoint();
  if (interrupted()) return stop_for_resume();
  return guarded(&Runner::stages);
}

int Runner::resume() {
  const io::Checkpoint cp = io::read_checkpoint(out_ / "checkpoint.h5");
  open_log(true);
  const auto& a = cp.attributes;
  const fs::path file = out_ / "checkpoint.h5";
  const auto i64 = [&](const char* k) { return checkpoint_entry<std::int64_t>(a, k, file); };
  const auto dbl = [&](const char* k) { return checkpoint_entry<double>(a, k, file); };
  const auto doubles = [&](const char* k) {
    return checkpoint_entry<std::vector<double>>(cp.arrays, k, file);
  };
  stage_ = static_cast<std::size_t>(i64("run_stage"));
  have_ref_ = i64("run_have_ref") != 0;
  ref_ = {dbl("run_ref_l1"), dbl("run_ref_l2")};
  q_prev_ = dbl("run_q_prev");
  states_written_ = static_cast<std::uint64_t>(i64("run_states_written"));
  wall_before_ = dbl("run_wall_seconds");
  pr_.started = i64("pr_started") != 0;
  pr_.done = i64("pr_done") != 0;
  pr_.steps = static_cast<std::uint64_t>(i64("pr_steps"));
  pr_.state = static_cast<std::uint64_t>(i64("pr_state"));
  pr_.state_steps = static_cast<std::uint64_t>(i64("pr_state_steps"));
  pr_.in_state = i64("pr_in_state") != 0;
  pr_.episode = static_cast<std::uint64_t>(i64("pr_episode"));
  pr_.next_creep = static_cast<std::uint64_t>(i64("pr_next_creep"));
  pr_.next_snapshot = static_cast<std::uint64_t>(i64("pr_next_snapshot"));
  pr_.relaxing = i64("pr_relaxing") != 0;
  pr_.last_deps2 = dbl("pr_last_deps2");
  if (const auto it = a.find("pr_range_end"); it != a.end() && std::holds_alternative<std::string>(it->second)) {
    pr_.range_end = std::get<std::string>(it->second);
  }
  pr_.no_equilibrium = i64("pr_no_equilibrium") != 0;
  const std::vector<double> v = doubles("pr_values");
  if (v.size() != 11) throw io::IoError("checkpoint: pr_values has the wrong size");
  pr_.q_start = v[0];
  pr_.q_target = v[1];
  pr_.hold[0] = v[2];
  pr_.hold[1] = v[3];
  pr_.episode_t0 = v[4];
  for (int k = 0; k < 3; ++k) {
    pr_.eps_stage[k] = v[5 + k];
    pr_.eps_state[k] = v[8 + k];
  }
  stage_steps_ = checkpoint_entry<std::vector<std::int64_t>>(cp.arrays, "run_stage_steps", file);
  sys_ = std::make_unique<System>(cp.engine, contact_params(study_, cp.engine.mu),
                                  integration_params(study_));
  if (const auto it = a.find("run_preparing");
      it != a.end() && std::holds_alternative<std::int64_t>(it->second) &&
      std::get<std::int64_t>(it->second) != 0) {
    // Stopped inside the preparation: it goes on from its progress.
    prep_.started = i64("prep_started") != 0;
    prep_.steps = static_cast<std::uint64_t>(i64("prep_steps"));
    prep_.test_mu = i64("prep_test_mu") != 0;
    prep_table_.emplace(io::CsvWriter::resume(
        out_ / "preparation.csv", io::measurement_columns(walls()),
        static_cast<std::uint64_t>(i64("bytes_preparation.csv"))));
    resuming_prep_ = true;
    say(fmt::format("resuming the preparation at step {}", sys_->steps()));
    return after_preparation();
  }
  const std::vector<double> finals = doubles("run_stage_final");
  const std::size_t width = stage_columns(walls(), {"stage"}).size();
  for (std::size_t k = 0; k + width <= finals.size(); k += width) {
    stage_final_.emplace_back(finals.begin() + static_cast<long>(k),
                              finals.begin() + static_cast<long>(k + width));
  }
  if (stage_ > study_.stages.size()) throw io::IoError("checkpoint: stage index beyond the study");
  open_tables(true, &cp);
  say(fmt::format("resuming at step {}, stage {} of {}", sys_->steps(), stage_ + 1,
                  study_.stages.size()));
  return guarded(&Runner::stages);
}

}  // namespace

io::Study load_run_study(const std::string& file, const std::vector<std::string>& overrides) {
  io::Study study = file.empty() ? default_run_study(overrides) : io::load_study(file, overrides);
  io::validate(study);
  for (std::size_t k = 0; k < study.stages.size(); ++k) {
    stage_spec(study, k).validate(fmt::format("stage.{}", k + 1));
  }
  return study;
}

int run(const RunOptions& o) {
  const bool is_default = o.study.empty();
  io::Study study = load_run_study(o.study, o.overrides);
  const fs::path out = !o.out.empty() ? fs::path(o.out) : fs::path("results") / "default";
  if (o.out.empty() && !is_default) {
    throw ParameterError("--out is required with a study file");
  }
  // The default job replaces its own earlier output; anything else needs --force.
  const bool replace = o.force || (is_default && o.out.empty());
  if (!replace && fs::exists(out / "checkpoint.h5")) {
    throw ParameterError(fmt::format(
        "--out {}: holds an interrupted run; continue it with `grains resume {}`, or start "
        "again with --force",
        out.string(), out.string()));
  }
  prepare_output_dir(out, replace);
  SignalScope signals(true);
  Runner r(out, std::move(study), o.quiet, o.interrupt_after, o.checkpoint_every, o.pictures);
  return r.fresh();
}

int resume(const ResumeOptions& o) {
  const fs::path dir(o.dir);
  if (!fs::exists(dir / "study.toml")) {
    throw ParameterError(fmt::format("resume {}: not a grains run directory (no study.toml)", o.dir));
  }
  io::Study study = io::load_study(dir / "study.toml");
  SignalScope signals(true);
  if (!fs::exists(dir / "checkpoint.h5")) {
    if (fs::exists(dir / "summary.json") && !fs::exists(dir / "series.csv.partial")) {
      throw ParameterError(fmt::format("resume {}: the run is complete (no checkpoint left)", o.dir));
    }
    // Interrupted before the first checkpoint: start again, same study.
    prepare_output_dir(dir, true);
    Runner r(dir, std::move(study), o.quiet, o.interrupt_after, o.checkpoint_every, o.pictures);
    return r.fresh();
  }
  Runner r(dir, std::move(study), o.quiet, o.interrupt_after, o.checkpoint_every, o.pictures);
  return r.resume();
}

}  // namespace grains::app
