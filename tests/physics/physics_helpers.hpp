// Shared helpers of the physics tests: hand-made samples and the bookkeeping
// (momenta, energies, internal indices) the closed-form checks need.
#pragma once
#include <cmath>
#include <cstdint>
#include <vector>

#include "grains/analysis.hpp"
#include "grains/contact.hpp"
#include "grains/sample.hpp"
#include "grains/system.hpp"

namespace grains::test {

// A sample of n grains at the given positions and radii in an lx x ly cell, at rest.
inline SampleState make_sample(double lx, double ly, const std::vector<double>& x,
                               const std::vector<double>& y, const std::vector<double>& r) {
  SampleState s;
  s.lx = lx;
  s.ly = ly;
  s.x = x;
  s.y = y;
  s.radius = r;
  s.resize(r.size());
  return s;
}

// One thread and no spatial re-sort, so internal indices stay put in small tests.
inline IntegrationParams serial_integration(double dt_factor = 0.02) {
  IntegrationParams ip;
  ip.dt_factor = dt_factor;
  ip.threads = 1;
  ip.sort_every = 0;
  return ip;
}

inline ContactParams contact_params(double kn, double kt, double mu, double zeta,
                                    LeverArm lever = LeverArm::radius) {
  ContactParams c;
  c.kn = kn;
  c.kt = kt;
  c.mu = mu;
  c.zeta = zeta;
  c.lever_arm = lever;
  return c;
}

// Real (unwrapped between rebuilds) position of internal grain k.
inline Vec2 position(const System& sys, std::uint32_t k) {
  const double sy = sys.grains().sy()[k];
  return {sys.cell().length[0] * sys.grains().sx()[k] + sys.cell().tilt * sy, sys.cell().length[1] * sy};
}

// Total linear momentum sum m u and its scale sum m |u|.
struct Momentum {
  double px = 0.0, py = 0.0, scale = 0.0;
};
inline Momentum linear_momentum(const System& sys) {
  const Grains& g = sys.grains();
  Momentum m;
  for (std::size_t k = 0; k < g.size(); ++k) {
    m.px += disk_mass(g.radius()[k]) * g.ux()[k];
    m.py += disk_mass(g.radius()[k]) * g.uy()[k];
    m.scale += disk_mass(g.radius()[k]) * std::hypot(g.ux()[k], g.uy()[k]);
  }
  return m;
}

// Kinetic energy (translation + rotation) of the full-step velocities.
inline double kinetic_energy(const System& sys) {
  const Grains& g = sys.grains();
  double e = 0.0;
  for (std::size_t k = 0; k < g.size(); ++k) {
    e += 0.5 * disk_mass(g.radius()[k]) * (g.ux()[k] * g.ux()[k] + g.uy()[k] * g.uy()[k]) +
         0.5 / g.inv_inertia[k] * g.omega()[k] * g.omega()[k];
  }
  return e;
}

// Elastic energy of the normal springs, sum over contacts of kn h^2 / 2.
inline double elastic_energy(const System& sys) {
  const ContactData cd = contact_data(sys);
  double e = 0.0;
  for (double h : cd.h) e += 0.5 * sys.contact().kn * h * h;
  return e;
}

// The contact kernel on a touching pair (|rij| < ri + rj), in the argument order of
// docs/model.md §3; the one place the tests depend on the kernel's signature.
template <LeverArm Lever>
PairForce touching_contact(Vec2 rij, double ri, double rj, Vec2 dv_half, Vec2 dv_pred, double wi,
                           double wj, double kn, double kt, double mu, double c, double dt,
                           double& ft) {
  return contact_force<Lever>(rij, dot(rij, rij), ri, rj, dv_half, dv_pred, wi, wj, kn, kt, mu, c,
                              dt, ft);
}

inline double relative_error(double value, double expected) {
  return std::abs(value - expected) / std::abs(expected);
}

}  // namespace grains::test
