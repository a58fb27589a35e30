// Sample generation: random diameters (docs/model.md §2) and the granular gas of the
// preparation (docs/model.md §7a) by random sequential addition with a bin grid.
#include "grains/sample.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <utility>

#include "grains/core/error.hpp"

namespace grains {

const std::vector<double>& sample_field(const SampleState& s, GrainField f) {
  switch (f) {
    case GrainField::x: return s.x;
    case GrainField::y: return s.y;
    case GrainField::radius: return s.radius;
    case GrainField::vx: return s.vx;
    case GrainField::vy: return s.vy;
    case GrainField::omega: return s.omega;
    case GrainField::theta: return s.theta;
    case GrainField::wall_ft: return s.wall_ft;
    case GrainField::fx:
    case GrainField::fy: break;
  }
  throw ParameterError("sample: the net force is not an array of a sample");
}

std::vector<double>& sample_field(SampleState& s, GrainField f) {
  return const_cast<std::vector<double>&>(sample_field(std::as_const(s), f));
}

void SampleState::resize(std::size_t n) {
  x.resize(n);
  y.resize(n);
  radius.resize(n);
  vx.assign(n, 0.0);
  vy.assign(n, 0.0);
  omega.assign(n, 0.0);
  theta.assign(n, 0.0);
  contact_i.clear();
  contact_j.clear();
  contact_ft.clear();
  wall_ft.clear();
}

void SampleState::validate() const {
  const std::size_t n = radius.size();
  require(n >= 2, "sample.n", n, ">= 2");
  require(std::isfinite(lx) && lx > 0.0, "sample.lx", lx, "> 0");
  require(std::isfinite(ly) && ly > 0.0, "sample.ly", ly, "> 0");
  require(std::isfinite(tilt) && std::abs(tilt) <= lx, "sample.tilt", tilt,
          "in [-L_1, L_1] = [" + format_value(-lx) + ", " + format_value(lx) + "]");
  require(std::isfinite(vtilt), "sample.vtilt", vtilt, "finite");
  require(!walls || (tilt == 0.0 && vtilt == 0.0), "sample.tilt", tilt,
          "0 between walls (a walled box is rectangular)");
  auto same = [n](std::size_t m) { return m == n; };
  if (!same(x.size()) || !same(y.size()) || !same(vx.size()) || !same(vy.size()) ||
      !same(omega.size()) || !same(theta.size())) {
    throw ParameterError("sample: per-grain arrays must all have " + std::to_string(n) + " entries");
  }
  if (contact_i.size() != contact_j.size() || contact_i.size() != contact_ft.size()) {
    throw ParameterError("sample: contact_i, contact_j and contact_ft must have equal sizes");
  }
  if (!wall_ft.empty() && (!walls || wall_ft.size() != 4 * n)) {
    throw ParameterError("sample: wall_ft must be empty or, with walls, have 4 x " +
                         std::to_string(n) + " entries (it has " + std::to_string(wall_ft.size()) +
                         (walls ? ")" : ", and the sample has no walls)"));
  }
  double rmax = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    // Keys are built only for a failing grain (this runs on every sample load).
    auto key = [k](const char* name, const char* part) {
      return std::string("sample.") + name + "[" + std::to_string(k) + "]" + part;
    };
    if (!(std::isfinite(radius[k]) && radius[k] > 0.0)) require(false, key("radius", ""), radius[k], "> 0");
    // (the sheared cell's row at height y starts at T y / L_2)
    const double x0 = tilt * (y[k] / ly);
    if (!(x[k] - x0 >= 0.0 && x[k] - x0 < lx)) {
      require(false, key("position", ".x"), x[k],
              tilt == 0.0 ? "in [0, L_1) = [0, " + format_value(lx) + ")"
                          : "in [T y / L_2, T y / L_2 + L_1) = [" + format_value(x0) + ", " +
                                format_value(x0 + lx) + ") (a sheared cell of tilt T = " +
                                format_value(tilt) + ")");
    }
    if (!(y[k] >= 0.0 && y[k] < ly)) {
      require(false, key("position", ".y"), y[k], "in [0, L_2) = [0, " + format_value(ly) + ")");
    }
    rmax = std::max(rmax, radius[k]);
  }
  for (std::size_t c = 0; c < contact_i.size(); ++c) {
    require(contact_i[c] < n && contact_j[c] < n && contact_i[c] != contact_j[c],
            "sample.contact[" + std::to_string(c) + "]", contact_i[c], "a pair of distinct grains < n");
  }
  require(std::min(lx, ly) > 4.0 * rmax, "sample.cell", std::min(lx, ly),
          "larger than 4 times the largest radius");
  if (walls) {
    const double len[2] = {lx, ly};
    for (int a = 0; a < 2; ++a) {
      const double lo = wall_position[2 * a], hi = wall_position[2 * a + 1];
      const std::string name = a == 0 ? "sample.walls.left/right" : "sample.walls.bottom/top";
      require(std::isfinite(lo) && std::isfinite(hi) && 0.0 < lo && lo < hi && hi < len[a], name,
              lo, "0 < lower < upper < container side " + format_value(len[a]));
    }
    for (std::size_t k = 0; k < n; ++k) {
      if (!(x[k] > wall_position[0] && x[k] < wall_position[1] && y[k] > wall_position[2] &&
            y[k] < wall_position[3])) {
        require(false, "sample.position[" + std::to_string(k) + "]", x[k],
                "inside the walls (centre between left/right and bottom/top)");
      }
    }
  }
}

std::vector<double> random_radii(std::size_t n, Random& rng) {
  std::vector<double> r(n);
  for (auto& v : r) v = 0.5 * rng.uniform(0.5, 1.0);
  return r;
}

SampleState make_gas_in_walls(std::size_t n, double phi, std::uint64_t seed, double margin) {
  require(margin > 0.0 && margin <= 10.0, "margin", margin, "in (0, 10]");
  SampleState s = make_gas(n, phi, seed);
  double lo[2] = {1e300, 1e300}, hi[2] = {-1e300, -1e300};
  for (std::size_t k = 0; k < s.size(); ++k) {
    const double r = s.radius[k];
    lo[0] = std::min(lo[0], s.x[k] - r);
    hi[0] = std::max(hi[0], s.x[k] + r);
    lo[1] = std::min(lo[1], s.y[k] - r);
    hi[1] = std::max(hi[1], s.y[k] + r);
  }
  const double m = margin * std::max(hi[0] - lo[0], hi[1] - lo[1]);
  for (std::size_t k = 0; k < s.size(); ++k) {
    s.x[k] += m - lo[0];
    s.y[k] += m - lo[1];
  }
  s.walls = true;
  s.lx = hi[0] - lo[0] + 2.0 * m;
  s.ly = hi[1] - lo[1] + 2.0 * m;
  s.wall_position[0] = m;
  s.wall_position[1] = m + hi[0] - lo[0];
  s.wall_position[2] = m;
  s.wall_position[3] = m + hi[1] - lo[1];
  return s;
}

SampleState make_gas(std::size_t n, double phi, std::uint64_t seed) {
  check_range(kGasGrains, n, "sample.n");
  check_range(kGasSolidFraction, phi, "preparation.phi_gas");
  Random rng(seed);
  std::vector<double> radii = random_radii(n, rng);
  double solid = 0.0;
  for (double r : radii) solid += std::numbers::pi * r * r;
  const double side = std::sqrt(solid / phi);
  SampleState s;
  s.resize(n);
  s.lx = s.ly = side;
  // Insert the largest disks first (ids keep the draw order).
  std::vector<std::uint32_t> order(n);
  for (std::size_t k = 0; k < n; ++k) order[k] = static_cast<std::uint32_t>(k);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::uint32_t a, std::uint32_t b) { return radii[a] > radii[b]; });
  const double cell = 1.0;  // >= largest diameter
  const int nb = std::max(1, static_cast<int>(side / cell));
  const double bsize = side / nb;
  std::vector<std::vector<std::uint32_t>> bins(static_cast<std::size_t>(nb) * nb);
  auto wrap = [side](double d) { return d - side * std::round(d / side); };
  for (std::uint32_t k : order) {
    const double r = radii[k];
    bool placed = false;
    for (int attempt = 0; attempt < 100000 && !placed; ++attempt) {
      const double px = rng.uniform() * side, py = rng.uniform() * side;
      const int bx = std::min(nb - 1, static_cast<int>(px / bsize));
      const int by = std::min(nb - 1, static_cast<int>(py / bsize));
      bool free = true;
      for (int dy = -1; dy <= 1 && free; ++dy) {
        for (int dx = -1; dx <= 1 && free; ++dx) {
          const int cx = ((bx + dx) % nb + nb) % nb, cy = ((by + dy) % nb + nb) % nb;
          for (std::uint32_t m : bins[static_cast<std::size_t>(cy) * nb + cx]) {
            const double ddx = wrap(s.x[m] - px), ddy = wrap(s.y[m] - py);
            const double c = r + radii[m];
            if (ddx * ddx + ddy * ddy < c * c) {
              free = false;
              break;
            }
          }
        }
      }
      if (free) {
        s.x[k] = px;
        s.y[k] = py;
        s.radius[k] = r;
        bins[static_cast<std::size_t>(by) * nb + bx].push_back(k);
        placed = true;
      }
    }
    if (!placed) throw ParameterError("preparation.phi_gas: could not place all disks at this solid fraction");
  }
  return s;
}

}  // namespace grains
