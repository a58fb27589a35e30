// The [sweep] table of an ensemble's study (docs/ensembles.md): study keys,
// quoted as in --set ("section.key" or "stage.K.key"), each with a list of
// values; the ensemble runs the product of the lists.
#pragma once
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace grains::io {

struct Sweep {
  std::vector<std::string> keys;                 // in the file's order
  std::vector<std::vector<std::string>> values;  // per key, as --set values (TOML text)
  bool empty() const { return keys.empty(); }
  // The number of points: the product of the lists' lengths (1 without keys).
  std::size_t points() const;
  // The --set overrides "key=value" of point p (the last key varies fastest).
  std::vector<std::string> overrides(std::size_t p) const;
};

struct SweptStudy {
  Sweep sweep;  // empty without a [sweep] table
  // The study without its [sweep] table, as TOML written by toml++ (with one
  // the table had; without one the text as given).
  std::string study;
};

// Splits a study's TOML text into its sweep and the study without it.
// Throws ConfigError: the text is not TOML ("source_name: what"), sweep is not
// a table, a value is not a non-empty list of numbers, booleans or strings, a
// key has no dot. The keys and values themselves are checked by parsing the
// study with each point's overrides (parse_study).
SweptStudy split_sweep(std::string_view toml_text, std::string_view source_name = "study");

}  // namespace grains::io
