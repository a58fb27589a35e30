// Linear spring-dashpot contact with incremental Coulomb friction (docs/model.md §3),
// after Cundall & Strack (1979).
//
// Symbols, for grains i and j (j possibly a periodic image):
//   r_ij = r_j - r_i,  n = r_ij / |r_ij| (from i to j),  t = (-n_y, n_x)
//   h = R_i + R_j - |r_ij|                      normal deflection, contact while h > 0
//   F_N^el = kn h                               elastic normal force (>= 0)
//   F_N^v  = -c (v_rel . n),  c = 2 zeta sqrt(kn m_i m_j / (m_i + m_j))
//                                               viscous force, NOT clipped, so that a
//                                               binary collision has
//                                               e = exp(-pi zeta / sqrt(1 - zeta^2))
//   v_t = (v_j - v_i) . t - (omega_i l_i + omega_j l_j)
//   F_T <- F_T - kt v_t dt,  then |F_T| <= mu F_N^el (set to +-mu F_N^el: "sliding")
//   lever arms l = R ("radius") or l = R - h/2 ("contact_point")
//   force of i on j: F = (F_N^el + F_N^v) n + F_T t; torques -l_i F_T on i, -l_j F_T on j.
//
// Velocities: the tangential increment uses the half-step velocities
// (midpoint rule for the displacement increment over the step, consistent with
// the drift of the positions); the viscous force uses velocities predicted at
// the force evaluation time t + dt: u(t + dt/2) + dt/2 a(t + 3dt/4), the
// acceleration extrapolated from the last three force evaluations, a(t),
// a(t - dt), a(t - 2dt), by their least-squares line (weights 29/24, 8/24,
// -13/24: system.cpp, kick_drift; a plain Euler predictor u(t) + dt a(t) errs
// by dt^2/2 da/dt, about 2% on the restitution coefficient at zeta = 0.5 and
// dt = T_c/50).
// F_T is a scalar along t, so it turns with the contact in 2D.
//
// Contact boundaries: the viscous force is discontinuous where h crosses 0, so a
// plain time step applies it over a whole step where the contact lasted part of
// one, an O(dt) error in the restitution coefficient that depends on the phase
// of the crossing. The force evaluated at t stands for [t - dt/2, t + dt/2]; the
// contact is active on the fraction w = clamp(1/2 + h / (|v_n| dt), 0, 1) of it
// (the crossing time is h/|v_n| away), so F_N^v is weighted by w, also just
// before a contact forms or just after it opened (h < 0). This makes the impulse second
// order in dt; w = 1 for every contact whose |h| exceeds |v_n| dt / 2, which in
// dense, slow flows is all of them.
//
// Grain-wall contacts (docs/model.md §5b) are this law with the wall as
// partner i, of zero radius and no rotation (l_i = 0), its inward normal n_w
// as n and h = R - d, d the distance of the centre from the wall,
// c = 2 zeta sqrt(kn m) with the grain's mass. The law is built once from shared pieces, which both
// kernels (pair_force, wall_force), the measurements (analysis.cpp) and the
// static method (static/stiffness.cpp) use:
//   coulomb_projection, coulomb_slides   the Coulomb condition, the "sliding" rule
//   viscous_normal_force   F_N^v with the share w of the contact boundary
//   lever_arm              l = R or R - h/2
//   contact_law            the law at a contact of given n, h, l_i, l_j
//   wall_normal, wall_distance, relative_to_wall   the grain-wall geometry
#pragma once
#include <cmath>

#include "grains/core/vec2.hpp"
#include "grains/params.hpp"
#include "grains/state.hpp"

namespace grains {

struct PairForce {
  double fn_el = 0.0;  // elastic normal force
  double fn_v = 0.0;   // viscous normal force
  double ft = 0.0;     // tangential force after the Coulomb projection
  Vec2 n;              // unit normal
  double li = 0.0, lj = 0.0;  // lever arms (li = 0 for a wall)
  double h = 0.0;      // normal deflection
  bool touching = false;
  bool sliding = false;
};

// Coulomb condition (docs/model.md §3): the cone |F_T| <= mu F_N^el of a
// contact whose elastic normal force is fn_el (kn h: negative apart, where the
// projection is never selected).
inline double coulomb_limit(double mu, double fn_el) { return mu * fn_el; }

// The one projection and its "sliding" rule: a trial F_T on or beyond the
// cone slides, and is set to +-mu F_N^el; the contact is sliding exactly when
// the projection was applied, whatever mu: a frictionless contact (mu = 0)
// always slides (its F_T is +-0), at rest too, as the measurements and the
// static method count it (docs/model.md §3). Pairs and walls alike. (On the
// cone the projection gives the trial's own value: >= and > give the same
// forces; only the flag of a trial exactly on the cone differs.)
// (Two functions, not one returning a struct: a struct with a bool is not
// broken up into registers inside the force loop, which then stays scalar.)
inline bool coulomb_slides(double trial, double mu, double fn_el) {
  return std::abs(trial) >= coulomb_limit(mu, fn_el);
}
inline double coulomb_projection(double trial, double mu, double fn_el) {
  return coulomb_slides(trial, mu, fn_el) ? std::copysign(coulomb_limit(mu, fn_el), trial) : trial;
}

// Viscous share of the contact boundary ("Contact boundaries" above) of a
// contact with deflection h whose normal relative speed covers avn = |v_n| dt
// over the step: 1/2 + h / avn where the contact formed or ends within the
// step (h < avn / 2), else 1; never below 0 (apart). A contact at rest
// (avn = 0, as the static method evaluates a closing gap) has no such share:
// h < 0 selects -inf, clamped to 0; h >= 0 selects 1 (the 0/0 of h = 0 is
// never selected). Without branches.
inline double boundary_share(double h, double avn) {
  const double share = 0.5 + h / avn;
  const double w = h < 0.5 * avn ? share : 1.0;
  return w > 0.0 ? w : 0.0;
}

// F_N^v = -c v_n w: vn = v_rel . n (predicted velocities), for any h (touching
// or apart).
inline double viscous_normal_force(double c, double vn, double h, double dt) {
  return -c * vn * boundary_share(h, std::abs(vn) * dt);
}

// Lever arm of a grain of radius r at a contact of deflection h.
constexpr double lever_arm(LeverArm lever, double r, double h) {
  return lever == LeverArm::contact_point ? r - 0.5 * h : r;
}

// The law at a contact of unit normal n (from i to j), deflection h and lever
// arms li, lj, touching or not: dv_half, dv_pred the relative velocity v_j - v_i
// at the half step and predicted; spin = omega_i l_i + omega_j l_j; ft the
// tangential history, advanced (touching) or dropped (apart). Apart, only the
// viscous share of the contact boundary remains. Without branches.
inline PairForce contact_law(Vec2 n, double h, double li, double lj, bool touching, Vec2 dv_half,
                             Vec2 dv_pred, double spin, double kn, double kt, double mu, double c,
                             double dt, double& ft) {
  const Vec2 t = perp(n);
  const double fn_el = kn * h;
  const double fn_v = viscous_normal_force(c, dot(dv_pred, n), h, dt);
  const double vt = dot(dv_half, t) - spin;
  const double trial = ft - kt * vt * dt;
  const bool slides = coulomb_slides(trial, mu, fn_el);
  ft = touching ? coulomb_projection(trial, mu, fn_el) : 0.0;
  return PairForce{touching ? fn_el : 0.0, fn_v, ft, n, li, lj, h, touching, touching && slides};
}

// One evaluation of a pair: MayBeApart = false for a touching pair (precondition
// |rij| < ri + rj: contact_force); MayBeApart = true for any pair of the neighbour
// list, touching or apart (listed_pair_force).
// rij: branch vector; dv_half, dv_pred: relative translational velocity v_j - v_i
// (affine part included) at the half step and predicted; wi, wj: half-step
// angular velocities; c: damping coefficient; ft: tangential history, updated
// in place. Written without branches (both sides of each choice computed, one
// selected), so that the force loop over the pairs vectorizes.
// A pair apart (gap |rij| - ri - rj >= 0) has no elastic or tangential force,
// its history is dropped (ft = 0), and it keeps the viscous share of a pair
// that touched during part of the interval [t - dt/2, t + dt/2] ("Contact
// boundaries" above, with h <= 0).
template <LeverArm Lever, bool MayBeApart>
inline PairForce pair_force(Vec2 rij, double d2, double ri, double rj, Vec2 dv_half, Vec2 dv_pred,
                            double wi, double wj, double kn, double kt, double mu, double c,
                            double dt, double& ft) {
  const double rsum = ri + rj;
  const bool touching = !MayBeApart || d2 < rsum * rsum;
  const double d = std::sqrt(d2);
  const double inv_d = 1.0 / d;
  const Vec2 n = inv_d * rij;
  const double h = rsum - d;
  const double li = lever_arm(Lever, ri, h);
  const double lj = lever_arm(Lever, rj, h);
  return contact_law(n, h, li, lj, touching, dv_half, dv_pred, wi * li + wj * lj, kn, kt, mu, c,
                     dt, ft);
}

template <LeverArm Lever>
inline PairForce contact_force(Vec2 rij, double d2, double ri, double rj, Vec2 dv_half,
                               Vec2 dv_pred, double wi, double wj, double kn, double kt, double mu,
                               double c, double dt, double& ft) {
  return pair_force<Lever, false>(rij, d2, ri, rj, dv_half, dv_pred, wi, wj, kn, kt, mu, c, dt, ft);
}

template <LeverArm Lever>
inline PairForce listed_pair_force(Vec2 rij, double d2, double ri, double rj, Vec2 dv_half,
                                   Vec2 dv_pred, double wi, double wj, double kn, double kt,
                                   double mu, double c, double dt, double& ft) {
  return pair_force<Lever, true>(rij, d2, ri, rj, dv_half, dv_pred, wi, wj, kn, kt, mu, c, dt, ft);
}

// Grain-wall geometry (docs/model.md §5b), the one used by the time step, the
// measurements and the static method. Wall w moves along axis a = wall_axis(w);
// its inward normal (from the wall to the grains) is n_w = sg e_a, sg =
// wall_sign(w).
inline Vec2 wall_normal(int w) {
  const double sg = wall_sign(w);
  return wall_axis(w) == 0 ? Vec2{sg, 0.0} : Vec2{0.0, sg};
}
// Distance along n_w from the wall at `position` of a point at coordinate x
// along the wall's axis: d = sg (x - position) (h = R - d for a grain). Linear,
// so it also turns increments (of the point, of the wall) into that of d.
inline double wall_distance(int w, double x, double position) {
  return wall_sign(w) * (x - position);
}
// Of a centre at fractional coordinates (sx, sy) in the cell (x = L_a s_a).
inline double wall_distance(const Cell& cell, int w, double sx, double sy) {
  const int a = wall_axis(w);
  return wall_distance(w, cell.length[a] * (a == 0 ? sx : sy), cell.wall[w].position);
}
// A grain's velocity (or displacement) v relative to the wall, which moves at
// v_wall along its axis.
inline Vec2 relative_to_wall(int w, Vec2 v, double v_wall) {
  return wall_axis(w) == 0 ? Vec2{v.x - v_wall, v.y} : Vec2{v.x, v.y - v_wall};
}

// Grain-wall contact: contact_law with the wall as partner i (l_i = 0, no
// rotation), n = nw = wall_normal(w), h = r - d; dv the grain's velocity relative
// to the wall (relative_to_wall), c = 2 zeta sqrt(kn m) with the grain's mass.
// Force on the grain: (fn_el + fn_v) nw + ft t; torque -lj ft. MayBeApart =
// false: precondition d < r (any d < r, also d <= 0); MayBeApart = true: any
// d, a grain apart (d >= r) keeping only the viscous share of the contact
// boundary and dropping its history, as a pair apart does.
template <LeverArm Lever, bool MayBeApart = false>
inline PairForce wall_force(Vec2 nw, double d, double r, Vec2 dv_half, Vec2 dv_pred,
                            double w_grain, double kn, double kt, double mu, double c, double dt,
                            double& ft) {
  const bool touching = !MayBeApart || d < r;
  const double h = r - d;
  const double lj = lever_arm(Lever, r, h);
  return contact_law(nw, h, 0.0, lj, touching, dv_half, dv_pred, w_grain * lj, kn, kt, mu, c, dt,
                     ft);
}

}  // namespace grains
