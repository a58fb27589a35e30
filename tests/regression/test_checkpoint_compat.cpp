// Checkpoints written by an earlier release keep loading. tests/data/
// checkpoint_v1/ holds two runs of study.toml interrupted by grains 0.1.0
// (commit 92471aa, format version 1): in_prep inside the preparation (step
// 10000), in_stage inside the SIC stage (step 50000), each with its partial
// tables; expected/ holds the tables of the same study run through by that
// release. `grains resume` of a copy must finish the run with the same
// numbers. Since 0.2 the tables have more columns (erot, erot_rattlers,
// cell_rate) and e_c is the translational energy only (before: translation
// and rotation): the resumed tables carry the new header, the rows of the
// release nan in the new columns; every other column must be those bytes,
// and e_c of the rows written after the resume at most the release's. (If a
// change of the physics moves the results on purpose, the expected tables
// are remade with the new release and this note says so.)
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "common/test_helpers.hpp"
#include "io/checkpoint.hpp"

namespace grains {
namespace {

namespace fs = std::filesystem;

const fs::path kData = fs::path(GRAINS_SOURCE_DIR) / "tests" / "data" / "checkpoint_v1";

struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
};

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream in(line);
  std::string cell;
  while (std::getline(in, cell, ',')) out.push_back(cell);
  return out;
}

Table read_table(const fs::path& path) {
  std::stringstream in(test::slurp(path));
  Table t;
  std::string line;
  if (std::getline(in, line)) t.header = split(line);
  while (std::getline(in, line)) t.rows.push_back(split(line));
  return t;
}

std::size_t column(const Table& t, const std::string& name) {
  const auto it = std::find(t.header.begin(), t.header.end(), name);
  return it == t.header.end() ? std::string::npos : static_cast<std::size_t>(it - t.header.begin());
}

// Complete data rows of a partial table (0 where there is none).
std::size_t data_rows(const fs::path& partial) {
  if (!fs::exists(partial)) return 0;
  const std::string text = test::slurp(partial);
  const std::size_t lines = static_cast<std::size_t>(std::count(text.begin(), text.end(), '\n'));
  return lines > 0 ? lines - 1 : 0;
}

void resume_and_compare(const char* run) {
  test::TempDir dir("ckpt_v1");
  const fs::path copy = dir / run;
  fs::copy(kData / run, copy, fs::copy_options::recursive);
  const test::CommandResult r = test::run_grains(dir, std::string("resume ") + run + " --quiet --no-pictures");
  ASSERT_EQ(r.code, 0) << r.err;
  for (const char* table : {"preparation.csv", "series.csv", "states.csv", "creep.csv"}) {
    const Table expected = read_table(kData / "expected" / table);
    const Table got = read_table(copy / table);
    ASSERT_FALSE(expected.rows.empty()) << table;
    ASSERT_EQ(got.rows.size(), expected.rows.size()) << run << ": " << table;
    // Rows the release wrote before the interruption (a migrated .partial).
    const std::size_t before = data_rows(kData / run / (std::string(table) + ".partial"));
    for (const char* added : {"erot", "erot_rattlers", "cell_rate"}) {
      const bool has = std::count(got.header.begin(), got.header.end(), added) == 1;
      // creep.csv has its own columns; a table the release had finished stays as it was.
      if (std::string_view(table) == "creep.csv" || fs::exists(kData / run / table)) continue;
      EXPECT_TRUE(has) << table << " lacks " << added;
    }
    for (std::size_t c = 0; c < expected.header.size(); ++c) {
      const std::string& name = expected.header[c];
      const std::size_t gc = column(got, name);
      ASSERT_NE(gc, std::string::npos) << table << ": no column " << name;
      for (std::size_t r = 0; r < expected.rows.size(); ++r) {
        const std::string& want = expected.rows[r][c];
        const std::string& have = got.rows[r][gc];
        if (name == "ec" && r >= before) {
          EXPECT_LE(std::stod(have), std::stod(want)) << table << " row " << r;
        } else {
          EXPECT_EQ(have, want) << run << ": " << table << " row " << r << " column " << name;
        }
      }
    }
    for (std::size_t r = 0; r < before && column(got, "erot") != std::string::npos; ++r)
      EXPECT_EQ(got.rows[r][column(got, "erot")], "nan") << table << " row " << r;
    EXPECT_FALSE(fs::exists(copy / (std::string(table) + ".partial"))) << table;
  }
  EXPECT_FALSE(fs::exists(copy / "checkpoint.h5"));  // a finished run removes it
  EXPECT_TRUE(fs::exists(copy / "summary.json"));
}

TEST(CheckpointCompat, ResumesInsideTheStageWithTheReleaseBytes) { resume_and_compare("in_stage"); }

TEST(CheckpointCompat, ResumesInsideThePreparationWithTheReleaseBytes) { resume_and_compare("in_prep"); }

// The field table reads what the release wrote: the run's progress as saved.
TEST(CheckpointCompat, ReadsEveryFieldOfTheRelease) {
  const io::Checkpoint stage = io::read_checkpoint(kData / "in_stage" / "checkpoint.h5");
  EXPECT_EQ(stage.engine.steps, 50000u);
  EXPECT_EQ(stage.run.stage, 0u);
  EXPECT_TRUE(stage.run.have_ref);
  EXPECT_FALSE(stage.run.preparing);
  EXPECT_TRUE(stage.run.progress.started);
  EXPECT_GT(stage.run.progress.q_target, 0.0);
  EXPECT_EQ(stage.run.table_bytes.count("series.csv"), 1u);
  EXPECT_EQ(stage.run.table_bytes.at("states.csv"), fs::file_size(kData / "in_stage" / "states.csv.partial"));
  EXPECT_EQ(stage.engine.grains.size(), 120u);

  const io::Checkpoint prep = io::read_checkpoint(kData / "in_prep" / "checkpoint.h5");
  EXPECT_EQ(prep.engine.steps, 10000u);
  EXPECT_TRUE(prep.run.preparing);
  EXPECT_TRUE(prep.run.prep.started);
  EXPECT_EQ(prep.run.prep.steps, 10000u);
  EXPECT_EQ(prep.run.table_bytes.at("preparation.csv"),
            fs::file_size(kData / "in_prep" / "preparation.csv.partial"));
}

// Written and read by the same table: every field comes back.
TEST(CheckpointTable, RoundTripsEveryRunField) {
  io::Checkpoint c = io::read_checkpoint(kData / "in_stage" / "checkpoint.h5");
  io::RunProgress& r = c.run;
  r.stage = 3;
  r.q_prev = 0.25;
  r.states_written = 17;
  r.wall_seconds = 12.5;
  r.preparing = true;
  r.prep = {true, 123, true};
  r.progress.episode = 4;
  r.progress.hold[1] = 1.7;
  r.progress.eps_state[2] = -3e-4;
  r.progress.range_end = "a singular matrix";
  r.progress.last_deps2 = 2e-5;
  r.progress.no_equilibrium = true;
  r.progress.type1_ok = true;
  r.progress.type1_next[1] = 3e-6;
  r.progress.eps_I[2] = -1e-5;
  r.progress.eps_II[0] = 2e-4;
  r.progress.recent_deps2 = {1e-7, 2e-7, 1.5e-7};
  r.stage_steps = {10, 20};
  r.stage_final = {1.0, 2.0, 3.0};
  r.table_bytes["perturb.csv"] = 99;
  test::TempDir dir("ckpt_table");
  io::write_checkpoint(dir / "c.h5", c);
  const io::Checkpoint back = io::read_checkpoint(dir / "c.h5");
  EXPECT_TRUE(back.run == c.run);
  EXPECT_EQ(back.engine.grains.sx(), c.engine.grains.sx());
  EXPECT_EQ(back.engine.grains.id, c.engine.grains.id);
  EXPECT_EQ(back.engine.pairs.ft, c.engine.pairs.ft);
  EXPECT_EQ(back.engine.cell.length[1], c.engine.cell.length[1]);
  EXPECT_EQ(back.engine.cell.control[0], c.engine.cell.control[0]);
  EXPECT_EQ(back.engine.mid_length[1], c.engine.mid_length[1]);
}

}  // namespace
}  // namespace grains
