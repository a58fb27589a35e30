// Two-component vector: the one place where the 2D geometry lives.
// A 3D variant adds Vec3 beside it; kernels are written with dot(), norm() and
// the contact tangent so that only the tangent and the angular velocity change.
#pragma once
#include <cmath>

namespace grains {

struct Vec2 {
  double x = 0.0;
  double y = 0.0;
};

inline constexpr Vec2 operator+(Vec2 a, Vec2 b) { return {a.x + b.x, a.y + b.y}; }
inline constexpr Vec2 operator-(Vec2 a, Vec2 b) { return {a.x - b.x, a.y - b.y}; }
inline constexpr Vec2 operator*(double s, Vec2 a) { return {s * a.x, s * a.y}; }
inline constexpr double dot(Vec2 a, Vec2 b) { return a.x * b.x + a.y * b.y; }
inline double norm(Vec2 a) { return std::sqrt(dot(a, a)); }
// In-plane tangent of docs/model.md §3: t = (-n_y, n_x), i.e. n rotated by +90 degrees.
inline constexpr Vec2 perp(Vec2 n) { return {-n.y, n.x}; }

}  // namespace grains
