// The grains' storage (state.hpp, core/staggered.hpp): the hot records are
// 64-byte aligned whatever their count (small blocks too: aligned loads of a
// misaligned record fault), the views read and write the records, and the
// lists that re-sorts, checkpoints and memory counts walk cover every
// quantity once.
#include <gtest/gtest.h>

#include <cstdint>
#include <type_traits>
#include <set>
#include <string>

#include "grains/state.hpp"

namespace grains {
namespace {

TEST(GrainStorage, HotRecordsAreOneCacheLineEachAndAlignedAtAnyCount) {
  EXPECT_EQ(sizeof(GrainHot), 64u);
  for (std::size_t n : {1u, 3u, 100u, 1023u, 5000u}) {  // below and above the large-block size
    StaggeredVector<GrainHot> v(n);
    EXPECT_EQ(reinterpret_cast<std::uintptr_t>(v.data()) % 64, 0u) << n << " records";
    v.resize(2 * n + 1);  // reallocated
    EXPECT_EQ(reinterpret_cast<std::uintptr_t>(v.data()) % 64, 0u) << 2 * n + 1 << " records";
  }
}

TEST(GrainStorage, ViewsReadAndWriteTheRecords) {
  Grains g;
  g.resize(5);
  EXPECT_EQ(g.size(), 5u);
  EXPECT_EQ(g.sx().size(), 5u);
  for (std::size_t k = 0; k < 5; ++k) {
    g.sx()[k] = 1.0 + k;
    g.radius()[k] = 0.5 * (k + 1);
    g.omega()[k] = -double(k);
  }
  EXPECT_EQ(g.hot[3].sx, 4.0);
  EXPECT_EQ(g.hot[3].radius, 2.0);
  EXPECT_EQ(g.hot[3].omega, -3.0);
  EXPECT_EQ(g.hot[3].sy, 0.0);  // the other quantities of the record untouched
  double sum = 0.0;
  for (double r : static_cast<const Grains&>(g).radius()) sum += r;
  EXPECT_EQ(sum, 0.5 * 15);
  Grains h = g;  // a copy holds its own records: its views see its own values
  h.sx()[0] = 42.0;
  EXPECT_EQ(g.sx()[0], 1.0);
  EXPECT_FALSE(h.sx() == g.sx());
  h.sx()[0] = 1.0;
  EXPECT_TRUE(h.sx() == g.sx());
}

TEST(GrainStorage, EveryQuantityIsListedOnceAndTheStorageCoversIt) {
  Grains g;
  g.resize(7);
  std::set<std::string> names;
  std::size_t hot_views = 0;
  g.for_each_array([&](const GrainArrayInfo& a, auto& v) {
    EXPECT_TRUE(names.insert(a.name).second) << a.name << " listed twice";
    EXPECT_EQ(v.size(), 7u) << a.name;
    if constexpr (is_hot_field<std::decay_t<decltype(v)>>) ++hot_views;
  });
  EXPECT_EQ(hot_views, 8u);
  for (const char* q : {"sx", "sy", "ux", "uy", "vpx", "vpy", "omega", "radius", "theta", "fx",
                        "torque", "inv_mass", "id", "wall_ft3"}) {
    EXPECT_EQ(names.count(q), 1u) << q;
  }
  std::size_t bytes = 0;
  g.for_each_storage([&](const GrainArrayInfo&, const auto& v) { bytes += v.size() * sizeof(v[0]); });
  // The records (64 B), twelve arrays of doubles, four wall histories and the ids.
  EXPECT_EQ(bytes, 7u * (64 + 12 * 8 + 4 * 8 + 4));
}

}  // namespace
}  // namespace grains
