// The Python module grains._core (docs/python.md): studies, samples, the
// System, the protocols, the static method and the commands of the command
// line, over the same library (src/grains, src/io, apps). Python's own part of
// the package (python/grains/*.py) builds on it.
//
// Conventions: everything that leaves a System is in stable-id order (the
// internal order is the library's business), as a copy; a Sample's arrays
// are writable views of its own storage. Long calls release the GIL and
// check for signals between chunks of steps: Ctrl-C raises KeyboardInterrupt
// after a completed step, the state consistent.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "commands.hpp"
#include "grains/analysis.hpp"
#include "grains/core/error.hpp"
#include "grains/protocols/biaxial.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/sample.hpp"
#include "grains/static/increment.hpp"
#include "grains/static/stiffness.hpp"
#include "grains/system.hpp"
#include "io/config.hpp"
#include "io/hdf5_sample.hpp"
#include "io/output.hpp"
#include "io/records.hpp"
#include "io/study_params.hpp"
#include "io/text_sample.hpp"
#include "render.hpp"
#include "snapshot.hpp"

namespace py = pybind11;
namespace fs = std::filesystem;

namespace grains::python {
namespace {

template <class T>
py::array_t<T> copy_of(const std::vector<T>& v) {
  py::array_t<T> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

// Flags (0/1 bytes) as a numpy bool array.
py::array_t<bool> bools_of(const std::vector<std::uint8_t>& v) {
  py::array_t<bool> a(static_cast<py::ssize_t>(v.size()));
  for (std::size_t k = 0; k < v.size(); ++k) a.mutable_data()[k] = v[k] != 0;
  return a;
}

// A writable view of a vector owned by the Python object base (its size fixed).
template <class T>
py::array_t<T> view_of(std::vector<T>& v, py::handle base) {
  return py::array_t<T>({static_cast<py::ssize_t>(v.size())}, {static_cast<py::ssize_t>(sizeof(T))},
                        v.data(), base);
}

template <class T>
std::vector<T> vector_of(const py::array_t<T, py::array::c_style | py::array::forcecast>& a, std::size_t n,
                         const char* what) {
  if (a.ndim() != 1 || static_cast<std::size_t>(a.shape(0)) != n) {
    throw ParameterError(std::string(what) + ": must be a one-dimensional array of " + std::to_string(n) +
                         " values (got shape " +
                         (a.ndim() == 1 ? std::to_string(a.shape(0)) : std::to_string(a.ndim()) + " dimensions") +
                         ")");
  }
  return std::vector<T>(a.data(), a.data() + n);
}

// The measurements under the column names of series.csv (io/records: their
// one list), counts as integers, plus what the tables keep elsewhere (the
// shear's, the rattlers, the stress misfit).
py::dict measurements_dict(const Measurements& m) {
  py::dict d;
  const std::vector<std::string> names = io::measurement_columns(true);
  const std::vector<double> values = io::measurement_row(m, true);
  for (std::size_t c = 0; c < names.size(); ++c) {
    const std::string& n = names[c];
    if (n == "step" || n == "contacts" || n == "sliding" || n == "wall_contacts") {
      d[py::str(n)] = static_cast<std::int64_t>(values[c]);
    } else {
      d[py::str(n)] = values[c];
    }
  }
  d["tilt"] = m.tilt;
  d["shear_rate"] = m.shear_rate;
  d["inertial"] = m.inertial;
  d["rattlers"] = m.rattlers;
  d["stress_error"] = m.stress_error;
  return d;
}

// ---------------------------------------------------------------- studies

io::Study checked(io::Study s) {
  io::validate(s);
  return s;
}

// ---------------------------------------------------------------- samples

SampleState read_sample(const fs::path& path) {
  if (!fs::exists(path)) {
    PyErr_SetString(PyExc_FileNotFoundError, (path.string() + ": no such sample file").c_str());
    throw py::error_already_set();
  }
  return io::load_sample(path);
}

void write_sample(const SampleState& s, const fs::path& path) {
  const std::string ext = path.extension().string();
  if (ext == ".h5") {
    io::write_sample_h5(path, s, {});
  } else if (ext == ".txt") {
    io::write_text_sample(path, s);
  } else {
    throw ParameterError("path = \"" + path.string() + "\": must end in .h5 (HDF5 sample) or .txt (text sample)");
  }
}

// ---------------------------------------------------------------- the system

// A System with the study it was built from (its pressure is the unit of
// the measurements; its parameters those of the protocols run on it).
struct PySystem {
  std::unique_ptr<System> sys;
  io::Study study;
  double pressure() const { return study.preparation.pressure; }
  System& get() { return *sys; }
};

// (study was checked when it was made: a Study cannot be changed from Python)
PySystem make_system(const SampleState& sample, const io::Study& study, bool preparing) {
  const ContactParams c =
      preparing ? io::contact_params(study, study.preparation.mu_prep) : io::contact_params(study);
  return PySystem{std::make_unique<System>(sample, c, io::integration_params(study)), study};
}

// Steps per chunk between checks for signals: about 2e6 grain-steps (a
// tenth of a second on one core).
std::uint64_t chunk_steps(const System& sys) {
  return std::max<std::uint64_t>(1, 2'000'000 / std::max<std::size_t>(1, sys.grains().size()));
}

std::uint64_t run_steps(System& sys, std::uint64_t n) {
  std::uint64_t done = 0;
  while (done < n) {
    const std::uint64_t chunk = std::min(n - done, chunk_steps(sys));
    {
      py::gil_scoped_release release;
      done += sys.run(chunk);
    }
    if (sys.flags() != 0) check_stable(sys);  // throws SimulationError with the diagnosis
    if (PyErr_CheckSignals() != 0) throw py::error_already_set();
  }
  return done;
}

py::dict contacts_dict(const System& sys) {
  const app::Snapshot s = app::make_snapshot(sys);
  py::dict d;
  d["i"] = copy_of(s.contact_i);
  d["j"] = copy_of(s.contact_j);
  const std::size_t nc = s.contact_i.size();
  py::array_t<double> branch({static_cast<py::ssize_t>(nc), py::ssize_t{2}});
  py::array_t<double> normal({static_cast<py::ssize_t>(nc), py::ssize_t{2}});
  auto b = branch.mutable_unchecked<2>();
  auto nn = normal.mutable_unchecked<2>();
  for (std::size_t c = 0; c < nc; ++c) {
    const double bx = s.branch_x[c], by = s.branch_y[c], len = std::hypot(bx, by);
    b(c, 0) = bx;
    b(c, 1) = by;
    nn(c, 0) = bx / len;
    nn(c, 1) = by / len;
  }
  d["branch"] = branch;
  d["normal"] = normal;
  d["fn"] = copy_of(s.fn);
  d["ft"] = copy_of(s.ft);
  d["sliding"] = bools_of(s.sliding);
  d["wall_grain"] = copy_of(s.wall_grain);
  d["wall"] = copy_of(s.wall);
  d["wall_distance"] = copy_of(s.wall_d);
  d["wall_fn"] = copy_of(s.wall_fn);
  d["wall_sliding"] = bools_of(s.wall_sliding);
  d["rattler"] = bools_of(s.rattler);
  return d;
}

// Field f of sys in id order (System::export_field: no copy of the whole state).
py::array_t<double> field_of(const System& sys, GrainField f) {
  py::array_t<double> a(static_cast<py::ssize_t>(sys.grains().size()));
  sys.export_field(f, std::span<double>(a.mutable_data(), sys.grains().size()));
  return a;
}

// Fields a and b of sys as the columns of an N x 2 array.
py::array_t<double> field_columns(const System& sys, GrainField a, GrainField b) {
  const std::size_t n = sys.grains().size();
  std::vector<double> x(n), y(n);
  sys.export_field(a, x);
  sys.export_field(b, y);
  py::array_t<double> out({static_cast<py::ssize_t>(n), py::ssize_t{2}});
  double* p = out.mutable_data();
  for (std::size_t k = 0; k < n; ++k) {
    p[2 * k] = x[k];
    p[2 * k + 1] = y[k];
  }
  return out;
}

py::array_t<double> stress_matrix(double xx, double yy, double xy) {
  py::array_t<double> s({py::ssize_t{2}, py::ssize_t{2}});
  auto m = s.mutable_unchecked<2>();
  m(0, 0) = xx;
  m(1, 1) = yy;
  m(0, 1) = m(1, 0) = xy;
  return s;
}

AxisControl control_of(const std::string& control, const std::string& key) {
  if (control == "stress") return AxisControl::stress;
  if (control == "strain") return AxisControl::strain;
  throw ParameterError(key + " = \"" + control + "\": must be one of \"stress\", \"strain\"");
}

py::dict cell_dict(const Cell& c) {
  py::dict d;
  d["walls"] = c.walls;
  d["lengths"] = py::make_tuple(c.length[0], c.length[1]);
  d["velocities"] = py::make_tuple(c.velocity[0], c.velocity[1]);
  d["controls"] = py::make_tuple(c.control[0] == AxisControl::stress ? "stress" : "strain",
                                 c.control[1] == AxisControl::stress ? "stress" : "strain");
  d["targets"] = py::make_tuple(c.target_stress[0], c.target_stress[1]);
  d["tilt"] = c.tilt;
  d["tilt_velocity"] = c.tilt_velocity;
  d["tilt_control"] = c.tilt_control == AxisControl::stress ? "stress" : "strain";
  d["target_shear"] = c.target_shear;
  d["tilt_remapped"] = c.tilt_remapped;
  d["mass"] = c.mass;
  return d;
}

// ---------------------------------------------------------------- protocols

// A Python callback for the protocols: called with the GIL; its exceptions
// (KeyboardInterrupt included) stop the protocol after the completed step
// and are raised again when it has returned; a return value of False stops
// it too.
struct Callback {
  explicit Callback(py::object f) : fn(std::move(f)) {}
  py::object fn;
  std::atomic<bool> stop{false};
  py::object error;  // an exception raised by fn, or by a signal
  std::chrono::steady_clock::time_point last_look = std::chrono::steady_clock::now();
  void call(const py::object& arg) {
    if (fn.is_none() || stop) return;
    py::gil_scoped_acquire gil;
    try {
      py::object r = fn(arg);
      if (!r.is_none() && !r.cast<bool>()) stop = true;
    } catch (py::error_already_set& e) {
      e.restore();
      fetch();
    }
  }
  void fetch() {
    PyObject *type, *value, *trace;
    PyErr_Fetch(&type, &value, &trace);
    PyErr_NormalizeException(&type, &value, &trace);
    if (trace) PyException_SetTraceback(value, trace);
    error = py::reinterpret_steal<py::object>(value);
    Py_XDECREF(type);
    Py_XDECREF(trace);
    stop = true;
  }
  // Polled by the protocols (a stage between its runs of steps, a
  // preparation at its checks and records): a signal is looked for every
  // 0.1 s of wall time (the GIL taken that often only).
  bool stop_requested() {
    if (stop) return true;
    const auto now = std::chrono::steady_clock::now();
    if (now - last_look >= std::chrono::milliseconds(100)) {
      last_look = now;
      py::gil_scoped_acquire gil;
      if (PyErr_CheckSignals() != 0) fetch();
    }
    return stop;
  }
  void raise_if_error() {
    if (error) {
      PyErr_SetObject(reinterpret_cast<PyObject*>(Py_TYPE(error.ptr())), error.ptr());
      throw py::error_already_set();
    }
  }
};

py::dict prepare(PySystem& ps, py::object callback) {
  const PreparationParams pp = io::preparation_params(ps.study);
  Callback cb(callback);
  PreparationProgress progress;
  PreparationResult res;
  {
    py::gil_scoped_release release;
    res = prepare_isotropic(
        ps.get(), pp,
        [&](const Measurements& m, bool final) {
          py::gil_scoped_acquire gil;
          py::dict d = measurements_dict(m);
          d["final"] = final;
          cb.call(d);
        },
        progress, [&] { return cb.stop_requested(); });
  }
  cb.raise_if_error();
  py::dict out;
  out["equilibrium"] = res.equilibrium;
  out["interrupted"] = res.interrupted;
  out["steps"] = res.steps;
  out["final"] = res.interrupted ? py::object(py::none()) : py::object(measurements_dict(res.final));
  return out;
}

py::dict strains_dict(const double e[3]) {
  py::dict d;
  d["eps1"] = e[0];
  d["eps2"] = e[1];
  d["epsv"] = e[2];
  return d;
}

// Every report of a stage as one call of the callback with a dict: "event"
// (series, state, static_state, creep, perturb, restart_state, restart_end,
// snapshot, progress) and its values.
class PyObserver final : public StageObserver {
 public:
  PyObserver(Callback& cb, bool progress) : cb_(cb), progress_(progress) {}
  void series(const Measurements& m) override { send("series", &m, {}); }
  void state(const Measurements& m, std::uint64_t steps, double q_target, const StrainTypes& types,
             bool static_failed) override {
    send("state", &m, [&](py::dict& d) {
      d["steps_to_equilibrium"] = steps;
      d["q_target"] = q_target;
      d["rearranged"] = types.rearranged;
      d["eps_I"] = strains_dict(types.eps_I);
      d["eps_II"] = strains_dict(types.eps_II);
      d["static_failed"] = static_failed;
    });
  }
  void static_state(const Measurements& m, double q_target, const StaticStateInfo& info,
                    const StrainTypes& types) override {
    send("static_state", &m, [&](py::dict& d) {
      d["q_target"] = q_target;
      d["hybrid"] = info.hybrid;
      d["relax_steps"] = info.relax_steps;
      d["rearranged"] = types.rearranged;
      d["sliding"] = info.step.sliding;
      d["iterations"] = info.step.iterations;
    });
  }
  void creep(const Measurements& m, std::uint64_t episode, double t_creep, const ResponseType& type) override {
    send("creep", &m, [&](py::dict& d) {
      d["episode"] = episode;
      d["t_creep"] = t_creep;
      d["rearranged"] = type.rearranged;
    });
  }
  void perturb(const Measurements& m, std::uint64_t repeat, const Strains& increment, const Strains& since,
               std::uint64_t steps, const ResponseType& type) override {
    send("perturb", &m, [&](py::dict& d) {
      d["repeat"] = repeat;
      d["deps2"] = increment.eps2;
      d["eps2_stage"] = since.eps2;
      d["steps_to_equilibrium"] = steps;
      d["rearranged"] = type.rearranged;
    });
  }
  void restart_state(const Measurements& m, std::uint64_t restart, std::uint64_t from_state, double q_target,
                     const StaticStateInfo&) override {
    send("restart_state", &m, [&](py::dict& d) {
      d["restart"] = restart;
      d["from_state"] = from_state;
      d["q_target"] = q_target;
    });
  }
  void restart_end(std::uint64_t restart, std::uint64_t from_state, double q_last, std::size_t states,
                   const std::string& range_end) override {
    send("restart_end", nullptr, [&](py::dict& d) {
      d["restart"] = restart;
      d["from_state"] = from_state;
      d["q_last"] = q_last;
      d["states"] = states;
      d["range_end"] = range_end;
    });
  }
  void snapshot(const std::string& label) override {
    send("snapshot", nullptr, [&](py::dict& d) { d["label"] = label; });
  }
  void progress(double fraction, const Measurements& m) override {
    if (!progress_) return;
    send("progress", &m, [&](py::dict& d) { d["fraction"] = fraction; });
  }
  bool stop_requested() override { return cb_.stop_requested(); }

 private:
  void send(const char* event, const Measurements* m, const std::function<void(py::dict&)>& fill) {
    if (cb_.fn.is_none()) return;
    py::gil_scoped_acquire gil;
    py::dict d = m ? measurements_dict(*m) : py::dict();
    d["event"] = event;
    if (fill) fill(d);
    cb_.call(d);
  }
  Callback& cb_;
  bool progress_;
};

// Render data as the dict render.py's draw() takes (the render data file's
// datasets and attributes).
py::dict render_dict(const app::RenderData& r) {
  py::dict d;
  for (const auto& [name, value] : r.arrays) {
    std::visit([&](const auto& v) { d[py::str(name)] = copy_of(v); }, value);
  }
  for (const auto& [name, value] : r.attributes) {
    std::visit([&](const auto& v) { d[py::str(name)] = v; }, value);
  }
  return d;
}

struct PyStageRun {
  StageProgress progress;
  Reference ref;
  bool have_ref = false;
};

}  // namespace
}  // namespace grains::python

PYBIND11_MODULE(_core, m) {
  using namespace grains;
  using namespace grains::python;
  m.doc() = "grains: discrete element simulation of dense granular materials (docs/python.md)";
  m.attr("__version__") = GRAINS_VERSION;

  static py::exception<SimulationError> simulation_error(m, "SimulationError", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const io::IoError& e) {
      PyErr_SetString(PyExc_OSError, e.what());
    } catch (const SimulationError& e) {
      PyErr_SetString(simulation_error.ptr(), e.what());
    }
  });

  // ------------------------------------------------------------ Study
  py::class_<io::Study>(m, "Study", R"(A study: the parameters of a run, through the study file's key table
(docs/config.md): the same defaults, ranges and messages as `grains run`.)")
      .def(py::init([] { return app::load_run_study("", {}); }), "The built-in default study (that of `grains run`).")
      .def_static(
          "from_file", [](const fs::path& path, const std::vector<std::string>& overrides) {
            return checked(io::load_study(path, overrides));
          },
          py::arg("path"), py::arg("overrides") = std::vector<std::string>{},
          "A study file (TOML), with overrides \"key=value\" as `--set` takes them.")
      .def_static(
          "from_toml",
          [](const std::string& text, const std::vector<std::string>& overrides, const std::string& name) {
            return checked(io::parse_study(text, overrides, name));
          },
          py::arg("text"), py::arg("overrides") = std::vector<std::string>{}, py::arg("name") = "study",
          "A study from TOML text; name is the source named in error messages.")
      .def("to_toml", [](const io::Study& s) { return io::to_toml(s, GRAINS_VERSION); },
           "Every key, defaults included, as `grains run` writes study.toml.")
      .def("with_overrides",
           [](const io::Study& s, const std::vector<std::string>& overrides) {
             return checked(io::parse_study(io::to_toml(s, GRAINS_VERSION), overrides, "study"));
           },
           py::arg("overrides"), "A copy with overrides \"key=value\" (stage keys: \"stage.2.dq=0.01\").")
      .def_property_readonly("n_stages", [](const io::Study& s) { return s.stages.size(); })
      .def_property_readonly("stage_kinds",
                             [](const io::Study& s) {
                               std::vector<std::string> k;
                               for (const StageSpec& st : s.stages) k.emplace_back(to_string(st.kind));
                               return k;
                             })
      .def_property_readonly("pressure", [](const io::Study& s) { return s.preparation.pressure; })
      .def_property_readonly("seed", [](const io::Study& s) { return s.sample.seed; })
      .def("__eq__", [](const io::Study& a, const io::Study& b) { return a == b; })
      .def("__repr__", [](const io::Study& s) {
        return "<grains.Study: " + std::to_string(s.sample.n) + " disks, " + std::to_string(s.stages.size()) +
               " stage(s)>";
      });
  m.def("study_keys", [] {
    py::list out;
    for (const io::KeyInfo& k : io::study_keys()) {
      py::dict d;
      d["section"] = k.section;
      d["name"] = k.name;
      d["type"] = k.type;
      d["default"] = k.default_value;
      d["allowed"] = k.allowed;
      d["unit"] = k.unit;
      d["doc"] = k.doc;
      d["kinds"] = k.kinds;
      out.append(d);
    }
    return out;
  }, "Every key of the study file, as docs/config.md lists them.");

  // ------------------------------------------------------------ Sample
  py::class_<SampleState>(m, "Sample", R"(A sample: cell, grains and contact histories in stable-id order
(docs/file-formats.md). Its arrays are writable views of its own storage.)")
      .def_static("read", &read_sample, py::arg("path"), "An HDF5 (.h5) or text (.txt) sample file.")
      .def("write", &write_sample, py::arg("path"), "Writes an HDF5 (.h5) or text (.txt) sample, atomically.")
      .def_static(
          "gas",
          [](std::int64_t n, double phi, std::int64_t seed, const std::string& boundary) {
            check_range(kGasGrains, n, "n");
            check_range(kGasSolidFraction, phi, "phi");
            check_range(at_least(0), seed, "seed");
            const Boundary b = parse_name<Boundary>(boundary, "boundary");
            const auto nn = static_cast<std::size_t>(n);
            const auto ss = static_cast<std::uint64_t>(seed);
            return b == Boundary::walls ? make_gas_in_walls(nn, phi, ss) : make_gas(nn, phi, ss);
          },
          py::arg("n"), py::arg("phi") = kGasSolidFractionDefault, py::arg("seed") = 1,
          py::arg("boundary") = "periodic",
          "A granular gas of n disks at solid fraction phi (docs/model.md §7a).")
      .def_static("from_study", [](const io::Study& s) { return io::study_sample(s); }, py::arg("study"),
                  "The sample a study starts from: its gas, or its sample.from file.")
      .def_property_readonly("n", &SampleState::size)
      .def_readwrite("lx", &SampleState::lx)
      .def_readwrite("ly", &SampleState::ly)
      .def_readwrite("tilt", &SampleState::tilt)
      .def_readwrite("time", &SampleState::time)
      .def_readwrite("steps", &SampleState::steps)
      .def_readonly("walls", &SampleState::walls)
      .def_property_readonly("x", [](py::object self) { return view_of(self.cast<SampleState&>().x, self); })
      .def_property_readonly("y", [](py::object self) { return view_of(self.cast<SampleState&>().y, self); })
      .def_property_readonly("radius",
                             [](py::object self) { return view_of(self.cast<SampleState&>().radius, self); })
      .def_property_readonly("vx", [](py::object self) { return view_of(self.cast<SampleState&>().vx, self); })
      .def_property_readonly("vy", [](py::object self) { return view_of(self.cast<SampleState&>().vy, self); })
      .def_property_readonly("omega",
                             [](py::object self) { return view_of(self.cast<SampleState&>().omega, self); })
      .def_property_readonly("theta",
                             [](py::object self) { return view_of(self.cast<SampleState&>().theta, self); })
      .def_property_readonly("contact_i",
                             [](py::object self) { return view_of(self.cast<SampleState&>().contact_i, self); })
      .def_property_readonly("contact_j",
                             [](py::object self) { return view_of(self.cast<SampleState&>().contact_j, self); })
      .def_property_readonly("contact_ft",
                             [](py::object self) { return view_of(self.cast<SampleState&>().contact_ft, self); })
      .def_property_readonly("wall_position",
                             [](const SampleState& s) {
                               return py::make_tuple(s.wall_position[0], s.wall_position[1], s.wall_position[2],
                                                     s.wall_position[3]);
                             })
      .def("validate", &SampleState::validate, "ValueError if the sample is inconsistent.")
      .def("copy", [](const SampleState& s) { return SampleState(s); })
      .def("__repr__", [](const SampleState& s) {
        return "<grains.Sample: " + std::to_string(s.size()) + " disks, " + (s.walls ? "walls" : "periodic") +
               ">";
      });

  // ------------------------------------------------------------ System
  py::class_<PySystem>(m, "System", R"(A system: the sample's grains, the contact law and the time step of a
study (docs/model.md). Its per-grain arrays come out in stable-id order, as copies.)")
      .def(py::init([](const SampleState& s, const io::Study* study, bool preparing) {
             return make_system(s, study ? *study : app::load_run_study("", {}), preparing);
           }),
           py::arg("sample"), py::arg("study") = nullptr, py::arg("preparing") = false,
           "From a sample, with the contact law and integration of a study (default: the built-in "
           "one); preparing: with the preparation's friction preparation.mu instead of contact.mu.")
      .def("step", [](PySystem& s) { return run_steps(s.get(), 1); }, "One time step.")
      .def("run", [](PySystem& s, std::uint64_t n) { return run_steps(s.get(), n); }, py::arg("n"),
           "n time steps, the GIL released; KeyboardInterrupt (Ctrl-C) after a completed step; "
           "SimulationError, with its diagnosis, where the system goes unstable.")
      .def("compute_forces", [](PySystem& s) { s.get().compute_forces(); },
           "The forces of the current positions, nothing moved (after changes by hand).")
      .def("measure", [](const PySystem& s) { return measurements_dict(measure(*s.sys, s.pressure())); },
           "docs/model.md §6: phi, z, x0, xs, ec, f2, stresses (in units of P), ...")
      .def("stress",
           [](const PySystem& s, const std::string& kind) {
             const StressTensor& t = s.sys->stress();
             if (kind == "static") {
               const Measurements ms = measure(*s.sys, 1.0);
               return stress_matrix(ms.sigma1, ms.sigma2, ms.sigma12);
             }
             if (kind == "total") return stress_matrix(t.xx, t.yy, t.xy);
             throw ParameterError("kind = \"" + kind + "\": must be one of \"static\", \"total\"");
           },
           py::arg("kind") = "static",
           "The Love-Weber stress tensor (2 x 2, compression positive): static (elastic forces, "
           "the curves' stress) or total (all forces and the kinetic term, which drives the cell).")
      .def("contacts", [](const PySystem& s) { return contacts_dict(*s.sys); },
           "The contacts (h > 0) in id order: i, j, branch (n x 2, from i to j's image), normal, "
           "fn, ft (elastic), sliding; the grain-wall contacts; the rattler flags.")
      .def("positions",
           [](const PySystem& s) { return field_columns(*s.sys, GrainField::x, GrainField::y); },
           "Real positions (N x 2), wrapped into the cell as in a sample, id order (a copy).")
      .def("velocities",
           [](const PySystem& s) { return field_columns(*s.sys, GrainField::vx, GrainField::vy); },
           "Fluctuating velocities u (N x 2; v = u + G r), id order (a copy).")
      .def("forces",
           [](const PySystem& s) { return field_columns(*s.sys, GrainField::fx, GrainField::fy); },
           "Net forces (N x 2), id order (a copy).")
      .def("omega", [](const PySystem& s) { return field_of(*s.sys, GrainField::omega); })
      .def("radius", [](const PySystem& s) { return field_of(*s.sys, GrainField::radius); })
      .def("sample", [](const PySystem& s) { return s.sys->export_state(); },
           "The state as a Sample (id order, contact histories included).")
      .def("set_external_forces",
           [](PySystem& s, const py::array_t<double, py::array::c_style | py::array::forcecast>& fx,
              const py::array_t<double, py::array::c_style | py::array::forcecast>& fy) {
             Grains& g = s.get().grains();
             const std::vector<double> x = vector_of(fx, g.size(), "fx");
             const std::vector<double> y = vector_of(fy, g.size(), "fy");
             for (std::size_t k = 0; k < g.size(); ++k) {
               g.ext_fx[k] = x[g.id[k]];
               g.ext_fy[k] = y[g.id[k]];
             }
           },
           py::arg("fx"), py::arg("fy"), "Constant external forces on the grains (id order), until changed.")
      .def("set_side",
           [](PySystem& s, int axis, const std::string& control, double value) {
             if (axis != 1 && axis != 2) throw ParameterError("axis = " + std::to_string(axis) + ": must be 1 or 2");
             Cell& c = s.get().cell();
             if (c.walls) throw ParameterError("set_side: a periodic sample only (walls: set_walls is not bound)");
             const int a = axis - 1;
             if (control_of(control, "control") == AxisControl::stress) {
               c.hold_stress(a, value);
             } else {
               c.control[a] = AxisControl::strain;
               c.acceleration[a] = 0.0;
               c.velocity[a] = value * c.length[a];
             }
           },
           py::arg("axis"), py::arg("control"), py::arg("value"),
           "Side 1 or 2 of the periodic cell: \"stress\" with the target sigma_aa, or \"strain\" at "
           "the strain rate value (dL/dt = value L; 0: at rest).")
      .def("set_tilt",
           [](PySystem& s, const std::string& control, double value) {
             Cell& c = s.get().cell();
             if (control_of(control, "control") == AxisControl::stress) {
               set_tilt_control(s.get(), TiltControl::stress, "set_tilt");
               c.target_shear = value;
             } else {
               c.tilt_control = AxisControl::strain;
               c.tilt_acceleration = 0.0;
               c.tilt_velocity = value * c.length[1];
             }
           },
           py::arg("control"), py::arg("value") = 0.0,
           "The cell's tilt: \"stress\" with the target sigma_12, or \"strain\" at the shear rate "
           "value (dT/dt = value L_2; 0: at rest).")
      .def_property_readonly("cell", [](const PySystem& s) { return cell_dict(s.sys->cell()); })
      .def_property("mu", [](const PySystem& s) { return s.sys->contact().mu; },
                    [](PySystem& s, double mu) {
                      check_range(ContactParams::kMu, mu, "mu");
                      s.get().set_mu(mu);
                    },
                    "The friction coefficient (set: forces beyond the new cone clipped at the next step).")
      .def_property("zeta", [](const PySystem& s) { return s.sys->contact().zeta; },
                    [](PySystem& s, double zeta) {
                      check_range(ContactParams::kZeta, zeta, "zeta");
                      s.get().set_zeta(zeta);
                    },
                    "The normal damping, a fraction of critical.")
      .def_property_readonly("n", [](const PySystem& s) { return s.sys->grains().size(); })
      .def_property_readonly("dt", [](const PySystem& s) { return s.sys->dt(); })
      .def_property_readonly("time", [](const PySystem& s) { return s.sys->time(); })
      .def_property_readonly("steps", [](const PySystem& s) { return s.sys->steps(); })
      .def_property_readonly("threads", [](const PySystem& s) { return s.sys->threads(); })
      .def_property_readonly("study", [](const PySystem& s) { return s.study; })
      .def("__repr__", [](const PySystem& s) {
        return "<grains.System: " + std::to_string(s.sys->grains().size()) + " disks, step " +
               std::to_string(s.sys->steps()) + ">";
      });

  // ------------------------------------------------------------ protocols
  m.def("prepare", &prepare, py::arg("system"), py::arg("callback") = py::none(),
        R"(The isotropic compression of the system's study (docs/model.md §7a), to equilibrium.
callback(record) is called with each record (a dict of measurements, "final" on the
last); returning False stops it (result "interrupted"). Returns equilibrium, steps,
final (the last measurements).)");

  py::class_<PyStageRun>(m, "StageRun", R"(The progress of a stage run on a system (run_stage):
pass it again to continue an interrupted stage.)")
      .def(py::init<>())
      .def_property_readonly("done", [](const PyStageRun& r) { return r.progress.done; })
      .def_property_readonly("steps", [](const PyStageRun& r) { return r.progress.steps; })
      .def_property_readonly("no_equilibrium", [](const PyStageRun& r) { return r.progress.no_equilibrium; })
      .def_property_readonly("range_end", [](const PyStageRun& r) { return r.progress.range_end; })
      .def_property_readonly("q_target", [](const PyStageRun& r) { return r.progress.q_target; },
                             "SIC and static stages: the current (at the end: the last) target q; "
                             "pass it as q_prev to the next stage's run_stage, as grains run does")
      .def_property_readonly("reference", [](const PyStageRun& r) {
        return py::make_tuple(r.ref.l1, r.ref.l2, r.ref.tilt);
      });
  m.def(
      "run_stage",
      [](PySystem& ps, std::size_t index, py::object callback, PyStageRun* run, bool progress,
         std::optional<py::tuple> reference, std::optional<double> q_prev) {
        const io::Study& st = ps.study;
        if (index < 1 || index > st.stages.size()) {
          throw ParameterError("index = " + std::to_string(index) + ": must be in [1, " +
                               std::to_string(st.stages.size()) + "] (the study's stages)");
        }
        PyStageRun own;
        PyStageRun& r = run ? *run : own;
        if (!r.have_ref) {
          const Cell& c = ps.sys->cell();
          r.ref = reference ? Reference{(*reference)[0].cast<double>(), (*reference)[1].cast<double>(),
                                        (*reference)[2].cast<double>()}
                            : Reference{c.box(0), c.box(1), c.tilt + c.tilt_remapped};
          r.have_ref = true;
        }
        const StageSpec spec = io::stage_spec(st, index - 1);
        Callback cb(callback);
        PyObserver obs(cb, progress);
        StageStatus status;
        {
          py::gil_scoped_release release;
          status = run_stage(ps.get(), spec, "stage." + std::to_string(index), r.ref,
                             q_prev.value_or(std::numeric_limits<double>::quiet_NaN()), r.progress, obs);
        }
        cb.raise_if_error();
        return status == StageStatus::done ? "done" : "interrupted";
      },
      py::arg("system"), py::arg("index"), py::arg("callback") = py::none(), py::arg("run") = nullptr,
      py::arg("progress") = false, py::arg("reference") = std::nullopt, py::arg("q_prev") = std::nullopt,
      R"(Stage index (1, 2, ...) of the system's study on the system (docs/model.md §7).
callback(event) gets a dict per report: "event" = "series", "state", "creep", "perturb",
"static_state", "snapshot", ("progress" with progress=True) with the measurements and
the event's values; returning False, or an exception (Ctrl-C), stops the stage after
the completed step ("interrupted"; the exception is raised again). run: a StageRun to
continue an interrupted stage. reference: (L_1^0, L_2^0, T^0) of the strains (default:
the cell at the stage's start; pass the first stage's run.reference to the later ones,
as grains run does). q_prev: where a SIC or static stage starts its staircase (an
earlier stage's run.q_target; default: the measured q rounded to a multiple of dq).
Returns "done" or "interrupted".)");

  // ------------------------------------------------------------ static method
  m.def(
      "stiffness_data",
      [](const PySystem& ps) {
        const StaticNetwork net = static_network(*ps.sys);
        Eigen::SparseMatrix<double, Eigen::RowMajor> k = -force_jacobian(net);
        k.makeCompressed();
        const std::size_t dofs = net.dofs();
        py::array_t<double> data(k.nonZeros());
        py::array_t<std::int64_t> indices(k.nonZeros()), indptr(static_cast<py::ssize_t>(dofs + 1));
        std::copy(k.valuePtr(), k.valuePtr() + k.nonZeros(), data.mutable_data());
        std::copy(k.innerIndexPtr(), k.innerIndexPtr() + k.nonZeros(), indices.mutable_data());
        std::copy(k.outerIndexPtr(), k.outerIndexPtr() + dofs + 1, indptr.mutable_data());
        // The unknowns: (grain id, component 0 x, 1 y, 2 theta), then the cell's (id -1).
        py::array_t<std::int64_t> grain(static_cast<py::ssize_t>(dofs)), comp(static_cast<py::ssize_t>(dofs));
        std::vector<std::string> names(dofs);
        const Grains& g = ps.sys->grains();
        for (std::size_t d = 0; d < dofs; ++d) {
          if (d < 3 * net.grains) {
            grain.mutable_data()[d] = g.id[d / 3];
            comp.mutable_data()[d] = static_cast<std::int64_t>(d % 3);
            names[d] = std::string(1, "xyt"[d % 3]);
          } else {
            grain.mutable_data()[d] = -1;
            comp.mutable_data()[d] = -1;
          }
        }
        if (net.cell_dof[0]) names[net.cell_index(0)] = "eps1";
        if (net.cell_dof[1]) names[net.cell_index(1)] = "eps2";
        if (net.shear_dof) names[net.shear_index()] = "tau";
        for (int w = 0; w < 4; ++w) {
          if (net.wall_dof[w]) names[net.wall_index(w)] = "wall" + std::to_string(w);
        }
        py::dict d;
        d["data"] = data;
        d["indices"] = indices;
        d["indptr"] = indptr;
        d["shape"] = py::make_tuple(dofs, dofs);
        d["grain"] = grain;
        d["component"] = comp;
        d["names"] = names;
        d["contacts"] = net.contacts.size();
        return d;
      },
      py::arg("system"),
      "The tangent stiffness K = -dR/dq of the system's contact network in CSR form, with its "
      "index map (grain.stiffness() makes the scipy.sparse matrix).");
  m.def(
      "static_increment",
      [](PySystem& ps, double dsigma1, double dsigma2) {
        const double ds[2] = {dsigma1, dsigma2};
        IncrementResult r;
        {
          py::gil_scoped_release release;
          r = static_load_step(ps.get(), ds);
          ps.get().compute_forces();
        }
        py::dict d;
        d["converged"] = r.converged;
        d["singular"] = r.singular;
        d["iterations"] = r.iterations;
        d["substeps"] = r.substeps;
        d["sliding"] = r.sliding;
        d["opened"] = r.opened;
        d["closed"] = r.closed;
        d["to_sliding"] = r.to_sliding;
        d["to_elastic"] = r.to_elastic;
        d["imbalance"] = r.imbalance;
        d["message"] = r.message;
        return d;
      },
      py::arg("system"), py::arg("dsigma1"), py::arg("dsigma2"),
      "One load increment by the static method (docs/model.md §8): the stress-controlled sides' "
      "targets moved by dsigma1, dsigma2 (units of P), the network followed to the new "
      "equilibrium and applied to the system.");

  // ------------------------------------------------------------ outputs and commands
  m.def(
      "render_data",
      [](const PySystem& ps, double ref_l2, const std::string& label) {
        return render_dict(app::render_data(*ps.sys, ps.pressure(), ref_l2, "", label));
      },
      py::arg("system"), py::arg("ref_l2") = std::numeric_limits<double>::quiet_NaN(), py::arg("label") = "",
      "The data of a picture of the system (docs/file-formats.md, \"render data\").");
  m.def(
      "render_file_data", [](const fs::path& sample) { return render_dict(app::render_data(sample)); },
      py::arg("path"), "The data of a picture of a sample or snapshot file, as grains render draws it.");
  m.def(
      "_run",
      [](const io::Study& study, const std::string& out, bool force, bool quiet, bool pictures,
         double checkpoint_every) {
        app::RunOptions o;
        o.out = out;
        o.force = force;
        o.quiet = quiet;
        o.pictures = pictures;
        o.checkpoint_every = checkpoint_every;
        py::gil_scoped_release release;
        return app::run_study(study, false, o);
      },
      py::arg("study"), py::arg("out"), py::arg("force"), py::arg("quiet"), py::arg("pictures"),
      py::arg("checkpoint_every"));
  m.def(
      "_resume",
      [](const std::string& dir, bool quiet, bool pictures, double checkpoint_every) {
        app::ResumeOptions o;
        o.dir = dir;
        o.quiet = quiet;
        o.pictures = pictures;
        o.checkpoint_every = checkpoint_every;
        py::gil_scoped_release release;
        return app::resume(o);
      },
      py::arg("dir"), py::arg("quiet"), py::arg("pictures"), py::arg("checkpoint_every"));
}
