// One static load increment with consistent contact statuses; see increment.hpp.
// GCC 12 reports maybe-uninitialized inside Eigen's AVX-512 kernels with
// -march=native (a false positive in the library's code, not ours).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include "grains/static/increment.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include <Eigen/LU>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseLU>
#include <Eigen/Eigenvalues>

#include "grains/analysis.hpp"
#include "grains/core/random.hpp"
#include "grains/state.hpp"

namespace grains {
namespace {

// Grains that carry force (not rattlers), from the network's contacts.
// A contact counts if its normal force is at least kWeak times the mean: a
// grain held only by weaker ones (a rattler an increment has just caught, a
// contact that has just closed) would otherwise bring zero-stiffness modes
// into the solve (rolling chains of force-free grains) that are no
// instability of the force-carrying network.
constexpr double kWeak = 1e-6;

std::vector<std::uint8_t> rattlers_of(const StaticNetwork& net) {
  double mean_h = 0.0;
  for (const StaticContact& c : net.contacts) mean_h += c.ri + c.rj - std::sqrt(dot(c.r0, c.r0));
  mean_h /= static_cast<double>(std::max<std::size_t>(1, net.contacts.size()));
  std::vector<std::uint32_t> ci, cj;
  for (const StaticContact& c : net.contacts) {
    if (c.ri + c.rj - std::sqrt(dot(c.r0, c.r0)) < kWeak * mean_h) continue;
    ci.push_back(c.i);
    cj.push_back(c.j);
  }
  if (!net.walls) return find_rattlers(net.grains, ci, cj);
  std::vector<std::uint32_t> wall_degree(net.grains, 0);
  for (const StaticWallContact& c : net.wall_contacts) {
    if (c.r - c.d0 >= kWeak * mean_h) ++wall_degree[c.k];
  }
  return find_rattlers(net.grains, ci, cj, &wall_degree);
}

}  // namespace

Reduced reduced(const StaticNetwork& net) {
  Reduced red;
  const std::size_t dim = net.dofs();
  red.keep.assign(dim, -1);
  // Every grain keeps its unknowns (a rattler's are decoupled: a diagonal
  // entry, a zero right-hand side), so that the layout of the system changes
  // only with the pinned grain; the first grain that is not a rattler is.
  // (With walls, the held walls fix the translation: no grain is pinned.)
  std::size_t pinned = net.grains;
  for (std::size_t k = 0; k < net.grains && pinned == net.grains && !net.walls; ++k) {
    if ((net.rattler.empty() || !net.rattler[k]) && !net.is_held(3 * k)) pinned = k;
  }
  red.pinned = pinned;
  Eigen::Index m = 0;
  for (std::size_t k = 0; k < net.grains; ++k) {
    for (int a = 0; a < 3; ++a) {
      if (k == pinned && a < 2) continue;  // the pinned grain keeps its rotation
      red.keep[3 * k + a] = m++;
    }
  }
  red.mg = m;
  for (std::size_t d = 3 * net.grains; d < dim; ++d) red.keep[d] = m++;
  red.m = m;
  const Eigen::SparseMatrix<double> J = force_jacobian(net);
  // J's columns and rows filtered in place (keep is increasing, so each
  // column stays sorted), held columns and rows left out; rattlers and held
  // unknowns get a decoupled row (a diagonal entry, a zero right-hand side:
  // load_vector), added to what J has there.
  std::vector<int> outer(static_cast<std::size_t>(m) + 1, 0), inner;
  std::vector<double> value;
  inner.reserve(static_cast<std::size_t>(J.nonZeros()) + 3 * net.grains);
  value.reserve(inner.capacity());
  for (Eigen::Index col = 0; col < J.outerSize(); ++col) {
    const Eigen::Index c = red.keep[col];
    if (c < 0) continue;
    const std::size_t d = static_cast<std::size_t>(col);
    const bool held = net.is_held(d);
    const bool decoupled =
        d < 3 * net.grains && (held || (!net.rattler.empty() && net.rattler[d / 3]));
    bool diagonal_done = !decoupled;
    const auto put_diagonal = [&] {
      inner.push_back(static_cast<int>(c));
      value.push_back(-net.kn);
      diagonal_done = true;
    };
    if (!held) {
      for (Eigen::SparseMatrix<double>::InnerIterator e(J, col); e; ++e) {
        const Eigen::Index r = red.keep[e.row()];
        if (r < 0 || net.is_held(static_cast<std::size_t>(e.row()))) continue;
        if (!diagonal_done && r > c) put_diagonal();
        if (!diagonal_done && r == c) {
          inner.push_back(static_cast<int>(r));
          value.push_back(e.value() + -net.kn);
          diagonal_done = true;
          continue;
        }
        inner.push_back(static_cast<int>(r));
        value.push_back(e.value());
      }
    }
    if (!diagonal_done) put_diagonal();
    outer[static_cast<std::size_t>(c) + 1] = static_cast<int>(inner.size());
  }
  red.K = Eigen::Map<const Eigen::SparseMatrix<double>>(m, m, static_cast<Eigen::Index>(inner.size()),
                                                        outer.data(), inner.data(), value.data());
  return red;
}

void remove_rattlers(StaticNetwork& net) {
  net.rattler = rattlers_of(net);
  const std::vector<std::uint8_t>& rattler = net.rattler;
  std::erase_if(net.contacts, [&](const StaticContact& c) { return rattler[c.i] || rattler[c.j]; });
  std::erase_if(net.wall_contacts, [&](const StaticWallContact& c) { return rattler[c.k] != 0; });
}

namespace {

// The Coulomb checks of one contact (pair or wall) after a solve, from its
// elastic trial force at the end of the increment, F_T,ref − K_T slip (F_T,ref
// the state's force, on its cone if it slid there), and its cone mu F_N:
//   elastic whose trial leaves the cone -> sliding, with the trial's sign
//     (with events: where on the way it reaches the cone, unless at once);
//   sliding while the trial stays beyond the cone on its side,
//     s (F_T,ref − K_T slip) >= mu F_N: for a contact that slid at the state,
//     that the plastic slip (the slip less its elastic part −s mu dF_N / K_T)
//     goes on in the direction F_T resists. It is the complement of the
//     elastic check (with a band of 1e-9 mu F_N where both hold), so the two
//     cannot send a contact back and forth.
enum class Coulomb { keep, to_sliding, to_elastic, event };
struct CoulombCheck {
  Coulomb outcome = Coulomb::keep;
  double fraction = 1.0;  // event: where on the way
  double sign = 1.0;      // to_sliding: the sign of F_T
};
CoulombCheck coulomb_check(bool sliding, double ft0, double ft_ref, double slip, double mu,
                           double kn, double kt, double h0, double h, double rs, bool events,
                           double immediate, double near_length) {
  CoulombCheck r;
  const double fn = kn * h, fn0 = kn * h0;
  const double trial = ft_ref - kt * slip;
  if (!sliding) {
    if (!(std::abs(trial) > mu * fn * (1.0 + 1e-9))) return r;
    r.sign = trial < 0.0 ? -1.0 : 1.0;
    if (events) {
      // Where on the way |F_T,ref − a K_T slip| = mu (F_N0 + a dF_N). (a rounds
      // to 1 or beyond only for a crossing at the very end: then the whole step
      // is taken and the next starts on the cone; switching it now would charge
      // the step with mu F_N0 − F_T0 that was never there.)
      const double a = (ft_ref - r.sign * mu * fn0) / (kt * slip + r.sign * mu * (fn - fn0));
      const bool near = r.sign * ft_ref >= mu * kn * (h0 - near_length * rs);
      if (!near && (a > immediate || !(a == a))) {
        r.outcome = Coulomb::event;
        r.fraction = std::min(a, 1.0);
        return r;
      }
    }
    r.outcome = Coulomb::to_sliding;
    return r;
  }
  // (Without friction a sliding contact stays so: its cone is F_T = 0.)
  const double s = ft0 < 0.0 ? -1.0 : 1.0;
  if (mu > 0.0 && s * trial < mu * fn * (1.0 - 1e-9)) r.outcome = Coulomb::to_elastic;
  return r;
}

// Local modes held in one increment, at most.
constexpr int kMaxHolds = 64;

// Status changes this early in the increment count as at its start ...
constexpr double kImmediate = 1e-9;
// ... and so do those within rounding of the lengths (a gap or an overlap
// below 1e-12 (R_i + R_j), a tangential force that close to the cone): the
// fraction just past it could not move the geometry across it.
constexpr double kNear = 1e-12;

// A contact whose status has changed and changed back is left in the status
// it has then: its two statuses contradict each other (the network's
// stiffness against its slip or its opening is negative), typically at a
// weak contact. The state reached keeps the difference (a tangential force
// the System projects onto the cone, a small overlap or gap) as an
// imbalance, which the caller measures against the equilibrium criterion.
// Keys: a pair's index in the pair list, or wall_key.
class StatusFlips {
 public:
  explicit StatusFlips(std::size_t& frozen) : frozen_(frozen) {}
  bool frozen(std::uint32_t key) const {
    const auto f = flips_.find(key);
    return f != flips_.end() && f->second >= kMaxFlips;
  }
  void flip(std::uint32_t key) {
    if (++flips_[key] == kMaxFlips) ++frozen_;
  }

 private:
  static constexpr int kMaxFlips = 2;
  std::unordered_map<std::uint32_t, int> flips_;
  std::size_t& frozen_;  // contacts frozen so far
};

// A wall contact's key (above the pair indices).
std::uint32_t wall_key(const StaticWallContact& c) {
  return 0x80000000u + 4u * c.k + static_cast<std::uint32_t>(c.w);
}

// A grain whose every contact slides has no rotational stiffness (a zero
// column), and its torque balance, a condition on the normal forces alone,
// cannot hold in general: one contact must stick. Its contacts are tried in
// turn, the most loaded first, as long as the checks send them back. A grain
// none of whose contacts can stick (or that touches only frictionless walls
// and sliding contacts) is free to spin: a local mechanism, which carries no
// macroscopic strain. Its rotation is held (StaticNetwork::held) and the
// increment goes on; the dynamic relaxation after the increment lets it turn.
struct Sticking {
  std::unordered_set<std::uint32_t> stuck;  // pairs made to stick
  // Makes one more contact stick at each grain whose contacts all slide;
  // counts them in to_elastic; holds the rotation of those that cannot
  // (counted in held).
  void apply(StaticNetwork& net, std::size_t& to_elastic, std::size_t& held);
};

void Sticking::apply(StaticNetwork& net, std::size_t& to_elastic, std::size_t& held) {
  std::vector<std::uint32_t> contacts_of(net.grains, 0), sliding_of(net.grains, 0);
  for (const StaticContact& c : net.contacts) {
    ++contacts_of[c.i];
    ++contacts_of[c.j];
    sliding_of[c.i] += c.sliding;
    sliding_of[c.j] += c.sliding;
  }
  for (const StaticWallContact& c : net.wall_contacts) {  // (wall contacts never stick here)
    ++contacts_of[c.k];
    sliding_of[c.k] += c.sliding;
  }
  const auto overlap = [](const StaticContact& c) { return c.ri + c.rj - std::sqrt(dot(c.r0, c.r0)); };
  for (std::size_t k = 0; k < net.grains; ++k) {
    if (contacts_of[k] == 0 || sliding_of[k] < contacts_of[k] || net.is_held(3 * k + 2)) continue;
    StaticContact* pick = nullptr;
    for (StaticContact& c : net.contacts) {
      // (Without friction no contact can stick: the cone is the line F_T = 0.)
      if ((c.i != k && c.j != k) || stuck.count(c.pair) || net.mu == 0.0) continue;
      if (!pick || overlap(c) > overlap(*pick)) pick = &c;
    }
    if (pick == nullptr) {
      if (net.held.empty()) net.held.assign(net.grains, StaticNetwork::kHeldNone);
      net.held[k] = StaticNetwork::kHeldRotation;
      ++held;
      continue;
    }
    stuck.insert(pick->pair);
    pick->sliding = false;
    pick->ft0 = pick->sliding_start ? std::copysign(net.mu * net.kn * overlap(*pick), pick->ft_start)
                                    : pick->ft_start;
    ++to_elastic;
  }
}

// The right-hand side on the kept rows, from R(0) + J dq − A dσ = 0: −R(0),
// less the external force increments (not on a rattler: it cannot carry a
// force, its rows stay decoupled), plus the prescribed stress increments.
Eigen::VectorXd load_vector(const StaticNetwork& net, const Reduced& red, const double delta_sigma[2],
                            const std::vector<double>* dforce) {
  const std::vector<Eigen::Index>& keep_index = red.keep;
  const std::size_t dim = net.dofs();
  const std::vector<double> r0 = network_forces(net, std::vector<double>(dim, 0.0));
  Eigen::VectorXd rhs(red.m);
  for (std::size_t d = 0; d < dim; ++d) {
    if (keep_index[d] >= 0) rhs(keep_index[d]) = net.is_held(d) ? 0.0 : -r0[d];
  }
  for (std::size_t k = 0; dforce && k < net.grains; ++k) {
    if (net.rattler[k] || net.is_held(3 * k)) continue;
    for (int a = 0; a < 2; ++a) {
      if (keep_index[3 * k + a] >= 0) rhs(keep_index[3 * k + a]) -= (*dforce)[2 * k + a];
    }
  }
  for (int a = 0; a < 2; ++a) {
    if (net.cell_dof[a]) rhs(keep_index[net.cell_index(a)]) += net.area * delta_sigma[a];
  }
  for (int w = 0; w < 4; ++w) {  // R_w holds + sg sigma_w face
    if (net.wall_dof[w]) {
      rhs(keep_index[net.wall_index(w)]) -= wall_sign(w) * net.wall_face(w) * delta_sigma[wall_axis(w)];
    }
  }
  return rhs;
}

// The softest mode of the grain block of a network whose solve failed, and
// whether it is local (docs/model.md §8): a zero mode carried by a few grains
// on their own (a grain held by two sliding contacts, one spinning between
// frictionless walls) is a local event, which costs no macroscopic strain;
// one spread over the network is a mechanism of the network, the end of its
// stability range. Found by inverse iteration with the stiffness −K shifted
// by 1e-6 K_N (so that it factorizes even where −K is singular): the mode of
// the eigenvalue nearest 0. Its weight on grain k: |Δu_k|² + (R_k Δθ_k)²;
// the grains that hold 99% of it are the mode's grains. Local: at most
// max(4, N_network / 50) grains (a cluster small against the sample, which
// cannot strain it), or any number that only turn (below). Whether holding them was right is then the stage's to
// judge by the macroscopic checks after the increment: the response must not
// jump, and the state reached must relax dynamically to an equilibrium.
struct SoftMode {
  std::vector<std::uint32_t> grains;  // the grains holding 99% of the weight, heaviest first
  bool rotation = false;              // every one of them (almost) only turns
  std::size_t limit = kMinLocalGrains;  // the most grains of a local mode
  // A mode that only turns grains (gears: a chain or a tree of sticking
  // contacts whose grains counter-rotate without slip; the grains of a
  // frictionless packing) moves no centre, so it strains nothing however many
  // grains it spans: local too.
  bool local() const { return !grains.empty() && (rotation || grains.size() <= limit); }
  static constexpr std::size_t kMinLocalGrains = 4, kLocalFraction = 50;
};

SoftMode softest_mode(const StaticNetwork& net, const Reduced& red) {
  SoftMode mode;
  const Eigen::Index mg = red.mg;
  if (mg == 0) return mode;
  std::size_t network = 0;
  for (std::size_t k = 0; k < net.grains; ++k) network += net.rattler.empty() || !net.rattler[k];
  mode.limit = std::max(SoftMode::kMinLocalGrains, network / SoftMode::kLocalFraction);
  Eigen::SparseMatrix<double> A = -red.K.topLeftCorner(mg, mg);
  for (Eigen::Index k = 0; k < mg; ++k) A.coeffRef(k, k) += 1e-6 * net.kn;
  A.makeCompressed();
  PermutedLU lu;
  if (!lu.compute(A)) return mode;
  Eigen::VectorXd x(mg);
  Random rng(12345);
  for (Eigen::Index k = 0; k < mg; ++k) x(k) = rng.uniform(-1.0, 1.0);
  for (int it = 0; it < 30; ++it) {
    const Eigen::VectorXd y = lu.solve(x);
    const double norm = y.norm();
    if (!(norm > 0.0) || !std::isfinite(norm)) return mode;
    x = y / norm;
  }
  std::vector<double> radius(net.grains, 0.5);
  for (const StaticContact& c : net.contacts) {
    radius[c.i] = c.ri;
    radius[c.j] = c.rj;
  }
  for (const StaticWallContact& c : net.wall_contacts) radius[c.k] = c.r;
  std::vector<double> weight(net.grains, 0.0), turn(net.grains, 0.0);
  for (std::size_t d = 0; d < 3 * net.grains; ++d) {
    const Eigen::Index r = red.keep[d];
    if (r < 0 || r >= mg) continue;
    const std::size_t k = d / 3;
    const double v = d % 3 == 2 ? radius[k] * x(r) : x(r);
    weight[k] += v * v;
    if (d % 3 == 2) turn[k] += v * v;
  }
  double total = 0.0;
  for (double w : weight) total += w;
  std::vector<std::uint32_t> order(net.grains);
  for (std::uint32_t k = 0; k < net.grains; ++k) order[k] = k;
  std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return weight[a] > weight[b]; });
  double held = 0.0;
  mode.rotation = true;
  for (const std::uint32_t k : order) {
    if (held >= 0.99 * total) break;
    mode.grains.push_back(k);
    held += weight[k];
    mode.rotation = mode.rotation && turn[k] >= 0.99 * weight[k];
  }
  return mode;
}

// Holds the grains of a local mode (their rotation only if it only turns them).
void hold(StaticNetwork& net, const SoftMode& mode) {
  if (net.held.empty()) net.held.assign(net.grains, StaticNetwork::kHeldNone);
  for (const std::uint32_t k : mode.grains) {
    net.held[k] = mode.rotation && net.held[k] != StaticNetwork::kHeldGrain
                      ? StaticNetwork::kHeldRotation
                      : StaticNetwork::kHeldGrain;
  }
}

// A solution this large is no increment: the matrix is singular to rounding.
bool runaway(const Eigen::VectorXd& x, Eigen::Index mg) {
  return mg > 0 && x.head(mg).cwiseAbs().maxCoeff() > 0.1;
}

// Why a solve failed.
std::string solve_failure(StaticSolver::Result solved, std::size_t mode_grains) {
  std::ostringstream os;
  os << (solved == StaticSolver::Result::singular ? "the stiffness matrix is singular"
                                                  : "the solve failed")
     << ": a mechanism of the network (its softest mode spreads over " << mode_grains
     << " grains), not stable under this load";
  return os.str();
}

// The status changes counted in res: opened, closed, to sliding, to elastic.
struct ChangeCounts {
  std::size_t opened = 0, closed = 0, to_sliding = 0, to_elastic = 0;
  explicit ChangeCounts(const IncrementResult& res)
      : opened(res.opened), closed(res.closed), to_sliding(res.to_sliding), to_elastic(res.to_elastic) {}
  // The changes made since (as a message).
  std::string since(const IncrementResult& res) const {
    std::ostringstream os;
    os << res.opened - opened << " opened, " << res.closed - closed << " closed, "
       << res.to_sliding - to_sliding << " to sliding, " << res.to_elastic - to_elastic << " to elastic";
    return os.str();
  }
};

// The status checks after a solve, with the trial forces and the gaps of its
// increments res.dq: the changes are made in net (statuses, contacts opened
// and closed) and counted in res; with events, the first gradual change is
// noted instead (first_event, first_kind).
struct StatusChecks {
  StaticNetwork& net;
  IncrementResult& res;
  StatusFlips& flips;
  bool events;
  bool changed = false;
  double first_event = 1.0;
  IncrementResult::Event first_kind = IncrementResult::Event::none;

  StatusChecks(StaticNetwork& n, IncrementResult& r, StatusFlips& f, bool ev)
      : net(n), res(r), flips(f), events(ev) {}
  void pairs() {
    std::vector<StaticContact> kept, opened;
    kept.reserve(net.contacts.size());
    check_contacts(kept, opened);
    std::vector<StaticContact> apart = check_gaps(kept);
    apart.insert(apart.end(), opened.begin(), opened.end());
    net.gaps.swap(apart);
    net.contacts.swap(kept);
  }
  void walls() {
    std::vector<StaticWallContact> kept, opened;
    check_wall_contacts(kept, opened);
    std::vector<StaticWallContact> apart = check_wall_gaps(kept);
    apart.insert(apart.end(), opened.begin(), opened.end());
    net.wall_contacts.swap(kept);
    net.wall_gaps.swap(apart);
  }

 private:
  void note_event(double a, IncrementResult::Event kind) {
    if (a < first_event) {
      first_event = a;
      first_kind = kind;
    }
  }
  // The outcome of coulomb_check on a contact (pair or wall) with key; a
  // frozen one is left as it is (the System projects it onto its cone).
  template <class Contact>
  void coulomb(Contact& c, std::uint32_t key, const CoulombCheck& cc, double ft_ref) {
    if (cc.outcome == Coulomb::event) {
      note_event(cc.fraction, IncrementResult::Event::to_sliding);
    } else if (cc.outcome != Coulomb::keep && !flips.frozen(key)) {
      flips.flip(key);
      c.sliding = cc.outcome == Coulomb::to_sliding;
      c.ft0 = c.sliding ? cc.sign * std::max(std::abs(c.ft0), 1.0) : ft_ref;
      ++(c.sliding ? res.to_sliding : res.to_elastic);
      changed = true;
    }
  }
  void check_contacts(std::vector<StaticContact>& kept, std::vector<StaticContact>& opened);
  std::vector<StaticContact> check_gaps(std::vector<StaticContact>& kept);
  void check_wall_contacts(std::vector<StaticWallContact>& kept, std::vector<StaticWallContact>& opened);
  std::vector<StaticWallContact> check_wall_gaps(std::vector<StaticWallContact>& kept);
};

// The grain-grain contacts: kept (with their new statuses), or opened.
void StatusChecks::check_contacts(std::vector<StaticContact>& kept, std::vector<StaticContact>& opened) {
  const bool cp = net.lever == LeverArm::contact_point;
  for (StaticContact c : net.contacts) {
    const std::uint32_t i = c.i, j = c.j;
    const StaticNetwork::CellStrain e = net.cell_strain(res.dq);
    // (the rectangle's expression written out: the same roundings as before the tilt)
    const Vec2 delta = net.tilt == 0.0 && !net.shear_dof
                           ? Vec2{res.dq[3 * j] - res.dq[3 * i] + e.e1 * c.r0.x,
                                  res.dq[3 * j + 1] - res.dq[3 * i + 1] + e.e2 * c.r0.y}
                           : net.contact_delta(i, j, c.r0, res.dq, e);
    const Vec2 r = c.r0 + delta;
    const double d = std::sqrt(dot(r, r));
    const double h = c.ri + c.rj - d;
    const double h0 = c.ri + c.rj - std::sqrt(dot(c.r0, c.r0));
    if (h <= 0.0 && events && h0 > kNear * (c.ri + c.rj) && h0 / (h0 - h) > kImmediate) {
      note_event(h0 / (h0 - h), IncrementResult::Event::opening);  // opens part-way
      kept.push_back(c);
      continue;
    }
    if (h <= 0.0 && !flips.frozen(c.pair)) {  // the contact opens
      flips.flip(c.pair);
      ++res.opened;
      changed = true;
      c.ft0 = 0.0;
      c.sliding = false;
      opened.push_back(c);
      continue;
    }
    const Vec2 n = (1.0 / d) * r;
    const double li = cp ? c.ri - 0.5 * h : c.ri, lj = cp ? c.rj - 0.5 * h : c.rj;
    const double slip = dot(delta, perp(n)) - (li * res.dq[3 * i + 2] + lj * res.dq[3 * j + 2]);
    // The elastic trial from the state: F_T there (on its cone if it slid).
    const double ft_ref =
        c.sliding_start ? std::copysign(net.mu * net.kn * h0, c.ft_start) : c.ft_start;
    coulomb(c, c.pair,
            coulomb_check(c.sliding, c.ft0, ft_ref, slip, net.mu, net.kn, net.kt, h0, h, c.ri + c.rj,
                          events, kImmediate, kNear),
            ft_ref);
    kept.push_back(c);
  }
}

// Gaps the increment would close become new (elastic, unloaded) contacts
// (added to kept); returns those still apart.
std::vector<StaticContact> StatusChecks::check_gaps(std::vector<StaticContact>& kept) {
  std::vector<StaticContact> still_apart;
  for (const StaticContact& c : net.gaps) {
    if (net.rattler[c.i] || net.rattler[c.j]) {  // a rattler is pushed, not loaded
      still_apart.push_back(c);
      continue;
    }
    const StaticNetwork::CellStrain e = net.cell_strain(res.dq);
    const Vec2 delta = net.tilt == 0.0 && !net.shear_dof
                           ? Vec2{res.dq[3 * c.j] - res.dq[3 * c.i] + e.e1 * c.r0.x,
                                  res.dq[3 * c.j + 1] - res.dq[3 * c.i + 1] + e.e2 * c.r0.y}
                           : net.contact_delta(c.i, c.j, c.r0, res.dq, e);
    const Vec2 r = c.r0 + delta;
    const double rs = c.ri + c.rj;
    if (dot(r, r) < rs * rs && events) {
      const double g0 = std::sqrt(dot(c.r0, c.r0)) - rs, g1 = std::sqrt(dot(r, r)) - rs;
      const double a = g0 / (g0 - g1);
      if (a > kImmediate && g0 > kNear * rs) {
        note_event(a, IncrementResult::Event::closing);
        still_apart.push_back(c);
        continue;
      }
    }
    if (dot(r, r) < rs * rs && !flips.frozen(c.pair)) {
      flips.flip(c.pair);
      kept.push_back(c);
      ++res.closed;
      changed = true;
    } else {
      still_apart.push_back(c);
    }
  }
  return still_apart;
}

// The same checks for the grain-wall contacts ...
void StatusChecks::check_wall_contacts(std::vector<StaticWallContact>& kept,
                                       std::vector<StaticWallContact>& opened) {
  for (StaticWallContact c : net.wall_contacts) {
    const WallMotion wm = wall_motion(net, c, res.dq);
    const double h0 = c.r - c.d0, h = wm.h;
    if (h <= 0.0 && events && h0 > kNear * c.r && h0 / (h0 - h) > kImmediate) {
      note_event(h0 / (h0 - h), IncrementResult::Event::opening);
      kept.push_back(c);
      continue;
    }
    if (h <= 0.0 && !flips.frozen(wall_key(c))) {
      flips.flip(wall_key(c));
      ++res.opened;
      changed = true;
      c.ft0 = 0.0;
      c.sliding = net.wall_mu == 0.0;
      opened.push_back(c);
      continue;
    }
    if (net.wall_mu > 0.0) {
      const double ft_ref =
          c.sliding_start ? std::copysign(net.wall_mu * net.kn * h0, c.ft_start) : c.ft_start;
      coulomb(c, wall_key(c),
              coulomb_check(c.sliding, c.ft0, ft_ref, wm.slip, net.wall_mu, net.kn, net.kt, h0, h, c.r,
                            events, kImmediate, kNear),
              ft_ref);
    }
    kept.push_back(c);
  }
}

// ... and for the grains near a wall (a new contact is added to kept);
// returns those still apart.
std::vector<StaticWallContact> StatusChecks::check_wall_gaps(std::vector<StaticWallContact>& kept) {
  std::vector<StaticWallContact> apart;
  for (StaticWallContact c : net.wall_gaps) {
    const WallMotion wm = wall_motion(net, c, res.dq);
    if (net.rattler[c.k] || wm.h <= 0.0) {
      apart.push_back(c);
      continue;
    }
    const double g0 = c.d0 - c.r, g1 = -wm.h;
    if (events && g0 > kNear * c.r && g0 / (g0 - g1) > kImmediate) {
      note_event(g0 / (g0 - g1), IncrementResult::Event::closing);
      apart.push_back(c);
      continue;
    }
    if (flips.frozen(wall_key(c))) {
      apart.push_back(c);
      continue;
    }
    flips.flip(wall_key(c));
    c.ft0 = c.ft_start = 0.0;
    c.sliding = c.sliding_start = net.wall_mu == 0.0;
    kept.push_back(c);
    ++res.closed;
    changed = true;
  }
  return apart;
}

}  // namespace

Stability stability_of(const StaticNetwork& network) {
  StaticNetwork net = network;
  remove_rattlers(net);
  Stability st;
  const Reduced red = reduced(net);
  if (red.mg == 0) return st;
  // The stiffness is -dR/dq; its symmetric part H on the kept unknowns.
  const Eigen::SparseMatrix<double> Kt = red.K.transpose();
  const Eigen::SparseMatrix<double> H = -0.5 * (red.K + Kt);
  const Eigen::SparseMatrix<double> Hgg = H.topLeftCorner(red.mg, red.mg);
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(Hgg);
  if (ldlt.info() != Eigen::Success) {
    st.positive = false;
    st.negative = 1;
    return st;
  }
  // Sylvester: the signs of D are those of the eigenvalues.
  const Eigen::VectorXd d = ldlt.vectorD();
  const double dmax = d.cwiseAbs().maxCoeff();
  st.min_pivot = d.minCoeff() / dmax;
  for (Eigen::Index k = 0; k < d.size(); ++k) st.negative += d(k) <= 0.0;
  const Eigen::Index nc = red.m - red.mg;
  if (nc > 0 && st.negative == 0) {
    // The cell unknowns through the Schur complement of the grain block.
    const Eigen::MatrixXd B = Eigen::MatrixXd(H.topRightCorner(red.mg, nc));
    const Eigen::MatrixXd S = Eigen::MatrixXd(H.bottomRightCorner(nc, nc)) - B.transpose() * ldlt.solve(B);
    const Eigen::VectorXd e = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(S).eigenvalues();
    for (Eigen::Index k = 0; k < e.size(); ++k) st.negative += e(k) <= 0.0;
  }
  st.positive = st.negative == 0;
  return st;
}

IncrementResult static_increment(StaticNetwork& net, const double delta_sigma[2],
                                 int max_iterations, bool events, StaticSolver* shared,
                                 const std::vector<double>* dforce) {
  IncrementResult res;
  StaticSolver own;
  StaticSolver& solver = shared ? *shared : own;
  StatusFlips flips(res.frozen);
  Sticking sticking;
  std::string last_changes;  // of the last solve's checks
  for (int it = 0; it < max_iterations; ++it) {
    res.iterations = it + 1;
    // A rattler's contacts carry no force at equilibrium: they leave the
    // network (apply_increment moves rattlers off their overlaps).
    remove_rattlers(net);
    sticking.apply(net, res.to_elastic, res.held);
    Reduced red = reduced(net);
    Eigen::VectorXd x(red.m);
    StaticSolver::Result solved = StaticSolver::Result::failed;
    // A singular matrix whose softest mode is local: those grains are held
    // and the solve is made again (at most kMaxHolds times per increment).
    for (int holds = 0;; ++holds) {
      const Eigen::VectorXd rhs = load_vector(net, red, delta_sigma, dforce);
      solved = solver.solve(red.K, red.mg, red.pinned, rhs, x);
      if (solved == StaticSolver::Result::solved && runaway(x, red.mg)) {
        solved = StaticSolver::Result::singular;
        solver.reset();
      }
      if (solved == StaticSolver::Result::solved) break;
      const SoftMode mode = softest_mode(net, red);
      if (!mode.local() || holds >= kMaxHolds) {
        res.singular = true;
        res.message = solve_failure(solved, mode.grains.size());
        return res;
      }
      hold(net, mode);
      res.held += mode.grains.size();
      solver.reset();
      red = reduced(net);
      x.resize(red.m);
    }
    const std::size_t dim = net.dofs();
    res.dq.assign(dim, 0.0);
    for (std::size_t d = 0; d < dim; ++d) {
      if (red.keep[d] >= 0) res.dq[d] = x(red.keep[d]);
    }
    const ChangeCounts before(res);
    StatusChecks checks(net, res, flips, events);
    checks.pairs();
    checks.walls();
    if (!checks.changed) {
      res.converged = true;
      res.event_fraction = checks.first_event;
      res.event = checks.first_event < 1.0 ? checks.first_kind : IncrementResult::Event::none;
      for (const StaticContact& c : net.contacts) res.sliding += c.sliding;
      return res;
    }
    last_changes = before.since(res);
  }
  // Typically one contact that opens when kept and closes when left out: the
  // network's compliance there is negative (it is unstable with these statuses).
  res.message = "no consistent set of contact statuses within " + std::to_string(max_iterations) +
                " solves (the last one still changed: " + last_changes + ")";
  return res;
}

namespace {

// Largest out-of-balance force or torque/radius of the network at its state,
// relative to the mean normal force, and of the cell balances relative to
// A sigma (0 when nothing is out of balance).
double imbalance(const StaticNetwork& net) {
  if (net.contacts.empty()) return 0.0;
  const std::vector<double> r = network_forces(net, std::vector<double>(net.dofs(), 0.0));
  double fbar = 0.0, rmax = 0.0;
  std::vector<double> radius(net.grains, 0.0);
  for (const StaticContact& c : net.contacts) {
    fbar += net.kn * (c.ri + c.rj - std::sqrt(dot(c.r0, c.r0)));
    radius[c.i] = c.ri;
    radius[c.j] = c.rj;
  }
  fbar /= static_cast<double>(net.contacts.size());
  for (std::size_t k = 0; k < net.grains; ++k) {
    rmax = std::max(rmax, std::hypot(r[3 * k], r[3 * k + 1]) / fbar);
    if (radius[k] > 0.0) rmax = std::max(rmax, std::abs(r[3 * k + 2]) / (radius[k] * fbar));
  }
  for (int a = 0; a < 2; ++a) {
    if (net.cell_dof[a]) {
      rmax = std::max(rmax, std::abs(r[net.cell_index(a)]) / (net.area * std::abs(net.sigma_ext[a])));
    }
  }
  if (net.shear_dof) {
    // (relative to the normal stresses: the shear target is usually 0)
    const double scale = std::max({std::abs(net.sigma_ext[0]), std::abs(net.sigma_ext[1]), std::abs(net.sigma_ext12)});
    if (scale > 0.0) rmax = std::max(rmax, std::abs(r[net.shear_index()]) / (net.area * scale));
  }
  for (int w = 0; w < 4; ++w) {
    if (net.wall_dof[w]) {
      rmax = std::max(rmax, std::abs(r[net.wall_index(w)]) /
                                (net.wall_face(w) * std::abs(net.wall_target[w])));
    }
  }
  return rmax;
}

}  // namespace

IncrementResult static_load_step(System& sys, const double delta_sigma[2],
                                 const LoadStepOptions& opt, StaticSolver* shared,
                                 const std::vector<double>* dforce) {
  std::vector<double> df;  // the external force increment of a part
  IncrementResult total;
  StaticSolver own;
  StaticSolver& solver = shared ? *shared : own;
  double remaining = 1.0;
  double take = 1.0;  // iterate: the part of what remains tried at once (halved on failure)
  double load[2] = {delta_sigma[0], delta_sigma[1]};
  for (int sub = 0; sub < opt.max_substeps; ++sub) {
    StaticNetwork net = static_network(sys);
    if (remaining <= 1e-12) {
      // The load is applied. What is left out of balance (a rattler that an
      // increment caught between two grains, the linearization) is removed by
      // corrections at constant load, as long as they help.
      const double left = imbalance(net);
      total.imbalance = left;
      if (left <= opt.tolerance || total.corrections >= opt.max_corrections) {
        total.converged = true;
        return total;
      }
      ++total.corrections;
      remaining = 1.0;
      take = 1.0;
      load[0] = load[1] = 0.0;
    }
    const double ds[2] = {load[0] * remaining * take, load[1] * remaining * take};
    const bool forces = dforce && total.corrections == 0;  // (corrections add no load)
    if (forces) {
      df.resize(dforce->size());
      for (std::size_t k = 0; k < df.size(); ++k) df[k] = (*dforce)[k] * remaining * take;
    }
    IncrementResult part =
        static_increment(net, ds, opt.max_iterations, opt.events, &solver, forces ? &df : nullptr);
    total.add_counts(part);
    if (!part.converged) {
      // Iterated statuses that do not settle: try half as much (a load step
      // cut into parts of at least 1/1024), unless the matrix is singular.
      if (!opt.events && !part.singular && take > 1.0 / 1024.0) {
        take *= 0.5;
        continue;
      }
      total.singular = part.singular;
      total.message = part.message;
      return total;
    }
    // Just past the event, so that the next part starts with it done (the
    // next network sees the contact on the cone, open, or touching).
    switch (part.event) {
      case IncrementResult::Event::to_sliding: ++total.to_sliding; break;
      case IncrementResult::Event::opening: ++total.opened; break;
      case IncrementResult::Event::closing: ++total.closed; break;
      case IncrementResult::Event::none: break;
    }
    const double a = part.event_fraction < 1.0 ? std::min(1.0, part.event_fraction * (1.0 + 1e-9)) : 1.0;
    for (double& v : part.dq) v *= a;
    const double dsa[2] = {ds[0] * a, ds[1] * a};
    if (forces) {
      for (double& v : df) v *= a;
    }
    apply_increment(sys, net, part.dq, dsa, forces ? &df : nullptr);
    total.sliding = part.sliding;
    ++total.substeps;
    remaining *= 1.0 - a * take;
    if (take < 1.0) take = std::min(1.0, 2.0 * take);
  }
  total.message = "more than " + std::to_string(opt.max_substeps) +
                  " parts within one increment (status changes, or halvings): the network is "
                  "rearranging";
  return total;
}

}  // namespace grains
