// Reading and writing plain-text samples (text_sample.hpp).
#include "io/text_sample.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iterator>
#include <string>
#include <string_view>
#include <vector>

#include "grains/core/error.hpp"

namespace grains::io {
namespace fs = std::filesystem;

namespace {

std::string read_whole_file(const fs::path& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr)
    throw IoError(fmt::format("{}: cannot open: {}", path.string(), std::strerror(errno)));
  std::string data;
  std::error_code ec;
  if (const auto size = fs::file_size(path, ec); !ec) data.reserve(size);  // (no doubling)
  char buf[1 << 16];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) data.append(buf, n);
  const bool bad = std::ferror(f) != 0;
  const int err = errno;
  std::fclose(f);
  if (bad) throw IoError(fmt::format("{}: cannot read: {}", path.string(), std::strerror(err)));
  return data;
}

// Whitespace-separated fields of one line, after dropping a '#' comment.
std::vector<std::string_view> split_fields(std::string_view line) {
  if (auto hash = line.find('#'); hash != std::string_view::npos) line = line.substr(0, hash);
  std::vector<std::string_view> fields;
  constexpr std::string_view blanks = " \t\r\v\f";
  std::size_t pos = line.find_first_not_of(blanks);
  while (pos != std::string_view::npos) {
    std::size_t end = line.find_first_of(blanks, pos);
    fields.push_back(line.substr(pos, end == std::string_view::npos ? end : end - pos));
    pos = end == std::string_view::npos ? end : line.find_first_not_of(blanks, end);
  }
  return fields;
}

// Periodic image in [0, L). Values already inside are returned untouched (bit-exact);
// the rounding of x - L floor(x/L) can land on L itself, which is the image 0.
double wrap(double x, double length) {
  if (x >= 0.0 && x < length) return x;
  double w = x - length * std::floor(x / length);
  return (w >= 0.0 && w < length) ? w : 0.0;
}

class LineParser {
 public:
  explicit LineParser(const fs::path& path) : path_(path) {}

  [[noreturn]] void fail(std::size_t line, const std::string& what) const {
    throw IoError(fmt::format("{}:{}: {}", path_.string(), line, what));
  }

  double number(std::string_view field, std::size_t line, const char* name) const {
    double v = 0.0;
    const char* begin = field.data();
    const char* end = begin + field.size();
    // from_chars rejects the leading '+' that printf-style writers may emit.
    if (end - begin >= 2 && *begin == '+' && begin[1] != '-') ++begin;
    auto [ptr, ec] = std::from_chars(begin, end, v);
    if (ec != std::errc() || ptr != end || !std::isfinite(v))
      fail(line, fmt::format("{} = '{}' is not a finite number", name, field));
    return v;
  }

 private:
  const fs::path& path_;
};

}  // namespace

SampleState read_text_sample(const fs::path& path) {
  const std::string data = read_whole_file(path);
  const LineParser parser(path);
  SampleState s;
  // One line per disk at most: no doubling of the arrays while they fill.
  const std::size_t lines = static_cast<std::size_t>(std::count(data.begin(), data.end(), '\n')) + 1;
  s.x.reserve(lines);
  s.y.reserve(lines);
  s.radius.reserve(lines);
  bool have_cell = false;
  std::size_t line_no = 0;
  std::size_t pos = 0;
  while (pos < data.size()) {
    std::size_t eol = data.find('\n', pos);
    if (eol == std::string::npos) eol = data.size();
    const std::string_view line(data.data() + pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    const auto fields = split_fields(line);
    if (fields.empty()) continue;
    if (!have_cell) {
      if (fields.size() != 2 && fields.size() != 3)
        parser.fail(line_no, fmt::format("expected the cell line 'Lx Ly' or 'Lx Ly T', found {} fields",
                                         fields.size()));
      s.lx = parser.number(fields[0], line_no, "Lx");
      s.ly = parser.number(fields[1], line_no, "Ly");
      if (fields.size() == 3) s.tilt = parser.number(fields[2], line_no, "T");
      if (s.lx <= 0.0 || s.ly <= 0.0)
        parser.fail(line_no,
                    fmt::format("cell sides must be positive, found Lx = {}, Ly = {}", s.lx, s.ly));
      if (std::abs(s.tilt) > s.lx)
        parser.fail(line_no, fmt::format("tilt T = {} must be within [-Lx, Lx]", s.tilt));
      have_cell = true;
      continue;
    }
    if (fields.size() != 3)
      parser.fail(line_no, fmt::format("expected 3 fields 'x y d', found {}", fields.size()));
    const double x = parser.number(fields[0], line_no, "x");
    const double y = parser.number(fields[1], line_no, "y");
    const double d = parser.number(fields[2], line_no, "d");
    if (d <= 0.0) parser.fail(line_no, fmt::format("diameter d = {} must be positive", d));
    // Into the cell: y into [0, Ly) (the image below or above moves x by -+T),
    // then x into its row [T y / Ly, T y / Ly + Lx).
    const double wy = wrap(y, s.ly);
    const double x0 = s.tilt * (wy / s.ly);
    double wx = x0 + wrap(x - s.tilt * std::round((y - wy) / s.ly) - x0, s.lx);
    if (!(wx - x0 >= 0.0 && wx - x0 < s.lx)) wx = x0;  // rounded onto the row's end: its start
    s.x.push_back(wx);
    s.y.push_back(wy);
    s.radius.push_back(0.5 * d);
  }
  if (!have_cell) throw IoError(fmt::format("{}: no cell line 'Lx Ly'", path.string()));
  if (s.size() < 2)
    throw IoError(fmt::format("{}: {} disk(s), at least 2 needed", path.string(), s.size()));
  s.resize(s.size());
  try {
    s.validate();
  } catch (const ParameterError& e) {
    throw IoError(fmt::format("{}: invalid sample: {}", path.string(), e.what()));
  }
  return s;
}

void write_text_sample(const fs::path& path, const SampleState& s) {
  if (s.x.size() != s.size() || s.y.size() != s.size())
    throw IoError(fmt::format("{}: inconsistent sample ({} x, {} y, {} radii)", path.string(),
                              s.x.size(), s.y.size(), s.size()));
  std::string out;
  out.reserve(64 * (s.size() + 1));
  auto it = std::back_inserter(out);
  if (s.tilt != 0.0) {
    fmt::format_to(it, "{:.17g} {:.17g} {:.17g}\n", s.lx, s.ly, s.tilt);
  } else {
    fmt::format_to(it, "{:.17g} {:.17g}\n", s.lx, s.ly);
  }
  for (std::size_t k = 0; k < s.size(); ++k)
    fmt::format_to(it, "{:.17g} {:.17g} {:.17g}\n", s.x[k], s.y[k], 2.0 * s.radius[k]);
  write_file_atomic(path, out);
}

}  // namespace grains::io
