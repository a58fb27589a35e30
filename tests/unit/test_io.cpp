// Unit tests of src/io: atomic writes, CSV and JSON output, text and HDF5 samples.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "common/test_helpers.hpp"
#include "io/hdf5_sample.hpp"
#include "io/output.hpp"
#include "io/text_sample.hpp"

namespace grains::io {
namespace {
namespace fs = std::filesystem;

using grains::test::kBenchSample;
using grains::test::slurp;
using grains::test::write_file;

// A fresh directory per test, removed at the end.
class IoTest : public ::testing::Test {
 protected:
  const grains::test::TempDir tmp_{"io"};
  const fs::path dir_ = tmp_.path();
};

std::vector<std::string> entries(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// Bitwise equality, so that -0.0 vs 0.0 and NaN payloads would be caught.
::testing::AssertionResult same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size())
    return ::testing::AssertionFailure() << "sizes " << a.size() << " vs " << b.size();
  for (std::size_t k = 0; k < a.size(); ++k)
    if (std::bit_cast<std::uint64_t>(a[k]) != std::bit_cast<std::uint64_t>(b[k]))
      return ::testing::AssertionFailure() << "entry " << k << ": " << a[k] << " vs " << b[k];
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult throws_io_error(auto&& f, const std::vector<std::string>& parts) {
  try {
    f();
  } catch (const IoError& e) {
    const std::string what = e.what();
    for (const std::string& p : parts)
      if (what.find(p) == std::string::npos)
        return ::testing::AssertionFailure() << "message '" << what << "' lacks '" << p << "'";
    return ::testing::AssertionSuccess();
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "other exception: " << e.what();
  }
  return ::testing::AssertionFailure() << "no exception";
}

SampleState small_sample() {
  SampleState s;
  s.lx = 10.0;
  s.ly = 7.5;
  s.vlx = -1.25e-3;
  s.vly = 3.0e-4;
  s.x = {0.1, 1.0 / 3.0, 5.5, 9.999999999999998};
  s.y = {0.0, 2.0 / 7.0, 7.4999999999999991, 3.25};
  s.radius = {0.5, 0.25, 0.41234567890123457, 0.3};
  s.vx = {1e-3, -2.5e-7, 0.0, 4.9406564584124654e-324};
  s.vy = {-0.0, 3.0, -1.0 / 3.0, 1e300};
  s.omega = {0.125, -0.0, 7.0, -1e-12};
  s.theta = {6.283185307179586, 0.0, -3.0, 1e-17};
  s.contact_i = {0, 2};
  s.contact_j = {1, 3};
  s.contact_ft = {-0.0123456789, 2.5e-5};
  s.time = 12.625;
  s.steps = 123456789012ULL;
  return s;
}

void expect_same_sample(const SampleState& a, const SampleState& b) {
  EXPECT_TRUE(same_bits({a.lx, a.ly, a.vlx, a.vly, a.time}, {b.lx, b.ly, b.vlx, b.vly, b.time}));
  EXPECT_TRUE(same_bits(a.x, b.x));
  EXPECT_TRUE(same_bits(a.y, b.y));
  EXPECT_TRUE(same_bits(a.radius, b.radius));
  EXPECT_TRUE(same_bits(a.vx, b.vx));
  EXPECT_TRUE(same_bits(a.vy, b.vy));
  EXPECT_TRUE(same_bits(a.omega, b.omega));
  EXPECT_TRUE(same_bits(a.theta, b.theta));
  EXPECT_EQ(a.contact_i, b.contact_i);
  EXPECT_EQ(a.contact_j, b.contact_j);
  EXPECT_TRUE(same_bits(a.contact_ft, b.contact_ft));
  EXPECT_EQ(a.steps, b.steps);
}

// HDF5 samples.

// Open HDF5 identifiers of any file: error paths must not leak them.
ssize_t open_hdf5_objects() { return H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL); }

TEST_F(IoTest, Hdf5RoundTripIsBitExact) {
  const fs::path p = dir_ / "sample.h5";
  const SampleState s = small_sample();
  const Attributes attrs = {{"kappa", 1e4},
                            {"seed", std::int64_t{-42}},
                            {"note", std::string("prep \"B\" \xc3\xa9, mu=0.15")}};
  write_sample_h5(p, s, attrs);
  EXPECT_EQ(entries(dir_), std::vector<std::string>{"sample.h5"});
  EXPECT_TRUE(is_hdf5_file(p));

  const SampleFile f = read_sample_h5(p);
  expect_same_sample(s, f.state);
  ASSERT_EQ(f.attributes.size(), 3u);
  EXPECT_EQ(std::get<double>(f.attributes.at("kappa")), 1e4);
  EXPECT_EQ(std::get<std::int64_t>(f.attributes.at("seed")), -42);
  EXPECT_EQ(std::get<std::string>(f.attributes.at("note")), "prep \"B\" \xc3\xa9, mu=0.15");
  EXPECT_EQ(open_hdf5_objects(), 0);
}

TEST_F(IoTest, Hdf5WritesTheDocumentedSchema) {
  const fs::path p = dir_ / "sample.h5";
  write_sample_h5(p, small_sample(), {});
  const hid_t f = H5Fopen(p.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  auto dims = [&](const char* name) {
    const hid_t d = H5Dopen2(f, name, H5P_DEFAULT);
    const hid_t sp = H5Dget_space(d);
    std::vector<hsize_t> out(static_cast<std::size_t>(H5Sget_simple_extent_ndims(sp)));
    H5Sget_simple_extent_dims(sp, out.data(), nullptr);
    H5Sclose(sp);
    H5Dclose(d);
    return out;
  };
  using D = std::vector<hsize_t>;
  EXPECT_EQ(dims("position"), (D{4, 2}));
  EXPECT_EQ(dims("velocity"), (D{4, 2}));
  EXPECT_EQ(dims("radius"), D{4});
  EXPECT_EQ(dims("cell_lengths"), D{2});
  EXPECT_EQ(dims("contact_i"), D{2});
  // Row 2 of position is (x_2, y_2).
  double pos[8];
  const hid_t d = H5Dopen2(f, "position", H5P_DEFAULT);
  H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, pos);
  H5Dclose(d);
  EXPECT_EQ(pos[4], 5.5);
  EXPECT_EQ(pos[5], 7.4999999999999991);
  std::int64_t version = 0;
  const hid_t a = H5Aopen(f, "format_version", H5P_DEFAULT);
  H5Aread(a, H5T_NATIVE_INT64, &version);
  H5Aclose(a);
  EXPECT_EQ(version, 1);
  H5Fclose(f);
}

TEST_F(IoTest, Hdf5ZeroContactsRoundTrip) {
  const fs::path p = dir_ / "gas.h5";
  SampleState s = small_sample();
  s.contact_i.clear();
  s.contact_j.clear();
  s.contact_ft.clear();
  write_sample_h5(p, s, {});
  const SampleFile f = read_sample_h5(p);
  expect_same_sample(s, f.state);
  EXPECT_TRUE(f.state.contact_i.empty());
  EXPECT_TRUE(f.attributes.empty());
}

TEST_F(IoTest, Hdf5OverwritesAtomically) {
  const fs::path p = dir_ / "sample.h5";
  SampleState s = small_sample();
  write_sample_h5(p, s, {{"k", std::int64_t{1}}});
  s.time = 99.0;
  write_sample_h5(p, s, {{"k", std::int64_t{2}}});
  const SampleFile f = read_sample_h5(p);
  EXPECT_EQ(f.state.time, 99.0);
  EXPECT_EQ(std::get<std::int64_t>(f.attributes.at("k")), 2);
  EXPECT_EQ(entries(dir_), std::vector<std::string>{"sample.h5"});
}

TEST_F(IoTest, Hdf5MissingFileNamesPath) {
  const fs::path p = dir_ / "nope.h5";
  EXPECT_TRUE(
      throws_io_error([&] { read_sample_h5(p); }, {p.string(), "No such file or directory"}));
  EXPECT_FALSE(is_hdf5_file(p));
}

TEST_F(IoTest, Hdf5NonHdf5FileNamesPath) {
  const fs::path p = dir_ / "text.h5";
  write_file(p, "10 10\n1 1 1\n2 2 1\n");
  EXPECT_FALSE(is_hdf5_file(p));
  EXPECT_TRUE(throws_io_error([&] { read_sample_h5(p); }, {p.string(), "not an HDF5 file"}));
}

TEST_F(IoTest, Hdf5WriteIntoMissingDirectoryFails) {
  const fs::path p = dir_ / "missing" / "sample.h5";
  EXPECT_TRUE(throws_io_error([&] { write_sample_h5(p, small_sample(), {}); },
                              {p.string(), "cannot create temporary file"}));
  EXPECT_TRUE(entries(dir_).empty());
  EXPECT_EQ(open_hdf5_objects(), 0);
}

TEST_F(IoTest, Hdf5ReservedAttributeRejected) {
  const fs::path p = dir_ / "sample.h5";
  EXPECT_TRUE(throws_io_error(
      [&] {
        write_sample_h5(p, small_sample(), {{"time", 1.0}});
      },
      {p.string(), "'time' is reserved"}));
  EXPECT_TRUE(entries(dir_).empty());
}

// Edits a written file with the raw HDF5 API.
template <class F>
void edit_h5(const fs::path& p, F&& f) {
  const hid_t file = H5Fopen(p.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  f(file);
  ASSERT_GE(H5Fclose(file), 0);
}

TEST_F(IoTest, Hdf5MissingRadiusNamesDataset) {
  const fs::path p = dir_ / "sample.h5";
  write_sample_h5(p, small_sample(), {});
  edit_h5(p, [](hid_t f) { ASSERT_GE(H5Ldelete(f, "radius", H5P_DEFAULT), 0); });
  EXPECT_TRUE(throws_io_error([&] { read_sample_h5(p); }, {p.string(), "'radius'", "missing"}));
  EXPECT_EQ(open_hdf5_objects(), 0);
}

TEST_F(IoTest, Hdf5WrongShapeRejected) {
  const fs::path p = dir_ / "sample.h5";
  write_sample_h5(p, small_sample(), {});
  edit_h5(p, [](hid_t f) {
    ASSERT_GE(H5Ldelete(f, "position", H5P_DEFAULT), 0);
    const hsize_t dims[] = {4, 3};
    const hid_t sp = H5Screate_simple(2, dims, nullptr);
    const hid_t d =
        H5Dcreate2(f, "position", H5T_IEEE_F64LE, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dclose(d);
    H5Sclose(sp);
  });
  EXPECT_TRUE(throws_io_error([&] { read_sample_h5(p); },
                              {p.string(), "'position' has shape (4, 3), expected (4, 2)"}));
  EXPECT_EQ(open_hdf5_objects(), 0);
}

TEST_F(IoTest, Hdf5OptionalDatasetsDefaultToZero) {
  const fs::path p = dir_ / "sample.h5";
  write_sample_h5(p, small_sample(), {});
  edit_h5(p, [](hid_t f) {
    for (const char* name :
         {"velocity", "omega", "theta", "cell_velocity", "contact_i", "contact_j", "contact_ft"})
      ASSERT_GE(H5Ldelete(f, name, H5P_DEFAULT), 0);
  });
  const SampleState s = read_sample_h5(p).state;
  EXPECT_EQ(s.size(), 4u);
  EXPECT_EQ(s.x[1], 1.0 / 3.0);
  EXPECT_EQ(s.vx, std::vector<double>(4, 0.0));
  EXPECT_EQ(s.vy, std::vector<double>(4, 0.0));
  EXPECT_EQ(s.omega, std::vector<double>(4, 0.0));
  EXPECT_EQ(s.theta, std::vector<double>(4, 0.0));
  EXPECT_EQ(s.vlx, 0.0);
  EXPECT_EQ(s.vly, 0.0);
  EXPECT_TRUE(s.contact_i.empty() && s.contact_j.empty() && s.contact_ft.empty());
  EXPECT_EQ(s.steps, 123456789012ULL);
}

// The file format of HDF5 1.8 (superblock version 2): checksums on all the
// metadata, so that damage is refused on reading (test_fuzz.cpp).
TEST_F(IoTest, Hdf5WritesTheChecksummedFormat) {
  const fs::path p = dir_ / "sample.h5";
  write_sample_h5(p, small_sample(), {});
  const std::string bytes = slurp(p);
  ASSERT_GT(bytes.size(), 16u);
  EXPECT_EQ(bytes.substr(0, 8), "\x89HDF\r\n\x1a\n");
  EXPECT_EQ(static_cast<int>(bytes[8]), 2);  // superblock version
  // No times in the object headers: written again a second later, the same bytes.
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));
  write_sample_h5(p, small_sample(), {});
  EXPECT_TRUE(slurp(p) == bytes) << "the file depends on when it was written";
  // Damage in the object headers is caught by their checksums.
  const auto header = bytes.find("OHDR", 100);
  ASSERT_NE(header, std::string::npos);
  std::string damaged = bytes;
  damaged[header + 12] = static_cast<char>(damaged[header + 12] ^ 0x10);
  write_file(p, damaged);
  EXPECT_TRUE(throws_io_error([&] { read_sample_h5(p); }, {p.string()}));
  EXPECT_EQ(open_hdf5_objects(), 0);
}

// NaN and infinities, which SampleState::validate leaves to the reader.
TEST_F(IoTest, Hdf5NonFiniteValuesRejected) {
  const fs::path p = dir_ / "sample.h5";
  const double inf = std::numeric_limits<double>::infinity();
  const struct {
    const char* name;
    int at;  // entry of the flattened dataset
    double value;
    const char* message;
  } cases[] = {{"velocity", 5, std::nan(""), "dataset 'velocity' holds a non-finite value (nan) at entry 5"},
               {"omega", 2, inf, "dataset 'omega' holds a non-finite value (inf) at entry 2"},
               {"theta", 2, -inf, "dataset 'theta' holds a non-finite value (-inf) at entry 2"},
               {"contact_ft", 1, std::nan(""), "dataset 'contact_ft' holds a non-finite value (nan) at entry 1"},
               {"cell_velocity", 1, inf, "dataset 'cell_velocity' holds a non-finite value (inf) at entry 1"}};
  for (const auto& c : cases) {
    write_sample_h5(p, small_sample(), {});
    edit_h5(p, [&](hid_t f) {
      const hid_t d = H5Dopen2(f, c.name, H5P_DEFAULT);
      ASSERT_GE(d, 0);
      std::vector<double> v(16, 0.0);
      ASSERT_GE(H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
      v[static_cast<std::size_t>(c.at)] = c.value;
      ASSERT_GE(H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
      H5Dclose(d);
    });
    EXPECT_TRUE(throws_io_error([&] { read_sample_h5(p); }, {p.string(), c.message})) << c.name;
    EXPECT_EQ(open_hdf5_objects(), 0);
  }
}

// A contact index stored as a signed integer is not clipped into uint32.
TEST_F(IoTest, Hdf5ContactIndexOutOfItsRangeRejected) {
  const fs::path p = dir_ / "sample.h5";
  write_sample_h5(p, small_sample(), {});
  edit_h5(p, [](hid_t f) {
    ASSERT_GE(H5Ldelete(f, "contact_i", H5P_DEFAULT), 0);
    const hsize_t dims[] = {2};
    const hid_t sp = H5Screate_simple(1, dims, nullptr);
    const hid_t d = H5Dcreate2(f, "contact_i", H5T_STD_I64LE, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    const std::int64_t v[] = {0, -1};
    H5Dwrite(d, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v);
    H5Dclose(d);
    H5Sclose(sp);
  });
  EXPECT_TRUE(throws_io_error([&] { read_sample_h5(p); },
                              {p.string(), "dataset 'contact_i' holds values out of the range of its integer type"}));
  EXPECT_EQ(open_hdf5_objects(), 0);
}

// A dataset whose data are not in the file (a huge extent never written) is
// refused before its extent is allocated.
TEST_F(IoTest, Hdf5DatasetWithoutItsDataRejected) {
  const fs::path p = dir_ / "sample.h5";
  write_sample_h5(p, small_sample(), {});
  edit_h5(p, [](hid_t f) {
    ASSERT_GE(H5Ldelete(f, "radius", H5P_DEFAULT), 0);
    const hsize_t dims[] = {hsize_t{1} << 32};
    const hid_t sp = H5Screate_simple(1, dims, nullptr);
    const hid_t d = H5Dcreate2(f, "radius", H5T_IEEE_F64LE, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dclose(d);
    H5Sclose(sp);
  });
  EXPECT_TRUE(throws_io_error([&] { read_sample_h5(p); },
                              {p.string(), "dataset 'radius' holds 0 bytes of data, its 4294967296 entries need 34359738368"}));
  EXPECT_EQ(open_hdf5_objects(), 0);
}

// The global heap (the strings of the attributes) has no checksum: a
// collection whose objects do not tile it is refused before HDF5 parses it
// (HDF5 1.10 loops for ever on a free-space object of size 0).
TEST_F(IoTest, Hdf5DamagedGlobalHeapRejected) {
  const fs::path p = dir_ / "sample.h5";
  write_sample_h5(p, small_sample(), {{"label", std::string("end")}});
  std::string bytes = slurp(p);
  const auto heap = bytes.find("GCOL");
  ASSERT_NE(heap, std::string::npos);
  // Walk to the free space (index 0) and make its size 0.
  auto u64 = [&](std::size_t at) {
    std::uint64_t v = 0;
    for (int k = 7; k >= 0; --k) v = (v << 8) | static_cast<unsigned char>(bytes[at + k]);
    return v;
  };
  std::size_t obj = heap + 16;
  while (bytes[obj] != 0 || bytes[obj + 1] != 0) obj += 16 + (u64(obj + 8) + 7) / 8 * 8;
  for (int k = 0; k < 8; ++k) bytes[obj + 8 + k] = 0;
  write_file(p, bytes);
  EXPECT_TRUE(throws_io_error([&] { read_sample_h5(p); },
                              {p.string(), "damaged file: the global heap at byte " + std::to_string(heap)}));
  EXPECT_EQ(open_hdf5_objects(), 0);
}

TEST_F(IoTest, Hdf5ReadsFixedLengthStringAttributes) {
  const fs::path p = dir_ / "sample.h5";
  write_sample_h5(p, small_sample(), {});
  edit_h5(p, [](hid_t f) {
    const hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, 16);
    H5Tset_strpad(type, H5T_STR_NULLPAD);
    const hid_t sp = H5Screate(H5S_SCALAR);
    const hid_t a = H5Acreate2(f, "origin", type, sp, H5P_DEFAULT, H5P_DEFAULT);
    char buf[16] = "h5py";
    H5Awrite(a, type, buf);
    H5Aclose(a);
    H5Sclose(sp);
    H5Tclose(type);
  });
  const SampleFile file = read_sample_h5(p);
  EXPECT_EQ(std::get<std::string>(file.attributes.at("origin")), "h5py");
}

// Text samples.

// Checkpoints are read one dataset at a time (ArraysReader): the same values
// as the whole-file reader, in every type, and nothing left open.
TEST_F(IoTest, ArraysReaderReadsOneDatasetAtATime) {
  const fs::path p = dir_ / "arrays.h5";
  const Arrays written = {
      {"b_real", std::vector<double>{1.0 / 3.0, -0.0, 4.9406564584124654e-324}},
      {"a_index", std::vector<std::uint32_t>{7, 0, 4294967295u}},
      {"e_count", std::vector<std::int64_t>{-5, 123456789012}},
      {"c_flag", std::vector<std::int8_t>{-1, 1}},
      {"d_byte", std::vector<std::uint8_t>{}},
  };
  write_arrays_h5(p, written, {{"format", std::string("test")}, {"n", std::int64_t{3}}});
  const ssize_t open_before = open_hdf5_objects();
  {
    const ArraysReader r(p);
    EXPECT_GT(open_hdf5_objects(), open_before);  // the file stays open while it lives
    EXPECT_EQ(r.names(), (std::vector<std::string>{"a_index", "b_real", "c_flag", "d_byte", "e_count"}));
    EXPECT_EQ(std::get<std::string>(r.attributes().at("format")), "test");
    EXPECT_EQ(std::get<std::int64_t>(r.attributes().at("n")), 3);
    EXPECT_TRUE(r.contains("c_flag"));
    EXPECT_FALSE(r.contains("c_fla"));
    EXPECT_FALSE(r.read("missing").has_value());
    EXPECT_EQ(r.length("b_real"), std::optional<std::size_t>(3));
    EXPECT_EQ(r.length("d_byte"), std::optional<std::size_t>(0));
    EXPECT_FALSE(r.length("missing").has_value());
    // In reverse order, each read on its own.
    for (auto it = written.rbegin(); it != written.rend(); ++it) {
      const std::optional<ArrayValue> v = r.read(it->first);
      ASSERT_TRUE(v.has_value()) << it->first;
      EXPECT_EQ(v->index(), it->second.index()) << it->first;
      if (const auto* d = std::get_if<std::vector<double>>(&*v)) {
        EXPECT_TRUE(same_bits(*d, std::get<std::vector<double>>(it->second)));
      } else {
        EXPECT_TRUE(*v == it->second) << it->first;
      }
    }
  }
  EXPECT_EQ(open_hdf5_objects(), open_before);
  const ArraysFile whole = read_arrays_h5(p);
  EXPECT_EQ(whole.arrays.size(), written.size());
  EXPECT_TRUE(same_bits(std::get<std::vector<double>>(whole.arrays.at("b_real")),
                        std::get<std::vector<double>>(written.at("b_real"))));
  EXPECT_TRUE(whole.arrays.at("e_count") == written.at("e_count"));
  const fs::path text = dir_ / "text.h5";
  write_file(text, "10 10\n1 1 1\n");
  EXPECT_TRUE(throws_io_error([&] { ArraysReader r(text); }, {text.string(), "not an HDF5 file"}));
  EXPECT_EQ(open_hdf5_objects(), open_before);
}

TEST_F(IoTest, TextReadsBenchSample) {
  const SampleState s = read_text_sample(kBenchSample);
  ASSERT_EQ(s.size(), 5600u);
  EXPECT_EQ(s.lx, 55.721691405454003);
  EXPECT_EQ(s.ly, 55.721691405454003);
  EXPECT_EQ(s.x[0], 20.876107978275435);
  EXPECT_EQ(s.y[0], 8.9468385656204248);
  EXPECT_EQ(s.radius[0], 0.99984790064571949 / 2);
  EXPECT_EQ(s.radius[1], 0.99980230503754997 / 2);
  EXPECT_EQ(s.x.size(), 5600u);
  EXPECT_EQ(s.vx, std::vector<double>(5600, 0.0));
  EXPECT_EQ(s.omega, std::vector<double>(5600, 0.0));
  EXPECT_TRUE(s.contact_i.empty());
  EXPECT_EQ(s.time, 0.0);
  EXPECT_EQ(s.steps, 0u);
}

TEST_F(IoTest, TextRoundTripIsExact) {
  const SampleState bench = read_text_sample(kBenchSample);
  const fs::path p = dir_ / "copy.txt";
  write_text_sample(p, bench);
  const SampleState back = read_text_sample(p);
  EXPECT_TRUE(same_bits({bench.lx, bench.ly}, {back.lx, back.ly}));
  EXPECT_TRUE(same_bits(bench.x, back.x));
  EXPECT_TRUE(same_bits(bench.y, back.y));
  EXPECT_TRUE(same_bits(bench.radius, back.radius));

  SampleState s = small_sample();
  write_text_sample(p, s);
  const SampleState small = read_text_sample(p);
  EXPECT_TRUE(same_bits(s.x, small.x));
  EXPECT_TRUE(same_bits(s.y, small.y));
  EXPECT_TRUE(same_bits(s.radius, small.radius));
  EXPECT_EQ(slurp(p).substr(0, 27), "10 7.5\n0.10000000000000001 ");
  EXPECT_EQ(entries(dir_), std::vector<std::string>{"copy.txt"});
}

TEST_F(IoTest, TextSkipsCommentsAndBlankLines) {
  const fs::path p = dir_ / "s.txt";
  write_file(p, "# cell\n\n  10 8\r\n# disks\n1 2 1   # first\n\t3 4 0.5\n\n");
  const SampleState s = read_text_sample(p);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s.lx, 10.0);
  EXPECT_EQ(s.ly, 8.0);
  EXPECT_EQ(s.x, (std::vector<double>{1.0, 3.0}));
  EXPECT_EQ(s.y, (std::vector<double>{2.0, 4.0}));
  EXPECT_EQ(s.radius, (std::vector<double>{0.5, 0.25}));
}

TEST_F(IoTest, TextWrapsPositionsIntoTheCell) {
  const fs::path p = dir_ / "s.txt";
  write_file(p, "10 8\n-1 9 1\n12.5 3 0.5\n10 -8 0.5\n");
  const SampleState s = read_text_sample(p);
  EXPECT_EQ(s.x, (std::vector<double>{9.0, 2.5, 0.0}));
  EXPECT_EQ(s.y, (std::vector<double>{1.0, 3.0, 0.0}));
}

// A sheared cell: the tilt (and its rate) go through both formats; a text
// file's positions are wrapped into the tilted rows (y into [0, Ly) moving x
// by -+T per image, then x into [T y / Ly, T y / Ly + Lx)).
TEST_F(IoTest, ShearedCellGoesThroughBothFormats) {
  SampleState s = small_sample();
  s.tilt = 2.5;
  s.vtilt = -0.125;
  for (std::size_t k = 0; k < s.size(); ++k) s.x[k] += s.tilt * (s.y[k] / s.ly);
  ASSERT_NO_THROW(s.validate());
  write_sample_h5(dir_ / "sheared.h5", s, {});
  const SampleState h = read_sample_h5(dir_ / "sheared.h5").state;
  EXPECT_EQ(h.tilt, 2.5);
  EXPECT_EQ(h.vtilt, -0.125);
  EXPECT_TRUE(same_bits(h.x, s.x));
  write_text_sample(dir_ / "sheared.txt", s);
  EXPECT_EQ(slurp(dir_ / "sheared.txt").substr(0, 9), "10 7.5 2.");
  const SampleState t = read_text_sample(dir_ / "sheared.txt");
  EXPECT_EQ(t.tilt, 2.5);
  EXPECT_TRUE(same_bits(t.x, s.x));
  // A rectangle's files keep their old form (no cell_tilt, two numbers).
  write_sample_h5(dir_ / "flat.h5", small_sample(), {});
  EXPECT_EQ(read_sample_h5(dir_ / "flat.h5").state.tilt, 0.0);
  write_file(dir_ / "w.txt", "10 8 2\n1 9 1\n-1 4 0.5\n");
  const SampleState w = read_text_sample(dir_ / "w.txt");
  // (1, 9): the image below is (1 - 2, 1); row y = 1 starts at 0.25 -> x = 9.
  EXPECT_DOUBLE_EQ(w.y[0], 1.0);
  EXPECT_DOUBLE_EQ(w.x[0], 9.0);
  // (-1, 4): row y = 4 starts at 1 -> x = 9.
  EXPECT_DOUBLE_EQ(w.x[1], 9.0);
  write_file(dir_ / "bad.txt", "10 8 11\n1 1 1\n2 2 1\n");
  EXPECT_THROW(read_text_sample(dir_ / "bad.txt"), IoError);
}

TEST_F(IoTest, TextErrorsNameFileAndLine) {
  const fs::path p = dir_ / "bad.txt";
  const std::string ps = p.string();
  auto check = [&](const std::string& content, const std::vector<std::string>& parts) {
    write_file(p, content);
    return throws_io_error([&] { read_text_sample(p); }, parts);
  };
  EXPECT_TRUE(
      check("10 10\n1 1 1\n# c\n2 2\n", {ps + ":4:", "expected 3 fields 'x y d', found 2"}));
  EXPECT_TRUE(check("10 10\n1 1 1\n2 2 1 4\n", {ps + ":3:", "found 4"}));
  EXPECT_TRUE(check("10 10\n1 x 1\n2 2 1\n", {ps + ":2:", "y = 'x' is not a finite number"}));
  EXPECT_TRUE(check("10 10\n1 1 1\n2 2 1.0.0\n", {ps + ":3:", "d = '1.0.0'"}));
  EXPECT_TRUE(check("10 10\n1 1 nan\n2 2 1\n", {ps + ":2:", "not a finite number"}));
  EXPECT_TRUE(check("10 10\n1 1 1\n2 2 -1\n", {ps + ":3:", "diameter d = -1 must be positive"}));
  EXPECT_TRUE(check("10 10\n1 1 1\n2 2 0\n", {ps + ":3:", "must be positive"}));
  EXPECT_TRUE(check("\n10 0\n1 1 1\n2 2 1\n", {ps + ":2:", "cell sides must be positive"}));
  EXPECT_TRUE(check("10\n1 1 1\n2 2 1\n", {ps + ":1:", "cell line 'Lx Ly'"}));
  EXPECT_TRUE(check("10 10\n1 1 1\n", {ps + ": 1 disk(s), at least 2 needed"}));
  EXPECT_TRUE(check("# nothing\n", {ps + ": no cell line"}));
  EXPECT_TRUE(
      throws_io_error([&] { read_text_sample(dir_ / "none.txt"); },
                      {(dir_ / "none.txt").string(), "cannot open: No such file or directory"}));
}

// Atomic writes.

TEST_F(IoTest, AtomicWriteLeavesOnlyTheFile) {
  const fs::path p = dir_ / "summary.json";
  write_file_atomic(p, "first\n");
  EXPECT_EQ(slurp(p), "first\n");
  write_file_atomic(p, std::string("second\0x", 8));
  EXPECT_EQ(slurp(p), std::string("second\0x", 8));
  EXPECT_EQ(entries(dir_), std::vector<std::string>{"summary.json"});
  EXPECT_EQ(temporary_path(p).string(), p.string() + ".tmp-" + std::to_string(::getpid()));
}

// Piece by piece (AtomicFile, the ParaView snapshots' writer): the file
// appears only at commit(), whole; until then the old one stays; an
// AtomicFile dropped before commit() leaves the old file and no temporary.
TEST_F(IoTest, AtomicFileAppearsOnlyWhenCommitted) {
  const fs::path p = dir_ / "big.vtp";
  write_file_atomic(p, "old\n");
  {
    AtomicFile f(p);
    f.write("part one, ");
    f.write(std::string(3 << 20, 'x'));  // beyond any one buffer
    EXPECT_EQ(slurp(p), "old\n");
    EXPECT_TRUE(fs::exists(temporary_path(p)));
  }  // dropped: an exception on the way, say
  EXPECT_EQ(slurp(p), "old\n");
  EXPECT_EQ(entries(dir_), std::vector<std::string>{"big.vtp"});
  AtomicFile f(p);
  f.write("new ");
  f.write("file\n");
  EXPECT_EQ(slurp(p), "old\n");
  f.commit();
  EXPECT_EQ(slurp(p), "new file\n");
  EXPECT_EQ(entries(dir_), std::vector<std::string>{"big.vtp"});
}

TEST_F(IoTest, AtomicWriteIntoMissingDirectoryFails) {
  const fs::path p = dir_ / "missing" / "out.txt";
  EXPECT_TRUE(throws_io_error([&] { write_file_atomic(p, "x"); },
                              {p.string(), "No such file or directory"}));
  EXPECT_FALSE(fs::exists(dir_ / "missing"));
  EXPECT_TRUE(entries(dir_).empty());
}

// CSV.

TEST_F(IoTest, CsvWritesHeaderAndRows) {
  const fs::path p = dir_ / "series.csv";
  CsvWriter w(p, {"step", "t", "phi", "q"});
  EXPECT_EQ(w.columns(), (std::vector<std::string>{"step", "t", "phi", "q"}));
  w.row({0.0, 0.0, 0.5, -0.0});
  const std::vector<double> r = {120.0, 0.1, 1e-05, 1.0 / 3.0};
  w.row(r);
  w.row({1e20, -2.5, std::numeric_limits<double>::quiet_NaN(), 4.9406564584124654e-324});
  w.flush();
  EXPECT_FALSE(fs::exists(p));
  EXPECT_TRUE(fs::exists(dir_ / "series.csv.partial"));
  w.close();
  EXPECT_TRUE(fs::exists(p));
  EXPECT_FALSE(fs::exists(dir_ / "series.csv.partial"));
  EXPECT_EQ(slurp(p),
            "step,t,phi,q\n"
            "0,0,0.5,-0\n"
            "120,0.1,1e-05,0.3333333333333333\n"
            "1e+20,-2.5,nan,5e-324\n");
  w.close();
  EXPECT_EQ(entries(dir_), std::vector<std::string>{"series.csv"});
}

TEST_F(IoTest, CsvRejectsWrongRowsAndNames) {
  const fs::path p = dir_ / "series.csv";
  {
    CsvWriter w(p, {"a", "b"});
    EXPECT_TRUE(
        throws_io_error([&] { w.row({1.0}); }, {p.string(), "row of 1 values for 2 columns"}));
    EXPECT_TRUE(throws_io_error([&] { w.row({1.0, 2.0, 3.0}); }, {"row of 3 values"}));
    w.row({1.0, 2.0});
  }  // the destructor closes
  EXPECT_EQ(slurp(p), "a,b\n1,2\n");
  EXPECT_TRUE(throws_io_error(
      [&] {
        CsvWriter bad(dir_ / "x.csv", {"a", "b,c"});
      },
      {"invalid CSV column name 'b,c'"}));
  EXPECT_TRUE(throws_io_error([&] { CsvWriter bad(dir_ / "x.csv", {}); }, {"without columns"}));
  EXPECT_TRUE(throws_io_error([&] { CsvWriter bad(dir_ / "no" / "x.csv", {"a"}); },
                              {"x.csv.partial", "No such file or directory"}));
  EXPECT_EQ(entries(dir_), std::vector<std::string>{"series.csv"});
}

TEST_F(IoTest, CsvWriterMoves) {
  const fs::path p = dir_ / "m.csv";
  CsvWriter a(p, {"x"});
  a.row({1.5});
  CsvWriter b(std::move(a));
  b.row({2.5});
  b.close();
  EXPECT_EQ(slurp(p), "x\n1.5\n2.5\n");
}

// A table of an earlier release (fewer columns) resumes under the current
// header: its rows keep their values, nan in the columns it lacks; a table
// with a column the current one does not have is refused, untouched.
TEST_F(IoTest, CsvResumesATableOfAnEarlierReleaseUnderTheNewHeader) {
  const fs::path p = dir_ / "series.csv";
  const std::string old_text = "step,ec,f2\n1,0.5,2\n2,0.25,3\n3,0.125";  // last line cut
  {
    std::ofstream(p.string() + ".partial", std::ios::binary) << old_text;
  }
  {
    CsvWriter w = CsvWriter::resume(p, {"step", "ec", "erot", "f2", "cell_rate"}, old_text.size());
    w.row({4.0, 0.1, 0.2, 4.0, 1e-7});
    w.close();
  }
  EXPECT_EQ(slurp(p),
            "step,ec,erot,f2,cell_rate\n"
            "1,0.5,nan,2,nan\n"
            "2,0.25,nan,3,nan\n"
            "4,0.1,0.2,4,1e-07\n");
  const std::string other = "step,gone\n1,2\n";
  {
    std::ofstream(p.string() + ".partial", std::ios::binary) << other;
  }
  EXPECT_TRUE(throws_io_error([&] { CsvWriter::resume(p, {"step", "ec"}, other.size()); },
                              {"header is not the expected columns"}));
  EXPECT_EQ(slurp(p.string() + ".partial"), other);
}

// JSON.

TEST(Json, EscapesStrings) {
  EXPECT_EQ(json_quote("a\"b\\c\nd\x01"
                       "e\tf/\x1f\r\b\f\x7f\xc3\xa9"),
            "\"a\\\"b\\\\c\\nd\\u0001e\\tf/\\u001f\\r\\b\\f\x7f\xc3\xa9\"");
  EXPECT_EQ(json_quote(std::string("nul\0!", 5)), "\"nul\\u0000!\"");
  JsonObject o;
  o.set("k\"ey", "v\\al");
  EXPECT_EQ(o.dump(0), "{\"k\\\"ey\":\"v\\\\al\"}");
}

TEST(Json, FormatsNumbers) {
  JsonObject o;
  o.set("int", -3)
      .set("i64", std::numeric_limits<std::int64_t>::min())
      .set("u64", std::numeric_limits<std::uint64_t>::max())
      .set("size", std::size_t{5600})
      .set("two", 2.0)
      .set("tenth", 0.1)
      .set("small", 1e-5)
      .set("big", 1e20)
      .set("third", 1.0 / 3.0)
      .set("nan", std::nan(""))
      .set("inf", std::numeric_limits<double>::infinity())
      .set("minf", -std::numeric_limits<double>::infinity())
      .set("yes", true)
      .set("no", false);
  EXPECT_EQ(o.dump(0),
            "{\"int\":-3,\"i64\":-9223372036854775808,\"u64\":18446744073709551615,"
            "\"size\":5600,\"two\":2.0,\"tenth\":0.1,\"small\":1e-05,\"big\":1e+20,"
            "\"third\":0.3333333333333333,\"nan\":null,\"inf\":null,\"minf\":null,"
            "\"yes\":true,\"no\":false}");
}

TEST(Json, NestsAndKeepsInsertionOrder) {
  JsonObject version;
  version.set("major", 0).set("minor", 1);
  JsonObject o;
  o.set("phi", 0.8).set("equilibrium", true).set("version", version).set("empty", JsonObject{});
  o.set("phi", 0.84);       // replaced in place
  version.set("major", 9);  // the copy in o is unaffected
  EXPECT_EQ(o.size(), 4u);
  EXPECT_EQ(o.dump(),
            "{\n"
            "  \"phi\": 0.84,\n"
            "  \"equilibrium\": true,\n"
            "  \"version\": {\n"
            "    \"major\": 0,\n"
            "    \"minor\": 1\n"
            "  },\n"
            "  \"empty\": {}\n"
            "}");
  EXPECT_EQ(o.dump(4).substr(0, 17), "{\n    \"phi\": 0.84");
  EXPECT_EQ(
      o.dump(-1),
      "{\"phi\":0.84,\"equilibrium\":true,\"version\":{\"major\":0,\"minor\":1},\"empty\":{}}");
  EXPECT_EQ(JsonObject{}.dump(), "{}");
}

}  // namespace
}  // namespace grains::io
