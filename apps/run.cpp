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
#include <numeric>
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
#include "run_tables.hpp"
#include "snapshot.hpp"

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

// The study sequencer: the preparation, then the stages in order, with
// checkpoints (periodic, at stage boundaries, on a signal) and the end of the
// run. The stages report to it (StageObserver); it hands their rows to the
// tables and their snapshots to the snapshot writer. Where the run stands is
// one io::RunProgress, which is what a checkpoint holds beside the engine.
class Runner final : public StageObserver {
 public:
  // given: the study's sample.from, already read (and checked), if any.
  Runner(fs::path out, io::Study study, bool quiet, std::uint64_t interrupt_after,
         double checkpoint_every, bool pictures, std::optional<SampleState> given = std::nullopt)
      : out_(std::move(out)),
        study_(std::move(study)),
        given_(std::move(given)),
        pictures_(pictures),
        interrupt_after_(interrupt_after),
        checkpoint_seconds_(checkpoint_every),
        log_(out_, quiet),
        tables_(out_, study_.sample.boundary == Boundary::walls, study_.stages) {
    if (!(checkpoint_every > 0.0)) {
      throw ParameterError(fmt::format("--checkpoint-every = {}: must be > 0 (seconds)", checkpoint_every));
    }
  }

  int fresh();
  int resume();

  // StageObserver
  void series(const Measurements& m) override {
    tables_.series(stage_number(), m, run_.ref);
    if (study_.stages[run_.stage].kind == StageKind::shear) tables_.shear(stage_number(), m, run_.ref);
  }
  void state(const Measurements& m, std::uint64_t steps, double q_target, const StrainTypes& types,
             bool static_failed) override {
    ++run_.states_written;
    tables_.state(stage_number(), m, run_.ref, steps, q_target, types, static_failed);
  }
  void static_state(const Measurements& m, double q_target, const StaticStateInfo& i,
                    const StrainTypes& types) override {
    ++run_.states_written;
    tables_.static_state(stage_number(), m, run_.ref, q_target, i, types);
  }
  void creep(const Measurements& m, std::uint64_t episode, double t_creep,
             const ResponseType& type) override {
    tables_.creep(stage_number(), m, run_.ref, episode, t_creep, type);
    if (type.rearranged >= 0) {
      log_.log(fmt::format("stage {} creep episode {}: {}", stage_number(), episode,
                           type.rearranged ? "a rearrangement" : "type I only (the network's response)"));
    }
  }
  void perturb(const Measurements& m, std::uint64_t repeat, const Strains& inc, const Strains& tot,
               std::uint64_t steps, const ResponseType& type) override {
    tables_.perturb(stage_number(), m, run_.ref, repeat, inc, tot, steps, type);
  }
  void restart_state(const Measurements& m, std::uint64_t restart, std::uint64_t from_state,
                     double q_target, const StaticStateInfo& info) override {
    tables_.restart_state(stage_number(), m, run_.ref, restart, from_state, q_target, info);
  }
  void restart_end(std::uint64_t restart, std::uint64_t from_state, double q_last, std::size_t states,
                   const std::string& range_end) override {
    log_.log(fmt::format("stage {} static restart {} from SIC state {}: {} states to q = {:.6g}; {}",
                         stage_number(), restart, from_state, states, q_last,
                         range_end.empty() ? std::string("to q_max") : range_end));
  }
  void snapshot(const std::string& label) override {
    write_snapshot(fmt::format("stage{}_{}", stage_number(), label));
  }
  void progress(double fraction, const Measurements& m) override;
  // Interrupted (signal, --interrupt-after), or a periodic checkpoint is due.
  bool stop_requested() override {
    return interrupted() || seconds_since(last_checkpoint_) > checkpoint_seconds_;
  }

 private:
  std::size_t stage_number() const { return static_cast<std::size_t>(run_.stage) + 1; }
  int prepare();
  int after_preparation();
  int stages();
  void end_of_stage(const StageSpec& spec);
  void write_checkpoint();
  void write_snapshot(const std::string& name);
  int finish();
  bool interrupted() const {
    return signal_received() != 0 || (interrupt_after_ > 0 && sys_->steps() >= interrupt_after_);
  }
  int stop_for_resume();
  int failed(const SimulationError& e);
  int guarded(int (Runner::*f)());
  void write_summary(const std::string& error);
  void say(const std::string& line) { log_.say(line); }
  void say_cell_mass_note() {
    const std::string note = io::cell_mass_note(study_.integration.cell_mass_factor,
                                                sys_->grains().size(), sys_->cell().walls);
    if (!note.empty()) say(note);
  }

  fs::path out_;
  io::Study study_;
  std::optional<SampleState> given_;
  bool pictures_;
  std::uint64_t interrupt_after_;
  double checkpoint_seconds_;
  RunLog log_;
  RunTables tables_;
  std::unique_ptr<System> sys_;
  io::RunProgress run_;
  bool resuming_prep_ = false;  // prepare() continues a checkpointed preparation
  std::string no_equilibrium_;  // why the study ended early, or empty
  std::string range_end_;       // static stage: why its stability range ended
  double q1_ = kNaN;
  Clock::time_point t0_ = Clock::now();
  Clock::time_point last_checkpoint_ = Clock::now();
  std::uint64_t rate_steps0_ = 0;
  Clock::time_point rate_t0_ = Clock::now();
  double eta_fraction0_ = kNaN;  // the stage's fraction at this session's first report
  Clock::time_point eta_t0_ = Clock::now();
};

void Runner::progress(double fraction, const Measurements& m) {
  const double sec = seconds_since(rate_t0_);
  const double rate = sec > 0 ? static_cast<double>(sys_->grains().size() *
                                                    (sys_->steps() - rate_steps0_)) / sec
                              : 0.0;
  const StageKind kind = study_.stages[run_.stage].kind;
  const Strains e = strains(m.l1, m.l2, run_.ref);
  std::string what = kind == StageKind::sic || kind == StageKind::perturb || kind == StageKind::static_method
                         ? fmt::format("q {:.4f}", m.q)
                         : fmt::format("eps2 {:.5f}", e.eps2);
  if (kind == StageKind::shear) {
    what = fmt::format("gamma {:.4f}  mu_eff {:.3f}  I {:.1e}", shear_strain(m, run_.ref),
                       effective_friction(m), m.inertial);
  }
  if (kind == StageKind::creep || run_.progress.in_state) what += fmt::format("  fmax {:.1e}", m.fmax);
  // The pace of this session: a resumed stage starts at its checkpoint's fraction.
  if (!(eta_fraction0_ >= 0.0)) {
    eta_fraction0_ = fraction;
    eta_t0_ = Clock::now();
  }
  const double eta = remaining_seconds(seconds_since(eta_t0_), eta_fraction0_, fraction);
  log_.progress(fmt::format("stage {}/{} {:<7} {:5.1f}%  {}  {:.3g} p-steps/s  ETA {}", stage_number(),
                            study_.stages.size(), to_string(kind), 100.0 * fraction, what, rate,
                            kind == StageKind::creep ? "?" : duration_text(eta)),
                fraction >= 1.0);
}

// snapshots/<name>.h5 (the sample with the model and the strain reference)
// and the ParaView files <name>.vtp (grains, contacts) and, with walls,
// <name>_walls.vtp.
void Runner::write_snapshot(const std::string& name) {
  fs::create_directories(out_ / "snapshots");
  const System& sys = *sys_;
  io::Attributes attrs = io::model_attributes(study_, sys.dt());
  attrs["stage"] = static_cast<std::int64_t>(stage_number());
  attrs["label"] = name;
  attrs["ref_l1"] = run_.ref.l1;
  attrs["ref_l2"] = run_.ref.l2;
  // Both files from the engine, an array at a time (no copy of a 10^6-disk
  // state): the sample's header (cell, contacts), then its per-grain arrays.
  write_sample_h5(out_ / "snapshots" / (name + ".h5"), sys, attrs);
  const std::vector<std::uint8_t> rattler = rattlers_by_id(sys);
  std::vector<std::uint32_t> id(sys.grains().size());
  std::iota(id.begin(), id.end(), std::uint32_t{0});
  io::write_vtp(out_ / "snapshots" / name, vtk_frame(sys, rattler, id), study_.output.vtp);
  const Cell& c = sys.cell();
  if (c.walls) {
    double pos[4], force[4];
    for (int w = 0; w < 4; ++w) {
      pos[w] = c.wall[w].position;
      force[w] = c.wall[w].force;
    }
    io::write_walls_vtp(out_ / "snapshots" / name, c.length[0], c.length[1], pos, force);
  }
}

void Runner::write_checkpoint() {
  io::Checkpoint cp;
  cp.engine = sys_->save_scalars();  // the arrays written from the engine, uncopied
  cp.run = run_;
  cp.run.wall_seconds = run_.wall_seconds + seconds_since(t0_);
  cp.run.table_bytes = tables_.bytes();
  const System& sys = *sys_;
  io::write_checkpoint(out_ / "checkpoint.h5", cp, sys.grains(), sys.pairs());
  last_checkpoint_ = Clock::now();
}

int Runner::stop_for_resume() {
  write_checkpoint();
  tables_.suspend();
  const std::string why = signal_received() != 0 ? fmt::format("signal {}", signal_received())
                                                 : fmt::format("--interrupt-after {}", interrupt_after_);
  const std::string where =
      run_.preparing ? std::string("the preparation") : fmt::format("stage {}", stage_number());
  log_.shout(fmt::format("interrupted ({}) at step {}, {}; checkpoint written. Continue with:\n"
                         "  grains resume {}",
                         why, sys_->steps(), where, out_.string()));
  log_.close();
  return 130;
}

// A simulation failure: the diagnosis goes to stderr, log.txt and summary.json;
// the tables stay ".partial" (incomplete) and the last checkpoint stays.
int Runner::failed(const SimulationError& e) {
  const std::string where =
      run_.preparing ? std::string("the preparation")
      : run_.stage < study_.stages.size()
          ? fmt::format("stage {} ({})", stage_number(), to_string(study_.stages[run_.stage].kind))
          : std::string("the end of the run");
  log_.shout(fmt::format("simulation failed in {}: {}", where, e.what()));
  tables_.suspend();
  if (sys_) write_summary(e.what());
  if (fs::exists(out_ / "checkpoint.h5")) {
    std::fprintf(stderr, "grains run: the last checkpoint is %s\n",
                 (out_ / "checkpoint.h5").string().c_str());
  }
  log_.close();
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
    if (!given_) given_ = io::load_sample(s.sample.from);
    io::check_memory(s, given_->size());
    sys_ = std::make_unique<System>(std::move(*given_), io::contact_params(s), io::integration_params(s));
    given_.reset();
    release_free_memory();
    say(fmt::format("{} disks from {}, dt = {}, {} thread(s)", sys_->grains().size(),
                    s.sample.from, sys_->dt(), sys_->threads()));
    say_cell_mass_note();
    return 0;
  }
  run_.preparing = true;
  if (!resuming_prep_) {
    SampleState gas = io::study_sample(s);
    sys_ = std::make_unique<System>(std::move(gas), io::contact_params(s, s.preparation.mu_prep),
                                    io::integration_params(s));
    say(fmt::format("preparation of {} disks, dt = {}, {} thread(s), output {}",
                    sys_->grains().size(), sys_->dt(), sys_->threads(), out_.string()));
    say_cell_mass_note();
    tables_.open_preparation();
  }
  const PreparationParams pp = io::preparation_params(s);
  const auto t0 = Clock::now();
  const std::uint64_t step0 = sys_->steps();
  const auto record = [&](const Measurements& m, bool) {
    tables_.preparation_row(m);
    const double sec = seconds_since(t0);
    const double rate = sec > 0 ? static_cast<double>(sys_->grains().size() * (m.step - step0)) / sec : 0.0;
    log_.progress(fmt::format("prepare  step {:>9}  phi {:.4f}  p {:.4f}  fmax {:.2e}  {:.3g} p-steps/s",
                              m.step, m.phi, m.p, m.fmax, rate),
                  false);
  };
  // Between steps after each check or record: stop for a resume, or write a
  // periodic checkpoint and go on.
  const auto stop = [&] {
    if (interrupted()) return true;
    if (seconds_since(last_checkpoint_) > checkpoint_seconds_) write_checkpoint();
    return false;
  };
  const PreparationResult res = prepare_isotropic(*sys_, pp, record, run_.prep, stop);
  if (res.interrupted) return stop_for_resume();
  tables_.close_preparation();
  if (!res.equilibrium) {
    // Not a prepared sample: kept under a name that says so, and marked.
    io::Attributes attrs = io::model_attributes(s, sys_->dt());
    attrs[io::kEquilibriumAttribute] = std::int64_t{0};
    write_sample_h5(out_ / "prepared.failed.h5", *sys_, attrs);
    throw SimulationError(fmt::format(
        "preparation: no equilibrium after {} steps (criterion {}: {}); raise "
        "preparation.max_steps or the tolerances (the last state is prepared.failed.h5)",
        res.steps, to_name(s.preparation.tol.criterion),
        describe_equilibrium(res.final, s.preparation.tol)));
  }
  io::Attributes attrs = io::model_attributes(s, sys_->dt());
  attrs[io::kEquilibriumAttribute] = std::int64_t{1};
  write_sample_h5(out_ / "prepared.h5", *sys_, attrs);
  run_.preparing = false;
  say(fmt::format("prepared after {} steps: phi = {:.4f}, z = {:.3f}, x0 = {:.3f}, p = {:.5f}",
                  res.steps, res.final.phi, res.final.z, res.final.x0, res.final.p));
  return 0;
}

int Runner::stages() {
  for (; run_.stage < study_.stages.size(); ++run_.stage) {
    const StageSpec spec = io::stage_spec(study_, run_.stage);
    const std::string name = fmt::format("stage.{}", stage_number());
    if (!run_.have_ref) {
      run_.ref = {sys_->cell().box(0), sys_->cell().box(1),
                  sys_->cell().tilt + sys_->cell().tilt_remapped};
      run_.have_ref = true;
    }
    if (!run_.progress.started) say(fmt::format("stage {}: {}", stage_number(), to_string(spec.kind)));
    rate_steps0_ = sys_->steps();
    rate_t0_ = Clock::now();
    eta_fraction0_ = kNaN;
    for (;;) {
      const StageStatus st = run_stage(*sys_, spec, name, run_.ref, run_.q_prev, run_.progress, *this);
      if (st == StageStatus::done) break;
      if (interrupted()) return stop_for_resume();
      write_checkpoint();  // periodic: the run goes on
    }
    log_.end_progress();
    end_of_stage(spec);
    const bool stop = run_.progress.no_equilibrium;
    run_.progress = StageProgress{};
    if (stop) {
      ++run_.stage;
      break;  // later stages would start from a failing sample
    }
    if (run_.stage + 1 < study_.stages.size()) {
      ++run_.stage;
      write_checkpoint();  // at the boundary: the next stage starts from here
      --run_.stage;
    }
  }
  return finish();
}

// The stage's final row and steps, and what it says about the sample.
void Runner::end_of_stage(const StageSpec& spec) {
  const StageProgress& pr = run_.progress;
  const std::size_t k = stage_number();
  if (spec.kind == StageKind::sic || spec.kind == StageKind::static_method) run_.q_prev = pr.q_target;
  const Measurements m = measure(*sys_, study_.preparation.pressure);
  const std::vector<double> row = stage_row(tables_.walls(), {static_cast<double>(k)}, m, run_.ref);
  run_.stage_final.insert(run_.stage_final.end(), row.begin(), row.end());
  run_.stage_steps.push_back(static_cast<std::int64_t>(pr.steps));
  const Strains e = strains(m.l1, m.l2, run_.ref);
  if (!pr.range_end.empty()) {
    range_end_ = fmt::format("stage {} (static): {}", k, pr.range_end);
    q1_ = pr.q_target;
    say(range_end_);
  }
  if (pr.no_equilibrium && spec.kind != StageKind::sic) {
    no_equilibrium_ = fmt::format(
        "stage {} ({}): creep episode {} flows: the sample strained by more than {} under the "
        "held stresses (q = {:.6g}; now eps2 = {:.6g}, measured q = {:.6g}, fmax = {:.3g} aP): "
        "creep that goes on, the sample fails under this load, the stage and the study end here",
        k, to_string(spec.kind), pr.episode, spec.max_strain_per_state,
        pr.hold[1] / pr.hold[0] - 1.0, e.eps2, m.q, m.fmax);
    say(no_equilibrium_);
  } else if (pr.no_equilibrium) {
    no_equilibrium_ = fmt::format(
        "stage {} (sic): no equilibrium at q = {:.6g} (within {} steps, or the state strained "
        "by more than {}; last equilibrium q = {:.6g}; now fmax = {:.3g} aP, stress error "
        "{:.3g}): the sample fails under this load, the stage and the study end here",
        k, pr.q_target, spec.max_steps_per_state, spec.max_strain_per_state, pr.q_target - spec.dq,
        m.fmax, m.stress_error);
    say(no_equilibrium_);
  }
  if (spec.kind == StageKind::sic && pr.state == 0 && !pr.no_equilibrium) {
    say(fmt::format("note: stage {} had no state to reach: it starts at q = {:.4g}, already "
                    "beyond its last target {} = {:.4g}",
                    k, pr.q_start, spec.dq > 0 ? "q_max" : "q_min", spec.q_end()));
  }
  say(fmt::format("stage {} done after {} steps: eps2 = {:.5f}, epsv = {:.5f}, q = {:.5f}, z = {:.3f}",
                  k, pr.steps, e.eps2, e.epsv, m.q, m.z));
}

void Runner::write_summary(const std::string& error) {
  io::JsonObject summary;
  const Measurements m = measure(*sys_, study_.preparation.pressure);
  io::add_measurements(summary, m);
  const Strains e = strains(m.l1, m.l2, run_.ref);
  summary.set("eps1", e.eps1).set("eps2", e.eps2).set("epsv", e.epsv);
  summary.set("n", static_cast<std::int64_t>(sys_->grains().size()))
      .set("kappa", study_.contact.kappa)
      .set("dt", sys_->dt())
      .set("steps", sys_->steps())
      .set("wall_seconds", run_.wall_seconds + seconds_since(t0_))
      .set("seed", static_cast<std::int64_t>(study_.sample.seed))
      .set("version", GRAINS_VERSION);
  std::vector<io::JsonObject> stages;
  const std::vector<std::string> cols = stage_columns(tables_.walls(), {"stage"});
  for (std::size_t k = 0; k < study_.stages.size(); ++k) {
    io::JsonObject st;
    st.set("index", static_cast<std::int64_t>(k + 1)).set("kind", to_string(study_.stages[k].kind));
    if (k < run_.stage_steps.size()) {
      st.set("steps", run_.stage_steps[k]);
      const double* row = run_.stage_final.data() + k * cols.size();
      for (const char* c : {"eps1", "eps2", "epsv", "q", "p", "phi", "z", "x0", "xs"}) {
        const auto it = std::find(cols.begin(), cols.end(), c);
        st.set(c, row[it - cols.begin()]);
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
  tables_.close();
  write_summary("");
  sys_.reset();  // the plots and pictures need memory, not the engine
  const auto say_fn = [this](const std::string& s) { say(s); };
  plot(out_, say_fn);
  if (pictures_) render_snapshots(out_, say_fn);
  std::error_code ec;
  fs::remove(out_ / "checkpoint.h5", ec);
  say(fmt::format("done in {:.1f} s; outputs in {}", run_.wall_seconds + seconds_since(t0_),
                  out_.string()));
  for (std::size_t k = 0; k < study_.stages.size(); ++k) {
    const fs::path png = out_ / fmt::format("stage{}_{}.png", k + 1, to_string(study_.stages[k].kind));
    if (fs::exists(png)) say(fmt::format("plot of stage {}: {}", k + 1, png.string()));
  }
  log_.close();
  return 0;
}

int Runner::fresh() {
  log_.open(false);
  io::write_file_atomic(out_ / "study.toml", io::to_toml(study_, GRAINS_VERSION));
  return after_preparation();
}

// The preparation (from the start, or resumed), then the stages.
int Runner::after_preparation() {
  if (const int rc = guarded(&Runner::prepare); rc != 0) return rc;
  tables_.open_stages();
  if (study_.stages.empty()) return finish();
  write_checkpoint();
  if (interrupted()) return stop_for_resume();
  return guarded(&Runner::stages);
}

int Runner::resume() {
  io::Checkpoint cp = io::read_checkpoint(out_ / "checkpoint.h5");
  log_.open(true);
  run_ = std::move(cp.run);
  if (cp.rectangle_run) {
    // A run begun before the tilt's default became "auto" (sigma_12 held at 0
    // in a periodic cell) finishes as it began, in a rectangle.
    auto rectangle = [](TiltControl& t) {
      if (t == TiltControl::automatic) t = TiltControl::fixed;
    };
    rectangle(study_.preparation.tilt);
    for (StageSpec& st : study_.stages) rectangle(st.tilt);
  }
  // The friction in force comes from the state (mu_prep while preparing), the
  // damping from the progress (zeta_prep until the test's law is set).
  ContactParams contact = io::contact_params(study_);
  if (run_.preparing && !run_.prep.test_mu) contact.zeta = study_.preparation.zeta_prep;
  // The checkpoint's arrays become the engine's (no second copy for the rest of the run).
  sys_ = std::make_unique<System>(std::move(cp.engine), contact, io::integration_params(study_));
  if (run_.preparing) {
    // Stopped inside the preparation: it goes on from its progress.
    const auto it = run_.table_bytes.find("preparation.csv");
    if (it == run_.table_bytes.end()) throw io::IoError("checkpoint has no length of preparation.csv");
    tables_.open_preparation(it->second);
    resuming_prep_ = true;
    say(fmt::format("resuming the preparation at step {}", sys_->steps()));
    return after_preparation();
  }
  if (run_.stage > study_.stages.size()) throw io::IoError("checkpoint: stage index beyond the study");
  const std::size_t width = stage_columns(tables_.walls(), {"stage"}).size();
  if (run_.stage_final.size() != run_.stage_steps.size() * width) {
    throw io::IoError("checkpoint: the final rows of the stages do not match their count");
  }
  tables_.open_stages(&run_.table_bytes);
  say(fmt::format("resuming at step {}, stage {} of {}", sys_->steps(), stage_number(),
                  study_.stages.size()));
  return guarded(&Runner::stages);
}

}  // namespace

io::Study load_run_study(const std::string& file, const std::vector<std::string>& overrides) {
  io::Study study = file.empty() ? default_run_study(overrides) : io::load_study(file, overrides);
  io::validate(study);  // every key and each stage's own checks
  return study;
}

int run(const RunOptions& o) {
  const bool is_default = o.study.empty();
  return run_study(load_run_study(o.study, o.overrides), is_default, o);
}

int run_study(io::Study study, bool is_default, const RunOptions& o) {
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
  // The sample is checked before anything is written: a given file is read
  // (and refused if it is a failed preparation's), a gas's memory estimated.
  std::optional<SampleState> given;
  if (!study.sample.from.empty()) given = io::load_sample(study.sample.from);
  io::check_memory(study, given ? given->size() : static_cast<std::size_t>(study.sample.n));
  prepare_output_dir(out, replace);
  SignalScope signals(true);
  Runner r(out, std::move(study), o.quiet, o.interrupt_after, o.checkpoint_every, o.pictures,
           std::move(given));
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
