// Output files of a run: the I/O error type, atomic whole-file writes, a CSV
// writer for time series and a small JSON object writer for summaries.
// Formats are described in docs/file-formats.md.
#pragma once
#include <concepts>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <initializer_list>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

namespace grains::io {

// A file could not be read or written. The message names the path and the
// reason (strerror, HDF5 reason, or the line and what is wrong with it).
class IoError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// "<path>.tmp-<pid>": the temporary file beside path that an atomic write fills
// before renaming it onto path (same directory, so the rename is atomic).
std::filesystem::path temporary_path(const std::filesystem::path& path);

// Flushes tmp to disk and renames it onto path. On failure removes tmp and
// throws IoError. For writers (HDF5) that fill temporary_path() themselves.
void commit_file(const std::filesystem::path& tmp, const std::filesystem::path& path);

// Writes content to temporary_path(path), flushes it to disk and renames it onto
// path, so readers see either the old file or the complete new one. On failure
// removes the temporary file and throws IoError.
void write_file_atomic(const std::filesystem::path& path, std::string_view content);

// The same, piece by piece (a file too large to build in memory first, as a
// ParaView snapshot of 10^6 disks): write() appends to temporary_path(path),
// commit() flushes it to disk and renames it onto path. Destroyed before
// commit(), it removes the temporary file: path is never half written.
class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path path);
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile();
  void write(std::string_view bytes);
  void commit();

 private:
  std::filesystem::path path_, tmp_;
  int fd_ = -1;
};

// Rows of numbers under a fixed header, written to "<path>.partial" while the
// run goes on and renamed onto path by close(): a file named path is complete.
// Values are written shortest-round-trip ("{}" of fmt: 120, 0.5, 1e-05, nan).
class CsvWriter {
 public:
  // Column names must be non-empty and contain no comma, quote or line break.
  CsvWriter(std::filesystem::path path, std::vector<std::string> columns);
  CsvWriter(const CsvWriter&) = delete;
  CsvWriter& operator=(const CsvWriter&) = delete;
  CsvWriter(CsvWriter&& other) noexcept;
  CsvWriter& operator=(CsvWriter&& other) noexcept;
  // Closes (and so renames); errors are swallowed since destructors must not throw.
  ~CsvWriter();

  // One line; values.size() must equal columns().size().
  void row(std::span<const double> values);
  void row(std::initializer_list<double> values) { row(std::span(values.begin(), values.size())); }
  void flush();
  // Flush, close, rename "<path>.partial" onto path. Idempotent.
  void close();
  // Bytes written so far (header included), flushed: a checkpoint records it.
  std::uint64_t bytes();
  // Flush and close, keeping "<path>.partial" for a resumed run (no rename).
  void suspend();
  // Continues an interrupted file: "<path>.partial" cut back to `bytes` (what a
  // checkpoint recorded), then appended to. Throws IoError if it is missing,
  // shorter than that, or its header is not these columns. A file of an earlier
  // release whose every column is among these (the current ones add columns)
  // is first rewritten under this header, nan in the columns it lacks.
  static CsvWriter resume(std::filesystem::path path, std::vector<std::string> columns,
                          std::uint64_t bytes);

  const std::vector<std::string>& columns() const { return columns_; }
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path partial_path() const;

 private:
  CsvWriter() = default;
  // The rewrite of resume(); false (file untouched) where the old header has a
  // column that is not among `columns`, or no new one.
  static bool migrate_partial(const std::filesystem::path& partial,
                              const std::vector<std::string>& columns);
  std::filesystem::path path_;
  std::vector<std::string> columns_;
  std::FILE* file_ = nullptr;
  std::string line_;  // reused row buffer
};

namespace detail {
// bool is an unsigned integral type but has its own JSON spelling.
template <class T>
concept UnsignedInteger = std::unsigned_integral<T> && !std::same_as<T, bool>;
}  // namespace detail

// A JSON object with keys in insertion order; setting an existing key replaces
// its value in place. Doubles are written shortest-round-trip and always look
// like floating-point numbers ("1.0", "0.5", "1e-05"); non-finite doubles become
// null. Strings are escaped per RFC 8259 and must be UTF-8.
class JsonObject {
 public:
  JsonObject& set(std::string key, double v) { return put(std::move(key), v); }
  JsonObject& set(std::string key, bool v) { return put(std::move(key), v); }
  JsonObject& set(std::string key, std::string v) { return put(std::move(key), std::move(v)); }
  JsonObject& set(std::string key, const char* v) { return put(std::move(key), std::string(v)); }
  JsonObject& set(std::string key, JsonObject v);
  JsonObject& set(std::string key, std::vector<JsonObject> v);  // an array of objects
  // Every integer type (int, std::int64_t, std::uint64_t, std::size_t, ...).
  template <std::signed_integral T>
  JsonObject& set(std::string key, T v) {
    return put(std::move(key), static_cast<std::int64_t>(v));
  }
  template <detail::UnsignedInteger T>
  JsonObject& set(std::string key, T v) {
    return put(std::move(key), static_cast<std::uint64_t>(v));
  }

  bool empty() const { return members_.empty(); }
  std::size_t size() const { return members_.size(); }

  // indent > 0: one member per line, nested objects indented by that many
  // spaces per level; indent <= 0: one line without spaces. No final newline.
  std::string dump(int indent = 2) const;

 private:
  using Value = std::variant<bool, std::int64_t, std::uint64_t, double, std::string,
                             std::shared_ptr<const JsonObject>,
                             std::shared_ptr<const std::vector<JsonObject>>>;
  JsonObject& put(std::string key, Value v);
  void dump_to(std::string& out, int indent, int level) const;

  // Nested objects are immutable once set, so sharing them keeps value semantics.
  std::vector<std::pair<std::string, Value>> members_;
};

// s as a JSON string literal (with the quotes), escaped per RFC 8259.
std::string json_quote(std::string_view s);

}  // namespace grains::io
