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
#include <atomic>
#include <cctype>
#include <cstdlib>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "commands.hpp"
#include "common.hpp"
#include "grains/core/error.hpp"
#include "io/output.hpp"

#include <toml++/toml.h>

extern char** environ;

namespace grains::app {
namespace fs = std::filesystem;

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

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

// A [sweep] table: study keys (quoted, "section.key" or "stage.K.key") and
// their lists of values; the ensemble runs the product of the lists.
struct Sweep {
  std::vector<std::string> keys;
  std::vector<std::vector<std::string>> values;  // as --set values (TOML text)
  std::size_t points() const {
    std::size_t n = 1;
    for (const auto& v : values) n *= v.size();
    return n;
  }
  // The --set overrides of point p (the last key varies fastest).
  std::vector<std::string> overrides(std::size_t p) const {
    std::vector<std::string> out(keys.size());
    for (std::size_t k = keys.size(); k-- > 0;) {
      out[k] = keys[k] + "=" + values[k][p % values[k].size()];
      p /= values[k].size();
    }
    return out;
  }
};

std::string toml_value(const toml::node& n, const std::string& where) {
  if (const auto* v = n.as_integer()) return std::to_string(v->get());
  if (const auto* v = n.as_floating_point()) return fmt::format("{}", v->get());
  if (const auto* v = n.as_boolean()) return v->get() ? "true" : "false";
  if (const auto* v = n.as_string()) {
    std::string out = "\"";
    for (char c : v->get()) {
      if (c == '"' || c == '\\') out += '\\';
      out += c;
    }
    return out + "\"";
  }
  throw ParameterError(fmt::format("{}: each value must be a number, a boolean or a string", where));
}

// Splits a study file into the study without its [sweep] table (written to
// base) and the sweep.
Sweep read_sweep(const std::string& file, const fs::path& base) {
  Sweep sw;
  toml::table doc;
  try {
    doc = toml::parse_file(file);
  } catch (const toml::parse_error& e) {
    throw ParameterError(fmt::format("{}: {}", file, e.description()));
  }
  const toml::node* node = doc.get("sweep");
  if (!node) return sw;
  const toml::table* t = node->as_table();
  if (!t) throw ParameterError("sweep must be a table: [sweep] with \"section.key\" = [values]");
  // In the file's order (toml++ keeps a table's keys sorted).
  std::vector<std::pair<std::string, const toml::node*>> entries;
  for (const auto& [key, value] : *t) entries.emplace_back(std::string(key.str()), &value);
  std::stable_sort(entries.begin(), entries.end(), [](const auto& a, const auto& b) {
    return a.second->source().begin.line < b.second->source().begin.line;
  });
  for (const auto& [k, node_ptr] : entries) {
    const toml::node& value = *node_ptr;
    const std::string where = fmt::format("sweep.\"{}\"", k);
    const toml::array* a = value.as_array();
    if (!a || a->empty()) throw ParameterError(where + ": must be a non-empty list of values");
    if (k.find('.') == std::string::npos) {
      throw ParameterError(where + ": the key must be section.key or stage.K.key");
    }
    std::vector<std::string> vals;
    for (const toml::node& v : *a) vals.push_back(toml_value(v, where));
    sw.keys.push_back(k);
    sw.values.push_back(std::move(vals));
  }
  doc.erase("sweep");
  std::ostringstream os;
  os << doc << "\n";
  io::write_file_atomic(base, os.str());
  return sw;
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
  while (!g_stop) {
    std::error_code ec;
    if (fs::exists(file, ec) && fs::last_write_time(file, ec) >= since) return true;
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > timeout_s) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return false;
}

}  // namespace

int ensemble(const EnsembleOptions& o) {
  if (o.samples < 1) throw ParameterError(fmt::format("--samples = {}: must be >= 1", o.samples));
  if (o.jobs < 0) throw ParameterError(fmt::format("--jobs = {}: must be >= 0 (0: one per core)", o.jobs));
  if (o.out.empty()) throw ParameterError("--out is required");
  // A [sweep] table: the study without it is written to DIR/study.toml (the
  // file the samples run), and every point of the sweep is checked, key by
  // key, before any sample starts.
  const fs::path out(o.out);
  const fs::path staging = fs::temp_directory_path() / fmt::format("grains_sweep_{}.toml", ::getpid());
  const Sweep sweep = o.study.empty() ? Sweep{} : read_sweep(o.study, staging);
  const std::string study_file = sweep.keys.empty() ? o.study : (out / "study.toml").string();
  std::vector<std::vector<std::string>> point_overrides(sweep.points());
  std::vector<io::Study> point_studies;
  for (std::size_t p = 0; p < sweep.points(); ++p) {
    point_overrides[p] = o.overrides;
    const std::vector<std::string> sw = sweep.overrides(p);
    point_overrides[p].insert(point_overrides[p].end(), sw.begin(), sw.end());
    try {
      point_studies.push_back(
          load_run_study(sweep.keys.empty() ? o.study : staging.string(), point_overrides[p]));
    } catch (const ParameterError& e) {
      fs::remove(staging);
      if (sweep.keys.empty()) throw;
      std::string at;
      for (const std::string& v : sweep.overrides(p)) at += (at.empty() ? "" : ", ") + v;
      throw ParameterError(fmt::format("sweep point {} ({}): {}", p, at, e.what()));
    }
  }
  const io::Study study = load_run_study(sweep.keys.empty() ? o.study : staging.string(), o.overrides);
  const Ranks ranks = launcher_ranks();
  // This process's share of the machine's cores (ranks on one machine share them).
  const int cores =
      std::max(1, static_cast<int>(std::thread::hardware_concurrency()) / ranks.local);
  const int jobs = o.jobs > 0 ? o.jobs : cores;
  const int threads = std::max(1, cores / jobs);
  const std::string ident = identity(point_studies);
  const auto since = fs::file_time_type::clock::now() - std::chrono::seconds(5);
  const fs::path ready = out / "ranks" / fmt::format("ready_{}", ranks.token);
  if (ranks.rank > 0) {
    // Rank 0 checks and prepares the directory; the others wait for it.
    fs::remove(staging);
    if (!wait_for(ready, since, 600.0) || read_file(out / "ensemble.id") != ident) {
      throw io::IoError(fmt::format("rank {}: {} was not prepared by rank 0 (is it on a file system "
                                    "every rank sees?)",
                                    ranks.rank, o.out));
    }
  } else if (fs::exists(out / "ensemble.json")) {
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
  if (ranks.rank == 0) {
    fs::create_directories(out / "samples");
    fs::create_directories(out / "logs");
    fs::create_directories(out / "ranks");
    io::write_file_atomic(out / "ensemble.id", ident);
    if (!sweep.keys.empty()) {
      fs::copy_file(staging, out / "study.toml", fs::copy_options::overwrite_existing);
      fs::remove(staging);
    }
    io::write_file_atomic(ready, "");
  }

  // Seeds seed, seed + 1, ...: sample k is `grains run` with sample.seed = seed + k.
  // With a sweep, the samples of point p are p<pp>_<id>; every point has the
  // same seeds.
  const std::size_t width = std::max<std::size_t>(3, std::to_string(o.samples - 1).size());
  const std::size_t pwidth = std::max<std::size_t>(2, std::to_string(sweep.points() - 1).size());
  std::vector<Sample> samples;
  for (std::size_t p = 0; p < sweep.points(); ++p) {
    for (std::uint64_t k = 0; k < o.samples; ++k) {
      Sample s;
      s.id = (sweep.keys.empty() ? std::string() : fmt::format("p{:0{}d}_", p, pwidth)) +
             fmt::format("{:0{}d}", k, width);
      s.point = p;
      s.seed = study.sample.seed + static_cast<std::int64_t>(k);
      s.mine = samples.size() % static_cast<std::size_t>(ranks.size) == static_cast<std::size_t>(ranks.rank);
      inspect(out / "samples" / s.id, s);
      samples.push_back(std::move(s));
    }
  }
  const auto write_state = [&] {
    if (ranks.rank > 0) return;  // (rank 0 keeps the state file)
    std::vector<io::JsonObject> rows;
    for (const Sample& s : samples) {
      io::JsonObject r;
      r.set("id", s.id).set("seed", s.seed).set("status", state_name(s.state));
      if (!sweep.keys.empty()) r.set("point", s.point);
      if (!s.diagnosis.empty()) r.set("diagnosis", s.diagnosis);
      rows.push_back(std::move(r));
    }
    io::JsonObject j;
    j.set("study", o.study.empty() ? std::string("(built-in default)") : o.study)
        .set("samples", static_cast<std::uint64_t>(o.samples))
        .set("jobs", jobs)
        .set("threads_per_job", threads)
        .set("seed", study.sample.seed)
        .set("list", std::move(rows));
    if (!sweep.keys.empty()) {
      std::vector<io::JsonObject> points;
      for (std::size_t p = 0; p < sweep.points(); ++p) {
        io::JsonObject pt;
        pt.set("point", p);
        const std::vector<std::string> sw = sweep.overrides(p);
        for (std::size_t k = 0; k < sw.size(); ++k) pt.set(sweep.keys[k], sw[k].substr(sw[k].find('=') + 1));
        points.push_back(std::move(pt));
      }
      j.set("sweep", std::move(points));
    }
    io::write_file_atomic(out / "ensemble.json", j.dump() + "\n");
  };
  write_state();

  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  struct sigaction old_int {}, old_term {};
  sigaction(SIGINT, &sa, &old_int);
  sigaction(SIGTERM, &sa, &old_term);
  g_stop = false;

  const auto start = std::chrono::steady_clock::now();
  std::size_t finished_now = 0;
  const auto count = [&](State st) {
    return static_cast<std::size_t>(std::count_if(
        samples.begin(), samples.end(), [&](const Sample& s) { return s.mine && s.state == st; }));
  };
  const std::size_t mine = static_cast<std::size_t>(
      std::count_if(samples.begin(), samples.end(), [](const Sample& s) { return s.mine; }));
  const bool tty = isatty(2) != 0;
  std::string last_line;
  const auto progress = [&](bool final) {
    if (o.quiet) return;
    const std::size_t done = count(State::done), failed = count(State::failed);
    const std::size_t running = count(State::running);
    const std::size_t left = mine - done - failed;
    std::string eta = "--";
    const double el = seconds_since(start);
    // Samples finished per second by this call (jobs at a time), for what is left.
    if (finished_now > 0 && left > 0) {
      eta = fmt::format("{:.0f} s", static_cast<double>(left) * el / static_cast<double>(finished_now));
    }
    const std::string counts =
        ranks.size > 1 ? fmt::format("grains ensemble (rank {} of {}): {} samples: {} done, {} running, {} failed",
                                     ranks.rank, ranks.size, mine, done, running, failed)
                       : fmt::format("grains ensemble: {} samples: {} done, {} running, {} failed",
                                     samples.size(), done, running, failed);
    if (tty) {
      std::fprintf(stderr, "\r%s; %.0f s, ETA %s%s", counts.c_str(), el, eta.c_str(), final ? "\n" : "   ");
    } else if (counts != last_line) {  // a log: one line per change
      std::fprintf(stderr, "%s; %.0f s, ETA %s\n", counts.c_str(), el, eta.c_str());
    }
    last_line = counts;
    std::fflush(stderr);
  };

  const std::string threads_set = fmt::format("integration.threads={}", threads);
  const auto launch = [&](Sample& s) {
    const fs::path dir = out / "samples" / s.id;
    std::vector<std::string> args = {o.program};
    if (s.resume) {
      args.insert(args.end(), {"resume", dir.string(), "-q"});
    } else {
      args.push_back("run");
      if (!study_file.empty()) args.push_back(study_file);
      args.insert(args.end(), {"--out", dir.string(), "--force", "-q", "--set", threads_set});
      for (const std::string& ov : point_overrides[s.point]) args.insert(args.end(), {"--set", ov});
      args.insert(args.end(), {"--set", fmt::format("sample.seed={}", s.seed)});
    }
    if (!o.pictures) args.push_back("--no-pictures");
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    const std::string log = (out / "logs" / (s.id + ".txt")).string();
    posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 2, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    pid_t pid = 0;
    const int rc = posix_spawn(&pid, o.program.c_str(), &fa, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    if (rc != 0) throw io::IoError(fmt::format("cannot start {}: {}", o.program, std::strerror(rc)));
    s.pid = pid;
    s.state = State::running;
  };

  bool forwarded = false;
  for (;;) {
    const std::size_t running = count(State::running);
    if (g_stop && !forwarded) {
      // A signal sent to this process only (kill, a batch system) reaches the
      // samples too: each checkpoints and exits 130. From a terminal they got
      // it already with the process group; a second SIGINT changes nothing.
      for (const Sample& s : samples) {
        if (s.state == State::running && s.pid > 0) ::kill(s.pid, SIGINT);
      }
      forwarded = true;
    }
    if (!g_stop) {
      for (Sample& s : samples) {
        if (count(State::running) >= static_cast<std::size_t>(jobs)) break;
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
    for (Sample& s : samples) {
      if (s.pid != pid || s.state != State::running) continue;
      const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      const fs::path dir = out / "samples" / s.id;
      if (code == 0) {
        s.state = State::done;
      } else if (code == 130 || fs::exists(dir / "checkpoint.h5")) {
        s.state = State::interrupted;
        s.resume = true;
      } else {
        s.state = State::failed;
        const std::string summary = fs::exists(dir / "summary.json") ? read_file(dir / "summary.json") : "";
        s.diagnosis = json_string(summary, "error");
        if (s.diagnosis.empty()) {
          std::string log = read_file(out / "logs" / (s.id + ".txt"));
          while (!log.empty() && log.back() == '\n') log.pop_back();
          s.diagnosis = log.substr(log.rfind('\n') == std::string::npos ? 0 : log.rfind('\n') + 1);
          if (s.diagnosis.empty()) s.diagnosis = fmt::format("exit code {}", code);
        }
      }
      if (s.state != State::interrupted) ++finished_now;
      s.pid = 0;
    }
    write_state();
  }
  progress(true);
  if (ranks.size > 1) {
    // The other ranks report to rank 0, which then sees every sample's state
    // on disk, writes the state file and aggregates.
    const int code = count(State::interrupted) > 0 || count(State::pending) > 0 ? 130
                     : count(State::failed) > 0                                  ? 3
                                                                                 : 0;
    if (ranks.rank > 0) {
      io::write_file_atomic(out / "ranks" / fmt::format("done_{}_{}", ranks.token, ranks.rank),
                            std::to_string(code));
      sigaction(SIGINT, &old_int, nullptr);
      sigaction(SIGTERM, &old_term, nullptr);
      return code;
    }
    for (int r = 1; r < ranks.size; ++r) {
      wait_for(out / "ranks" / fmt::format("done_{}_{}", ranks.token, r), since, 1e9);
    }
    for (Sample& s : samples) {
      s.mine = true;
      if (s.state == State::interrupted || s.state == State::running) continue;
      inspect(out / "samples" / s.id, s);
    }
    write_state();
  }
  sigaction(SIGINT, &old_int, nullptr);
  sigaction(SIGTERM, &old_term, nullptr);
  for (const Sample& s : samples) {
    if (s.state == State::failed) {
      std::fprintf(stderr, "grains ensemble: sample %s (seed %lld) failed: %s\n", s.id.c_str(),
                   static_cast<long long>(s.seed), s.diagnosis.c_str());
    }
  }
  if (count(State::interrupted) > 0 || count(State::pending) > 0) {
    for (Sample& s : samples) {
      if (s.state == State::interrupted) s.state = State::pending;
    }
    write_state();
    std::fprintf(stderr, "grains ensemble: interrupted; run the same command again to finish it\n");
    return 130;
  }
  if (count(State::done) > 0) {
    AggregateOptions agg;
    agg.dir = o.out;
    agg.quiet = o.quiet;
    aggregate(agg);
  }
  return count(State::failed) > 0 ? 3 : 0;
}

}  // namespace grains::app
