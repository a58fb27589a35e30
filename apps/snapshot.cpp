// The id-order view of a System; see snapshot.hpp.
#include "snapshot.hpp"

#include "grains/analysis.hpp"

namespace grains::app {

Snapshot make_snapshot(const System& sys) {
  Snapshot s;
  s.state = sys.export_state();
  const Grains& g = sys.grains();
  const std::size_t n = g.size();
  const ContactData cd = contact_data(sys);
  const WallContactData wd = wall_contact_data(sys);
  const std::vector<std::uint8_t> internal = state_rattlers(sys, cd, wd);
  s.fx.resize(n);
  s.fy.resize(n);
  s.rattler.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    s.fx[g.id[k]] = g.fx[k];
    s.fy[g.id[k]] = g.fy[k];
    s.rattler[g.id[k]] = internal[k];
  }
  const std::size_t nc = cd.i.size();
  for (auto* v : {&s.branch_x, &s.branch_y, &s.fn, &s.ft}) v->reserve(nc);
  for (std::size_t c = 0; c < nc; ++c) {
    const double d = g.radius()[cd.i[c]] + g.radius()[cd.j[c]] - cd.h[c];  // |r_ij|
    s.contact_i.push_back(g.id[cd.i[c]]);
    s.contact_j.push_back(g.id[cd.j[c]]);
    s.branch_x.push_back(cd.nx[c] * d);
    s.branch_y.push_back(cd.ny[c] * d);
    s.fn.push_back(cd.fn_el[c]);
    s.ft.push_back(cd.ft[c]);
    s.sliding.push_back(cd.sliding[c]);
  }
  for (std::size_t c = 0; c < wd.grain.size(); ++c) {
    s.wall_grain.push_back(g.id[wd.grain[c]]);
    s.wall.push_back(wd.wall[c]);
    s.wall_d.push_back(wd.d[c]);
    s.wall_fn.push_back(wd.fn_el[c]);
    s.wall_sliding.push_back(wd.sliding[c]);
  }
  return s;
}

}  // namespace grains::app
