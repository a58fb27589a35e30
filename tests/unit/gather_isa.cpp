// core/gather.hpp built for one instruction set (tests/CMakeLists.txt builds
// this file three times: baseline x86-64, AVX2, AVX-512), so that every path
// is tested on a machine that has it, whatever the engine was built for.
#include "grains/core/gather.hpp"

namespace grains::test {
void GRAINS_GATHER_NAME(const double* records, const std::uint32_t* idx, std::size_t m, double* out,
                        std::size_t stride) {
  gather_records8(records, idx, m, out, stride);
}
}  // namespace grains::test
