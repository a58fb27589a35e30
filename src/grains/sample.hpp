// A sample as plain data, in the input order of the grains (stable ids):
// what files hold and what a System is built from and exported to.
// Positions are Cartesian, in the cell: r = h s with 0 <= s < 1, h = [[L_1,
// T], [0, L_2]] (T the tilt; for the rectangle, [0, L) x [0, L)); velocities
// are the fluctuating part u.
#pragma once
#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "grains/core/random.hpp"
#include "grains/core/range.hpp"

namespace grains {

struct SampleState {
  double lx = 0.0, ly = 0.0;          // cell sides L_1, L_2
  double vlx = 0.0, vly = 0.0;        // dL/dt
  double tilt = 0.0, vtilt = 0.0;     // the cell's tilt T (|T| <= L_1) and dT/dt
  std::vector<double> x, y, radius;
  std::vector<double> vx, vy, omega, theta;
  // Contacts with history (i < j, indices in this order), ft along t = perp(n).
  std::vector<std::uint32_t> contact_i, contact_j;
  std::vector<double> contact_ft;
  double time = 0.0;
  std::uint64_t steps = 0;
  // Rigid walls (docs/model.md §5b); none for a periodic sample. [0, lx) x [0, ly] is
  // then the fixed container and the walls (left, right, bottom, top) lie inside
  // it, at least a neighbour cutoff from its edges.
  bool walls = false;
  double wall_position[4] = {0.0, 0.0, 0.0, 0.0};
  double wall_velocity[4] = {0.0, 0.0, 0.0, 0.0};
  // Tangential history of each grain's contact with each wall, 4 per grain
  // (left, right, bottom, top: wall_ft[4 k + w]); empty: all zero.
  std::vector<double> wall_ft;

  std::size_t size() const { return radius.size(); }
  // Zero velocities, angles, contacts and wall histories for n grains
  // (positions, radii untouched).
  void resize(std::size_t n);
  // Throws ParameterError for inconsistent sizes, non-positive radii, a grain
  // outside the cell or a cell too small for its grains.
  void validate() const;
};

// A per-grain array of a state, by name: those of a SampleState, and the net
// force on each grain, which a sample does not keep (snapshots show it). The
// file writers take a large state one array at a time (System::export_field).
// wall_ft has 4 values per grain (SampleState::wall_ft), every other one 1.
enum class GrainField { x, y, radius, vx, vy, omega, theta, wall_ft, fx, fy };
// Values per grain of a field: 4 for wall_ft, 1 otherwise.
constexpr std::size_t values_per_grain(GrainField f) { return f == GrainField::wall_ft ? 4 : 1; }
// s's array of field f (fx and fy are not a sample's: ParameterError).
const std::vector<double>& sample_field(const SampleState& s, GrainField f);
std::vector<double>& sample_field(SampleState& s, GrainField f);
// fill(f, out): field f of a state's grains, one array at a time, into out
// (values_per_grain(f) entries per grain), for the writers of large states.
using GrainFill = std::function<void(GrainField, std::span<double>)>;

// The boundary of a generated sample: a deformable periodic cell (docs/model.md
// §5a) or four rigid walls (§5b).
enum class Boundary { periodic, walls };
template <>
struct EnumNames<Boundary> {
  static constexpr std::array<std::pair<Boundary, std::string_view>, 2> values{
      {{Boundary::periodic, "periodic"}, {Boundary::walls, "walls"}}};
};

// Number of grains and solid fraction of a generated gas: allowed and default.
constexpr IntRange kGasGrains{2, 100000000};
constexpr std::int64_t kGasGrainsDefault = 1400;
constexpr RealRange kGasSolidFraction = open_closed(0.0, 0.5);
constexpr double kGasSolidFractionDefault = 0.2;

// Diameters uniform on [a/2, a] (docs/model.md §2) from the generator.
std::vector<double> random_radii(std::size_t n, Random& rng);

// Random non-overlapping disks at solid fraction phi in a square periodic cell
// (random sequential addition, largest disks first). Throws ParameterError if
// n or phi is outside kGasGrains, kGasSolidFraction.
SampleState make_gas(std::size_t n, double phi, std::uint64_t seed);

// The same gas between four walls: the walls touch the outermost grains, the
// container exceeds the box by `margin` times its side on every edge.
SampleState make_gas_in_walls(std::size_t n, double phi, std::uint64_t seed, double margin = 0.25);

// Mass and moment of inertia of homogeneous disks (docs/model.md §2): m = (d/a)^2, I = m d^2 / 8.
inline double disk_mass(double radius) { return 4.0 * radius * radius; }
inline double disk_inertia(double radius) { return disk_mass(radius) * radius * radius * 0.5; }

}  // namespace grains
