// `grains ensemble` launched by mpirun with two ranks on this machine: the
// ranks share the samples, rank 0 aggregates, and every sample is the
// `grains run` of its seed, byte for byte (label mpi).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>

#include "file_helpers.hpp"

namespace grains {
namespace {
namespace fs = std::filesystem;

using test::slurp;

int shell(const fs::path& root, const std::string& cmd) {
  const std::string full = "cd '" + root.string() + "' && " + cmd + " > /dev/null 2> stderr.txt";
  const int status = std::system(full.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(EnsembleMpi, TwoRanksShareTheSamplesAndRankZeroAggregates) {
  const fs::path root = fs::temp_directory_path() / ("grains_test_mpi_" + std::to_string(::getpid()));
  fs::remove_all(root);
  fs::create_directories(root);
  std::ofstream(root / "study.toml") << "[sample]\nn = 60\nseed = 5\n[[stage]]\nkind = \"sic\"\n"
                                        "dq = 0.05\nq_max = 0.4\n";
  const std::string grains = std::string("'") + GRAINS_BINARY + "'";
  // (root may run it in the CI's containers)
  const std::string mpirun = std::string("OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 '") +
                             GRAINS_MPIRUN + "' -np 2 --oversubscribe ";
  ASSERT_EQ(shell(root, mpirun + grains + " ensemble study.toml --samples 3 --jobs 1 --out mpi -q"), 0)
      << slurp(root / "stderr.txt");
  const std::string state = slurp(root / "mpi" / "ensemble.json");
  for (const char* id : {"\"id\": \"000\"", "\"id\": \"001\"", "\"id\": \"002\""}) {
    EXPECT_NE(state.find(id), std::string::npos) << state;
  }
  EXPECT_EQ(state.find("\"status\": \"pending\""), std::string::npos) << state;
  EXPECT_TRUE(fs::exists(root / "mpi" / "aggregate" / "stage1_sic.csv"));
  for (int k = 0; k < 3; ++k) {
    const std::string single = "single" + std::to_string(k);
    ASSERT_EQ(shell(root, grains + " run study.toml -q --out " + single + " --set integration.threads=1" +
                              " --set sample.seed=" + std::to_string(5 + k)),
              0);
    const fs::path a = root / single, b = root / "mpi" / "samples" / ("00" + std::to_string(k));
    for (const char* n : {"states.csv", "series.csv", "study.toml", "preparation.csv"}) {
      EXPECT_TRUE(slurp(a / n) == slurp(b / n)) << n << " of sample " << k;
    }
  }
  std::error_code ec;
  fs::remove_all(root, ec);
}

}  // namespace
}  // namespace grains
