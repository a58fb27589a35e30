// Plain-text samples: the format of bench/data/dense_5600.txt
// (first line "Lx Ly", then "x y d" per disk, d the diameter; '#' starts a
// comment). Only the cell and the disks travel: velocities, angles, contacts,
// time and steps are not stored. See docs/file-formats.md.
#pragma once
#include <filesystem>

#include "grains/sample.hpp"
#include "io/output.hpp"

namespace grains::io {

// Reads a text sample; positions outside [0, L) are wrapped periodically and
// radius = d / 2. Velocities, angles and contacts come out zero or empty.
// Throws IoError naming the path (and the line) if the file cannot be opened,
// a line has the wrong number of fields or a non-number, d or L is not
// positive, or there are fewer than 2 disks.
SampleState read_text_sample(const std::filesystem::path& path);

// Writes the cell and the disks with 17 significant digits (exact round trip),
// atomically (write_file_atomic).
void write_text_sample(const std::filesystem::path& path, const SampleState& s);

}  // namespace grains::io
