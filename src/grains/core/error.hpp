// Errors of the physics library.
// ParameterError: a user-facing input is out of range (thrown at setup only).
// GRAINS_ASSERT: internal invariant, compiled out unless GRAINS_HEAVY_CHECKS or
// a debug build; hot loops never throw, they raise StepFlag flags (system.hpp) instead.
#pragma once
#include <charconv>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>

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
// A value as the user wrote it: shortest round-trip digits for doubles (0.6, not
// 0.59999999999999998).
template <class T>
std::string format_value(const T& value) {
  if constexpr (std::is_floating_point_v<T>) {
    char buf[64];
    const auto res = std::to_chars(buf, buf + sizeof buf, value);
    return std::string(buf, res.ptr);
  } else {
    std::ostringstream s;
    s << value;
    return s.str();
  }
}

template <class T>
void require(bool ok, const std::string& key, const T& value, const std::string& range) {
  if (!ok) throw ParameterError(key + " = " + format_value(value) + ": must be " + range);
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
