// The simulation: grains, periodic cell, Verlet list, contact law, integrator.
//
// One time step (step()) is this fixed sequence of stages (velocity Verlet,
// docs/model.md §4):
//   1. kick_drift     u += dt/2 F/m, omega += dt/2 T/I; L' += dt/2 L''; s += dt u/L;
//                     L += dt L'; predicted velocities for the damping (contact.hpp)
//   2. neighbors      rebuild the Verlet list when the skin criterion (with the
//                     affine motion of the cell) says so
//   3. forces         contact law on every listed pair, by force domains; each
//                     grain sums its pair forces in a fixed order
//   4. kick           u += dt/2 F/m, omega += dt/2 T/I; kinetic stress (fused into
//                     the force stage: done for each grain as soon as its force is
//                     complete)
//   5. cell           Love-Weber stress, L'' of stress-controlled sides, L' += dt/2 L''
// Protocols act between steps (setting cell controls, external forces, mu).
#pragma once
#include <atomic>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "grains/core/spin_barrier.hpp"
#include "grains/params.hpp"
#include "grains/sample.hpp"
#include "grains/state.hpp"

namespace grains {

// Flags raised by the hot loops (never exceptions); checked by drivers.
enum StepFlag : unsigned {
  kFlagNonFinite = 1u,     // a force, velocity or cell length is NaN or infinite
  kFlagOverlap = 2u,       // an overlap exceeded max_overlap of the smaller radius
  kFlagCellTooSmall = 4u,  // a side shrank below twice the neighbour cutoff
  kFlagWallOutside = 8u,   // a wall came within a neighbour cutoff of its container's edge
};

// Total (elastic + viscous + kinetic) Love-Weber stress, compression positive.
struct StressTensor {
  double xx = 0.0, yy = 0.0, xy = 0.0;
};

// The complete internal state of a System, in its internal grain order, for
// restarts that continue bit for bit (System(const EngineState&, ...)). Plain
// data; io/checkpoint writes it to HDF5.
struct EngineState {
  Grains grains;  // arrays of role derived (Grains::for_each_array) are recomputed
  Cell cell;
  PairList pairs;  // start, i, j, shift_x, shift_y, ft, sliding
  double time = 0.0, dt = 0.0, mu = 0.0;
  std::uint64_t steps = 0, rebuilds = 0;
  unsigned flags = 0;
  bool force_rebuild = false;
  double max_disp = 0.0;
  double drift_bound[2] = {0.0, 0.0}, build_length[2] = {1.0, 1.0};
  double vpred_cell[2] = {0.0, 0.0}, mid_length[2] = {1.0, 1.0};
  double build_tilt = 0.0, vpred_tilt = 0.0, mid_tilt = 0.0;
  StressTensor stress, contact_stress;
};

class System {
 public:
  // Fixed block sizes of the partial sums: they fix the summation order.
  static constexpr std::size_t kRowBlock = 64;     // grains per kinetic-stress sum
  static constexpr std::size_t kPairBlock = 256;   // pairs per contact-stress sum
  static constexpr std::size_t kGatherChunk = 64;  // pairs per transposed gather (evaluate_forces)
  // The pair loop asks for the j records and the pair arrays this many pairs
  // ahead (the next chunk): beyond the caches a j record is first touched in
  // the step by the pair loop. One chunk ahead is the fastest at 10^6 disks on
  // the Zen 5 VM (docs/performance.md, "How far ahead to ask"): 128 and more
  // lose, by up to 9% at 256 and 512.
  static constexpr std::size_t kPrefetchPairs = kGatherChunk;
  // The kick asks for its arrays' lines this many grains ahead (four lines).
  static constexpr std::size_t kKickPrefetch = 32;
  // Force-stage domains: a power of two, about one per integration.domain_grains
  // grains, at most kMaxDomains.
  static constexpr std::size_t kMaxDomains = 256;
  // Beyond kMinRowDomains domains, each spans at least kDomainRows rows of bins.
  static constexpr std::size_t kDomainRows = 4;
  static constexpr std::size_t kMinRowDomains = 16;

  // Takes the sample and the parameters; dt is resolved from dt_factor if 0.
  System(const SampleState& sample, const ContactParams& contact,
         const IntegrationParams& integration);
  // The same, releasing each of the sample's arrays once it is copied in (a
  // sample of 10^6 disks is 56-83 B/disk beside the engine being built).
  System(SampleState&& sample, const ContactParams& contact, const IntegrationParams& integration);

  // Continues from a saved state exactly as the saved System would have; the
  // parameters must be those it ran with (mu comes from the state).
  System(const EngineState& state, const ContactParams& contact,
         const IntegrationParams& integration);
  // The same, taking the state's arrays instead of copying them (a resumed
  // run of 10^6 disks held a second engine's 273 B/disk: the checkpoint's).
  System(EngineState&& state, const ContactParams& contact, const IntegrationParams& integration);
  EngineState save() const;
  // save() without the per-grain and per-pair arrays (grains and pairs left
  // empty): with grains() and pairs(), what a checkpoint writes, uncopied.
  EngineState save_scalars() const;
  // Back to a saved state of this system (same contact law and integration):
  // the state as System(state, ...) would start from it.
  void restore(const EngineState& state);

  void step();
  // nsteps steps, or fewer: it stops after the first step that raises a flag
  // (flags() was 0 before it) and returns the number of steps made. The same
  // bits as as many step() calls; on several threads one parallel region
  // spans all the steps (no fork and join per step).
  std::uint64_t run(std::uint64_t nsteps);

  // Accessors. Mutating the state directly is allowed between steps; call
  // invalidate_neighbors() after moving grains by hand.
  const Grains& grains() const { return g_; }
  Grains& grains() { return g_; }
  const Cell& cell() const { return cell_; }
  Cell& cell() { return cell_; }
  const PairList& pairs() const { return pairs_; }
  // The pair loop's record of listed pair p (PairRecord), and its damping coefficient.
  const PairRecord& pair_record(std::size_t p) const { return pair_rec_[p]; }
  double pair_damping(std::size_t p) const { return pair_rec_[p].damp; }
  const ContactParams& contact() const { return contact_; }
  const IntegrationParams& integration() const { return integ_; }
  double dt() const { return dt_; }
  double time() const { return time_; }
  std::uint64_t steps() const { return steps_; }
  std::uint64_t rebuilds() const { return rebuilds_; }
  int threads() const { return threads_; }
  std::size_t force_domains() const { return domains_.count(); }
  unsigned flags() const { return flags_; }
  // Total Love-Weber stress of the last force evaluation (drives the cell).
  const StressTensor& stress() const { return stress_; }

  // Change the friction coefficient (e.g. mu_prep -> mu): tangential forces above the
  // new Coulomb bound are clipped at the next step.
  void set_mu(double mu);
  // Damping coefficients depend on zeta and K_N: recomputed at the next rebuild.
  void set_contact(const ContactParams& c);
  // Change the normal damping (e.g. the preparation's zeta -> the test's): the
  // listed pairs' coefficients are recomputed at once, the list is kept (no
  // rebuild, so nothing else of the step changes).
  void set_zeta(double zeta);
  void invalidate_neighbors() { force_rebuild_ = true; }
  // Replaces the tangential force of every listed pair (ft.size() == pairs().size()),
  // e.g. after a static increment; the list is kept.
  void set_pair_forces(const std::vector<double>& ft);
  // Evaluates forces and stress for the current positions without moving anything
  // (after construction or after a by-hand change); keeps the contact history.
  void compute_forces();

  // What the System holds, container by container (bytes of their
  // capacity): the per-grain arrays by name, the pair list's arrays
  // ("pairs.j", ...), the neighbour search's and re-sort's buffers, the force
  // domains. For memory accounting (grains bench, docs/performance.md).
  struct MemoryUse {
    std::string name;
    std::size_t bytes = 0;
  };
  std::vector<MemoryUse> memory_use() const;

  // Grain index (after internal re-sorting) of stable id k.
  std::vector<std::uint32_t> index_of_id() const;
  // Plain-data copy in stable-id order, with contact histories.
  SampleState export_state() const;
  // The same piece by piece, for writers of a large state that hold one
  // array at a time (a snapshot of 10^6 disks: docs/performance.md):
  // export_header() is export_state() without its per-grain arrays (x ...
  // wall_ft empty): the cell, walls, time, steps and the contacts;
  // export_field(f, out) writes field f in stable-id order into out, of
  // values_per_grain(f) n entries (fx, fy: the net force, F of the last
  // step); exported_position(k) is export_state()'s (x, y) of grain index k.
  SampleState export_header() const;
  void export_field(GrainField f, std::span<double> out) const;
  Vec2 exported_position(std::size_t k) const;

  // Real branch vector r_ij = r_j - r_i of listed pair p (row i): h (s_j +
  // shift - s_i) (with a zero tilt, its term adds +-0: the rectangle's bits).
  Vec2 branch(std::uint32_t i, std::size_t p) const {
    const double dsy = g_.sy()[pairs_.j[p]] + pairs_.shift_y[p] - g_.sy()[i];
    return {cell_.length[0] * (g_.sx()[pairs_.j[p]] + pairs_.shift_x[p] - g_.sx()[i]) + cell_.tilt * dsy,
            cell_.length[1] * dsy};
  }
  // Whether listed pair p (row i) is a contact: |r_ij| < R_i + R_j.
  bool touching(std::uint32_t i, std::size_t p) const {
    const Vec2 r = branch(i, p);
    const double rs = g_.radius()[i] + g_.radius()[pairs_.j[p]];
    return dot(r, r) < rs * rs;
  }
  // The affine velocity gradient G = h' h^-1 of the cell (xx, xy, yy; yx = 0).
  struct Gradient {
    double xx = 0.0, xy = 0.0, yy = 0.0;
  };
  Gradient velocity_gradient() const;
  // The remap of a sheared cell (docs/model.md §5a): while |T| > remap_tilt
  // L_1 (IntegrationParams) the tilt moves by L_1 towards 0 (the same lattice
  // of images: a_2 -> a_2 -+ a_1) and every s_x by +- s_y (the same real
  // positions); the list is rebuilt at the next step, the histories carried
  // by pair. Called by every step (and compute_forces) first; true if it
  // remapped.
  bool remap();

 private:
  struct Carry {  // tangential history carried across a rebuild
    std::uint32_t i, j;
    double ft;
  };
  // Pair order (i, then j) of carried histories and exported contacts.
  // The constructors' body; a non-const sample has its arrays released as
  // they are copied.
  template <class Sample>
  void build_from(Sample& sample);
  // The state constructors' body: the scalars of st (its arrays are moved or copied).
  void restore_from(const EngineState& st);
  static bool by_pair(const Carry& l, const Carry& r) { return l.i != r.i ? l.i < r.i : l.j < r.j; }
  void kick_drift_cell();
  void kick_drift();
  template <bool Sheared>
  void kick_drift_impl();
  void sum_contact_stress();
  bool needs_rebuild(double max_disp) const;
  bool needs_rebuild() const { return needs_rebuild(max_disp_); }
  struct Drift {
    double bound[2] = {0.0, 0.0}, max_disp = 0.0;
    double umax = 0.0;  // the largest half-step speed of the kick
  };
  Drift drift_after_kick() const;
  void commit(const Drift& dr);
  // The three parts of a step: serial opening (force buffers rotated, cell
  // kick and drift), the grains' part (inside a parallel region, every thread),
  // serial closing (stress sums, cell).
  void open_step();
  void grain_step(Drift& drift, bool& rebuilt);
  void close_step(const Drift& drift, bool rebuilt);
  void rebuild_neighbors();
  struct BinGrid {
    int nbx = 0, nby = 0;    // bins along s_x, s_y (rows: nby)
    bool too_small = false;  // a side shorter than two cutoffs
    bool binned() const { return nbx >= 3 && nby >= 3; }
  };
  BinGrid bin_grid(double l0, double l1, double tilt) const;
#if defined(GRAINS_HEAVY_CHECKS)
  void check_list_against_brute_force() const;
#endif
  void sort_grains(const std::vector<std::uint32_t>& order);
  // wall_candidates: the grain-wall pairs of the last scan stand for all
  // (wall_candidates_hold); false: every grain against every wall.
  void evaluate_forces(bool wall_candidates = false);
  template <LeverArm Lever, bool Sheared>
  void evaluate_forces_impl(bool wall_candidates);
  template <LeverArm Lever>
  void close_domain(std::size_t d, bool wall_candidates);
  void build_domains();
  void derive_pair_data();  // pair records, domains and block arrays from the pair list
  void set_pair_records();  // pair_rec_ from the list and the masses
  void set_mass_properties();  // inverse masses and inertias, and the largest radius
  struct Kinetic {  // partial sums of m u_a u_b of a block of grains
    double xx = 0.0, yy = 0.0, xy = 0.0, probe = 0.0;
  };
  void closing_kick(std::size_t k, double fx, double fy, double tq, Kinetic& kin);
  void store_kinetic(long block, const Kinetic& kin);
  void kinetic_stress();
  void integrate_cell(bool second_half_kick);
  void integrate_walls(bool second_half_kick);
  template <LeverArm Lever>
  void wall_contacts(std::size_t lo, std::size_t hi, double* wall_sum, unsigned& flags, bool candidates);
  // The grain-wall pairs within R + skin of each other (walls only), by row
  // block, scanned at each rebuild of the neighbour list; they stand for all
  // pairs while no pair outside them can have come within reach of the kernel
  // (wall_candidates_hold: the grains' drift since the scan, the walls', and
  // a step's motion, below the skin). The same forces bit for bit: a pair out
  // of reach adds nothing.
  void scan_wall_candidates();
  bool wall_candidates_hold(double max_disp, double umax) const;

  Grains g_;
  Cell cell_;
  PairList pairs_;
  StaggeredVector<PairRecord> pair_rec_;  // per listed pair, from pairs_ (set_pair_records)
  ContactParams contact_;
  IntegrationParams integ_;
  double dt_ = 0.0;
  double time_ = 0.0;
  std::uint64_t steps_ = 0;
  std::uint64_t rebuilds_ = 0;
  int threads_ = 1;
  unsigned flags_ = 0;
  bool force_rebuild_ = true;
  double max_disp_ = 0.0;        // bound of every |L (s - s_build)| since the last build
  double drift_bound_[2] = {0.0, 0.0};  // bound of every |s_a - s_a,build|
  double build_length_[2] = {1.0, 1.0};
  double rmax_ = 0.0;
  double vpred_cell_[2] = {0.0, 0.0};  // predicted L' at the force evaluation
  double mid_length_[2] = {1.0, 1.0};  // L at the half step (drift of s)
  double build_tilt_ = 0.0;            // T at the last build
  double vpred_tilt_ = 0.0;            // predicted T'
  double mid_tilt_ = 0.0;              // T at the half step
  StressTensor stress_;                // contact + kinetic
  StressTensor contact_stress_;        // contacts only (elastic + viscous)
  std::vector<double> block_stress_;   // per row-block partial sums (xx, yy, xy)
  std::vector<unsigned> block_flags_;
  std::vector<double> block_umax_;  // per force domain, from kick_drift
  std::vector<double> block_kinetic_;  // per row block (xx, yy, xy, finiteness probe)
  std::vector<std::uint32_t> wall_cand_;        // 4 k + w, by row block, sorted
  std::vector<std::uint32_t> wall_cand_start_;  // block b: [start[b], start[b + 1])
  bool wall_cand_valid_ = false;
  double wall_cand_position_[4] = {0.0, 0.0, 0.0, 0.0};  // the walls at the scan
  std::vector<double> block_wall_;     // per row block: normal force on each wall
  std::vector<unsigned> block_wall_flags_;
  std::vector<Carry> carry_;
  // Domains of the force stage (see evaluate_forces in system.cpp), set at rebuild.
  struct Domains {
    std::vector<std::uint32_t> grain;  // domain d holds grains [grain[d], grain[d+1])
    std::vector<std::uint32_t> block;  // first stress block of each domain
    std::vector<std::uint32_t> cross;  // first cross slot of the pairs of d's rows
    // Cross pairs arriving at d: target grain and slot, in pair order.
    std::vector<std::uint32_t> in_start, in_grain, in_slot;
    std::vector<double> cross_force;  // per cross slot (fx, fy, torque on j)
    std::size_t count() const { return grain.empty() ? 0 : grain.size() - 1; }
  };
  Domains domains_;
  // Work claims of the three phases of the step (pair forces, closing,
  // kick): slot t holds the domains [front, back) still to do of thread t's
  // share as front << 32 | back, one cache line each; thread t takes its own
  // from the front, then the others' from the back (system.cpp, next_domain).
  struct alignas(64) Claim {
    std::atomic<std::uint64_t> v{0};
    Claim() = default;
    Claim(const Claim& o) : v(o.v.load(std::memory_order_relaxed)) {}
    Claim& operator=(const Claim& o) {
      v.store(o.v.load(std::memory_order_relaxed), std::memory_order_relaxed);
      return *this;
    }
  };
  enum Phase : std::size_t { kPairPhase, kClosingPhase, kKickPhase, kPhases };
  std::vector<Claim> claims_;  // kPhases * threads_ slots, phase by phase
  SpinBarrier barrier_;
  void reset_claims();
  long next_domain(Phase phase, std::size_t t);
  // Reused buffers of the rebuild (no allocation once warm) and of the
  // re-sort (allocated for each sort, given back after it).
  struct Candidate {  // a pair of the row being built
    std::uint32_t j;
    std::int8_t sx, sy;
  };
  std::vector<Candidate> candidates_;
  std::vector<std::uint32_t> bin_of_, bin_start_, bin_members_, row_buf_;
  std::vector<std::uint32_t> sort_order_, sort_inv_;
  StaggeredVector<std::uint32_t> sort_itmp_;
  StaggeredVector<double> sort_tmp_;
};

// T_c = 2 pi sqrt(m_min / (2 K_N)): contact period of the two lightest grains.
double contact_period(double kn, double min_mass);

}  // namespace grains
