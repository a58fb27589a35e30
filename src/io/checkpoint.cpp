// Checkpoint <-> named arrays and attributes; see checkpoint.hpp.
//
// One table, checkpoint_fields(), lists every scalar and array of a
// checkpoint with its name in the file; write and read both walk it, as they
// walk Grains::for_each_array for the per-grain arrays and pair_arrays() for
// the Verlet list. The engine's entries are prefixed "engine_"; the run's
// are not (the names of format version 1, which older checkpoints have).
#include "io/checkpoint.hpp"

#include <fmt/format.h>

#include <optional>
#include <span>
#include <stdexcept>
#include <string_view>
#include <type_traits>
#include <variant>

namespace grains::io {
namespace {

using C = Checkpoint;

// References into a Checkpoint. Writing goes through them too, on a
// const_cast of the checkpoint being written: nothing is modified.
using RealRef = double& (*)(C&);
struct IntRef {
  std::int64_t (*get)(const C&);
  void (*set)(C&, std::int64_t);
};
using TextRef = std::string& (*)(C&);
struct RealPack {  // several reals as one array (the order is the format)
  std::vector<RealRef> members;
};
struct IntPack {
  std::vector<IntRef> members;
};
using RealVec = std::vector<double>& (*)(C&);
using IntVec = std::vector<std::int64_t>& (*)(C&);

using Ref = std::variant<RealRef, IntRef, TextRef, RealPack, IntPack, RealVec, IntVec>;

struct Entry {
  const char* name;
  Ref ref;
  // Absent from a file: the field keeps its default (entries added after
  // format version 1 must be optional).
  bool optional = false;
};

#define GRAINS_REAL(path) RealRef([](C & c) -> double& { return c.path; })
#define GRAINS_INT(path)                                                        \
  IntRef {                                                                      \
    [](const C& c) { return static_cast<std::int64_t>(c.path); },               \
        [](C& c, std::int64_t v) { c.path = static_cast<std::remove_cvref_t<decltype(c.path)>>(v); } \
  }
#define GRAINS_CONTROL(path)                                                          \
  IntRef {                                                                            \
    [](const C& c) { return std::int64_t{c.path == AxisControl::stress ? 1 : 0}; },   \
        [](C& c, std::int64_t v) { c.path = v ? AxisControl::stress : AxisControl::strain; } \
  }

std::vector<RealRef> wall_members() {
  std::vector<RealRef> m;
  // Per wall: position, velocity, acceleration, vpred, target_stress, mass, force.
#define GRAINS_WALL(w)                                                                       \
  m.insert(m.end(), {GRAINS_REAL(engine.cell.wall[w].position), GRAINS_REAL(engine.cell.wall[w].velocity), \
                     GRAINS_REAL(engine.cell.wall[w].acceleration), GRAINS_REAL(engine.cell.wall[w].vpred), \
                     GRAINS_REAL(engine.cell.wall[w].target_stress), GRAINS_REAL(engine.cell.wall[w].mass), \
                     GRAINS_REAL(engine.cell.wall[w].force)})
  GRAINS_WALL(0);
  GRAINS_WALL(1);
  GRAINS_WALL(2);
  GRAINS_WALL(3);
#undef GRAINS_WALL
  return m;
}

// The engine's bounds slot 1 held the largest predicted speed (no longer used):
// written as 0, ignored on reading.
double& unused_slot(C&) {
  static double slot;
  slot = 0.0;
  return slot;
}

// Every entry but the per-grain and per-pair arrays, and the table lengths.
const std::vector<Entry>& checkpoint_fields() {
  static const std::vector<Entry> fields = {
      // The engine: scalars,
      {"engine_time", GRAINS_REAL(engine.time)},
      {"engine_dt", GRAINS_REAL(engine.dt)},
      {"engine_mu", GRAINS_REAL(engine.mu)},
      {"engine_steps", GRAINS_INT(engine.steps)},
      {"engine_rebuilds", GRAINS_INT(engine.rebuilds)},
      {"engine_flags", GRAINS_INT(engine.flags)},
      {"engine_force_rebuild", GRAINS_INT(engine.force_rebuild)},
      {"engine_walls_on", GRAINS_INT(engine.cell.walls)},
      // the cell and the walls,
      {"engine_cell",
       RealPack{{GRAINS_REAL(engine.cell.length[0]), GRAINS_REAL(engine.cell.length[1]),
                 GRAINS_REAL(engine.cell.velocity[0]), GRAINS_REAL(engine.cell.velocity[1]),
                 GRAINS_REAL(engine.cell.acceleration[0]), GRAINS_REAL(engine.cell.acceleration[1]),
                 GRAINS_REAL(engine.cell.target_stress[0]), GRAINS_REAL(engine.cell.target_stress[1]),
                 GRAINS_REAL(engine.cell.mass)}}},
      {"engine_cell_control",
       IntPack{{GRAINS_CONTROL(engine.cell.control[0]), GRAINS_CONTROL(engine.cell.control[1])}}},
      // (the shear of the cell: optional, 0 in files written before it)
      {"engine_cell_shear",
       RealPack{{GRAINS_REAL(engine.cell.tilt), GRAINS_REAL(engine.cell.tilt_velocity),
                 GRAINS_REAL(engine.cell.tilt_acceleration), GRAINS_REAL(engine.cell.target_shear),
                 GRAINS_REAL(engine.cell.tilt_remapped), GRAINS_REAL(engine.build_tilt),
                 GRAINS_REAL(engine.vpred_tilt), GRAINS_REAL(engine.mid_tilt)}},
       true},
      {"engine_cell_shear_control", IntPack{{GRAINS_CONTROL(engine.cell.tilt_control)}}, true},
      {"engine_walls", RealPack{wall_members()}},
      {"engine_walls_control",
       IntPack{{GRAINS_CONTROL(engine.cell.wall[0].control), GRAINS_CONTROL(engine.cell.wall[1].control),
                GRAINS_CONTROL(engine.cell.wall[2].control), GRAINS_CONTROL(engine.cell.wall[3].control)}}},
      // the running bounds and stresses.
      {"engine_bounds",
       RealPack{{GRAINS_REAL(engine.max_disp), unused_slot, GRAINS_REAL(engine.drift_bound[0]),
                 GRAINS_REAL(engine.drift_bound[1]), GRAINS_REAL(engine.build_length[0]),
                 GRAINS_REAL(engine.build_length[1]), GRAINS_REAL(engine.vpred_cell[0]),
                 GRAINS_REAL(engine.vpred_cell[1]), GRAINS_REAL(engine.mid_length[0]),
                 GRAINS_REAL(engine.mid_length[1])}}},
      {"engine_stress",
       RealPack{{GRAINS_REAL(engine.stress.xx), GRAINS_REAL(engine.stress.yy),
                 GRAINS_REAL(engine.stress.xy), GRAINS_REAL(engine.contact_stress.xx),
                 GRAINS_REAL(engine.contact_stress.yy), GRAINS_REAL(engine.contact_stress.xy)}}},

      // The run: where the study stands,
      {"run_stage", GRAINS_INT(run.stage)},
      {"run_have_ref", GRAINS_INT(run.have_ref)},
      {"run_ref_l1", GRAINS_REAL(run.ref.l1)},
      {"run_ref_l2", GRAINS_REAL(run.ref.l2)},
      {"run_q_prev", GRAINS_REAL(run.q_prev)},
      {"run_states_written", GRAINS_INT(run.states_written)},
      {"run_wall_seconds", GRAINS_REAL(run.wall_seconds)},
      {"run_stage_steps", IntVec([](C& c) -> std::vector<std::int64_t>& { return c.run.stage_steps; })},
      {"run_stage_final", RealVec([](C& c) -> std::vector<double>& { return c.run.stage_final; })},
      // the preparation's progress,
      {"run_preparing", GRAINS_INT(run.preparing), true},
      {"prep_started", GRAINS_INT(run.prep.started)},
      {"prep_steps", GRAINS_INT(run.prep.steps)},
      {"prep_test_mu", GRAINS_INT(run.prep.test_mu)},
      // the stage's progress.
      {"pr_started", GRAINS_INT(run.progress.started)},
      {"pr_done", GRAINS_INT(run.progress.done)},
      {"pr_steps", GRAINS_INT(run.progress.steps)},
      {"pr_state", GRAINS_INT(run.progress.state)},
      {"pr_state_steps", GRAINS_INT(run.progress.state_steps)},
      {"pr_in_state", GRAINS_INT(run.progress.in_state)},
      {"pr_episode", GRAINS_INT(run.progress.episode)},
      {"pr_next_creep", GRAINS_INT(run.progress.next_creep)},
      {"pr_next_snapshot", GRAINS_INT(run.progress.next_snapshot)},
      {"pr_relaxing", GRAINS_INT(run.progress.relaxing)},
      {"pr_no_equilibrium", GRAINS_INT(run.progress.no_equilibrium)},
      {"pr_range_end", TextRef([](C& c) -> std::string& { return c.run.progress.range_end; }), true},
      {"pr_last_deps2", GRAINS_REAL(run.progress.last_deps2)},
      {"pr_values",
       RealPack{{GRAINS_REAL(run.progress.q_start), GRAINS_REAL(run.progress.q_target),
                 GRAINS_REAL(run.progress.hold[0]), GRAINS_REAL(run.progress.hold[1]),
                 GRAINS_REAL(run.progress.episode_t0), GRAINS_REAL(run.progress.eps_stage[0]),
                 GRAINS_REAL(run.progress.eps_stage[1]), GRAINS_REAL(run.progress.eps_stage[2]),
                 GRAINS_REAL(run.progress.eps_state[0]), GRAINS_REAL(run.progress.eps_state[1]),
                 GRAINS_REAL(run.progress.eps_state[2])}}},
      // (since 0.2: the type I / type II strains, the static trend)
      {"pr_recent_deps2", RealVec([](C& c) -> std::vector<double>& { return c.run.progress.recent_deps2; }),
       true},
      {"pr_type1_ok", GRAINS_INT(run.progress.type1_ok), true},
      {"pr_restarts", GRAINS_INT(run.progress.restarts), true},
      {"pr_static_failed", GRAINS_INT(run.progress.static_failed), true},
      {"pr_gamma_start", GRAINS_REAL(run.progress.gamma_start), true},
      {"pr_strain_types",
       RealPack{{GRAINS_REAL(run.progress.type1_next[0]), GRAINS_REAL(run.progress.type1_next[1]),
                 GRAINS_REAL(run.progress.type1_next[2]), GRAINS_REAL(run.progress.eps_I[0]),
                 GRAINS_REAL(run.progress.eps_I[1]), GRAINS_REAL(run.progress.eps_I[2]),
                 GRAINS_REAL(run.progress.eps_II[0]), GRAINS_REAL(run.progress.eps_II[1]),
                 GRAINS_REAL(run.progress.eps_II[2])}},
       true},
  };
  return fields;
}

#undef GRAINS_REAL
#undef GRAINS_INT
#undef GRAINS_CONTROL

// The Verlet list's arrays, each with its name in the file.
// (PairList::for_each_array: those of role state, as "engine_pair_<name>".)
template <class P, class F>
void pair_arrays(P& pairs, F&& f) {
  pairs.for_each_array([&](const GrainArrayInfo& info, auto& v) {
    if (info.role == GrainArrayRole::state) f((std::string("engine_pair_") + info.name).c_str(), v);
  });
}

constexpr const char* kTableBytes = "bytes_";  // + the table's file name

// One entry into the file's maps.
void put(const Entry& e, C& c, Arrays& a, Attributes& at) {
  std::visit(
      [&](const auto& r) {
        using R = std::decay_t<decltype(r)>;
        if constexpr (std::is_same_v<R, RealRef>) {
          at[e.name] = r(c);
        } else if constexpr (std::is_same_v<R, IntRef>) {
          at[e.name] = r.get(c);
        } else if constexpr (std::is_same_v<R, TextRef>) {
          at[e.name] = r(c);
        } else if constexpr (std::is_same_v<R, RealPack>) {
          std::vector<double> v;
          for (RealRef m : r.members) v.push_back(m(c));
          a[e.name] = std::move(v);
        } else if constexpr (std::is_same_v<R, IntPack>) {
          std::vector<std::int64_t> v;
          for (const IntRef& m : r.members) v.push_back(m.get(c));
          a[e.name] = std::move(v);
        } else {
          a[e.name] = r(c);
        }
      },
      e.ref);
}

[[noreturn]] void bad(const std::filesystem::path& path, const std::string& what) {
  throw IoError(fmt::format("{}: checkpoint {}", path.string(), what));
}

template <class T>
const T* find_attribute(const ArraysFile& f, const char* name) {
  const auto it = f.attributes.find(name);
  return it == f.attributes.end() ? nullptr : std::get_if<T>(&it->second);
}

template <class T>
const std::vector<T>* find_array(const ArraysFile& f, const char* name) {
  const auto it = f.arrays.find(name);
  return it == f.arrays.end() ? nullptr : std::get_if<std::vector<T>>(&it->second);
}

// One entry from the file; a missing or mistyped one is an error unless optional.
void get(const Entry& e, const ArraysFile& f, C& c, const std::filesystem::path& path) {
  const bool present = f.attributes.count(e.name) || f.arrays.count(e.name);
  if (!present && e.optional) return;
  const auto missing = [&] { bad(path, fmt::format("entry '{}' is missing or of the wrong type", e.name)); };
  std::visit(
      [&](const auto& r) {
        using R = std::decay_t<decltype(r)>;
        if constexpr (std::is_same_v<R, RealRef>) {
          const double* v = find_attribute<double>(f, e.name);
          if (!v) missing();
          r(c) = *v;
        } else if constexpr (std::is_same_v<R, IntRef>) {
          const std::int64_t* v = find_attribute<std::int64_t>(f, e.name);
          if (!v) missing();
          r.set(c, *v);
        } else if constexpr (std::is_same_v<R, TextRef>) {
          const std::string* v = find_attribute<std::string>(f, e.name);
          if (!v) missing();
          r(c) = *v;
        } else if constexpr (std::is_same_v<R, RealPack> || std::is_same_v<R, IntPack>) {
          using V = std::conditional_t<std::is_same_v<R, RealPack>, double, std::int64_t>;
          const std::vector<V>* v = find_array<V>(f, e.name);
          if (!v) missing();
          if (v->size() != r.members.size()) {
            bad(path, fmt::format("entry '{}' has {} values, not {}", e.name, v->size(), r.members.size()));
          }
          for (std::size_t k = 0; k < v->size(); ++k) {
            if constexpr (std::is_same_v<R, RealPack>) {
              r.members[k](c) = (*v)[k];
            } else {
              r.members[k].set(c, (*v)[k]);
            }
          }
        } else {
          using V = typename std::remove_reference_t<decltype(r(c))>::value_type;
          const std::vector<V>* v = find_array<V>(f, e.name);
          if (!v) missing();
          r(c) = *v;
        }
      },
      e.ref);
}

// An engine array read from the file on its own (ArraysReader: one dataset
// at a time beside the engine, not the whole file).
template <class T>
std::vector<T> take_array(const ArraysReader& r, const std::string& name, const std::filesystem::path& path) {
  std::optional<ArrayValue> v = r.read(name);
  std::vector<T>* a = v ? std::get_if<std::vector<T>>(&*v) : nullptr;
  if (!a) bad(path, fmt::format("entry '{}' is missing or of the wrong type", name));
  return std::move(*a);
}

template <class T, class A>
void read_array(const ArraysReader& r, const std::string& name, std::vector<T, A>& out,
                const std::filesystem::path& path) {
  const std::vector<T> v = take_array<T>(r, name, path);
  out.assign(v.begin(), v.end());
}
// Into a quantity of the hot records (sized from the radii): a longer or
// shorter entry is left to the size check, which names it.
template <class H, double GrainHot::*M>
void read_array(const ArraysReader& r, const std::string& name, HotField<H, M>& out,
                const std::filesystem::path& path) {
  const std::vector<double> v = take_array<double>(r, name, path);
  if (v.size() != out.size()) {
    bad(path, fmt::format("entry '{}' has {} values for {} grains", name, v.size(), out.size()));
  }
  std::copy(v.begin(), v.end(), out.begin());
}

}  // namespace

void write_checkpoint(const std::filesystem::path& path, const Checkpoint& c) {
  write_checkpoint(path, c, c.engine.grains, c.engine.pairs);
}

void write_checkpoint(const std::filesystem::path& path, const Checkpoint& c, const Grains& grains,
                      const PairList& pairs) {
  C& cc = const_cast<C&>(c);  // read only: see RealRef
  Arrays a;  // the scalars and the run's short arrays
  Attributes at;
  for (const Entry& e : checkpoint_fields()) put(e, cc, a, at);
  for (const auto& [table, bytes] : c.run.table_bytes) {
    at[kTableBytes + table] = static_cast<std::int64_t>(bytes);
  }
  at["engine_format"] = std::string(kCheckpointFormat);
  at["engine_format_version"] = kCheckpointVersion;
  const std::size_t n = grains.size();
  write_arrays_h5(
      path,
      [&](const ArraySink& sink) {
        for (const auto& [name, value] : a) sink(name, as_span(value));
        // The engine's arrays where they are; the hot record's fields (strided
        // views) and the walls' histories of a system without walls (no
        // memory: n zeros in the file) through one buffer.
        std::vector<double> buf;
        grains.for_each_array([&](const GrainArrayInfo& info, const auto& v) {
          if (info.role != GrainArrayRole::state) return;
          const std::string name = std::string("engine_") + info.name;
          using V = std::decay_t<decltype(v)>;
          if constexpr (requires { v.data(); }) {
            if (v.size() == n) {
              sink(name, std::span<const typename V::value_type>(v.data(), v.size()));
              return;
            }
            if (!v.empty() || !std::string_view(info.name).starts_with("wall_ft")) {
              throw std::logic_error(fmt::format("checkpoint: engine array '{}' has {} values for {} grains",
                                                 info.name, v.size(), n));
            }
            buf.assign(n, 0.0);
          } else {
            buf.assign(v.begin(), v.end());
          }
          sink(name, std::span<const double>(buf));
        });
        pair_arrays(pairs, [&](const char* name, const auto& v) {
          sink(name, std::span<const typename std::decay_t<decltype(v)>::value_type>(v.data(), v.size()));
        });
      },
      at);
}

Checkpoint read_checkpoint(const std::filesystem::path& path) {
  // The engine's arrays are read one at a time, each copied where it goes
  // and dropped (a resume of 10^6 disks held the whole file, 205 B/disk,
  // beside the engine); the scalars and the run's short arrays first.
  const ArraysReader r(path);
  ArraysFile f;
  f.attributes = r.attributes();
  const std::string* format = find_attribute<std::string>(f, "engine_format");
  if (!format || *format != kCheckpointFormat) {
    throw IoError(fmt::format("{}: not a grains checkpoint", path.string()));
  }
  const std::int64_t* version = find_attribute<std::int64_t>(f, "engine_format_version");
  if (!version) bad(path, "attribute 'engine_format_version' is missing");
  if (*version > kCheckpointVersion) {
    throw IoError(fmt::format("{}: checkpoint written by a newer grains", path.string()));
  }
  for (const Entry& e : checkpoint_fields()) {
    if (auto v = r.read(e.name)) f.arrays.emplace(e.name, std::move(*v));
  }
  Checkpoint c;
  for (const Entry& e : checkpoint_fields()) get(e, f, c, path);
  c.rectangle_run = !f.attributes.count("engine_cell_shear_control") && !f.arrays.count("engine_cell_shear_control");
  Grains& g = c.engine.grains;
  // The hot records (sx ... radius) take as many grains as there are radii
  // (the radii's type is checked where they are read, below).
  const std::optional<std::size_t> n_radius = r.length("engine_radius");
  if (!n_radius) bad(path, "entry 'engine_radius' is missing or of the wrong type");
  const std::size_t n = *n_radius;
  g.hot.resize(n);
  g.for_each_array([&](const GrainArrayInfo& info, auto& v) {
    if (info.role == GrainArrayRole::state) read_array(r, std::string("engine_") + info.name, v, path);
  });
  g.for_each_array([&](const GrainArrayInfo& info, const auto& v) {
    if (info.role == GrainArrayRole::state && v.size() != n) {
      bad(path, fmt::format("entry 'engine_{}' has {} values for {} grains", info.name, v.size(), n));
    }
  });
  PairList& pairs = c.engine.pairs;
  pair_arrays(pairs, [&](const char* name, auto& v) { read_array(r, name, v, path); });
  const std::size_t np = pairs.j.size();
  if (pairs.start.size() != n + 1 || pairs.i.size() != np || pairs.shift_x.size() != np ||
      pairs.shift_y.size() != np || pairs.ft.size() != np || pairs.sliding.size() != np ||
      (np > 0 && pairs.start.back() != np)) {
    bad(path, fmt::format("Verlet list entries do not match ({} grains, {} pairs)", n, np));
  }
  for (const auto& [name, value] : f.attributes) {
    if (!name.starts_with(kTableBytes)) continue;
    const std::int64_t* bytes = std::get_if<std::int64_t>(&value);
    if (!bytes || *bytes < 0) bad(path, fmt::format("attribute '{}' is not a byte count", name));
    c.run.table_bytes[name.substr(std::string_view(kTableBytes).size())] = static_cast<std::uint64_t>(*bytes);
  }
  return c;
}

}  // namespace grains::io
