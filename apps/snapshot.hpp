// A System's state as everything that leaves it for files and pictures: the
// grains, their net forces and rattler flags, the contacts and the grain-wall
// contacts, all in stable-id order (the internal order is the library's
// business). Built once by make_snapshot, used by `grains run` (HDF5 and
// ParaView snapshots) and `grains render` (the picture's data).
#pragma once
#include <cstdint>
#include <vector>

#include "grains/sample.hpp"
#include "grains/system.hpp"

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

}  // namespace grains::app
