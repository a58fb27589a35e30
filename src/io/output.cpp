// Atomic file writes, the CSV writer and the JSON object writer (output.hpp).
#include "io/output.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <iterator>
#include <system_error>
#include <type_traits>

namespace grains::io {
namespace fs = std::filesystem;

namespace {

[[noreturn]] void fail(const fs::path& path, const std::string& what, int err) {
  throw IoError(fmt::format("{}: {}: {}", path.string(), what, std::strerror(err)));
}

void remove_quietly(const fs::path& path) {
  std::error_code ec;
  fs::remove(path, ec);
}

// fsync through a fresh descriptor: works for files written by other libraries.
int sync_file(const fs::path& path) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return errno;
  int err = ::fsync(fd) == 0 ? 0 : errno;
  ::close(fd);
  return err;
}

void rename_or_remove(const fs::path& tmp, const fs::path& path) {
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    int err = errno;
    remove_quietly(tmp);
    fail(path, fmt::format("cannot rename {} onto it", tmp.filename().string()), err);
  }
}

}  // namespace

fs::path temporary_path(const fs::path& path) {
  fs::path tmp = path;
  tmp += fmt::format(".tmp-{}", static_cast<long>(::getpid()));
  return tmp;
}

void commit_file(const fs::path& tmp, const fs::path& path) {
  if (int err = sync_file(tmp); err != 0) {
    remove_quietly(tmp);
    fail(tmp, "cannot flush to disk", err);
  }
  rename_or_remove(tmp, path);
}

void write_file_atomic(const fs::path& path, std::string_view content) {
  AtomicFile f(path);
  f.write(content);
  f.commit();
}

AtomicFile::AtomicFile(fs::path path) : path_(std::move(path)), tmp_(temporary_path(path_)) {
  fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd_ < 0) fail(path_, fmt::format("cannot create {}", tmp_.filename().string()), errno);
}

AtomicFile::~AtomicFile() {
  if (fd_ >= 0) {
    ::close(fd_);
    remove_quietly(tmp_);
  }
}

void AtomicFile::write(std::string_view bytes) {
  const char* p = bytes.data();
  std::size_t left = bytes.size();
  while (left > 0) {
    const ssize_t n = ::write(fd_, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      fail(path_, "cannot write", err);  // (the destructor removes the temporary file)
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
}

void AtomicFile::commit() {
  int err = ::fsync(fd_) != 0 ? errno : 0;
  if (::close(fd_) != 0 && err == 0) err = errno;
  fd_ = -1;
  if (err != 0) {
    remove_quietly(tmp_);
    fail(path_, "cannot write", err);
  }
  rename_or_remove(tmp_, path_);
}

CsvWriter::CsvWriter(fs::path path, std::vector<std::string> columns)
    : path_(std::move(path)), columns_(std::move(columns)) {
  if (columns_.empty()) throw IoError(fmt::format("{}: CSV file without columns", path_.string()));
  std::string header;
  for (const std::string& c : columns_) {
    // No quoting is ever needed if names are plain: keep the header trivially parsable.
    if (c.empty() || c.find_first_of(",\"\r\n") != std::string::npos)
      throw IoError(fmt::format("{}: invalid CSV column name '{}'", path_.string(), c));
    if (!header.empty()) header += ',';
    header += c;
  }
  header += '\n';
  const fs::path partial = partial_path();
  file_ = std::fopen(partial.c_str(), "w");
  if (file_ == nullptr) fail(partial, "cannot create", errno);
  if (std::fwrite(header.data(), 1, header.size(), file_) != header.size()) {
    int err = errno;
    std::fclose(file_);
    file_ = nullptr;
    remove_quietly(partial);
    fail(partial, "cannot write", err);
  }
}

CsvWriter::CsvWriter(CsvWriter&& other) noexcept
    : path_(std::move(other.path_)),
      columns_(std::move(other.columns_)),
      file_(std::exchange(other.file_, nullptr)),
      line_(std::move(other.line_)) {}

CsvWriter& CsvWriter::operator=(CsvWriter&& other) noexcept {
  if (this != &other) {
    try {
      close();
    } catch (const std::exception&) {
    }
    path_ = std::move(other.path_);
    columns_ = std::move(other.columns_);
    file_ = std::exchange(other.file_, nullptr);
    line_ = std::move(other.line_);
  }
  return *this;
}

CsvWriter::~CsvWriter() {
  try {
    close();
  } catch (const std::exception&) {
    // Destructors must not throw; a caller who cares calls close() itself.
  }
}

fs::path CsvWriter::partial_path() const {
  fs::path p = path_;
  p += ".partial";
  return p;
}

void CsvWriter::row(std::span<const double> values) {
  if (file_ == nullptr) throw IoError(fmt::format("{}: row after close()", path_.string()));
  if (values.size() != columns_.size())
    throw IoError(fmt::format("{}: row of {} values for {} columns", path_.string(), values.size(),
                              columns_.size()));
  line_.clear();
  auto out = std::back_inserter(line_);
  for (std::size_t k = 0; k < values.size(); ++k) {
    if (k > 0) line_ += ',';
    fmt::format_to(out, "{}", values[k]);
  }
  line_ += '\n';
  if (std::fwrite(line_.data(), 1, line_.size(), file_) != line_.size())
    fail(partial_path(), "cannot write", errno);
}

void CsvWriter::flush() {
  if (file_ != nullptr && std::fflush(file_) != 0) fail(partial_path(), "cannot write", errno);
}

std::uint64_t CsvWriter::bytes() {
  if (file_ == nullptr) throw IoError(fmt::format("{}: bytes() after close()", path_.string()));
  flush();
  const long pos = std::ftell(file_);
  if (pos < 0) fail(partial_path(), "cannot tell the position in", errno);
  return static_cast<std::uint64_t>(pos);
}

void CsvWriter::suspend() {
  if (file_ == nullptr) return;
  std::FILE* f = std::exchange(file_, nullptr);
  int err = std::fflush(f) == 0 ? 0 : errno;
  if (err == 0 && ::fsync(::fileno(f)) != 0) err = errno;
  if (std::fclose(f) != 0 && err == 0) err = errno;
  if (err != 0) fail(partial_path(), "cannot write", err);
}

namespace {

std::vector<std::string> split_csv_line(std::string_view line) {
  std::vector<std::string> out;
  std::size_t from = 0;
  while (true) {
    const std::size_t comma = line.find(',', from);
    out.emplace_back(line.substr(from, comma == std::string_view::npos ? line.npos : comma - from));
    if (comma == std::string_view::npos) return out;
    from = comma + 1;
  }
}

}  // namespace

bool CsvWriter::migrate_partial(const fs::path& partial, const std::vector<std::string>& columns) {
  std::string text;
  {
    std::FILE* f = std::fopen(partial.c_str(), "rb");
    if (f == nullptr) fail(partial, "cannot open", errno);
    char buf[65536];
    std::size_t got;
    while ((got = std::fread(buf, 1, sizeof buf, f)) > 0) text.append(buf, got);
    std::fclose(f);
  }
  const std::size_t eol = text.find('\n');
  if (eol == std::string::npos) return false;
  const std::vector<std::string> old = split_csv_line(std::string_view(text).substr(0, eol));
  // Where each current column is in the old rows (npos: absent there).
  std::vector<std::size_t> from(columns.size(), std::string::npos);
  std::size_t found = 0;
  for (std::size_t c = 0; c < columns.size(); ++c) {
    for (std::size_t k = 0; k < old.size(); ++k) {
      if (old[k] == columns[c]) {
        from[c] = k;
        ++found;
        break;
      }
    }
  }
  if (found != old.size() || old.size() == columns.size()) return false;
  std::string out;
  for (std::size_t c = 0; c < columns.size(); ++c) out += (c ? "," : "") + columns[c];
  out += '\n';
  std::size_t at = eol + 1;
  while (at < text.size()) {
    const std::size_t end = text.find('\n', at);
    if (end == std::string::npos) break;  // a cut last line: dropped, as the checkpoint did
    const std::vector<std::string> cells = split_csv_line(std::string_view(text).substr(at, end - at));
    if (cells.size() != old.size()) return false;
    for (std::size_t c = 0; c < columns.size(); ++c)
      out += (c ? "," : "") + (from[c] == std::string::npos ? std::string("nan") : cells[from[c]]);
    out += '\n';
    at = end + 1;
  }
  write_file_atomic(partial, out);
  return true;
}

CsvWriter CsvWriter::resume(fs::path path, std::vector<std::string> columns, std::uint64_t bytes) {
  CsvWriter w;
  w.path_ = std::move(path);
  w.columns_ = std::move(columns);
  const fs::path partial = w.partial_path();
  std::error_code ec;
  const auto size = fs::file_size(partial, ec);
  if (ec) fail(partial, "cannot resume", ec.value());
  if (size < bytes) {
    throw IoError(fmt::format("{}: cannot resume: {} bytes, the checkpoint expects at least {}",
                              partial.string(), size, bytes));
  }
  fs::resize_file(partial, bytes, ec);
  if (ec) fail(partial, "cannot cut back", ec.value());
  w.file_ = std::fopen(partial.c_str(), "r+");
  if (w.file_ == nullptr) fail(partial, "cannot open", errno);
  std::string expected;
  for (const std::string& c : w.columns_) expected += (expected.empty() ? "" : ",") + c;
  expected += '\n';
  std::string header(expected.size(), '\0');
  const std::size_t got = std::fread(header.data(), 1, header.size(), w.file_);
  if (got != header.size() || header != expected) {
    std::fclose(std::exchange(w.file_, nullptr));  // keep the .partial: no rename
    // A table of an earlier release whose columns are all still written: its
    // rows are rewritten under the current header, nan in the new columns.
    if (!migrate_partial(partial, w.columns_)) {
      throw IoError(fmt::format("{}: cannot resume: its header is not the expected columns",
                                partial.string()));
    }
    w.file_ = std::fopen(partial.c_str(), "r+");
    if (w.file_ == nullptr) fail(partial, "cannot open", errno);
  }
  if (std::fseek(w.file_, 0, SEEK_END) != 0) {
    const int err = errno;
    std::fclose(std::exchange(w.file_, nullptr));
    fail(partial, "cannot seek in", err);
  }
  return w;
}

void CsvWriter::close() {
  if (file_ == nullptr) return;
  std::FILE* f = std::exchange(file_, nullptr);
  int err = std::fflush(f) == 0 ? 0 : errno;
  if (err == 0 && ::fsync(::fileno(f)) != 0) err = errno;
  if (std::fclose(f) != 0 && err == 0) err = errno;
  const fs::path partial = partial_path();
  if (err != 0) fail(partial, "cannot write", err);
  // The .partial file is kept on a failed rename: it holds the data of the run.
  if (std::rename(partial.c_str(), path_.c_str()) != 0)
    fail(path_, fmt::format("cannot rename {} onto it", partial.filename().string()), errno);
}

std::string json_quote(std::string_view s) {
  std::string out;
  out.reserve(s.size() + 2);
  out += '"';
  for (char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\b': out += "\\b"; break;
      case '\f': out += "\\f"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      default:
        // RFC 8259 §7: the other control characters U+0000..U+001F need \u escapes.
        if (c < 0x20)
          fmt::format_to(std::back_inserter(out), "\\u{:04x}", static_cast<unsigned>(c));
        else
          out += ch;
    }
  }
  out += '"';
  return out;
}

JsonObject& JsonObject::set(std::string key, JsonObject v) {
  return put(std::move(key), std::make_shared<const JsonObject>(std::move(v)));
}

JsonObject& JsonObject::set(std::string key, std::vector<JsonObject> v) {
  return put(std::move(key), std::make_shared<const std::vector<JsonObject>>(std::move(v)));
}

JsonObject& JsonObject::put(std::string key, Value v) {
  for (auto& [k, value] : members_) {
    if (k == key) {
      value = std::move(v);
      return *this;
    }
  }
  members_.emplace_back(std::move(key), std::move(v));
  return *this;
}

namespace {

// Shortest round-trip digits; a ".0" is added to integral values so that readers
// (Python's json) keep them as floats.
void append_double(std::string& out, double v) {
  if (!std::isfinite(v)) {
    out += "null";
    return;
  }
  const std::size_t start = out.size();
  fmt::format_to(std::back_inserter(out), "{}", v);
  if (out.find_first_of(".e", start) == std::string::npos) out += ".0";
}

}  // namespace

void JsonObject::dump_to(std::string& out, int indent, int level) const {
  if (members_.empty()) {
    out += "{}";
    return;
  }
  const bool pretty = indent > 0;
  const std::string pad =
      pretty ? std::string(static_cast<std::size_t>(indent) * (level + 1), ' ') : "";
  out += '{';
  bool first = true;
  for (const auto& [key, value] : members_) {
    if (!first) out += ',';
    first = false;
    if (pretty) {
      out += '\n';
      out += pad;
    }
    out += json_quote(key);
    out += pretty ? ": " : ":";
    std::visit(
        [&](const auto& v) {
          using T = std::decay_t<decltype(v)>;
          if constexpr (std::is_same_v<T, bool>)
            out += v ? "true" : "false";
          else if constexpr (std::is_same_v<T, std::int64_t> || std::is_same_v<T, std::uint64_t>)
            fmt::format_to(std::back_inserter(out), "{}", v);
          else if constexpr (std::is_same_v<T, double>)
            append_double(out, v);
          else if constexpr (std::is_same_v<T, std::string>)
            out += json_quote(v);
          else if constexpr (std::is_same_v<T, std::shared_ptr<const JsonObject>>)
            v->dump_to(out, indent, level + 1);
          else {
            out += '[';
            for (std::size_t k = 0; k < v->size(); ++k) {
              if (k > 0) out += ',';
              if (pretty) {
                out += '\n';
                out.append(static_cast<std::size_t>(indent) * (level + 2), ' ');
              }
              (*v)[k].dump_to(out, indent, level + 2);
            }
            if (pretty && !v->empty()) {
              out += '\n';
              out += pad;
            }
            out += ']';
          }
        },
        value);
  }
  if (pretty) {
    out += '\n';
    out.append(static_cast<std::size_t>(indent) * level, ' ');
  }
  out += '}';
}

std::string JsonObject::dump(int indent) const {
  std::string out;
  dump_to(out, indent, 0);
  return out;
}

}  // namespace grains::io
