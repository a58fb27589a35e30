// HDF5 sample files (hdf5_sample.hpp), on the HDF5 C API.
// Every hid_t lives in an Hid so that error paths close what they opened; every
// HDF5 failure becomes an IoError carrying the path and the reason taken from
// the HDF5 error stack (whose automatic printing is switched off).
#include "io/hdf5_sample.hpp"

#include <fmt/format.h>
#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <iterator>
#include <limits>
#include <memory>
#include <new>
#include <optional>
#include <stdexcept>
#include <span>
#include <system_error>
#include <utility>
#include <vector>

#include "grains/core/error.hpp"

namespace grains::io {
namespace fs = std::filesystem;

namespace {

// Owning hid_t with its close function.
class Hid {
 public:
  using Closer = herr_t (*)(hid_t);
  Hid() = default;
  Hid(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  Hid(const Hid&) = delete;
  Hid& operator=(const Hid&) = delete;
  Hid(Hid&& o) noexcept : id_(std::exchange(o.id_, -1)), closer_(o.closer_) {}
  Hid& operator=(Hid&& o) noexcept {
    if (this != &o) {
      close();
      id_ = std::exchange(o.id_, -1);
      closer_ = o.closer_;
    }
    return *this;
  }
  ~Hid() { close(); }

  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }
  // Closes now; the status matters for files, whose close writes the metadata.
  herr_t close() {
    herr_t status = 0;
    if (id_ >= 0 && closer_ != nullptr) status = closer_(id_);
    id_ = -1;
    return status;
  }

 private:
  hid_t id_ = -1;
  Closer closer_ = nullptr;
};

void init_hdf5() {
  // Errors are reported through IoError; HDF5 must not print its stack to stderr.
  static const bool silenced = [] {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)silenced;
  H5Eclear2(H5E_DEFAULT);
}

herr_t collect_error(unsigned, const H5E_error2_t* e, void* data) {
  if (e->desc != nullptr && e->desc[0] != '\0')
    static_cast<std::vector<std::string>*>(data)->emplace_back(e->desc);
  return 0;
}

// The outermost HDF5 message says what failed, the innermost one why.
std::string hdf5_reason() {
  std::vector<std::string> messages;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_DOWNWARD, collect_error, &messages);
  H5Eclear2(H5E_DEFAULT);
  if (messages.empty()) return "unknown HDF5 error";
  if (messages.size() == 1 || messages.front() == messages.back()) return messages.front();
  return messages.front() + ": " + messages.back();
}

// Error context of one file: every message starts with the path.
class Context {
 public:
  explicit Context(const fs::path& path) : path_(path) {}

  [[noreturn]] void fail(const std::string& what) const {
    throw IoError(fmt::format("{}: {}", path_.string(), what));
  }
  [[noreturn]] void fail_hdf5(const std::string& what) const {
    throw IoError(fmt::format("{}: {} ({})", path_.string(), what, hdf5_reason()));
  }
  hid_t check(hid_t id, const std::string& what) const {
    if (id < 0) fail_hdf5(what);
    return id;
  }
  Hid own(hid_t id, Hid::Closer closer, const std::string& what) const {
    return Hid(check(id, what), closer);
  }

 private:
  const fs::path& path_;
};

// A dataset of the given shape, and its file dataspace.
struct Dataset {
  Hid space, dset;
};
Dataset create_dataset(const Context& ctx, hid_t file, const char* name, hid_t file_type,
                       std::span<const hsize_t> dims, const std::string& what) {
  Dataset d;
  // Zero-sized dimensions (an empty contact table) are valid HDF5 dataspaces.
  d.space = ctx.own(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose, what);
  // No modification times in the object headers: the same data gives the same
  // bytes, so interrupted-and-resumed runs can be compared file by file.
  Hid dcpl = ctx.own(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, what);
  ctx.check(H5Pset_obj_track_times(dcpl.get(), false), what);
  d.dset = ctx.own(H5Dcreate2(file, name, file_type, d.space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT),
                   H5Dclose, what);
  return d;
}

void write_dataset(const Context& ctx, hid_t file, const char* name, hid_t file_type,
                   hid_t mem_type, std::span<const hsize_t> dims, const void* data) {
  const std::string what = fmt::format("cannot write dataset '{}'", name);
  const Dataset d = create_dataset(ctx, file, name, file_type, dims, what);
  hsize_t count = 1;
  for (hsize_t e : dims) count *= e;
  if (count > 0)
    ctx.check(H5Dwrite(d.dset.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), what);
}

void write_doubles(const Context& ctx, hid_t file, const char* name, const std::vector<double>& v,
                   std::span<const hsize_t> dims) {
  write_dataset(ctx, file, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, dims, v.data());
}

// An n x 2 dataset of doubles from its two columns, interleaved a block of
// rows at a time (a snapshot of 10^6 disks holds no n x 2 copy).
void write_column_pair(const Context& ctx, hid_t file, const char* name, std::span<const double> a,
                       std::span<const double> b) {
  const std::string what = fmt::format("cannot write dataset '{}'", name);
  const hsize_t n = a.size();
  const hsize_t dims[] = {n, 2};
  const Dataset d = create_dataset(ctx, file, name, H5T_IEEE_F64LE, dims, what);
  constexpr hsize_t kRows = 1 << 15;
  std::vector<double> rows(2 * std::min(n, kRows));
  for (hsize_t k0 = 0; k0 < n; k0 += kRows) {
    const hsize_t count = std::min(kRows, n - k0);
    for (hsize_t k = 0; k < count; ++k) {
      rows[2 * k] = a[k0 + k];
      rows[2 * k + 1] = b[k0 + k];
    }
    const hsize_t start[] = {k0, 0}, block[] = {count, 2};
    ctx.check(H5Sselect_hyperslab(d.space.get(), H5S_SELECT_SET, start, nullptr, block, nullptr), what);
    Hid memory = ctx.own(H5Screate_simple(2, block, nullptr), H5Sclose, what);
    ctx.check(
        H5Dwrite(d.dset.get(), H5T_NATIVE_DOUBLE, memory.get(), d.space.get(), H5P_DEFAULT, rows.data()),
        what);
  }
}

Hid scalar_space(const Context& ctx, const std::string& what) {
  return ctx.own(H5Screate(H5S_SCALAR), H5Sclose, what);
}

void write_attribute(const Context& ctx, hid_t loc, const std::string& name,
                     const AttributeValue& value) {
  const std::string what = fmt::format("cannot write attribute '{}'", name);
  Hid space = scalar_space(ctx, what);
  if (const auto* d = std::get_if<double>(&value)) {
    Hid attr = ctx.own(
        H5Acreate2(loc, name.c_str(), H5T_IEEE_F64LE, space.get(), H5P_DEFAULT, H5P_DEFAULT),
        H5Aclose, what);
    ctx.check(H5Awrite(attr.get(), H5T_NATIVE_DOUBLE, d), what);
  } else if (const auto* i = std::get_if<std::int64_t>(&value)) {
    Hid attr =
        ctx.own(H5Acreate2(loc, name.c_str(), H5T_STD_I64LE, space.get(), H5P_DEFAULT, H5P_DEFAULT),
                H5Aclose, what);
    ctx.check(H5Awrite(attr.get(), H5T_NATIVE_INT64, i), what);
  } else {
    // Variable-length UTF-8: what h5py and most tools read back as a str.
    const std::string& s = std::get<std::string>(value);
    if (s.find('\0') != std::string::npos) ctx.fail(what + ": string contains a NUL byte");
    Hid type = ctx.own(H5Tcopy(H5T_C_S1), H5Tclose, what);
    ctx.check(H5Tset_size(type.get(), H5T_VARIABLE), what);
    ctx.check(H5Tset_cset(type.get(), H5T_CSET_UTF8), what);
    Hid attr =
        ctx.own(H5Acreate2(loc, name.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                H5Aclose, what);
    const char* p = s.c_str();
    ctx.check(H5Awrite(attr.get(), type.get(), &p), what);
  }
}

// The contacts and the step count of s, whatever its per-grain arrays.
void check_sample_header(const Context& ctx, const SampleState& s) {
  const std::size_t m = s.contact_i.size();
  if (s.contact_j.size() != m || s.contact_ft.size() != m)
    ctx.fail(
        fmt::format("inconsistent sample: contact_i, contact_j, contact_ft have {}, {}, {} entries",
                    m, s.contact_j.size(), s.contact_ft.size()));
  if (s.steps > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
    ctx.fail(fmt::format("steps = {} does not fit the int64 attribute", s.steps));
}

void check_sample_sizes(const Context& ctx, const SampleState& s) {
  const std::size_t n = s.size();
  auto require = [&](std::size_t got, const char* name) {
    if (got != n)
      ctx.fail(fmt::format("inconsistent sample: {} has {} entries for {} grains", name, got, n));
  };
  require(s.x.size(), "x");
  require(s.y.size(), "y");
  require(s.vx.size(), "vx");
  require(s.vy.size(), "vy");
  require(s.omega.size(), "omega");
  require(s.theta.size(), "theta");
  check_sample_header(ctx, s);
}

// Creates temporary_path(path), lets fill(file) write into it, closes it and
// renames it onto path; on any failure the temporary file is removed.
template <class Fill>
void write_atomically(const Context& ctx, const fs::path& path, Fill&& fill) {
  init_hdf5();
  const fs::path tmp = temporary_path(path);
  try {
    const std::string what = fmt::format("cannot create temporary file {}", tmp.filename().string());
    // The HDF5 1.8 file format (readable by HDF5 1.8 and later, h5py
    // included): every piece of metadata carries a checksum, so that a damaged
    // file is refused on reading instead of being parsed as it is (which can
    // crash the HDF5 library or make it loop).
    Hid fapl = ctx.own(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, what);
    ctx.check(H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V18, H5F_LIBVER_V18), what);
    // In this format the root group's header would hold its times: none, as
    // for the datasets (the same data, the same bytes).
    Hid fcpl = ctx.own(H5Pcreate(H5P_FILE_CREATE), H5Pclose, what);
    ctx.check(H5Pset_obj_track_times(fcpl.get(), false), what);
    Hid file = ctx.own(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose, what);
    fill(file.get());
    if (file.close() < 0)
      ctx.fail_hdf5(fmt::format("cannot close temporary file {}", tmp.filename().string()));
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
  commit_file(tmp, path);
}

// The file's contents: the per-grain arrays from fill, one or two of n
// doubles at a time; wall_ft (n x 4) where with_wall_ft.
void write_contents(const Context& ctx, hid_t f, const SampleState& s, std::size_t grains,
                    const GrainFill& fill, bool with_wall_ft, const Attributes& attrs) {
  const hsize_t n = grains, m = s.contact_i.size();
  const hsize_t dims_n[] = {n}, dims_2[] = {2}, dims_m[] = {m};
  std::vector<double> a(n), b(n);
  const auto pair = [&](const char* name, GrainField fa, GrainField fb) {
    fill(fa, a);
    fill(fb, b);
    write_column_pair(ctx, f, name, a, b);
  };
  const auto single = [&](const char* name, GrainField field) {
    fill(field, a);
    write_doubles(ctx, f, name, a, dims_n);
  };
  pair("position", GrainField::x, GrainField::y);
  single("radius", GrainField::radius);
  pair("velocity", GrainField::vx, GrainField::vy);
  single("omega", GrainField::omega);
  single("theta", GrainField::theta);
  write_doubles(ctx, f, "cell_lengths", {s.lx, s.ly}, dims_2);
  write_doubles(ctx, f, "cell_velocity", {s.vlx, s.vly}, dims_2);
  // A sheared cell only (a rectangle's file is as before).
  if (s.tilt != 0.0 || s.vtilt != 0.0) write_doubles(ctx, f, "cell_tilt", {s.tilt, s.vtilt}, dims_2);
  write_dataset(ctx, f, "contact_i", H5T_STD_U32LE, H5T_NATIVE_UINT32, dims_m, s.contact_i.data());
  write_dataset(ctx, f, "contact_j", H5T_STD_U32LE, H5T_NATIVE_UINT32, dims_m, s.contact_j.data());
  write_doubles(ctx, f, "contact_ft", s.contact_ft, dims_m);
  if (s.walls) {
    const hsize_t dims_4[] = {4};
    write_doubles(ctx, f, "wall_position",
                  {s.wall_position[0], s.wall_position[1], s.wall_position[2], s.wall_position[3]},
                  dims_4);
    write_doubles(ctx, f, "wall_velocity",
                  {s.wall_velocity[0], s.wall_velocity[1], s.wall_velocity[2], s.wall_velocity[3]},
                  dims_4);
    if (with_wall_ft) {
      std::vector<double>().swap(a);
      std::vector<double>().swap(b);
      std::vector<double> w(4 * n);
      fill(GrainField::wall_ft, w);
      const hsize_t dims_n4[] = {n, 4};
      write_doubles(ctx, f, "wall_ft", w, dims_n4);
    }
  }

  write_attribute(ctx, f, "time", s.time);
  write_attribute(ctx, f, "steps", static_cast<std::int64_t>(s.steps));
  write_attribute(ctx, f, "n", static_cast<std::int64_t>(n));
  write_attribute(ctx, f, "format", std::string(kSampleFormat));
  write_attribute(ctx, f, "format_version", kSampleFormatVersion);
  for (const auto& [name, value] : attrs) write_attribute(ctx, f, name, value);
}

bool is_reserved(const std::string& name) {
  return std::any_of(std::begin(kReservedAttributes), std::end(kReservedAttributes),
                     [&](const char* r) { return name == r; });
}


bool has_link(hid_t file, const char* name) { return H5Lexists(file, name, H5P_DEFAULT) > 0; }

// Conversion exception handler of a read: values beyond the range of the
// memory type (a negative contact index, one above 2^32) fail the read
// instead of being clipped into it.
H5T_conv_ret_t refuse_out_of_range(H5T_conv_except_t except, hid_t, hid_t, void*, void*, void* flag) {
  if (except == H5T_CONV_EXCEPT_RANGE_HI || except == H5T_CONV_EXCEPT_RANGE_LOW) {
    *static_cast<bool*>(flag) = true;
    return H5T_CONV_ABORT;
  }
  return H5T_CONV_UNHANDLED;
}

// Reads a whole numeric dataset converted to mem_type, after checking its shape.
// expected: one entry per dimension, nullopt where any extent is accepted.
template <class T>
std::vector<T> read_dataset(const Context& ctx, hid_t file, const char* name, hid_t mem_type,
                            std::vector<std::optional<hsize_t>> expected,
                            std::vector<hsize_t>* dims_out = nullptr) {
  const std::string what = fmt::format("cannot read dataset '{}'", name);
  Hid dset = ctx.own(H5Dopen2(file, name, H5P_DEFAULT), H5Dclose, what);
  Hid space = ctx.own(H5Dget_space(dset.get()), H5Sclose, what);
  Hid type = ctx.own(H5Dget_type(dset.get()), H5Tclose, what);
  const H5T_class_t cls = H5Tget_class(type.get());
  const bool want_float = H5Tget_class(mem_type) == H5T_FLOAT;
  if (!(cls == H5T_INTEGER || (want_float && cls == H5T_FLOAT)))
    ctx.fail(fmt::format("dataset '{}' has type class {}, expected {}", name, static_cast<int>(cls),
                         want_float ? "a number" : "an integer"));
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 0) ctx.fail_hdf5(what);
  std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
  if (rank > 0) ctx.check(H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr), what);
  bool ok = dims.size() == expected.size();
  for (std::size_t k = 0; ok && k < dims.size(); ++k) ok = !expected[k] || *expected[k] == dims[k];
  if (!ok) {
    auto show = [](const auto& v, auto f) {
      std::string s = "(";
      for (std::size_t k = 0; k < v.size(); ++k) s += (k ? ", " : "") + f(v[k]);
      return s + ")";
    };
    ctx.fail(fmt::format("dataset '{}' has shape {}, expected {}", name,
                         show(dims, [](hsize_t d) { return std::to_string(d); }),
                         show(expected, [](const std::optional<hsize_t>& d) {
                           return d ? std::to_string(*d) : std::string("any");
                         })));
  }
  // The extent of a damaged or hand-made file may be anything: the data must
  // fit in memory, and a contiguous (or compact) dataset must hold them in the
  // file, else its whole extent would be allocated and filled with fill values.
  hsize_t count = 1;
  for (hsize_t d : dims) {
    if (d != 0 && count > std::numeric_limits<std::size_t>::max() / sizeof(T) / d)
      ctx.fail(fmt::format("dataset '{}' is too large ({} dimensions of up to {} entries)", name,
                           dims.size(), *std::max_element(dims.begin(), dims.end())));
    count *= d;
  }
  if (count > 0) {
    Hid dcpl = ctx.own(H5Dget_create_plist(dset.get()), H5Pclose, what);
    const H5D_layout_t layout = H5Pget_layout(dcpl.get());
    const std::size_t element = H5Tget_size(type.get());
    if (layout < 0 || element == 0) ctx.fail_hdf5(what);
    const hsize_t stored = H5Dget_storage_size(dset.get());
    if ((layout == H5D_CONTIGUOUS || layout == H5D_COMPACT) &&
        (count > std::numeric_limits<hsize_t>::max() / element || stored < count * element))
      ctx.fail(fmt::format("dataset '{}' holds {} bytes of data, its {} entries need {}", name, stored,
                           count, count > std::numeric_limits<hsize_t>::max() / element
                                      ? std::string("more")
                                      : std::to_string(count * element)));
  }
  std::vector<T> data;
  try {
    data.resize(count);
  } catch (const std::bad_alloc&) {
    ctx.fail(fmt::format("dataset '{}' ({} entries) does not fit in memory", name, count));
  }
  if (count > 0) {
    Hid xfer = ctx.own(H5Pcreate(H5P_DATASET_XFER), H5Pclose, what);
    bool out_of_range = false;
    ctx.check(H5Pset_type_conv_cb(xfer.get(), refuse_out_of_range, &out_of_range), what);
    if (H5Dread(dset.get(), mem_type, H5S_ALL, H5S_ALL, xfer.get(), data.data()) < 0) {
      if (!out_of_range) ctx.fail_hdf5(what);
      H5Eclear2(H5E_DEFAULT);
      ctx.fail(fmt::format("dataset '{}' holds values out of the range of {}", name,
                           want_float ? "a double" : "its integer type"));
    }
  }
  if (dims_out != nullptr) *dims_out = dims;
  return data;
}

// Values a sample must not carry: NaN and infinities (positions, radii and the
// cell are checked by SampleState::validate with their own messages).
void require_finite(const Context& ctx, const char* name, const std::vector<double>& v) {
  for (std::size_t k = 0; k < v.size(); ++k) {
    if (!std::isfinite(v[k]))
      ctx.fail(fmt::format("dataset '{}' holds a non-finite value ({}) at entry {}", name, v[k], k));
  }
}

void split_pairs(const std::vector<double>& xy, std::vector<double>& a, std::vector<double>& b) {
  a.resize(xy.size() / 2);
  b.resize(xy.size() / 2);
  for (std::size_t k = 0; k < a.size(); ++k) {
    a[k] = xy[2 * k];
    b[k] = xy[2 * k + 1];
  }
}

herr_t collect_name(hid_t, const char* name, const H5A_info_t*, void* data) {
  static_cast<std::vector<std::string>*>(data)->emplace_back(name);
  return 0;
}

// A scalar (or one-element) integer, float or string attribute; nullopt for
// anything else, which other tools may have added and we do not interpret.
std::optional<AttributeValue> read_attribute(const Context& ctx, hid_t loc,
                                             const std::string& name) {
  const std::string what = fmt::format("cannot read attribute '{}'", name);
  Hid attr = ctx.own(H5Aopen(loc, name.c_str(), H5P_DEFAULT), H5Aclose, what);
  Hid type = ctx.own(H5Aget_type(attr.get()), H5Tclose, what);
  Hid space = ctx.own(H5Aget_space(attr.get()), H5Sclose, what);
  if (H5Sget_simple_extent_npoints(space.get()) != 1) return std::nullopt;
  switch (H5Tget_class(type.get())) {
    case H5T_INTEGER: {
      std::int64_t v = 0;
      ctx.check(H5Aread(attr.get(), H5T_NATIVE_INT64, &v), what);
      return v;
    }
    case H5T_FLOAT: {
      double v = 0.0;
      ctx.check(H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &v), what);
      return v;
    }
    case H5T_STRING: {
      // Read with the file's own string type: no character-set conversion needed.
      Hid mem = ctx.own(H5Tcopy(type.get()), H5Tclose, what);
      const htri_t variable = H5Tis_variable_str(type.get());
      if (variable < 0) ctx.fail_hdf5(what);
      if (variable > 0) {
        char* p = nullptr;
        ctx.check(H5Aread(attr.get(), mem.get(), &p), what);
        std::string v = p != nullptr ? p : "";
        H5free_memory(p);
        return v;
      }
      const std::size_t size = H5Tget_size(type.get());
      std::string v(size, '\0');
      ctx.check(H5Aread(attr.get(), mem.get(), v.data()), what);
      if (H5Tget_strpad(type.get()) == H5T_STR_SPACEPAD)
        v.erase(v.find_last_not_of(' ') + 1);
      else
        v.erase(std::min(v.find('\0'), v.size()));
      return v;
    }
    default: return std::nullopt;
  }
}

double as_double(const AttributeValue& v) {
  if (const auto* d = std::get_if<double>(&v)) return *d;
  if (const auto* i = std::get_if<std::int64_t>(&v)) return static_cast<double>(*i);
  return std::numeric_limits<double>::quiet_NaN();
}


std::uint64_t little_endian(const unsigned char* p, std::size_t bytes) {
  std::uint64_t v = 0;
  for (std::size_t k = bytes; k-- > 0;) v = (v << 8) | p[k];
  return v;
}

// The global heap collections of a file, where HDF5 keeps the variable-length
// strings of attributes, carry no checksum even in the 1.8 format, and HDF5
// 1.10 parses them without bounds checks: an object of size 0 makes it loop
// for ever, one larger than its collection makes it read outside it (a
// crash). Every collection ("GCOL", version 1; HDF5 file format specification
// III.E) is checked here before the library may read one: its objects
// (headers with zero reserved bytes, distinct indices, data padded to 8 bytes)
// tile it exactly, the free space (index 0) last. This reads the whole file
// once more (at disk or cache speed, small beside the parsing).
void check_global_heaps(const Context& ctx, const fs::path& path) {
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (file == nullptr) ctx.fail(fmt::format("cannot open: {}", std::strerror(errno)));
  const std::unique_ptr<std::FILE, int (*)(std::FILE*)> closer(file, std::fclose);
  std::error_code ec;
  const std::uint64_t file_size = fs::file_size(path, ec);
  if (ec) ctx.fail(fmt::format("cannot read: {}", ec.message()));
  // The size of lengths, from a superblock at the start (versions 0-1: byte
  // 14, versions 2-3: byte 10); 8 (the default) otherwise.
  unsigned char super[16] = {};
  std::size_t lengths = 8;
  if (std::fread(super, 1, sizeof super, file) == sizeof super &&
      std::memcmp(super, "\x89HDF\r\n\x1a\n", 8) == 0)
    lengths = super[8] < 2 ? super[14] : super[10];
  if (lengths != 2 && lengths != 4 && lengths != 8) return;  // HDF5 refuses such a superblock itself
  const std::size_t header = 8 + lengths, object_header = 8 + lengths;

  auto damaged = [&](std::uint64_t at, const char* why) {
    ctx.fail(fmt::format("damaged file: the global heap at byte {} {}", at, why));
  };
  auto check_collection = [&](std::uint64_t at) {
    unsigned char head[16];
    if (std::fseek(file, static_cast<long>(at), SEEK_SET) != 0 ||
        std::fread(head, 1, header, file) != header)
      return;  // cut short: HDF5 fails on it with an error
    if (head[4] != 1 || head[5] != 0 || head[6] != 0 || head[7] != 0) return;  // not one (or HDF5 refuses it)
    const std::uint64_t size = little_endian(head + 8, lengths);
    if (size < header || size > file_size - at) damaged(at, "has an impossible size");
    std::vector<unsigned char> c(size);
    if (std::fseek(file, static_cast<long>(at), SEEK_SET) != 0 ||
        std::fread(c.data(), 1, c.size(), file) != c.size())
      damaged(at, "cannot be read");
    std::vector<bool> seen(65536, false);
    std::uint64_t p = header;
    while (p + object_header <= size) {
      const unsigned index = static_cast<unsigned>(little_endian(&c[p], 2));
      const std::uint64_t bytes = little_endian(&c[p + 8], lengths);
      if (little_endian(&c[p + 4], 4) != 0) damaged(at, "has an object with nonzero reserved bytes");
      if (index == 0) {  // the free space, its header included: the rest of the collection
        if (bytes != size - p) damaged(at, "has free space that does not end the collection");
        p = size;
        break;
      }
      if (seen[index]) damaged(at, "has two objects of the same index");
      seen[index] = true;
      if (bytes > size - p - object_header) damaged(at, "has an object larger than the collection");
      const std::uint64_t padded = (bytes + 7) / 8 * 8;
      if (padded > size - p - object_header) damaged(at, "has an object larger than the collection");
      p += object_header + padded;
    }
  };

  // Every "GCOL" signature, read in blocks that overlap by 3 bytes.
  std::vector<std::uint64_t> found;
  constexpr std::size_t kBlock = std::size_t{1} << 20;
  std::vector<char> buf(kBlock + 3);
  std::uint64_t base = 0;  // file offset of buf[0]
  std::size_t have = 0;
  if (std::fseek(file, 0, SEEK_SET) != 0) ctx.fail("cannot read");
  while (true) {
    const std::size_t keep = std::min<std::size_t>(have, 3);
    std::memmove(buf.data(), buf.data() + have - keep, keep);
    base += have - keep;
    const std::size_t n = std::fread(buf.data() + keep, 1, kBlock, file);
    have = keep + n;
    for (std::size_t i = 0; i + 4 <= have;) {
      const void* hit = ::memmem(buf.data() + i, have - i, "GCOL", 4);
      if (hit == nullptr) break;
      const std::size_t at = static_cast<std::size_t>(static_cast<const char*>(hit) - buf.data());
      found.push_back(base + at);
      i = at + 1;
    }
    if (n == 0) break;
  }
  for (std::uint64_t at : found) check_collection(at);
}

// Opens an existing HDF5 file read-only; plain messages for a missing or
// unreadable file and for a file that is not HDF5 (HDF5's own are obscure).
Hid open_for_reading(const Context& ctx, const fs::path& path) {
  if (::access(path.c_str(), R_OK) != 0)
    ctx.fail(fmt::format("cannot open: {}", std::strerror(errno)));
  init_hdf5();
  if (H5Fis_hdf5(path.c_str()) <= 0) {
    H5Eclear2(H5E_DEFAULT);
    ctx.fail("not an HDF5 file");
  }
  check_global_heaps(ctx, path);
  return ctx.own(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose, "cannot open");
}

std::vector<std::string> root_attribute_names(const Context& ctx, hid_t f) {
  std::vector<std::string> names;
  ctx.check(H5Aiterate2(f, H5_INDEX_NAME, H5_ITER_INC, nullptr, collect_name, &names),
            "cannot list the root attributes");
  return names;
}

herr_t collect_link(hid_t, const char* name, const H5L_info_t*, void* data) {
  static_cast<std::vector<std::string>*>(data)->emplace_back(name);
  return 0;
}

template <class T>
void write_array(const Context& ctx, hid_t f, const std::string& name, std::span<const T> v) {
  const hsize_t dims[] = {v.size()};
  if constexpr (std::is_same_v<T, double>) {
    write_dataset(ctx, f, name.c_str(), H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, dims, v.data());
  } else if constexpr (std::is_same_v<T, std::uint32_t>) {
    write_dataset(ctx, f, name.c_str(), H5T_STD_U32LE, H5T_NATIVE_UINT32, dims, v.data());
  } else if constexpr (std::is_same_v<T, std::int64_t>) {
    write_dataset(ctx, f, name.c_str(), H5T_STD_I64LE, H5T_NATIVE_INT64, dims, v.data());
  } else if constexpr (std::is_same_v<T, std::int8_t>) {
    write_dataset(ctx, f, name.c_str(), H5T_STD_I8LE, H5T_NATIVE_INT8, dims, v.data());
  } else {
    static_assert(std::is_same_v<T, std::uint8_t>);
    write_dataset(ctx, f, name.c_str(), H5T_STD_U8LE, H5T_NATIVE_UINT8, dims, v.data());
  }
}

}  // namespace

void write_arrays_h5(const fs::path& path, const Arrays& arrays, const Attributes& attrs) {
  write_arrays_h5(
      path,
      [&](const ArraySink& sink) {
        for (const auto& [name, value] : arrays) sink(name, as_span(value));
      },
      attrs);
}

void write_arrays_h5(const fs::path& path, const std::function<void(const ArraySink&)>& produce,
                     const Attributes& attrs) {
  const Context ctx(path);
  write_atomically(ctx, path, [&](hid_t f) {
    produce([&](const std::string& name, ArraySpan values) {
      std::visit([&](auto v) { write_array(ctx, f, name, v); }, values);
    });
    for (const auto& [name, value] : attrs) write_attribute(ctx, f, name, value);
  });
}

namespace {
// A damaged file may declare sizes (of a string, a dataset) that cannot be
// allocated: an IoError naming the file, as for any other damage.
template <class Read>
auto guard_memory(const fs::path& path, Read&& read) {
  try {
    return read();
  } catch (const std::bad_alloc&) {
    throw IoError(fmt::format("{}: does not fit in memory (a damaged file?)", path.string()));
  } catch (const std::length_error&) {
    throw IoError(fmt::format("{}: does not fit in memory (a damaged file?)", path.string()));
  }
}
}  // namespace

struct ArraysReader::Impl {
  fs::path path;  // (the Context keeps a reference)
  Context ctx{path};
  Hid file;
  Attributes attributes;
  std::vector<std::string> names;  // the datasets, in name order

  explicit Impl(const fs::path& p) : path(p) {
    file = open_for_reading(ctx, path);
    const hid_t f = file.get();
    for (const std::string& name : root_attribute_names(ctx, f)) {
      if (auto v = read_attribute(ctx, f, name)) attributes.emplace(name, std::move(*v));
    }
    ctx.check(H5Literate(f, H5_INDEX_NAME, H5_ITER_INC, nullptr, collect_link, &names),
              "cannot list the datasets");
    std::sort(names.begin(), names.end());
  }

  std::size_t length(const std::string& name) const {
    const std::string what = fmt::format("cannot read dataset '{}'", name);
    Hid dset = ctx.own(H5Dopen2(file.get(), name.c_str(), H5P_DEFAULT), H5Dclose, what);
    Hid space = ctx.own(H5Dget_space(dset.get()), H5Sclose, what);
    const hssize_t points = H5Sget_simple_extent_npoints(space.get());
    if (points < 0) ctx.fail_hdf5(what);
    return static_cast<std::size_t>(points);
  }

  ArrayValue read(const std::string& name) const {
    const hid_t f = file.get();
    const std::string what = fmt::format("cannot read dataset '{}'", name);
    Hid dset = ctx.own(H5Dopen2(f, name.c_str(), H5P_DEFAULT), H5Dclose, what);
    Hid type = ctx.own(H5Dget_type(dset.get()), H5Tclose, what);
    const H5T_class_t cls = H5Tget_class(type.get());
    const std::size_t size = H5Tget_size(type.get());
    const bool is_signed = cls == H5T_INTEGER && H5Tget_sign(type.get()) == H5T_SGN_2;
    const std::vector<std::optional<hsize_t>> any{std::nullopt};
    const char* n = name.c_str();
    if (cls == H5T_FLOAT) return read_dataset<double>(ctx, f, n, H5T_NATIVE_DOUBLE, any);
    if (cls == H5T_INTEGER && size == 4 && !is_signed)
      return read_dataset<std::uint32_t>(ctx, f, n, H5T_NATIVE_UINT32, any);
    if (cls == H5T_INTEGER && size == 8 && is_signed)
      return read_dataset<std::int64_t>(ctx, f, n, H5T_NATIVE_INT64, any);
    if (cls == H5T_INTEGER && size == 1 && is_signed)
      return read_dataset<std::int8_t>(ctx, f, n, H5T_NATIVE_INT8, any);
    if (cls == H5T_INTEGER && size == 1) return read_dataset<std::uint8_t>(ctx, f, n, H5T_NATIVE_UINT8, any);
    ctx.fail(fmt::format("dataset '{}' has a type this reader does not know", name));
  }
};

ArraysReader::ArraysReader(const fs::path& path)
    : impl_(guard_memory(path, [&] { return std::make_unique<Impl>(path); })) {}
ArraysReader::~ArraysReader() = default;
const Attributes& ArraysReader::attributes() const { return impl_->attributes; }
const std::vector<std::string>& ArraysReader::names() const { return impl_->names; }
bool ArraysReader::contains(const std::string& name) const {
  return std::binary_search(impl_->names.begin(), impl_->names.end(), name);
}
std::optional<std::size_t> ArraysReader::length(const std::string& name) const {
  if (!contains(name)) return std::nullopt;
  return impl_->length(name);
}
std::optional<ArrayValue> ArraysReader::read(const std::string& name) const {
  if (!contains(name)) return std::nullopt;
  return guard_memory(impl_->path, [&] { return impl_->read(name); });
}

ArraysFile read_arrays_h5(const fs::path& path) {
  const ArraysReader r(path);
  ArraysFile out;
  out.attributes = r.attributes();
  for (const std::string& name : r.names()) out.arrays.emplace(name, *r.read(name));
  return out;
}

namespace {
void check_attributes(const Context& ctx, const Attributes& attrs) {
  for (const auto& entry : attrs)
    if (is_reserved(entry.first))
      ctx.fail(fmt::format("attribute name '{}' is reserved", entry.first));
}
}  // namespace

void write_sample_h5(const fs::path& path, const SampleState& s, const Attributes& attrs) {
  const Context ctx(path);
  check_sample_sizes(ctx, s);
  check_attributes(ctx, attrs);
  const GrainFill copy = [&](GrainField f, std::span<double> out) {
    const std::vector<double>& v = sample_field(s, f);
    std::copy(v.begin(), v.end(), out.begin());
  };
  const bool wall_ft = s.walls && !s.wall_ft.empty();
  write_atomically(ctx, path, [&](hid_t f) { write_contents(ctx, f, s, s.size(), copy, wall_ft, attrs); });
}

void write_sample_h5(const fs::path& path, const SampleState& s, std::size_t n, const GrainFill& fill,
                     const Attributes& attrs) {
  const Context ctx(path);
  check_sample_header(ctx, s);
  check_attributes(ctx, attrs);
  write_atomically(ctx, path, [&](hid_t f) { write_contents(ctx, f, s, n, fill, s.walls, attrs); });
}

static SampleFile read_sample_unguarded(const fs::path& path) {
  const Context ctx(path);
  Hid file = open_for_reading(ctx, path);
  const hid_t f = file.get();

  SampleFile out;
  const std::vector<std::string> names = root_attribute_names(ctx, f);
  std::optional<AttributeValue> format, version, time, steps, count;
  for (const std::string& name : names) {
    std::optional<AttributeValue> v = read_attribute(ctx, f, name);
    if (name == "format")
      format = v;
    else if (name == "format_version")
      version = v;
    else if (name == "time")
      time = v;
    else if (name == "steps")
      steps = v;
    else if (name == "n")
      count = v;
    else if (v)
      out.attributes.emplace(name, std::move(*v));
  }
  // A file without the format attributes (written by hand, e.g. with h5py) is accepted.
  if (format) {
    const auto* name = std::get_if<std::string>(&*format);
    if (name == nullptr || *name != kSampleFormat)
      ctx.fail(fmt::format("attribute format is not '{}'", kSampleFormat));
  }
  if (version) {
    const auto* v = std::get_if<std::int64_t>(&*version);
    if (v == nullptr || *v < 1 || *v > kSampleFormatVersion)
      ctx.fail(fmt::format("unsupported format_version (this build reads 1 to {})",
                           kSampleFormatVersion));
  }

  for (const char* name : {"position", "radius", "cell_lengths"})
    if (!has_link(f, name)) ctx.fail(fmt::format("required dataset '{}' is missing", name));
  SampleState& s = out.state;
  s.radius = read_dataset<double>(ctx, f, "radius", H5T_NATIVE_DOUBLE, {std::nullopt});
  const hsize_t n = s.radius.size();
  s.resize(n);
  split_pairs(read_dataset<double>(ctx, f, "position", H5T_NATIVE_DOUBLE, {n, 2}), s.x, s.y);
  const auto cell = read_dataset<double>(ctx, f, "cell_lengths", H5T_NATIVE_DOUBLE, {2});
  s.lx = cell[0];
  s.ly = cell[1];
  // The other numbers, which validate() does not look at, must be finite.
  const auto finite = [&](const char* name, std::vector<std::optional<hsize_t>> shape) {
    std::vector<double> v = read_dataset<double>(ctx, f, name, H5T_NATIVE_DOUBLE, std::move(shape));
    require_finite(ctx, name, v);
    return v;
  };
  if (has_link(f, "velocity")) split_pairs(finite("velocity", {n, 2}), s.vx, s.vy);
  if (has_link(f, "omega")) s.omega = finite("omega", {n});
  if (has_link(f, "theta")) s.theta = finite("theta", {n});
  if (has_link(f, "cell_velocity")) {
    const auto v = finite("cell_velocity", {2});
    s.vlx = v[0];
    s.vly = v[1];
  }
  if (has_link(f, "cell_tilt")) {
    const auto v = finite("cell_tilt", {2});
    s.tilt = v[0];
    s.vtilt = v[1];
  }
  // Walls (docs/model.md §5b): their presence makes the sample a walled one.
  if (has_link(f, "wall_position")) {
    const auto p = read_dataset<double>(ctx, f, "wall_position", H5T_NATIVE_DOUBLE, {4});
    s.walls = true;
    for (int w = 0; w < 4; ++w) s.wall_position[w] = p[w];
    if (has_link(f, "wall_velocity")) {
      const auto v = finite("wall_velocity", {4});
      for (int w = 0; w < 4; ++w) s.wall_velocity[w] = v[w];
    }
    if (has_link(f, "wall_ft")) {
      s.wall_ft = finite("wall_ft", {n, 4});
    }
  } else if (has_link(f, "wall_ft")) {
    ctx.fail("dataset wall_ft without wall_position (walls)");
  }
  const int contact_sets =
      has_link(f, "contact_i") + has_link(f, "contact_j") + has_link(f, "contact_ft");
  if (contact_sets == 3) {
    s.contact_i =
        read_dataset<std::uint32_t>(ctx, f, "contact_i", H5T_NATIVE_UINT32, {std::nullopt});
    const hsize_t m = s.contact_i.size();
    s.contact_j = read_dataset<std::uint32_t>(ctx, f, "contact_j", H5T_NATIVE_UINT32, {m});
    s.contact_ft = finite("contact_ft", {m});
  } else if (contact_sets != 0) {
    ctx.fail("datasets contact_i, contact_j, contact_ft must be present together");
  }

  if (time) {
    s.time = as_double(*time);
    if (!std::isfinite(s.time)) ctx.fail("attribute time is not a finite number");
  }
  if (steps) {
    const auto* v = std::get_if<std::int64_t>(&*steps);
    if (v == nullptr || *v < 0) ctx.fail("attribute steps is not a non-negative integer");
    s.steps = static_cast<std::uint64_t>(*v);
  }
  if (count) {
    const auto* v = std::get_if<std::int64_t>(&*count);
    if (v == nullptr || *v != static_cast<std::int64_t>(n))
      ctx.fail(fmt::format("attribute n does not match the {} grains of dataset 'radius'", n));
  }
  if (file.close() < 0) ctx.fail_hdf5("cannot close");
  try {
    s.validate();
  } catch (const ParameterError& e) {
    ctx.fail(fmt::format("invalid sample: {}", e.what()));
  }
  return out;
}

SampleFile read_sample_h5(const fs::path& path) {
  return guard_memory(path, [&] { return read_sample_unguarded(path); });
}

bool is_hdf5_file(const fs::path& path) {
  init_hdf5();
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return false;
  const htri_t r = H5Fis_hdf5(path.c_str());
  H5Eclear2(H5E_DEFAULT);
  return r > 0;
}

}  // namespace grains::io
