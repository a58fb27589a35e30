// State of the grains and of the periodic cell, structure-of-arrays.
//
// Positions are fractional coordinates s in the rectangular cell of sides
// L = (L_1, L_2): r = (L_1 s_x, L_2 s_y). Velocities are the fluctuating part u
// of SPEC §5a: v = u + D r, D = diag(Ldot_1/L_1, Ldot_2/L_2), so that
// ds/dt = u / L and the cell deformation carries the grains affinely.
// Between neighbour-list rebuilds s is not wrapped (pair image shifts stay
// valid); at each rebuild it is wrapped into [0, 1).
#pragma once
#include <cstdint>
#include <vector>

#include "grains/core/vec2.hpp"

namespace grains {

struct Grains {
  std::vector<double> sx, sy;          // fractional coordinates
  std::vector<double> ux, uy;          // fluctuating velocity (half step inside a step)
  std::vector<double> vpx, vpy;        // predicted velocity at the force evaluation
  std::vector<double> omega, theta;    // angular velocity, rotation angle
  std::vector<double> fx, fy, torque;  // net force and torque (contacts + external)
  std::vector<double> fx_prev, fy_prev;  // net force of the step before (velocity predictor)
  std::vector<double> ext_fx, ext_fy;  // constant external forces (perturbation tests)
  std::vector<double> radius, mass, inv_mass, inv_inertia;
  std::vector<std::uint32_t> id;       // stable id: index in the input order

  std::size_t size() const { return radius.size(); }
  void resize(std::size_t n);
};

enum class AxisControl { strain, stress };

// Rectangular periodic cell; axis 0 = "1" (lateral), axis 1 = "2" (axial).
struct Cell {
  double length[2] = {1.0, 1.0};
  double velocity[2] = {0.0, 0.0};      // dL/dt (half step inside a step)
  double acceleration[2] = {0.0, 0.0};  // d2L/dt2 of a stress-controlled side
  AxisControl control[2] = {AxisControl::strain, AxisControl::strain};
  double target_stress[2] = {0.0, 0.0};  // sigma^ext of a stress-controlled side
  double mass = 1.0;                     // M_cell
  double area() const { return length[0] * length[1]; }
};

// A grain-grain pair of the Verlet list (half list, i < j, CSR by i).
// The pair table is the single owner of the tangential history ft.
struct PairList {
  std::vector<std::uint32_t> start;  // row i occupies [start[i], start[i+1])
  std::vector<std::uint32_t> i;  // row of each pair (for the flat loop over pairs)
  std::vector<std::uint32_t> j;
  std::vector<std::int8_t> shift_x, shift_y;  // periodic image of j: s_j + shift
  std::vector<double> damp;   // 2 zeta sqrt(K_N m_i m_j / (m_i + m_j))
  std::vector<double> ft;     // tangential force history (scalar along t)
  std::vector<std::uint8_t> sliding;  // Coulomb projection applied in the last step
  std::size_t size() const { return j.size(); }
};

}  // namespace grains
