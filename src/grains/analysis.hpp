// Measured quantities of a state (docs/model.md §6) and the equilibrium criterion (docs/model.md §7e).
//
// A measurement recomputes every listed contact from the current positions and
// full-step velocities, without touching the tangential histories:
//   static stress   sigma_ab = (1/A) sum_c F^el_a r_ij,b   (elastic forces only)
//   dynamic stress  elastic + viscous contact forces + sum_i m_i u_ia u_ib
// both with soil-mechanics signs (compression positive), symmetrised.
// Net forces for f_2, fmax and the criterion: elastic contact forces + external.
#pragma once
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "grains/core/vec2.hpp"
#include "grains/params.hpp"
#include "grains/system.hpp"

namespace grains {

struct Measurements {
  std::uint64_t step = 0;
  double time = 0.0;
  double l1 = 0.0, l2 = 0.0;
  double phi = 0.0;                         // solid fraction
  double sigma1 = 0.0, sigma2 = 0.0;        // static sigma_11, sigma_22
  double sigma12 = 0.0;                     // static shear component
  // The sheared cell (docs/model.md §5a): its shear displacement (tilt plus
  // the tilt given up by remaps), the affine shear rate G_xy (1/tau) and the
  // inertial number I = |G_xy| d_mean sqrt(rho / sigma_22) (rho = 4/pi,
  // the 2D density of the grains in units of m / a^2; 0 where sigma_22 <= 0).
  double tilt = 0.0;
  double shear_rate = 0.0;
  double inertial = 0.0;
  double q = 0.0;                           // (sigma2 - sigma1) / sigma1
  double p = 0.0;                           // (sigma1 + sigma2) / 2
  double sigma1_dyn = 0.0, sigma2_dyn = 0.0, p_dyn = 0.0;
  std::size_t contacts = 0;                 // pairs with h > 0
  std::size_t sliding = 0;                  // contacts at the Coulomb limit
  std::size_t rattlers = 0;
  double z = 0.0;    // contacts per non-rattler: 2 per grain-grain contact between
                     // non-rattlers, plus 1 per grain-wall contact of a non-rattler
  double z_inner = 0.0;      // the same without wall contacts (= z without walls)
  std::size_t wall_contacts = 0;
  double sigma1_wall = 0.0, sigma2_wall = 0.0;  // from the wall forces (NaN without walls)
  double x0 = 0.0;   // rattler fraction
  double xs = 0.0;   // sliding fraction of the contacts
  // Kinetic energies per grain / (a^2 P), of the fluctuating motion (velocities
  // relative to the affine field of the cell), all divided by N:
  double ec = 0.0;    // translational, (1/N) sum m_i |u_i|^2 / 2: the distance to equilibrium
  double erot = 0.0;  // rotational, (1/N) sum I_i omega_i^2 / 2 over the non-rattlers
  double erot_rattlers = 0.0;  // the same over the rattlers (their spin from the gas)
  // Largest strain rate |dL_a/dt| / L_a (1/tau) of a stress-controlled side (the
  // cell's, or the distance between the two walls of the axis); 0 where no side
  // is stress controlled.
  double cell_rate = 0.0;
  double f2 = 0.0;   // r.m.s. net force / (a P)
  double fmax = 0.0;        // largest net force / (a P)
  double torque_max = 0.0;  // largest net torque / (a^2 P)
  double stress_error = 0.0;  // largest relative misfit of a stress-controlled side
};

// pressure: the stress unit P (forces scale with a P, torques with a^2 P; a = 1).
Measurements measure(const System& sys, double pressure = 1.0);

// docs/model.md §7e on a measurement of sys.
bool is_equilibrium(const Measurements& m, const EquilibriumTolerances& tol);
// The measures of the criterion against their tolerances, for a report:
// "largest net force 3.2e-4 aP (tolerance 1e-4), ..., cell strain rate 2e-8/tau
// (tolerance 1e-6)".
std::string describe_equilibrium(const Measurements& m, const EquilibriumTolerances& tol);

// Rattlers: repeatedly remove grains with fewer than 2 force-carrying contacts
// among the remaining ones. Contacts are pairs (i[c], j[c]) of indices < n;
// wall_degree (optional) counts each grain's contacts with walls, which are
// never removed. Returns a flag per grain.
std::vector<std::uint8_t> find_rattlers(std::size_t n, const std::vector<std::uint32_t>& ci,
                                        const std::vector<std::uint32_t>& cj,
                                        const std::vector<std::uint32_t>* wall_degree = nullptr);

// Per-contact data of the current state (for files and pictures), in the
// System's internal grain indices.
struct ContactData {
  std::vector<std::uint32_t> i, j;
  std::vector<double> fn_el, fn_v, ft;  // normal elastic, normal viscous, tangential
  std::vector<double> nx, ny, h;
  std::vector<std::uint8_t> sliding;
};
ContactData contact_data(const System& sys);

// Every touching listed pair of the current state, in pair order:
// f(i, j, p, h, n, fn_el, fn_v, ft, sliding), the time step's geometry and
// law at the full-step velocities. The contact table, the measurements and
// the snapshots go through it (the last two keep no table: one of 10^6
// disks is about 95 bytes per disk), so they see the same numbers.
template <class F>
void for_each_contact(const System& sys, F&& f) {
  const Grains& g = sys.grains();
  const PairList& pl = sys.pairs();
  const System::Gradient grad = sys.velocity_gradient();
  const double d0 = grad.xx, d1 = grad.yy, d01 = grad.xy;
  for (std::uint32_t i = 0; i < g.size(); ++i) {
    for (std::size_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
      const std::uint32_t j = pl.j[p];
      const Vec2 r = sys.branch(i, p);
      const double rs = g.radius()[i] + g.radius()[j];
      const double d2 = dot(r, r);
      if (d2 >= rs * rs) continue;
      const double d = std::sqrt(d2);
      const Vec2 n = (1.0 / d) * r;
      const Vec2 dv{g.ux()[j] - g.ux()[i] + d0 * r.x + d01 * r.y, g.uy()[j] - g.uy()[i] + d1 * r.y};
      f(i, j, p, rs - d, n, sys.contact().kn * (rs - d), -sys.pair_damping(p) * dot(dv, n), pl.ft[p],
        pl.sliding[p]);
    }
  }
}

// The number of contacts for_each_contact visits (a pass of its own, so
// that what collects them allocates once, exactly).
inline std::size_t contact_count(const System& sys) {
  std::size_t n = 0;
  for_each_contact(sys, [&](auto&&...) { ++n; });
  return n;
}

// Grain-wall contacts (h > 0) of the current state, internal grain indices.
struct WallContactData {
  std::vector<std::uint32_t> grain;
  std::vector<int> wall;  // kLeft ... kTop
  std::vector<double> fn_el, fn_v, ft, h, d;  // d: distance of the centre from the wall
  // F_T on its Coulomb cone (|F_T| >= wall_mu F_N^el, where the kernel's
  // projection puts it): every contact of a frictionless wall.
  std::vector<std::uint8_t> sliding;
};
WallContactData wall_contact_data(const System& sys);

// The rattlers of the current state (find_rattlers on the contacts of cd, the
// grain-wall contacts of wd counting as never-removed), internal indices.
std::vector<std::uint8_t> state_rattlers(const System& sys, const ContactData& cd,
                                         const WallContactData& wd);
// The same from the contacts' pairs (ci[c], cj[c]) alone.
std::vector<std::uint8_t> state_rattlers(const System& sys, const std::vector<std::uint32_t>& ci,
                                         const std::vector<std::uint32_t>& cj, const WallContactData& wd);
// The same from the state itself, with no contact table: the pairs of its
// contacts (for_each_contact, counted first) and its grain-wall contacts.
std::vector<std::uint8_t> state_rattlers(const System& sys);

}  // namespace grains
