// Unit tests of the Verlet list of the periodic deformable cell: the pairs it
// holds against a brute-force all-pairs search (minimum image), through strong
// cell deformations, binned and all-pairs (small cell) builds, and the transfer
// of tangential histories across rebuilds and spatial re-sorts.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <map>
#include <set>
#include <utility>
#include <vector>

#include "grains/analysis.hpp"
#include "grains/core/random.hpp"
#include "grains/protocols/preparation.hpp"
#include "grains/sample.hpp"
#include "grains/system.hpp"

namespace grains {
namespace {

using Pair = std::pair<std::uint32_t, std::uint32_t>;  // stable ids, first < second
using PairSet = std::set<Pair>;

Pair ordered(std::uint32_t a, std::uint32_t b) { return a < b ? Pair{a, b} : Pair{b, a}; }

// All pairs closer than R_i + R_j + extra, minimum image in the cell of s.
PairSet brute_force(const SampleState& s, double extra) {
  PairSet out;
  for (std::uint32_t i = 0; i < s.size(); ++i) {
    for (std::uint32_t j = i + 1; j < s.size(); ++j) {
      double dx = s.x[j] - s.x[i], dy = s.y[j] - s.y[i];
      dx -= s.lx * std::round(dx / s.lx);
      dy -= s.ly * std::round(dy / s.ly);
      const double c = s.radius[i] + s.radius[j] + extra;
      if (dx * dx + dy * dy < c * c) out.insert({i, j});
    }
  }
  return out;
}

struct Listed {
  PairSet all;       // every listed pair, by ids
  PairSet touching;  // listed pairs with |branch| < R_i + R_j
  std::size_t size = 0;
  bool half_list_ok = true;  // rows hold only j > i, CSR consistent
};

Listed listed(const System& sys) {
  Listed out;
  const PairList& pl = sys.pairs();
  const Grains& g = sys.grains();
  out.size = pl.size();
  if (pl.start.size() != g.size() + 1 || pl.start.back() != pl.size()) out.half_list_ok = false;
  for (std::uint32_t i = 0; i + 1 < pl.start.size(); ++i) {
    for (std::size_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
      const std::uint32_t j = pl.j[p];
      if (j <= i) out.half_list_ok = false;
      const Pair key = ordered(g.id[i], g.id[j]);
      out.all.insert(key);
      const Vec2 r = sys.branch(i, p);
      const double rs = g.radius()[i] + g.radius()[j];
      if (dot(r, r) < rs * rs) out.touching.insert(key);
    }
  }
  return out;
}

// Readable diff of two pair sets for failure messages.
std::string diff(const PairSet& expected, const PairSet& got) {
  std::string s;
  int shown = 0;
  for (const auto& p : expected) {
    if (!got.count(p) && shown++ < 5) s += " missing(" + std::to_string(p.first) + "," + std::to_string(p.second) + ")";
  }
  for (const auto& p : got) {
    if (!expected.count(p) && shown++ < 10) s += " extra(" + std::to_string(p.first) + "," + std::to_string(p.second) + ")";
  }
  return s;
}

// Compares the touching pairs of the list with brute force; returns the number
// of touching pairs. Also checks that no pair is listed twice.
std::size_t check_touching(const System& sys, const char* where) {
  const Listed l = listed(sys);
  EXPECT_TRUE(l.half_list_ok) << where;
  EXPECT_EQ(l.all.size(), l.size) << where << ": a pair is listed more than once";
  const PairSet bf = brute_force(sys.export_state(), 0.0);
  EXPECT_EQ(bf, l.touching) << where << ":" << diff(bf, l.touching);
  return bf.size();
}

// Right after a build the list is exactly the pairs within R_i + R_j + skin.
void check_fresh_list(const System& sys, const char* where) {
  const Listed l = listed(sys);
  EXPECT_TRUE(l.half_list_ok) << where;
  EXPECT_EQ(l.all.size(), l.size) << where << ": a pair is listed more than once";
  const PairSet bf = brute_force(sys.export_state(), sys.integration().skin);
  EXPECT_EQ(bf, l.all) << where << ":" << diff(bf, l.all);
}

// Uniform random positions (overlaps allowed) in an lx x ly cell.
SampleState random_overlapping(std::size_t n, double lx, double ly, std::uint64_t seed) {
  Random rng(seed);
  SampleState s;
  s.lx = lx;
  s.ly = ly;
  s.resize(n);
  s.radius = random_radii(n, rng);
  for (std::size_t k = 0; k < n; ++k) {
    s.x[k] = rng.uniform() * lx;
    s.y[k] = rng.uniform() * ly;
  }
  return s;
}

// Non-overlapping random disks in an lx x ly cell (random sequential addition).
SampleState random_gas(std::size_t n, double lx, double ly, std::uint64_t seed) {
  Random rng(seed);
  SampleState s;
  s.lx = lx;
  s.ly = ly;
  s.resize(n);
  s.radius = random_radii(n, rng);
  for (std::size_t k = 0; k < n; ++k) {
    for (int attempt = 0;; ++attempt) {
      if (attempt > 100000) ADD_FAILURE() << "cannot place disk " << k;
      s.x[k] = rng.uniform() * lx;
      s.y[k] = rng.uniform() * ly;
      bool free = true;
      for (std::size_t m = 0; m < k && free; ++m) {
        double dx = s.x[m] - s.x[k], dy = s.y[m] - s.y[k];
        dx -= lx * std::round(dx / lx);
        dy -= ly * std::round(dy / ly);
        const double c = s.radius[m] + s.radius[k];
        free = dx * dx + dy * dy >= c * c;
      }
      if (free) break;
    }
  }
  return s;
}

void random_velocities(SampleState& s, double v, std::uint64_t seed) {
  Random rng(seed);
  for (std::size_t k = 0; k < s.size(); ++k) {
    s.vx[k] = rng.uniform(-v, v);
    s.vy[k] = rng.uniform(-v, v);
    s.omega[k] = rng.uniform(-v, v);
  }
}

ContactParams soft_contact() {
  ContactParams c;
  c.kn = 1000.0;
  c.kt = 1000.0;
  c.mu = 0.3;
  c.zeta = 0.1;
  return c;
}

IntegrationParams serial(double skin = 0.1, int sort_every = 50) {
  IntegrationParams ip;
  ip.threads = 1;
  ip.skin = skin;
  ip.sort_every = sort_every;
  return ip;
}

TEST(VerletList, FreshListEqualsBruteForceForRandomConfigurations) {
  struct Case {
    std::size_t n;
    double lx, ly;
    double skin;
  };
  // Nominal solid fractions about 0.2 and 0.5 with overlaps; a long thin cell and
  // small cells (fewer than 3 bins along an axis: all-pairs search).
  const Case cases[] = {{400, 29.0, 29.0, 0.1}, {400, 18.5, 18.0, 0.1},  {400, 18.5, 18.0, 0.35},
                        {300, 60.0, 2.8, 0.1},  {12, 3.0, 3.0, 0.1},     {9, 2.9, 4.0, 0.2},
                        {30, 6.0, 3.2, 0.1},    {60, 3.4, 12.0, 0.05}};
  std::uint64_t seed = 1;
  for (const Case& c : cases) {
    SampleState s = random_overlapping(c.n, c.lx, c.ly, seed++);
    System sys(s, soft_contact(), serial(c.skin));
    const std::string where = "n=" + std::to_string(c.n) + " cell " + std::to_string(c.lx) + "x" +
                              std::to_string(c.ly);
    check_fresh_list(sys, where.c_str());
    const std::size_t touching = check_touching(sys, where.c_str());
    EXPECT_GT(touching, c.n / 4) << where;  // the configurations do overlap
  }
}

TEST(VerletList, GasFromMakeGasHasNoTouchingPairsAndAFullSkinList) {
  for (double phi : {0.2, 0.5}) {
    const SampleState s = make_gas(300, phi, 11);
    System sys(s, soft_contact(), serial());
    check_fresh_list(sys, "make_gas");
    EXPECT_EQ(check_touching(sys, "make_gas"), 0u);
    EXPECT_GT(sys.pairs().size(), phi > 0.3 ? 150u : 10u);
  }
}

// deform_and_compare runs nsteps with cell side 1 shortened by 30% and side 2
// lengthened by 30% at constant rates (or other relative changes strain1,
// strain2), compares the touching pairs with brute force every `every` steps
// and, if forced_rebuilds, the list with a fresh brute-force search after 5
// forced rebuilds (not counted in the rebuilds returned).
struct DeformResult {
  std::uint64_t rebuilds = 0;
  std::size_t checks_with_contacts = 0;
  std::size_t max_touching = 0;
};

DeformResult deform_and_compare(const SampleState& s, const ContactParams& contact,
                                const IntegrationParams& integration, std::uint64_t nsteps,
                                int every, double strain1 = -0.3, double strain2 = 0.3,
                                bool forced_rebuilds = true) {
  System sys(s, contact, integration);
  const double total = static_cast<double>(nsteps) * sys.dt();
  const double l0 = sys.cell().length[0], l1 = sys.cell().length[1];
  sys.cell().velocity[0] = strain1 * l0 / total;
  sys.cell().velocity[1] = strain2 * l1 / total;
  DeformResult res;
  std::uint64_t forced = 0;
  const std::uint64_t r0 = sys.rebuilds();
  for (std::uint64_t k = 1; k <= nsteps; ++k) {
    sys.step();
    if (k % every == 0) {
      const std::size_t t = check_touching(sys, ("step " + std::to_string(k)).c_str());
      res.max_touching = std::max(res.max_touching, t);
      if (t > 0) ++res.checks_with_contacts;
      if (::testing::Test::HasFailure()) break;
    }
    if (forced_rebuilds && k % (nsteps / 5) == 0) {
      sys.invalidate_neighbors();
      sys.compute_forces();
      ++forced;
      check_fresh_list(sys, ("forced rebuild at step " + std::to_string(k)).c_str());
    }
  }
  EXPECT_EQ(sys.flags(), 0u) << describe_flags(sys.flags());
  EXPECT_NEAR(sys.cell().length[0], (1.0 + strain1) * l0, 1e-9 * l0);
  EXPECT_NEAR(sys.cell().length[1], (1.0 + strain2) * l1, 1e-9 * l1);
  res.rebuilds = sys.rebuilds() - r0 - forced;
  return res;
}

TEST(VerletList, TouchingPairsMatchBruteForceUnderStrongDeformation) {
  // A dense gas (phi 0.5 -> 0.55) with random velocities: collisions all the time.
  SampleState s = make_gas(200, 0.5, 21);
  random_velocities(s, 1.0, 22);
  const DeformResult r = deform_and_compare(s, soft_contact(), serial(0.1, 5), 8000, 1);
  EXPECT_GT(r.rebuilds, 100u);
  EXPECT_GT(r.checks_with_contacts, 7000u);
  EXPECT_GT(r.max_touching, 20u);
}

TEST(VerletList, AffineContractionAloneBringsPairsIntoContact) {
  // Grains at rest and contacts so soft that they stay at rest: only the affine
  // motion of the cell closes the gaps, so the list must be rebuilt because the
  // cell contracts (by about 10% each time with skin 0.1 and 2 R_max ~ 1).
  const SampleState s = make_gas(200, 0.5, 25);
  ContactParams c = soft_contact();
  c.kn = c.kt = 1e-3;
  IntegrationParams ip = serial(0.1, 5);
  ip.dt = 1e-3;
  ip.max_overlap = 2.0;  // deep overlaps are harmless here
  const DeformResult r = deform_and_compare(s, c, ip, 4000, 1, -0.3, 0.3, false);
  EXPECT_GE(r.rebuilds, 3u);
  EXPECT_LE(r.rebuilds, 6u);  // the grains hardly move: rebuilds come from the cell
  EXPECT_GT(r.max_touching, 50u);
  // Isotropic compression by 25% (solid fraction 0.5 -> 0.89).
  const DeformResult q = deform_and_compare(s, c, ip, 4000, 1, -0.25, -0.25, false);
  EXPECT_GE(q.rebuilds, 3u);
  EXPECT_LE(q.rebuilds, 6u);
  EXPECT_GT(q.max_touching, 150u);
}

TEST(VerletList, TouchingPairsMatchBruteForceWithASmallSkin) {
  SampleState s = make_gas(200, 0.45, 31);
  random_velocities(s, 2.0, 32);
  const DeformResult r = deform_and_compare(s, soft_contact(), serial(0.02, 1), 6000, 1);
  EXPECT_GT(r.rebuilds, 500u);
  EXPECT_GT(r.checks_with_contacts, 5000u);
}

TEST(VerletList, TouchingPairsMatchBruteForceInSmallCells) {
  // 4 x 3 cell: 3 x 2 bins at first (all-pairs search); side 1 shrinks to 2.8 and
  // side 2 grows to 3.9, so the build switches between binned and all-pairs.
  SampleState s = random_gas(10, 4.0, 3.0, 41);
  random_velocities(s, 1.0, 42);
  const DeformResult r = deform_and_compare(s, soft_contact(), serial(0.1, 1), 6000, 1);
  EXPECT_GT(r.rebuilds, 50u);
  EXPECT_GT(r.checks_with_contacts, 500u);
  // A thin cell that stays on the all-pairs search along axis 2.
  SampleState t = random_gas(40, 16.0, 2.9, 43);
  random_velocities(t, 1.0, 44);
  const DeformResult q = deform_and_compare(t, soft_contact(), serial(0.1, 1), 6000, 1);
  EXPECT_GT(q.rebuilds, 50u);
  EXPECT_GT(q.checks_with_contacts, 1000u);
}

// A compressed frictional packing that is still moving: many loaded contacts
// with tangential history.
SampleState loaded_packing(std::uint64_t seed) {
  System sys(make_gas(200, 0.5, seed), soft_contact(), serial());
  PreparationParams pp;
  pp.mu_prep = 0.3;
  pp.mu_test = 0.3;
  pp.max_steps = 20000;
  prepare_isotropic(sys, pp);
  return sys.export_state();
}

std::map<Pair, double> history(const SampleState& s) {
  std::map<Pair, double> h;
  for (std::size_t c = 0; c < s.contact_i.size(); ++c) {
    EXPECT_LT(s.contact_i[c], s.contact_j[c]);
    EXPECT_TRUE(h.emplace(Pair{s.contact_i[c], s.contact_j[c]}, s.contact_ft[c]).second)
        << "contact listed twice";
  }
  return h;
}

// Pairs (by ids) at or within rounding of the Coulomb limit |ft| = mu kn h: their
// ft follows the last bits of h, the others must be carried bit for bit.
std::set<Pair> sliding_pairs(const System& sys) {
  const ContactData cd = contact_data(sys);
  std::set<Pair> out;
  for (std::size_t c = 0; c < cd.i.size(); ++c) {
    const double limit = sys.contact().mu * cd.fn_el[c];
    if (cd.sliding[c] || std::abs(cd.ft[c]) >= limit * (1.0 - 1e-9))
      out.insert(ordered(sys.grains().id[cd.i[c]], sys.grains().id[cd.j[c]]));
  }
  return out;
}

// Mean index distance |j - i| over the listed pairs: about a row of bins in
// the bins' order, about n / 3 in a random one.
double mean_index_distance(const System& sys) {
  const PairList& pl = sys.pairs();
  double sum = 0.0;
  for (std::size_t p = 0; p < pl.size(); ++p) sum += static_cast<double>(pl.j[p] - pl.i[p]);
  return pl.size() > 0 ? sum / static_cast<double>(pl.size()) : 0.0;
}

TEST(SpatialOrder, EverySampleIsInTheBinsOrderBeforeItsFirstForces) {
  // 3000 disks in random order (a gas: every loader, text or HDF5, hands the
  // engine a SampleState in the file's order): sorted by the first build.
  const SampleState s = make_gas(3000, 0.5, 21);
  const System sorted(s, soft_contact(), serial());
  const System unsorted(s, soft_contact(), serial(0.1, 0));  // sort_every = 0: never
  const double d_sorted = mean_index_distance(sorted), d_unsorted = mean_index_distance(unsorted);
  EXPECT_GT(d_unsorted, 3000.0 / 5) << "the gas is not in a random order";
  EXPECT_LT(d_sorted, 3000.0 / 20) << "not sorted before the first force evaluation";
  // Stable ids leave the library as they came: the export is in the input order.
  const SampleState e = sorted.export_state();
  ASSERT_EQ(e.size(), s.size());
  for (std::size_t k = 0; k < s.size(); ++k) EXPECT_EQ(e.radius[k], s.radius[k]) << k;
  // A restored engine state keeps its (sorted) order and its list.
  const System restored(sorted.save(), soft_contact(), serial());
  EXPECT_EQ(restored.index_of_id(), sorted.index_of_id());
  EXPECT_EQ(mean_index_distance(restored), d_sorted);
}

std::size_t carry_bytes(const System& sys) {
  for (const System::MemoryUse& m : sys.memory_use()) {
    if (m.name == "rebuild.carry") return m.bytes;
  }
  ADD_FAILURE() << "no rebuild.carry in memory_use()";
  return 1;
}

TEST(TangentialHistory, SurvivesAForcedRebuild) {
  const SampleState s = loaded_packing(51);
  System sys(s, soft_contact(), serial(0.1, 0));
  const std::map<Pair, double> before = history(sys.export_state());
  std::size_t loaded = 0;
  for (const auto& [p, ft] : before) loaded += ft != 0.0;
  ASSERT_GT(loaded, 150u);
  const std::uint64_t r0 = sys.rebuilds();
  sys.invalidate_neighbors();
  sys.compute_forces();
  EXPECT_EQ(sys.rebuilds(), r0 + 1);
  const std::map<Pair, double> after = history(sys.export_state());
  ASSERT_EQ(after.size(), before.size());
  for (const auto& [p, ft] : before) {
    ASSERT_TRUE(after.count(p));
    EXPECT_EQ(std::bit_cast<std::uint64_t>(after.at(p)), std::bit_cast<std::uint64_t>(ft))
        << p.first << "-" << p.second;
  }
  // The carried histories are held during a rebuild only (16 bytes per
  // loaded contact otherwise kept between rebuilds).
  EXPECT_EQ(carry_bytes(sys), 0u);
  const System from_sample(s, soft_contact(), serial(0.1, 0));  // carried in from the sample
  EXPECT_EQ(carry_bytes(from_sample), 0u);
}

TEST(TangentialHistory, FromTheSampleFileMatchesTheExportedOne) {
  // The constructor reads the history by ids and re-sorts the grains at its first build.
  const SampleState s = loaded_packing(52);
  const std::map<Pair, double> in = history(s);
  System sys(s, soft_contact(), serial(0.1, 1));
  const std::set<Pair> slide = sliding_pairs(sys);
  const std::map<Pair, double> out = history(sys.export_state());
  ASSERT_EQ(out.size(), in.size());
  std::size_t exact = 0;
  for (const auto& [p, ft] : in) {
    ASSERT_TRUE(out.count(p));
    if (slide.count(p)) {
      EXPECT_NEAR(out.at(p), ft, 1e-10);  // mu kn dh, dh ~ 1e-15
    } else {
      EXPECT_EQ(out.at(p), ft);
      exact += ft != 0.0;
    }
  }
  // Enough loaded, non-sliding contacts were compared bit for bit (the count
  // depends on the last bits of the packing's history: 64 of 230 contacts here).
  EXPECT_GT(exact, 50u);
}

TEST(TangentialHistory, SurvivesAReSortAfterARigidTranslation) {
  // Translating every grain by the same vector keeps every contact but moves the
  // grains to other bins, so the re-sort (sort_every = 1) permutes them.
  const SampleState s = loaded_packing(53);
  System sys(s, soft_contact(), serial(0.1, 1));
  const std::map<Pair, double> before = history(sys.export_state());
  const std::set<Pair> slide = sliding_pairs(sys);
  const std::vector<std::uint32_t> idx0 = sys.index_of_id();
  for (double& v : sys.grains().sx()) v += 0.37;
  for (double& v : sys.grains().sy()) v += 0.61;
  sys.invalidate_neighbors();
  sys.compute_forces();
  const std::vector<std::uint32_t> idx1 = sys.index_of_id();
  std::size_t moved = 0;
  for (std::size_t k = 0; k < idx0.size(); ++k) moved += idx0[k] != idx1[k];
  EXPECT_GT(moved, 150u) << "the re-sort did not permute the grains";
  const std::map<Pair, double> after = history(sys.export_state());
  ASSERT_EQ(after.size(), before.size());
  std::size_t exact = 0;
  for (const auto& [p, ft] : before) {
    ASSERT_TRUE(after.count(p)) << p.first << "-" << p.second;
    if (slide.count(p)) {
      // At the Coulomb limit mu kn h, h changed in the last bits by the translation.
      EXPECT_NEAR(after.at(p), ft, 1e-10);
    } else {
      EXPECT_EQ(after.at(p), ft) << p.first << "-" << p.second;
      exact += ft != 0.0;
    }
  }
  // Enough loaded, non-sliding contacts were compared bit for bit (the count
  // depends on the last bits of the packing's history: 64 of 230 contacts here).
  EXPECT_GT(exact, 50u);
}

TEST(TangentialHistory, IndependentOfTheRebuildSchedule) {
  // The same dynamics with a skin of 0.1 re-sorting at every rebuild and a skin
  // of 0.4 never re-sorting: the lists differ, the contact forces must not
  // (only summation order changes). A history lost or misassigned at a rebuild
  // would show as an O(1) relative difference.
  SampleState s = loaded_packing(54);
  random_velocities(s, 0.05, 55);
  System a(s, soft_contact(), serial(0.1, 1));
  System b(s, soft_contact(), serial(0.4, 0));
  for (System* sys : {&a, &b}) {
    sys->cell().velocity[0] = 0.05 * sys->cell().length[0];
    sys->cell().velocity[1] = -0.05 * sys->cell().length[1];
  }
  const std::uint64_t ra = a.rebuilds(), rb = b.rebuilds();
  a.run(1500);
  b.run(1500);
  EXPECT_GT(a.rebuilds() - ra, 5u);
  EXPECT_LT(b.rebuilds() - rb, a.rebuilds() - ra);
  const std::map<Pair, double> ha = history(a.export_state()), hb = history(b.export_state());
  EXPECT_EQ(ha.size(), hb.size());
  double fmax = 0.0, worst = 0.0;
  for (const auto& [p, ft] : ha) fmax = std::max(fmax, std::abs(ft));
  ASSERT_GT(fmax, 0.1);
  for (const auto& [p, ft] : ha) {
    ASSERT_TRUE(hb.count(p)) << p.first << "-" << p.second;
    worst = std::max(worst, std::abs(hb.at(p) - ft));
  }
  EXPECT_LT(worst, 1e-8 * fmax);
}


// The pair loop's records (PairRecord): j and the image shifts packed in 32
// bits come back as they went in, at the ends of their ranges.
TEST(PairRecords, PackedIndexAndShiftsComeBack) {
  for (std::uint32_t j : {0u, 1u, 12345u, kMaxGrains - 2, kMaxGrains - 1}) {
    for (int sx = -1; sx <= 1; ++sx) {
      for (int sy = -1; sy <= 1; ++sy) {
        const std::uint32_t js = pack_pair_j(j, static_cast<std::int8_t>(sx), static_cast<std::int8_t>(sy));
        EXPECT_EQ(record_j(js), j);
        EXPECT_EQ(record_shift_x(js), sx);
        EXPECT_EQ(record_shift_y(js), sy);
      }
    }
  }
}

// Every listed pair's record holds its row, its j, its image shifts and
// 2 zeta sqrt(K_N m_i m_j / (m_i + m_j)) bit for bit, after the first build,
// after later rebuilds and after a change of zeta; a sample of 2^28 grains
// would not fit the index: the limit is the one stated.
TEST(PairRecords, RecordsAreTheListsPairsAndTheirDamping) {
  SampleState s = random_overlapping(400, 18.5, 18.0, 7);
  System sys(s, soft_contact(), serial(0.1));
  auto check = [&](const char* when) {
    const PairList& pl = sys.pairs();
    std::size_t shifted = 0;
    for (std::uint32_t i = 0; i + 1 < pl.start.size(); ++i) {
      for (std::size_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
        const PairRecord& r = sys.pair_record(p);
        ASSERT_EQ(r.i, i) << when;
        ASSERT_EQ(record_j(r.js), pl.j[p]) << when;
        ASSERT_EQ(record_shift_x(r.js), pl.shift_x[p]) << when;
        ASSERT_EQ(record_shift_y(r.js), pl.shift_y[p]) << when;
        shifted += pl.shift_x[p] != 0 || pl.shift_y[p] != 0;
        const double mi = disk_mass(sys.grains().radius()[i]), mj = disk_mass(sys.grains().radius()[pl.j[p]]);
        const double c = 2.0 * sys.contact().zeta * std::sqrt(sys.contact().kn * mi * mj / (mi + mj));
        ASSERT_EQ(r.damp, c) << when;
      }
    }
    EXPECT_GT(shifted, 10u) << when;  // pairs across the periodic boundary are among them
  };
  sys.compute_forces();
  check("first build");
  sys.cell().velocity[1] = -0.02 * sys.cell().length[1];
  sys.run(3000);
  EXPECT_GT(sys.rebuilds(), 2u);
  check("after rebuilds");
  sys.set_zeta(0.3);
  check("after set_zeta");
  EXPECT_EQ(kMaxGrains, 268435456u);
}

}  // namespace
}  // namespace grains
