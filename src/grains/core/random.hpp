// Seeded, platform-independent random numbers.
// std::mt19937_64 is fully specified by the standard; the conversion to double
// is done here (53 high bits) because std::uniform_real_distribution is not.
#pragma once
#include <cstdint>
#include <random>

namespace grains {

class Random {
 public:
  explicit Random(std::uint64_t seed) : engine_(seed) {}
  // Uniform on [0, 1).
  double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  std::uint64_t bits() { return engine_(); }

 private:
  std::mt19937_64 engine_;
};

}  // namespace grains
