// The record of a study run (apps/run.cpp): its CSV tables and its log.
//
// RunTables writes preparation.csv, series.csv, states.csv, creep.csv,
// perturb.csv and restarts.csv (as "<name>.partial" until the run ends), one row per event of
// the stages, and reports the bytes written so that a checkpoint can cut
// them back on resuming. RunLog is log.txt, the messages on stderr and the
// terminal's progress line.
#pragma once
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common.hpp"
#include "grains/analysis.hpp"
#include "grains/protocols/biaxial.hpp"
#include "io/output.hpp"

namespace grains::app {

// Columns of the stage tables: first, then step, t, the strains and the
// measurements, then last.
std::vector<std::string> stage_columns(bool walls, std::vector<std::string> first,
                                       std::vector<std::string> last = {});
std::vector<double> stage_row(bool walls, std::vector<double> first, const Measurements& m,
                              const Reference& ref, std::vector<double> last = {});

class RunTables {
 public:
  // creep.csv and perturb.csv exist only for studies with such stages.
  RunTables(std::filesystem::path out, bool walls, const std::vector<StageSpec>& stages);

  // preparation.csv: a fresh one, or the checkpointed one cut back to bytes.
  void open_preparation(std::optional<std::uint64_t> bytes = std::nullopt);
  void preparation_row(const Measurements& m);
  void close_preparation();
  // The stage tables: fresh ones, or the checkpointed ones (bytes by file name).
  void open_stages(const std::map<std::string, std::uint64_t>* bytes = nullptr);

  // One row for each event of a stage; stage counts from 1.
  void series(std::size_t stage, const Measurements& m, const Reference& ref);
  void state(std::size_t stage, const Measurements& m, const Reference& ref, std::uint64_t steps,
             double q_target, const StrainTypes& types, bool static_failed);
  void static_state(std::size_t stage, const Measurements& m, const Reference& ref, double q_target,
                    const StaticStateInfo& info, const StrainTypes& types);
  void creep(std::size_t stage, const Measurements& m, const Reference& ref, std::uint64_t episode,
             double t_creep, const ResponseType& type);
  void perturb(std::size_t stage, const Measurements& m, const Reference& ref, std::uint64_t repeat,
               const Strains& increment, const Strains& since_stage, std::uint64_t steps,
               const ResponseType& type);
  // restarts.csv (SIC static_restarts): a state of a static restart.
  void restart_state(std::size_t stage, const Measurements& m, const Reference& ref,
                     std::uint64_t restart, std::uint64_t from_state, double q_target,
                     const StaticStateInfo& info);
  // shear.csv (shear stages): a series row with the shear measures.
  void shear(std::size_t stage, const Measurements& m, const Reference& ref);

  std::map<std::string, std::uint64_t> bytes();  // of every open table
  void suspend();  // all open tables stay ".partial", for a resume or a failure
  void close();    // the stage tables get their final names
  bool walls() const { return walls_; }

 private:
  std::vector<std::optional<io::CsvWriter>*> all();

  std::filesystem::path out_;
  bool walls_;
  bool creep_ = false, perturb_ = false, restarts_ = false, shear_ = false;
  std::optional<io::CsvWriter> prep_, series_, states_, creep_table_, perturb_table_, restarts_table_,
      shear_table_;
};

class RunLog {
 public:
  RunLog(const std::filesystem::path& out, bool quiet) : out_(out), quiet_(quiet), progress_(quiet) {}
  RunLog(const RunLog&) = delete;
  RunLog& operator=(const RunLog&) = delete;
  ~RunLog() { close(); }
  void open(bool append);
  void close();
  void log(const std::string& line);          // log.txt only
  void say(const std::string& line);          // stderr (unless quiet) and log.txt
  void shout(const std::string& line);        // stderr even when quiet, and log.txt
  // The progress line; written to log.txt at most every 10 s (and at 100%).
  void progress(const std::string& line, bool last);
  void end_progress() { progress_.done(); }

 private:
  std::filesystem::path out_;
  bool quiet_;
  Progress progress_;
  std::FILE* file_ = nullptr;
  Clock::time_point last_log_ = Clock::now() - std::chrono::hours(1);
  std::string last_line_;
};

}  // namespace grains::app
