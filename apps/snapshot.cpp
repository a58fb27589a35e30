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
  const std::size_t nc = contact_count(sys);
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
  s.rattler = rattlers_by_id(sys);
  return s;
}

void write_sample_h5(const std::filesystem::path& path, const System& sys, const io::Attributes& attrs) {
  io::write_sample_h5(path, sys.export_header(), sys.grains().size(),
                      [&](GrainField f, std::span<double> v) { sys.export_field(f, v); }, attrs);
}

std::vector<std::uint8_t> rattlers_by_id(const System& sys) {
  const Grains& g = sys.grains();
  // The same set in either order (peeling the grains of fewer than two
  // contacts ends in one set whatever the order).
  const std::vector<std::uint8_t> r = state_rattlers(sys);
  std::vector<std::uint8_t> out(g.size());
  for (std::size_t k = 0; k < g.size(); ++k) out[g.id[k]] = r[k];
  return out;
}

io::VtkFrame vtk_frame(const System& sys, std::span<const std::uint8_t> rattler,
                       std::span<const std::uint32_t> id) {
  io::VtkFrame f;
  const Cell& c = sys.cell();
  f.lx = c.length[0];
  f.ly = c.length[1];
  f.tilt = c.tilt;
  f.grains = sys.grains().size();
  f.fill = [&sys](GrainField field, std::span<double> out) { sys.export_field(field, out); };
  f.rattler = rattler;
  f.id = id;
  f.contacts = contact_count(sys);
  f.each_contact = [&sys](const std::function<void(const io::VtkContact&)>& visit) {
    const Grains& g = sys.grains();
    for_each_contact(sys, [&](std::uint32_t i, std::uint32_t j, std::size_t, double h, Vec2 nn, double fn_el,
                              double, double ft, std::uint8_t sliding) {
      const double d = g.radius()[i] + g.radius()[j] - h;  // |r_ij|
      const Vec2 ri = sys.exported_position(i);
      visit({g.id[i], g.id[j], ri.x, ri.y, nn.x * d, nn.y * d, fn_el, ft, sliding});
    });
  };
  return f;
}

}  // namespace grains::app
