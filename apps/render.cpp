// Picture data of a sample file, and the call of python/render.py; see render.hpp.
#include "render.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdint>
#include <limits>
#include <memory>
#include <regex>
#include <span>
#include <type_traits>
#include <variant>

#include <fmt/format.h>

#include "commands.hpp"
#include "common.hpp"
#include "grains/analysis.hpp"
#include "grains/core/error.hpp"
#include "grains/system.hpp"
#include "io/hdf5_sample.hpp"
#include "snapshot.hpp"

namespace fs = std::filesystem;

namespace grains::app {

void RenderOptions::validate() const {
  if (color_by != "force" && color_by != "rotation" && color_by != "velocity" && color_by != "none") {
    throw ParameterError("--color-by " + color_by +
                         ": must be one of force, rotation, velocity, none");
  }
  static const std::regex form(R"(([0-9]+)(x([0-9]+))?)");
  std::smatch m;
  if (!size.empty()) {
    bool good = std::regex_match(size, m, form);
    if (good) {
      const long w = std::stol(m[1]);
      const long h = m[3].matched ? std::stol(m[3]) : 0;
      good = w >= 100 && w <= 20000 && (!m[3].matched || (h >= 100 && h <= 20000));
    }
    if (!good) {
      throw ParameterError("--size " + size +
                           ": must be W or WxH in pixels, each in [100, 20000] (e.g. 1200 or 1200x900)");
    }
  }
}

namespace {

double attr_real(const io::Attributes& a, const char* name, double fallback) {
  const auto it = a.find(name);
  if (it == a.end()) return fallback;
  if (const double* d = std::get_if<double>(&it->second)) return *d;
  if (const std::int64_t* i = std::get_if<std::int64_t>(&it->second)) return static_cast<double>(*i);
  return fallback;
}

std::string attr_text(const io::Attributes& a, const char* name, const std::string& fallback) {
  const auto it = a.find(name);
  if (it == a.end()) return fallback;
  if (const std::string* s = std::get_if<std::string>(&it->second)) return *s;
  return fallback;
}

}  // namespace

namespace {

// The picture data's arrays, handed to sink one at a time from the engine
// (no id-order copy of the whole state: a picture of 10^6 disks holds one
// or two arrays beside the System).
void render_arrays(const System& sys, double pressure, const io::ArraySink& sink) {
  const Grains& g = sys.grains();
  const Cell& cell = sys.cell();
  const std::size_t n = g.size();
  const bool walls = cell.walls;
  const double lx = cell.length[0], ly = cell.length[1];
  const auto doubles = [&](const std::string& name, const std::vector<double>& v) {
    sink(name, std::span<const double>(v));
  };
  {
    // Positions wrapped into the cell's window where periodic; the
    // grain-wall contacts, from the centre to the contact point on the wall.
    std::vector<double> x(n), y(n);
    sys.export_field(GrainField::x, x);
    sys.export_field(GrainField::y, y);
    if (!walls) {
      for (std::size_t k = 0; k < n; ++k) {
        x[k] = x[k] - lx * std::floor(x[k] / lx);
        y[k] = y[k] - ly * std::floor(y[k] / ly);
      }
    }
    doubles("x", x);
    doubles("y", y);
    const WallContactData wd = wall_contact_data(sys);
    std::vector<std::uint32_t> wg;
    std::vector<double> wx, wy, wfn;
    for (std::size_t c = 0; c < wd.grain.size(); ++c) {
      const std::uint32_t k = g.id[wd.grain[c]];
      const int w = wd.wall[c];
      const double sign = wall_sign(w);
      wg.push_back(k);
      wx.push_back(wall_axis(w) == 0 ? x[k] - sign * wd.d[c] : x[k]);
      wy.push_back(wall_axis(w) == 1 ? y[k] - sign * wd.d[c] : y[k]);
      wfn.push_back(wd.fn_el[c] / pressure);
    }
    sink("wall_grain", std::span<const std::uint32_t>(wg));
    doubles("wall_x", wx);
    doubles("wall_y", wy);
    doubles("wall_fn", wfn);
    sink("wall_sliding", std::span<const std::uint8_t>(wd.sliding));
  }
  {
    std::vector<double> speed(n), vy(n);
    sys.export_field(GrainField::vx, speed);
    sys.export_field(GrainField::vy, vy);
    for (std::size_t k = 0; k < n; ++k) speed[k] = std::hypot(speed[k], vy[k]);
    doubles("speed", speed);
  }
  {
    std::vector<double> v(n);
    sys.export_field(GrainField::radius, v);
    doubles("radius", v);
    sys.export_field(GrainField::theta, v);
    doubles("theta", v);
  }
  sink("rattler", std::span<const std::uint8_t>(rattlers_by_id(sys)));
  // Grain-grain contacts: from i's centre along the branch vector to j's
  // image; forces in units of P. One array per pass over the contacts.
  const std::size_t nc = contact_count(sys);
  const auto contacts = [&](const std::string& name, auto value) {
    using T = decltype(value(0u, 0u, 0.0, Vec2{}, 0.0, std::uint8_t{0}));
    std::vector<T> v;
    v.reserve(nc);
    for_each_contact(sys, [&](std::uint32_t i, std::uint32_t j, std::size_t, double h, Vec2 nn, double fn_el,
                              double, double, std::uint8_t sliding) {
      v.push_back(value(i, j, h, nn, fn_el, sliding));
    });
    sink(name, std::span<const T>(v));
  };
  const auto distance = [&](std::uint32_t i, std::uint32_t j, double h) {
    return g.radius()[i] + g.radius()[j] - h;  // |r_ij|
  };
  contacts("contact_i", [&](std::uint32_t i, std::uint32_t, double, Vec2, double, std::uint8_t) {
    return static_cast<std::uint32_t>(g.id[i]);
  });
  contacts("contact_bx", [&](std::uint32_t i, std::uint32_t j, double h, Vec2 nn, double, std::uint8_t) {
    return nn.x * distance(i, j, h);
  });
  contacts("contact_by", [&](std::uint32_t i, std::uint32_t j, double h, Vec2 nn, double, std::uint8_t) {
    return nn.y * distance(i, j, h);
  });
  contacts("contact_fn", [&](std::uint32_t, std::uint32_t, double, Vec2, double fn_el, std::uint8_t) {
    return fn_el / pressure;
  });
  contacts("contact_sliding", [&](std::uint32_t, std::uint32_t, double, Vec2, double, std::uint8_t sliding) {
    return sliding;
  });
}

io::Attributes render_attributes(const System& sys, const Measurements& m, double ref_l2,
                                 const std::string& source, const std::string& label) {
  const Cell& cell = sys.cell();
  const bool walls = cell.walls;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  io::Attributes a;
  a["periodic"] = static_cast<std::int64_t>(walls ? 0 : 1);
  a["box_x0"] = walls ? cell.wall[kLeft].position : 0.0;
  a["box_x1"] = walls ? cell.wall[kRight].position : cell.length[0];
  a["box_y0"] = walls ? cell.wall[kBottom].position : 0.0;
  a["box_y1"] = walls ? cell.wall[kTop].position : cell.length[1];
  // A sheared cell is drawn in its window [0, L_1) x [0, L_2), the images
  // across the top and bottom shifted by -+T (render.py).
  a["tilt"] = walls ? 0.0 : cell.tilt;
  a["n"] = static_cast<std::int64_t>(sys.grains().size());
  a["phi"] = m.phi;
  a["z"] = m.z;
  a["x0"] = m.x0;
  a["q"] = m.q;
  a["eps2"] = std::isfinite(ref_l2) && ref_l2 > 0.0 ? 1.0 - m.l2 / ref_l2 : nan;
  a["source"] = source;
  a["label"] = label;
  return a;
}

// The System of a sample or snapshot file, with its pressure and caption.
struct RenderSource {
  std::unique_ptr<System> sys;
  double pressure = 1.0, ref_l2 = 0.0;
  std::string source, label;
};

RenderSource load_render_source(const fs::path& sample) {
  if (!fs::exists(sample)) throw ParameterError(sample.string() + ": file does not exist");
  if (!fs::is_regular_file(sample)) throw ParameterError(sample.string() + ": not a file");
  io::SampleFile file = io::read_sample_h5(sample);
  const io::Attributes& at = file.attributes;
  // The model of the file (its attributes; the study defaults where absent).
  const io::Study model = io::model_from_attributes(file.attributes);
  IntegrationParams ip = io::integration_params(model);
  ip.threads = 1;
  RenderSource r;
  r.sys = std::make_unique<System>(std::move(file.state), io::contact_params(model), ip);
  release_free_memory();
  r.pressure = model.preparation.pressure;
  r.ref_l2 = attr_real(at, "ref_l2", std::numeric_limits<double>::quiet_NaN());
  r.source = sample.filename().string();
  r.label = attr_text(at, "label", "");
  return r;
}

}  // namespace

RenderData render_data(const System& sys, double pressure, double ref_l2, const std::string& source,
                       const std::string& label) {
  RenderData out;
  out.attributes = render_attributes(sys, measure(sys, pressure), ref_l2, source, label);
  render_arrays(sys, pressure, [&](const std::string& name, io::ArraySpan values) {
    std::visit(
        [&](auto v) {
          using T = std::remove_const_t<typename decltype(v)::element_type>;
          out.arrays[name] = std::vector<T>(v.begin(), v.end());
        },
        values);
  });
  return out;
}

RenderData render_data(const fs::path& sample) {
  const RenderSource r = load_render_source(sample);
  return render_data(*r.sys, r.pressure, r.ref_l2, r.source, r.label);
}

void write_render_data(const fs::path& sample, const fs::path& data) {
  const RenderSource r = load_render_source(sample);
  const io::Attributes attrs =
      render_attributes(*r.sys, measure(*r.sys, r.pressure), r.ref_l2, r.source, r.label);
  io::write_arrays_h5(
      data, [&](const io::ArraySink& sink) { render_arrays(*r.sys, r.pressure, sink); }, attrs);
}

std::string render_pictures(const std::vector<std::pair<fs::path, fs::path>>& jobs,
                            const RenderOptions& options, bool& ok) {
  ok = false;
  if (jobs.empty()) {
    ok = true;
    return "";
  }
  const fs::path tmp = fs::temp_directory_path() / fmt::format("grains-render-{}", ::getpid());
  fs::create_directories(tmp);
  std::vector<std::string> args = {"--color-by", options.color_by};
  if (!options.contacts) args.push_back("--no-contacts");
  if (!options.size.empty()) args.insert(args.end(), {"--size", options.size});
  std::string text;
  try {
    for (std::size_t k = 0; k < jobs.size(); ++k) {
      const fs::path data = tmp / fmt::format("{}.h5", k);
      write_render_data(jobs[k].first, data);
      args.push_back(data.string());
      args.push_back(jobs[k].second.string());
    }
    release_free_memory();  // Python draws while this process waits
    text = run_python("render.py", args, tmp, ok);
  } catch (...) {
    std::error_code ec;
    fs::remove_all(tmp, ec);
    throw;
  }
  std::error_code ec;
  fs::remove_all(tmp, ec);
  return text;
}

int render(const RenderCommandOptions& o) {
  o.picture.validate();
  const fs::path in(o.file);
  fs::path out = o.out.empty() ? fs::path(in).replace_extension(".png") : fs::path(o.out);
  const std::string ext = out.extension().string();
  if (ext != ".png" && ext != ".svg" && ext != ".pdf") {
    throw ParameterError("--out " + out.string() + ": the picture must end in .png, .svg or .pdf");
  }
  if (fs::exists(out) && !o.force) {
    throw ParameterError("--out " + out.string() + ": exists (use --force to replace it)");
  }
  if (!out.parent_path().empty() && !fs::is_directory(out.parent_path())) {
    throw ParameterError("--out " + out.string() + ": no directory " + out.parent_path().string());
  }
  bool ok = false;
  const std::string text = render_pictures({{in, out}}, o.picture, ok);
  if (!ok) {
    std::fprintf(stderr, "grains: error: the picture was not drawn: %s\n", text.c_str());
    return 1;
  }
  if (!o.quiet) std::printf("%s\n", text.c_str());
  return 0;
}

}  // namespace grains::app
