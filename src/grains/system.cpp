// Time stepping of the periodic disk system; see system.hpp for the stages.
//
// Determinism: every sum over grains or pairs is done in a fixed order that does
// not depend on the number of threads (each grain adds its pair forces in an
// order fixed by the force domains, see evaluate_forces; stress and
// other reductions by fixed-size blocks summed serially). One parallel region
// per step (step), or for many steps (run), none on one thread (in_region).
// A step's three phases (kick and drift, pair forces, cross forces and
// closing kick) hand out the force domains as work units (next_domain): each
// thread starts with its own share and then takes what is left of the
// others', so a thread on a slower core does less, and which thread does a
// domain never changes a bit. The phases are separated by SpinBarrier, not
// by OpenMP barriers (see core/spin_barrier.hpp); the stage functions also
// run serially outside the region.
#include "grains/system.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <type_traits>
#include <utility>

#include "grains/contact.hpp"
#include "grains/core/gather.hpp"
#include "grains/core/error.hpp"

namespace grains {

namespace {

// A pair record indexes a grain in 28 bits (PairRecord): every constructor's check.
void require_indexable(std::size_t n) {
  require(n < kMaxGrains, "number of grains", n,
          "< " + std::to_string(kMaxGrains) + " (the pair records' 28-bit index)");
}
// body() on `threads` threads in one parallel region; on one thread without a
// region at all (libgomp sets up a team, with an allocation, even for a
// region whose `if` clause is false). omp_get_num_threads() is 1 there.
template <class F>
void in_region(int threads, F&& body) {
  if (threads > 1) {
#pragma omp parallel num_threads(threads)
    body();
  } else {
    body();
  }
}

// Velocity predictor: a(t + 3dt/4) = mean + 1.75 dt slope of the least-squares
// line through a(t), a(t - dt), a(t - 2dt) (mean at t - dt, slope
// (a(t) - a(t - 2dt)) / 2dt): weights 29/24, 8/24, -13/24.
constexpr double kPredict0 = 29.0 / 24.0;
constexpr double kPredict1 = 8.0 / 24.0;
constexpr double kPredict2 = -13.0 / 24.0;

// A grain's (x, y) pair in one SSE register (sx, sy; ux, uy; vpx, vpy are
// adjacent in its hot record): the kick updates both components with one
// instruction each, the same operations in the same order as on scalars. (Left
// to the compiler, the loop over the records spills through the stack.)
using Pair2 = double __attribute__((vector_size(16)));
inline Pair2 load2(const double* p) {
  Pair2 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline void store2(double* p, Pair2 v) { std::memcpy(p, &v, sizeof v); }
}  // namespace

double contact_period(double kn, double min_mass) {
  return 2.0 * std::numbers::pi * std::sqrt(min_mass / (2.0 * kn));
}

void Grains::resize(std::size_t n) {
  for_each_storage([n](const GrainArrayInfo&, auto& v) { v.assign(n, {}); });
  for (std::size_t k = 0; k < n; ++k) id[k] = static_cast<std::uint32_t>(k);
}

System::System(const SampleState& sample, const ContactParams& contact,
               const IntegrationParams& integration)
    : contact_(contact), integ_(integration) {
  build_from(sample);
}

System::System(SampleState&& sample, const ContactParams& contact, const IntegrationParams& integration)
    : contact_(contact), integ_(integration) {
  build_from(sample);
}

template <class Sample>
void System::build_from(Sample& sample) {
  // The sample's arrays go as soon as they are in (an rvalue sample only).
  constexpr bool release = !std::is_const_v<Sample>;
  const auto done = [](auto&... v) {
    if constexpr (release) ((std::remove_cvref_t<decltype(v)>().swap(v)), ...);
  };
  contact_.validate();
  integ_.validate();
  sample.validate();
  const std::size_t n = sample.size();
  require_indexable(n);
  g_.resize(n);
  double total_mass = 0.0, min_mass = 1e300;
  for (std::size_t k = 0; k < n; ++k) {
    // s = h^-1 r (a zero tilt takes +-0 from x: the rectangle's bits)
    g_.sy()[k] = sample.y[k] / sample.ly;
    g_.sx()[k] = (sample.x[k] - sample.tilt * g_.sy()[k]) / sample.lx;
    g_.ux()[k] = sample.vx[k];
    g_.uy()[k] = sample.vy[k];
    g_.vpx()[k] = sample.vx[k];
    g_.vpy()[k] = sample.vy[k];
    g_.omega()[k] = sample.omega[k];
    g_.theta[k] = sample.theta[k];
    g_.radius()[k] = sample.radius[k];
  }
  done(sample.x, sample.y, sample.vx, sample.vy, sample.omega, sample.theta, sample.radius);
  set_mass_properties();
  for (std::size_t k = 0; k < n; ++k) {
    total_mass += disk_mass(g_.radius()[k]);
    min_mass = std::min(min_mass, disk_mass(g_.radius()[k]));
  }
  cell_.length[0] = sample.lx;
  cell_.length[1] = sample.ly;
  cell_.velocity[0] = sample.vlx;
  cell_.velocity[1] = sample.vly;
  cell_.tilt = sample.tilt;
  cell_.tilt_velocity = sample.vtilt;
  cell_.mass = integ_.cell_mass_factor * total_mass;
  if (sample.walls) {
    // The container stays put; the walls (same mass rule as the cell's sides) move.
    cell_.walls = true;
    cell_.velocity[0] = cell_.velocity[1] = 0.0;
    for (int w = 0; w < 4; ++w) {
      cell_.wall[w].position = sample.wall_position[w];
      cell_.wall[w].velocity = sample.wall_velocity[w];
      cell_.wall[w].vpred = sample.wall_velocity[w];
      cell_.wall[w].mass = integ_.wall_mass_factor * total_mass;
    }
    if (!sample.wall_ft.empty()) {
      for (std::size_t k = 0; k < n; ++k) {
        for (int w = 0; w < 4; ++w) g_.wall_ft[w][k] = sample.wall_ft[4 * k + w];
      }
    }
    done(sample.wall_ft);
  } else {
    for (auto& v : g_.wall_ft) StaggeredVector<double>().swap(v);
  }
  threads_ = integ_.threads > 0 ? integ_.threads : omp_get_max_threads();
  const double tc = contact_period(contact_.kn, min_mass);
  // An exact dt is bound as dt_factor is: at most the contact period.
  require(integ_.dt <= tc, "integration.dt", integ_.dt,
          "at most the contact period T_c = " + format_value(tc) +
              " of the two lightest grains (0: dt = integration.dt_factor * T_c)");
  dt_ = integ_.dt > 0.0 ? integ_.dt : integ_.dt_factor * tc;
  time_ = sample.time;
  steps_ = sample.steps;
  carry_.reserve(sample.contact_i.size());
  for (std::size_t c = 0; c < sample.contact_i.size(); ++c) {
    std::uint32_t a = sample.contact_i[c], b = sample.contact_j[c];
    if (a > b) std::swap(a, b);
    carry_.push_back({a, b, sample.contact_ft[c]});
  }
  done(sample.contact_i, sample.contact_j, sample.contact_ft);
  std::sort(carry_.begin(), carry_.end(), by_pair);
  compute_forces();
}

// Masses, inverse masses and inertias of homogeneous disks from the radii
// (docs/model.md §2), and the largest radius.
void System::set_mass_properties() {
  const std::size_t n = g_.size();
  g_.inv_mass.resize(n);
  g_.inv_inertia.resize(n);
  rmax_ = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    const double r = g_.radius()[k];
    g_.inv_mass[k] = 1.0 / disk_mass(r);
    g_.inv_inertia[k] = 1.0 / disk_inertia(r);
    rmax_ = std::max(rmax_, r);
  }
}

System::System(const EngineState& st, const ContactParams& contact,
               const IntegrationParams& integration)
    : g_(st.grains), cell_(st.cell), pairs_(st.pairs), contact_(contact), integ_(integration) {
  restore_from(st);
}

System::System(EngineState&& st, const ContactParams& contact, const IntegrationParams& integration)
    : g_(std::move(st.grains)),
      cell_(st.cell),
      pairs_(std::move(st.pairs)),
      contact_(contact),
      integ_(integration) {
  restore_from(st);
}

// The rest of both state constructors: st's scalars (its arrays are in g_
// and pairs_ already).
void System::restore_from(const EngineState& st) {
  contact_.mu = st.mu;
  contact_.validate();
  integ_.validate();
  const std::size_t n = g_.size();
  require_indexable(n);
  // Derived arrays are recomputed (the predicted velocities by the first half
  // kick before any use); wall histories are 0 where the state has none.
  g_.for_each_storage([n](const GrainArrayInfo& a, auto& v) {
    if (a.role == GrainArrayRole::derived) v.resize(n);
  });
  set_mass_properties();
  for (auto& v : g_.wall_ft) {
    if (cell_.walls) {
      v.resize(n, 0.0);
    } else {
      StaggeredVector<double>().swap(v);
    }
  }
  threads_ = integ_.threads > 0 ? integ_.threads : omp_get_max_threads();
  dt_ = st.dt;
  time_ = st.time;
  steps_ = st.steps;
  rebuilds_ = st.rebuilds;
  flags_ = st.flags;
  force_rebuild_ = st.force_rebuild;
  max_disp_ = st.max_disp;
  for (int a = 0; a < 2; ++a) {
    drift_bound_[a] = st.drift_bound[a];
    build_length_[a] = st.build_length[a];
    vpred_cell_[a] = st.vpred_cell[a];
    mid_length_[a] = st.mid_length[a];
  }
  build_tilt_ = st.build_tilt;
  vpred_tilt_ = st.vpred_tilt;
  mid_tilt_ = st.mid_tilt;
  stress_ = st.stress;
  contact_stress_ = st.contact_stress;
  if (pairs_.start.size() != n + 1 || pairs_.i.size() != pairs_.j.size() ||
      pairs_.ft.size() != pairs_.j.size() || pairs_.sliding.size() != pairs_.j.size() ||
      pairs_.shift_x.size() != pairs_.j.size() || pairs_.shift_y.size() != pairs_.j.size() ||
      pairs_.start.back() != pairs_.j.size()) {
    throw ParameterError("engine state: inconsistent pair list sizes");
  }
  derive_pair_data();
}

void System::restore(const EngineState& st) { *this = System(st, contact_, integ_); }

EngineState System::save() const {
  EngineState st = save_scalars();
  st.grains = g_;
  for (auto& v : st.grains.wall_ft) v.resize(g_.size(), 0.0);  // (empty without walls)
  st.pairs.start = pairs_.start;
  st.pairs.i = pairs_.i;
  st.pairs.j = pairs_.j;
  st.pairs.shift_x = pairs_.shift_x;
  st.pairs.shift_y = pairs_.shift_y;
  st.pairs.ft = pairs_.ft;
  st.pairs.sliding = pairs_.sliding;
  return st;
}

EngineState System::save_scalars() const {
  EngineState st;
  st.cell = cell_;
  st.time = time_;
  st.dt = dt_;
  st.mu = contact_.mu;
  st.steps = steps_;
  st.rebuilds = rebuilds_;
  st.flags = flags_;
  st.force_rebuild = force_rebuild_;
  st.max_disp = max_disp_;
  for (int a = 0; a < 2; ++a) {
    st.drift_bound[a] = drift_bound_[a];
    st.build_length[a] = build_length_[a];
    st.vpred_cell[a] = vpred_cell_[a];
    st.mid_length[a] = mid_length_[a];
  }
  st.build_tilt = build_tilt_;
  st.vpred_tilt = vpred_tilt_;
  st.mid_tilt = mid_tilt_;
  st.stress = stress_;
  st.contact_stress = contact_stress_;
  return st;
}

void System::set_pair_forces(const std::vector<double>& ft) {
  require(ft.size() == pairs_.ft.size(), "pair forces", ft.size(),
          "one per listed pair (" + std::to_string(pairs_.ft.size()) + ")");
  pairs_.ft.assign(ft.begin(), ft.end());
}

void System::set_mu(double mu) {
  require(mu >= 0.0 && std::isfinite(mu), "contact.mu", mu, ">= 0");
  contact_.mu = mu;
}

void System::set_zeta(double zeta) {
  check_range(ContactParams::kZeta, zeta, "contact.zeta");
  contact_.zeta = zeta;
  set_pair_records();
}

void System::set_contact(const ContactParams& c) {
  c.validate();
  contact_ = c;
  force_rebuild_ = true;  // damping coefficients are cached per pair
}

std::vector<std::uint32_t> System::index_of_id() const {
  std::vector<std::uint32_t> idx(g_.size());
  for (std::size_t k = 0; k < g_.size(); ++k) idx[g_.id[k]] = static_cast<std::uint32_t>(k);
  return idx;
}

// L s may round up to L for s just below 1: that is the image at 0 (r = h s:
// the tilt's row offset, +-0 for the rectangle).
Vec2 System::exported_position(std::size_t k) const {
  const double lx = cell_.length[0], ly = cell_.length[1];
  const double fx = g_.sx()[k] - std::floor(g_.sx()[k]);
  const double fy = g_.sy()[k] - std::floor(g_.sy()[k]);
  const double x = lx * fx, y = ly * fy;
  const double yy = y < ly ? y : 0.0;
  return {(x < lx ? x : 0.0) + cell_.tilt * (yy / ly), yy};
}

void System::export_field(GrainField f, std::span<double> out) const {
  const std::size_t n = g_.size();
  if (out.size() != values_per_grain(f) * n)
    throw ParameterError("export_field: " + std::to_string(out.size()) + " values given for " +
                         std::to_string(n) + " grains");
  const auto scatter = [&](auto&& value) {
    for (std::size_t k = 0; k < n; ++k) out[g_.id[k]] = value(k);
  };
  switch (f) {
    case GrainField::x: return scatter([&](std::size_t k) { return exported_position(k).x; });
    case GrainField::y: return scatter([&](std::size_t k) { return exported_position(k).y; });
    case GrainField::radius: return scatter([&](std::size_t k) { return g_.radius()[k]; });
    case GrainField::vx: return scatter([&](std::size_t k) { return g_.ux()[k]; });
    case GrainField::vy: return scatter([&](std::size_t k) { return g_.uy()[k]; });
    case GrainField::omega: return scatter([&](std::size_t k) { return g_.omega()[k]; });
    case GrainField::theta: return scatter([&](std::size_t k) { return g_.theta[k]; });
    case GrainField::fx: return scatter([&](std::size_t k) { return g_.fx[k]; });
    case GrainField::fy: return scatter([&](std::size_t k) { return g_.fy[k]; });
    case GrainField::wall_ft:
      for (std::size_t k = 0; k < n; ++k) {
        for (int w = 0; w < 4; ++w) out[4 * g_.id[k] + w] = cell_.walls ? g_.wall_ft[w][k] : 0.0;
      }
      return;
  }
}

SampleState System::export_header() const {
  SampleState s;
  s.lx = cell_.length[0];
  s.ly = cell_.length[1];
  s.vlx = cell_.velocity[0];
  s.vly = cell_.velocity[1];
  s.time = time_;
  s.steps = steps_;
  s.walls = cell_.walls;
  for (int w = 0; w < 4; ++w) {
    s.wall_position[w] = cell_.walls ? cell_.wall[w].position : 0.0;
    s.wall_velocity[w] = cell_.walls ? cell_.wall[w].velocity : 0.0;
  }
  s.tilt = cell_.tilt;
  s.vtilt = cell_.tilt_velocity;
  // The contacts by stable ids (a < b), independent of the internal order,
  // sorted by (a, b): counted by a, placed, each a's few sorted by b (the
  // order of a sort of the pairs, without a table of them to sort).
  const std::size_t n = g_.size();
  std::vector<std::uint32_t> start(n + 1, 0);
  const auto each_contact = [&](auto&& f) {
    for (std::uint32_t i = 0; i < n; ++i) {
      for (std::size_t p = pairs_.start[i]; p < pairs_.start[i + 1]; ++p) {
        if (!touching(i, p)) continue;
        const std::uint32_t a = g_.id[i], b = g_.id[pairs_.j[p]];
        // F_T is invariant under the swap (t flips with n)
        f(std::min(a, b), std::max(a, b), pairs_.ft[p]);
      }
    }
  };
  each_contact([&](std::uint32_t a, std::uint32_t, double) { ++start[a + 1]; });
  for (std::size_t a = 0; a < n; ++a) start[a + 1] += start[a];
  const std::size_t m = start[n];
  s.contact_i.resize(m);
  s.contact_j.resize(m);
  s.contact_ft.resize(m);
  each_contact([&](std::uint32_t a, std::uint32_t b, double ft) {
    const std::uint32_t c = start[a]++;  // start[a] ends at a's end, a + 1's start
    s.contact_i[c] = a;
    s.contact_j[c] = b;
    s.contact_ft[c] = ft;
  });
  for (std::size_t a = 0, begin = 0; a < n; begin = start[a++]) {
    for (std::size_t c = begin + 1; c < start[a]; ++c) {  // insertion sort by b
      const std::uint32_t b = s.contact_j[c];
      const double ft = s.contact_ft[c];
      std::size_t d = c;
      for (; d > begin && s.contact_j[d - 1] > b; --d) {
        s.contact_j[d] = s.contact_j[d - 1];
        s.contact_ft[d] = s.contact_ft[d - 1];
      }
      s.contact_j[d] = b;
      s.contact_ft[d] = ft;
    }
  }
  return s;
}

SampleState System::export_state() const {
  SampleState s = export_header();
  const std::size_t n = g_.size();
  for (const GrainField f : {GrainField::x, GrainField::y, GrainField::radius, GrainField::vx,
                              GrainField::vy, GrainField::omega, GrainField::theta}) {
    std::vector<double>& v = sample_field(s, f);
    v.resize(n);
    export_field(f, v);
  }
  if (cell_.walls) {
    s.wall_ft.resize(4 * n);
    export_field(GrainField::wall_ft, s.wall_ft);
  }
  return s;
}

// Before the phases: slot t holds thread t's static share of the domains, for
// each of the three phases. Should the team have fewer threads than
// threads_, the shares of the missing ones are taken from the back by the
// others (next_domain), so every domain is still done once.
void System::reset_claims() {
  const std::size_t nt = static_cast<std::size_t>(threads_);
  const std::uint64_t nd = domains_.count();
  if (claims_.size() != kPhases * nt) claims_.resize(kPhases * nt);
  for (std::size_t t = 0; t < nt; ++t) {
    const std::uint64_t v = (nd * t / nt) << 32 | (nd * (t + 1) / nt);
    for (std::size_t phase = 0; phase < kPhases; ++phase) {
      claims_[phase * nt + t].v.store(v, std::memory_order_relaxed);
    }
  }
}

// The next domain of the phase for thread t from the slots c[0..nt) of the
// phase: its own from the front, then the others' from the back; -1 when all
// are taken.
long System::next_domain(Phase phase, std::size_t t) {
  const std::size_t nt = claims_.size() / kPhases;  // slots (threads_ >= the team)
  Claim* c = claims_.data() + phase * nt;
  std::uint64_t s = c[t].v.load(std::memory_order_relaxed);
  while ((s >> 32) < (s & 0xffffffffu)) {
    if (c[t].v.compare_exchange_weak(s, s + (std::uint64_t{1} << 32), std::memory_order_relaxed)) {
      return static_cast<long>(s >> 32);
    }
  }
  for (std::size_t k = 1; k < nt; ++k) {
    Claim& o = c[(t + k) % nt];
    s = o.v.load(std::memory_order_relaxed);
    while ((s >> 32) < (s & 0xffffffffu)) {
      if (o.v.compare_exchange_weak(s, s - 1, std::memory_order_relaxed)) {
        return static_cast<long>((s & 0xffffffffu) - 1);
      }
    }
  }
  return -1;
}

void System::compute_forces() {
  remap();  // (a no-op within the bound)
  if (force_rebuild_ || needs_rebuild()) rebuild_neighbors();
  reset_claims();
  for (int a = 0; a < 2; ++a) vpred_cell_[a] = cell_.velocity[a];
  vpred_tilt_ = cell_.tilt_velocity;
  for (Wall& w : cell_.wall) w.vpred = w.velocity;
  for (GrainHot& h : g_.hot) {  // full-step velocities are the current ones
    h.vpx = h.ux;
    h.vpy = h.uy;
  }
  const double saved = dt_;
  // dt = 0: evaluate without advancing the tangential springs (Coulomb still applies).
  dt_ = 0.0;
  // dt = 0: the closing kick only sums the kinetic stress
  in_region(threads_, [&] { evaluate_forces(); });
  dt_ = saved;
  sum_contact_stress();
  g_.fx_prev = g_.fx;  // no earlier force: the predictor starts at first order
  g_.fy_prev = g_.fy;
  g_.fx_prev2 = g_.fx;
  g_.fy_prev2 = g_.fy;
  kinetic_stress();
  integrate_cell(false);
}

void System::step() {
  open_step();
  Drift drift;  // thread 0's, committed after the region unless at a rebuild
  bool rebuilt = false;
  in_region(threads_, [&] { grain_step(drift, rebuilt); });
  close_step(drift, rebuilt);
}

std::uint64_t System::run(std::uint64_t nsteps) {
  const unsigned before = flags_;
  if (threads_ <= 1 || nsteps < 2) {
    for (std::uint64_t k = 0; k < nsteps; ++k) {
      step();
      if (flags_ != before) return k + 1;
    }
    return nsteps;
  }
  // One region for all the steps: thread 0 closes step k and opens step k + 1
  // between two barriers, where the other threads wait (as they would at the
  // join and fork of a region per step, which cost more).
  std::uint64_t done = 0;
  bool stop = false;
  open_step();
#pragma omp parallel num_threads(threads_)
  {
    const unsigned nt = static_cast<unsigned>(omp_get_num_threads());
    Drift drift;
    bool rebuilt = false;
    while (true) {
      rebuilt = false;
      grain_step(drift, rebuilt);
      barrier_.wait(nt);
      if (omp_get_thread_num() == 0) {
        close_step(drift, rebuilt);
        ++done;
        stop = done == nsteps || flags_ != before;
        if (!stop) open_step();
      }
      barrier_.wait(nt);
      if (stop) break;
    }
  }
  return done;
}

void System::open_step() {
  // F(t) becomes the previous force, F(t - dt) the one before; fx, fy now hold
  // F(t - 2dt), read by the predictor of kick_drift, then overwritten by the
  // force stage.
  g_.fx_prev2.swap(g_.fx_prev);
  g_.fy_prev2.swap(g_.fy_prev);
  g_.fx.swap(g_.fx_prev);
  g_.fy.swap(g_.fy_prev);
  remap();  // (a no-op within the bound)
  kick_drift_cell();
  reset_claims();
}

System::Gradient System::velocity_gradient() const {
  Gradient d;
  d.xx = cell_.velocity[0] / cell_.length[0];
  d.yy = cell_.velocity[1] / cell_.length[1];
  d.xy = (cell_.tilt_velocity - cell_.tilt * d.xx) / cell_.length[1];
  return d;
}

bool System::remap() {
  if (cell_.walls) return false;
  bool moved = false;
  while (std::abs(cell_.tilt) > integ_.remap_tilt * cell_.length[0]) {
    // a_2 -> a_2 - sign a_1: T -> T - sign L_1, and s_x -> s_x + sign s_y
    // keeps every r = (L_1 s_x + T s_y, L_2 s_y).
    const double sign = cell_.tilt > 0.0 ? 1.0 : -1.0;
    cell_.tilt -= sign * cell_.length[0];
    cell_.tilt_remapped += sign * cell_.length[0];
    for (std::size_t k = 0; k < g_.size(); ++k) g_.sx()[k] += sign * g_.sy()[k];
    moved = true;
  }
  if (moved) force_rebuild_ = true;  // the images' shifts are those of the old sides
  return moved;
}

// Every thread of the region (or the only one): drift is set in thread 0,
// rebuilt by thread 0 where the list is rebuilt.
void System::grain_step(Drift& drift, bool& rebuilt) {
  const unsigned nt = static_cast<unsigned>(omp_get_num_threads());
  kick_drift();
  barrier_.wait(nt);
  // Every thread reduces the domains' maxima itself (same order, same
  // result): no thread waits for another unless the list is rebuilt.
  // Nothing that drift_after_kick and needs_rebuild read changes before the
  // next barrier, and all threads take the same branch.
  const Drift dr = drift_after_kick();
  if (omp_get_thread_num() == 0) drift = dr;
  bool now_rebuilt = false;
  if (force_rebuild_ || needs_rebuild(dr.max_disp)) {
    barrier_.wait(nt);
    if (omp_get_thread_num() == 0) {
      commit(dr);
      rebuild_neighbors();
      reset_claims();
      rebuilt = true;
    }
    barrier_.wait(nt);
    now_rebuilt = true;
  }
  // (every thread decides alike, from what no thread writes before the forces)
  const bool candidates = cell_.walls && wall_candidates_hold(now_rebuilt ? 0.0 : dr.max_disp, dr.umax);
  evaluate_forces(candidates);  // ends with the second half kick of every grain
}

void System::close_step(const Drift& drift, bool rebuilt) {
  if (!rebuilt) commit(drift);
  sum_contact_stress();
  kinetic_stress();
  integrate_cell(true);
  time_ += dt_;
  ++steps_;
}

// |Delta s_a| <= sum over steps of dt max|u| / L_a: a bound of every grain's
// fluctuating displacement since the build, in the current cell (max|u| from
// the domain maxima of kick_drift).
System::Drift System::drift_after_kick() const {
  double umax = 0.0;
  Drift dr;
  for (double u : block_umax_) umax = std::max(umax, u);
  dr.umax = umax;
  for (int a = 0; a < 2; ++a) dr.bound[a] = drift_bound_[a] + dt_ * umax / mid_length_[a];
  if (!cell_.sheared() && mid_tilt_ == 0.0) {
    dr.max_disp = std::hypot(cell_.length[0] * dr.bound[0], cell_.length[1] * dr.bound[1]);
    return dr;
  }
  // ds_x = dt (u_x / L_1 - u_y T / (L_1 L_2)); in the current cell the
  // displacement is h ds: |dx| <= L_1 |ds_x| + |T| |ds_y|.
  dr.bound[0] += dt_ * umax * std::abs(mid_tilt_) / (mid_length_[0] * mid_length_[1]);
  dr.max_disp = std::hypot(cell_.length[0] * dr.bound[0] + std::abs(cell_.tilt) * dr.bound[1],
                           cell_.length[1] * dr.bound[1]);
  return dr;
}

void System::commit(const Drift& dr) {
  drift_bound_[0] = dr.bound[0];
  drift_bound_[1] = dr.bound[1];
  max_disp_ = dr.max_disp;
}

// Stage 1, cell part (serial, before the parallel region): first half kick and
// drift of the cell, predicted L' for the damping.
void System::kick_drift_cell() {
  const double dt = dt_, hdt = 0.5 * dt_;
  for (int a = 0; a < 2; ++a) {
    cell_.velocity[a] += hdt * cell_.acceleration[a];
    vpred_cell_[a] = cell_.velocity[a] + hdt * cell_.acceleration[a];
    mid_length_[a] = cell_.length[a] + 0.5 * dt * cell_.velocity[a];
    cell_.length[a] += dt * cell_.velocity[a];
  }
  cell_.tilt_velocity += hdt * cell_.tilt_acceleration;
  vpred_tilt_ = cell_.tilt_velocity + hdt * cell_.tilt_acceleration;
  mid_tilt_ = cell_.tilt + 0.5 * dt * cell_.tilt_velocity;
  cell_.tilt += dt * cell_.tilt_velocity;
  if (cell_.walls) {
    for (Wall& w : cell_.wall) {
      w.velocity += hdt * w.acceleration;
      w.vpred = w.velocity + hdt * w.acceleration;
      w.position += dt * w.velocity;
    }
  }
}

// Stage 1: first half kick of the grains, drift, predicted velocities, by
// domains (any partition would do: the maximum is exact in any order).
// Sheared: ds/dt = h^-1 u with the tilt at the half step; the rectangle's
// loop is kept apart, its bits untouched.
void System::kick_drift() {
  if (mid_tilt_ != 0.0) {
    kick_drift_impl<true>();
  } else {
    kick_drift_impl<false>();
  }
}

template <bool Sheared>
void System::kick_drift_impl() {
  const double dt = dt_, hdt = 0.5 * dt_;
  const double inv_l0 = 1.0 / mid_length_[0], inv_l1 = 1.0 / mid_length_[1];
  const double c01 = -mid_tilt_ * inv_l0 * inv_l1;  // (h^-1)_xy
  const Pair2 inv_l{inv_l0, inv_l1};
  GrainHot* __restrict hot = g_.hot.data();
  double* __restrict th = g_.theta.data();
  // Rotated by step(): F(t) in fx_prev, F(t - dt) in fx_prev2, F(t - 2dt) in fx.
  const double* __restrict fx = g_.fx_prev.data();
  const double* __restrict fy = g_.fy_prev.data();
  const double* __restrict fxp = g_.fx_prev2.data();
  const double* __restrict fyp = g_.fy_prev2.data();
  const double* __restrict fxq = g_.fx.data();
  const double* __restrict fyq = g_.fy.data();
  const double* __restrict tq = g_.torque.data();
  const double* __restrict im = g_.inv_mass.data();
  const double* __restrict ii = g_.inv_inertia.data();
  const std::size_t n = g_.size();
  const std::size_t t = static_cast<std::size_t>(omp_get_thread_num());
  for (long dl; (dl = next_domain(kKickPhase, t)) >= 0;) {
    const std::size_t b = static_cast<std::size_t>(dl);
    const std::size_t lo = domains_.grain[b], hi = domains_.grain[b + 1];
    double umax2 = 0.0;
    for (std::size_t k = lo; k < hi; ++k) {
      // The next lines of every array, kKickPrefetch grains ahead (one
      // request per line of doubles; a record per grain): eleven streams
      // are more than the hardware prefetchers follow beyond the caches.
      if (const std::size_t a = k + kKickPrefetch; a < n) {
        if (k % 8 == 0) {
          for (const double* p : {fx, fy, fxp, fyp, fxq, fyq, tq, im, ii}) __builtin_prefetch(p + a);
          __builtin_prefetch(th + a, 1);
        }
        __builtin_prefetch(hot + a, 1);
      }
      GrainHot& g = hot[k];
      const Pair2 f{fx[k], fy[k]};
      const Pair2 a = f * im[k];
      // a over [t + dt/2, t + dt]: a(t + 3dt/4) from the straight line fitted
      // to a(t), a(t - dt), a(t - 2dt) by least squares (exact for a linear
      // a(t); an alternating a is damped by 1/3, see docs/theory.md).
      const Pair2 p = (kPredict0 * f + kPredict1 * Pair2{fxp[k], fyp[k]} +
                       kPredict2 * Pair2{fxq[k], fyq[k]}) * im[k];
      const Pair2 u = load2(&g.ux) + hdt * a;
      store2(&g.ux, u);
      g.omega += hdt * tq[k] * ii[k];
      if constexpr (Sheared) {
        g.sx += dt * u[0] * inv_l0 + dt * u[1] * c01;
        g.sy += dt * u[1] * inv_l1;
      } else {
        store2(&g.sx, load2(&g.sx) + dt * u * inv_l);
      }
      th[k] += dt * g.omega;
      store2(&g.vpx, u + hdt * p);
      umax2 = std::max(umax2, u[0] * u[0] + u[1] * u[1]);
    }
    block_umax_[b] = std::sqrt(umax2);
  }
}

// Stage 3: contact forces, Love-Weber contact stress.
// The grains form domains: contiguous index ranges (spatial strips, since grains
// are sorted along the bins) fixed at each rebuild from the configuration alone.
// A domain's thread evaluates the pairs of its rows and adds them to its own
// grains directly, in pair order; the force of a pair on a grain j of a later
// domain is stored and added by j's domain after a barrier, again in pair order.
// So grain k's force is ext + (pairs of its domain's rows, in pair order) +
// (pairs of other domains' rows, in pair order) for any number of threads.
void System::evaluate_forces(bool wall_candidates) {
  // A sheared cell takes the tilt's terms; the rectangle's loop is kept
  // apart, so that its bits and its speed are untouched.
  const bool sheared = cell_.sheared() || vpred_tilt_ != 0.0;
  switch (contact_.lever_arm) {
    case LeverArm::radius:
      if (sheared) {
        evaluate_forces_impl<LeverArm::radius, true>(wall_candidates);
      } else {
        evaluate_forces_impl<LeverArm::radius, false>(wall_candidates);
      }
      break;
    case LeverArm::contact_point:
      if (sheared) {
        evaluate_forces_impl<LeverArm::contact_point, true>(wall_candidates);
      } else {
        evaluate_forces_impl<LeverArm::contact_point, false>(wall_candidates);
      }
      break;
  }
}

template <LeverArm Lever, bool Sheared>
void System::evaluate_forces_impl(bool wall_candidates) {
  const double l0 = cell_.length[0], l1 = cell_.length[1], tilt = cell_.tilt;
  // Affine velocity gradients G = h' h^-1 at the half step and predicted
  // (diag(L'/L) for the rectangle; the shear G_xy = (T' - T L_1'/L_1) / L_2).
  const double dh0 = cell_.velocity[0] / l0, dh1 = cell_.velocity[1] / l1;
  const double dp0 = vpred_cell_[0] / l0, dp1 = vpred_cell_[1] / l1;
  const double dh01 = (cell_.tilt_velocity - tilt * dh0) / l1;
  const double dp01 = (vpred_tilt_ - tilt * dp0) / l1;
  const double kn = contact_.kn, kt = contact_.kt, mu = contact_.mu, dt = dt_;
  const double max_overlap = integ_.max_overlap;
  const GrainHot* __restrict hot = g_.hot.data();
  const double* __restrict efx = g_.ext_fx.data();
  const double* __restrict efy = g_.ext_fy.data();
  double* __restrict fx = g_.fx.data();
  double* __restrict fy = g_.fy.data();
  double* __restrict tq = g_.torque.data();
  const std::uint32_t* __restrict start = pairs_.start.data();
  const PairRecord* __restrict prec = pair_rec_.data();
  double* __restrict ft = pairs_.ft.data();
  std::uint8_t* __restrict sliding = pairs_.sliding.data();
  double* __restrict bs = block_stress_.data();
  unsigned* __restrict bflag = block_flags_.data();

  const std::size_t nt = static_cast<std::size_t>(omp_get_num_threads());
  const std::size_t t = static_cast<std::size_t>(omp_get_thread_num());
  // One thread (one claim slot) takes the domains in order: each domain is
  // closed right after its pairs, while its grains are still in cache (the
  // same sums in the same order as after the barrier).
  const bool fused = nt == 1 && claims_.size() == kPhases;

  for (long dl; (dl = next_domain(kPairPhase, t)) >= 0;) {
    const std::size_t d = static_cast<std::size_t>(dl);
    const std::uint32_t g_begin = domains_.grain[d], g_end = domains_.grain[d + 1];
    for (std::uint32_t k = g_begin; k < g_end; ++k) {
      fx[k] = efx[k];
      fy[k] = efy[k];
      tq[k] = 0.0;
    }
    double* __restrict cross = domains_.cross_force.data() + 3 * domains_.cross[d];
    const std::size_t p_end = start[g_end];
    std::size_t b = domains_.block[d];
    // The pairs of the domain in blocks (of the stress sums), each in two
    // passes: the forces of the block's pairs, vectorized (listed_pair_force
    // has no branches; the grains' data gathered), into the block's buffers;
    // then, in pair order, their sums on the grains (rows in order, a flat loop).
    for (std::size_t lo = start[g_begin]; lo < p_end; lo += kPairBlock, ++b) {
      const std::size_t m = std::min(p_end, lo + kPairBlock) - lo;
      const PairRecord* __restrict qr = prec + lo;
      double* __restrict qft = ft + lo;
      std::uint8_t* __restrict qsl = sliding + lo;
      alignas(64) double bfx[kPairBlock], bfy[kPairBlock], bti[kPairBlock], btj[kPairBlock],
          brx[kPairBlock], bry[kPairBlock];
      unsigned flags = 0;
      // In chunks of kGatherChunk pairs: the two grains' records transposed
      // into one array per quantity (core/gather.hpp), then the forces.
      for (std::size_t c0 = 0; c0 < m; c0 += kGatherChunk) {
        const std::size_t mc = std::min(m, c0 + kGatherChunk) - c0;
        alignas(64) double gi[8 * kGatherChunk], gj[8 * kGatherChunk];
        // What a chunk kPrefetchPairs pairs later reads: its j records (the
        // i records follow the rows, the hardware sees them coming) and the
        // lines of the pair data (the pair records, histories and sliding
        // flags: with the grains' records, more streams than the hardware
        // prefetchers follow beyond the caches). Each window ends where the
        // next chunk's begins, so every line is asked for. Then the chunk's
        // records unpacked into arrays (i, j for the gathers; damping, shifts).
        for (std::size_t q = lo + c0 + kPrefetchPairs, qe = std::min(p_end, q + mc); q < qe; ++q) {
          __builtin_prefetch(hot + record_j(prec[q].js));
        }
        if (const std::size_t a = lo + c0 + kPrefetchPairs; a + kGatherChunk <= p_end) {
          for (std::size_t o = 0; o < kGatherChunk; o += 8) {  // 8-byte entries
            __builtin_prefetch(ft + a + o, 1);
          }
          for (std::size_t o = 0; o < kGatherChunk; o += 4) {  // 16-byte records
            __builtin_prefetch(prec + a + o);
          }
          __builtin_prefetch(sliding + a, 1);
        }
        alignas(64) std::uint32_t li[kGatherChunk], lj[kGatherChunk];
        alignas(64) double lc[kGatherChunk], lsx[kGatherChunk], lsy[kGatherChunk];
        for (std::size_t c = 0; c < mc; ++c) {
          const std::uint32_t js = qr[c0 + c].js;
          li[c] = qr[c0 + c].i;
          lj[c] = record_j(js);
          lc[c] = qr[c0 + c].damp;
          lsx[c] = record_shift_x(js);
          lsy[c] = record_shift_y(js);
        }
        gather_records8(&hot->sx, li, mc, gi, kGatherChunk);
        gather_records8(&hot->sx, lj, mc, gj, kGatherChunk);
        const double* __restrict isx = gi + kHotSx * kGatherChunk;
        const double* __restrict isy = gi + kHotSy * kGatherChunk;
        const double* __restrict iux = gi + kHotUx * kGatherChunk;
        const double* __restrict iuy = gi + kHotUy * kGatherChunk;
        const double* __restrict ivx = gi + kHotVpx * kGatherChunk;
        const double* __restrict ivy = gi + kHotVpy * kGatherChunk;
        const double* __restrict iom = gi + kHotOmega * kGatherChunk;
        const double* __restrict irad = gi + kHotRadius * kGatherChunk;
        const double* __restrict jsx = gj + kHotSx * kGatherChunk;
        const double* __restrict jsy = gj + kHotSy * kGatherChunk;
        const double* __restrict jux = gj + kHotUx * kGatherChunk;
        const double* __restrict juy = gj + kHotUy * kGatherChunk;
        const double* __restrict jvx = gj + kHotVpx * kGatherChunk;
        const double* __restrict jvy = gj + kHotVpy * kGatherChunk;
        const double* __restrict jom = gj + kHotOmega * kGatherChunk;
        const double* __restrict jrad = gj + kHotRadius * kGatherChunk;
#pragma GCC ivdep
        for (std::size_t c = 0; c < mc; ++c) {
          const std::size_t q = c0 + c;
          Vec2 r{l0 * (jsx[c] + lsx[c] - isx[c]), l1 * (jsy[c] + lsy[c] - isy[c])};
          if constexpr (Sheared) r.x += tilt * (jsy[c] + lsy[c] - isy[c]);
          const double ri = irad[c], rj = jrad[c];
          Vec2 dvh{jux[c] - iux[c] + dh0 * r.x, juy[c] - iuy[c] + dh1 * r.y};
          Vec2 dvp{jvx[c] - ivx[c] + dp0 * r.x, jvy[c] - ivy[c] + dp1 * r.y};
          if constexpr (Sheared) {
            dvh.x += dh01 * r.y;
            dvp.x += dp01 * r.y;
          }
          const PairForce f = listed_pair_force<Lever>(r, dot(r, r), ri, rj, dvh, dvp, iom[c],
                                                       jom[c], kn, kt, mu, lc[c], dt, qft[q]);
          const Vec2 tv = perp(f.n);
          const double fn = f.fn_el + f.fn_v;
          bfx[q] = fn * f.n.x + f.ft * tv.x;
          bfy[q] = fn * f.n.y + f.ft * tv.y;
          bti[q] = -f.li * f.ft;
          btj[q] = -f.lj * f.ft;
          brx[q] = r.x;
          bry[q] = r.y;
          qsl[q] = f.sliding;
          flags |= f.touching & (f.h > max_overlap * std::min(ri, rj)) ? kFlagOverlap : 0u;
        }
      }
      double sxx = 0.0, syy = 0.0, sxy = 0.0;
      // Grain i's sums of its row in registers (no j of the row is i: i < j),
      // from and back to memory where the row starts and ends.
      std::uint32_t row = qr[0].i;
      double ax = fx[row], ay = fy[row], at = tq[row];
      for (std::size_t q = 0; q < m; ++q) {
        const std::uint32_t i = qr[q].i, j = record_j(qr[q].js);
        const double fxj = bfx[q], fyj = bfy[q];
        if (i != row) {
          fx[row] = ax;
          fy[row] = ay;
          tq[row] = at;
          row = i;
          ax = fx[i];
          ay = fy[i];
          at = tq[i];
        }
        ax -= fxj;
        ay -= fyj;
        at += bti[q];
        if (j < g_end) {
          fx[j] += fxj;
          fy[j] += fyj;
          tq[j] += btj[q];
        } else {  // j belongs to a later domain
          cross[0] = fxj;
          cross[1] = fyj;
          cross[2] = btj[q];
          cross += 3;
        }
        sxx += fxj * brx[q];
        syy += fyj * bry[q];
        sxy += 0.5 * (fxj * bry[q] + fyj * brx[q]);
      }
      fx[row] = ax;
      fy[row] = ay;
      tq[row] = at;
      bs[3 * b] = sxx;
      bs[3 * b + 1] = syy;
      bs[3 * b + 2] = sxy;
      bflag[b] = flags;
    }
    if (fused) close_domain<Lever>(d, wall_candidates);
  }

  barrier_.wait(static_cast<unsigned>(nt));

  if (fused) return;
  // Forces from other domains' rows, then the closing kick.
  for (long dl; (dl = next_domain(kClosingPhase, t)) >= 0;) {
    close_domain<Lever>(static_cast<std::size_t>(dl), wall_candidates);
  }
}

// Domain d's forces from other domains' rows (in pair order), then the
// closing kick of its grains (blocks of kRowBlock grains never straddle two
// domains): once the pair forces of every domain before d are done (the only
// ones with pairs into d, i < j).
template <LeverArm Lever>
void System::close_domain(std::size_t d, bool wall_candidates) {
  double* __restrict fx = g_.fx.data();
  double* __restrict fy = g_.fy.data();
  double* __restrict tq = g_.torque.data();
  const double* __restrict cross_force = domains_.cross_force.data();
  for (std::uint32_t q = domains_.in_start[d]; q < domains_.in_start[d + 1]; ++q) {
    const std::uint32_t k = domains_.in_grain[q];
    const double* c = cross_force + 3 * domains_.in_slot[q];
    fx[k] += c[0];
    fy[k] += c[1];
    tq[k] += c[2];
  }
  const std::size_t g_begin = domains_.grain[d], g_end = domains_.grain[d + 1];
  for (std::size_t lo = g_begin; lo < g_end; lo += kRowBlock) {
    const std::size_t hi = std::min(g_end, lo + kRowBlock);
    if (cell_.walls) {
      const std::size_t b = lo / kRowBlock;
      wall_contacts<Lever>(lo, hi, block_wall_.data() + 4 * b, block_wall_flags_[b], wall_candidates);
    }
    Kinetic kin;
    for (std::size_t k = lo; k < hi; ++k) closing_kick(k, fx[k], fy[k], tq[k], kin);
    store_kinetic(static_cast<long>(lo / kRowBlock), kin);
  }
}

// Grain-wall contacts of grains [lo, hi) (contact.hpp, wall_force), added to
// their forces after all pair forces; the normal forces on each wall summed in
// grain order into wall_sum[0..3]. A grain within reach of a wall over the step
// goes through the kernel, touching or not (apart, it keeps only the viscous
// share of the contact boundary, as a pair apart does).
template <LeverArm Lever>
void System::wall_contacts(std::size_t lo, std::size_t hi, double* wall_sum, unsigned& flags,
                           bool candidates) {
  const double kn = contact_.kn, kt = contact_.kt, mu = contact_.wall_mu, dt = dt_;
  const double zeta2 = 2.0 * contact_.zeta;
  double f[4] = {0.0, 0.0, 0.0, 0.0};
  unsigned fl = 0;
  // The pairs (grain k, wall w) in grain order, then wall order: all of them,
  // or the block's candidates (the others out of reach: they add nothing, and
  // their wall_ft is 0 since they were last in reach).
  const std::size_t b = lo / kRowBlock;
  const std::size_t c_begin = candidates ? wall_cand_start_[b] : 0, c_end = candidates ? wall_cand_start_[b + 1] : 0;
  const std::size_t count = candidates ? c_end - c_begin : 4 * (hi - lo);
  for (std::size_t c = 0; c < count; ++c) {
    const std::uint32_t code = candidates ? wall_cand_[c_begin + c] : static_cast<std::uint32_t>(4 * lo + c);
    const std::size_t k = code / 4;
    const int w = static_cast<int>(code % 4);
    const double r = g_.radius()[k];
    const Wall& wl = cell_.wall[w];
    const double d = wall_distance(cell_, w, g_.sx()[k], g_.sy()[k]);
    double& ft = g_.wall_ft[w][k];
    // Far from the wall (the usual case): nothing, not even a velocity load.
    if (d > r + 0.5 * dt * (std::abs(g_.vpx()[k]) + std::abs(g_.vpy()[k]) + std::abs(wl.vpred))) {
      ft = 0.0;
      continue;
    }
    const Vec2 nw = wall_normal(w);
    const Vec2 dvh = relative_to_wall(w, {g_.ux()[k], g_.uy()[k]}, wl.velocity);
    const Vec2 dvp = relative_to_wall(w, {g_.vpx()[k], g_.vpy()[k]}, wl.vpred);
    const double visc = zeta2 * std::sqrt(kn * disk_mass(r));
    const PairForce pf =
        wall_force<Lever, true>(nw, d, r, dvh, dvp, g_.omega()[k], kn, kt, mu, visc, dt, ft);
    const double fn = pf.fn_el + pf.fn_v;
    const Vec2 force = fn * nw + pf.ft * perp(nw);
    g_.torque[k] -= pf.lj * pf.ft;
    if (pf.h > integ_.max_overlap * r) fl |= kFlagOverlap;
    g_.fx[k] += force.x;
    g_.fy[k] += force.y;
    f[w] += fn;
  }
#if defined(GRAINS_HEAVY_CHECKS)
  // Every pair left out is out of the kernel's reach.
  for (std::size_t k = lo; candidates && k < hi; ++k) {
    for (int w = 0; w < 4; ++w) {
      const std::uint32_t code = static_cast<std::uint32_t>(4 * k + static_cast<std::size_t>(w));
      if (std::binary_search(wall_cand_.begin() + c_begin, wall_cand_.begin() + c_end, code)) continue;
      const double d = wall_distance(cell_, w, g_.sx()[k], g_.sy()[k]);
      GRAINS_ASSERT(d > g_.radius()[k] + 0.5 * dt * (std::abs(g_.vpx()[k]) + std::abs(g_.vpy()[k]) +
                                                   std::abs(cell_.wall[w].vpred)));
      GRAINS_ASSERT(g_.wall_ft[w][k] == 0.0);
    }
  }
#endif
  for (int w = 0; w < 4; ++w) wall_sum[w] = f[w];
  flags = fl;
}

void System::scan_wall_candidates() {
  const std::size_t n = g_.size(), blocks = (n + kRowBlock - 1) / kRowBlock;
  wall_cand_.clear();
  wall_cand_start_.assign(blocks + 1, 0);
  const double skin = integ_.skin;
  for (std::size_t b = 0; b < blocks; ++b) {
    for (std::size_t k = b * kRowBlock; k < std::min(n, (b + 1) * kRowBlock); ++k) {
      for (int w = 0; w < 4; ++w) {
        if (wall_distance(cell_, w, g_.sx()[k], g_.sy()[k]) <= g_.radius()[k] + skin) {
          wall_cand_.push_back(static_cast<std::uint32_t>(4 * k + static_cast<std::size_t>(w)));
        }
      }
    }
    wall_cand_start_[b + 1] = static_cast<std::uint32_t>(wall_cand_.size());
  }
  for (int w = 0; w < 4; ++w) wall_cand_position_[w] = cell_.wall[w].position;
  wall_cand_valid_ = true;
}

// A pair left out at the scan was farther than R + skin apart; since then the
// grain has moved by at most max_disp (the drift bound since the neighbour
// build, which is the scan) and the wall by |position - position at the
// scan|; the kernel takes a pair within R + dt/2 (|v_x| + |v_y| + |v_wall|)
// (predicted velocities: bounded here by twice the half-step maximum umax).
bool System::wall_candidates_hold(double max_disp, double umax) const {
  if (!wall_cand_valid_) return false;
  double reach = 0.0;
  for (int w = 0; w < 4; ++w) {
    const Wall& wl = cell_.wall[w];
    reach = std::max(reach, std::abs(wl.position - wall_cand_position_[w]) + dt_ * (2.0 * umax + std::abs(wl.vpred)));
  }
  return max_disp + reach < integ_.skin;
}

// Contact stress and flags from the block sums, in block order (serial).
void System::sum_contact_stress() {
  double sxx = 0.0, syy = 0.0, sxy = 0.0;
  unsigned flags = 0;
  for (std::size_t b = 0; b < block_flags_.size(); ++b) {
    sxx += block_stress_[3 * b];
    syy += block_stress_[3 * b + 1];
    sxy += block_stress_[3 * b + 2];
    flags |= block_flags_[b];
  }
  const double inv_a = 1.0 / cell_.area();
  contact_stress_ = {sxx * inv_a, syy * inv_a, sxy * inv_a};
  flags_ |= flags;
}

// Stage 4 (inside the force stage): u += dt/2 F/m, omega += dt/2 T/I for grain k
// once its force is complete, and its share of the kinetic stress sum m u_a u_b.
inline void System::closing_kick(std::size_t k, double fx, double fy, double tq, Kinetic& kin) {
  const double hdt = 0.5 * dt_;
  GrainHot& g = g_.hot[k];
  const double ux = g.ux + hdt * fx * g_.inv_mass[k];
  const double uy = g.uy + hdt * fy * g_.inv_mass[k];
  g.ux = ux;
  g.uy = uy;
  g.omega += hdt * tq * g_.inv_inertia[k];
  const double m = disk_mass(g.radius);
  kin.xx += m * ux * ux;
  kin.yy += m * uy * uy;
  kin.xy += m * ux * uy;
  kin.probe += g.omega;  // NaN or inf anywhere propagates into the sums
}

inline void System::store_kinetic(long b, const Kinetic& kin) {
  double* bk = block_kinetic_.data() + 4 * b;
  bk[0] = kin.xx;
  bk[1] = kin.yy;
  bk[2] = kin.xy;
  bk[3] = kin.probe;
}

// Total stress = contact + kinetic part, from the block sums of kick().
void System::kinetic_stress() {
  double kxx = 0.0, kyy = 0.0, kxy = 0.0, check = 0.0;
  for (std::size_t b = 0; b < block_kinetic_.size() / 4; ++b) {
    kxx += block_kinetic_[4 * b];
    kyy += block_kinetic_[4 * b + 1];
    kxy += block_kinetic_[4 * b + 2];
    check += block_kinetic_[4 * b + 3];
  }
  if (!std::isfinite(kxx + kyy + kxy + check + contact_stress_.xx + contact_stress_.yy)) {
    flags_ |= kFlagNonFinite;
  }
  const double inv_a = 1.0 / cell_.area();
  stress_ = {contact_stress_.xx + kxx * inv_a, contact_stress_.yy + kyy * inv_a,
             contact_stress_.xy + kxy * inv_a};
}

// Stage 5: M_cell L'' = (sigma^int - sigma^ext) A / L for stress-controlled sides.
void System::integrate_cell(bool second_half_kick) {
  if (cell_.walls) integrate_walls(second_half_kick);
  const double sig[2] = {stress_.xx, stress_.yy};
  for (int a = 0; a < 2; ++a) {
    if (cell_.control[a] == AxisControl::stress) {
      const double face = cell_.area() / cell_.length[a];
      cell_.acceleration[a] = (sig[a] - cell_.target_stress[a]) * face / cell_.mass;
      if (second_half_kick) cell_.velocity[a] += 0.5 * dt_ * cell_.acceleration[a];
    } else {
      cell_.acceleration[a] = 0.0;
    }
    if (!std::isfinite(cell_.length[a] + cell_.velocity[a])) flags_ |= kFlagNonFinite;
  }
  // The tilt: the top face (length L_1 = A / L_2) pushed along x by sigma_12.
  if (cell_.tilt_control == AxisControl::stress && !cell_.walls) {
    const double face = cell_.area() / cell_.length[1];
    cell_.tilt_acceleration = (stress_.xy - cell_.target_shear) * face / cell_.mass;
    if (second_half_kick) cell_.tilt_velocity += 0.5 * dt_ * cell_.tilt_acceleration;
  } else {
    cell_.tilt_acceleration = 0.0;
  }
  if (!std::isfinite(cell_.tilt + cell_.tilt_velocity)) flags_ |= kFlagNonFinite;
}

// Walls: M x'' = sign (target * face - force) for stress-controlled walls (sign
// turns the inward push into the axis direction); a wall that leaves its
// container (within a neighbour cutoff of the edge) raises kFlagWallOutside.
void System::integrate_walls(bool second_half_kick) {
  double f[4] = {0.0, 0.0, 0.0, 0.0};
  for (std::size_t b = 0; b < block_wall_.size() / 4; ++b) {
    for (int w = 0; w < 4; ++w) f[w] += block_wall_[4 * b + w];
    flags_ |= block_wall_flags_[b];
  }
  const double cut = 2.0 * rmax_ + integ_.skin;
  for (int w = 0; w < 4; ++w) {
    Wall& wl = cell_.wall[w];
    wl.force = f[w];
    if (wl.control == AxisControl::stress) {
      const double face = cell_.box(1 - wall_axis(w));
      wl.acceleration = wall_sign(w) * (wl.target_stress * face - wl.force) / wl.mass;
      if (second_half_kick) wl.velocity += 0.5 * dt_ * wl.acceleration;
    } else {
      wl.acceleration = 0.0;
    }
    const double edge = cell_.length[wall_axis(w)];
    if (!(wl.position > cut && wl.position < edge - cut)) flags_ |= kFlagWallOutside;
    if (!std::isfinite(wl.position + wl.velocity + wl.force)) flags_ |= kFlagNonFinite;
  }
  if (!(cell_.box(0) > 2.0 * rmax_ && cell_.box(1) > 2.0 * rmax_)) flags_ |= kFlagCellTooSmall;
}

bool System::needs_rebuild(double max_disp) const {
  if (pairs_.start.size() != g_.size() + 1) return true;
  double lambda = 1.0;
  if (cell_.tilt == 0.0 && build_tilt_ == 0.0) {
    for (int a = 0; a < 2; ++a) lambda = std::max(lambda, build_length_[a] / cell_.length[a]);
  } else {
    // Pairs move affinely by F = h h_build^-1 since the build: a separation
    // shrinks by at most F's smallest singular value.
    const double f00 = cell_.length[0] / build_length_[0];
    const double f11 = cell_.length[1] / build_length_[1];
    const double f01 = (cell_.tilt - f00 * build_tilt_) / build_length_[1];
    const double frob = f00 * f00 + f01 * f01 + f11 * f11, det = f00 * f11;
    const double smin2 = 0.5 * (frob - std::sqrt(std::max(0.0, frob * frob - 4.0 * det * det)));
    lambda = std::max(1.0, 1.0 / std::sqrt(smin2));
  }
  // A pair out of the list at the build may now touch only if this bound is violated
  // (grains moved by at most max_disp each, plus the affine shrink of the cell).
  return (lambda - 1.0) * 2.0 * rmax_ + 2.0 * lambda * max_disp > integ_.skin;
}

}  // namespace grains
