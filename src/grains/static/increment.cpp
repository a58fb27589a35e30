// One static load increment with consistent contact statuses; see increment.hpp.
// GCC 12 reports maybe-uninitialized inside Eigen's AVX-512 kernels with
// -march=native (a false positive in the library's code, not ours).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include "grains/static/increment.hpp"

#include <cmath>
#include <cstdlib>

#include <Eigen/LU>
#include <Eigen/SparseLU>

#include "grains/analysis.hpp"

namespace grains {
namespace {

// Grains that carry force (not rattlers), from the network's contacts.
std::vector<std::uint8_t> rattlers_of(const StaticNetwork& net) {
  std::vector<std::uint32_t> ci, cj;
  for (const StaticContact& c : net.contacts) {
    ci.push_back(c.i);
    cj.push_back(c.j);
  }
  return find_rattlers(net.grains, ci, cj);
}

}  // namespace

IncrementResult static_increment(StaticNetwork& net, const double delta_sigma[2],
                                 int max_iterations, bool events) {
  IncrementResult res;
  constexpr double kImmediate = 1e-9;  // a change this early counts as at the start
  for (int it = 0; it < max_iterations; ++it) {
    res.iterations = it + 1;
    const std::vector<std::uint8_t> rattler = rattlers_of(net);
    // Unknowns kept: grains that are not rattlers, minus the translation of
    // the first of them; cell unknowns.
    const std::size_t dim = net.dofs();
    std::vector<Eigen::Index> keep_index(dim, -1);
    Eigen::Index m = 0;
    bool pinned = false;
    for (std::size_t k = 0; k < net.grains; ++k) {
      if (rattler[k]) continue;
      for (int a = 0; a < 3; ++a) {
        if (!pinned && a < 2) continue;  // the pinned grain keeps its rotation
        keep_index[3 * k + a] = m++;
      }
      pinned = true;
    }
    const Eigen::Index mg = m;  // grain unknowns first, then the cell's
    for (std::size_t d = 3 * net.grains; d < dim; ++d) keep_index[d] = m++;
    const Eigen::SparseMatrix<double> J = force_jacobian(net);
    std::vector<Eigen::Triplet<double>> t;
    for (Eigen::Index col = 0; col < J.outerSize(); ++col) {
      for (Eigen::SparseMatrix<double>::InnerIterator e(J, col); e; ++e) {
        const Eigen::Index r = keep_index[e.row()], c = keep_index[e.col()];
        if (r >= 0 && c >= 0) t.emplace_back(r, c, e.value());
      }
    }
    Eigen::SparseMatrix<double> K(m, m);
    K.setFromTriplets(t.begin(), t.end());
    // R(0) + J dq - A d(sigma) = 0 on the kept rows.
    const std::vector<double> r0 = network_forces(net, std::vector<double>(dim, 0.0));
    Eigen::VectorXd rhs(m);
    for (std::size_t d = 0; d < dim; ++d) {
      if (keep_index[d] >= 0) rhs(keep_index[d]) = -r0[d];
    }
    for (int a = 0; a < 2; ++a) {
      if (net.cell_dof[a]) rhs(keep_index[net.cell_index(a)]) += net.area * delta_sigma[a];
    }
    // The cell unknowns couple to every contact: dense rows and columns that
    // ruin the fill-reducing ordering (6 s instead of 0.4 s for 5600 grains).
    // So factorize the grain block A only and eliminate them (bordered system):
    // [A B; C D] [x; z] = [r; s]:  A X = B, A y = r, (D - C X) z = s - C y.
    const Eigen::Index nc = m - mg;
    const Eigen::SparseMatrix<double> A = K.topLeftCorner(mg, mg);
    Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
    lu.compute(A);
    if (lu.info() != Eigen::Success) {
      res.singular = true;
      res.message = "the stiffness matrix is singular: the network is not stable under this load";
      return res;
    }
    Eigen::VectorXd x(m);
    const Eigen::VectorXd y = lu.solve(rhs.head(mg));
    if (nc > 0) {
      const Eigen::MatrixXd B = Eigen::MatrixXd(K.topRightCorner(mg, nc));
      const Eigen::MatrixXd C = Eigen::MatrixXd(K.bottomLeftCorner(nc, mg));
      const Eigen::MatrixXd D = Eigen::MatrixXd(K.bottomRightCorner(nc, nc));
      const Eigen::MatrixXd X = lu.solve(B);
      const Eigen::MatrixXd S = D - C * X;
      const Eigen::VectorXd z = S.fullPivLu().solve(rhs.tail(nc) - C * y);
      x.head(mg) = y - X * z;
      x.tail(nc) = z;
    } else {
      x = y;
    }
    if (lu.info() != Eigen::Success || !x.allFinite()) {
      res.singular = true;
      res.message = "the solve failed: the network is not stable under this load";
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
    double first_event = 1.0;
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
      if (h <= 0.0 && events && h0 > 0.0 && h0 / (h0 - h) > kImmediate) {
        first_event = std::min(first_event, h0 / (h0 - h));  // opens part-way
        kept.push_back(c);
        continue;
      }
      if (h <= 0.0) {  // the contact opens
        ++res.opened;
        changed = true;
        c.ft0 = 0.0;
        c.sliding = false;
        opened_now.push_back(c);
        continue;
      }
      const Vec2 n = (1.0 / d) * r;
      const double fn = net.kn * h;
      const double li = cp ? c.ri - 0.5 * h : c.ri, lj = cp ? c.rj - 0.5 * h : c.rj;
      const double slip = dot(delta, perp(n)) - (li * res.dq[3 * i + 2] + lj * res.dq[3 * j + 2]);
      const double trial = c.ft0 - net.kt * slip;  // elastic trial from the state
      if (!c.sliding && std::abs(trial) > net.mu * fn * (1.0 + 1e-9) && events) {
        // Where on the way |F_T0 - a K_T slip| = mu (F_N0 + a dF_N).
        const double s = trial < 0.0 ? -1.0 : 1.0;
        const double fn0 = net.kn * h0;
        const double a = (c.ft0 - s * net.mu * fn0) / (net.kt * slip + s * net.mu * (fn - fn0));
        // (a rounds to 1 or beyond only for a crossing at the very end: then the
        // whole step is taken and the next one starts on the cone. Switching it
        // now would charge the step with mu F_N0 - F_T0 that was never there.)
        if (a > kImmediate || !(a == a)) {
          first_event = std::min(first_event, std::min(a, 1.0));
          kept.push_back(c);
          continue;
        }
      }
      if (!c.sliding && std::abs(trial) > net.mu * fn * (1.0 + 1e-9)) {
        c.sliding = true;
        c.ft0 = std::copysign(std::abs(c.ft0) > 0.0 ? std::abs(c.ft0) : 1.0, trial);
        ++res.to_sliding;
        changed = true;
      } else if (c.sliding) {
        const double s = c.ft0 < 0.0 ? -1.0 : 1.0;
        // The slip must go on in the direction of F_T: -K_T slip along s.
        if (-s * slip < 0.0) {
          c.sliding = false;
          c.ft0 = s * net.mu * net.kn * (c.ri + c.rj - std::sqrt(dot(c.r0, c.r0)));
          ++res.to_elastic;
          changed = true;
        }
      }
      kept.push_back(c);
    }
    // Gaps the increment would close become new (elastic, unloaded) contacts.
    std::vector<StaticContact> still_apart;
    for (const StaticContact& c : net.gaps) {
      const Vec2 delta{res.dq[3 * c.j] - res.dq[3 * c.i] + eps[0] * c.r0.x,
                       res.dq[3 * c.j + 1] - res.dq[3 * c.i + 1] + eps[1] * c.r0.y};
      const Vec2 r = c.r0 + delta;
      const double rs = c.ri + c.rj;
      if (dot(r, r) < rs * rs && events) {
        const double g0 = std::sqrt(dot(c.r0, c.r0)) - rs, g1 = std::sqrt(dot(r, r)) - rs;
        const double a = g0 / (g0 - g1);
        if (a > kImmediate) {
          first_event = std::min(first_event, a);
          still_apart.push_back(c);
          continue;
        }
      }
      if (dot(r, r) < rs * rs) {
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
    if (!changed) {
      res.converged = true;
      res.event_fraction = first_event;
      for (const StaticContact& c : net.contacts) res.sliding += c.sliding;
      return res;
    }
  }
  res.message = "no consistent set of contact statuses within the iterations";
  return res;
}

IncrementResult static_load_step(System& sys, const double delta_sigma[2], int max_iterations,
                                 int max_substeps) {
  IncrementResult total;
  double remaining = 1.0;
  for (int sub = 0; sub < max_substeps; ++sub) {
    StaticNetwork net = static_network(sys);
    const double ds[2] = {delta_sigma[0] * remaining, delta_sigma[1] * remaining};
    IncrementResult part = static_increment(net, ds, max_iterations, true);
    total.iterations += part.iterations;
    total.to_sliding += part.to_sliding;
    total.to_elastic += part.to_elastic;
    total.opened += part.opened;
    total.closed += part.closed;
    if (!part.converged) {
      total.singular = part.singular;
      total.message = part.message;
      return total;
    }
    // Just past the event, so that the next part starts with it done.
    const double a = part.event_fraction < 1.0 ? std::min(1.0, part.event_fraction * (1.0 + 1e-9)) : 1.0;
    for (double& v : part.dq) v *= a;
    const double dsa[2] = {ds[0] * a, ds[1] * a};
    apply_increment(sys, net, part.dq, dsa);
    total.sliding = part.sliding;
    remaining *= 1.0 - a;
    if (remaining <= 1e-12) {
      total.converged = true;
      return total;
    }
  }
  total.message = "more than " + std::to_string(max_substeps) +
                  " status changes within one increment: the network is rearranging";
  return total;
}

}  // namespace grains
