// Unit tests of src/io/vtk: the two .vtp files of a hand-made frame, read back
// as text (counts, exact values, the periodic contact, ids), determinism, an
// empty contact list and the errors on inconsistent input.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <span>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "common/test_helpers.hpp"
#include "io/output.hpp"
#include "io/vtk.hpp"

namespace grains::io {
namespace {
namespace fs = std::filesystem;

using grains::test::slurp;

// A fresh directory per test, removed at the end.
class VtkTest : public ::testing::Test {
 protected:
  const grains::test::TempDir tmp_{"vtk"};
  const fs::path dir_ = tmp_.path();
};

std::vector<std::string> entries(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

std::size_t count(std::string_view text, std::string_view what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string_view::npos;
       at = text.find(what, at + what.size()))
    ++n;
  return n;
}

// The value of the first attribute `name="..."` in text, or "<missing>".
std::string attribute(std::string_view text, std::string_view name) {
  const std::string key = std::string(" ") + std::string(name) + "=\"";
  const std::size_t at = text.find(key);
  if (at == std::string_view::npos) return "<missing>";
  const std::size_t begin = at + key.size();
  return std::string(text.substr(begin, text.find('"', begin) - begin));
}

// The element <DataArray ... Name="name" ...>...</DataArray>, or "" if absent.
std::string_view named_array(std::string_view text, std::string_view name) {
  const std::string key = std::string("Name=\"") + std::string(name) + "\"";
  const std::size_t at = text.find(key);
  if (at == std::string_view::npos) return {};
  const std::size_t begin = text.rfind("<DataArray", at);
  const std::size_t end = text.find("</DataArray>", at);
  return text.substr(begin, end - begin);
}

// The first DataArray element between <tag> and </tag> (Points has no name).
std::string_view first_array_in(std::string_view text, std::string_view tag) {
  const std::size_t open = text.find(std::string("<") + std::string(tag) + ">");
  const std::size_t close = text.find(std::string("</") + std::string(tag) + ">");
  if (open == std::string_view::npos || close == std::string_view::npos) return {};
  std::string_view inside = text.substr(open, close - open);
  const std::size_t begin = inside.find("<DataArray");
  if (begin == std::string_view::npos) return {};
  return inside.substr(begin, inside.find("</DataArray>") - begin);
}

// The opening tag of an array element, for its type and component count.
std::string_view head(std::string_view array) { return array.substr(0, array.find('>')); }

std::vector<std::string> words(std::string_view s) {
  std::vector<std::string> out;
  std::istringstream in{std::string(s)};
  for (std::string w; in >> w;) out.push_back(w);
  return out;
}

// The whitespace-separated values of an array element.
std::vector<std::string> values(std::string_view array) {
  const std::size_t gt = array.find('>');
  if (gt == std::string_view::npos) return {};
  return words(array.substr(gt + 1));
}

std::vector<std::string> formatted(const std::vector<double>& v) {
  std::vector<std::string> out;
  for (double d : v) out.push_back(fmt::format("{}", d));
  return out;
}

double parse(const std::string& s) { return std::strtod(s.c_str(), nullptr); }

// Three grains in a 4 x 3.5 cell: grain 0 near the right edge, grain 2 near the
// left one, so that their contact crosses x = Lx. Ids differ from indices so
// that writing an index instead of an id shows.
VtkGrains three_grains() {
  VtkGrains g;
  g.lx = 4.0;
  g.ly = 3.5;
  g.x = {3.8, 1.5, 0.3};
  g.y = {1.0, 1.2, 1.1};
  g.radius = {0.25, 0.41234567890123457, 1.0 / 3.0};
  g.vx = {1e-3, -2.5e-7, 0.0};
  g.vy = {-0.5, 3.0, 1e-300};
  g.omega = {0.125, -7.0, 2.0 / 3.0};
  g.fx = {1.5, -0.0, 12.0};
  g.fy = {-2.25, 1e5, 0.1};
  g.rattler = {0, 1, 0};
  g.id = {101, 7, 42};
  return g;
}

// Contact 0 joins grain 0 to the image of grain 2 across x = Lx (r = 2 - 0 + Lx
// e_x); contact 1 has i > j and stays inside the cell.
VtkContacts two_contacts() {
  VtkContacts c;
  c.i = {0, 2};
  c.j = {2, 1};
  c.rx = {0.5, 1.2};
  c.ry = {0.1, 0.1};
  c.fn = {0.75, 1.0 / 7.0};
  c.ft = {-0.1875, 2.5e-5};
  c.sliding = {1, 0};
  return c;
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

// Well-formed enough for VTK's reader: the header, balanced arrays, the end tag.
void expect_complete_vtp(const std::string& text, std::size_t arrays) {
  EXPECT_TRUE(text.starts_with("<?xml version=\"1.0\"?>\n"
                               "<VTKFile type=\"PolyData\" version=\"1.0\" "
                               "byte_order=\"LittleEndian\">\n  <PolyData>\n"));
  EXPECT_TRUE(text.ends_with("    </Piece>\n  </PolyData>\n</VTKFile>\n"));
  EXPECT_EQ(count(text, "<DataArray"), arrays);
  EXPECT_EQ(count(text, "</DataArray>"), arrays);
  EXPECT_EQ(count(text, "<Piece "), 1u);
  EXPECT_EQ(count(text, "</Piece>"), 1u);
}

TEST_F(VtkTest, WritesBothFilesAtomically) {
  const auto [grains, contacts] = write_vtp(dir_ / "snap_0003", three_grains(), two_contacts());
  EXPECT_EQ(grains, dir_ / "snap_0003_grains.vtp");
  EXPECT_EQ(contacts, dir_ / "snap_0003_contacts.vtp");
  EXPECT_TRUE(fs::is_regular_file(grains));
  EXPECT_TRUE(fs::is_regular_file(contacts));
  // Nothing else: no ".tmp-<pid>" file of write_file_atomic is left behind.
  EXPECT_EQ(entries(dir_),
            (std::vector<std::string>{"snap_0003_contacts.vtp", "snap_0003_grains.vtp"}));
}

TEST_F(VtkTest, GrainsFileHasOneVertexPerGrain) {
  const std::string text = slurp(write_vtp(dir_ / "s", three_grains(), two_contacts()).first);
  expect_complete_vtp(text, 10);  // cell_lengths, 6 point arrays, points, 2 for the verts
  EXPECT_EQ(attribute(text, "NumberOfPoints"), "3");
  EXPECT_EQ(attribute(text, "NumberOfVerts"), "3");
  EXPECT_EQ(attribute(text, "NumberOfLines"), "0");
  EXPECT_NE(text.find("<PointData Scalars=\"radius\">"), std::string::npos);
  EXPECT_EQ(values(named_array(text, "connectivity")), words("0 1 2"));
  EXPECT_EQ(values(named_array(text, "offsets")), words("1 2 3"));
  EXPECT_EQ(values(named_array(text, "cell_lengths")), words("4 3.5"));
  EXPECT_EQ(attribute(head(named_array(text, "cell_lengths")), "NumberOfTuples"), "2");
}

// A sheared cell: the tilt as field data of both files (a rectangle has none).
TEST_F(VtkTest, ShearedCellWritesItsTilt) {
  VtkGrains g = three_grains();
  g.tilt = 1.25;
  const auto files = write_vtp(dir_ / "t", g, two_contacts());
  for (const auto& f : {files.first, files.second}) {
    const std::string text = slurp(f);
    EXPECT_EQ(values(named_array(text, "cell_tilt")), words("1.25")) << f;
    EXPECT_EQ(values(named_array(text, "cell_lengths")), words("4 3.5")) << f;
  }
  const std::string flat = slurp(write_vtp(dir_ / "f", three_grains(), two_contacts()).first);
  EXPECT_EQ(flat.find("cell_tilt"), std::string::npos);
}

TEST_F(VtkTest, GrainsFileHoldsExactValues) {
  const VtkGrains g = three_grains();
  const std::string text = slurp(write_vtp(dir_ / "s", g, two_contacts()).first);

  const std::string_view radius = named_array(text, "radius");
  EXPECT_EQ(attribute(head(radius), "type"), "Float64");
  const std::vector<std::string> r = values(radius);
  EXPECT_EQ(r, formatted(g.radius));
  ASSERT_EQ(r.size(), g.radius.size());
  for (std::size_t k = 0; k < r.size(); ++k)  // shortest round trip reads back bit-exact
    EXPECT_EQ(std::bit_cast<std::uint64_t>(parse(r[k])), std::bit_cast<std::uint64_t>(g.radius[k]))
        << r[k];

  const std::string_view velocity = named_array(text, "velocity");
  EXPECT_EQ(attribute(head(velocity), "NumberOfComponents"), "3");
  EXPECT_EQ(values(velocity), words("0.001 -0.5 0 -2.5e-07 3 0 0 1e-300 0"));
  EXPECT_EQ(values(named_array(text, "omega")), formatted(g.omega));
  EXPECT_EQ(values(named_array(text, "force")), words("1.5 -2.25 0 -0 100000 0 12 0.1 0"));

  const std::string_view rattler = named_array(text, "rattler");
  EXPECT_EQ(attribute(head(rattler), "type"), "UInt8");
  EXPECT_EQ(values(rattler), words("0 1 0"));
  const std::string_view id = named_array(text, "id");
  EXPECT_EQ(attribute(head(id), "type"), "UInt32");
  EXPECT_EQ(values(id), words("101 7 42"));

  const std::string_view points = first_array_in(text, "Points");
  EXPECT_EQ(attribute(head(points), "type"), "Float64");
  EXPECT_EQ(attribute(head(points), "NumberOfComponents"), "3");
  EXPECT_EQ(values(points), words("3.8 1 0 1.5 1.2 0 0.3 1.1 0"));
}

TEST_F(VtkTest, ContactsFileDrawsLinesTowardsImages) {
  const VtkGrains g = three_grains();
  const VtkContacts c = two_contacts();
  const std::string text = slurp(write_vtp(dir_ / "s", g, c).second);
  expect_complete_vtp(text, 9);  // cell_lengths, 5 cell arrays, points, 2 for the lines
  EXPECT_EQ(attribute(text, "NumberOfPoints"), "4");
  EXPECT_EQ(attribute(text, "NumberOfVerts"), "0");
  EXPECT_EQ(attribute(text, "NumberOfLines"), "2");
  EXPECT_NE(text.find("<CellData Scalars=\"fn\">"), std::string::npos);
  EXPECT_EQ(values(named_array(text, "connectivity")), words("0 1 2 3"));
  EXPECT_EQ(values(named_array(text, "offsets")), words("2 4"));
  EXPECT_EQ(values(named_array(text, "cell_lengths")), words("4 3.5"));

  const std::vector<std::string> p = values(first_array_in(text, "Points"));
  ASSERT_EQ(p.size(), 12u);
  // Contact 0 starts at grain 0 and ends at grain 2's image, beyond x = Lx.
  EXPECT_EQ(std::vector<std::string>(p.begin(), p.begin() + 3), words("3.8 1 0"));
  EXPECT_EQ(p[3], fmt::format("{}", g.x[0] + c.rx[0]));
  EXPECT_EQ(p[4], fmt::format("{}", g.y[0] + c.ry[0]));
  EXPECT_EQ(p[5], "0");
  EXPECT_GE(parse(p[3]), g.lx);
  // Contact 1 (i = 2 > j = 1) starts at grain 2, not at grain 1.
  EXPECT_EQ(std::vector<std::string>(p.begin() + 6, p.begin() + 9), words("0.3 1.1 0"));
  EXPECT_EQ(p[9], fmt::format("{}", g.x[2] + c.rx[1]));
  EXPECT_EQ(p[10], fmt::format("{}", g.y[2] + c.ry[1]));

  EXPECT_EQ(values(named_array(text, "fn")), formatted(c.fn));
  EXPECT_EQ(values(named_array(text, "ft")), formatted(c.ft));
  EXPECT_EQ(attribute(head(named_array(text, "fn")), "type"), "Float64");
  const std::string_view sliding = named_array(text, "sliding");
  EXPECT_EQ(attribute(head(sliding), "type"), "UInt8");
  EXPECT_EQ(values(sliding), words("1 0"));
  // i and j are grain ids (101, 7, 42), not the indices 0, 1, 2.
  const std::string_view i = named_array(text, "i");
  const std::string_view j = named_array(text, "j");
  EXPECT_EQ(attribute(head(i), "type"), "UInt32");
  EXPECT_EQ(attribute(head(j), "type"), "UInt32");
  EXPECT_EQ(values(i), words("101 42"));
  EXPECT_EQ(values(j), words("42 7"));
}

TEST_F(VtkTest, SameFrameGivesSameBytes) {
  const auto first = write_vtp(dir_ / "a", three_grains(), two_contacts());
  const std::string grains = slurp(first.first), contacts = slurp(first.second);
  // Overwriting in place and writing under another stem both repeat the bytes.
  write_vtp(dir_ / "a", three_grains(), two_contacts());
  EXPECT_EQ(slurp(first.first), grains);
  EXPECT_EQ(slurp(first.second), contacts);
  const auto second = write_vtp(dir_ / "b", three_grains(), two_contacts());
  EXPECT_EQ(slurp(second.first), grains);
  EXPECT_EQ(slurp(second.second), contacts);
  EXPECT_EQ(entries(dir_).size(), 4u);
}

TEST_F(VtkTest, EmptyContactListGivesValidFile) {
  const std::string text = slurp(write_vtp(dir_ / "s", three_grains(), VtkContacts{}).second);
  expect_complete_vtp(text, 9);
  EXPECT_EQ(attribute(text, "NumberOfPoints"), "0");
  EXPECT_EQ(attribute(text, "NumberOfLines"), "0");
  EXPECT_TRUE(values(first_array_in(text, "Points")).empty());
  EXPECT_TRUE(values(named_array(text, "fn")).empty());
  EXPECT_TRUE(values(named_array(text, "connectivity")).empty());
  EXPECT_EQ(values(named_array(text, "cell_lengths")), words("4 3.5"));
}

TEST_F(VtkTest, SizeMismatchThrowsAndWritesNothing) {
  const fs::path stem = dir_ / "bad";
  VtkGrains g = three_grains();
  g.radius.pop_back();
  EXPECT_TRUE(throws_io_error([&] { write_vtp(stem, g, two_contacts()); },
                              {stem.string(), "radius has 2 entries", "x has 3"}));
  g = three_grains();
  g.id.push_back(9);
  EXPECT_TRUE(throws_io_error([&] { write_vtp(stem, g, two_contacts()); },
                              {"id has 4 entries", "x has 3"}));
  VtkContacts c = two_contacts();
  c.fn.pop_back();
  EXPECT_TRUE(throws_io_error([&] { write_vtp(stem, three_grains(), c); },
                              {"fn has 1 entries", "i has 2"}));
  // An index past the grains would read out of bounds: refused as well.
  c = two_contacts();
  c.j[1] = 3;
  EXPECT_TRUE(throws_io_error([&] { write_vtp(stem, three_grains(), c); },
                              {"contact 1", "3 grains"}));
  EXPECT_TRUE(entries(dir_).empty());
}

// A frame handed over an array at a time: the files of the same arrays whole,
// byte for byte; a frame whose contacts are not as many as announced leaves
// the grains file but no contacts file (the writer checks every pass).
TEST_F(VtkTest, FrameGivesTheFilesOfItsArraysAndChecksItsContacts) {
  const VtkGrains g = three_grains();
  const VtkContacts c = two_contacts();
  const auto whole = write_vtp(dir_ / "whole", g, c);
  VtkFrame f;
  f.lx = g.lx;
  f.ly = g.ly;
  f.grains = g.x.size();
  std::size_t fills = 0;
  f.fill = [&](GrainField field, std::span<double> out) {
    ++fills;
    ASSERT_EQ(out.size(), 3u);
    const std::vector<double>& v = field == GrainField::x        ? g.x
                                   : field == GrainField::y      ? g.y
                                   : field == GrainField::radius ? g.radius
                                   : field == GrainField::vx     ? g.vx
                                   : field == GrainField::vy     ? g.vy
                                   : field == GrainField::omega  ? g.omega
                                   : field == GrainField::fx     ? g.fx
                                                                 : g.fy;
    std::copy(v.begin(), v.end(), out.begin());
  };
  f.rattler = g.rattler;
  f.id = g.id;
  f.contacts = c.i.size();
  int extra = 0;  // contacts visited beyond the two
  f.each_contact = [&](const std::function<void(const VtkContact&)>& visit) {
    for (std::size_t k = 0; k < c.i.size(); ++k)
      visit({g.id[c.i[k]], g.id[c.j[k]], g.x[c.i[k]], g.y[c.i[k]], c.rx[k], c.ry[k], c.fn[k], c.ft[k],
             c.sliding[k]});
    for (int e = 0; e < extra; ++e) visit({});
  };
  const auto framed = write_vtp(dir_ / "framed", f);
  EXPECT_EQ(fills, 8u);  // x, y, radius, vx, vy, omega, fx, fy: each once
  EXPECT_EQ(slurp(framed.first), slurp(whole.first));
  EXPECT_EQ(slurp(framed.second), slurp(whole.second));

  const fs::path stem = dir_ / "miscounted";
  extra = 1;
  EXPECT_TRUE(throws_io_error([&] { write_vtp(stem, f); },
                              {stem.string(), "visited 3 contacts, 2 were announced"}));
  EXPECT_TRUE(fs::exists(dir_ / "miscounted_grains.vtp"));
  EXPECT_FALSE(fs::exists(dir_ / "miscounted_contacts.vtp"));
  EXPECT_EQ(entries(dir_).size(), 5u);  // no temporary file left behind

  std::vector<std::uint8_t> two_flags(2, 0);
  f.rattler = two_flags;
  EXPECT_TRUE(throws_io_error([&] { write_vtp(dir_ / "short", f); },
                              {"rattler has 2 entries", "grains has 3"}));
  EXPECT_EQ(entries(dir_).size(), 5u);
}

// The appended block of the array named `name` (empty: the first array of
// `tag`) of a binary file, decoded as T: the tag's offset into the section
// after "_", there a UInt64 byte count, then the bytes.
template <class T>
std::vector<T> appended(const std::string& text, std::string_view name, std::string_view type,
                        std::string_view tag = {}) {
  const std::string_view t = text;
  const std::size_t xml_end = t.find("<AppendedData encoding=\"raw\">\n   _");
  EXPECT_NE(xml_end, std::string_view::npos);
  std::string_view array;
  if (!name.empty()) {
    const std::size_t at = t.find(std::string("Name=\"") + std::string(name) + "\"");
    EXPECT_LT(at, xml_end) << name;
    const std::size_t begin = t.rfind("<DataArray", at);
    array = t.substr(begin, t.find("/>", at) - begin);
  } else {
    const std::size_t open = t.find(std::string("<") + std::string(tag) + ">");
    EXPECT_LT(open, xml_end) << tag;
    const std::size_t begin = t.find("<DataArray", open);
    array = t.substr(begin, t.find("/>", begin) - begin);
  }
  EXPECT_EQ(attribute(array, "type"), type) << name << tag;
  EXPECT_EQ(attribute(array, "format"), "appended") << name << tag;
  const std::size_t base = t.find('_', xml_end) + 1;
  const std::size_t offset = std::stoull(attribute(array, "offset"));
  std::uint64_t bytes = 0;
  std::memcpy(&bytes, text.data() + base + offset, sizeof bytes);
  EXPECT_EQ(bytes % sizeof(T), 0u);
  std::vector<T> out(bytes / sizeof(T));
  std::memcpy(out.data(), text.data() + base + offset + sizeof bytes, bytes);
  return out;
}

// Bitwise equality, so that -0.0 and 1e-300 count.
::testing::AssertionResult same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size())
    return ::testing::AssertionFailure() << a.size() << " values against " << b.size();
  for (std::size_t k = 0; k < a.size(); ++k)
    if (std::bit_cast<std::uint64_t>(a[k]) != std::bit_cast<std::uint64_t>(b[k]))
      return ::testing::AssertionFailure() << "value " << k << ": " << a[k] << " against " << b[k];
  return ::testing::AssertionSuccess();
}

std::vector<double> planar(const std::vector<double>& a, const std::vector<double>& b) {
  std::vector<double> out;
  for (std::size_t k = 0; k < a.size(); ++k) out.insert(out.end(), {a[k], b[k], 0.0});
  return out;
}

// The binary encoding: every array of the two files, read from the appended
// section as its tag declares it (type, offset, byte count), is the frame's
// values bit for bit; the blocks follow one another without gaps, and the
// file ends where the last one does. Same arrays, same names as ascii.
TEST_F(VtkTest, BinaryFilesHoldTheRawValuesWhereTheirTagsSay) {
  VtkGrains g = three_grains();
  g.tilt = 0.5;
  const VtkContacts c = two_contacts();
  const auto [gp, cp] = write_vtp(dir_ / "b", g, c, VtpEncoding::binary);
  const std::string gt = slurp(gp), ct = slurp(cp);
  for (const std::string* text : {&gt, &ct}) {
    EXPECT_TRUE(text->starts_with("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" "
                                  "byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"));
    EXPECT_TRUE(text->ends_with("\n  </AppendedData>\n</VTKFile>\n"));
    EXPECT_EQ(count(*text, "format=\"ascii\""), 0u);
    // Offsets: each block starts where the one before ends.
    const std::size_t base = text->find("   _") + 4;
    std::size_t expected = 0;
    for (std::size_t at = text->find("offset=\""); at < base; at = text->find("offset=\"", at + 1)) {
      const std::size_t offset = std::stoull(text->substr(at + 8));
      EXPECT_EQ(offset, expected);
      std::uint64_t bytes = 0;
      std::memcpy(&bytes, text->data() + base + offset, sizeof bytes);
      expected = offset + sizeof bytes + bytes;
    }
    EXPECT_EQ(base + expected + std::string_view("\n  </AppendedData>\n</VTKFile>\n").size(),
              text->size());
  }
  EXPECT_EQ(count(gt, "<DataArray"), 11u);  // cell_lengths, cell_tilt, 6 point arrays, points, 2 verts
  EXPECT_TRUE(same_bits(appended<double>(gt, "cell_lengths", "Float64"), {4.0, 3.5}));
  EXPECT_TRUE(same_bits(appended<double>(gt, "cell_tilt", "Float64"), {0.5}));
  EXPECT_TRUE(same_bits(appended<double>(gt, "radius", "Float64"), g.radius));
  EXPECT_TRUE(same_bits(appended<double>(gt, "velocity", "Float64"), planar(g.vx, g.vy)));
  EXPECT_TRUE(same_bits(appended<double>(gt, "omega", "Float64"), g.omega));
  EXPECT_TRUE(same_bits(appended<double>(gt, "force", "Float64"), planar(g.fx, g.fy)));
  EXPECT_EQ(appended<std::uint8_t>(gt, "rattler", "UInt8"), g.rattler);
  EXPECT_EQ(appended<std::uint32_t>(gt, "id", "UInt32"), g.id);
  EXPECT_TRUE(same_bits(appended<double>(gt, "", "Float64", "Points"), planar(g.x, g.y)));
  EXPECT_EQ(appended<std::int64_t>(gt, "connectivity", "Int64"), (std::vector<std::int64_t>{0, 1, 2}));
  EXPECT_EQ(appended<std::int64_t>(gt, "offsets", "Int64"), (std::vector<std::int64_t>{1, 2, 3}));

  EXPECT_EQ(count(ct, "<DataArray"), 10u);  // cell_lengths, cell_tilt, 5 cell arrays, points, 2 lines
  EXPECT_TRUE(same_bits(appended<double>(ct, "fn", "Float64"), c.fn));
  EXPECT_TRUE(same_bits(appended<double>(ct, "ft", "Float64"), c.ft));
  EXPECT_EQ(appended<std::uint8_t>(ct, "sliding", "UInt8"), c.sliding);
  EXPECT_EQ(appended<std::uint32_t>(ct, "i", "UInt32"), (std::vector<std::uint32_t>{101, 42}));
  EXPECT_EQ(appended<std::uint32_t>(ct, "j", "UInt32"), (std::vector<std::uint32_t>{42, 7}));
  const std::vector<double> points{3.8, 1.0, 0.0, 3.8 + 0.5, 1.0 + 0.1, 0.0,
                                   0.3, 1.1, 0.0, 0.3 + 1.2, 1.1 + 0.1, 0.0};
  EXPECT_TRUE(same_bits(appended<double>(ct, "", "Float64", "Points"), points));
  EXPECT_EQ(appended<std::int64_t>(ct, "connectivity", "Int64"), (std::vector<std::int64_t>{0, 1, 2, 3}));
  EXPECT_EQ(appended<std::int64_t>(ct, "offsets", "Int64"), (std::vector<std::int64_t>{2, 4}));

  // No contacts: every contact array an empty block (a byte count of 0).
  const std::string empty = slurp(write_vtp(dir_ / "e", g, VtkContacts{}, VtpEncoding::binary).second);
  EXPECT_EQ(attribute(empty, "NumberOfLines"), "0");
  EXPECT_TRUE(appended<double>(empty, "fn", "Float64").empty());
  EXPECT_TRUE(appended<std::uint32_t>(empty, "j", "UInt32").empty());
  EXPECT_TRUE(appended<std::int64_t>(empty, "offsets", "Int64").empty());
  EXPECT_TRUE(empty.ends_with("\n  </AppendedData>\n</VTKFile>\n"));

  // The ascii files of the same frame declare the same arrays in the same order.
  const auto [ga, ca] = write_vtp(dir_ / "a", g, c, VtpEncoding::ascii);
  const auto names = [](const std::string& text) {
    std::vector<std::string> out;
    for (std::size_t at = text.find("<DataArray"); at != std::string::npos; at = text.find("<DataArray", at + 1))
      out.push_back(attribute(std::string_view(text).substr(at, text.find('>', at) - at), "Name"));
    return out;
  };
  EXPECT_EQ(names(slurp(ga)), names(gt));
  EXPECT_EQ(names(slurp(ca)), names(ct));
}

}  // namespace
}  // namespace grains::io
