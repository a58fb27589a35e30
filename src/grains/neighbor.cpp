// Verlet list of the periodic deformable cell: O(N) binning in fractional
// coordinates, half list (i < j) in CSR form, and the transfer of tangential
// histories across rebuilds and re-sorts.
//
// Bins have a side of at least the cutoff 2 R_max + skin in real units at the
// build, so a pair within the cutoff lies in adjacent bins; with at least 3 bins
// per axis the 3x3 neighbourhood holds distinct bins and the periodic image of
// every pair is unique. Smaller cells fall back to the all-pairs minimum image
// search. The rebuild criterion (System::needs_rebuild) accounts for the
// largest fluctuating displacement since the build (bounded by the sum over
// steps of dt max|u|) and for the affine contraction of the cell.
#include <algorithm>
#include <cmath>
#include <type_traits>

#include "grains/core/error.hpp"
#include "grains/system.hpp"

namespace grains {

namespace {
// v[k] = v[order[k]] through tmp: a vector takes tmp's storage; a quantity of
// the hot records is copied back (a whole copy of the records would cost 64
// bytes a grain at the peak).
template <class V, class T>
void permute(V& v, const std::vector<std::uint32_t>& order, T& tmp) {
  tmp.resize(v.size());
  for (std::size_t k = 0; k < order.size(); ++k) tmp[k] = v[order[k]];
  if constexpr (is_hot_field<V>) {
    for (std::size_t k = 0; k < order.size(); ++k) v[k] = tmp[k];
  } else {
    v.swap(tmp);
  }
}

// Row-major bin of a wrapped fractional position.
inline std::uint32_t bin_index(double s, int nb) {
  int b = static_cast<int>(s * nb);
  return static_cast<std::uint32_t>(std::clamp(b, 0, nb - 1));
}
}  // namespace

void System::sort_grains(const std::vector<std::uint32_t>& order) {
  // Every per-grain array (derived ones too: they stay valid).
  g_.for_each_array([&](const GrainArrayInfo&, auto& v) {
    if (v.size() != order.size()) return;  // (wall histories: empty without walls)
    if constexpr (is_hot_field<std::decay_t<decltype(v)>> ||
                  std::is_same_v<std::decay_t<decltype(v)>, StaggeredVector<double>>) {
      permute(v, order, sort_tmp_);
    } else {
      permute(v, order, sort_itmp_);
    }
  });
  std::vector<std::uint32_t>& inv = sort_inv_;
  inv.resize(order.size());
  for (std::size_t k = 0; k < order.size(); ++k) inv[order[k]] = static_cast<std::uint32_t>(k);
  for (auto& c : carry_) {
    std::uint32_t a = inv[c.i], b = inv[c.j];
    if (a > b) std::swap(a, b);
    c.i = a;
    c.j = b;
  }
  std::sort(carry_.begin(), carry_.end(), by_pair);
}

std::vector<System::MemoryUse> System::memory_use() const {
  std::vector<MemoryUse> out;
  auto add = [&](std::string name, const auto& v) {
    out.push_back({std::move(name), v.capacity() * sizeof(v[0])});
  };
  g_.for_each_storage([&](const GrainArrayInfo& a, const auto& v) { add(a.name, v); });
  pairs_.for_each_array([&](const GrainArrayInfo& a, const auto& v) { add(std::string("pairs.") + a.name, v); });
  add("pairs.record", pair_rec_);
  add("rebuild.carry", carry_);
  add("rebuild.candidates", candidates_);
  add("rebuild.bin_of", bin_of_);
  add("rebuild.bin_start", bin_start_);
  add("rebuild.bin_members", bin_members_);
  add("rebuild.row_buf", row_buf_);
  add("sort.order", sort_order_);
  add("sort.inverse", sort_inv_);
  add("sort.tmp_index", sort_itmp_);
  add("sort.tmp", sort_tmp_);
  std::size_t dom = 0;
  for (const auto* v : {&domains_.grain, &domains_.block, &domains_.cross, &domains_.in_start,
                        &domains_.in_grain, &domains_.in_slot}) {
    dom += v->capacity() * sizeof(std::uint32_t);
  }
  dom += domains_.cross_force.capacity() * sizeof(double);
  out.push_back({"domains", dom});
  std::size_t blocks = (block_stress_.capacity() + block_umax_.capacity() + block_kinetic_.capacity() +
                        block_wall_.capacity()) * sizeof(double) +
                       (block_flags_.capacity() + block_wall_flags_.capacity() + wall_cand_.capacity() +
                        wall_cand_start_.capacity()) * sizeof(std::uint32_t);
  out.push_back({"blocks", blocks});
  return out;
}

#if defined(GRAINS_HEAVY_CHECKS)
// Heavy validation mode: every pair closer than R_i + R_j + skin (minimum image,
// all pairs) must be in the list. O(N^2): for tests and debugging only.
void System::check_list_against_brute_force() const {
  const std::size_t n = g_.size();
  std::size_t expected = 0;
  for (std::uint32_t i = 0; i < n; ++i) {
    for (std::uint32_t j = i + 1; j < n; ++j) {
      double dx = g_.sx()[j] - g_.sx()[i], dy = g_.sy()[j] - g_.sy()[i];
      dy -= std::round(dy);
      dx = cell_.length[0] * dx + cell_.tilt * dy;  // the nearest image (|T| <= L_1 / 2)
      dx -= cell_.length[0] * std::round(dx / cell_.length[0]);
      dy = cell_.length[1] * dy;
      const double c = g_.radius()[i] + g_.radius()[j] + integ_.skin;
      if (dx * dx + dy * dy >= c * c) continue;
      ++expected;
      bool found = false;
      for (std::uint32_t p = pairs_.start[i]; p < pairs_.start[i + 1]; ++p) found |= pairs_.j[p] == j;
      GRAINS_ASSERT(found);
    }
  }
  GRAINS_ASSERT(expected <= pairs_.size());
}
#endif

// Bins in fractional coordinates of the cell (l0, l1, tilt): a bin's width
// across the lines of constant s_x (parallel to a_2 = (T, L_2)) is L_1 L_2 /
// |a_2| / nbx, across those of constant s_y L_2 / nby; each at least the
// cutoff, so that every pair within it lies in neighbouring bins (L_1 for the
// rectangle). Of the configuration alone: a restored state finds the bins of
// its last build from its build cell (build_domains).
System::BinGrid System::bin_grid(double l0, double l1, double tilt) const {
  const double cut = 2.0 * rmax_ + integ_.skin;
  const double w0 = tilt == 0.0 ? l0 : l0 * l1 / std::hypot(tilt, l1);
  BinGrid b;
  b.too_small = w0 < 2.0 * cut || l1 < 2.0 * cut;
  b.nbx = static_cast<int>(w0 / cut);
  b.nby = static_cast<int>(l1 / cut);
  // A dilute gas needs no more bins than a few per grain.
  while (static_cast<std::size_t>(b.nbx) * b.nby > 4 * g_.size() + 64) {
    b.nbx = std::max(3, b.nbx / 2);
    b.nby = std::max(3, b.nby / 2);
    if (b.nbx == 3 && b.nby == 3) break;
  }
  return b;
}

void System::rebuild_neighbors() {
  const std::size_t n = g_.size();
  PairList& pl = pairs_;
  if (pl.start.size() == n + 1) {
    // The loaded histories, held only during the rebuild (16 bytes per
    // contact: 27 B/disk of a dense packing that no step needs).
    carry_.clear();
    carry_.reserve(static_cast<std::size_t>(
        std::count_if(pl.ft.begin(), pl.ft.end(), [](double f) { return f != 0.0; })));
    for (std::uint32_t i = 0; i < n; ++i) {
      for (std::uint32_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
        if (pl.ft[p] != 0.0) carry_.push_back({i, pl.j[p], pl.ft[p]});
      }
    }
  }
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(g_.sx()[k]) || !std::isfinite(g_.sy()[k])) {
      flags_ |= kFlagNonFinite;  // the driver stops the run; keep the binning defined
      g_.sx()[k] = g_.sy()[k] = 0.0;
    }
    g_.sx()[k] -= std::floor(g_.sx()[k]);
    g_.sy()[k] -= std::floor(g_.sy()[k]);
    if (g_.sx()[k] >= 1.0) g_.sx()[k] = 0.0;  // -tiny - floor(-tiny) rounds to 1
    if (g_.sy()[k] >= 1.0) g_.sy()[k] = 0.0;
  }

  const double l0 = cell_.length[0], l1 = cell_.length[1], tilt = cell_.tilt;
  const double skin = integ_.skin;
  const BinGrid grid = bin_grid(l0, l1, tilt);
  if (grid.too_small) flags_ |= kFlagCellTooSmall;
  const int nbx = grid.nbx, nby = grid.nby;
  const bool binned = grid.binned();

  if (binned) {
    const std::size_t nbins = static_cast<std::size_t>(nbx) * nby;
    bin_of_.resize(n);
    for (std::size_t k = 0; k < n; ++k) {
      bin_of_[k] = bin_index(g_.sy()[k], nby) * nbx + bin_index(g_.sx()[k], nbx);
    }
    // Spatial re-sort for cache locality, every sort_every rebuilds.
    if (integ_.sort_every > 0 && rebuilds_ % static_cast<std::uint64_t>(integ_.sort_every) == 0) {
      bin_start_.assign(nbins + 1, 0);
      for (std::size_t k = 0; k < n; ++k) ++bin_start_[bin_of_[k] + 1];
      for (std::size_t b = 0; b < nbins; ++b) bin_start_[b + 1] += bin_start_[b];
      std::vector<std::uint32_t>& order = sort_order_;
      order.resize(n);
      row_buf_.assign(bin_start_.begin(), bin_start_.end() - 1);
      for (std::size_t k = 0; k < n; ++k) order[row_buf_[bin_of_[k]]++] = static_cast<std::uint32_t>(k);
      sort_grains(order);
      for (std::size_t k = 0; k < n; ++k) {
        bin_of_[k] = bin_index(g_.sy()[k], nby) * nbx + bin_index(g_.sx()[k], nbx);
      }
      // The sort's buffers (20 B/disk) are given back: a sort comes once
      // every sort_every rebuilds, their memory would be held between.
      std::vector<std::uint32_t>().swap(sort_order_);
      std::vector<std::uint32_t>().swap(sort_inv_);
      StaggeredVector<std::uint32_t>().swap(sort_itmp_);
      StaggeredVector<double>().swap(sort_tmp_);
    }
    // Counting sort into bins; members of a bin in ascending index order.
    bin_start_.assign(nbins + 1, 0);
    for (std::size_t k = 0; k < n; ++k) ++bin_start_[bin_of_[k] + 1];
    for (std::size_t b = 0; b < nbins; ++b) bin_start_[b + 1] += bin_start_[b];
    bin_members_.resize(n);
    row_buf_.assign(bin_start_.begin(), bin_start_.end() - 1);
    for (std::size_t k = 0; k < n; ++k) bin_members_[row_buf_[bin_of_[k]]++] = static_cast<std::uint32_t>(k);
  }

  pl.start.resize(n + 1);
  pl.i.clear();
  pl.j.clear();
  pl.shift_x.clear();
  pl.shift_y.clear();
  pl.start[0] = 0;
  std::vector<Candidate>& row = candidates_;
  for (std::uint32_t i = 0; i < n; ++i) {
    row.clear();
    const double sxi = g_.sx()[i], syi = g_.sy()[i], ri = g_.radius()[i];
    auto consider = [&](std::uint32_t j, std::int8_t shx, std::int8_t shy) {
      const double dsy = g_.sy()[j] + shy - syi;
      const double rx = l0 * (g_.sx()[j] + shx - sxi) + tilt * dsy, ry = l1 * dsy;
      const double c = ri + g_.radius()[j] + skin;
      if (rx * rx + ry * ry < c * c) row.push_back({j, shx, shy});
    };
    if (binned) {
      const int bx = static_cast<int>(bin_of_[i] % nbx), by = static_cast<int>(bin_of_[i] / nbx);
      for (int dy = -1; dy <= 1; ++dy) {
        int cy = by + dy;
        std::int8_t shy = 0;
        if (cy < 0) { cy += nby; shy = -1; }
        if (cy >= nby) { cy -= nby; shy = 1; }
        for (int dx = -1; dx <= 1; ++dx) {
          int cx = bx + dx;
          std::int8_t shx = 0;
          if (cx < 0) { cx += nbx; shx = -1; }
          if (cx >= nbx) { cx -= nbx; shx = 1; }
          const std::size_t b = static_cast<std::size_t>(cy) * nbx + cx;
          for (std::uint32_t m = bin_start_[b]; m < bin_start_[b + 1]; ++m) {
            const std::uint32_t j = bin_members_[m];
            if (j > i) consider(j, shx, shy);
          }
        }
      }
      std::sort(row.begin(), row.end(),
                [](const Candidate& a, const Candidate& b) { return a.j < b.j; });
    } else {
      for (std::uint32_t j = i + 1; j < n; ++j) {
        const double dy = g_.sy()[j] - syi;
        const std::int8_t shy = dy > 0.5 ? -1 : (dy < -0.5 ? 1 : 0);
        // The nearest image along x of that row (s_x shifted by the tilt's share).
        const double dx = g_.sx()[j] - sxi + tilt * (dy + shy) / l0;
        const std::int8_t shx = dx > 0.5 ? -1 : (dx < -0.5 ? 1 : 0);
        consider(j, shx, shy);
      }
    }
    for (const Candidate& c : row) {
      pl.i.push_back(i);
      pl.j.push_back(c.j);
      pl.shift_x.push_back(c.sx);
      pl.shift_y.push_back(c.sy);
    }
    pl.start[i + 1] = static_cast<std::uint32_t>(pl.j.size());
  }

  const std::size_t np = pl.j.size();
  // The list grew by doubling: give back what a list of this size does not
  // need (once; a list that stays about this size keeps its capacity).
  if (pl.j.capacity() > np + np / 8 + 1024) {
    pl.i.shrink_to_fit();
    pl.j.shrink_to_fit();
    pl.shift_x.shrink_to_fit();
    pl.shift_y.shrink_to_fit();
  }
  pl.ft.assign(np, 0.0);
  pl.sliding.assign(np, 0);
  // Merge the carried histories (both sequences sorted by (i, j)).
  std::size_t c = 0, matched = 0;
  for (std::uint32_t i = 0; i < n && c < carry_.size(); ++i) {
    for (std::uint32_t p = pl.start[i]; p < pl.start[i + 1] && c < carry_.size(); ++p) {
      while (c < carry_.size() && (carry_[c].i < i || (carry_[c].i == i && carry_[c].j < pl.j[p]))) ++c;
      if (c < carry_.size() && carry_[c].i == i && carry_[c].j == pl.j[p]) {
        pl.ft[p] = carry_[c++].ft;
        ++matched;
      }
    }
  }
  // A history can only be lost if its pair left the list while still loaded.
  GRAINS_ASSERT(matched == carry_.size());
  (void)matched;
  std::vector<Carry>().swap(carry_);
#if defined(GRAINS_HEAVY_CHECKS)
  check_list_against_brute_force();
#endif
  build_length_[0] = l0;  // (before the domains, which take the bins of this build)
  build_length_[1] = l1;
  build_tilt_ = tilt;
  derive_pair_data();
  max_disp_ = 0.0;
  drift_bound_[0] = drift_bound_[1] = 0.0;
  force_rebuild_ = false;
  ++rebuilds_;
  if (cell_.walls) scan_wall_candidates();
}

void System::derive_pair_data() {
  const std::size_t n = g_.size();
  set_pair_records();
  build_domains();
  const std::size_t nrb = (n + kRowBlock - 1) / kRowBlock;
  block_kinetic_.assign(4 * nrb, 0.0);
  block_wall_.assign(4 * nrb, 0.0);
  block_wall_flags_.assign(nrb, 0u);
  block_umax_.assign(domains_.count(), 0.0);  // per domain
}

// The pair loop's record of every listed pair (PairRecord): its i, its j
// with the image shifts, and its damping coefficient 2 zeta sqrt(K_N m_i m_j
// / (m_i + m_j)) (docs/model.md §3).
void System::set_pair_records() {
  const PairList& pl = pairs_;
  pair_rec_.resize(pl.size());
  for (std::uint32_t i = 0; i + 1 < pl.start.size(); ++i) {
    for (std::uint32_t p = pl.start[i]; p < pl.start[i + 1]; ++p) {
      const double mi = disk_mass(g_.radius()[i]), mj = disk_mass(g_.radius()[pl.j[p]]);
      pair_rec_[p] = {2.0 * contact_.zeta * std::sqrt(contact_.kn * mi * mj / (mi + mj)), i,
                      pack_pair_j(pl.j[p], pl.shift_x[p], pl.shift_y[p])};
    }
  }
}

// Force-stage domains (system.cpp, evaluate_forces): contiguous grain ranges,
// boundaries on multiples of kRowBlock, about equal numbers of pairs. Depends on
// the configuration only, never on the number of threads.
void System::build_domains() {
  const std::size_t n = g_.size();
  const PairList& pl = pairs_;
  const std::size_t np = pl.size();
  std::size_t nd = 1;
  const std::size_t per = static_cast<std::size_t>(integ_.domain_grains);
  while (nd < kMaxDomains && 2 * nd * per <= n) nd *= 2;
  // Beyond kMinRowDomains domains, each spans at least kDomainRows rows of
  // bins: a domain shorter than that sends most of its pairs to the next one
  // (cross forces, stored and added in a second pass): 256 domains of 350
  // grains at 89,600 disks sent 45% of the pairs across (docs/performance.md,
  // "Domains of whole rows").
  const BinGrid grid = bin_grid(build_length_[0], build_length_[1], build_tilt_);
  const std::size_t rows = grid.binned() ? static_cast<std::size_t>(grid.nby) : 0;
  while (rows > 0 && nd > kMinRowDomains && nd * kDomainRows > rows) nd /= 2;
  Domains& dm = domains_;
  dm.grain.assign(nd + 1, 0);
  dm.grain[nd] = static_cast<std::uint32_t>(n);
  for (std::size_t d = 1; d < nd; ++d) {
    const std::size_t target = np * d / nd;
    std::size_t g = static_cast<std::size_t>(
        std::lower_bound(pl.start.begin(), pl.start.end(), target) - pl.start.begin());
    g = (g + kRowBlock / 2) / kRowBlock * kRowBlock;
    g = std::clamp<std::size_t>(g, dm.grain[d - 1], n);
    dm.grain[d] = static_cast<std::uint32_t>(g);
  }
  // Stress blocks and cross slots of each domain's rows.
  dm.block.assign(nd + 1, 0);
  dm.cross.assign(nd + 1, 0);
  dm.in_start.assign(nd + 1, 0);
  auto domain_of = [&](std::uint32_t k) {
    return static_cast<std::size_t>(std::upper_bound(dm.grain.begin(), dm.grain.end(), k) -
                                    dm.grain.begin()) - 1;
  };
  for (std::size_t d = 0; d < nd; ++d) {
    const std::size_t p0 = pl.start[dm.grain[d]], p1 = pl.start[dm.grain[d + 1]];
    dm.block[d + 1] = dm.block[d] + static_cast<std::uint32_t>((p1 - p0 + kPairBlock - 1) / kPairBlock);
    std::uint32_t crossing = 0;
    for (std::size_t p = p0; p < p1; ++p) {
      if (pl.j[p] >= dm.grain[d + 1]) {
        ++crossing;
        ++dm.in_start[domain_of(pl.j[p]) + 1];
      }
    }
    dm.cross[d + 1] = dm.cross[d] + crossing;
  }
  for (std::size_t d = 0; d < nd; ++d) dm.in_start[d + 1] += dm.in_start[d];
  dm.in_grain.resize(dm.in_start[nd]);
  dm.in_slot.resize(dm.in_start[nd]);
  row_buf_.assign(dm.in_start.begin(), dm.in_start.end() - 1);
  std::uint32_t slot = 0;
  for (std::size_t d = 0; d < nd; ++d) {  // slots in pair order: as the force loop fills them
    const std::size_t p0 = pl.start[dm.grain[d]], p1 = pl.start[dm.grain[d + 1]];
    for (std::size_t p = p0; p < p1; ++p) {
      if (pl.j[p] < dm.grain[d + 1]) continue;
      const std::size_t e = domain_of(pl.j[p]);
      dm.in_grain[row_buf_[e]] = pl.j[p];
      dm.in_slot[row_buf_[e]++] = slot++;
    }
  }
  dm.cross_force.assign(3 * static_cast<std::size_t>(dm.cross[nd]), 0.0);
  block_stress_.resize(3 * static_cast<std::size_t>(dm.block[nd]));
  block_flags_.resize(dm.block[nd]);
}

}  // namespace grains
