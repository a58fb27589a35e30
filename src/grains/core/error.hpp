// Errors of the physics library.
// ParameterError: a user-facing input is out of range (thrown at setup only).
// GRAINS_ASSERT: internal invariant, compiled out unless GRAINS_HEAVY_CHECKS or
// a debug build; hot loops never throw, they raise StepStatus flags instead.
#pragma once
#include <sstream>
#include <stdexcept>
#include <string>

namespace grains {

class ParameterError : public std::invalid_argument {
 public:
  explicit ParameterError(const std::string& what) : std::invalid_argument(what) {}
};

// Raised by drivers when a run cannot continue (instability, no equilibrium).
class SimulationError : public std::runtime_error {
 public:
  explicit SimulationError(const std::string& what) : std::runtime_error(what) {}
};

// Throws ParameterError "key = value: must be RANGE" unless ok.
template <class T>
void require(bool ok, const std::string& key, const T& value, const std::string& range) {
  if (!ok) {
    std::ostringstream s;
    s.precision(17);
    s << key << " = " << value << ": must be " << range;
    throw ParameterError(s.str());
  }
}

}  // namespace grains

#if defined(GRAINS_HEAVY_CHECKS) || !defined(NDEBUG)
#include <cstdio>
#include <cstdlib>
#define GRAINS_ASSERT(cond)                                                            \
  do {                                                                                 \
    if (!(cond)) {                                                                     \
      std::fprintf(stderr, "grains: internal error: %s (%s:%d)\n", #cond, __FILE__, __LINE__); \
      std::abort();                                                                    \
    }                                                                                  \
  } while (0)
#else
#define GRAINS_ASSERT(cond) ((void)0)
#endif
