// VTK PolyData snapshots (vtk.hpp). Each file is formatted one tuple or cell
// per line into a buffer that goes to the file's temporary copy every
// kChunkBytes (AtomicFile: a ParaView snapshot of 10^6 disks is 640 MB of
// text, which a run need not hold), renamed onto the file once complete: a
// reader (or a ParaView session watching the directory) never sees half a file.
#include "io/vtk.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cstddef>
#include <iterator>
#include <span>
#include <string>
#include <string_view>

namespace grains::io {
namespace fs = std::filesystem;

namespace {

// The buffer goes to the file once it holds this much (at the end of a line);
// one reservation with room for the longest line (a few shortest round-trip
// doubles of at most 24 characters each) keeps it from reallocating.
constexpr std::size_t kChunkBytes = std::size_t{1} << 20;
constexpr std::size_t kLineRoom = 4096;

// The text of a file, sent to `file` every kChunkBytes (none: kept whole).
struct Out : std::string {
  AtomicFile* file = nullptr;
  std::string& str() { return *this; }
  auto it() { return std::back_inserter(str()); }
  void line_done() {
    if (file != nullptr && size() >= kChunkBytes) {
      file->write(*this);
      clear();
    }
  }
  void finish() {  // the rest, and the file renamed into place
    file->write(*this);
    clear();
    file->commit();
  }
};

[[noreturn]] void fail(const fs::path& stem, std::string_view what) {
  throw IoError(fmt::format("{}: VTK snapshot: {}", stem.string(), what));
}

// `owner::name` must have as many entries as `owner::reference`, which has n.
void require_size(const fs::path& stem, std::string_view owner, std::string_view name,
                  std::size_t size, std::string_view reference, std::size_t n) {
  if (size != n)
    fail(stem, fmt::format("{0}::{1} has {2} entries but {0}::{3} has {4}", owner, name, size,
                           reference, n));
}

void check_grains(const fs::path& stem, const VtkGrains& g) {
  const std::size_t n = g.x.size();
  auto require = [&](std::string_view name, std::size_t size) {
    require_size(stem, "VtkGrains", name, size, "x", n);
  };
  require("y", g.y.size());
  require("radius", g.radius.size());
  require("vx", g.vx.size());
  require("vy", g.vy.size());
  require("omega", g.omega.size());
  require("fx", g.fx.size());
  require("fy", g.fy.size());
  require("rattler", g.rattler.size());
  require("id", g.id.size());
}

// Sizes, and indices in range: the contact file reads x, y and id through them.
void check_contacts(const fs::path& stem, const VtkContacts& c, std::size_t grains) {
  const std::size_t m = c.i.size();
  auto require = [&](std::string_view name, std::size_t size) {
    require_size(stem, "VtkContacts", name, size, "i", m);
  };
  require("j", c.j.size());
  require("rx", c.rx.size());
  require("ry", c.ry.size());
  require("fn", c.fn.size());
  require("ft", c.ft.size());
  require("sliding", c.sliding.size());
  for (std::size_t k = 0; k < m; ++k)
    if (c.i[k] >= grains || c.j[k] >= grains)
      fail(stem, fmt::format("contact {} joins grains {} and {}, but there are {} grains", k,
                             c.i[k], c.j[k], grains));
}

fs::path with_suffix(const fs::path& stem, std::string_view suffix) {
  fs::path p = stem;
  p += suffix;
  return p;
}

// The XML header and the periodic cell, which ParaView shows as field data.
void begin_file(Out& out, double lx, double ly, double tilt = 0.0) {
  out +=
      "<?xml version=\"1.0\"?>\n"
      "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\">\n"
      "  <PolyData>\n"
      "    <FieldData>\n"
      "      <DataArray type=\"Float64\" Name=\"cell_lengths\" NumberOfTuples=\"2\" "
      "format=\"ascii\">\n";
  fmt::format_to(out.it(), "        {} {}\n", lx, ly);
  out += "      </DataArray>\n";
  if (tilt != 0.0) {  // a sheared cell (a rectangle's file is as before)
    out +=
        "      <DataArray type=\"Float64\" Name=\"cell_tilt\" NumberOfTuples=\"1\" "
        "format=\"ascii\">\n";
    fmt::format_to(out.it(), "        {}\n", tilt);
    out += "      </DataArray>\n";
  }
  out += "    </FieldData>\n";
}

void begin_piece(Out& out, std::size_t points, std::size_t verts, std::size_t lines) {
  fmt::format_to(out.it(),
                 "    <Piece NumberOfPoints=\"{}\" NumberOfVerts=\"{}\" NumberOfLines=\"{}\" "
                 "NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n",
                 points, verts, lines);
}

void end_file(Out& out) {
  out +=
      "    </Piece>\n"
      "  </PolyData>\n"
      "</VTKFile>\n";
}

// The opening tag of an ASCII DataArray; an empty name is left out (the
// Points array has none).
void array_tag(Out& out, std::string_view type, std::string_view name, int components) {
  auto it = out.it();
  fmt::format_to(it, "        <DataArray type=\"{}\"", type);
  if (!name.empty()) fmt::format_to(it, " Name=\"{}\"", name);
  if (components > 1) fmt::format_to(it, " NumberOfComponents=\"{}\"", components);
  out += " format=\"ascii\">\n";
}

// One line of values: line() appends them.
template <class Line>
void array_line(Out& out, Line&& line) {
  out += "          ";
  line();
  out += '\n';
  out.line_done();
}

// One ASCII DataArray inside a Piece's PointData, CellData, Points or cell
// element; line(k) appends the values of line k (a tuple, or a cell's point ids).
template <class Line>
void data_array(Out& out, std::string_view type, std::string_view name, int components,
                std::size_t lines, Line&& line) {
  array_tag(out, type, name, components);
  for (std::size_t k = 0; k < lines; ++k) array_line(out, [&] { line(k); });
  out += "        </DataArray>\n";
}

void float_array(Out& out, std::string_view name, std::span<const double> v) {
  data_array(out, "Float64", name, 1, v.size(),
             [&](std::size_t k) { fmt::format_to(out.it(), "{}", v[k]); });
}

// (a, b, 0) per entry: VTK vectors and points have 3 components even in 2D.
void planar_array(Out& out, std::string_view name, std::span<const double> a,
                  std::span<const double> b) {
  data_array(out, "Float64", name, 3, a.size(), [&](std::size_t k) {
    fmt::format_to(out.it(), "{} {} 0", a[k], b[k]);
  });
}

// value(k) for k < count; std::uint8_t goes through unsigned so that it prints
// as a number whatever fmt makes of character types.
template <class Value>
void uint_array(Out& out, std::string_view type, std::string_view name, std::size_t count,
                Value&& value) {
  data_array(out, type, name, 1, count, [&](std::size_t k) {
    fmt::format_to(out.it(), "{}", static_cast<unsigned>(value(k)));
  });
}

// The cell element `tag` (Verts, Lines) of `cells` cells that take consecutive
// points, `size` each: connectivity 0, 1, 2, ... and offsets size, 2 size, ...
void consecutive_cells(Out& out, std::string_view tag, std::size_t cells,
                       std::size_t size) {
  auto it = out.it();
  fmt::format_to(it, "      <{}>\n", tag);
  data_array(out, "Int64", "connectivity", 1, cells, [&](std::size_t k) {
    for (std::size_t p = 0; p < size; ++p) {
      if (p > 0) out += ' ';
      fmt::format_to(it, "{}", k * size + p);
    }
  });
  data_array(out, "Int64", "offsets", 1, cells,
             [&](std::size_t k) { fmt::format_to(it, "{}", (k + 1) * size); });
  fmt::format_to(it, "      </{}>\n", tag);
}

void grains_file(Out& out, const VtkFrame& f) {
  const std::size_t n = f.grains;
  std::vector<double> a(n), b(n);  // the array, or the pair, being written
  const auto single = [&](std::string_view name, GrainField field) {
    f.fill(field, a);
    float_array(out, name, a);
  };
  const auto pair = [&](std::string_view name, GrainField fa, GrainField fb) {
    f.fill(fa, a);
    f.fill(fb, b);
    planar_array(out, name, a, b);
  };
  begin_file(out, f.lx, f.ly, f.tilt);
  begin_piece(out, n, n, 0);
  // Default scalars: what ParaView's Glyph filter offers first as Scale Array.
  out += "      <PointData Scalars=\"radius\">\n";
  single("radius", GrainField::radius);
  pair("velocity", GrainField::vx, GrainField::vy);
  single("omega", GrainField::omega);
  pair("force", GrainField::fx, GrainField::fy);
  uint_array(out, "UInt8", "rattler", n, [&](std::size_t k) { return f.rattler[k]; });
  uint_array(out, "UInt32", "id", n, [&](std::size_t k) { return f.id[k]; });
  out += "      </PointData>\n      <Points>\n";
  pair("", GrainField::x, GrainField::y);
  out += "      </Points>\n";
  // ParaView draws no point that lacks a cell: one vertex cell per grain shows
  // the packing as dots before any filter (Glyph uses the points either way).
  consecutive_cells(out, "Verts", n, 1);
  end_file(out);
}

// The contacts, one pass of each_contact per array: every pass must visit
// `contacts` of them.
void contacts_file(Out& out, const fs::path& stem, const VtkFrame& f) {
  const std::size_t m = f.contacts;
  const auto array = [&](std::string_view type, std::string_view name, int components,
                         std::size_t lines_per_contact, auto&& line) {
    array_tag(out, type, name, components);
    std::size_t seen = 0;
    f.each_contact([&](const VtkContact& c) {
      for (std::size_t l = 0; l < lines_per_contact; ++l) array_line(out, [&] { line(c, l); });
      ++seen;
    });
    if (seen != m)
      fail(stem, fmt::format("each_contact visited {} contacts, {} were announced", seen, m));
    out += "        </DataArray>\n";
  };
  const auto number = [&](auto v) { fmt::format_to(out.it(), "{}", v); };
  begin_file(out, f.lx, f.ly, f.tilt);
  begin_piece(out, 2 * m, 0, m);
  out += "      <CellData Scalars=\"fn\">\n";
  array("Float64", "fn", 1, 1, [&](const VtkContact& c, std::size_t) { number(c.fn); });
  array("Float64", "ft", 1, 1, [&](const VtkContact& c, std::size_t) { number(c.ft); });
  // std::uint8_t through unsigned, so that it prints as a number.
  array("UInt8", "sliding", 1, 1,
        [&](const VtkContact& c, std::size_t) { number(static_cast<unsigned>(c.sliding)); });
  // Ids, not indices: they are what the grains file's id array shows.
  array("UInt32", "i", 1, 1, [&](const VtkContact& c, std::size_t) { number(c.i); });
  array("UInt32", "j", 1, 1, [&](const VtkContact& c, std::size_t) { number(c.j); });
  out += "      </CellData>\n      <Points>\n";
  // Point 2k is grain i, point 2k+1 is i + r_ij: j itself, or j's periodic
  // image outside the cell when the contact crosses the boundary.
  array("Float64", "", 3, 2, [&](const VtkContact& c, std::size_t l) {
    if (l == 0)
      fmt::format_to(out.it(), "{} {} 0", c.xi, c.yi);
    else
      fmt::format_to(out.it(), "{} {} 0", c.xi + c.rx, c.yi + c.ry);
  });
  out += "      </Points>\n";
  consecutive_cells(out, "Lines", m, 2);
  end_file(out);
}

}  // namespace

fs::path write_walls_vtp(const fs::path& stem, double lx, double ly, const double position[4],
                         const double force[4]) {
  // Four segments: left and right span the box height, bottom and top its width.
  const double xl = position[0], xr = position[1], yb = position[2], yt = position[3];
  const double pts[8][2] = {{xl, yb}, {xl, yt}, {xr, yb}, {xr, yt},
                            {xl, yb}, {xr, yb}, {xl, yt}, {xr, yt}};
  Out out;
  begin_file(out, lx, ly);
  begin_piece(out, 8, 0, 4);
  out += "      <CellData Scalars=\"force\">\n";
  data_array(out, "Float64", "force", 1, 4,
             [&](std::size_t k) { fmt::format_to(out.it(), "{}", force[k]); });
  data_array(out, "UInt8", "wall", 1, 4,
             [&](std::size_t k) { fmt::format_to(out.it(), "{}", k); });
  out += "      </CellData>\n      <Points>\n";
  data_array(out, "Float64", "", 3, 8, [&](std::size_t p) {
    fmt::format_to(out.it(), "{} {} 0", pts[p][0], pts[p][1]);
  });
  out += "      </Points>\n";
  consecutive_cells(out, "Lines", 4, 2);
  end_file(out);
  const fs::path path = with_suffix(stem, "_walls.vtp");
  write_file_atomic(path, out);
  return path;
}

std::pair<fs::path, fs::path> write_vtp(const fs::path& stem, const VtkFrame& frame) {
  require_size(stem, "VtkFrame", "rattler", frame.rattler.size(), "grains", frame.grains);
  require_size(stem, "VtkFrame", "id", frame.id.size(), "grains", frame.grains);
  std::pair<fs::path, fs::path> paths{with_suffix(stem, "_grains.vtp"),
                                      with_suffix(stem, "_contacts.vtp")};
  const auto write = [](const fs::path& path, auto&& fill) {
    AtomicFile file(path);
    Out out;
    out.file = &file;
    out.reserve(kChunkBytes + kLineRoom);
    fill(out);
    out.finish();
  };
  write(paths.first, [&](Out& out) { grains_file(out, frame); });
  write(paths.second, [&](Out& out) { contacts_file(out, stem, frame); });
  return paths;
}

std::pair<fs::path, fs::path> write_vtp(const fs::path& stem, const VtkGrains& g,
                                        const VtkContacts& c) {
  // Everything is checked first, so that a bad frame leaves no file behind.
  check_grains(stem, g);
  check_contacts(stem, c, g.x.size());
  VtkFrame f;
  f.lx = g.lx;
  f.ly = g.ly;
  f.tilt = g.tilt;
  f.grains = g.x.size();
  f.fill = [&](GrainField field, std::span<double> out) {
    const std::vector<double>* v = nullptr;
    switch (field) {
      case GrainField::x: v = &g.x; break;
      case GrainField::y: v = &g.y; break;
      case GrainField::radius: v = &g.radius; break;
      case GrainField::vx: v = &g.vx; break;
      case GrainField::vy: v = &g.vy; break;
      case GrainField::omega: v = &g.omega; break;
      case GrainField::fx: v = &g.fx; break;
      case GrainField::fy: v = &g.fy; break;
      case GrainField::theta:
      case GrainField::wall_ft: fail(stem, "a grains file has no theta or wall_ft");
    }
    std::copy(v->begin(), v->end(), out.begin());
  };
  f.rattler = g.rattler;
  f.id = g.id;
  f.contacts = c.i.size();
  f.each_contact = [&](const std::function<void(const VtkContact&)>& visit) {
    for (std::size_t k = 0; k < c.i.size(); ++k) {
      visit({g.id[c.i[k]], g.id[c.j[k]], g.x[c.i[k]], g.y[c.i[k]], c.rx[k], c.ry[k], c.fn[k], c.ft[k],
             c.sliding[k]});
    }
  };
  return write_vtp(stem, f);
}

}  // namespace grains::io
