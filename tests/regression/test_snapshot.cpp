// The snapshot files of `grains run` (apps/snapshot.cpp) written from the
// engine an array at a time are the files of the whole id-order copy
// (make_snapshot, export_state), byte for byte: periodic, walled and sheared
// states with contacts, forces and rattlers. And export_header()'s contacts
// are those of the listed pairs that touch, by ids, sorted; the rattlers
// found without a contact table are those found with one.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <numeric>
#include <tuple>
#include <vector>

#include "snapshot.hpp"
#include "common/test_helpers.hpp"
#include "grains/analysis.hpp"
#include "grains/system.hpp"
#include "io/hdf5_sample.hpp"
#include "io/vtk.hpp"

namespace grains {
namespace {

namespace fs = std::filesystem;
using test::slurp;

ContactParams contact(double wall_mu = 0.0) {
  ContactParams c;
  c.kn = 1e4;
  c.kt = 1e4;
  c.mu = 0.3;
  c.zeta = 0.7;
  c.wall_mu = wall_mu;
  return c;
}

IntegrationParams integration() {
  IntegrationParams ip;
  ip.threads = 2;
  ip.sort_every = 3;      // internal order far from the ids
  ip.domain_grains = 64;  // several force domains
  return ip;
}

// A gas compressed at p = 1 for some steps: contacts, some sliding, rattlers.
std::unique_ptr<System> compressed(SampleState s, double wall_mu = 0.0) {
  auto sys = std::make_unique<System>(s, contact(wall_mu), integration());
  for (int a = 0; a < 2; ++a) sys->cell().hold_stress(a, 1.0);
  sys->run(20000);
  return sys;
}

// The state of sys with the cell tilted by T = 0.3 L_1, x wrapped into the rows.
std::unique_ptr<System> sheared(const System& sys) {
  SampleState s = sys.export_state();
  s.tilt = 0.3 * s.lx;
  for (std::size_t k = 0; k < s.size(); ++k) {
    const double x0 = s.tilt * (s.y[k] / s.ly);
    s.x[k] = x0 + (s.x[k] - s.lx * std::floor(s.x[k] / s.lx));
    if (s.x[k] >= x0 + s.lx) s.x[k] -= s.lx;
  }
  auto t = std::make_unique<System>(s, contact(), integration());
  t->run(200);
  return t;
}

// The files as `grains run` wrote them before: everything copied to id order
// first (make_snapshot), then each file from those arrays.
void write_whole(const fs::path& dir, const System& sys, const io::Attributes& attrs) {
  app::Snapshot snap = app::make_snapshot(sys);
  io::write_sample_h5(dir / "s.h5", snap.state, attrs);
  const SampleState& st = snap.state;
  io::VtkGrains vg;
  vg.lx = st.lx;
  vg.ly = st.ly;
  vg.tilt = st.tilt;
  vg.x = st.x;
  vg.y = st.y;
  vg.radius = st.radius;
  vg.vx = st.vx;
  vg.vy = st.vy;
  vg.omega = st.omega;
  vg.fx = snap.fx;
  vg.fy = snap.fy;
  vg.id.resize(snap.size());
  std::iota(vg.id.begin(), vg.id.end(), std::uint32_t{0});
  vg.rattler = snap.rattler;
  io::VtkContacts vc;
  vc.i = snap.contact_i;
  vc.j = snap.contact_j;
  vc.rx = snap.branch_x;
  vc.ry = snap.branch_y;
  vc.fn = snap.fn;
  vc.ft = snap.ft;
  vc.sliding = snap.sliding;
  io::write_vtp(dir / "s", vg, vc);
}

// What `grains run` writes now.
void write_streamed(const fs::path& dir, const System& sys, const io::Attributes& attrs) {
  app::write_sample_h5(dir / "s.h5", sys, attrs);
  const std::vector<std::uint8_t> rattler = app::rattlers_by_id(sys);
  std::vector<std::uint32_t> id(sys.grains().size());
  std::iota(id.begin(), id.end(), std::uint32_t{0});
  io::write_vtp(dir / "s", app::vtk_frame(sys, rattler, id));
}

TEST(Snapshot, StreamedFromTheEngineAreTheFilesOfTheWholeCopy) {
  auto periodic = compressed(make_gas(400, 0.35, 11));
  auto walled = compressed(make_gas_in_walls(300, 0.3, 12), 0.2);
  auto tilted = sheared(*periodic);
  const io::Attributes attrs{{"label", std::string("t")}, {"stage", std::int64_t{2}}};
  for (const System* sys : {periodic.get(), walled.get(), tilted.get()}) {
    const app::Snapshot snap = app::make_snapshot(*sys);
    // Something to compare: contacts, sliding ones, rattlers, a history.
    EXPECT_GT(snap.contact_i.size(), sys->grains().size());
    EXPECT_GT(std::count(snap.rattler.begin(), snap.rattler.end(), 1), 0);
    EXPECT_LT(std::count(snap.rattler.begin(), snap.rattler.end(), 1),
              static_cast<std::ptrdiff_t>(sys->grains().size() / 2));
    EXPECT_FALSE(snap.state.contact_ft.empty());
    // The rattlers without a contact table are those of the table.
    EXPECT_EQ(state_rattlers(*sys), state_rattlers(*sys, contact_data(*sys), wall_contact_data(*sys)));
    const test::TempDir a("snapshot_whole"), b("snapshot_streamed");
    write_whole(a.path(), *sys, attrs);
    write_streamed(b.path(), *sys, attrs);
    for (const char* f : {"s.h5", "s_grains.vtp", "s_contacts.vtp"}) {
      const std::string x = slurp(a.path() / f), y = slurp(b.path() / f);
      EXPECT_GT(x.size(), 1000u) << f;
      EXPECT_TRUE(x == y) << f << " differs (" << x.size() << " vs " << y.size() << " bytes)";
    }
  }
  EXPECT_TRUE(walled->cell().walls);
  EXPECT_NE(tilted->cell().tilt, 0.0);
}

// export_header's contacts: the touching listed pairs as (smaller id, larger
// id, F_T), sorted, whatever the internal order; no per-grain arrays.
TEST(Snapshot, HeaderContactsAreTheTouchingPairsByIdSorted) {
  auto sys = compressed(make_gas(500, 0.35, 13));
  const Grains& g = sys->grains();
  const PairList& pl = sys->pairs();
  std::vector<std::tuple<std::uint32_t, std::uint32_t, double>> expected;
  for (std::uint32_t i = 0; i < g.size(); ++i) {
    for (std::size_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
      if (!sys->touching(i, p)) continue;
      const std::uint32_t a = g.id[i], b = g.id[pl.j[p]];
      expected.emplace_back(std::min(a, b), std::max(a, b), pl.ft[p]);
    }
  }
  std::sort(expected.begin(), expected.end());
  const SampleState h = sys->export_header();
  EXPECT_TRUE(h.x.empty() && h.radius.empty() && h.vx.empty());
  ASSERT_EQ(h.contact_i.size(), expected.size());
  ASSERT_GT(expected.size(), 400u);
  std::size_t nonzero = 0;
  for (std::size_t c = 0; c < expected.size(); ++c) {
    EXPECT_EQ(h.contact_i[c], std::get<0>(expected[c])) << c;
    EXPECT_EQ(h.contact_j[c], std::get<1>(expected[c])) << c;
    EXPECT_EQ(h.contact_ft[c], std::get<2>(expected[c])) << c;
    nonzero += h.contact_ft[c] != 0.0;
  }
  EXPECT_GT(nonzero, expected.size() / 2);
  // A field in id order: the net force on grain id k is that of its index.
  std::vector<double> fx(g.size());
  sys->export_field(GrainField::fx, fx);
  for (std::size_t k = 0; k < g.size(); ++k) EXPECT_EQ(fx[g.id[k]], g.fx[k]);
  std::vector<double> short_of_one(g.size() - 1);
  EXPECT_THROW(sys->export_field(GrainField::radius, short_of_one), ParameterError);
}

// An engine built from an rvalue sample (its arrays released as they are
// copied in: `grains run` of a file, prepare, render) is the engine of the
// same sample given by const&, and stays so over steps with rebuilds.
TEST(Snapshot, EngineFromAnRvalueSampleIsTheSame) {
  auto source = compressed(make_gas_in_walls(300, 0.3, 14), 0.2);
  const SampleState s = source->export_state();
  ASSERT_FALSE(s.contact_i.empty());
  ASSERT_FALSE(s.wall_ft.empty());
  SampleState moved = s;
  System a(s, contact(0.2), integration());
  System b(std::move(moved), contact(0.2), integration());
  EXPECT_TRUE(moved.x.empty() && moved.radius.empty() && moved.contact_ft.empty() && moved.wall_ft.empty());
  a.run(600);
  b.run(600);
  EXPECT_GT(a.rebuilds(), 1u);
  const SampleState x = a.export_state(), y = b.export_state();
  for (GrainField f : {GrainField::x, GrainField::y, GrainField::vx, GrainField::vy, GrainField::omega,
                       GrainField::theta, GrainField::wall_ft})
    EXPECT_EQ(sample_field(x, f), sample_field(y, f)) << static_cast<int>(f);
  EXPECT_EQ(x.contact_i, y.contact_i);
  EXPECT_EQ(x.contact_j, y.contact_j);
  EXPECT_EQ(x.contact_ft, y.contact_ft);
  EXPECT_EQ(x.ly, y.ly);
}

}  // namespace
}  // namespace grains
