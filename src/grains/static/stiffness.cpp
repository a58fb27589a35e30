// Closed-form Jacobian of the contact forces; see stiffness.hpp.
#include "grains/static/stiffness.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "grains/analysis.hpp"
#include "grains/contact.hpp"
#include "grains/system.hpp"

namespace grains {

namespace {
// A contact's status where the last evaluation's flag is not at hand: F_T on
// its Coulomb cone (coulomb_limit, the kernel's), to within the rounding that
// apply_increment leaves (it puts sliding contacts just beyond the cone, for
// the evaluation to project and flag them). Every contact of mu = 0.
bool at_coulomb_limit(double ft, double mu, double fn_el) {
  return fn_el > 0.0 && std::abs(ft) >= coulomb_limit(mu, fn_el) * (1.0 - 1e-12);
}
}  // namespace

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
      const double rs = g.radius()[i] + g.radius()[j];
      if (dot(r, r) >= rs * rs) {
        net.gaps.push_back({i, j, p, r, g.radius()[i], g.radius()[j], 0.0, false, 0.0, false});
        continue;
      }
      // Sliding: flagged by the last evaluation (apply_increment leaves sliding
      // contacts just beyond the cone, for the evaluation to project and flag
      // them), or at the Coulomb limit.
      const double fn = sys.contact().kn * (rs - std::sqrt(dot(r, r)));
      const bool sliding = pl.sliding[p] != 0 || at_coulomb_limit(pl.ft[p], sys.contact().mu, fn);
      net.contacts.push_back(
          {i, j, p, r, g.radius()[i], g.radius()[j], pl.ft[p], sliding, pl.ft[p], sliding});
    }
  }
  if (std::any_of(g.ext_fx.begin(), g.ext_fx.end(), [](double f) { return f != 0.0; }) ||
      std::any_of(g.ext_fy.begin(), g.ext_fy.end(), [](double f) { return f != 0.0; })) {
    net.external.resize(2 * g.size());
    for (std::size_t k = 0; k < g.size(); ++k) {
      net.external[2 * k] = g.ext_fx[k];
      net.external[2 * k + 1] = g.ext_fy[k];
    }
  }
  const Cell& cell = sys.cell();
  net.area = cell.area();
  for (int a = 0; a < 2; ++a) {
    net.cell_dof[a] = !cell.walls && cell.control[a] == AxisControl::stress;
    net.sigma_ext[a] = cell.target_stress[a];
  }
  net.shear_dof = !cell.walls && cell.tilt_control == AxisControl::stress;
  net.sigma_ext12 = cell.target_shear;
  net.tilt = cell.tilt;
  net.length2 = cell.length[1];
  if (cell.walls) {
    net.walls = true;
    net.wall_mu = sys.contact().wall_mu;
    for (int w = 0; w < 4; ++w) {
      net.wall_pos[w] = cell.wall[w].position;
      net.wall_target[w] = cell.wall[w].target_stress;
      const bool stress = cell.wall[w].control == AxisControl::stress;
      const bool partner_stress = cell.wall[w ^ 1].control == AxisControl::stress;
      net.wall_dof[w] = stress && !(w % 2 == 0 && partner_stress && net.wall_mu == 0.0);
    }
    const auto radius = g.radius();
    const double rmax = *std::max_element(radius.begin(), radius.end());
    for (std::uint32_t k = 0; k < g.size(); ++k) {
      for (int w = 0; w < 4; ++w) {
        const double d = wall_distance(cell, w, g.sx()[k], g.sy()[k]);  // as the time step's
        const double r = g.radius()[k];
        if (d >= r) {
          if (d < r + 0.5 * rmax) net.wall_gaps.push_back({k, w, d, r, 0.0, false, 0.0, false});
          continue;
        }
        const double ft = g.wall_ft[w][k];
        const bool sliding = at_coulomb_limit(ft, net.wall_mu, net.kn * (r - d));
        net.wall_contacts.push_back({k, w, d, r, ft, sliding, ft, sliding});
      }
    }
  }
  return net;
}

WallMotion wall_motion(const StaticNetwork& net, const StaticWallContact& c,
                       const std::vector<double>& dq) {
  WallMotion m;
  m.nw = wall_normal(c.w);
  const Vec2 t = perp(m.nw);
  const Vec2 du{dq[3 * c.k], dq[3 * c.k + 1]};
  const double dp = net.wall_dof[c.w] ? dq[net.wall_index(c.w)] : 0.0;
  // The time step's distance (wall_distance is linear: increments of the
  // centre and of the wall give that of d).
  m.d = c.d0 + wall_distance(c.w, wall_axis(c.w) == 0 ? du.x : du.y, dp);
  m.h = c.r - m.d;
  m.l = lever_arm(net.lever, c.r, m.h);
  m.slip = dot(du, t) - m.l * dq[3 * c.k + 2];
  return m;
}

void apply_increment(System& sys, const StaticNetwork& net, const std::vector<double>& dq,
                     const double delta_sigma[2], const std::vector<double>* dforce) {
  Grains& g = sys.grains();
  if (dforce) {
    for (std::size_t k = 0; k < net.grains; ++k) {
      if (!net.rattler.empty() && net.rattler[k]) continue;  // (left out of the solve)
      g.ext_fx[k] += (*dforce)[2 * k];
      g.ext_fy[k] += (*dforce)[2 * k + 1];
    }
  }
  Cell& cell = sys.cell();
  const StaticNetwork::CellStrain es = net.cell_strain(dq);
  const bool rect = net.tilt == 0.0 && !net.shear_dof;  // (its own expressions, below)
  if (net.shear_dof) {
    cell.tilt += es.tau * cell.length[1];  // tau = ΔT / L_2 at the state
    cell.tilt_velocity = cell.tilt_acceleration = 0.0;
  }
  for (int a = 0; a < 2; ++a) {
    if (!net.cell_dof[a]) continue;
    cell.length[a] *= 1.0 + dq[net.cell_index(a)];
    cell.target_stress[a] += delta_sigma[a];
    cell.velocity[a] = cell.acceleration[a] = 0.0;
  }
  // New tangential forces, from the geometry before the grains move.
  std::vector<double> ft(sys.pairs().size(), 0.0);
  for (const StaticContact& c : net.contacts) {
    const std::uint32_t i = c.i, j = c.j;
    const Vec2 delta = rect ? Vec2{dq[3 * j] - dq[3 * i] + es.e1 * c.r0.x, dq[3 * j + 1] - dq[3 * i + 1] + es.e2 * c.r0.y}
                            : net.contact_delta(i, j, c.r0, dq, es);
    const Vec2 r = c.r0 + delta;
    const double d = std::sqrt(dot(r, r));
    const double h = c.ri + c.rj - d;
    const Vec2 n = (1.0 / d) * r;
    const double li = lever_arm(net.lever, c.ri, h), lj = lever_arm(net.lever, c.rj, h);
    const double slip = dot(delta, perp(n)) - (li * dq[3 * i + 2] + lj * dq[3 * j + 2]);
    const double s = c.ft0 < 0.0 ? -1.0 : 1.0;
    // A sliding contact just beyond the cone: the System's own overlap differs
    // from h by rounding (~1e-16 (R_i + R_j), large relative to a weak contact's),
    // and it must find the contact sliding, project it onto its cone and flag it.
    ft[c.pair] = c.sliding ? s * net.mu * net.kn * (h + 1e-13 * (c.ri + c.rj)) : c.ft0 - net.kt * slip;
  }
  if (net.walls) {
    for (int w = 0; w < 4; ++w) {
      Wall& wl = cell.wall[w];
      if (net.wall_dof[w]) wl.position += dq[net.wall_index(w)];
      if (wl.control == AxisControl::stress) wl.target_stress += delta_sigma[wall_axis(w)];
      wl.velocity = wl.acceleration = 0.0;
    }
    for (int w = 0; w < 4; ++w) std::fill(g.wall_ft[w].begin(), g.wall_ft[w].end(), 0.0);
    for (const StaticWallContact& c : net.wall_contacts) {
      const WallMotion m = wall_motion(net, c, dq);
      const double s = c.ft0 < 0.0 ? -1.0 : 1.0;
      // (a sliding one just beyond its cone, as for the pairs)
      g.wall_ft[c.w][c.k] = c.sliding ? s * net.wall_mu * net.kn * (m.h + 1e-13 * c.r)
                                      : c.ft0 - net.kt * m.slip;
    }
  }
  for (std::size_t k = 0; k < net.grains; ++k) {
    // the fluctuating increment in the new cell: s += h'^-1 Δu (the tilt's
    // term +-0 for the rectangle)
    if (cell.tilt == 0.0) {
      g.sx()[k] += dq[3 * k] / cell.length[0];
    } else {
      g.sx()[k] += (dq[3 * k] - cell.tilt * (dq[3 * k + 1] / cell.length[1])) / cell.length[0];
    }
    g.sy()[k] += dq[3 * k + 1] / cell.length[1];
    g.theta[k] += dq[3 * k + 2];
    g.ux()[k] = g.uy()[k] = g.omega()[k] = 0.0;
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
  std::vector<std::uint32_t> count(g.size()), wall_degree(g.size(), 0);
  // f(i, j, r, d, h) for every listed pair that overlaps (branch r, length d,
  // overlap h = R_i + R_j - d > 0).
  const auto for_each_overlap = [&](auto&& f) {
    for (std::uint32_t i = 0; i + 1 < pl.start.size(); ++i) {
      for (std::uint32_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
        const Vec2 r = sys.branch(i, p);
        const double rs = g.radius()[i] + g.radius()[pl.j[p]];
        if (dot(r, r) >= rs * rs) continue;
        const double d = std::sqrt(dot(r, r));
        f(i, pl.j[p], r, d, rs - d);
      }
    }
  };
  const auto distance = [&](std::size_t k, int w) {
    return wall_distance(cell, w, g.sx()[k], g.sy()[k]);
  };
  const auto wall_overlap = [&](std::size_t k, int w) { return g.radius()[k] - distance(k, w); };
  // The overlapping pairs of a pass, found once (branch, length, overlap).
  struct Overlap {
    std::uint32_t i, j;
    Vec2 r;
    double d, h;
  };
  std::vector<Overlap> overlaps;
  for (int pass = 0; pass < passes; ++pass) {
    ci.clear();
    cj.clear();
    overlaps.clear();
    for_each_overlap([&](std::uint32_t i, std::uint32_t j, Vec2 r, double d, double h) {
      ci.push_back(i);
      cj.push_back(j);
      overlaps.push_back({i, j, r, d, h});
    });
    // A grain once being settled stays so (pushed off one grain onto two, it
    // is not held by them: it is caught in a cage that the next passes may
    // find room in).
    if (cell.walls) {
      std::fill(wall_degree.begin(), wall_degree.end(), 0u);
      for (std::size_t k = 0; k < g.size(); ++k) {
        for (int w = 0; w < 4; ++w) wall_degree[k] += distance(k, w) < g.radius()[k];
      }
    }
    const std::vector<std::uint8_t> rattler =
        find_rattlers(g.size(), ci, cj, cell.walls ? &wall_degree : nullptr);
    for (std::size_t k = 0; k < g.size(); ++k) settling[k] |= rattler[k];
    bool moved = false;
    // Jacobi, each grain moved by the mean of its pushes: a free rattler
    // leaves its one contact at once; grains jammed in a cage too small for
    // them end with their overlaps shared out, touching on every side, and so
    // become members of the network (the next solve balances them).
    std::fill(dx.begin(), dx.end(), 0.0);
    std::fill(dy.begin(), dy.end(), 0.0);
    std::fill(count.begin(), count.end(), 0u);
    for (const auto& [i, j, r, d, h] : overlaps) {
      if (!settling[i] && !settling[j]) continue;
      // Just beyond touching: the pair is a gap afterwards.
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
      moved = moved || h > 1e-12 * (g.radius()[i] + g.radius()[j]);  // (not within rounding)
    }
    for (std::size_t k = 0; k < g.size() && cell.walls; ++k) {
      if (!settling[k]) continue;
      for (int w = 0; w < 4; ++w) {
        const double h = wall_overlap(k, w);
        if (h <= 0.0) continue;
        const double push = wall_sign(w) * h * (1.0 + 1e-6);  // along the inward normal
        (wall_axis(w) == 0 ? dx[k] : dy[k]) += push;
        ++count[k];
        moved = moved || h > 1e-12 * g.radius()[k];
      }
    }
    for (std::size_t k = 0; k < g.size(); ++k) {
      if (count[k] == 0) continue;
      // (the rectangle's own expression: the same roundings as before the tilt)
      g.sx()[k] += cell.tilt == 0.0 ? dx[k] / (count[k] * cell.length[0])
                                  : (dx[k] - cell.tilt * (dy[k] / cell.length[1])) / (count[k] * cell.length[0]);
      g.sy()[k] += dy[k] / (count[k] * cell.length[1]);
    }
    if (!moved) return;
  }
  // Passes ran out (a cage that will not settle): whatever touches a single
  // grain still is pushed off it outright, grain by grain.
  for (int pass = 0; pass < passes; ++pass) {
    std::fill(count.begin(), count.end(), 0u);
    for_each_overlap([&](std::uint32_t i, std::uint32_t j, Vec2, double, double h) {
      if (h > 1e-12 * (g.radius()[i] + g.radius()[j])) {
        ++count[i];
        ++count[j];
      }
    });
    for (std::size_t k = 0; k < g.size() && cell.walls; ++k) {
      for (int w = 0; w < 4; ++w) count[k] += distance(k, w) < g.radius()[k] * (1.0 - 1e-12);
    }
    bool moved = false;
    for (std::size_t k = 0; k < g.size() && cell.walls; ++k) {
      if (count[k] != 1) continue;
      for (int w = 0; w < 4; ++w) {
        const double h = wall_overlap(k, w);
        if (h <= 1e-12 * g.radius()[k]) continue;
        const double push = wall_sign(w) * h * (1.0 + 1e-6);
        (wall_axis(w) == 0 ? g.sx()[k] : g.sy()[k]) += push / cell.length[wall_axis(w)];
        moved = true;
      }
    }
    for_each_overlap([&](std::uint32_t i, std::uint32_t j, Vec2 r, double d, double h) {
      if ((count[i] != 1 && count[j] != 1) || h <= 1e-12 * (g.radius()[i] + g.radius()[j])) return;
      const Vec2 n = (1.0 / d) * r;
      const double wi = count[i] == 1 ? (count[j] == 1 ? 0.5 : 1.0) : 0.0;
      const double push = h * (1.0 + 1e-6);
      g.sx()[i] -= cell.tilt == 0.0 ? wi * push * n.x / cell.length[0]
                                  : (wi * push * n.x - cell.tilt * (wi * push * n.y / cell.length[1])) / cell.length[0];
      g.sy()[i] -= wi * push * n.y / cell.length[1];
      g.sx()[j] += cell.tilt == 0.0 ? (1.0 - wi) * push * n.x / cell.length[0]
                                  : ((1.0 - wi) * push * n.x - cell.tilt * ((1.0 - wi) * push * n.y / cell.length[1])) /
                                        cell.length[0];
      g.sy()[j] += (1.0 - wi) * push * n.y / cell.length[1];
      moved = true;
    });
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
    const double li = lever_arm(net.lever, c.ri, h);
    const double lj = lever_arm(net.lever, c.rj, h);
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
    // Cell unknowns: δ gains ε_b along b times aff[b] (r̃_x, r0_y), and τ
    // along x times r0_y; rows R_a = Σ f_a r_a, R_12 = Σ (f_x r_y + f_y r_x)/2.
    const double r0[2] = {c.r0.x, c.r0.y};
    const double aff[2] = {net.rtilde_x(c.r0), c.r0.y};
    const Vec2 fvec = fn * n + ft * tv;
    const double f0[2] = {fvec.x, fvec.y};
    // The columns: (unknown's index, the component of δ it moves, by how much per unit).
    struct Column {
      Eigen::Index col;
      int b;
      double per;
    };
    Column cols[3];
    int ncols = 0;
    for (int b = 0; b < 2; ++b) {
      if (net.cell_dof[b]) cols[ncols++] = {static_cast<Eigen::Index>(net.cell_index(b)), b, aff[b]};
    }
    if (net.shear_dof) cols[ncols++] = {static_cast<Eigen::Index>(net.shear_index()), 0, r0[1]};
    for (int k = 0; k < ncols; ++k) {
      const Column& cl = cols[k];
      for (int a = 0; a < 2; ++a) {
        add_cell(t, 3 * j + a, cl.col, A[a][cl.b] * cl.per);
        add_cell(t, 3 * i + a, cl.col, -A[a][cl.b] * cl.per);
      }
      add_cell(t, 3 * i + 2, cl.col, Ti[cl.b] * cl.per);
      add_cell(t, 3 * j + 2, cl.col, Tj[cl.b] * cl.per);
    }
    for (int a = 0; a < 2; ++a) {
      if (!net.cell_dof[a]) continue;
      const auto row = static_cast<Eigen::Index>(net.cell_index(a));
      for (int b = 0; b < 2; ++b) {
        const double v = A[a][b] * r0[a] + (a == b ? f0[a] : 0.0);
        add_cell(t, row, 3 * j + b, v);
        add_cell(t, row, 3 * i + b, -v);
      }
      for (int k = 0; k < ncols; ++k) {
        const Column& cl = cols[k];
        add_cell(t, row, cl.col, r0[a] * A[a][cl.b] * cl.per + (a == cl.b ? f0[a] * cl.per : 0.0));
      }
      add_cell(t, row, 3 * i + 2, r0[a] * tw[a] * dft_ti);
      add_cell(t, row, 3 * j + 2, r0[a] * tw[a] * dft_tj);
    }
    if (net.shear_dof) {
      // d R_12 / d δ_b = (A_xb r_y + A_yb r_x + f_x [b = y] + f_y [b = x]) / 2.
      const auto row = static_cast<Eigen::Index>(net.shear_index());
      double v[2];
      for (int b = 0; b < 2; ++b) {
        v[b] = 0.5 * (A[0][b] * r0[1] + A[1][b] * r0[0] + (b == 1 ? f0[0] : 0.0) + (b == 0 ? f0[1] : 0.0));
        add_cell(t, row, 3 * j + b, v[b]);
        add_cell(t, row, 3 * i + b, -v[b]);
      }
      for (int k = 0; k < ncols; ++k) add_cell(t, row, cols[k].col, v[cols[k].b] * cols[k].per);
      const double w_ = 0.5 * (tw[0] * r0[1] + tw[1] * r0[0]);
      add_cell(t, row, 3 * i + 2, w_ * dft_ti);
      add_cell(t, row, 3 * j + 2, w_ * dft_tj);
    }
  }
  // Grain-wall contacts: f = F_N nw + F_T t on the grain, τ = −l F_T; the
  // wall's row is the force on it along +e_a, −sg F_N (+ sg σ_w × face).
  for (const StaticWallContact& c : net.wall_contacts) {
    // The geometry of wall_motion at dq = 0 (the time step's).
    const double sg = wall_sign(c.w);
    const Vec2 nw = wall_normal(c.w);
    const Vec2 tv = perp(nw);
    const double h = c.r - c.d0;
    const double fn = net.kn * h;
    const double s = c.ft0 < 0.0 ? -1.0 : 1.0;
    const double ft = c.sliding ? s * net.wall_mu * fn : c.ft0;
    const double l = lever_arm(net.lever, c.r, h);
    const double nv[2] = {nw.x, nw.y}, tw[2] = {tv.x, tv.y};
    // dF_N/du = −K_N nw, dF_N/dp = K_N sg; dF_T/du, /dθ, /dp.
    double dft_du[2], dft_dth, dft_dp;
    if (c.sliding) {
      for (int b = 0; b < 2; ++b) dft_du[b] = -s * net.wall_mu * net.kn * nv[b];
      dft_dth = 0.0;
      dft_dp = s * net.wall_mu * net.kn * sg;
    } else {
      for (int b = 0; b < 2; ++b) dft_du[b] = -net.kt * tw[b];
      dft_dth = net.kt * l;
      dft_dp = 0.0;
    }
    const std::uint32_t k = c.k;
    const bool pw = net.wall_dof[c.w];
    const auto col_p = pw ? static_cast<Eigen::Index>(net.wall_index(c.w)) : 0;
    for (int r = 0; r < 2; ++r) {
      for (int b = 0; b < 2; ++b) {
        add_block(t, k, k, r, b, nv[r] * (-net.kn * nv[b]) + tw[r] * dft_du[b]);
      }
      add_block(t, k, k, r, 2, tw[r] * dft_dth);
      if (pw) add_cell(t, 3 * k + r, col_p, nv[r] * net.kn * sg + tw[r] * dft_dp);
    }
    // τ = −l F_T, with l = r − h/2 for contact_point: dl/du = nw/2, dl/dp = −sg/2.
    for (int b = 0; b < 2; ++b) add_block(t, k, k, 2, b, -l * dft_du[b] - (cp ? 0.5 * ft * nv[b] : 0.0));
    add_block(t, k, k, 2, 2, -l * dft_dth);
    if (pw) {
      add_cell(t, 3 * k + 2, col_p, -l * dft_dp + (cp ? 0.5 * ft * sg : 0.0));
      const auto row = col_p;
      for (int b = 0; b < 2; ++b) add_cell(t, row, 3 * k + b, sg * net.kn * nv[b]);
      add_cell(t, row, col_p, -net.kn);
    }
  }
  // The load on wall w, sg σ_w (p_top − p_bottom) for a side wall (and so on),
  // depends on the positions of the other axis' walls.
  for (int w = 0; w < 4 && net.walls; ++w) {
    if (!net.wall_dof[w]) continue;
    const double sg = wall_sign(w);
    const int lo = w < 2 ? 2 : 0;
    if (net.wall_dof[lo + 1]) {
      add_cell(t, static_cast<Eigen::Index>(net.wall_index(w)),
               static_cast<Eigen::Index>(net.wall_index(lo + 1)), sg * net.wall_target[w]);
    }
    if (net.wall_dof[lo]) {
      add_cell(t, static_cast<Eigen::Index>(net.wall_index(w)),
               static_cast<Eigen::Index>(net.wall_index(lo)), -sg * net.wall_target[w]);
    }
  }
  // −A σ^ext_a with A = A0 (1 + ε_1)(1 + ε_2) (τ leaves A as it is).
  for (int a = 0; a < 2; ++a) {
    if (!net.cell_dof[a]) continue;
    for (int b = 0; b < 2; ++b) {
      if (!net.cell_dof[b]) continue;
      add_cell(t, static_cast<Eigen::Index>(net.cell_index(a)),
               static_cast<Eigen::Index>(net.cell_index(b)), -net.area * net.sigma_ext[a]);
    }
  }
  for (int b = 0; b < 2 && net.shear_dof; ++b) {
    if (!net.cell_dof[b]) continue;
    add_cell(t, static_cast<Eigen::Index>(net.shear_index()), static_cast<Eigen::Index>(net.cell_index(b)),
             -net.area * net.sigma_ext12);
  }
  const auto dim = static_cast<Eigen::Index>(net.dofs());
  Eigen::SparseMatrix<double> J(dim, dim);
  J.setFromTriplets(t.begin(), t.end());  // duplicates are summed
  return J;
}

std::vector<double> network_forces(const StaticNetwork& net, const std::vector<double>& q) {
  std::vector<double> f(net.dofs(), 0.0);
  constexpr double kNever = std::numeric_limits<double>::max();
  const StaticNetwork::CellStrain es = net.cell_strain(q);
  const double eps[2] = {es.e1, es.e2};
  const bool rect = net.tilt == 0.0 && !net.shear_dof;
  double virial[2] = {0.0, 0.0}, virial12 = 0.0;
  for (const StaticContact& c : net.contacts) {
    const std::uint32_t i = c.i, j = c.j;
    // Fluctuating increments plus the affine part of the cell's strain.
    // (the rectangle's expression written out: through contact_delta its
    // roundings differ, and hybrid runs take another realization)
    const Vec2 delta = rect ? Vec2{q[3 * j] - q[3 * i] + eps[0] * c.r0.x, q[3 * j + 1] - q[3 * i + 1] + eps[1] * c.r0.y}
                            : net.contact_delta(i, j, c.r0, q, es);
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
    virial12 += 0.5 * (fj.x * r.y + fj.y * r.x);
  }
  const double area = net.area * (1.0 + eps[0]) * (1.0 + eps[1]);
  for (int a = 0; a < 2; ++a) {
    if (net.cell_dof[a]) f[net.cell_index(a)] = virial[a] - area * net.sigma_ext[a];
  }
  if (net.shear_dof) f[net.shear_index()] = virial12 - area * net.sigma_ext12;
  for (std::size_t k = 0; k < net.external.size() / 2; ++k) {
    f[3 * k] += net.external[2 * k];
    f[3 * k + 1] += net.external[2 * k + 1];
  }
  // Grain-wall contacts, by the dynamic code's wall kernel (a frictionless
  // wall: mu = 0 and a history beyond any cone, so F_T = 0).
  for (const StaticWallContact& c : net.wall_contacts) {
    const WallMotion wm = wall_motion(net, c, q);
    const double dp = net.wall_dof[c.w] ? q[net.wall_index(c.w)] : 0.0;
    const Vec2 rel = relative_to_wall(c.w, {q[3 * c.k], q[3 * c.k + 1]}, dp);
    const double s = c.ft0 < 0.0 ? -1.0 : 1.0;
    double ft = c.sliding ? s * kNever : c.ft0;
    const double mu = c.sliding ? net.wall_mu : kNever;
    PairForce pf;
    if (wm.d < c.r) {
      pf = net.lever == LeverArm::contact_point
               ? wall_force<LeverArm::contact_point>(wm.nw, wm.d, c.r, rel, Vec2{0.0, 0.0}, q[3 * c.k + 2],
                                                     net.kn, net.kt, mu, 0.0, 1.0, ft)
               : wall_force<LeverArm::radius>(wm.nw, wm.d, c.r, rel, Vec2{0.0, 0.0}, q[3 * c.k + 2],
                                              net.kn, net.kt, mu, 0.0, 1.0, ft);
    } else {  // apart within the increment: the linear model goes on
      pf.fn_el = net.kn * wm.h;
      pf.lj = wm.l;
      pf.ft = c.sliding ? s * net.wall_mu * pf.fn_el : c.ft0 - net.kt * wm.slip;
    }
    const Vec2 fg = pf.fn_el * wm.nw + pf.ft * perp(wm.nw);
    f[3 * c.k] += fg.x;
    f[3 * c.k + 1] += fg.y;
    f[3 * c.k + 2] -= pf.lj * pf.ft;
    if (net.wall_dof[c.w]) f[net.wall_index(c.w)] -= wall_sign(c.w) * pf.fn_el;
  }
  for (int w = 0; w < 4 && net.walls; ++w) {
    if (!net.wall_dof[w]) continue;
    const int lo = w < 2 ? 2 : 0;
    const double face = net.wall_face(w) + (net.wall_dof[lo + 1] ? q[net.wall_index(lo + 1)] : 0.0) -
                        (net.wall_dof[lo] ? q[net.wall_index(lo)] : 0.0);
    f[net.wall_index(w)] += wall_sign(w) * net.wall_target[w] * face;
  }
  return f;
}

}  // namespace grains
