// The [sweep] table of a study; see sweep.hpp.
#include "io/sweep.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <sstream>
#include <utility>

#include <toml++/toml.h>

#include "io/config.hpp"

namespace grains::io {
namespace {

// A value as a --set value: TOML text.
std::string toml_value(const toml::node& n, const std::string& where) {
  if (const auto* v = n.as_integer()) return std::to_string(v->get());
  if (const auto* v = n.as_floating_point()) return fmt::format("{}", v->get());
  if (const auto* v = n.as_boolean()) return v->get() ? "true" : "false";
  if (const auto* v = n.as_string()) {
    std::string out = "\"";
    for (char c : v->get()) {
      if (c == '"' || c == '\\') out += '\\';
      out += c;
    }
    return out + "\"";
  }
  throw ConfigError(fmt::format("{}: each value must be a number, a boolean or a string", where));
}

// The table's entries in the file's order (toml++ keeps a table's keys sorted).
std::vector<std::pair<std::string, const toml::node*>> in_file_order(const toml::table& t) {
  std::vector<std::pair<std::string, const toml::node*>> entries;
  for (const auto& [key, value] : t) entries.emplace_back(std::string(key.str()), &value);
  std::stable_sort(entries.begin(), entries.end(), [](const auto& a, const auto& b) {
    return a.second->source().begin.line < b.second->source().begin.line;
  });
  return entries;
}

Sweep read_sweep(const toml::table& t) {
  Sweep sw;
  for (const auto& [k, node] : in_file_order(t)) {
    const std::string where = fmt::format("sweep.\"{}\"", k);
    const toml::array* a = node->as_array();
    if (!a || a->empty()) throw ConfigError(where + ": must be a non-empty list of values");
    if (k.find('.') == std::string::npos) {
      throw ConfigError(where + ": the key must be section.key or stage.K.key");
    }
    std::vector<std::string> vals;
    for (const toml::node& v : *a) vals.push_back(toml_value(v, where));
    sw.keys.push_back(k);
    sw.values.push_back(std::move(vals));
  }
  return sw;
}

}  // namespace

std::size_t Sweep::points() const {
  std::size_t n = 1;
  for (const auto& v : values) n *= v.size();
  return n;
}

std::vector<std::string> Sweep::overrides(std::size_t p) const {
  std::vector<std::string> out(keys.size());
  for (std::size_t k = keys.size(); k-- > 0;) {
    out[k] = keys[k] + "=" + values[k][p % values[k].size()];
    p /= values[k].size();
  }
  return out;
}

SweptStudy split_sweep(std::string_view toml_text, std::string_view source_name) {
  SweptStudy out;
  toml::table doc;
  try {
    doc = toml::parse(toml_text, source_name);
  } catch (const toml::parse_error& e) {
    throw ConfigError(fmt::format("{}: {}", source_name, e.description()));
  }
  const toml::node* node = doc.get("sweep");
  if (!node) {
    out.study = std::string(toml_text);
    return out;
  }
  const toml::table* t = node->as_table();
  if (!t) throw ConfigError("sweep must be a table: [sweep] with \"section.key\" = [values]");
  out.sweep = read_sweep(*t);
  doc.erase("sweep");
  std::ostringstream os;
  os << doc << "\n";
  out.study = os.str();
  return out;
}

}  // namespace grains::io
