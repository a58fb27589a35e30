// Pictures of samples and snapshots: `grains render`, and the pictures a run
// draws of its snapshots. The C++ side reads the file, rebuilds the state with
// the library (normal forces, sliding contacts, rattlers, the caption's
// measurements) and writes them to a small HDF5 data file; python/render.py
// draws it with Debian's matplotlib (collections, no per-object draw calls).
#pragma once
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "grains/system.hpp"
#include "io/hdf5_sample.hpp"

namespace grains::app {

struct RenderOptions {
  std::string color_by = "force";  // force | rotation | velocity | none
  bool contacts = true;            // draw the contact network
  std::string size;                // "W" or "WxH" in pixels; empty: 1000 wide
  // ParameterError naming the option, its value and what is allowed.
  void validate() const;
};

// The picture data of a system's state (docs/file-formats.md, "render data"):
// pressure the stress unit, ref_l2 L_2^0 of eps_2 in the caption (NaN:
// none), source and label the caption's head.
struct RenderData {
  io::Arrays arrays;
  io::Attributes attributes;
};
RenderData render_data(const System& sys, double pressure, double ref_l2, const std::string& source,
                       const std::string& label);

// The same of a sample or snapshot file (its model and caption from its
// attributes); ParameterError, io::IoError as write_render_data.
RenderData render_data(const std::filesystem::path& sample);

// The picture data of a sample or snapshot file (docs/file-formats.md, "render
// data"). Throws ParameterError if the file does not exist, io::IoError if it
// is not a readable sample file.
void write_render_data(const std::filesystem::path& sample, const std::filesystem::path& data);

// Draws each (sample file, picture) pair (one Python process for all). Returns
// the renderer's summary lines joined by ", ", or what went wrong; ok: every
// picture was written (each atomically: a failed one leaves nothing).
std::string render_pictures(
    const std::vector<std::pair<std::filesystem::path, std::filesystem::path>>& jobs,
    const RenderOptions& options, bool& ok);

}  // namespace grains::app
