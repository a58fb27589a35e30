// EngineState <-> named arrays and attributes; see checkpoint.hpp.
#include "io/checkpoint.hpp"

#include <fmt/format.h>

#include <array>
#include <type_traits>

namespace grains::io {
namespace {

constexpr const char* kPrefix = "engine_";

std::string key(const char* name) { return std::string(kPrefix) + name; }

template <class T>
const std::vector<T>& array(const ArraysFile& f, const std::filesystem::path& path, const char* name) {
  const auto it = f.arrays.find(key(name));
  if (it == f.arrays.end()) {
    throw IoError(fmt::format("{}: checkpoint entry '{}' is missing", path.string(), key(name)));
  }
  const auto* v = std::get_if<std::vector<T>>(&it->second);
  if (!v) throw IoError(fmt::format("{}: checkpoint entry '{}' has the wrong type", path.string(), key(name)));
  return *v;
}

template <class T>
T scalar(const ArraysFile& f, const std::filesystem::path& path, const char* name) {
  const auto it = f.attributes.find(key(name));
  const T* v = it == f.attributes.end() ? nullptr : std::get_if<T>(&it->second);
  if (!v) {
    throw IoError(fmt::format("{}: checkpoint attribute '{}' is missing or of the wrong type",
                              path.string(), key(name)));
  }
  return *v;
}

// The per-grain and per-pair float arrays of the engine, one list for writing
// and reading (G, P const or not).
template <class G, class P>
auto double_entries(G& g, P& pairs) {
  using V = std::conditional_t<std::is_const_v<G>, const std::vector<double>*, std::vector<double>*>;
  return std::array<std::pair<const char*, V>, 17>{{{"sx", &g.sx},
                                                     {"sy", &g.sy},
                                                     {"ux", &g.ux},
                                                     {"uy", &g.uy},
                                                     {"omega", &g.omega},
                                                     {"theta", &g.theta},
                                                     {"fx", &g.fx},
                                                     {"fy", &g.fy},
                                                     {"torque", &g.torque},
                                                     {"fx_prev", &g.fx_prev},
                                                     {"fy_prev", &g.fy_prev},
                                                     {"fx_prev2", &g.fx_prev2},
                                                     {"fy_prev2", &g.fy_prev2},
                                                     {"ext_fx", &g.ext_fx},
                                                     {"ext_fy", &g.ext_fy},
                                                     {"radius", &g.radius},
                                                     {"pair_ft", &pairs.ft}}};
}

}  // namespace

void write_checkpoint(const std::filesystem::path& path, const Checkpoint& c) {
  const EngineState& e = c.engine;
  const Grains& g = e.grains;
  Arrays a = c.arrays;
  Attributes at = c.attributes;
  for (const auto& [name, v] : c.arrays) {
    if (name.starts_with(kPrefix)) throw IoError(fmt::format("{}: reserved checkpoint entry '{}'", path.string(), name));
  }
  for (const auto& [name, v] : c.attributes) {
    if (name.starts_with(kPrefix)) throw IoError(fmt::format("{}: reserved checkpoint attribute '{}'", path.string(), name));
  }
  for (const auto& [name, v] : double_entries(g, e.pairs)) a[key(name)] = *v;
  a[key("id")] = g.id;
  a[key("pair_start")] = e.pairs.start;
  a[key("pair_i")] = e.pairs.i;
  a[key("pair_j")] = e.pairs.j;
  a[key("pair_shift_x")] = e.pairs.shift_x;
  a[key("pair_shift_y")] = e.pairs.shift_y;
  a[key("pair_sliding")] = e.pairs.sliding;
  const Cell& cl = e.cell;
  a[key("cell")] = std::vector<double>{cl.length[0], cl.length[1], cl.velocity[0], cl.velocity[1],
                                       cl.acceleration[0], cl.acceleration[1],
                                       cl.target_stress[0], cl.target_stress[1], cl.mass};
  a[key("cell_control")] = std::vector<std::int64_t>{
      cl.control[0] == AxisControl::stress ? 1 : 0, cl.control[1] == AxisControl::stress ? 1 : 0};
  {
    std::vector<double> walls;
    std::vector<std::int64_t> wctl;
    for (const Wall& w : cl.wall) {
      walls.insert(walls.end(), {w.position, w.velocity, w.acceleration, w.vpred, w.target_stress,
                                 w.mass, w.force});
      wctl.push_back(w.control == AxisControl::stress ? 1 : 0);
    }
    a[key("walls")] = walls;
    a[key("walls_control")] = wctl;
    at[key("walls_on")] = static_cast<std::int64_t>(cl.walls ? 1 : 0);
    for (int w = 0; w < 4; ++w) a[key(("wall_ft" + std::to_string(w)).c_str())] = g.wall_ft[w];
  }
  // Slot 1 held the largest predicted speed (no longer used): written as 0, ignored.
  a[key("bounds")] = std::vector<double>{e.max_disp, 0.0, e.drift_bound[0], e.drift_bound[1],
                                         e.build_length[0], e.build_length[1], e.vpred_cell[0],
                                         e.vpred_cell[1], e.mid_length[0], e.mid_length[1]};
  a[key("stress")] = std::vector<double>{e.stress.xx, e.stress.yy, e.stress.xy,
                                         e.contact_stress.xx, e.contact_stress.yy,
                                         e.contact_stress.xy};
  at[key("time")] = e.time;
  at[key("dt")] = e.dt;
  at[key("mu")] = e.mu;
  at[key("steps")] = static_cast<std::int64_t>(e.steps);
  at[key("rebuilds")] = static_cast<std::int64_t>(e.rebuilds);
  at[key("flags")] = static_cast<std::int64_t>(e.flags);
  at[key("force_rebuild")] = static_cast<std::int64_t>(e.force_rebuild ? 1 : 0);
  at[key("format")] = std::string(kCheckpointFormat);
  at[key("format_version")] = kCheckpointVersion;
  write_arrays_h5(path, a, at);
}

Checkpoint read_checkpoint(const std::filesystem::path& path) {
  ArraysFile f = read_arrays_h5(path);
  const auto format = f.attributes.find(key("format"));
  if (format == f.attributes.end() || std::get_if<std::string>(&format->second) == nullptr ||
      std::get<std::string>(format->second) != kCheckpointFormat) {
    throw IoError(fmt::format("{}: not a grains checkpoint", path.string()));
  }
  if (scalar<std::int64_t>(f, path, "format_version") > kCheckpointVersion) {
    throw IoError(fmt::format("{}: checkpoint written by a newer grains", path.string()));
  }
  Checkpoint c;
  EngineState& e = c.engine;
  Grains& g = e.grains;
  const auto doubles = double_entries(g, e.pairs);
  for (const auto& [name, v] : doubles) *v = array<double>(f, path, name);
  g.id = array<std::uint32_t>(f, path, "id");
  const std::size_t n = g.radius.size();
  for (const auto& [name, v] : doubles) {
    if (std::string_view(name) != "pair_ft" && v->size() != n) {
      throw IoError(fmt::format("{}: checkpoint entry '{}' has {} values for {} grains",
                                path.string(), key(name), v->size(), n));
    }
  }
  if (g.id.size() != n) throw IoError(fmt::format("{}: checkpoint ids do not match the grains", path.string()));
  e.pairs.start = array<std::uint32_t>(f, path, "pair_start");
  e.pairs.i = array<std::uint32_t>(f, path, "pair_i");
  e.pairs.j = array<std::uint32_t>(f, path, "pair_j");
  e.pairs.shift_x = array<std::int8_t>(f, path, "pair_shift_x");
  e.pairs.shift_y = array<std::int8_t>(f, path, "pair_shift_y");
  e.pairs.sliding = array<std::uint8_t>(f, path, "pair_sliding");
  const auto& cl = array<double>(f, path, "cell");
  const auto& ctl = array<std::int64_t>(f, path, "cell_control");
  const auto& b = array<double>(f, path, "bounds");
  const auto& st = array<double>(f, path, "stress");
  if (cl.size() != 9 || ctl.size() != 2 || b.size() != 10 || st.size() != 6) {
    throw IoError(fmt::format("{}: checkpoint cell or bounds entries have the wrong size", path.string()));
  }
  Cell& c0 = e.cell;
  for (int a = 0; a < 2; ++a) {
    c0.length[a] = cl[a];
    c0.velocity[a] = cl[2 + a];
    c0.acceleration[a] = cl[4 + a];
    c0.target_stress[a] = cl[6 + a];
    c0.control[a] = ctl[a] ? AxisControl::stress : AxisControl::strain;
  }
  c0.mass = cl[8];
  c0.walls = scalar<std::int64_t>(f, path, "walls_on") != 0;
  const auto& walls = array<double>(f, path, "walls");
  const auto& wctl = array<std::int64_t>(f, path, "walls_control");
  if (walls.size() != 28 || wctl.size() != 4) {
    throw IoError(fmt::format("{}: checkpoint wall entries have the wrong size", path.string()));
  }
  for (int w = 0; w < 4; ++w) {
    Wall& wl = c0.wall[w];
    const double* v = walls.data() + 7 * w;
    wl.position = v[0];
    wl.velocity = v[1];
    wl.acceleration = v[2];
    wl.vpred = v[3];
    wl.target_stress = v[4];
    wl.mass = v[5];
    wl.force = v[6];
    wl.control = wctl[w] ? AxisControl::stress : AxisControl::strain;
    g.wall_ft[w] = array<double>(f, path, ("wall_ft" + std::to_string(w)).c_str());
    if (g.wall_ft[w].size() != n) {
      throw IoError(fmt::format("{}: checkpoint wall histories do not match the grains", path.string()));
    }
  }
  e.max_disp = b[0];
  for (int a = 0; a < 2; ++a) {
    e.drift_bound[a] = b[2 + a];
    e.build_length[a] = b[4 + a];
    e.vpred_cell[a] = b[6 + a];
    e.mid_length[a] = b[8 + a];
  }
  e.stress = {st[0], st[1], st[2]};
  e.contact_stress = {st[3], st[4], st[5]};
  e.time = scalar<double>(f, path, "time");
  e.dt = scalar<double>(f, path, "dt");
  e.mu = scalar<double>(f, path, "mu");
  e.steps = static_cast<std::uint64_t>(scalar<std::int64_t>(f, path, "steps"));
  e.rebuilds = static_cast<std::uint64_t>(scalar<std::int64_t>(f, path, "rebuilds"));
  e.flags = static_cast<unsigned>(scalar<std::int64_t>(f, path, "flags"));
  e.force_rebuild = scalar<std::int64_t>(f, path, "force_rebuild") != 0;
  for (auto& [name, v] : f.arrays) {
    if (!name.starts_with(kPrefix)) c.arrays.emplace(name, std::move(v));
  }
  for (auto& [name, v] : f.attributes) {
    if (!name.starts_with(kPrefix)) c.attributes.emplace(name, std::move(v));
  }
  return c;
}

}  // namespace grains::io
