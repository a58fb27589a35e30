// Linear spring-dashpot contact with incremental Coulomb friction (SPEC §3),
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
// acceleration extrapolated linearly from the last two force evaluations (a
// plain Euler predictor u(t) + dt a(t) errs by dt^2/2 da/dt, about 2% on the
// restitution coefficient at zeta = 0.5 and dt = T_c/50).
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
#pragma once
#include <cmath>

#include "grains/core/vec2.hpp"
#include "grains/params.hpp"

namespace grains {

struct PairForce {
  double fn_el = 0.0;  // elastic normal force
  double fn_v = 0.0;   // viscous normal force
  double ft = 0.0;     // tangential force after the Coulomb projection
  Vec2 n;              // unit normal
  double li = 0.0, lj = 0.0;  // lever arms
  double h = 0.0;      // normal deflection
  bool touching = false;
  bool sliding = false;
};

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
  const Vec2 t = perp(n);
  const double li = Lever == LeverArm::contact_point ? ri - 0.5 * h : ri;
  const double lj = Lever == LeverArm::contact_point ? rj - 0.5 * h : rj;
  const double fn_el = kn * h;
  const double vn = dot(dv_pred, n);
  const double avn = std::abs(vn) * dt;
  // Share of the step in contact: 1/2 + h / (|v_n| dt) where the contact formed or
  // ends within the step (h < |v_n| dt / 2), else 1; never below 0 (a pair
  // apart). A pair at rest (avn = 0, as the static method evaluates a closing
  // gap) has no such share: h < 0 selects -inf, clamped to 0; h >= 0 selects 1
  // (the 0/0 of h = 0 is never selected).
  const double share = 0.5 + h / avn;
  const double w = h < 0.5 * avn ? share : 1.0;
  const double fn_v = -c * vn * (w > 0.0 ? w : 0.0);
  const double vt = dot(dv_half, t) - (wi * li + wj * lj);
  const double trial = ft - kt * vt * dt;
  const double limit = mu * fn_el;
  const double capped = std::copysign(limit, trial);
  const bool over = std::abs(trial) > limit;
  const double next = over ? capped : trial;
  ft = touching ? next : 0.0;
  return PairForce{touching ? fn_el : 0.0, fn_v, ft, n, li, lj, h, touching, touching && over};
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

// Grain-wall contact (SPEC §5b): the law above with the wall as partner i, of
// zero radius and no rotation, at the foot of the grain on the wall: nw is the
// wall's inward normal (from the wall to the grain), d the distance of the
// grain centre from the wall (h = r - d), dv the grain's velocity relative to
// the wall, c = 2 zeta sqrt(kn m) with the grain's mass. Force on the grain:
// (fn_el + fn_v) nw + ft t; torque -lj ft. Valid for any d < r, also d <= 0.
template <LeverArm Lever>
inline PairForce wall_force(Vec2 nw, double d, double r, Vec2 dv_half, Vec2 dv_pred,
                            double w_grain, double kn, double kt, double mu, double c, double dt,
                            double& ft) {
  PairForce f;
  f.n = nw;
  f.h = r - d;
  f.touching = true;
  const Vec2 t = perp(nw);
  f.li = 0.0;
  f.lj = Lever == LeverArm::contact_point ? r - 0.5 * f.h : r;
  f.fn_el = kn * f.h;
  const double vn = dot(dv_pred, nw);
  f.fn_v = -c * vn;
  const double avn = std::abs(vn) * dt;
  if (avn > 0.0 && f.h < 0.5 * avn) f.fn_v *= 0.5 + f.h / avn;
  const double vt = dot(dv_half, t) - w_grain * f.lj;
  double trial = ft - kt * vt * dt;
  const double limit = mu * f.fn_el;
  if (std::abs(trial) > limit) {
    trial = std::copysign(limit, trial);
    f.sliding = limit > 0.0;  // a frictionless wall has no tangential force, not a sliding one
  }
  ft = trial;
  f.ft = trial;
  return f;
}

// Viscous share of a grain apart from a wall (gap d - r >= 0) that touched it
// during part of the step (approaching or just separated): weight
// 1/2 + (r - d)/(|v_n| dt) when positive, as listed_pair_force for a pair apart.
inline double wall_boundary_viscous_force(Vec2 nw, double d, double r, Vec2 dv_pred, double c,
                                          double dt) {
  const double vn = dot(dv_pred, nw);
  const double w = 0.5 + (r - d) / (std::abs(vn) * dt);
  return w > 0.0 ? -w * c * vn : 0.0;
}

}  // namespace grains
