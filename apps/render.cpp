// Picture data of a sample file, and the call of python/render.py; see render.hpp.
#include "render.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdint>
#include <limits>
#include <regex>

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

RenderData render_data(const System& sys, double pressure, double ref_l2, const std::string& source,
                       const std::string& label) {
  const Measurements m = measure(sys, pressure);
  const Snapshot snap = make_snapshot(sys);
  const SampleState& st = snap.state;
  const std::size_t n = snap.size();

  RenderData out;
  io::Arrays& arrays = out.arrays;
  std::vector<double> x(n), y(n), speed(n);
  for (std::size_t k = 0; k < n; ++k) {
    x[k] = st.walls ? st.x[k] : st.x[k] - st.lx * std::floor(st.x[k] / st.lx);
    y[k] = st.walls ? st.y[k] : st.y[k] - st.ly * std::floor(st.y[k] / st.ly);
    speed[k] = std::hypot(st.vx[k], st.vy[k]);
  }
  // Grain-grain contacts: from i's centre along the branch vector to j's
  // image; forces in units of P.
  std::vector<double> fn(snap.fn);
  for (double& f : fn) f /= pressure;
  // Grain-wall contacts: from the centre to the contact point on the wall.
  std::vector<double> wx, wy, wfn;
  for (std::size_t c = 0; c < snap.wall_grain.size(); ++c) {
    const std::uint32_t k = snap.wall_grain[c];
    const int w = snap.wall[c];
    const double s = wall_sign(w);
    wx.push_back(wall_axis(w) == 0 ? x[k] - s * snap.wall_d[c] : x[k]);
    wy.push_back(wall_axis(w) == 1 ? y[k] - s * snap.wall_d[c] : y[k]);
    wfn.push_back(snap.wall_fn[c] / pressure);
  }
  arrays["x"] = std::move(x);
  arrays["y"] = std::move(y);
  arrays["radius"] = st.radius;
  arrays["theta"] = st.theta;
  arrays["speed"] = std::move(speed);
  arrays["rattler"] = snap.rattler;
  arrays["contact_i"] = snap.contact_i;
  arrays["contact_bx"] = snap.branch_x;
  arrays["contact_by"] = snap.branch_y;
  arrays["contact_fn"] = std::move(fn);
  arrays["contact_sliding"] = snap.sliding;
  arrays["wall_grain"] = snap.wall_grain;
  arrays["wall_x"] = std::move(wx);
  arrays["wall_y"] = std::move(wy);
  arrays["wall_fn"] = std::move(wfn);
  arrays["wall_sliding"] = snap.wall_sliding;

  const double nan = std::numeric_limits<double>::quiet_NaN();
  io::Attributes& a = out.attributes;
  a["periodic"] = static_cast<std::int64_t>(st.walls ? 0 : 1);
  a["box_x0"] = st.walls ? st.wall_position[kLeft] : 0.0;
  a["box_x1"] = st.walls ? st.wall_position[kRight] : st.lx;
  a["box_y0"] = st.walls ? st.wall_position[kBottom] : 0.0;
  a["box_y1"] = st.walls ? st.wall_position[kTop] : st.ly;
  // A sheared cell is drawn in its window [0, L_1) x [0, L_2), the images
  // across the top and bottom shifted by -+T (render.py).
  a["tilt"] = st.walls ? 0.0 : st.tilt;
  a["n"] = static_cast<std::int64_t>(n);
  a["phi"] = m.phi;
  a["z"] = m.z;
  a["x0"] = m.x0;
  a["q"] = m.q;
  a["eps2"] = std::isfinite(ref_l2) && ref_l2 > 0.0 ? 1.0 - m.l2 / ref_l2 : nan;
  a["source"] = source;
  a["label"] = label;
  return out;
}

RenderData render_data(const fs::path& sample) {
  if (!fs::exists(sample)) throw ParameterError(sample.string() + ": file does not exist");
  if (!fs::is_regular_file(sample)) throw ParameterError(sample.string() + ": not a file");
  const io::SampleFile file = io::read_sample_h5(sample);
  const io::Attributes& at = file.attributes;
  // The model of the file (its attributes; the study defaults where absent).
  const io::Study model = io::model_from_attributes(file.attributes);
  IntegrationParams ip = io::integration_params(model);
  ip.threads = 1;
  const System sys(file.state, io::contact_params(model), ip);
  return render_data(sys, model.preparation.pressure,
                     attr_real(at, "ref_l2", std::numeric_limits<double>::quiet_NaN()),
                     sample.filename().string(), attr_text(at, "label", ""));
}

void write_render_data(const fs::path& sample, const fs::path& data) {
  const RenderData d = render_data(sample);
  io::write_arrays_h5(data, d.arrays, d.attributes);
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
