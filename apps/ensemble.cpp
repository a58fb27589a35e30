// `grains ensemble`: independent samples of one study, each a child
// `grains run` (so its outputs are exactly those of `grains run`), at most
// --jobs at a time, with a state file that lets the same command resume.
#include <fcntl.h>
#include <fmt/format.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "commands.hpp"
#include "common.hpp"
#include "grains/core/error.hpp"
#include "io/output.hpp"
#include "io/sweep.hpp"

extern char** environ;

namespace grains::app {
namespace fs = std::filesystem;

namespace {

// The string value of "key": in a JSON text written by io::JsonObject (or "").
std::string json_string(const std::string& json, const std::string& key) {
  const std::string pat = "\"" + key + "\": \"";
  const auto at = json.find(pat);
  if (at == std::string::npos) return "";
  std::string out;
  for (std::size_t k = at + pat.size(); k < json.size() && json[k] != '"'; ++k) {
    if (json[k] == '\\' && k + 1 < json.size()) ++k;
    out += json[k];
  }
  return out;
}

enum class State { pending, done, failed, running, interrupted };
const char* state_name(State s) {
  switch (s) {
    case State::pending: return "pending";
    case State::done: return "done";
    case State::failed: return "failed";
    case State::running: return "running";
    case State::interrupted: return "interrupted";
  }
  return "pending";
}

struct Sample {
  std::string id;
  std::int64_t seed = 0;
  State state = State::pending;
  bool resume = false;  // a checkpoint is there
  std::string diagnosis;
  pid_t pid = 0;
  std::size_t point = 0;  // of the sweep
  bool mine = true;       // run by this rank
};

// What a sample's directory holds: a finished run, a failed one (its
// diagnosis), an interrupted one (a checkpoint), or nothing usable.
void inspect(const fs::path& dir, Sample& s) {
  if (fs::exists(dir / "checkpoint.h5")) {
    s.state = State::pending;
    s.resume = true;
    return;
  }
  if (fs::exists(dir / "summary.json")) {
    const std::string summary = read_file(dir / "summary.json");
    const std::string error = json_string(summary, "error");
    if (!error.empty()) {
      s.state = State::failed;
      s.diagnosis = error;
      return;
    }
    if (summary.find("\"stages\"") != std::string::npos && !fs::exists(dir / "series.csv.partial")) {
      s.state = State::done;
      return;
    }
  }
  s.state = State::pending;
  s.resume = false;
}

// What identifies an ensemble: the studies of its points as parsed, every key
// with its value (to_toml without its comments), so that editing a comment or
// the layout of the study file, or spelling a --set value another way, keeps
// the ensemble; the number of samples is not part of it (more samples extend
// it). A directory holding another one is not touched.
std::string identity(const std::vector<io::Study>& points) {
  std::string id = "grains ensemble, studies of its points:\n";
  for (const io::Study& st : points) {
    std::istringstream in(io::to_toml(st, ""));
    for (std::string line; std::getline(in, line);) {
      if (line.empty() || line[0] == '#') continue;
      const auto c = line.find(" # ");
      if (c != std::string::npos) line.erase(c);
      while (!line.empty() && line.back() == ' ') line.pop_back();
      id += line + "\n";
    }
    id += "--\n";
  }
  return id;
}

// The identity of ensembles written before the one above: the study file's
// text and the overrides. Still accepted (and then rewritten).
std::string text_identity(const EnsembleOptions& o) {
  std::string id = o.study.empty() ? std::string("(built-in default study)") : read_file(o.study);
  for (const std::string& s : o.overrides) id += "\n--set " + s;
  return id;
}

// The place of this process among the ranks of a parallel launch: OpenMPI's
// mpirun (OMPI_COMM_WORLD_RANK/SIZE), MPICH's Hydra (PMI_RANK/PMI_SIZE) or
// Slurm's srun (SLURM_PROCID/SLURM_NTASKS). grains does not link MPI: the
// ranks share the samples by index and meet in the output directory, which
// must be on a file system they all see.
struct Ranks {
  int rank = 0, size = 1;
  int local = 1;  // ranks on this machine (they share its cores)
  std::string token;  // the same for every rank of one launch
};

Ranks launcher_ranks() {
  Ranks r;
  const auto env = [](const char* name) -> std::string {
    const char* v = std::getenv(name);
    return v ? v : "";
  };
  const std::pair<const char*, const char*> kinds[] = {
      {"OMPI_COMM_WORLD_RANK", "OMPI_COMM_WORLD_SIZE"},
      {"PMI_RANK", "PMI_SIZE"},
      {"SLURM_PROCID", "SLURM_NTASKS"}};
  for (const auto& [rank, size] : kinds) {
    if (env(rank).empty() || env(size).empty()) continue;
    r.rank = std::atoi(env(rank).c_str());
    r.size = std::max(1, std::atoi(env(size).c_str()));
    break;
  }
  for (const char* local : {"OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS", "SLURM_NTASKS_PER_NODE"}) {
    if (!env(local).empty()) {
      r.local = std::max(1, std::atoi(env(local).c_str()));
      break;
    }
  }
  r.local = std::min(r.local, r.size);
  r.token = env("OMPI_MCA_ess_base_jobid");
  if (r.token.empty() && !env("SLURM_JOB_ID").empty()) r.token = env("SLURM_JOB_ID") + "." + env("SLURM_STEP_ID");
  if (r.token.empty()) r.token = "launch";
  for (char& c : r.token) {
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  }
  return r;
}

// Waits for a file written by another rank during this launch (not a stale
// one: not older than this process's start, less a margin).
bool wait_for(const fs::path& file, fs::file_time_type since, double timeout_s) {
  const auto t0 = std::chrono::steady_clock::now();
  while (!signal_received()) {
    std::error_code ec;
    if (fs::exists(file, ec) && fs::last_write_time(file, ec) >= since) return true;
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > timeout_s) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return false;
}


// --samples, --jobs and --out.
void check_options(const EnsembleOptions& o) {
  if (o.samples < 1) throw ParameterError(fmt::format("--samples = {}: must be >= 1", o.samples));
  if (o.jobs < 0) throw ParameterError(fmt::format("--jobs = {}: must be >= 0 (0: one per core)", o.jobs));
  if (o.out.empty()) throw ParameterError("--out is required");
}

// The text of a study file; where it cannot be read, toml++'s messages.
std::string study_text(const std::string& file) {
  std::ifstream in(file, std::ios::in | std::ios::binary | std::ios::ate);
  if (!in.is_open()) throw ParameterError(fmt::format("{}: File could not be opened for reading", file));
  const auto size = in.tellg();
  if (size == -1) throw ParameterError(fmt::format("{}: Could not determine file size", file));
  in.seekg(0, std::ios::beg);
  std::string text(static_cast<std::size_t>(size), '\0');
  in.read(text.data(), static_cast<std::streamsize>(size));
  return text;
}

// The study of an ensemble, checked before any sample starts. With a [sweep]
// table, the study without it is staged in a temporary file (copied to
// DIR/study.toml, the file the samples run, once the directory is ready), and
// every point of the sweep is checked, key by key.
struct StagedStudy {
  io::Sweep sweep;
  fs::path staging;        // the study without its [sweep] table (with a sweep)
  std::string study_file;  // what the samples run ("": the built-in default)
  std::vector<std::vector<std::string>> point_overrides;  // the --set values, then the point's
  std::vector<io::Study> point_studies;
  io::Study study;  // with the --set values only
  // The file the points are parsed from.
  std::string source(const EnsembleOptions& o) const { return sweep.empty() ? o.study : staging.string(); }
};

// The sweep of a study file (none for the built-in default study); with one,
// the study without it is written to staging.
io::Sweep read_sweep(const std::string& file, const fs::path& staging) {
  if (file.empty()) return {};
  io::SweptStudy split = io::split_sweep(study_text(file), file);
  if (!split.sweep.empty()) io::write_file_atomic(staging, split.study);
  return std::move(split.sweep);
}

// Every point of the sweep (without one, the study) parsed with its
// overrides and checked; an error names the point and its values.
void check_points(const EnsembleOptions& o, StagedStudy& st) {
  st.point_overrides.resize(st.sweep.points());
  for (std::size_t p = 0; p < st.sweep.points(); ++p) {
    const std::vector<std::string> sw = st.sweep.overrides(p);
    st.point_overrides[p] = o.overrides;
    st.point_overrides[p].insert(st.point_overrides[p].end(), sw.begin(), sw.end());
    try {
      st.point_studies.push_back(load_run_study(st.source(o), st.point_overrides[p]));
    } catch (const ParameterError& e) {
      fs::remove(st.staging);
      if (st.sweep.empty()) throw;
      std::string at;
      for (const std::string& v : sw) at += (at.empty() ? "" : ", ") + v;
      throw ParameterError(fmt::format("sweep point {} ({}): {}", p, at, e.what()));
    }
  }
}

StagedStudy stage_study(const EnsembleOptions& o) {
  StagedStudy st;
  st.staging = fs::temp_directory_path() / fmt::format("grains_sweep_{}.toml", ::getpid());
  st.sweep = read_sweep(o.study, st.staging);
  st.study_file = st.sweep.empty() ? o.study : (fs::path(o.out) / "study.toml").string();
  check_points(o, st);
  st.study = load_run_study(st.source(o), o.overrides);
  return st;
}

// This process's share of the machine's cores (ranks on one machine share
// them): samples at a time, and threads per sample.
struct Shares {
  int jobs = 1, threads = 1;
};

Shares shares_of(const EnsembleOptions& o, const Ranks& ranks) {
  const int cores =
      std::max(1, static_cast<int>(std::thread::hardware_concurrency()) / ranks.local);
  Shares s;
  s.jobs = o.jobs > 0 ? o.jobs : cores;
  s.threads = std::max(1, cores / s.jobs);
  return s;
}

// Rank 0's look at an existing --out: an ensemble of the same studies (or of
// the same text, the old identity) is resumed; another ensemble, or anything
// else, is replaced only with --force.
void check_existing_out(const EnsembleOptions& o, const std::string& ident) {
  const fs::path out(o.out);
  if (fs::exists(out / "ensemble.json")) {
    const std::string found = fs::exists(out / "ensemble.id") ? read_file(out / "ensemble.id") : "";
    if (found != ident && found != text_identity(o)) {
      if (!o.force) {
        throw ParameterError(fmt::format(
            "--out {}: holds an ensemble of another study or other --set values; use another "
            "directory, or --force to replace it",
            o.out));
      }
      fs::remove_all(out);
    }
  } else if (fs::exists(out) && !fs::is_empty(out)) {
    if (!o.force) {
      throw ParameterError(fmt::format("--out {}: exists and is not an ensemble directory; use "
                                       "another one, or --force to replace it",
                                       o.out));
    }
    fs::remove_all(out);
  }
}

// The rank handshake on the output directory: rank 0 checks it, prepares it
// (its identity, the staged study) and then writes ranks/ready_<token>; the
// other ranks wait for that file.
void prepare_out(const EnsembleOptions& o, const StagedStudy& st, const Ranks& ranks,
                 const std::string& ident, fs::file_time_type since) {
  const fs::path out(o.out);
  const fs::path ready = out / "ranks" / fmt::format("ready_{}", ranks.token);
  if (ranks.rank > 0) {
    fs::remove(st.staging);
    if (!wait_for(ready, since, 600.0) || read_file(out / "ensemble.id") != ident) {
      throw io::IoError(fmt::format("rank {}: {} was not prepared by rank 0 (is it on a file system "
                                    "every rank sees?)",
                                    ranks.rank, o.out));
    }
    return;
  }
  check_existing_out(o, ident);
  fs::create_directories(out / "samples");
  fs::create_directories(out / "logs");
  fs::create_directories(out / "ranks");
  io::write_file_atomic(out / "ensemble.id", ident);
  if (!st.sweep.empty()) {
    fs::copy_file(st.staging, out / "study.toml", fs::copy_options::overwrite_existing);
    fs::remove(st.staging);
  }
  io::write_file_atomic(ready, "");
}

// Seeds seed, seed + 1, ...: sample k is `grains run` with sample.seed = seed + k.
// With a sweep, the samples of point p are p<pp>_<id>; every point has the
// same seeds. The ranks take them in turn; each starts from what its
// directory holds.
std::vector<Sample> list_samples(const EnsembleOptions& o, const StagedStudy& st, const Ranks& ranks) {
  const fs::path out(o.out);
  const std::size_t width = std::max<std::size_t>(3, std::to_string(o.samples - 1).size());
  const std::size_t pwidth = std::max<std::size_t>(2, std::to_string(st.sweep.points() - 1).size());
  std::vector<Sample> samples;
  for (std::size_t p = 0; p < st.sweep.points(); ++p) {
    for (std::uint64_t k = 0; k < o.samples; ++k) {
      Sample s;
      s.id = (st.sweep.empty() ? std::string() : fmt::format("p{:0{}d}_", p, pwidth)) +
             fmt::format("{:0{}d}", k, width);
      s.point = p;
      s.seed = st.study.sample.seed + static_cast<std::int64_t>(k);
      s.mine = samples.size() % static_cast<std::size_t>(ranks.size) == static_cast<std::size_t>(ranks.rank);
      inspect(out / "samples" / s.id, s);
      samples.push_back(std::move(s));
    }
  }
  return samples;
}

// Why a sample failed: the error in its summary.json, else the last line of
// its log, else its exit code.
std::string diagnosis_of(const fs::path& dir, const fs::path& log_file, int code) {
  const std::string summary = fs::exists(dir / "summary.json") ? read_file(dir / "summary.json") : "";
  std::string diagnosis = json_string(summary, "error");
  if (diagnosis.empty()) {
    std::string log = read_file(log_file);
    while (!log.empty() && log.back() == '\n') log.pop_back();
    diagnosis = log.substr(log.rfind('\n') == std::string::npos ? 0 : log.rfind('\n') + 1);
    if (diagnosis.empty()) diagnosis = fmt::format("exit code {}", code);
  }
  return diagnosis;
}

// This process's samples as child `grains run` (or `grains resume`)
// processes, at most jobs at a time; the state file (rank 0's) and the
// progress line.
class Scheduler {
 public:
  Scheduler(const EnsembleOptions& o, const StagedStudy& st, const Ranks& ranks, Shares shares)
      : o_(o), st_(st), ranks_(ranks), shares_(shares), out_(o.out),
        samples_(list_samples(o, st, ranks)),
        mine_(static_cast<std::size_t>(
            std::count_if(samples_.begin(), samples_.end(), [](const Sample& s) { return s.mine; }))),
        threads_set_(fmt::format("integration.threads={}", shares.threads)) {}

  void write_state() const;
  // Starts, waits for and records samples until none is running (at a signal:
  // forwards it to the running ones and starts no other).
  void run();
  void progress(bool final);
  // With several ranks: a rank > 0 reports its exit code and returns it;
  // rank 0 waits for the others, then reads every sample's state from disk
  // (nullopt: go on).
  std::optional<int> meet_ranks(fs::file_time_type since);
  // The failures, an interruption (the state file for the next call) or the
  // aggregation; the exit code.
  int finish();

 private:
  std::size_t count(State st) const {
    return static_cast<std::size_t>(std::count_if(
        samples_.begin(), samples_.end(), [&](const Sample& s) { return s.mine && s.state == st; }));
  }
  void launch(Sample& s);
  void reaped(pid_t pid, int status);

  const EnsembleOptions& o_;
  const StagedStudy& st_;
  const Ranks ranks_;
  const Shares shares_;
  const fs::path out_;
  std::vector<Sample> samples_;
  const std::size_t mine_;  // samples run by this rank
  const std::string threads_set_;
  Clock::time_point start_ = Clock::now();
  std::size_t finished_now_ = 0;  // by this call (not interrupted)
  const bool tty_ = isatty(2) != 0;
  std::string last_line_;
};

void Scheduler::write_state() const {
  if (ranks_.rank > 0) return;  // (rank 0 keeps the state file)
  std::vector<io::JsonObject> rows;
  for (const Sample& s : samples_) {
    io::JsonObject r;
    r.set("id", s.id).set("seed", s.seed).set("status", state_name(s.state));
    if (!st_.sweep.empty()) r.set("point", s.point);
    if (!s.diagnosis.empty()) r.set("diagnosis", s.diagnosis);
    rows.push_back(std::move(r));
  }
  io::JsonObject j;
  j.set("study", o_.study.empty() ? std::string("(built-in default)") : o_.study)
      .set("samples", static_cast<std::uint64_t>(o_.samples))
      .set("jobs", shares_.jobs)
      .set("threads_per_job", shares_.threads)
      .set("seed", st_.study.sample.seed)
      .set("list", std::move(rows));
  if (!st_.sweep.empty()) {
    std::vector<io::JsonObject> points;
    for (std::size_t p = 0; p < st_.sweep.points(); ++p) {
      io::JsonObject pt;
      pt.set("point", p);
      const std::vector<std::string> sw = st_.sweep.overrides(p);
      for (std::size_t k = 0; k < sw.size(); ++k) pt.set(st_.sweep.keys[k], sw[k].substr(sw[k].find('=') + 1));
      points.push_back(std::move(pt));
    }
    j.set("sweep", std::move(points));
  }
  io::write_file_atomic(out_ / "ensemble.json", j.dump() + "\n");
}

void Scheduler::progress(bool final) {
  if (o_.quiet) return;
  const std::size_t done = count(State::done), failed = count(State::failed);
  const std::size_t running = count(State::running);
  const std::size_t left = mine_ - done - failed;
  std::string eta = "--";
  const double el = seconds_since(start_);
  // Samples finished per second by this call (jobs at a time), for what is left.
  if (finished_now_ > 0 && left > 0) {
    eta = fmt::format("{:.0f} s", static_cast<double>(left) * el / static_cast<double>(finished_now_));
  }
  const std::string counts =
      ranks_.size > 1 ? fmt::format("grains ensemble (rank {} of {}): {} samples: {} done, {} running, {} failed",
                                    ranks_.rank, ranks_.size, mine_, done, running, failed)
                      : fmt::format("grains ensemble: {} samples: {} done, {} running, {} failed",
                                    samples_.size(), done, running, failed);
  if (tty_) {
    std::fprintf(stderr, "\r%s; %.0f s, ETA %s%s", counts.c_str(), el, eta.c_str(), final ? "\n" : "   ");
  } else if (counts != last_line_) {  // a log: one line per change
    std::fprintf(stderr, "%s; %.0f s, ETA %s\n", counts.c_str(), el, eta.c_str());
  }
  last_line_ = counts;
  std::fflush(stderr);
}

void Scheduler::launch(Sample& s) {
  const fs::path dir = out_ / "samples" / s.id;
  std::vector<std::string> args = {o_.program};
  if (s.resume) {
    args.insert(args.end(), {"resume", dir.string(), "-q"});
  } else {
    args.push_back("run");
    if (!st_.study_file.empty()) args.push_back(st_.study_file);
    args.insert(args.end(), {"--out", dir.string(), "--force", "-q", "--set", threads_set_});
    for (const std::string& ov : st_.point_overrides[s.point]) args.insert(args.end(), {"--set", ov});
    args.insert(args.end(), {"--set", fmt::format("sample.seed={}", s.seed)});
  }
  if (!o_.pictures) args.push_back("--no-pictures");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  const std::string log = (out_ / "logs" / (s.id + ".txt")).string();
  posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 2, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, o_.program.c_str(), &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) throw io::IoError(fmt::format("cannot start {}: {}", o_.program, std::strerror(rc)));
  s.pid = pid;
  s.state = State::running;
}

// The sample whose process pid ended: done, interrupted (it can resume) or
// failed (with its diagnosis).
void Scheduler::reaped(pid_t pid, int status) {
  for (Sample& s : samples_) {
    if (s.pid != pid || s.state != State::running) continue;
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    const fs::path dir = out_ / "samples" / s.id;
    if (code == 0) {
      s.state = State::done;
    } else if (code == 130 || fs::exists(dir / "checkpoint.h5")) {
      s.state = State::interrupted;
      s.resume = true;
    } else {
      s.state = State::failed;
      s.diagnosis = diagnosis_of(dir, out_ / "logs" / (s.id + ".txt"), code);
    }
    if (s.state != State::interrupted) ++finished_now_;
    s.pid = 0;
  }
}

void Scheduler::run() {
  start_ = Clock::now();
  bool forwarded = false;
  for (;;) {
    const std::size_t running = count(State::running);
    if (signal_received() && !forwarded) {
      // A signal sent to this process only (kill, a batch system) reaches the
      // samples too: each checkpoints and exits 130. From a terminal they got
      // it already with the process group; a second SIGINT changes nothing.
      for (const Sample& s : samples_) {
        if (s.state == State::running && s.pid > 0) ::kill(s.pid, SIGINT);
      }
      forwarded = true;
    }
    if (!signal_received()) {
      for (Sample& s : samples_) {
        if (count(State::running) >= static_cast<std::size_t>(shares_.jobs)) break;
        if (s.mine && s.state == State::pending) launch(s);
      }
    }
    if (count(State::running) != running) write_state();
    if (count(State::running) == 0) break;
    progress(false);
    int status = 0;
    const pid_t pid = waitpid(-1, &status, 0);
    if (pid < 0) {
      if (errno == EINTR) continue;
      break;
    }
    reaped(pid, status);
    write_state();
  }
}

std::optional<int> Scheduler::meet_ranks(fs::file_time_type since) {
  if (ranks_.size <= 1) return std::nullopt;
  // The other ranks report to rank 0, which then sees every sample's state
  // on disk, writes the state file and aggregates.
  const int code = count(State::interrupted) > 0 || count(State::pending) > 0 ? 130
                   : count(State::failed) > 0                                  ? 3
                                                                               : 0;
  if (ranks_.rank > 0) {
    io::write_file_atomic(out_ / "ranks" / fmt::format("done_{}_{}", ranks_.token, ranks_.rank),
                          std::to_string(code));
    return code;
  }
  for (int r = 1; r < ranks_.size; ++r) {
    wait_for(out_ / "ranks" / fmt::format("done_{}_{}", ranks_.token, r), since, 1e9);
  }
  for (Sample& s : samples_) {
    s.mine = true;
    if (s.state == State::interrupted || s.state == State::running) continue;
    inspect(out_ / "samples" / s.id, s);
  }
  write_state();
  return std::nullopt;
}

int Scheduler::finish() {
  for (const Sample& s : samples_) {
    if (s.state == State::failed) {
      std::fprintf(stderr, "grains ensemble: sample %s (seed %lld) failed: %s\n", s.id.c_str(),
                   static_cast<long long>(s.seed), s.diagnosis.c_str());
    }
  }
  if (count(State::interrupted) > 0 || count(State::pending) > 0) {
    for (Sample& s : samples_) {
      if (s.state == State::interrupted) s.state = State::pending;
    }
    write_state();
    std::fprintf(stderr, "grains ensemble: interrupted; run the same command again to finish it\n");
    return 130;
  }
  if (count(State::done) > 0) {
    AggregateOptions agg;
    agg.dir = o_.out;
    agg.quiet = o_.quiet;
    aggregate(agg);
  }
  return count(State::failed) > 0 ? 3 : 0;
}

}  // namespace

int ensemble(const EnsembleOptions& o) {
  check_options(o);
  const StagedStudy staged = stage_study(o);
  const Ranks ranks = launcher_ranks();
  const Shares shares = shares_of(o, ranks);
  const std::string ident = identity(staged.point_studies);
  const auto since = fs::file_time_type::clock::now() - std::chrono::seconds(5);
  prepare_out(o, staged, ranks, ident, since);
  Scheduler samples(o, staged, ranks, shares);
  samples.write_state();
  // No SA_RESTART: waitpid returns at a signal, which is forwarded at once.
  SignalScope signals(false);
  samples.run();
  samples.progress(true);
  if (const std::optional<int> code = samples.meet_ranks(since)) return *code;
  return samples.finish();
}

}  // namespace grains::app
