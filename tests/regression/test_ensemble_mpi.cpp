// `grains ensemble` launched by mpirun with two ranks on this machine: the
// ranks share the samples, rank 0 aggregates, and every sample is the
// `grains run` of its seed, byte for byte (label mpi).
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "common/test_helpers.hpp"

namespace grains {
namespace {
namespace fs = std::filesystem;

using test::slurp;

TEST(EnsembleMpi, TwoRanksShareTheSamplesAndRankZeroAggregates) {
  const test::TempDir tmp("mpi");
  const fs::path root = tmp.path();
  test::write_file(root / "study.toml",
                   "[sample]\nn = 60\nseed = 5\n[[stage]]\nkind = \"sic\"\ndq = 0.05\nq_max = 0.4\n");
  const std::string grains = test::shell_quote(GRAINS_BINARY);
  // (root may run it in the CI's containers)
  const std::string mpirun = std::string("OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 '") +
                             GRAINS_MPIRUN + "' -np 2 --oversubscribe ";
  const test::CommandResult ens =
      test::run_command(mpirun + grains + " ensemble study.toml --samples 3 --jobs 1 --out mpi -q", root);
  ASSERT_EQ(ens.code, 0) << ens.err;
  const std::string state = slurp(root / "mpi" / "ensemble.json");
  for (const char* id : {"\"id\": \"000\"", "\"id\": \"001\"", "\"id\": \"002\""}) {
    EXPECT_NE(state.find(id), std::string::npos) << state;
  }
  EXPECT_EQ(state.find("\"status\": \"pending\""), std::string::npos) << state;
  EXPECT_TRUE(fs::exists(root / "mpi" / "aggregate" / "stage1_sic.csv"));
  for (int k = 0; k < 3; ++k) {
    const std::string single = "single" + std::to_string(k);
    ASSERT_EQ(test::run_command(grains + " run study.toml -q --out " + single +
                                    " --set integration.threads=1 --set sample.seed=" + std::to_string(5 + k),
                                root)
                  .code,
              0);
    const fs::path a = root / single, b = root / "mpi" / "samples" / ("00" + std::to_string(k));
    for (const char* n : {"states.csv", "series.csv", "study.toml", "preparation.csv"}) {
      EXPECT_TRUE(slurp(a / n) == slurp(b / n)) << n << " of sample " << k;
    }
  }
}

}  // namespace
}  // namespace grains
