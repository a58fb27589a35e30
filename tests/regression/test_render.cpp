// Regression tests of `grains render`: a hand-made periodic sample with a
// contact inside the cell, one across an edge and one across a corner gives a
// picture of the requested size and format whose drawn contact segments are
// the contacts plus one per edge crossed (in the summary line and in the SVG);
// missing, unreadable or existing files and bad options are errors (exit 2)
// that leave no picture.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <regex>
#include <string>

#include "common/test_helpers.hpp"
#include "io/hdf5_sample.hpp"

namespace grains {
namespace {
namespace fs = std::filesystem;

using test::slurp;
using test::write_file;

using Result = test::CommandResult;

class Render : public ::testing::Test {
 protected:
  void SetUp() override {
    // 6 x 6 periodic cell. 0-1: inside; 2-3: across the x edge (0.45 and
    // 5.6: 0.85 apart through the edge); 5-6: across the corner (branch
    // (-0.55, -0.5): it crosses x = 0 at t = 0.545 and y = 0 at t = 0.6, so
    // its middle piece lies in a third tile); 4: alone.
    SampleState s;
    s.lx = s.ly = 6.0;
    s.x = {1.0, 1.95, 0.45, 5.6, 3.5, 0.3, 5.75};
    s.y = {1.0, 1.0, 3.0, 3.0, 4.5, 0.3, 5.8};
    s.radius = {0.5, 0.5, 0.5, 0.5, 0.4, 0.45, 0.45};
    const std::size_t n = s.x.size();
    s.vx.assign(n, 0.0);
    s.vy.assign(n, 0.0);
    s.omega.assign(n, 0.0);
    s.theta.assign(n, 0.0);
    io::write_sample_h5(dir_ / "sample.h5", s,
                        {{"kappa", 1e4}, {"mu", 0.5}, {"pressure", 1.0}, {"label", std::string("hand")}});
  }
  Result grains(const std::string& args) const { return test::run_grains(dir_, args); }

  const test::TempDir tmp_{"render"};
  const fs::path dir_ = tmp_.path();
};

std::pair<std::uint32_t, std::uint32_t> png_size(const std::string& bytes) {
  auto be32 = [&](std::size_t at) {
    return (std::uint32_t(std::uint8_t(bytes[at])) << 24) | (std::uint32_t(std::uint8_t(bytes[at + 1])) << 16) |
           (std::uint32_t(std::uint8_t(bytes[at + 2])) << 8) | std::uint32_t(std::uint8_t(bytes[at + 3]));
  };
  if (bytes.size() < 24 || bytes.compare(1, 3, "PNG") != 0) return {0, 0};
  return {be32(16), be32(20)};
}

TEST_F(Render, PngOfTheRequestedSizeWithEveryContactPieceDrawn) {
  const Result r = grains("render sample.h5 --out picture.png --size 640x480");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto [w, h] = png_size(slurp(dir_ / "picture.png"));
  EXPECT_EQ(w, 640u);
  EXPECT_EQ(h, 480u);
  // 3 contacts, pieces 1 + 2 + 3, edges crossed 0 + 1 + 2; every grain has a
  // single contact, so all 7 are rattlers.
  EXPECT_NE(r.out.find("7 disks"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(", 3 contacts, 6 segments (3 across the edges)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("7 rattlers"), std::string::npos) << r.out;
  // Disks crossing edges are drawn on both sides: 2 (x), 3 (x), 5 (x and y:
  // three images), 6 (x and y: three).
  EXPECT_NE(r.out.find("(8 images at the edges)"), std::string::npos) << r.out;
}

TEST_F(Render, SvgHoldsOneLineObjectPerSegment) {
  const Result r = grains("render sample.h5 --out picture.svg --color-by rotation --size 700");
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string svg = slurp(dir_ / "picture.svg");
  ASSERT_EQ(svg.rfind("<?xml", 0), 0u);
  const auto start = svg.find("<g id=\"LineCollection_1\">");
  ASSERT_NE(start, std::string::npos);
  const auto end = svg.find("</g>", start);
  const std::string group = svg.substr(start, end - start);
  std::size_t paths = 0;
  for (auto p = group.find("<path "); p != std::string::npos; p = group.find("<path ", p + 1)) ++paths;
  EXPECT_EQ(paths, 6u);
  EXPECT_NE(svg.find("width=\"504pt\""), std::string::npos);  // 700 px at 100 px per inch
}

TEST_F(Render, PdfAndTheDefaultName) {
  ASSERT_EQ(grains("render sample.h5 --out picture.pdf --color-by velocity --no-contacts").code, 0);
  EXPECT_EQ(slurp(dir_ / "picture.pdf").substr(0, 5), "%PDF-");
  const Result r = grains("render sample.h5 -q");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(r.out.empty());
  EXPECT_EQ(png_size(slurp(dir_ / "sample.png")).first, 1000u);
}

TEST_F(Render, BadInputIsAnErrorAndLeavesNoPicture) {
  Result r = grains("render missing.h5 --out a.png");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("missing.h5: file does not exist"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ / "a.png"));

  write_file(dir_ / "garbage.h5", "not an HDF5 file\n");
  r = grains("render garbage.h5 --out a.png");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("garbage.h5"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ / "a.png"));

  r = grains("render sample.h5 --out a.gif");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("must end in .png, .svg or .pdf"), std::string::npos) << r.err;

  r = grains("render sample.h5 --out a.png --color-by heat");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--color-by heat: must be one of force, rotation, velocity, none"),
            std::string::npos) << r.err;
  r = grains("render sample.h5 --out a.png --size 12x");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--size 12x"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ / "a.png"));

  write_file(dir_ / "taken.png", "mine");
  r = grains("render sample.h5 --out taken.png");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("exists (use --force to replace it)"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(dir_ / "taken.png"), "mine");
  EXPECT_EQ(grains("render sample.h5 --out taken.png --force").code, 0);
  EXPECT_EQ(png_size(slurp(dir_ / "taken.png")).first, 1000u);

  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
  }
}

}  // namespace
}  // namespace grains
