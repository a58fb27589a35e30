// State of the grains and of the periodic cell: structure-of-arrays, with the
// values the pair loop reads of a grain in one record (GrainHot).
//
// Positions are fractional coordinates s in the periodic cell of side
// vectors a_1 = (L_1, 0) and a_2 = (T, L_2) (T the tilt, 0 for the
// rectangle): r = h s, h = [[L_1, T], [0, L_2]], r = (L_1 s_x + T s_y, L_2 s_y).
// Velocities are the fluctuating part u of docs/model.md §5a: v = u + G r,
// G = h' h^-1 (upper triangular: L_1'/L_1, (T' - T L_1'/L_1)/L_2, L_2'/L_2),
// so that ds/dt = h^-1 u and the cell deformation carries the grains affinely.
// Between neighbour-list rebuilds s is not wrapped (pair image shifts stay
// valid); at each rebuild it is wrapped into [0, 1).
#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <iterator>
#include <utility>
#include <vector>

#include "grains/core/staggered.hpp"
#include "grains/core/vec2.hpp"

namespace grains {

// What a per-grain array is to a restart: part of the engine state (a
// checkpoint must hold it for the run to continue bit for bit), or derived
// (recomputed by System(const EngineState&, ...): the masses and inverses from
// the radii, the predicted velocities by the first half kick before any use).
enum class GrainArrayRole { state, derived };

// A per-grain array's name (stable: checkpoint entries are named after it)
// and role.
struct GrainArrayInfo {
  const char* name;
  GrainArrayRole role;
};

// The const and non-const for_each_array of a table of arrays D (Grains,
// PairList): D::visit_arrays(d, f) calls f(const GrainArrayInfo&, array) for
// each of its arrays, in the order of the members.
template <class D>
struct ArrayTable {
  template <class F>
  void for_each_array(F&& f) { D::visit_arrays(static_cast<D&>(*this), f); }
  template <class F>
  void for_each_array(F&& f) const { D::visit_arrays(static_cast<const D&>(*this), f); }
};

// The values the pair loop reads of both grains of every pair, one 64-byte
// record (one cache line) per grain: the hot part of a hot/cold split, as
// Box2D v3's body state. Beyond the caches the partner's data then costs one
// line, not eight (docs/performance.md, "One cache line per grain").
struct alignas(64) GrainHot {
  double sx, sy;    // fractional coordinates
  double ux, uy;    // fluctuating velocity (half step inside a step)
  double vpx, vpy;  // predicted velocity at the force evaluation
  double omega;     // angular velocity
  double radius;
};
static_assert(sizeof(GrainHot) == 64);
// Each quantity's place in the record (as the pair loop's gather lays them out).
inline constexpr std::size_t kHotSx = 0, kHotSy = 1, kHotUx = 2, kHotUy = 3, kHotVpx = 4,
                             kHotVpy = 5, kHotOmega = 6, kHotRadius = 7;
static_assert(offsetof(GrainHot, sx) == 8 * kHotSx && offsetof(GrainHot, sy) == 8 * kHotSy &&
              offsetof(GrainHot, ux) == 8 * kHotUx && offsetof(GrainHot, uy) == 8 * kHotUy &&
              offsetof(GrainHot, vpx) == 8 * kHotVpx && offsetof(GrainHot, vpy) == 8 * kHotVpy &&
              offsetof(GrainHot, omega) == 8 * kHotOmega &&
              offsetof(GrainHot, radius) == 8 * kHotRadius);

// One quantity M of the hot records, indexed like an array: g.sx()[k] is
// g.hot[k].sx. H is GrainHot, or const GrainHot for a read-only view. Valid
// while the records are not reallocated (a view is taken, used and dropped).
template <class H, double GrainHot::*M>
class HotField {
 public:
  using value_type = double;
  HotField(H* records, std::size_t n) : p_(records), n_(n) {}
  auto& operator[](std::size_t k) const { return p_[k].*M; }
  std::size_t size() const { return n_; }
  bool empty() const { return n_ == 0; }

  struct iterator {
    using iterator_category = std::forward_iterator_tag;
    using value_type = double;
    using difference_type = std::ptrdiff_t;
    using pointer = decltype(&(std::declval<H&>().*M));
    using reference = decltype(std::declval<H&>().*M);
    H* p = nullptr;
    reference operator*() const { return p->*M; }
    iterator& operator++() { ++p; return *this; }
    iterator operator++(int) { iterator t = *this; ++p; return t; }
    bool operator==(const iterator&) const = default;
  };
  using const_iterator = iterator;
  iterator begin() const { return {p_}; }
  iterator end() const { return {p_ + n_}; }
  // Element by element, as std::vector's ==.
  template <class H2>
  bool operator==(const HotField<H2, M>& o) const {
    return std::equal(begin(), end(), o.begin(), o.end());
  }

 private:
  H* p_;
  std::size_t n_;
};

struct Grains : ArrayTable<Grains> {
  StaggeredVector<GrainHot> hot;           // sx, sy, ux, uy, vpx, vpy, omega, radius
  StaggeredVector<double> theta;           // rotation angle
  StaggeredVector<double> fx, fy, torque;  // net force and torque (contacts + external)
  StaggeredVector<double> fx_prev, fy_prev;    // net force of the step before (velocity predictor)
  StaggeredVector<double> fx_prev2, fy_prev2;  // and of the step before that
  StaggeredVector<double> ext_fx, ext_fy;  // constant external forces (perturbation tests)
  StaggeredVector<double> inv_mass, inv_inertia;  // (mass: disk_mass(radius))
  StaggeredVector<std::uint32_t> id;       // stable id: index in the input order
  // Tangential history of each grain's contact with each wall (kLeft ... kTop);
  // stays 0 without wall friction; empty in a System without walls (no
  // memory for them), n zeros in its saved EngineState.
  StaggeredVector<double> wall_ft[4];

  // The quantities of the hot records, each indexed like an array.
  auto sx() { return field<&GrainHot::sx>(); }
  auto sx() const { return field<&GrainHot::sx>(); }
  auto sy() { return field<&GrainHot::sy>(); }
  auto sy() const { return field<&GrainHot::sy>(); }
  auto ux() { return field<&GrainHot::ux>(); }
  auto ux() const { return field<&GrainHot::ux>(); }
  auto uy() { return field<&GrainHot::uy>(); }
  auto uy() const { return field<&GrainHot::uy>(); }
  auto vpx() { return field<&GrainHot::vpx>(); }
  auto vpx() const { return field<&GrainHot::vpx>(); }
  auto vpy() { return field<&GrainHot::vpy>(); }
  auto vpy() const { return field<&GrainHot::vpy>(); }
  auto omega() { return field<&GrainHot::omega>(); }
  auto omega() const { return field<&GrainHot::omega>(); }
  auto radius() { return field<&GrainHot::radius>(); }
  auto radius() const { return field<&GrainHot::radius>(); }

  std::size_t size() const { return hot.size(); }
  // Every array n values: 0, and id[k] = k.
  void resize(std::size_t n);

  // The one list of the per-grain quantities: f(const GrainArrayInfo&, v) for
  // each, in the order of the members, v a HotField for those of the hot
  // records (sx ... radius), a StaggeredVector<double>& (a const& on a const
  // Grains) for the others, a StaggeredVector<std::uint32_t>& for id.
  // Re-sorts and checkpoints go through it, so a quantity added here (and
  // declared above) is carried by all of them. (for_each_array: ArrayTable.)
  // for_each_storage: the same with the hot records as one array, "hot", of
  // role state (resizes and memory counts).
  template <class F>
  void for_each_storage(F&& f) { visit_storage(*this, f); }
  template <class F>
  void for_each_storage(F&& f) const { visit_storage(*this, f); }

 private:
  template <double GrainHot::*M>
  HotField<GrainHot, M> field() { return {hot.data(), hot.size()}; }
  template <double GrainHot::*M>
  HotField<const GrainHot, M> field() const { return {hot.data(), hot.size()}; }

  friend struct ArrayTable<Grains>;
  template <class G, class F>
  static void visit_arrays(G& g, F& f) {
    constexpr GrainArrayRole S = GrainArrayRole::state, D = GrainArrayRole::derived;
    // (views held here, so that f may take them by reference)
    auto sx = g.sx(), sy = g.sy();
    auto ux = g.ux(), uy = g.uy();
    auto vpx = g.vpx(), vpy = g.vpy();
    auto omega = g.omega();
    auto radius = g.radius();
    f(GrainArrayInfo{"sx", S}, sx);
    f(GrainArrayInfo{"sy", S}, sy);
    f(GrainArrayInfo{"ux", S}, ux);
    f(GrainArrayInfo{"uy", S}, uy);
    f(GrainArrayInfo{"vpx", D}, vpx);
    f(GrainArrayInfo{"vpy", D}, vpy);
    f(GrainArrayInfo{"omega", S}, omega);
    f(GrainArrayInfo{"radius", S}, radius);
    visit_cold(g, f);
  }
  template <class G, class F>
  static void visit_storage(G& g, F& f) {
    f(GrainArrayInfo{"hot", GrainArrayRole::state}, g.hot);
    visit_cold(g, f);
  }
  template <class G, class F>
  static void visit_cold(G& g, F& f) {
    constexpr GrainArrayRole S = GrainArrayRole::state, D = GrainArrayRole::derived;
    f(GrainArrayInfo{"theta", S}, g.theta);
    f(GrainArrayInfo{"fx", S}, g.fx);
    f(GrainArrayInfo{"fy", S}, g.fy);
    f(GrainArrayInfo{"torque", S}, g.torque);
    f(GrainArrayInfo{"fx_prev", S}, g.fx_prev);
    f(GrainArrayInfo{"fy_prev", S}, g.fy_prev);
    f(GrainArrayInfo{"fx_prev2", S}, g.fx_prev2);
    f(GrainArrayInfo{"fy_prev2", S}, g.fy_prev2);
    f(GrainArrayInfo{"ext_fx", S}, g.ext_fx);
    f(GrainArrayInfo{"ext_fy", S}, g.ext_fy);
    f(GrainArrayInfo{"inv_mass", D}, g.inv_mass);
    f(GrainArrayInfo{"inv_inertia", D}, g.inv_inertia);
    f(GrainArrayInfo{"id", S}, g.id);
    f(GrainArrayInfo{"wall_ft0", S}, g.wall_ft[0]);
    f(GrainArrayInfo{"wall_ft1", S}, g.wall_ft[1]);
    f(GrainArrayInfo{"wall_ft2", S}, g.wall_ft[2]);
    f(GrainArrayInfo{"wall_ft3", S}, g.wall_ft[3]);
  }
};

// Whether an array of a for_each_array is a view of the hot records.
template <class V>
inline constexpr bool is_hot_field = false;
template <class H, double GrainHot::*M>
inline constexpr bool is_hot_field<HotField<H, M>> = true;

enum class AxisControl { strain, stress };

// The four walls of a box (docs/model.md §5b), and the axis each moves along.
enum WallId : int { kLeft = 0, kRight = 1, kBottom = 2, kTop = 3 };
inline int wall_axis(int w) { return w / 2; }
// +1 for the left and bottom walls (their inward normal points along +axis), -1 else.
inline double wall_sign(int w) { return w % 2 == 0 ? 1.0 : -1.0; }

// A rigid wall moving only along its normal. Strain control: it moves at the
// prescribed velocity; stress control: M x'' = (target * face length - force)
// along its inward normal, face length the current distance between the two
// walls of the other axis.
struct Wall {
  double position = 0.0;      // coordinate along its axis (x: left/right, y: bottom/top)
  double velocity = 0.0;
  double acceleration = 0.0;
  double vpred = 0.0;         // predicted velocity at the force evaluation
  AxisControl control = AxisControl::strain;
  double target_stress = 0.0;
  double mass = 1.0;
  double force = 0.0;         // normal force of the grains on it (elastic + viscous), pushing outward
};

// Periodic cell; axis 0 = "1" (lateral), axis 1 = "2" (axial). The sides
// L_1, L_2 and the tilt T (the x offset of the image above: the shear
// degree of freedom; 0 for a rectangle), each strain controlled (moving at
// its velocity) or stress controlled: M_cell L_a'' = (sigma_aa -
// sigma_aa^ext) A / L_a, M_cell T'' = (sigma_12 - sigma_12^ext) A / L_2.
struct Cell {
  double length[2] = {1.0, 1.0};
  double velocity[2] = {0.0, 0.0};      // dL/dt (half step inside a step)
  double acceleration[2] = {0.0, 0.0};  // d2L/dt2 of a stress-controlled side
  AxisControl control[2] = {AxisControl::strain, AxisControl::strain};
  double target_stress[2] = {0.0, 0.0};  // sigma^ext of a stress-controlled side
  double mass = 1.0;                     // M_cell
  double tilt = 0.0;               // T, kept within +-remap_tilt L_1 by remaps (System::remap)
  double tilt_velocity = 0.0;      // dT/dt (half step inside a step)
  double tilt_acceleration = 0.0;  // d2T/dt2 when stress controlled
  AxisControl tilt_control = AxisControl::strain;
  double target_shear = 0.0;       // sigma_12^ext of a stress-controlled tilt
  // The tilt given up by remaps (each one adds or takes L_1 at its time):
  // tilt + tilt_remapped is the cell's shear displacement, continuous.
  double tilt_remapped = 0.0;
  // Whether the cell is (or is becoming) sheared: the step then takes the
  // tilt's terms (without them, the same bits as with a zero tilt).
  bool sheared() const {
    return tilt != 0.0 || tilt_velocity != 0.0 || tilt_acceleration != 0.0;
  }
  // Boundary: periodic (the cell deforms), or walls: the cell is then a fixed
  // container (strain controlled at rest, larger than the box by a margin, so
  // that no pair ever sees a periodic image) and the four walls bound the grains.
  bool walls = false;
  Wall wall[4];
  double area() const { return length[0] * length[1]; }
  // Side a of the sample: the cell side, or the distance between the walls of axis a.
  double box(int a) const {
    return walls ? wall[2 * a + 1].position - wall[2 * a].position : length[a];
  }
  double box_area() const { return box(0) * box(1); }

  // The controls protocols use, for either boundary.
  // Stress control of axis a at sigma (the cell side, or both walls of the axis).
  void hold_stress(int a, double sigma) {
    if (!walls) {
      control[a] = AxisControl::stress;
      target_stress[a] = sigma;
      return;
    }
    for (int w = 2 * a; w < 2 * a + 2; ++w) {
      wall[w].control = AxisControl::stress;
      wall[w].target_stress = sigma;
    }
  }
  // Strain control of axis a at dL_a/dt = rate: the cell side, or the upper wall
  // (right, top) moving at that velocity with the lower one (left, bottom) at rest.
  void drive(int a, double rate) {
    if (!walls) {
      control[a] = AxisControl::strain;
      velocity[a] = rate;
      acceleration[a] = 0.0;
      return;
    }
    Wall& lo = wall[2 * a];
    Wall& hi = wall[2 * a + 1];
    lo.control = hi.control = AxisControl::strain;
    lo.velocity = lo.acceleration = hi.acceleration = 0.0;
    hi.velocity = rate;
  }
  AxisControl control_of(int a) const {
    if (!walls) return control[a];
    return wall[2 * a].control == AxisControl::stress || wall[2 * a + 1].control == AxisControl::stress
               ? AxisControl::stress
               : AxisControl::strain;
  }
  double target_of(int a) const {
    if (!walls) return target_stress[a];
    return wall[2 * a].control == AxisControl::stress ? wall[2 * a].target_stress
                                                      : wall[2 * a + 1].target_stress;
  }
};

// What the pair loop reads of listed pair p besides its history, in one
// 16-byte record (System keeps one per pair, derived from the PairList and
// the masses at every build): the damping coefficient 2 zeta sqrt(K_N m_i
// m_j / (m_i + m_j)), i, and j with the image shifts of j in its top bits
// (j < kMaxGrains). One stream instead of five (docs/performance.md, "The
// pair loop's data in one record").
struct PairRecord {
  double damp;
  std::uint32_t i;
  std::uint32_t js;  // j | (shift_x + 1) << 28 | (shift_y + 1) << 30
};
static_assert(sizeof(PairRecord) == 16);
inline constexpr std::uint32_t kMaxGrains = 1u << 28;  // j in 28 bits
inline constexpr std::uint32_t kRecordIndexMask = kMaxGrains - 1;
inline std::uint32_t pack_pair_j(std::uint32_t j, std::int8_t sx, std::int8_t sy) {
  return j | static_cast<std::uint32_t>(sx + 1) << 28 | static_cast<std::uint32_t>(sy + 1) << 30;
}
inline std::uint32_t record_j(std::uint32_t js) { return js & kRecordIndexMask; }
inline int record_shift_x(std::uint32_t js) { return static_cast<int>((js >> 28) & 3u) - 1; }
inline int record_shift_y(std::uint32_t js) { return static_cast<int>(js >> 30) - 1; }

// A grain-grain pair of the Verlet list (half list, i < j, CSR by i).
// The pair table is the single owner of the tangential history ft.
struct PairList : ArrayTable<PairList> {
  StaggeredVector<std::uint32_t> start;  // row i occupies [start[i], start[i+1])
  StaggeredVector<std::uint32_t> i;  // row of each pair (for the flat loop over pairs)
  StaggeredVector<std::uint32_t> j;
  StaggeredVector<std::int8_t> shift_x, shift_y;  // periodic image of j: s_j + shift
  StaggeredVector<double> ft;     // tangential force history (scalar along t)
  StaggeredVector<std::uint8_t> sliding;  // Coulomb projection applied in the last step
  std::size_t size() const { return j.size(); }

  // The one list of the pair arrays for for_each_array (ArrayTable), as
  // Grains's: checkpoints keep those of role state (the damping, derived
  // from the masses at every build, is in System's pair records).

 private:
  friend struct ArrayTable<PairList>;
  template <class P, class F>
  static void visit_arrays(P& p, F& f) {
    constexpr GrainArrayRole S = GrainArrayRole::state;
    f(GrainArrayInfo{"start", S}, p.start);
    f(GrainArrayInfo{"i", S}, p.i);
    f(GrainArrayInfo{"j", S}, p.j);
    f(GrainArrayInfo{"shift_x", S}, p.shift_x);
    f(GrainArrayInfo{"shift_y", S}, p.shift_y);
    f(GrainArrayInfo{"ft", S}, p.ft);
    f(GrainArrayInfo{"sliding", S}, p.sliding);
  }
};

}  // namespace grains
