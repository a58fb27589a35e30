// Allowed ranges of parameters and the names of enumerated choices: each is
// defined once, beside its parameter in the library's structs, and read by
// their validate() and by the study file's key table (io/config.cpp), which
// therefore cannot disagree on a range or a default.
#pragma once
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>

#include "grains/core/error.hpp"

namespace grains {

struct Bound {
  double value;
  bool open;
};

// An interval of reals; NaN is in none.
struct RealRange {
  Bound lo, hi;
  constexpr bool contains(double v) const {
    const bool lo_ok = lo.open ? v > lo.value : v >= lo.value;
    const bool hi_ok = hi.open ? v < hi.value : v <= hi.value;
    return lo_ok && hi_ok;
  }
  // "[0, 100]", "(0, 1e+06]" (%g keeps bounds short).
  std::string text() const {
    char buf[96];
    std::snprintf(buf, sizeof buf, "%c%g, %g%c", lo.open ? '(' : '[', lo.value, hi.value,
                  hi.open ? ')' : ']');
    return buf;
  }
  // "in [0, 100]"
  std::string requirement() const { return "in " + text(); }
};

constexpr RealRange closed(double lo, double hi) { return {{lo, false}, {hi, false}}; }
constexpr RealRange open(double lo, double hi) { return {{lo, true}, {hi, true}}; }
constexpr RealRange open_closed(double lo, double hi) { return {{lo, true}, {hi, false}}; }

// A closed interval of integers; hi = the largest int64 means "no upper bound".
struct IntRange {
  std::int64_t lo, hi;
  static constexpr std::int64_t kNoLimit = std::numeric_limits<std::int64_t>::max();
  constexpr bool contains(std::int64_t v) const { return v >= lo && v <= hi; }
  std::string text() const {
    char buf[64];
    if (hi == kNoLimit) {
      std::snprintf(buf, sizeof buf, ">= %lld", static_cast<long long>(lo));
    } else {
      std::snprintf(buf, sizeof buf, "[%lld, %lld]", static_cast<long long>(lo), static_cast<long long>(hi));
    }
    return buf;
  }
  std::string requirement() const { return hi == kNoLimit ? text() : "in " + text(); }
};

constexpr IntRange at_least(std::int64_t lo) { return {lo, IntRange::kNoLimit}; }

// Throws ParameterError "key = value: must be in [lo, hi]" unless value is in range.
inline void check_range(const RealRange& r, double value, const std::string& key) {
  require(r.contains(value), key, value, r.requirement());
}
template <class I>
void check_range(const IntRange& r, I value, const std::string& key) {
  // Unsigned values beyond int64 are out of every range.
  const bool fits = !(std::is_unsigned_v<I> && value > static_cast<I>(IntRange::kNoLimit));
  require(fits && r.contains(static_cast<std::int64_t>(value)), key, value, r.requirement());
}

// The names of an enumeration, in the order they are documented:
// specialise EnumNames<E> with `static constexpr std::array<std::pair<E,
// std::string_view>, N> values`. to_name and parse_name use that one table.
template <class E>
struct EnumNames;

template <class E>
constexpr std::string_view to_name(E e) {
  for (const auto& [value, name] : EnumNames<E>::values) {
    if (value == e) return name;
  }
  return "?";
}

// "one of \"a\", \"b\""
template <class E>
std::string choices_text() {
  std::string out = "one of ";
  bool first = true;
  for (const auto& [value, name] : EnumNames<E>::values) {
    out += (first ? "\"" : ", \"") + std::string(name) + "\"";
    first = false;
  }
  return out;
}

// Throws ParameterError `key = "text": must be one of ...` for an unknown name.
template <class E>
E parse_name(std::string_view text, const std::string& key) {
  for (const auto& [value, name] : EnumNames<E>::values) {
    if (name == text) return value;
  }
  throw ParameterError(key + " = \"" + std::string(text) + "\": must be " + choices_text<E>());
}

}  // namespace grains
