// VTK PolyData snapshots (vtk.hpp). Each file goes into a buffer, one tuple
// or cell per line of text (ascii) or as raw values after the XML (binary),
// that goes to the file's temporary copy every kChunkBytes (AtomicFile: a
// ParaView snapshot of 10^6 disks is 276 MB binary, 705 MB of text, which a
// run need not hold), renamed onto the file once complete: a reader (or a
// ParaView session watching the directory) never sees half a file.
#include "io/vtk.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cstddef>
#include <cstring>
#include <functional>
#include <initializer_list>
#include <iterator>
#include <span>
#include <string>
#include <string_view>
#include <vector>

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

enum class VtkType { float64, uint8, uint32, int64 };

std::string_view type_name(VtkType t) {
  switch (t) {
    case VtkType::float64: return "Float64";
    case VtkType::uint8: return "UInt8";
    case VtkType::uint32: return "UInt32";
    case VtkType::int64: return "Int64";
  }
  return "";
}

std::size_t type_size(VtkType t) {
  switch (t) {
    case VtkType::float64:
    case VtkType::int64: return 8;
    case VtkType::uint32: return 4;
    case VtkType::uint8: return 1;
  }
  return 0;
}

// Where a DataArray's values go, one line (a tuple, or a cell's point ids)
// at a time: an indented text line of shortest round-trip numbers, or their
// raw bytes (little-endian, as the file declares) in the appended section.
struct Values {
  Out& out;
  bool binary;
  VtkType type;
  std::size_t count = 0;  // values so far

  template <class T>
  void raw(T v) {
    char bytes[sizeof(T)];
    std::memcpy(bytes, &v, sizeof(T));
    if constexpr (std::endian::native == std::endian::big) std::reverse(bytes, bytes + sizeof(T));
    out.append(bytes, sizeof(T));
  }
  template <class T, class Put>
  void line(std::initializer_list<T> v, Put&& put) {
    if (!binary) out += "          ";
    bool first = true;
    for (const T x : v) {
      if (!binary && !first) out += ' ';
      first = false;
      put(x);
    }
    if (!binary) out += '\n';
    count += v.size();
    out.line_done();
  }
  void reals(std::initializer_list<double> v) {
    line(v, [&](double x) {
      if (binary)
        raw(x);
      else
        fmt::format_to(out.it(), "{}", x);
    });
  }
  void ints(std::initializer_list<std::uint64_t> v) {
    line(v, [&](std::uint64_t x) {
      if (!binary) {
        fmt::format_to(out.it(), "{}", x);
      } else if (type == VtkType::uint8) {
        raw(static_cast<std::uint8_t>(x));
      } else if (type == VtkType::uint32) {
        raw(static_cast<std::uint32_t>(x));
      } else {
        raw(static_cast<std::int64_t>(x));
      }
    });
  }
};

// One .vtp file's XML and data arrays. ASCII: each array written where it is
// declared. Binary: each declared with its offset into the appended section
// (header_type UInt64: each array's block is its byte count, then its bytes),
// its values produced at the end, in the same order, after the XML.
class Writer {
 public:
  using Producer = std::function<void(Values&)>;
  Writer(Out& out, const fs::path& stem, bool binary) : out_(out), stem_(stem), binary_(binary) {}

  void text(std::string_view s) { out_ += s; }

  // The XML header and the periodic cell, which ParaView shows as field data.
  void begin_file(double lx, double ly, double tilt = 0.0) {
    out_ += "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\"";
    out_ += binary_ ? " header_type=\"UInt64\">\n" : ">\n";
    out_ += "  <PolyData>\n    <FieldData>\n";
    field("cell_lengths", {lx, ly});
    if (tilt != 0.0) field("cell_tilt", {tilt});  // a sheared cell (a rectangle's file is as before)
    out_ += "    </FieldData>\n";
  }

  void begin_piece(std::size_t points, std::size_t verts, std::size_t lines) {
    fmt::format_to(out_.it(),
                   "    <Piece NumberOfPoints=\"{}\" NumberOfVerts=\"{}\" NumberOfLines=\"{}\" "
                   "NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n",
                   points, verts, lines);
  }

  // A DataArray of `values` values inside a Piece's PointData, CellData,
  // Points or cell element; an empty name is left out (the Points array has none).
  void array(VtkType type, std::string_view name, int components, std::size_t values, Producer produce) {
    auto it = out_.it();
    fmt::format_to(it, "        <DataArray type=\"{}\"", type_name(type));
    if (!name.empty()) fmt::format_to(it, " Name=\"{}\"", name);
    if (components > 1) fmt::format_to(it, " NumberOfComponents=\"{}\"", components);
    if (binary_) {
      declare_appended(type, values, std::move(produce));
      return;
    }
    out_ += " format=\"ascii\">\n";
    run(type, values, produce);
    out_ += "        </DataArray>\n";
  }

  // The cell element `tag` (Verts, Lines) of `cells` cells that take consecutive
  // points, `size` each: connectivity 0, 1, 2, ... and offsets size, 2 size, ...
  void consecutive_cells(std::string_view tag, std::size_t cells, std::size_t size) {
    fmt::format_to(out_.it(), "      <{}>\n", tag);
    array(VtkType::int64, "connectivity", 1, cells * size, [cells, size](Values& v) {
      for (std::uint64_t k = 0; k < cells; ++k) {
        if (size == 1)
          v.ints({k});
        else
          v.ints({k * size, k * size + 1});
      }
    });
    array(VtkType::int64, "offsets", 1, cells, [cells, size](Values& v) {
      for (std::uint64_t k = 0; k < cells; ++k) v.ints({(k + 1) * size});
    });
    fmt::format_to(out_.it(), "      </{}>\n", tag);
  }

  // The end of the XML; binary: then the appended section.
  void end_file() {
    out_ += "    </Piece>\n  </PolyData>\n";
    if (binary_) {
      out_ += "  <AppendedData encoding=\"raw\">\n   _";
      for (Pending& a : pending_) {
        values_raw(static_cast<std::uint64_t>(a.values * type_size(a.type)));
        run(a.type, a.values, a.produce);
      }
      out_ += "\n  </AppendedData>\n";
    }
    out_ += "</VTKFile>\n";
  }

 private:
  struct Pending {
    VtkType type;
    std::size_t values;
    Producer produce;
  };

  void field(std::string_view name, std::initializer_list<double> v) {
    fmt::format_to(out_.it(), "      <DataArray type=\"Float64\" Name=\"{}\" NumberOfTuples=\"{}\"", name,
                   v.size());
    if (binary_) {
      const std::vector<double> copy(v);
      declare_appended(VtkType::float64, copy.size(), [copy](Values& values) {
        for (const double x : copy) values.raw(x);
        values.count = copy.size();
      });
      return;
    }
    out_ += " format=\"ascii\">\n        ";
    bool first = true;
    for (const double x : v) {
      if (!first) out_ += ' ';
      first = false;
      fmt::format_to(out_.it(), "{}", x);
    }
    out_ += "\n      </DataArray>\n";
  }

  void declare_appended(VtkType type, std::size_t values, Producer produce) {
    fmt::format_to(out_.it(), " format=\"appended\" offset=\"{}\"/>\n", offset_);
    offset_ += sizeof(std::uint64_t) + values * type_size(type);
    pending_.push_back({type, values, std::move(produce)});
  }

  void values_raw(std::uint64_t bytes) {
    Values v{out_, true, VtkType::int64};
    v.raw(bytes);
  }

  // The values, which must be as many as declared.
  void run(VtkType type, std::size_t values, const Producer& produce) {
    Values v{out_, binary_, type};
    produce(v);
    if (v.count != values)
      fail(stem_, fmt::format("an array of {} values was given {}", values, v.count));
  }

  Out& out_;
  const fs::path& stem_;
  bool binary_;
  std::uint64_t offset_ = 0;
  std::vector<Pending> pending_;
};

void grains_file(Writer& w, const VtkFrame& f) {
  const std::size_t n = f.grains;
  std::vector<double> a(n), b(n);  // the array, or the pair, being written
  const auto single = [&](std::string_view name, GrainField field) {
    w.array(VtkType::float64, name, 1, n, [&, field](Values& v) {
      f.fill(field, a);
      for (std::size_t k = 0; k < n; ++k) v.reals({a[k]});
    });
  };
  // (a, b, 0) per grain: VTK vectors and points have 3 components even in 2D.
  const auto pair = [&](std::string_view name, GrainField fa, GrainField fb) {
    w.array(VtkType::float64, name, 3, 3 * n, [&, fa, fb](Values& v) {
      f.fill(fa, a);
      f.fill(fb, b);
      for (std::size_t k = 0; k < n; ++k) v.reals({a[k], b[k], 0.0});
    });
  };
  w.begin_file(f.lx, f.ly, f.tilt);
  w.begin_piece(n, n, 0);
  // Default scalars: what ParaView's Glyph filter offers first as Scale Array.
  w.text("      <PointData Scalars=\"radius\">\n");
  single("radius", GrainField::radius);
  pair("velocity", GrainField::vx, GrainField::vy);
  single("omega", GrainField::omega);
  pair("force", GrainField::fx, GrainField::fy);
  w.array(VtkType::uint8, "rattler", 1, n, [&](Values& v) {
    for (std::size_t k = 0; k < n; ++k) v.ints({f.rattler[k]});
  });
  w.array(VtkType::uint32, "id", 1, n, [&](Values& v) {
    for (std::size_t k = 0; k < n; ++k) v.ints({f.id[k]});
  });
  w.text("      </PointData>\n      <Points>\n");
  pair("", GrainField::x, GrainField::y);
  w.text("      </Points>\n");
  // ParaView draws no point that lacks a cell: one vertex cell per grain shows
  // the packing as dots before any filter (Glyph uses the points either way).
  w.consecutive_cells("Verts", n, 1);
  w.end_file();
}

// The contacts, one pass of each_contact per array: every pass must visit
// `contacts` of them.
void contacts_file(Writer& w, const fs::path& stem, const VtkFrame& f) {
  const std::size_t m = f.contacts;
  const auto array = [&](VtkType type, std::string_view name, int components, auto line) {
    const std::size_t lines = components == 3 ? 2 : 1;  // the points: two per contact
    w.array(type, name, components, lines * components * m, [&f, &stem, m, line](Values& v) {
      std::size_t seen = 0;
      f.each_contact([&](const VtkContact& c) {
        line(v, c);
        ++seen;
      });
      if (seen != m)
        fail(stem, fmt::format("each_contact visited {} contacts, {} were announced", seen, m));
    });
  };
  w.begin_file(f.lx, f.ly, f.tilt);
  w.begin_piece(2 * m, 0, m);
  w.text("      <CellData Scalars=\"fn\">\n");
  array(VtkType::float64, "fn", 1, [](Values& v, const VtkContact& c) { v.reals({c.fn}); });
  array(VtkType::float64, "ft", 1, [](Values& v, const VtkContact& c) { v.reals({c.ft}); });
  array(VtkType::uint8, "sliding", 1, [](Values& v, const VtkContact& c) { v.ints({c.sliding}); });
  // Ids, not indices: they are what the grains file's id array shows.
  array(VtkType::uint32, "i", 1, [](Values& v, const VtkContact& c) { v.ints({c.i}); });
  array(VtkType::uint32, "j", 1, [](Values& v, const VtkContact& c) { v.ints({c.j}); });
  w.text("      </CellData>\n      <Points>\n");
  // Point 2k is grain i, point 2k+1 is i + r_ij: j itself, or j's periodic
  // image outside the cell when the contact crosses the boundary.
  array(VtkType::float64, "", 3, [](Values& v, const VtkContact& c) {
    v.reals({c.xi, c.yi, 0.0});
    v.reals({c.xi + c.rx, c.yi + c.ry, 0.0});
  });
  w.text("      </Points>\n");
  w.consecutive_cells("Lines", m, 2);
  w.end_file();
}

}  // namespace

fs::path write_walls_vtp(const fs::path& stem, double lx, double ly, const double position[4],
                         const double force[4]) {
  // Four segments: left and right span the box height, bottom and top its width.
  const double xl = position[0], xr = position[1], yb = position[2], yt = position[3];
  const double pts[8][2] = {{xl, yb}, {xl, yt}, {xr, yb}, {xr, yt},
                            {xl, yb}, {xr, yb}, {xl, yt}, {xr, yt}};
  Out out;
  Writer w(out, stem, false);
  w.begin_file(lx, ly);
  w.begin_piece(8, 0, 4);
  w.text("      <CellData Scalars=\"force\">\n");
  w.array(VtkType::float64, "force", 1, 4, [&](Values& v) {
    for (int k = 0; k < 4; ++k) v.reals({force[k]});
  });
  w.array(VtkType::uint8, "wall", 1, 4, [&](Values& v) {
    for (std::uint64_t k = 0; k < 4; ++k) v.ints({k});
  });
  w.text("      </CellData>\n      <Points>\n");
  w.array(VtkType::float64, "", 3, 24, [&](Values& v) {
    for (const auto& p : pts) v.reals({p[0], p[1], 0.0});
  });
  w.text("      </Points>\n");
  w.consecutive_cells("Lines", 4, 2);
  w.end_file();
  const fs::path path = with_suffix(stem, "_walls.vtp");
  write_file_atomic(path, out);
  return path;
}

std::pair<fs::path, fs::path> write_vtp(const fs::path& stem, const VtkFrame& frame, VtpEncoding encoding) {
  require_size(stem, "VtkFrame", "rattler", frame.rattler.size(), "grains", frame.grains);
  require_size(stem, "VtkFrame", "id", frame.id.size(), "grains", frame.grains);
  std::pair<fs::path, fs::path> paths{with_suffix(stem, "_grains.vtp"),
                                      with_suffix(stem, "_contacts.vtp")};
  const bool binary = encoding == VtpEncoding::binary;
  const auto write = [&](const fs::path& path, auto&& fill) {
    AtomicFile file(path);
    Out out;
    out.file = &file;
    out.reserve(kChunkBytes + kLineRoom);
    Writer w(out, stem, binary);
    fill(w);
    out.finish();
  };
  write(paths.first, [&](Writer& w) { grains_file(w, frame); });
  write(paths.second, [&](Writer& w) { contacts_file(w, stem, frame); });
  return paths;
}

std::pair<fs::path, fs::path> write_vtp(const fs::path& stem, const VtkGrains& g,
                                        const VtkContacts& c, VtpEncoding encoding) {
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
  return write_vtp(stem, f, encoding);
}

}  // namespace grains::io
