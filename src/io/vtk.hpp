// VTK PolyData snapshots (.vtp, XML) of a 2D periodic packing, for
// ParaView, in either of two encodings (VtpEncoding): binary, the arrays'
// raw little-endian bytes in the file's appended section (`<AppendedData
// encoding="raw">`, header_type UInt64: each array is its byte count, then
// its bytes); or ascii, one tuple or cell per line of text, about 2.5 times
// larger and 5 times slower to write. write_vtp writes two files per frame:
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
// In ascii, numbers are written shortest-round-trip ("{}" of fmt); either way
// a frame gives the same bytes every time and reads back bit-exact. Non-finite values come out as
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
#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <span>
#include <string_view>
#include <utility>
#include <vector>

#include "grains/core/range.hpp"
#include "grains/sample.hpp"
#include "io/output.hpp"

namespace grains::io {

// How a .vtp file holds its arrays (see above). The walls' file is ascii.
enum class VtpEncoding { binary, ascii };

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
write_vtp(const std::filesystem::path& stem, const VtkGrains& g, const VtkContacts& c,
          VtpEncoding encoding = VtpEncoding::ascii);

// A contact as the contacts file shows it: the grains' ids, the position of
// i (as the grains file has it), the branch vector r_ij, the forces and the
// sliding flag.
struct VtkContact {
  std::uint32_t i = 0, j = 0;
  double xi = 0.0, yi = 0.0, rx = 0.0, ry = 0.0, fn = 0.0, ft = 0.0;
  std::uint8_t sliding = 0;
};

// The same frame handed over one array, or one contact, at a time, for a
// frame too large to hold beside the engine it comes from (a snapshot of
// 10^6 disks: docs/performance.md, "A study of 10^6 disks"):
//   fill(f, out)          the grains' field f (x, y, radius, vx, vy, omega,
//                         fx, fy) into out, `grains` values in the file's order;
//   each_contact(visit)   visit(c) for each of the `contacts` contacts, in the
//                         file's order, the same at every call (the contacts
//                         file goes through them once per array).
// The writer holds two arrays of `grains` doubles, nothing per contact.
struct VtkFrame {
  double lx = 1.0, ly = 1.0, tilt = 0.0;
  std::size_t grains = 0;
  GrainFill fill;
  std::span<const std::uint8_t> rattler;  // per grain: 1 for rattlers
  std::span<const std::uint32_t> id;      // per grain: stable id
  std::size_t contacts = 0;
  std::function<void(const std::function<void(const VtkContact&)>&)> each_contact;
};

// The two files of write_vtp from a frame. Throws IoError if rattler or id
// has not `grains` entries (before writing anything), or if each_contact
// visits another number of contacts than `contacts` (the contacts file is
// then not written; the grains file is).
std::pair<std::filesystem::path, std::filesystem::path> write_vtp(
    const std::filesystem::path& stem, const VtkFrame& frame, VtpEncoding encoding = VtpEncoding::ascii);

// The four walls of a box as line segments, `<stem>_walls.vtp`: cell data
// `force` (normal force of the grains on each wall) and `wall` (0 left,
// 1 right, 2 bottom, 3 top). position: left, right, bottom, top coordinates.
std::filesystem::path write_walls_vtp(const std::filesystem::path& stem, double lx, double ly,
                                      const double position[4], const double force[4]);

}  // namespace grains::io

namespace grains {
template <>
struct EnumNames<io::VtpEncoding> {
  static constexpr std::array<std::pair<io::VtpEncoding, std::string_view>, 2> values{
      {{io::VtpEncoding::binary, "binary"}, {io::VtpEncoding::ascii, "ascii"}}};
};
}  // namespace grains
