// Restarts continue bit for bit: a System rebuilt from EngineState (directly,
// or through a checkpoint file) takes exactly the steps the original takes,
// across neighbour-list rebuilds, re-sorts and a stress-controlled cell.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <memory>

#include "grains/protocols/preparation.hpp"
#include "grains/system.hpp"
#include "io/checkpoint.hpp"

namespace grains {
namespace {

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

void expect_same(const System& a, const System& b) {
  const Grains& ga = a.grains();
  const Grains& gb = b.grains();
  EXPECT_EQ(a.steps(), b.steps());
  EXPECT_EQ(a.rebuilds(), b.rebuilds());
  EXPECT_TRUE(same_bits(ga.sx, gb.sx));
  EXPECT_TRUE(same_bits(ga.sy, gb.sy));
  EXPECT_TRUE(same_bits(ga.ux, gb.ux));
  EXPECT_TRUE(same_bits(ga.omega, gb.omega));
  EXPECT_TRUE(same_bits(ga.fx, gb.fx));
  EXPECT_TRUE(same_bits(ga.torque, gb.torque));
  EXPECT_TRUE(same_bits(a.pairs().ft, b.pairs().ft));
  EXPECT_EQ(ga.id, gb.id);
  EXPECT_EQ(std::memcmp(&a.cell().length, &b.cell().length, sizeof a.cell().length), 0);
  EXPECT_EQ(std::memcmp(&a.cell().velocity, &b.cell().velocity, sizeof a.cell().velocity), 0);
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
std::unique_ptr<System> compressing(const Params& s) {
  SampleState gas = make_gas(300, 0.3, 5);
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

TEST(Restart, CheckpointFileContinuesBitForBit) {
  const Params s = params();
  auto a = compressing(s);
  auto b = compressing(s);
  a->run(2500);
  b->run(900);
  const auto dir = std::filesystem::temp_directory_path() / ("grains_restart_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  io::Checkpoint cp;
  cp.engine = b->save();
  cp.attributes["run_stage"] = std::int64_t{3};
  cp.arrays["run_values"] = std::vector<double>{0.5, -1.0};
  io::write_checkpoint(dir / "checkpoint.h5", cp);
  const io::Checkpoint back = io::read_checkpoint(dir / "checkpoint.h5");
  std::filesystem::remove_all(dir);
  EXPECT_EQ(std::get<std::int64_t>(back.attributes.at("run_stage")), 3);
  EXPECT_EQ(std::get<std::vector<double>>(back.arrays.at("run_values")),
            (std::vector<double>{0.5, -1.0}));
  System c(back.engine, s.c, s.ip);
  c.run(1600);
  expect_same(*a, c);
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
  const auto dir = std::filesystem::temp_directory_path() / ("grains_restart_w_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  io::Checkpoint cp;
  cp.engine = b->save();
  io::write_checkpoint(dir / "checkpoint.h5", cp);
  const io::Checkpoint back = io::read_checkpoint(dir / "checkpoint.h5");
  std::filesystem::remove_all(dir);
  System c(back.engine, s.c, s.ip);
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
