// Restarts continue bit for bit: a System rebuilt from EngineState (directly,
// or through a checkpoint file) takes exactly the steps the original takes,
// across neighbour-list rebuilds, re-sorts and a stress-controlled cell.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <memory>
#include <variant>

#include "common/test_helpers.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/system.hpp"
#include "io/checkpoint.hpp"
#include "io/hdf5_sample.hpp"

namespace grains {
namespace {

// Two arrays of doubles (vectors or views of the hot records), bit for bit.
template <class A, class B>
bool same_bits(const A& a, const B& b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](double x, double y) {
           return std::memcmp(&x, &y, sizeof x) == 0;
         });
}

void expect_same(const System& a, const System& b) {
  const Grains& ga = a.grains();
  const Grains& gb = b.grains();
  EXPECT_EQ(a.steps(), b.steps());
  EXPECT_EQ(a.rebuilds(), b.rebuilds());
  EXPECT_TRUE(same_bits(ga.sx(), gb.sx()));
  EXPECT_TRUE(same_bits(ga.sy(), gb.sy()));
  EXPECT_TRUE(same_bits(ga.ux(), gb.ux()));
  EXPECT_TRUE(same_bits(ga.omega(), gb.omega()));
  EXPECT_TRUE(same_bits(ga.fx, gb.fx));
  EXPECT_TRUE(same_bits(ga.torque, gb.torque));
  EXPECT_TRUE(same_bits(a.pairs().ft, b.pairs().ft));
  EXPECT_EQ(ga.id, gb.id);
  EXPECT_EQ(std::memcmp(&a.cell().length, &b.cell().length, sizeof a.cell().length), 0);
  EXPECT_EQ(std::memcmp(&a.cell().velocity, &b.cell().velocity, sizeof a.cell().velocity), 0);
}

// A system's state written to a checkpoint file and read back.
EngineState through_file(const System& sys, const char* dir_name) {
  const test::TempDir dir(dir_name);
  io::Checkpoint cp;
  cp.engine = sys.save();
  io::write_checkpoint(dir / "checkpoint.h5", cp);
  return io::read_checkpoint(dir / "checkpoint.h5").engine;
}

struct Params {
  ContactParams c;
  IntegrationParams ip;
};

Params params() {
  Params s;
  s.c.kn = 1e4;
  s.c.kt = 1e4;
  s.c.mu = 0.3;
  s.c.zeta = 0.7;
  s.ip.threads = 2;
  s.ip.sort_every = 3;      // re-sorts within the compared steps
  s.ip.domain_grains = 64;  // several force domains
  return s;
}

// A compressing gas: rebuilds every few steps, contacts forming and sliding.
std::unique_ptr<System> compressing(const Params& s, std::size_t n = 300) {
  SampleState gas = make_gas(n, 0.3, 5);
  Random rng(2);
  for (std::size_t k = 0; k < gas.size(); ++k) {
    gas.vx[k] = rng.uniform(-1.0, 1.0);
    gas.vy[k] = rng.uniform(-1.0, 1.0);
  }
  auto sys = std::make_unique<System>(gas, s.c, s.ip);
  for (int a = 0; a < 2; ++a) {
    sys->cell().control[a] = AxisControl::stress;
    sys->cell().target_stress[a] = 1.0;
  }
  return sys;
}

TEST(Restart, EngineStateContinuesBitForBit) {
  const Params s = params();
  auto a = compressing(s);
  auto b = compressing(s);
  a->run(3000);
  b->run(1700);
  System c(b->save(), s.c, s.ip);
  c.run(1300);
  EXPECT_GT(a->rebuilds(), 20u);
  expect_same(*a, c);
  // The restored system really continued: its state is not the saved one.
  EXPECT_NE(c.steps(), b->steps());
}

// Beyond 16 force domains each spans at least 4 rows of bins (neighbor.cpp,
// build_domains): a restored state must make the same domains as the run it
// continues (their count sets each grain's order of summation), from the
// bins of its last build, not from a rebuild it has not done yet.
TEST(Restart, DomainsOfWholeRowsContinueBitForBit) {
  const Params s = params();
  auto a = compressing(s, 2500);  // 32 domains of 64 grains, fewer than 4 rows each: 16
  auto b = compressing(s, 2500);
  a->run(600);
  b->run(350);
  System c(b->save(), s.c, s.ip);
  EXPECT_EQ(c.force_domains(), b->force_domains());
  EXPECT_EQ(b->force_domains(), 16u);
  c.run(250);
  expect_same(*a, c);
  EXPECT_NE(c.steps(), b->steps());
}

TEST(Restart, CheckpointFileContinuesBitForBit) {
  const Params s = params();
  auto a = compressing(s);
  auto b = compressing(s);
  a->run(2500);
  b->run(900);
  io::Checkpoint back;
  {
    const test::TempDir dir("restart");
    io::Checkpoint cp;
    cp.engine = b->save();
    cp.run.stage = 3;
    cp.run.stage_final = {0.5, -1.0};
    io::write_checkpoint(dir / "checkpoint.h5", cp);
    back = io::read_checkpoint(dir / "checkpoint.h5");
  }
  EXPECT_EQ(back.run.stage, 3u);
  EXPECT_EQ(back.run.stage_final, (std::vector<double>{0.5, -1.0}));
  System c(back.engine, s.c, s.ip);
  c.run(1600);
  expect_same(*a, c);
  // Taking the state's arrays (what a resumed run does) continues alike and
  // leaves the state without them.
  System d(std::move(back.engine), s.c, s.ip);
  EXPECT_EQ(back.engine.grains.size(), 0u);
  EXPECT_EQ(back.engine.pairs.size(), 0u);
  d.run(1600);
  expect_same(*a, d);
}

// A checkpoint written from the live engine (save_scalars() and the arrays
// where they are: what a study run writes, with no copy of the state) holds
// the same datasets, bit for bit, as one written from save(): periodic (the
// walls' histories, which take no memory there, written as zeros) and walled.
TEST(Restart, CheckpointFromTheLiveArraysIsTheSavedState) {
  const Params s = params();
  Params sw = params();
  sw.c.wall_mu = 0.2;
  auto periodic = compressing(s);
  periodic->run(700);
  SampleState gas = make_gas_in_walls(200, 0.3, 9);
  auto walled = std::make_unique<System>(gas, sw.c, sw.ip);
  for (int a = 0; a < 2; ++a) walled->cell().hold_stress(a, 1.0);
  walled->run(1500);
  for (const System* sys : {periodic.get(), walled.get()}) {
    const test::TempDir dir("checkpoint_live");
    io::Checkpoint saved, live;
    saved.engine = sys->save();
    live.engine = sys->save_scalars();
    EXPECT_TRUE(live.engine.grains.hot.empty());
    EXPECT_TRUE(live.engine.pairs.ft.empty());
    saved.run.stage = live.run.stage = 2;
    io::write_checkpoint(dir / "saved.h5", saved);
    io::write_checkpoint(dir / "live.h5", live, sys->grains(), sys->pairs());
    const io::ArraysFile a = io::read_arrays_h5(dir / "saved.h5");
    const io::ArraysFile b = io::read_arrays_h5(dir / "live.h5");
    ASSERT_EQ(a.attributes.size(), b.attributes.size());
    for (const auto& [name, v] : a.attributes) {  // (bitwise: q_prev is a NaN)
      ASSERT_TRUE(b.attributes.count(name)) << name;
      const auto& w = b.attributes.at(name);
      ASSERT_EQ(v.index(), w.index()) << name;
      if (const double* x = std::get_if<double>(&v)) {
        EXPECT_EQ(std::memcmp(x, &std::get<double>(w), sizeof *x), 0) << name;
      } else {
        EXPECT_EQ(v, w) << name;
      }
    }
    ASSERT_EQ(a.arrays.size(), b.arrays.size());
    for (const auto& [name, v] : a.arrays) {
      ASSERT_TRUE(b.arrays.count(name)) << name;
      const auto& w = b.arrays.at(name);
      ASSERT_EQ(v.index(), w.index()) << name;
      std::visit([&](const auto& x) {
        const auto& y = std::get<std::decay_t<decltype(x)>>(w);
        ASSERT_EQ(x.size(), y.size()) << name;
        EXPECT_EQ(std::memcmp(x.data(), y.data(), x.size() * sizeof x[0]), 0) << name;
      }, v);
    }
    // (the entries that matter are there: the record's fields, the histories)
    EXPECT_EQ(std::get<std::vector<double>>(b.arrays.at("engine_sx")).size(), sys->grains().size());
    EXPECT_EQ(std::get<std::vector<double>>(b.arrays.at("engine_wall_ft2")).size(), sys->grains().size());
    EXPECT_EQ(std::get<std::vector<double>>(b.arrays.at("engine_pair_ft")).size(), sys->pairs().ft.size());
  }
  double wall_ft = 0.0;  // the walled system's histories are not all zero
  for (double v : walled->grains().wall_ft[0]) wall_ft += std::abs(v);
  for (double v : walled->grains().wall_ft[1]) wall_ft += std::abs(v);
  for (double v : walled->grains().wall_ft[2]) wall_ft += std::abs(v);
  for (double v : walled->grains().wall_ft[3]) wall_ft += std::abs(v);
  EXPECT_GT(wall_ft, 0.0);
}

// A sheared cell (tilt strain controlled, then stress controlled) continues
// bit for bit through a checkpoint file, across remaps.
TEST(Restart, ShearedCellContinuesBitForBitThroughACheckpointFile) {
  const Params s = params();
  const auto shearing = [&] {
    auto sys = compressing(s);
    sys->run(1500);
    sys->cell().tilt_velocity = 0.5 * sys->cell().length[0];
    return sys;
  };
  auto a = shearing();
  auto b = shearing();
  a->run(2500);
  b->run(1100);
  const EngineState back = through_file(*b, "restart_shear");
  System c(back, s.c, s.ip);
  c.run(1400);
  expect_same(*a, c);
  EXPECT_EQ(a->cell().tilt, c.cell().tilt);
  EXPECT_EQ(a->cell().tilt_remapped, c.cell().tilt_remapped);
  EXPECT_NE(a->cell().tilt, 0.0);
  EXPECT_NE(c.cell().tilt_remapped, 0.0);  // remapped on the way (after the restart too)
  EXPECT_NE(c.cell().tilt_remapped, back.cell.tilt_remapped);
  // Stress controlled from here on, through another file.
  a->cell().tilt_control = c.cell().tilt_control = AxisControl::stress;
  a->run(300);
  c.run(100);
  System d(through_file(c, "restart_shear2"), s.c, s.ip);
  d.run(200);
  expect_same(*a, d);
  EXPECT_EQ(d.cell().tilt_control, AxisControl::stress);
  EXPECT_EQ(a->cell().tilt_velocity, d.cell().tilt_velocity);
}

TEST(Restart, WallsContinueBitForBitThroughACheckpointFile) {
  Params s = params();
  s.c.wall_mu = 0.2;  // wall friction: its histories must be carried too
  auto make = [&] {
    SampleState gas = make_gas_in_walls(200, 0.3, 9);
    Random rng(3);
    for (std::size_t k = 0; k < gas.size(); ++k) {
      gas.vx[k] = rng.uniform(-1.0, 1.0);
      gas.vy[k] = rng.uniform(-1.0, 1.0);
    }
    auto sys = std::make_unique<System>(gas, s.c, s.ip);
    for (int a = 0; a < 2; ++a) sys->cell().hold_stress(a, 1.0);
    return sys;
  };
  auto a = make();
  auto b = make();
  a->run(4000);
  b->run(1500);
  System c(through_file(*b, "restart_walls"), s.c, s.ip);
  c.run(2500);
  expect_same(*a, c);
  for (int w = 0; w < 4; ++w) {
    EXPECT_EQ(a->cell().wall[w].position, c.cell().wall[w].position) << w;
    EXPECT_EQ(a->cell().wall[w].velocity, c.cell().wall[w].velocity) << w;
    EXPECT_TRUE(same_bits(a->grains().wall_ft[w], c.grains().wall_ft[w])) << w;
  }
  // The walls moved in and the grains touched them (with friction).
  EXPECT_GT(a->cell().wall[kLeft].position, make()->cell().wall[kLeft].position);
  double ft = 0.0;
  for (int w = 0; w < 4; ++w) for (double v : a->grains().wall_ft[w]) ft += std::abs(v);
  EXPECT_GT(ft, 0.0);
}

// A sample file of a walled state carries the grain-wall tangential histories
// (wall_ft), as the contact table carries the pairs': a run started from it
// does not lose the wall friction.
TEST(Restart, WallHistoriesGoThroughTheSampleFile) {
  Params s = params();
  s.c.wall_mu = 0.2;
  SampleState gas = make_gas_in_walls(200, 0.3, 9);
  Random rng(3);
  for (std::size_t k = 0; k < gas.size(); ++k) {
    gas.vx[k] = rng.uniform(-1.0, 1.0);
    gas.vy[k] = rng.uniform(-1.0, 1.0);
  }
  System a(gas, s.c, s.ip);
  for (int ax = 0; ax < 2; ++ax) a.cell().hold_stress(ax, 1.0);
  a.run(6000);
  const SampleState out = a.export_state();
  ASSERT_EQ(out.wall_ft.size(), 4 * out.size());
  std::size_t loaded = 0;
  for (double v : out.wall_ft) loaded += v != 0.0;
  EXPECT_GT(loaded, 5u);  // grains touch the walls with friction
  SampleState back;
  {
    const test::TempDir dir("wall_ft");
    io::write_sample_h5(dir / "sample.h5", out, {});
    back = io::read_sample_h5(dir / "sample.h5").state;
  }
  EXPECT_TRUE(same_bits(out.wall_ft, back.wall_ft));
  // The system built from the file holds them (by grain id, whatever its
  // internal order); its first evaluation (dt = 0) clips only sliding ones.
  System b(back, s.c, s.ip);
  const SampleState again = b.export_state();
  ASSERT_EQ(again.wall_ft.size(), out.wall_ft.size());
  std::size_t same = 0;
  for (std::size_t q = 0; q < out.wall_ft.size(); ++q) {
    EXPECT_LE(std::abs(again.wall_ft[q]), std::abs(out.wall_ft[q]) + 1e-15) << q;
    same += out.wall_ft[q] != 0.0 && again.wall_ft[q] == out.wall_ft[q];
  }
  EXPECT_GT(same, loaded / 2);
}

TEST(Restart, ThreadCountMayChangeAcrossARestart) {
  const Params s = params();
  auto a = compressing(s);
  a->run(2000);
  auto b = compressing(s);
  b->run(1000);
  Params one = s;
  one.ip.threads = 1;
  System c(b->save(), one.c, one.ip);
  c.run(1000);
  expect_same(*a, c);
}

}  // namespace
}  // namespace grains
