// HDF5 sample files: one sample (cell, grains, contacts with their tangential
// history) plus free-form root attributes. The same layout serves snapshots and
// checkpoints. Schema: docs/file-formats.md ("sample.h5").
//
// The HDF5 library used here is the serial build: calls into this module must
// not run concurrently from several threads.
#pragma once
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <variant>
#include <vector>

#include "grains/sample.hpp"
#include "io/output.hpp"

namespace grains::io {

using AttributeValue = std::variant<double, std::int64_t, std::string>;
using Attributes = std::map<std::string, AttributeValue>;

struct SampleFile {
  SampleState state;
  Attributes attributes;  // root attributes other than the reserved ones
};

// Root attributes written by write_sample_h5 itself; an Attributes map given to
// it must not use these names.
inline constexpr const char* kReservedAttributes[] = {"time", "steps", "n", "format",
                                                      "format_version"};
inline constexpr const char* kSampleFormat = "grains-sample";
inline constexpr std::int64_t kSampleFormatVersion = 1;

// Writes s and attrs to path atomically (temporary file beside it, then rename),
// in the file format of HDF5 1.8 (readable by 1.8 and later), whose metadata
// carry checksums. Throws IoError if the sample's arrays have inconsistent
// sizes, an attribute name is reserved, or HDF5 fails.
void write_sample_h5(const std::filesystem::path& path, const SampleState& s,
                     const Attributes& attrs);

// The same file from a sample handed over one per-grain array at a time: s
// holds the rest (the cell, walls, time, steps and contacts; its per-grain
// arrays are not read) and fill(f, out) writes field f of the n grains into
// out (values_per_grain(f) n entries, as System::export_field does), for
// x, y, radius, vx, vy, omega, theta and, with walls, wall_ft. The writer
// holds two arrays of n doubles (a snapshot of 10^6 disks is written from
// the engine so: docs/performance.md, "A study of 10^6 disks"). Throws
// IoError as the other form does (the contacts' sizes, a reserved name).
void write_sample_h5(const std::filesystem::path& path, const SampleState& s, std::size_t n,
                     const GrainFill& fill, const Attributes& attrs);

// Reads a sample file. Missing optional datasets (velocity, omega, theta,
// cell_velocity, the contact table, wall_ft) read as zeros or empty; values are returned
// bit-exact, positions not wrapped. Throws IoError naming the path (and the
// dataset) if the file is missing or not HDF5, a required dataset is missing, a
// shape is wrong, the format is another one or newer, a velocity, angle,
// tangential history or wall value is not finite, a value lies beyond the
// range of its type (a negative contact index), a dataset's data are not in
// the file, the file is damaged (a checksum, a global heap collection) or does
// not fit in memory, or the sample fails SampleState::validate(). Damage that
// HDF5 cannot detect in files of the older format (no checksums, e.g. h5py's
// default) may still crash the HDF5 library.
SampleFile read_sample_h5(const std::filesystem::path& path);

// A flat bag of named one-dimensional arrays and root attributes (checkpoints).
// Written atomically, without object timestamps (same data, same bytes).
using ArrayValue = std::variant<std::vector<double>, std::vector<std::uint32_t>,
                                std::vector<std::int64_t>, std::vector<std::int8_t>,
                                std::vector<std::uint8_t>>;
using Arrays = std::map<std::string, ArrayValue>;
struct ArraysFile {
  Arrays arrays;
  Attributes attributes;
};
void write_arrays_h5(const std::filesystem::path& path, const Arrays& arrays,
                     const Attributes& attrs);
// The same file from arrays handed over one at a time: produce(sink) calls
// sink(name, values) once per dataset, and a dataset's values need to live
// only through its call (a checkpoint of 10^6 disks writes the engine's
// arrays where they are, and its strided fields through one buffer, instead
// of a copy of the whole state: docs/performance.md, "A study of 10^6
// disks"). Datasets are read back by name, whatever their order here.
using ArraySpan = std::variant<std::span<const double>, std::span<const std::uint32_t>,
                               std::span<const std::int64_t>, std::span<const std::int8_t>,
                               std::span<const std::uint8_t>>;
using ArraySink = std::function<void(const std::string& name, ArraySpan values)>;
// The values of an array of the bag, as the sink takes them.
inline ArraySpan as_span(const ArrayValue& v) {
  return std::visit([](const auto& a) -> ArraySpan { return std::span(a.data(), a.size()); }, v);
}
void write_arrays_h5(const std::filesystem::path& path,
                     const std::function<void(const ArraySink&)>& produce, const Attributes& attrs);
// Throws IoError naming the path if it is missing, not HDF5, damaged, or holds
// a dataset of another type.
ArraysFile read_arrays_h5(const std::filesystem::path& path);

// The same file read one dataset at a time: the attributes and the names when
// opened, each dataset when asked for, so that a reader which puts each array
// where it goes and drops it holds one dataset beside its own copy, not the
// whole file (resuming a checkpoint of 10^6 disks: docs/performance.md, "A
// study of 10^6 disks"). The file stays open while the reader lives. Errors
// as read_arrays_h5's.
class ArraysReader {
 public:
  explicit ArraysReader(const std::filesystem::path& path);
  ~ArraysReader();
  ArraysReader(const ArraysReader&) = delete;
  ArraysReader& operator=(const ArraysReader&) = delete;
  const Attributes& attributes() const;
  const std::vector<std::string>& names() const;  // the datasets, sorted
  bool contains(const std::string& name) const;
  // The number of values of the dataset, none read; nullopt where there is
  // none of that name.
  std::optional<std::size_t> length(const std::string& name) const;
  // The dataset's values in its type in the file; nullopt where there is none
  // of that name.
  std::optional<ArrayValue> read(const std::string& name) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// True if path exists and is an HDF5 file (H5Fis_hdf5); false otherwise.
bool is_hdf5_file(const std::filesystem::path& path);

}  // namespace grains::io
