// VTK PolyData snapshots (.vtp, XML, ASCII) of a 2D periodic packing, for
// ParaView. write_vtp writes two files per frame:
//   <stem>_grains.vtp    one point per disk at (x, y, 0), each with its own
//                        vertex cell; point arrays radius (the default scalars),
//                        velocity and force (3 components, z = 0), omega,
//                        rattler (UInt8) and id (UInt32);
//   <stem>_contacts.vtp  one line per contact, from grain i to i + r_ij; cell
//                        arrays fn (the default scalars), ft, sliding (UInt8)
//                        and i, j (UInt32: the grain ids, not indices).
// Both carry the field array cell_lengths = (Lx, Ly), the periodic cell.
//
// A contact across the periodic boundary is drawn from grain i towards the
// image of j, so its line leaves the cell [0,Lx)x[0,Ly) instead of spanning it;
// the far end sits at j's image, which is not a grain of the file.
//
// Numbers are written shortest-round-trip ("{}" of fmt), so a frame gives the
// same bytes every time and reads back bit-exact. Non-finite values come out as
// nan, inf and -inf; VTK 9.1's reader takes them but reads -inf as +inf.
//
// In ParaView: open both files of a frame (or both numbered series), Apply, then
//   grains:   Filters > Glyph with Glyph Type "2D Glyph" and, under it, "Circle"
//             (tick Filled); Orientation Array "No orientation array", Scale
//             Array "radius", Scale Factor 2 (the circle has unit diameter),
//             Glyph Mode "All Points" (the default mode draws only a subset);
//   contacts: colour the lines by fn (the default cell scalars; wider lines
//             via Line Width in the display properties).
#pragma once
#include <cstdint>
#include <filesystem>
#include <utility>
#include <vector>

#include "io/output.hpp"

namespace grains::io {

// Snapshot of grains and contacts for ParaView. Positions are in the cell
// [0,Lx)x[0,Ly), or in the rows of a sheared cell of tilt T (side vectors
// (Lx, 0) and (T, Ly); field data `cell_tilt`, written only when T != 0).
struct VtkGrains {
  double lx = 1.0, ly = 1.0;                 // cell lengths
  double tilt = 0.0;                         // the cell's tilt T
  std::vector<double> x, y, radius;          // per grain
  std::vector<double> vx, vy, omega;         // velocity (fluctuating), angular velocity
  std::vector<double> fx, fy;                // net force
  std::vector<std::uint8_t> rattler;         // 1 for rattlers
  std::vector<std::uint32_t> id;             // stable grain id
};

struct VtkContacts {
  std::vector<std::uint32_t> i, j;           // grain indices into VtkGrains (i < j not required)
  std::vector<double> rx, ry;                // branch vector r_ij = r_j(image) - r_i (may cross the periodic boundary)
  std::vector<double> fn, ft;                // normal (elastic, >0 compressive) and tangential force
  std::vector<std::uint8_t> sliding;         // 1 if at the Coulomb limit
};

// Writes two files: `<stem>_grains.vtp` and `<stem>_contacts.vtp`, where stem is the
// path without extension given by the caller, e.g. "out/snap_0003" -> out/snap_0003_grains.vtp.
// Returns the two paths written. Each file is written atomically with
// write_file_atomic(): grains first, then contacts (a failure in between leaves
// the new grains file beside the old contacts file, if any).
// Throws IoError, before writing anything, on size mismatches between arrays
// (every VtkGrains array must have x.size() entries, every VtkContacts array
// i.size(); the message names the array and both sizes) and on a contact
// index i or j that is not below the number of grains. Throws IoError from
// write_file_atomic() if a file cannot be written.
std::pair<std::filesystem::path, std::filesystem::path>
write_vtp(const std::filesystem::path& stem, const VtkGrains& g, const VtkContacts& c);

// The four walls of a box as line segments, `<stem>_walls.vtp`: cell data
// `force` (normal force of the grains on each wall) and `wall` (0 left,
// 1 right, 2 bottom, 3 top). position: left, right, bottom, top coordinates.
std::filesystem::path write_walls_vtp(const std::filesystem::path& stem, double lx, double ly,
                                      const double position[4], const double force[4]);

}  // namespace grains::io
