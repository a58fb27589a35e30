// Checkpoints: the complete engine state (EngineState, internal grain order,
// Verlet list, running bounds) plus the driver's own run state, in one HDF5
// file written atomically. A System rebuilt from it continues bit for bit.
// Engine entries are prefixed "engine_"; the driver's names must not be.
#pragma once
#include <filesystem>

#include "grains/system.hpp"
#include "io/hdf5_sample.hpp"

namespace grains::io {

inline constexpr const char* kCheckpointFormat = "grains-checkpoint";
inline constexpr std::int64_t kCheckpointVersion = 1;

struct Checkpoint {
  EngineState engine;
  Attributes attributes;  // the driver's scalars
  Arrays arrays;          // the driver's arrays
};

void write_checkpoint(const std::filesystem::path& path, const Checkpoint& c);

// Throws IoError naming the path and the missing or malformed entry.
Checkpoint read_checkpoint(const std::filesystem::path& path);

}  // namespace grains::io
