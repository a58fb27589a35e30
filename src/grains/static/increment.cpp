// One static load increment with consistent contact statuses; see increment.hpp.
// GCC 12 reports maybe-uninitialized inside Eigen's AVX-512 kernels with
// -march=native (a false positive in the library's code, not ours).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include "grains/static/increment.hpp"

#include <cmath>
#include <cstdlib>
#include <functional>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include <Eigen/LU>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseLU>
#include <Eigen/Eigenvalues>

#include "grains/analysis.hpp"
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

// The kept unknowns and rows: the grains' (rattlers decoupled), minus the
// translation of one grain; then the cell unknowns.
struct Reduced {
  std::vector<Eigen::Index> keep;  // net.dofs() entries: row/column kept, or -1
  Eigen::Index m = 0, mg = 0;      // kept unknowns, of which grain unknowns
  Eigen::SparseMatrix<double> K;   // dR/dq on them
  std::size_t pinned = 0;          // the grain whose translation is held
};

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
    if (net.rattler.empty() || !net.rattler[k]) pinned = k;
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
  std::vector<Eigen::Triplet<double>> t;
  t.reserve(static_cast<std::size_t>(J.nonZeros()) + 3 * net.grains);
  for (Eigen::Index col = 0; col < J.outerSize(); ++col) {
    for (Eigen::SparseMatrix<double>::InnerIterator e(J, col); e; ++e) {
      const Eigen::Index r = red.keep[e.row()], c = red.keep[e.col()];
      if (r >= 0 && c >= 0) t.emplace_back(r, c, e.value());
    }
  }
  for (std::size_t k = 0; k < net.grains; ++k) {
    if (net.rattler.empty() || !net.rattler[k]) continue;
    for (int a = 0; a < 3; ++a) t.emplace_back(red.keep[3 * k + a], red.keep[3 * k + a], -net.kn);
  }
  red.K.resize(m, m);
  red.K.setFromTriplets(t.begin(), t.end());
  return red;
}

// Leaves out the rattlers (net.rattler) and their contacts.
void remove_rattlers(StaticNetwork& net) {
  net.rattler = rattlers_of(net);
  const std::vector<std::uint8_t>& rattler = net.rattler;
  std::erase_if(net.contacts, [&](const StaticContact& c) { return rattler[c.i] || rattler[c.j]; });
  std::erase_if(net.wall_contacts, [&](const StaticWallContact& c) { return rattler[c.k] != 0; });
}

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
  const double s = ft0 < 0.0 ? -1.0 : 1.0;
  if (s * trial < mu * fn * (1.0 - 1e-9)) r.outcome = Coulomb::to_elastic;
  return r;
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
  constexpr double kImmediate = 1e-9;  // a change this early counts as at the start
  // ... and so does one within rounding of the lengths (a gap or an overlap
  // below 1e-12 (R_i + R_j), a tangential force that close to the cone): the
  // fraction just past it could not move the geometry across it.
  constexpr double kNear = 1e-12;
  std::function<std::string()> last_changes = [] { return std::string(); };
  std::unordered_set<std::uint32_t> stuck;  // pairs made to stick (all-sliding grains)
  // A contact whose status has changed and changed back is left in the status
  // it has then: its two statuses contradict each other (the network's
  // stiffness against its slip or its opening is negative), typically at a
  // weak contact. The state reached keeps the difference (a tangential force
  // the System projects onto the cone, a small overlap or gap) as an
  // imbalance, which the caller measures against the equilibrium criterion.
  constexpr int kMaxFlips = 2;
  std::unordered_map<std::uint32_t, int> flips;
  const auto frozen_key = [&](std::uint32_t key) {
    const auto f = flips.find(key);
    return f != flips.end() && f->second >= kMaxFlips;
  };
  const auto flip_key = [&](std::uint32_t key) {
    if (++flips[key] == kMaxFlips) ++res.frozen;
  };
  const auto frozen = [&](const StaticContact& c) { return frozen_key(c.pair); };
  const auto flip = [&](const StaticContact& c) { flip_key(c.pair); };
  // (wall contacts: keys above the pair indices)
  const auto wall_key = [](const StaticWallContact& c) {
    return 0x80000000u + 4u * c.k + static_cast<std::uint32_t>(c.w);
  };
  std::size_t spinning = net.grains;        // a grain none of whose contacts can stick
  for (int it = 0; it < max_iterations; ++it) {
    res.iterations = it + 1;
    // A rattler's contacts carry no force at equilibrium: they leave the
    // network (apply_increment moves rattlers off their overlaps).
    remove_rattlers(net);
    const std::vector<std::uint8_t>& rattler = net.rattler;
    // A grain whose every contact slides has no rotational stiffness (a zero
    // column), and its torque balance, a condition on the normal forces alone,
    // cannot hold in general: one contact must stick. Try its contacts in
    // turn, the most loaded first, as long as the checks send them back.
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
    for (std::size_t k = 0; k < net.grains; ++k) {
      if (contacts_of[k] == 0 || sliding_of[k] < contacts_of[k]) continue;
      StaticContact* pick = nullptr;
      const auto overlap = [](const StaticContact& c) {
        return c.ri + c.rj - std::sqrt(dot(c.r0, c.r0));
      };
      for (StaticContact& c : net.contacts) {
        if ((c.i != k && c.j != k) || stuck.count(c.pair)) continue;
        if (!pick || overlap(c) > overlap(*pick)) pick = &c;
      }
      if (pick == nullptr) {
        spinning = k;
        continue;
      }
      stuck.insert(pick->pair);
      pick->sliding = false;
      pick->ft0 = pick->sliding_start ? std::copysign(net.mu * net.kn * overlap(*pick), pick->ft_start)
                                      : pick->ft_start;
      ++res.to_elastic;
    }
    const Reduced red = reduced(net);
    const std::vector<Eigen::Index>& keep_index = red.keep;
    const Eigen::Index m = red.m, mg = red.mg;
    const Eigen::SparseMatrix<double>& K = red.K;
    const std::size_t dim = net.dofs();
    // R(0) + J dq - A d(sigma) = 0 on the kept rows.
    const std::vector<double> r0 = network_forces(net, std::vector<double>(dim, 0.0));
    Eigen::VectorXd rhs(m);
    for (std::size_t d = 0; d < dim; ++d) {
      if (keep_index[d] >= 0) rhs(keep_index[d]) = -r0[d];
    }
    // (a rattler cannot carry a force: its rows stay decoupled)
    for (std::size_t k = 0; dforce && k < net.grains; ++k) {
      if (rattler[k]) continue;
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
    Eigen::VectorXd x(m);
    const StaticSolver::Result solved = solver.solve(K, mg, red.pinned, rhs, x);
    if (solved != StaticSolver::Result::solved) {
      res.singular = true;
      res.message = spinning < net.grains
                        ? "the stiffness matrix is singular: a grain slides at every contact and "
                          "none can stick (it spins freely: a local mechanism)"
                        : solved == StaticSolver::Result::singular
                              ? "the stiffness matrix is singular: the network is not stable under this load"
                              : "the solve failed: the network is not stable under this load";
      return res;
    }
    res.dq.assign(dim, 0.0);
    for (std::size_t d = 0; d < dim; ++d) {
      if (keep_index[d] >= 0) res.dq[d] = x(keep_index[d]);
    }
    // Status checks with the trial forces of the increment.
    const bool cp = net.lever == LeverArm::contact_point;
    double eps[2] = {0.0, 0.0};
    for (int a = 0; a < 2; ++a) {
      if (net.cell_dof[a]) eps[a] = res.dq[net.cell_index(a)];
    }
    bool changed = false;
    const std::size_t before[4] = {res.opened, res.closed, res.to_sliding, res.to_elastic};
    last_changes = [&] {
      std::ostringstream os;
      os << res.opened - before[0] << " opened, " << res.closed - before[1] << " closed, "
         << res.to_sliding - before[2] << " to sliding, " << res.to_elastic - before[3]
         << " to elastic";
      return os.str();
    };
    double first_event = 1.0;
    IncrementResult::Event first_kind = IncrementResult::Event::none;
    const auto note_event = [&](double a, IncrementResult::Event kind) {
      if (a < first_event) {
        first_event = a;
        first_kind = kind;
      }
    };
    std::vector<StaticContact> kept;
    kept.reserve(net.contacts.size());
    std::vector<StaticContact> opened_now;
    for (StaticContact c : net.contacts) {
      const std::uint32_t i = c.i, j = c.j;
      const Vec2 delta{res.dq[3 * j] - res.dq[3 * i] + eps[0] * c.r0.x,
                       res.dq[3 * j + 1] - res.dq[3 * i + 1] + eps[1] * c.r0.y};
      const Vec2 r = c.r0 + delta;
      const double d = std::sqrt(dot(r, r));
      const double h = c.ri + c.rj - d;
      const double h0 = c.ri + c.rj - std::sqrt(dot(c.r0, c.r0));
      if (h <= 0.0 && events && h0 > kNear * (c.ri + c.rj) && h0 / (h0 - h) > kImmediate) {
        note_event(h0 / (h0 - h), IncrementResult::Event::opening);  // opens part-way
        kept.push_back(c);
        continue;
      }
      if (h <= 0.0 && !frozen(c)) {  // the contact opens
        flip(c);
        ++res.opened;
        changed = true;
        c.ft0 = 0.0;
        c.sliding = false;
        opened_now.push_back(c);
        continue;
      }
      const Vec2 n = (1.0 / d) * r;
      const double li = cp ? c.ri - 0.5 * h : c.ri, lj = cp ? c.rj - 0.5 * h : c.rj;
      const double slip = dot(delta, perp(n)) - (li * res.dq[3 * i + 2] + lj * res.dq[3 * j + 2]);
      // The elastic trial from the state: F_T there (on its cone if it slid).
      const double ft_ref =
          c.sliding_start ? std::copysign(net.mu * net.kn * h0, c.ft_start) : c.ft_start;
      const CoulombCheck cc = coulomb_check(c.sliding, c.ft0, ft_ref, slip, net.mu, net.kn, net.kt,
                                            h0, h, c.ri + c.rj, events, kImmediate, kNear);
      if (cc.outcome == Coulomb::event) {
        note_event(cc.fraction, IncrementResult::Event::to_sliding);
      } else if (cc.outcome != Coulomb::keep && !frozen(c)) {
        // (a frozen one is left as it is: the System projects it onto its cone)
        flip(c);
        c.sliding = cc.outcome == Coulomb::to_sliding;
        c.ft0 = c.sliding ? cc.sign * std::max(std::abs(c.ft0), 1.0) : ft_ref;
        ++(c.sliding ? res.to_sliding : res.to_elastic);
        changed = true;
      }
      kept.push_back(c);
    }
    // Gaps the increment would close become new (elastic, unloaded) contacts.
    std::vector<StaticContact> still_apart;
    for (const StaticContact& c : net.gaps) {
      if (rattler[c.i] || rattler[c.j]) {  // a rattler is pushed, not loaded
        still_apart.push_back(c);
        continue;
      }
      const Vec2 delta{res.dq[3 * c.j] - res.dq[3 * c.i] + eps[0] * c.r0.x,
                       res.dq[3 * c.j + 1] - res.dq[3 * c.i + 1] + eps[1] * c.r0.y};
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
      if (dot(r, r) < rs * rs && !frozen(c)) {
        flip(c);
        kept.push_back(c);
        ++res.closed;
        changed = true;
      } else {
        still_apart.push_back(c);
      }
    }
    still_apart.insert(still_apart.end(), opened_now.begin(), opened_now.end());
    net.gaps.swap(still_apart);
    net.contacts.swap(kept);
    // The same checks for the grain-wall contacts and the grains near a wall.
    std::vector<StaticWallContact> wall_kept, wall_apart, wall_opened;
    for (StaticWallContact c : net.wall_contacts) {
      const WallMotion wm = wall_motion(net, c, res.dq);
      const double h0 = c.r - c.d0, h = wm.h;
      if (h <= 0.0 && events && h0 > kNear * c.r && h0 / (h0 - h) > kImmediate) {
        note_event(h0 / (h0 - h), IncrementResult::Event::opening);
        wall_kept.push_back(c);
        continue;
      }
      if (h <= 0.0 && !frozen_key(wall_key(c))) {
        flip_key(wall_key(c));
        ++res.opened;
        changed = true;
        c.ft0 = 0.0;
        c.sliding = net.wall_mu == 0.0;
        wall_opened.push_back(c);
        continue;
      }
      if (net.wall_mu > 0.0) {
        const double ft_ref =
            c.sliding_start ? std::copysign(net.wall_mu * net.kn * h0, c.ft_start) : c.ft_start;
        const CoulombCheck cc = coulomb_check(c.sliding, c.ft0, ft_ref, wm.slip, net.wall_mu, net.kn,
                                              net.kt, h0, h, c.r, events, kImmediate, kNear);
        if (cc.outcome == Coulomb::event) {
          note_event(cc.fraction, IncrementResult::Event::to_sliding);
        } else if (cc.outcome != Coulomb::keep && !frozen_key(wall_key(c))) {
          flip_key(wall_key(c));
          c.sliding = cc.outcome == Coulomb::to_sliding;
          c.ft0 = c.sliding ? cc.sign * std::max(std::abs(c.ft0), 1.0) : ft_ref;
          ++(c.sliding ? res.to_sliding : res.to_elastic);
          changed = true;
        }
      }
      wall_kept.push_back(c);
    }
    for (StaticWallContact c : net.wall_gaps) {
      const WallMotion wm = wall_motion(net, c, res.dq);
      if (rattler[c.k] || wm.h <= 0.0) {
        wall_apart.push_back(c);
        continue;
      }
      const double g0 = c.d0 - c.r, g1 = -wm.h;
      if (events && g0 > kNear * c.r && g0 / (g0 - g1) > kImmediate) {
        note_event(g0 / (g0 - g1), IncrementResult::Event::closing);
        wall_apart.push_back(c);
        continue;
      }
      if (frozen_key(wall_key(c))) {
        wall_apart.push_back(c);
        continue;
      }
      flip_key(wall_key(c));
      c.ft0 = c.ft_start = 0.0;
      c.sliding = c.sliding_start = net.wall_mu == 0.0;
      wall_kept.push_back(c);
      ++res.closed;
      changed = true;
    }
    wall_apart.insert(wall_apart.end(), wall_opened.begin(), wall_opened.end());
    net.wall_contacts.swap(wall_kept);
    net.wall_gaps.swap(wall_apart);
    if (!changed) {
      res.converged = true;
      res.event_fraction = first_event;
      res.event = first_event < 1.0 ? first_kind : IncrementResult::Event::none;
      for (const StaticContact& c : net.contacts) res.sliding += c.sliding;
      return res;
    }
  }
  // Typically one contact that opens when kept and closes when left out: the
  // network's compliance there is negative (it is unstable with these statuses).
  res.message = "no consistent set of contact statuses within " + std::to_string(max_iterations) +
                " solves (the last one still changed: " + last_changes() + ")";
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
    total.iterations += part.iterations;
    total.to_sliding += part.to_sliding;
    total.to_elastic += part.to_elastic;
    total.opened += part.opened;
    total.closed += part.closed;
    total.frozen += part.frozen;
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
