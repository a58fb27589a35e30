// Closed-form Jacobian of the contact forces; see stiffness.hpp.
#include "grains/static/stiffness.hpp"

#include <cmath>
#include <limits>

#include "grains/analysis.hpp"
#include "grains/contact.hpp"
#include "grains/system.hpp"

namespace grains {

StaticNetwork static_network(const System& sys) {
  const Grains& g = sys.grains();
  const PairList& pl = sys.pairs();
  StaticNetwork net;
  net.grains = g.size();
  net.kn = sys.contact().kn;
  net.kt = sys.contact().kt;
  net.mu = sys.contact().mu;
  net.lever = sys.contact().lever_arm;
  for (std::uint32_t i = 0; i + 1 < pl.start.size(); ++i) {
    for (std::uint32_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
      const std::uint32_t j = pl.j[p];
      const Vec2 r = sys.branch(i, p);
      const double rs = g.radius[i] + g.radius[j];
      if (dot(r, r) >= rs * rs) {
        net.gaps.push_back({i, j, p, r, g.radius[i], g.radius[j], 0.0, false, 0.0, false});
        continue;
      }
      // Sliding: flagged by the last evaluation (apply_increment leaves sliding
      // contacts just beyond the cone, for the evaluation to project and flag
      // them), or at the Coulomb limit.
      const double fn = sys.contact().kn * (rs - std::sqrt(dot(r, r)));
      const bool at_limit = fn > 0.0 && std::abs(pl.ft[p]) >= sys.contact().mu * fn * (1.0 - 1e-12);
      const bool sliding = pl.sliding[p] != 0 || at_limit;
      net.contacts.push_back(
          {i, j, p, r, g.radius[i], g.radius[j], pl.ft[p], sliding, pl.ft[p], sliding});
    }
  }
  const Cell& cell = sys.cell();
  net.area = cell.area();
  for (int a = 0; a < 2; ++a) {
    net.cell_dof[a] = !cell.walls && cell.control[a] == AxisControl::stress;
    net.sigma_ext[a] = cell.target_stress[a];
  }
  return net;
}

void apply_increment(System& sys, const StaticNetwork& net, const std::vector<double>& dq,
                     const double delta_sigma[2]) {
  Grains& g = sys.grains();
  Cell& cell = sys.cell();
  double eps[2] = {0.0, 0.0};
  for (int a = 0; a < 2; ++a) {
    if (!net.cell_dof[a]) continue;
    eps[a] = dq[net.cell_index(a)];
    cell.length[a] *= 1.0 + eps[a];
    cell.target_stress[a] += delta_sigma[a];
    cell.velocity[a] = cell.acceleration[a] = 0.0;
  }
  // New tangential forces, from the geometry before the grains move.
  const bool cp = net.lever == LeverArm::contact_point;
  std::vector<double> ft(sys.pairs().size(), 0.0);
  for (const StaticContact& c : net.contacts) {
    const std::uint32_t i = c.i, j = c.j;
    const Vec2 delta{dq[3 * j] - dq[3 * i] + eps[0] * c.r0.x, dq[3 * j + 1] - dq[3 * i + 1] + eps[1] * c.r0.y};
    const Vec2 r = c.r0 + delta;
    const double d = std::sqrt(dot(r, r));
    const double h = c.ri + c.rj - d;
    const Vec2 n = (1.0 / d) * r;
    const double li = cp ? c.ri - 0.5 * h : c.ri, lj = cp ? c.rj - 0.5 * h : c.rj;
    const double slip = dot(delta, perp(n)) - (li * dq[3 * i + 2] + lj * dq[3 * j + 2]);
    const double s = c.ft0 < 0.0 ? -1.0 : 1.0;
    // A sliding contact just beyond the cone: the System's own overlap differs
    // from h by rounding (~1e-16 (R_i + R_j), large relative to a weak contact's),
    // and it must find the contact sliding, project it onto its cone and flag it.
    ft[c.pair] = c.sliding ? s * net.mu * net.kn * (h + 1e-13 * (c.ri + c.rj)) : c.ft0 - net.kt * slip;
  }
  for (std::size_t k = 0; k < net.grains; ++k) {
    g.sx[k] += dq[3 * k] / cell.length[0];  // fluctuating increment in the new cell
    g.sy[k] += dq[3 * k + 1] / cell.length[1];
    g.theta[k] += dq[3 * k + 2];
    g.ux[k] = g.uy[k] = g.omega[k] = 0.0;
  }
  sys.set_pair_forces(ft);
  settle_rattlers(sys, net.rattler);
  sys.invalidate_neighbors();  // increments add up over a path: check the list anew
  sys.compute_forces();
}

void settle_rattlers(System& sys, const std::vector<std::uint8_t>& also, int passes) {
  Grains& g = sys.grains();
  const PairList& pl = sys.pairs();
  const Cell& cell = sys.cell();
  std::vector<std::uint32_t> ci, cj;
  std::vector<std::uint8_t> settling(g.size(), 0);
  for (std::size_t k = 0; k < also.size(); ++k) settling[k] = also[k];
  std::vector<double> dx(g.size()), dy(g.size());
  std::vector<std::uint32_t> count(g.size());
  for (int pass = 0; pass < passes; ++pass) {
    ci.clear();
    cj.clear();
    for (std::uint32_t i = 0; i + 1 < pl.start.size(); ++i) {
      for (std::uint32_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
        const Vec2 r = sys.branch(i, p);
        const double rs = g.radius[i] + g.radius[pl.j[p]];
        if (dot(r, r) >= rs * rs) continue;
        ci.push_back(i);
        cj.push_back(pl.j[p]);
      }
    }
    // A grain once being settled stays so (pushed off one grain onto two, it
    // is not held by them: it is caught in a cage that the next passes may
    // find room in).
    const std::vector<std::uint8_t> rattler = find_rattlers(g.size(), ci, cj);
    for (std::size_t k = 0; k < g.size(); ++k) settling[k] |= rattler[k];
    bool moved = false;
    // Jacobi, each grain moved by the mean of its pushes: a free rattler
    // leaves its one contact at once; grains jammed in a cage too small for
    // them end with their overlaps shared out, touching on every side, and so
    // become members of the network (the next solve balances them).
    std::fill(dx.begin(), dx.end(), 0.0);
    std::fill(dy.begin(), dy.end(), 0.0);
    std::fill(count.begin(), count.end(), 0u);
    for (std::uint32_t i = 0; i + 1 < pl.start.size(); ++i) {
      for (std::uint32_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
        const std::uint32_t j = pl.j[p];
        if (!settling[i] && !settling[j]) continue;
        const Vec2 r = sys.branch(i, p);
        const double rs = g.radius[i] + g.radius[j];
        if (dot(r, r) >= rs * rs) continue;
        const double d = std::sqrt(dot(r, r));
        // Just beyond touching: the pair is a gap afterwards.
        const double h = rs - d;
        const double push = h * (1.0 + 1e-6);
        const Vec2 n = (1.0 / d) * r;
        const double wi = settling[i] ? (settling[j] ? 0.5 : 1.0) : 0.0;
        if (wi > 0.0) {
          dx[i] -= wi * push * n.x;
          dy[i] -= wi * push * n.y;
          ++count[i];
        }
        if (wi < 1.0) {
          dx[j] += (1.0 - wi) * push * n.x;
          dy[j] += (1.0 - wi) * push * n.y;
          ++count[j];
        }
        moved = moved || h > 1e-12 * rs;  // (not for overlaps within rounding)
      }
    }
    for (std::size_t k = 0; k < g.size(); ++k) {
      if (count[k] == 0) continue;
      g.sx[k] += dx[k] / (count[k] * cell.length[0]);
      g.sy[k] += dy[k] / (count[k] * cell.length[1]);
    }
    if (!moved) return;
  }
  // Passes ran out (a cage that will not settle): whatever touches a single
  // grain still is pushed off it outright, grain by grain.
  for (int pass = 0; pass < passes; ++pass) {
    std::fill(count.begin(), count.end(), 0u);
    for (std::uint32_t i = 0; i + 1 < pl.start.size(); ++i) {
      for (std::uint32_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
        const Vec2 r = sys.branch(i, p);
        const double rs = g.radius[i] + g.radius[pl.j[p]];
        if (dot(r, r) < rs * rs && rs - std::sqrt(dot(r, r)) > 1e-12 * rs) {
          ++count[i];
          ++count[pl.j[p]];
        }
      }
    }
    bool moved = false;
    for (std::uint32_t i = 0; i + 1 < pl.start.size(); ++i) {
      for (std::uint32_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
        const std::uint32_t j = pl.j[p];
        const Vec2 r = sys.branch(i, p);
        const double rs = g.radius[i] + g.radius[j];
        if (dot(r, r) >= rs * rs || (count[i] != 1 && count[j] != 1)) continue;
        const double d = std::sqrt(dot(r, r));
        const double h = rs - d;
        if (h <= 1e-12 * rs) continue;
        const Vec2 n = (1.0 / d) * r;
        const double wi = count[i] == 1 ? (count[j] == 1 ? 0.5 : 1.0) : 0.0;
        const double push = h * (1.0 + 1e-6);
        g.sx[i] -= wi * push * n.x / cell.length[0];
        g.sy[i] -= wi * push * n.y / cell.length[1];
        g.sx[j] += (1.0 - wi) * push * n.x / cell.length[0];
        g.sy[j] += (1.0 - wi) * push * n.y / cell.length[1];
        moved = true;
      }
    }
    if (!moved) return;
  }
}

namespace {

using Triplets = std::vector<Eigen::Triplet<double>>;

void add_block(Triplets& t, std::uint32_t row_grain, std::uint32_t col_grain, int row, int col,
               double v) {
  if (v != 0.0) t.emplace_back(3 * row_grain + row, 3 * col_grain + col, v);
}

void add_cell(Triplets& t, Eigen::Index row, Eigen::Index col, double v) {
  if (v != 0.0) t.emplace_back(row, col, v);
}

}  // namespace

Eigen::SparseMatrix<double> force_jacobian(const StaticNetwork& net) {
  Triplets t;
  t.reserve(net.contacts.size() * 36);
  const bool cp = net.lever == LeverArm::contact_point;
  for (const StaticContact& c : net.contacts) {
    const double d = std::sqrt(dot(c.r0, c.r0));
    const Vec2 n = (1.0 / d) * c.r0;
    const Vec2 tv = perp(n);
    const double h = c.ri + c.rj - d;
    const double fn = net.kn * h;
    const double s = c.ft0 < 0.0 ? -1.0 : 1.0;
    const double ft = c.sliding ? s * net.mu * fn : c.ft0;
    const double li = cp ? c.ri - 0.5 * h : c.ri;
    const double lj = cp ? c.rj - 0.5 * h : c.rj;
    // dF_T/dδ (a row vector) and dF_T/dθ_i, dF_T/dθ_j.
    const Vec2 dft = c.sliding ? (-s * net.mu * net.kn) * n : (-net.kt) * tv;
    const double dft_ti = c.sliding ? 0.0 : net.kt * li;
    const double dft_tj = c.sliding ? 0.0 : net.kt * lj;
    // df/dδ = −K_N n nᵀ + (F_N/d) t tᵀ − (F_T/d) n tᵀ + t dF_Tᵀ   (2 x 2, [row][col])
    double A[2][2];
    const double nv[2] = {n.x, n.y}, tw[2] = {tv.x, tv.y}, dv[2] = {dft.x, dft.y};
    for (int a = 0; a < 2; ++a) {
      for (int b = 0; b < 2; ++b) {
        A[a][b] = -net.kn * nv[a] * nv[b] + (fn / d) * tw[a] * tw[b] - (ft / d) * nv[a] * tw[b] +
                  tw[a] * dv[b];
      }
    }
    // Torques τ_i = −l_i F_T, τ_j = −l_j F_T; with l = R − h/2, dl/dδ = nᵀ/2.
    double Ti[2], Tj[2];
    for (int b = 0; b < 2; ++b) {
      Ti[b] = -li * dv[b] - (cp ? 0.5 * ft * nv[b] : 0.0);
      Tj[b] = -lj * dv[b] - (cp ? 0.5 * ft * nv[b] : 0.0);
    }
    const std::uint32_t i = c.i, j = c.j;
    for (int a = 0; a < 2; ++a) {
      for (int b = 0; b < 2; ++b) {
        // f on j, −f on i; δ = Δu_j − Δu_i.
        add_block(t, j, j, a, b, A[a][b]);
        add_block(t, j, i, a, b, -A[a][b]);
        add_block(t, i, j, a, b, -A[a][b]);
        add_block(t, i, i, a, b, A[a][b]);
      }
      // Forces against rotations: df/dθ = t dF_T/dθ.
      add_block(t, j, i, a, 2, tw[a] * dft_ti);
      add_block(t, j, j, a, 2, tw[a] * dft_tj);
      add_block(t, i, i, a, 2, -tw[a] * dft_ti);
      add_block(t, i, j, a, 2, -tw[a] * dft_tj);
    }
    for (int b = 0; b < 2; ++b) {
      add_block(t, i, j, 2, b, Ti[b]);
      add_block(t, i, i, 2, b, -Ti[b]);
      add_block(t, j, j, 2, b, Tj[b]);
      add_block(t, j, i, 2, b, -Tj[b]);
    }
    add_block(t, i, i, 2, 2, -li * dft_ti);
    add_block(t, i, j, 2, 2, -li * dft_tj);
    add_block(t, j, i, 2, 2, -lj * dft_ti);
    add_block(t, j, j, 2, 2, -lj * dft_tj);
    // Cell unknowns: δ gains ε_b r0_b along b; rows R_a = Σ f_a r_a.
    const double r0[2] = {c.r0.x, c.r0.y};
    const Vec2 fvec = fn * n + ft * tv;
    const double f0[2] = {fvec.x, fvec.y};
    for (int b = 0; b < 2; ++b) {
      if (!net.cell_dof[b]) continue;
      const auto col = static_cast<Eigen::Index>(net.cell_index(b));
      for (int a = 0; a < 2; ++a) {
        add_cell(t, 3 * j + a, col, A[a][b] * r0[b]);
        add_cell(t, 3 * i + a, col, -A[a][b] * r0[b]);
      }
      add_cell(t, 3 * i + 2, col, Ti[b] * r0[b]);
      add_cell(t, 3 * j + 2, col, Tj[b] * r0[b]);
    }
    for (int a = 0; a < 2; ++a) {
      if (!net.cell_dof[a]) continue;
      const auto row = static_cast<Eigen::Index>(net.cell_index(a));
      for (int b = 0; b < 2; ++b) {
        const double v = A[a][b] * r0[a] + (a == b ? f0[a] : 0.0);
        add_cell(t, row, 3 * j + b, v);
        add_cell(t, row, 3 * i + b, -v);
        if (net.cell_dof[b]) {
          add_cell(t, row, static_cast<Eigen::Index>(net.cell_index(b)),
                   r0[a] * A[a][b] * r0[b] + (a == b ? f0[a] * r0[b] : 0.0));
        }
      }
      add_cell(t, row, 3 * i + 2, r0[a] * tw[a] * dft_ti);
      add_cell(t, row, 3 * j + 2, r0[a] * tw[a] * dft_tj);
    }
  }
  // −A σ^ext_a with A = A0 (1 + ε_1)(1 + ε_2).
  for (int a = 0; a < 2; ++a) {
    if (!net.cell_dof[a]) continue;
    for (int b = 0; b < 2; ++b) {
      if (!net.cell_dof[b]) continue;
      add_cell(t, static_cast<Eigen::Index>(net.cell_index(a)),
               static_cast<Eigen::Index>(net.cell_index(b)), -net.area * net.sigma_ext[a]);
    }
  }
  const auto dim = static_cast<Eigen::Index>(net.dofs());
  Eigen::SparseMatrix<double> J(dim, dim);
  J.setFromTriplets(t.begin(), t.end());  // duplicates are summed
  return J;
}

std::vector<double> network_forces(const StaticNetwork& net, const std::vector<double>& q) {
  std::vector<double> f(net.dofs(), 0.0);
  constexpr double kNever = std::numeric_limits<double>::max();
  double eps[2] = {0.0, 0.0};
  for (int a = 0; a < 2; ++a) {
    if (net.cell_dof[a]) eps[a] = q[net.cell_index(a)];
  }
  double virial[2] = {0.0, 0.0};
  for (const StaticContact& c : net.contacts) {
    const std::uint32_t i = c.i, j = c.j;
    // Fluctuating increments plus the affine part of the cell's strain.
    const Vec2 delta{q[3 * j] - q[3 * i] + eps[0] * c.r0.x, q[3 * j + 1] - q[3 * i + 1] + eps[1] * c.r0.y};
    const Vec2 r = c.r0 + delta;
    // Elastic: a cone that never binds; sliding: a history that always exceeds it.
    const double s = c.ft0 < 0.0 ? -1.0 : 1.0;
    double ft = c.sliding ? s * kNever : c.ft0;
    const double mu = c.sliding ? net.mu : kNever;
    PairForce pf;
    if (net.lever == LeverArm::contact_point) {
      pf = contact_force<LeverArm::contact_point>(r, dot(r, r), c.ri, c.rj, delta, Vec2{0.0, 0.0},
                                                  q[3 * i + 2], q[3 * j + 2], net.kn, net.kt, mu,
                                                  0.0, 1.0, ft);
    } else {
      pf = contact_force<LeverArm::radius>(r, dot(r, r), c.ri, c.rj, delta, Vec2{0.0, 0.0},
                                           q[3 * i + 2], q[3 * j + 2], net.kn, net.kt, mu, 0.0,
                                           1.0, ft);
    }
    const Vec2 tv = perp(pf.n);
    if (pf.fn_el <= 0.0) {
      // A gap closing within the increment (h <= 0 here): the kernel's cone
      // bound mu F_N is then negative and would project; the linear model
      // keeps the elastic update (or the sliding value) instead.
      const double slip = dot(delta, tv) - (pf.li * q[3 * i + 2] + pf.lj * q[3 * j + 2]);
      pf.ft = c.sliding ? s * net.mu * pf.fn_el : c.ft0 - net.kt * slip;
    }
    const Vec2 fj = pf.fn_el * pf.n + pf.ft * tv;
    f[3 * j] += fj.x;
    f[3 * j + 1] += fj.y;
    f[3 * i] -= fj.x;
    f[3 * i + 1] -= fj.y;
    f[3 * i + 2] -= pf.li * pf.ft;
    f[3 * j + 2] -= pf.lj * pf.ft;
    virial[0] += fj.x * r.x;
    virial[1] += fj.y * r.y;
  }
  const double area = net.area * (1.0 + eps[0]) * (1.0 + eps[1]);
  for (int a = 0; a < 2; ++a) {
    if (net.cell_dof[a]) f[net.cell_index(a)] = virial[a] - area * net.sigma_ext[a];
  }
  return f;
}

}  // namespace grains
