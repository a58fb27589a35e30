// The static method (docs/model.md §8), first part: the contact network of an
// equilibrium state as a network of elastoplastic elements, and the Jacobian
// of the grains' net forces and torques with respect to their displacement and
// rotation increments, assembled in closed form.
//
// Unknowns: q = (Δu_x, Δu_y, Δθ) per grain, 3 k .. 3 k + 2 (rattlers included
// here; the solver removes them and the rigid translation). For a contact
// between i and j (branch r = r_j − r_i, d = |r|, n = r/d, t = perp(n),
// h = R_i + R_j − d, relative displacement δ = Δu_j − Δu_i), force on j
//   f = F_N n + F_T t,  F_N = K_N h,
//   elastic: F_T = F_T0 − K_T (δ·t − l_i Δθ_i − l_j Δθ_j)
//   sliding: F_T = s mu F_N   (s the sign of F_T0: the row is ±mu times the normal row)
// and torques −l_i F_T on i, −l_j F_T on j. Differentiating at q = 0:
//   df/dδ = −K_N n nᵀ + (F_N/d) t tᵀ − (F_T/d) n tᵀ + t dF_T/dδ
//   dF_T/dδ = −K_T tᵀ (elastic) or −s mu K_N nᵀ (sliding)
// (the middle terms are the geometric stiffness of the pre-existing forces:
// the rotation of the normal and the tangent), and with lever arms
// l = R − h/2 (contact_point) the torques also change as dl/dδ = nᵀ/2.
// The matrix is symmetric only without sliding contacts.
//
// Periodic cell: each stress-controlled side a adds an unknown, the strain
// increment ε_a = ΔL_a / L_a (columns and rows 3 N, 3 N + 1 in axis order),
// and a stress-controlled tilt the shear unknown τ = ΔT / L_2 (the next
// column and row). Grains then move by their fluctuating increments plus the
// affine field of the new cell h' (its tilt T + τ L_2, the sides L_a (1 +
// ε_a)): a branch vector becomes r = r0 + (ε_1 r̃_x + τ r0_y, ε_2 r0_y) + δ
// with r̃_x = r0_x − T r0_y / L_2 (= L_1 Δs_x; r0_x for the rectangle). The
// side's equation is the virial balance R_a = Σ_c f_a r_a − A σ^ext_a = 0
// with A = A0 (1+ε_1)(1+ε_2), the tilt's R_12 = Σ_c (f_x r_y + f_y r_x)/2 −
// A σ^ext_12 (the symmetric Love–Weber shear stress the dynamic cell
// balances).
#pragma once
#include <Eigen/Sparse>
#include <cstdint>
#include <vector>

#include "grains/core/vec2.hpp"
#include "grains/params.hpp"

namespace grains {

class System;

struct StaticContact {
  std::uint32_t i = 0, j = 0;  // internal grain indices
  std::uint32_t pair = 0;      // its entry in the System's pair list
  Vec2 r0;                     // branch vector r_j − r_i (periodic image) at the state
  double ri = 0.0, rj = 0.0;
  double ft0 = 0.0;            // tangential force at the state
  bool sliding = false;        // at the Coulomb limit, F_T = sign(ft0) mu F_N
  // The state's values (a solve's status checks change ft0 and sliding).
  double ft_start = 0.0;
  bool sliding_start = false;
};

// A grain touching a wall (docs/model.md §5b): the wall as a partner of zero radius
// whose inward normal nw = ±e_a does not turn; h = r − d with d the distance
// of the grain's centre from the wall; slip t·Δu − l Δθ (t = perp(nw)).
struct StaticWallContact {
  std::uint32_t k = 0;  // internal grain index
  int w = 0;            // kLeft, kRight, kBottom, kTop
  double d0 = 0.0;      // distance of the centre from the wall at the state
  double r = 0.0;
  double ft0 = 0.0;
  bool sliding = false;  // at its cone, F_T = sign(ft0) wall_mu F_N (always, for wall_mu = 0)
  double ft_start = 0.0;
  bool sliding_start = false;
};

struct StaticNetwork {
  std::size_t grains = 0;
  double kn = 0.0, kt = 0.0, mu = 0.0;
  LeverArm lever = LeverArm::radius;
  std::vector<StaticContact> contacts;
  // Listed pairs that are apart (within the Verlet skin): candidates for new
  // contacts when an increment closes their gap.
  std::vector<StaticContact> gaps;
  // Walls: contacts, grains within reach of a wall (candidates), and the
  // stress-controlled walls as unknowns (their position increments, along
  // +e_a). With frictionless walls, where both walls of an axis are stress
  // controlled the lower one is held (it removes the rigid translation along
  // the axis; its balance follows from the others'); frictional walls hold the
  // translation themselves, and the side walls' friction enters the balance
  // of the lower wall, which is then an unknown too. No grain is pinned.
  bool walls = false;
  double wall_mu = 0.0;
  std::vector<StaticWallContact> wall_contacts, wall_gaps;
  bool wall_dof[4] = {false, false, false, false};
  double wall_target[4] = {0.0, 0.0, 0.0, 0.0};  // prescribed stress of each wall
  double wall_pos[4] = {0.0, 0.0, 0.0, 0.0};     // positions at the state
  bool cell_dof[2] = {false, false};  // stress-controlled sides of a periodic cell
  double area = 0.0;                  // A0
  double sigma_ext[2] = {0.0, 0.0};   // prescribed stresses of those sides
  bool shear_dof = false;             // a stress-controlled tilt
  double sigma_ext12 = 0.0;           // its prescribed shear stress
  double tilt = 0.0, length2 = 1.0;   // T and L_2 at the state (r̃_x = r0_x − T r0_y / L_2)
  // Grains left out of the last solve (static_increment): empty before one.
  std::vector<std::uint8_t> rattler;
  // Local mechanisms (docs/model.md §8) held by static_increment: per grain
  // kHeldNone, kHeldRotation (a grain free to spin: every contact slides and
  // none can stick) or kHeldGrain (a grain or a few carrying a zero mode of
  // the stiffness on their own). A held unknown leaves the solve (its row is
  // decoupled, its increment 0) while the grain's contacts stay in the
  // network, so that its neighbours feel its forces. Empty: none held.
  std::vector<std::uint8_t> held;
  static constexpr std::uint8_t kHeldNone = 0, kHeldRotation = 1, kHeldGrain = 2;
  // Whether unknown d (< 3 grains) is held.
  bool is_held(std::size_t d) const {
    if (held.empty() || d >= 3 * grains) return false;
    const std::uint8_t h = held[d / 3];
    return h == kHeldGrain || (h == kHeldRotation && d % 3 == 2);
  }
  // Constant external forces on the grains at the state (fx, fy per grain;
  // empty: none), part of the residual.
  std::vector<double> external;
  std::size_t dofs() const {
    return 3 * grains + cell_dof[0] + cell_dof[1] + shear_dof + wall_dof[0] + wall_dof[1] +
           wall_dof[2] + wall_dof[3];
  }
  // Index of the unknown ε_a (requires cell_dof[a]).
  std::size_t cell_index(int a) const { return 3 * grains + (a == 1 && cell_dof[0] ? 1 : 0); }
  // Index of the shear unknown τ (requires shear_dof).
  std::size_t shear_index() const { return 3 * grains + cell_dof[0] + cell_dof[1]; }
  // The cell unknowns in dq: ε_1, ε_2, τ (0 where they are not unknowns).
  struct CellStrain {
    double e1 = 0.0, e2 = 0.0, tau = 0.0;
  };
  CellStrain cell_strain(const std::vector<double>& dq) const {
    return {cell_dof[0] ? dq[cell_index(0)] : 0.0, cell_dof[1] ? dq[cell_index(1)] : 0.0,
            shear_dof ? dq[shear_index()] : 0.0};
  }
  // r̃_x = r0_x − T r0_y / L_2 of a branch (r0_x exactly for the rectangle).
  double rtilde_x(const Vec2& r0) const { return r0.x - tilt * (r0.y / length2); }
  // δ of a contact (i, j, r0) under dq of a sheared cell: Δu_j − Δu_i plus
  // the affine field. The rectangle's callers keep their own expression
  // written out at the call (through this function, even with the zero
  // terms left out, the compiler rounds it otherwise: hybrid runs took
  // another realization).
  Vec2 contact_delta(std::uint32_t i, std::uint32_t j, const Vec2& r0, const std::vector<double>& dq,
                     const CellStrain& e) const {
    return {dq[3 * j] - dq[3 * i] + e.e1 * rtilde_x(r0) + e.tau * r0.y,
            dq[3 * j + 1] - dq[3 * i + 1] + e.e2 * r0.y};
  }
  // Index of the unknown position increment of wall w (requires wall_dof[w]).
  std::size_t wall_index(int w) const {
    std::size_t k = 3 * grains + cell_dof[0] + cell_dof[1] + shear_dof;
    for (int v = 0; v < w; ++v) k += wall_dof[v];
    return k;
  }
  // The side of the box the load of wall w acts on (between the other axis' walls).
  double wall_face(int w) const { return w < 2 ? wall_pos[3] - wall_pos[2] : wall_pos[1] - wall_pos[0]; }
};

// The touching contacts of the system's current state, with their statuses
// (sliding as flagged by the last force evaluation), and the stress-controlled
// sides of a periodic cell as unknowns.
StaticNetwork static_network(const System& sys);

// A wall contact moved by the increments dq: distance, overlap, lever arm,
// slip t·Δu − l Δθ, and the wall's inward normal.
struct WallMotion {
  Vec2 nw;
  double d = 0.0, h = 0.0, l = 0.0, slip = 0.0;
};
WallMotion wall_motion(const StaticNetwork& net, const StaticWallContact& c,
                       const std::vector<double>& dq);

// Moves the system by the increments dq of a solved increment: positions
// (fluctuating increments in the new cell plus the affine field), rotations,
// stress-controlled cell sides and their target stresses (sigma_ext +
// delta_sigma), and every contact's tangential force (elastic: F_T0 − K_T slip,
// sliding: ±mu F_N at the new overlap; 0 for contacts no longer in net).
// Velocities are set to zero. Rattlers (left out of the solve) are then moved
// off their overlaps (settle_rattlers), and the System evaluates its forces.
// dforce (fx, fy per grain; null: none): increments of the external forces,
// added to the grains' ext_fx, ext_fy (not to rattlers': a solve leaves them
// out, they could not carry them).
void apply_increment(System& sys, const StaticNetwork& net, const std::vector<double>& dq,
                     const double delta_sigma[2], const std::vector<double>* dforce = nullptr);

// A rattler (fewer than two contacts with non-rattlers) carries no force at
// equilibrium: moves every rattler that overlaps a grain just beyond touching
// along the contact normal (half each when both are rattlers; a grain with
// several overlaps by the mean of its pushes), pass after pass until none
// overlaps or passes run out (grains jammed in a cage too small for them then
// share their overlaps out and join the network).
// Rattlers are those of the current contacts, the grains flagged in also (if
// not empty: the grains a solve left out, which may still touch two), and any
// grain being settled in an earlier pass (pushed off one grain onto two, it
// is caught in a cage, not held). Call compute_forces afterwards.
void settle_rattlers(System& sys, const std::vector<std::uint8_t>& also = {}, int passes = 200);

// dR/dq: rows and columns 3 k + {0, 1, 2} for grain k (forces x, y, torque),
// then one per cell unknown.
Eigen::SparseMatrix<double> force_jacobian(const StaticNetwork& net);

// The net contact forces and torques (3 per grain) at increments q, with every
// contact evaluated by the dynamic code's kernel (contact_force: the same
// geometry and tangential update, q playing the displacement increment of a
// step of dt = 1) and its status kept (elastic contacts never projected,
// sliding ones always). Its finite differences are what force_jacobian
// assembles in closed form.
// Returns the residuals R (net.dofs() values): forces, torques, cell balances.
std::vector<double> network_forces(const StaticNetwork& net, const std::vector<double>& q);

}  // namespace grains
