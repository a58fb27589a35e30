// Checkpoints: the complete engine state (EngineState, internal grain order,
// Verlet list, running bounds) and where a study run stands (RunProgress),
// in one HDF5 file written atomically. A System rebuilt from it continues bit
// for bit, and the run goes on as if never stopped.
//
// Everything is written and read through one field table (checkpoint.cpp):
// a new progress field is one line there (an optional entry, so that older
// checkpoints, which lack it, still load with its default).
#pragma once
#include <cstdint>
#include <filesystem>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "grains/protocols/biaxial.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/system.hpp"
#include "io/hdf5_sample.hpp"

namespace grains::io {

inline constexpr const char* kCheckpointFormat = "grains-checkpoint";
inline constexpr std::int64_t kCheckpointVersion = 1;

// Where a study run (apps/run.cpp) stands: its stage, the preparation's and
// the current stage's progress, what it has written.
struct RunProgress {
  std::uint64_t stage = 0;       // index of the current stage (from 0)
  bool have_ref = false;         // the strain reference is set (first stage started)
  Reference ref;
  double q_prev = std::numeric_limits<double>::quiet_NaN();  // last SIC target of earlier stages
  std::uint64_t states_written = 0;
  double wall_seconds = 0.0;     // wall time of the earlier sessions of this run
  bool preparing = false;        // stopped inside the preparation
  PreparationProgress prep;
  StageProgress progress;        // of the current stage
  std::vector<std::int64_t> stage_steps;  // steps of each finished stage
  std::vector<double> stage_final;        // the final row of each finished stage, concatenated
  std::map<std::string, std::uint64_t> table_bytes;  // bytes written of each table, by file name
  bool operator==(const RunProgress&) const = default;
};

struct Checkpoint {
  EngineState engine;
  RunProgress run;
  // Written before the cell could shear (no engine_cell_shear_control: grains
  // before 2026-12-18): its run began as a rectangle, and a resume finishes it
  // as one (read only; not written).
  bool rectangle_run = false;
};

void write_checkpoint(const std::filesystem::path& path, const Checkpoint& c);
// The same file with the engine's arrays taken from grains and pairs (a live
// System's, System::save_scalars() in c.engine): no copy of the state.
void write_checkpoint(const std::filesystem::path& path, const Checkpoint& c, const Grains& grains,
                      const PairList& pairs);

// Throws IoError naming the path and the missing or malformed entry.
Checkpoint read_checkpoint(const std::filesystem::path& path);

}  // namespace grains::io
