// The id-order view of a System; see snapshot.hpp.
#include "snapshot.hpp"

#include "grains/analysis.hpp"

namespace grains::app {

Snapshot make_snapshot(const System& sys) {
  Snapshot s;
  s.state = sys.export_state();
  const Grains& g = sys.grains();
  const std::size_t n = g.size();
  s.fx.resize(n);
  s.fy.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    s.fx[g.id[k]] = g.fx[k];
    s.fy[g.id[k]] = g.fy[k];
  }
  // The contacts straight into the snapshot's arrays (no contact table), of
  // their exact size (a first pass counts them).
  std::size_t nc = 0;
  for_each_contact(sys, [&](auto&&...) { ++nc; });
  s.contact_i.reserve(nc);
  s.contact_j.reserve(nc);
  for (auto* v : {&s.branch_x, &s.branch_y, &s.fn, &s.ft}) v->reserve(nc);
  s.sliding.reserve(nc);
  for_each_contact(sys, [&](std::uint32_t i, std::uint32_t j, std::size_t, double h, Vec2 nn, double fn_el,
                            double, double ft, std::uint8_t sliding) {
    const double d = g.radius()[i] + g.radius()[j] - h;  // |r_ij|
    s.contact_i.push_back(g.id[i]);
    s.contact_j.push_back(g.id[j]);
    s.branch_x.push_back(nn.x * d);
    s.branch_y.push_back(nn.y * d);
    s.fn.push_back(fn_el);
    s.ft.push_back(ft);
    s.sliding.push_back(sliding);
  });
  const WallContactData wd = wall_contact_data(sys);
  for (std::size_t c = 0; c < wd.grain.size(); ++c) {
    s.wall_grain.push_back(g.id[wd.grain[c]]);
    s.wall.push_back(wd.wall[c]);
    s.wall_d.push_back(wd.d[c]);
    s.wall_fn.push_back(wd.fn_el[c]);
    s.wall_sliding.push_back(wd.sliding[c]);
  }
  // The rattlers from the contacts by id (the same set: peeling the grains
  // of fewer than two contacts ends in one set whatever the order).
  std::vector<std::uint32_t> wall_degree(n, 0);
  for (const std::uint32_t k : s.wall_grain) ++wall_degree[k];
  s.rattler = find_rattlers(n, s.contact_i, s.contact_j, &wall_degree);
  return s;
}

}  // namespace grains::app
