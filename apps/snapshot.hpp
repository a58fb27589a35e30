// A System's state as everything that leaves it for files and pictures: the
// grains, their net forces and rattler flags, the contacts and the grain-wall
// contacts, all in stable-id order (the internal order is the library's
// business). Built once by make_snapshot, used by `grains run` (HDF5 and
// ParaView snapshots) and `grains render` (the picture's data).
#pragma once
#include <cstdint>
#include <filesystem>
#include <span>
#include <vector>

#include "grains/sample.hpp"
#include "grains/system.hpp"
#include "io/hdf5_sample.hpp"
#include "io/vtk.hpp"

namespace grains::app {

struct Snapshot {
  SampleState state;                  // export_state(): id order
  std::vector<double> fx, fy;         // net force on each grain
  std::vector<std::uint8_t> rattler;  // 1: carries no force in the network
  // Grain-grain contacts (h > 0): ids, branch vector from i's centre to j's
  // image, elastic normal and tangential forces, sliding flag.
  std::vector<std::uint32_t> contact_i, contact_j;
  std::vector<double> branch_x, branch_y, fn, ft;
  std::vector<std::uint8_t> sliding;
  // Grain-wall contacts: grain id, wall (kLeft ... kTop), distance of the
  // centre from the wall, elastic normal force, sliding flag.
  std::vector<std::uint32_t> wall_grain;
  std::vector<int> wall;
  std::vector<double> wall_d, wall_fn;
  std::vector<std::uint8_t> wall_sliding;
  std::size_t size() const { return state.size(); }
};

Snapshot make_snapshot(const System& sys);

// Writes sys's state as a sample file (io::write_sample_h5 of export_state(),
// byte for byte) from the engine an array at a time: the header (cell,
// contacts), then one or two per-grain arrays of n doubles.
void write_sample_h5(const std::filesystem::path& path, const System& sys, const io::Attributes& attrs);

// The rattler flags of sys in stable-id order (Snapshot::rattler).
std::vector<std::uint8_t> rattlers_by_id(const System& sys);

// The ParaView frame of sys (the files of a Snapshot's arrays, byte for
// byte) taken from the engine one array, one contact, at a time: a
// snapshot of 10^6 disks holds no copy of the state. rattler and id (stable-id
// order) must outlive the frame, and so must sys, unchanged.
io::VtkFrame vtk_frame(const System& sys, std::span<const std::uint8_t> rattler,
                       std::span<const std::uint32_t> id);

}  // namespace grains::app
