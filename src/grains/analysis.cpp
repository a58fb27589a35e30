// Measurements of docs/model.md §6 and the equilibrium criterion of docs/model.md §7e.
#include "grains/analysis.hpp"

#include <sstream>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "grains/contact.hpp"
#include "grains/core/vec2.hpp"
#include "grains/system.hpp"

namespace grains {

ContactData contact_data(const System& sys) {
  ContactData cd;
  for_each_contact(sys, [&](std::uint32_t i, std::uint32_t j, std::size_t, double h, Vec2 n, double fn_el,
                            double fn_v, double ft, std::uint8_t sliding) {
    cd.i.push_back(i);
    cd.j.push_back(j);
    cd.h.push_back(h);
    cd.nx.push_back(n.x);
    cd.ny.push_back(n.y);
    cd.fn_el.push_back(fn_el);
    cd.fn_v.push_back(fn_v);
    cd.ft.push_back(ft);
    cd.sliding.push_back(sliding);
  });
  return cd;
}

WallContactData wall_contact_data(const System& sys) {
  WallContactData wd;
  const Cell& cell = sys.cell();
  if (!cell.walls) return wd;
  const Grains& g = sys.grains();
  const double mu = sys.contact().wall_mu, kn = sys.contact().kn;
  for (std::uint32_t k = 0; k < g.size(); ++k) {
    for (int w = 0; w < 4; ++w) {
      // The time step's geometry and law (contact.hpp), at the full-step velocities.
      const double d = wall_distance(cell, w, g.sx()[k], g.sy()[k]);
      const double h = g.radius()[k] - d;
      if (!(h > 0.0)) continue;
      const Vec2 dv = relative_to_wall(w, {g.ux()[k], g.uy()[k]}, cell.wall[w].velocity);
      const double vn = dot(dv, wall_normal(w));
      const double c = 2.0 * sys.contact().zeta * std::sqrt(kn * disk_mass(g.radius()[k]));
      const double fn_el = kn * h;
      const double ft = g.wall_ft[w][k];
      wd.grain.push_back(k);
      wd.wall.push_back(w);
      wd.h.push_back(h);
      wd.d.push_back(d);
      wd.fn_el.push_back(fn_el);
      wd.fn_v.push_back(-c * vn);
      wd.ft.push_back(ft);
      // Sliding: where the kernel's projection (coulomb_slides) put F_T, on
      // its cone; a frictionless wall's contacts are always there (F_T = 0),
      // as a frictionless pair's are (docs/model.md §3).
      wd.sliding.push_back(std::abs(ft) >= coulomb_limit(mu, fn_el));
    }
  }
  return wd;
}

std::vector<std::uint8_t> find_rattlers(std::size_t n, const std::vector<std::uint32_t>& ci,
                                        const std::vector<std::uint32_t>& cj,
                                        const std::vector<std::uint32_t>* wall_degree) {
  std::vector<std::uint32_t> degree(n, 0), start(n + 1, 0), adj(2 * ci.size());
  for (std::size_t c = 0; c < ci.size(); ++c) {
    ++start[ci[c] + 1];
    ++start[cj[c] + 1];
  }
  for (std::size_t k = 0; k < n; ++k) start[k + 1] += start[k];
  std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
  for (std::size_t c = 0; c < ci.size(); ++c) {
    adj[fill[ci[c]]++] = cj[c];
    adj[fill[cj[c]]++] = ci[c];
  }
  std::vector<std::uint8_t> rattler(n, 0);
  std::vector<std::uint32_t> stack;
  for (std::size_t k = 0; k < n; ++k) {
    degree[k] = start[k + 1] - start[k] + (wall_degree ? (*wall_degree)[k] : 0u);
    if (degree[k] < 2) {
      rattler[k] = 1;
      stack.push_back(static_cast<std::uint32_t>(k));
    }
  }
  // Removing a grain lowers the count of its remaining partners.
  while (!stack.empty()) {
    const std::uint32_t k = stack.back();
    stack.pop_back();
    for (std::uint32_t a = start[k]; a < start[k + 1]; ++a) {
      const std::uint32_t m = adj[a];
      if (rattler[m]) continue;
      if (--degree[m] < 2) {
        rattler[m] = 1;
        stack.push_back(m);
      }
    }
  }
  return rattler;
}

std::vector<std::uint8_t> state_rattlers(const System& sys, const ContactData& cd,
                                         const WallContactData& wd) {
  return state_rattlers(sys, cd.i, cd.j, wd);
}

std::vector<std::uint8_t> state_rattlers(const System& sys, const std::vector<std::uint32_t>& ci,
                                         const std::vector<std::uint32_t>& cj, const WallContactData& wd) {
  const std::size_t n = sys.grains().size();
  std::vector<std::uint32_t> wall_degree(n, 0);
  for (const std::uint32_t k : wd.grain) ++wall_degree[k];
  return find_rattlers(n, ci, cj, &wall_degree);
}

std::vector<std::uint8_t> state_rattlers(const System& sys) {
  const std::size_t nc = contact_count(sys);
  std::vector<std::uint32_t> ci, cj;
  ci.reserve(nc);
  cj.reserve(nc);
  for_each_contact(sys, [&](std::uint32_t i, std::uint32_t j, auto&&...) {
    ci.push_back(i);
    cj.push_back(j);
  });
  return state_rattlers(sys, ci, cj, wall_contact_data(sys));
}

Measurements measure(const System& sys, double pressure) {
  const Grains& g = sys.grains();
  const Cell& cell = sys.cell();
  const std::size_t n = g.size();
  const LeverArm lever = sys.contact().lever_arm;

  std::vector<double> fx(g.ext_fx.begin(), g.ext_fx.end()), fy(g.ext_fy.begin(), g.ext_fy.end()), tq(n, 0.0);
  double s_xx = 0.0, s_yy = 0.0, s_xy = 0.0, d_xx = 0.0, d_yy = 0.0;
  std::size_t sliding = 0;
  // The contacts' sums as they come (no table): only the pairs (i, j) are
  // kept, for the rattlers (counted first: allocated once).
  std::vector<std::uint32_t> ci, cj;
  ci.reserve(contact_count(sys));
  cj.reserve(ci.capacity());
  for_each_contact(sys, [&](std::uint32_t i, std::uint32_t j, std::size_t, double h, Vec2 nn, double fn_el,
                            double fn_v, double ft, std::uint8_t slides) {
    ci.push_back(i);
    cj.push_back(j);
    const Vec2 t = perp(nn);
    const double dist = g.radius()[i] + g.radius()[j] - h;
    const Vec2 r = dist * nn;
    const Vec2 fe = fn_el * nn + ft * t;  // elastic force of i on j
    const Vec2 fd = fe + fn_v * nn;
    fx[j] += fe.x;
    fy[j] += fe.y;
    fx[i] -= fe.x;
    fy[i] -= fe.y;
    const double li = lever_arm(lever, g.radius()[i], h);
    const double lj = lever_arm(lever, g.radius()[j], h);
    tq[i] -= li * ft;
    tq[j] -= lj * ft;
    s_xx += fe.x * r.x;
    s_yy += fe.y * r.y;
    s_xy += 0.5 * (fe.x * r.y + fe.y * r.x);
    d_xx += fd.x * r.x;
    d_yy += fd.y * r.y;
    sliding += slides;
  });
  // Grain-wall contacts: forces on the grains, their share of the stress (the
  // branch from the contact point on the wall to the centre is d n_w), and the
  // elastic normal force on each wall.
  const WallContactData wd = wall_contact_data(sys);
  double wall_f[4] = {0.0, 0.0, 0.0, 0.0};
  for (std::size_t c = 0; c < wd.grain.size(); ++c) {
    const std::uint32_t k = wd.grain[c];
    const int w = wd.wall[c];
    const Vec2 nw = wall_normal(w);
    const Vec2 fe = wd.fn_el[c] * nw + wd.ft[c] * perp(nw);
    const Vec2 fd = fe + wd.fn_v[c] * nw;
    const Vec2 r = wd.d[c] * nw;
    fx[k] += fe.x;
    fy[k] += fe.y;
    tq[k] -= lever_arm(lever, g.radius()[k], wd.h[c]) * wd.ft[c];
    s_xx += fe.x * r.x;
    s_yy += fe.y * r.y;
    s_xy += 0.5 * (fe.x * r.y + fe.y * r.x);
    d_xx += fd.x * r.x;
    d_yy += fd.y * r.y;
    wall_f[w] += wd.fn_el[c];
  }
  double ekin = 0.0, solid = 0.0, f2 = 0.0, fmax = 0.0, tmax = 0.0, dsum = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    dsum += 2.0 * g.radius()[k];
    const double m = disk_mass(g.radius()[k]);
    d_xx += m * g.ux()[k] * g.ux()[k];
    d_yy += m * g.uy()[k] * g.uy()[k];
    ekin += 0.5 * m * (g.ux()[k] * g.ux()[k] + g.uy()[k] * g.uy()[k]);
    solid += std::numbers::pi * g.radius()[k] * g.radius()[k];
    const double f = fx[k] * fx[k] + fy[k] * fy[k];
    f2 += f;
    fmax = std::max(fmax, std::sqrt(f));
    tmax = std::max(tmax, std::abs(tq[k]));
  }
  const double area = cell.box_area();
  Measurements m;
  m.step = sys.steps();
  m.time = sys.time();
  m.l1 = cell.box(0);
  m.l2 = cell.box(1);
  m.phi = solid / area;
  m.sigma1 = s_xx / area;
  m.sigma2 = s_yy / area;
  m.sigma12 = s_xy / area;
  const double gxy = sys.velocity_gradient().xy;
  {
    const double d_mean = n ? dsum / static_cast<double>(n) : 0.0;
    m.tilt = cell.tilt + cell.tilt_remapped;
    m.shear_rate = gxy / std::sqrt(pressure);  // in 1/tau, tau = sqrt(m / P)
    m.inertial = m.sigma2 > 0.0 ? std::abs(gxy) * d_mean * std::sqrt(4.0 / std::numbers::pi / m.sigma2) : 0.0;
  }
  m.q = m.sigma1 != 0.0 ? (m.sigma2 - m.sigma1) / m.sigma1 : 0.0;
  m.p = 0.5 * (m.sigma1 + m.sigma2);
  m.sigma1_dyn = d_xx / area;
  m.sigma2_dyn = d_yy / area;
  m.p_dyn = 0.5 * (m.sigma1_dyn + m.sigma2_dyn);
  m.contacts = ci.size();
  m.sliding = sliding;
  m.xs = m.contacts ? static_cast<double>(sliding) / static_cast<double>(m.contacts) : 0.0;
  const std::vector<std::uint8_t> rattler = state_rattlers(sys, ci, cj, wd);
  std::size_t nr = 0, backbone = 0, wall_backbone = 0;
  for (auto r : rattler) nr += r;
  for (std::size_t c = 0; c < ci.size(); ++c) backbone += !rattler[ci[c]] && !rattler[cj[c]];
  for (std::size_t c = 0; c < wd.grain.size(); ++c) wall_backbone += !rattler[wd.grain[c]];
  m.rattlers = nr;
  // Rotational kinetic energy, of the network's grains and of the rattlers
  // apart (a rattler keeps the spin it had in the gas: nothing brakes it).
  double erot = 0.0, erot_rattlers = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    const double e = 0.5 / g.inv_inertia[k] * g.omega()[k] * g.omega()[k];
    (rattler[k] ? erot_rattlers : erot) += e;
  }
  m.erot = erot / static_cast<double>(n) / pressure;
  m.erot_rattlers = erot_rattlers / static_cast<double>(n) / pressure;
  m.x0 = static_cast<double>(nr) / static_cast<double>(n);
  const double nnr = static_cast<double>(n - nr);
  m.z_inner = n > nr ? 2.0 * static_cast<double>(backbone) / nnr : 0.0;
  m.z = n > nr ? (2.0 * static_cast<double>(backbone) + static_cast<double>(wall_backbone)) / nnr : 0.0;
  m.wall_contacts = wd.grain.size();
  if (cell.walls) {
    m.sigma1_wall = 0.5 * (wall_f[kLeft] + wall_f[kRight]) / cell.box(1);
    m.sigma2_wall = 0.5 * (wall_f[kBottom] + wall_f[kTop]) / cell.box(0);
  } else {
    m.sigma1_wall = m.sigma2_wall = std::numeric_limits<double>::quiet_NaN();
  }
  m.ec = ekin / static_cast<double>(n) / pressure;
  m.f2 = std::sqrt(f2 / static_cast<double>(n)) / pressure;
  m.fmax = fmax / pressure;
  m.torque_max = tmax / pressure;
  // Strain rates in 1/tau, tau = sqrt(m / P) (m = 1).
  const double rate_unit = 1.0 / std::sqrt(pressure);
  if (cell.walls) {
    // Each stress-controlled wall: elastic force of the grains against the
    // applied force (target stress times the current face length).
    for (int w = 0; w < 4; ++w) {
      const Wall& wl = cell.wall[w];
      if (wl.control != AxisControl::stress) continue;
      const double applied = wl.target_stress * cell.box(1 - wall_axis(w));
      const double err = applied != 0.0 ? std::abs(wall_f[w] - applied) / std::abs(applied)
                                        : std::abs(wall_f[w]) / (pressure * cell.box(1 - wall_axis(w)));
      m.stress_error = std::max(m.stress_error, err);
      m.cell_rate = std::max(m.cell_rate, std::abs(wl.velocity) / cell.box(wall_axis(w)) * rate_unit);
    }
    return m;
  }
  const double sig[2] = {m.sigma1, m.sigma2};
  for (int a = 0; a < 2; ++a) {
    if (cell.control[a] != AxisControl::stress) continue;
    const double target = cell.target_stress[a];
    const double err = target != 0.0 ? std::abs(sig[a] - target) / std::abs(target)
                                     : std::abs(sig[a]) / pressure;
    m.stress_error = std::max(m.stress_error, err);
    m.cell_rate = std::max(m.cell_rate, std::abs(cell.velocity[a]) / cell.length[a] * rate_unit);
  }
  // A stress-controlled tilt: sigma_12 on its target relative to P (the
  // target is usually 0), the shear rate G_xy at rest.
  if (cell.tilt_control == AxisControl::stress) {
    m.stress_error = std::max(m.stress_error, std::abs(m.sigma12 - cell.target_shear) / pressure);
    m.cell_rate = std::max(m.cell_rate, std::abs(gxy) * rate_unit);
  }
  return m;
}

bool is_equilibrium(const Measurements& m, const EquilibriumTolerances& tol) {
  const bool at_rest = m.stress_error < tol.stress && m.cell_rate < tol.cell_rate;
  if (tol.criterion == EquilibriumCriterion::f2_ec) return at_rest && m.f2 <= tol.f2 && m.ec <= tol.ec;
  return at_rest && m.fmax < tol.force && m.torque_max < tol.torque;
}

std::string describe_equilibrium(const Measurements& m, const EquilibriumTolerances& tol) {
  std::ostringstream os;
  os.precision(3);
  if (tol.criterion == EquilibriumCriterion::f2_ec) {
    os << "f_2 " << m.f2 << " aP (tolerance " << tol.f2 << "), e_c " << m.ec << " a^2P (tolerance "
       << tol.ec << ")";
  } else {
    os << "largest net force " << m.fmax << " aP (tolerance " << tol.force << "), largest torque "
       << m.torque_max << " a^2P (tolerance " << tol.torque << ")";
  }
  os << ", stress error " << m.stress_error << " (tolerance " << tol.stress
     << "), cell strain rate " << m.cell_rate << "/tau (tolerance " << tol.cell_rate << ")";
  return os.str();
}

}  // namespace grains
