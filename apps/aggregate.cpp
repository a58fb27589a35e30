// `grains aggregate`: the statistics of an ensemble's samples, stage by stage,
// on a common eps_2 grid (docs/model.md §9).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "commands.hpp"
#include "common.hpp"
#include "grains/core/error.hpp"
#include "io/output.hpp"

namespace grains::app {
namespace fs = std::filesystem;

namespace {

struct Table {
  std::vector<std::string> columns;
  std::vector<std::vector<double>> rows;
  int column(const std::string& name) const {
    const auto it = std::find(columns.begin(), columns.end(), name);
    return it == columns.end() ? -1 : static_cast<int>(it - columns.begin());
  }
};

Table read_csv(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw io::IoError(fmt::format("cannot read {}", path.string()));
  Table t;
  std::string line;
  if (!std::getline(in, line)) return t;
  std::stringstream header(line);
  for (std::string c; std::getline(header, c, ',');) t.columns.push_back(c);
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::vector<double> row;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) row.push_back(std::strtod(c.c_str(), nullptr));
    if (row.size() == t.columns.size()) t.rows.push_back(std::move(row));
  }
  return t;
}

// The kinds of the stages, in order, from a run's summary.json.
std::vector<std::string> stage_kinds(const std::string& summary) {
  std::vector<std::string> kinds;
  const auto stages = summary.find("\"stages\"");
  if (stages == std::string::npos) return kinds;
  const std::string pat = "\"kind\": \"";
  for (auto at = summary.find(pat, stages); at != std::string::npos; at = summary.find(pat, at + 1)) {
    const auto start = at + pat.size();
    kinds.push_back(summary.substr(start, summary.find('"', start) - start));
  }
  return kinds;
}

// Linear interpolation of y(x) at x0 over rows sorted by x (NaN outside).
double interpolate(const std::vector<std::pair<double, double>>& xy, double x0) {
  if (xy.empty() || x0 < xy.front().first || x0 > xy.back().first) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const auto hi = std::lower_bound(xy.begin(), xy.end(), x0,
                                   [](const std::pair<double, double>& p, double x) { return p.first < x; });
  if (hi == xy.begin()) return hi->second;
  const auto lo = hi - 1;
  if (hi->first == lo->first) return hi->second;
  const double w = (x0 - lo->first) / (hi->first - lo->first);
  return lo->second + w * (hi->second - lo->second);
}

const char* const kQuantities[] = {"q", "epsv", "z", "xs", "ec", "f2"};

// One sweep point (or the whole ensemble): its tables in out, and the mean
// over the grid of q's r.m.s. deviation in its first aggregated stage (the
// band width; NaN if none).
double aggregate_point(const std::vector<fs::path>& samples, const fs::path& out, int points,
                       std::size_t& written) {
  const std::vector<std::string> kinds = stage_kinds(read_file(samples.front() / "summary.json"));
  fs::create_directories(out);
  double band = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t stage = 1; stage <= kinds.size(); ++stage) {
    const StageKind kind = parse_name<StageKind>(kinds[stage - 1], "summary.json stage kind");
    // SRC: the time series; SIC and static: the equilibrium states.
    const char* source = kind == StageKind::src ? "series.csv"
                         : kind == StageKind::sic || kind == StageKind::static_method ? "states.csv"
                                                                                       : nullptr;
    if (!source) continue;
    // Per sample and quantity, (eps_2, value) sorted by eps_2.
    std::vector<std::map<std::string, std::vector<std::pair<double, double>>>> curves;
    double lo = -std::numeric_limits<double>::infinity(), hi = std::numeric_limits<double>::infinity();
    for (const fs::path& s : samples) {
      const Table t = read_csv(s / source);
      const int cs = t.column("stage"), ce = t.column("eps2");
      if (cs < 0 || ce < 0) throw io::IoError(fmt::format("{}: no stage or eps2 column", (s / source).string()));
      std::map<std::string, std::vector<std::pair<double, double>>> c;
      for (const char* qname : kQuantities) {
        const int cq = t.column(qname);
        if (cq < 0) continue;
        auto& xy = c[qname];
        for (const auto& row : t.rows) {
          if (static_cast<std::size_t>(row[cs]) == stage && std::isfinite(row[ce]) && std::isfinite(row[cq])) {
            xy.emplace_back(row[ce], row[cq]);
          }
        }
        std::stable_sort(xy.begin(), xy.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
      }
      const auto& q = c["q"];
      if (q.size() < 2) continue;
      lo = std::max(lo, q.front().first);
      hi = std::min(hi, q.back().first);
      curves.push_back(std::move(c));
    }
    if (curves.empty() || !(hi > lo)) continue;
    // The common grid: where every sample has data.
    std::vector<std::string> cols = {"eps2", "samples"};
    for (const char* qname : kQuantities) {
      cols.push_back(std::string(qname) + "_mean");
      cols.push_back(std::string(qname) + "_rms");
    }
    std::string text;
    for (std::size_t k = 0; k < cols.size(); ++k) text += (k ? "," : "") + cols[k];
    text += "\n";
    double q_rms_sum = 0.0;
    for (int p = 0; p < points; ++p) {
      const double e = lo + (hi - lo) * static_cast<double>(p) / static_cast<double>(points - 1);
      text += fmt::format("{},{}", e, curves.size());
      for (const char* qname : kQuantities) {
        double sum = 0.0, sum2 = 0.0;
        std::size_t n = 0;
        for (auto& c : curves) {
          const double v = interpolate(c[qname], e);
          if (!std::isfinite(v)) continue;
          sum += v;
          sum2 += v * v;
          ++n;
        }
        const double mean = n ? sum / static_cast<double>(n) : std::numeric_limits<double>::quiet_NaN();
        // r.m.s. deviation from the mean over the samples (1/K).
        const double rms = n ? std::sqrt(std::max(0.0, sum2 / static_cast<double>(n) - mean * mean))
                             : std::numeric_limits<double>::quiet_NaN();
        if (std::string_view(qname) == "q") q_rms_sum += rms;
        text += fmt::format(",{},{}", mean, rms);
      }
      text += "\n";
    }
    io::write_file_atomic(out / fmt::format("stage{}_{}.csv", stage, to_string(kind)), text);
    ++written;
    if (!std::isfinite(band)) band = q_rms_sum / static_cast<double>(points);
  }
  return band;
}

// The number after "key": in a JSON text (NaN if absent).
double json_number(const std::string& json, const std::string& key) {
  const std::string pat = "\"" + key + "\": ";
  const auto at = json.find(pat);
  return at == std::string::npos ? std::numeric_limits<double>::quiet_NaN()
                                 : std::strtod(json.c_str() + at + pat.size(), nullptr);
}

}  // namespace

int aggregate(const AggregateOptions& o) {
  const fs::path dir(o.dir);
  if (!fs::exists(dir / "samples")) {
    throw ParameterError(fmt::format("aggregate {}: not an ensemble directory (no samples/)", o.dir));
  }
  if (o.points < 2) throw ParameterError(fmt::format("--points = {}: must be >= 2", o.points));
  // The finished samples (a summary.json without error, no checkpoint),
  // grouped by sweep point (ids p<pp>_<k>; without a sweep, one group).
  std::map<std::string, std::vector<fs::path>> groups;
  for (const auto& e : fs::directory_iterator(dir / "samples")) {
    const fs::path s = e.path();
    if (!fs::exists(s / "summary.json") || fs::exists(s / "checkpoint.h5")) continue;
    if (read_file(s / "summary.json").find("\"error\"") != std::string::npos) continue;
    const std::string id = s.filename().string();
    const auto cut = id.find('_');
    groups[id.front() == 'p' && cut != std::string::npos ? id.substr(0, cut) : std::string()].push_back(s);
  }
  if (groups.empty()) throw ParameterError(fmt::format("aggregate {}: no finished sample", o.dir));
  std::size_t written = 0, count = 0;
  std::string band = "point,n,samples,band_width\n";
  std::vector<std::pair<double, double>> width_of_n;
  for (auto& [point, samples] : groups) {
    std::sort(samples.begin(), samples.end());
    count += samples.size();
    const fs::path out = point.empty() ? dir / "aggregate" : dir / "aggregate" / point;
    const double w = aggregate_point(samples, out, o.points, written);
    const double n = json_number(read_file(samples.front() / "summary.json"), "n");
    band += fmt::format("{},{},{},{}\n", point.empty() ? "all" : point, n, samples.size(), w);
    if (std::isfinite(w) && w > 0.0 && n > 0.0 && samples.size() > 1) width_of_n.emplace_back(n, w);
  }
  fs::create_directories(dir / "aggregate");
  io::write_file_atomic(dir / "aggregate" / "band_width.csv", band);
  // The band width against N: w = C N^b by least squares in log-log (b is
  // expected near -1/2), where the points have at least two sizes.
  std::sort(width_of_n.begin(), width_of_n.end());
  if (width_of_n.size() >= 2 && width_of_n.front().first < width_of_n.back().first) {
    double sx = 0.0, sy = 0.0, sxx = 0.0, sxy = 0.0;
    for (const auto& [n, w] : width_of_n) {
      sx += std::log(n);
      sy += std::log(w);
      sxx += std::log(n) * std::log(n);
      sxy += std::log(n) * std::log(w);
    }
    const double m = static_cast<double>(width_of_n.size());
    const double b = (m * sxy - sx * sy) / (m * sxx - sx * sx);
    const double c = std::exp((sy - b * sx) / m);
    io::JsonObject j;
    j.set("exponent", b).set("prefactor", c).set("points", width_of_n.size()).set("expected", -0.5);
    io::write_file_atomic(dir / "aggregate" / "band_width_fit.json", j.dump() + "\n");
  }
  // The bands, with Debian's matplotlib; a missing Python is a warning.
  bool ok = false;
  const std::string plots = run_plot_script("plot_aggregate.py", dir, ok);
  if (!o.quiet) {
    std::fprintf(stderr, "grains aggregate: %zu samples, %zu table(s) in %s\n", count, written,
                 (dir / "aggregate").string().c_str());
    std::fprintf(stderr, ok ? "grains aggregate: plots: %s\n" : "grains aggregate: warning: no plots: %s\n",
                 plots.c_str());
  }
  return 0;
}

}  // namespace grains::app
