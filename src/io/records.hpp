// Rows of time series and summaries built from measurements: the single place
// that fixes the column names of series.csv and the keys of summary.json
// (documented in docs/file-formats.md).
#pragma once
#include <string>
#include <vector>

#include "grains/analysis.hpp"
#include "io/output.hpp"

namespace grains::io {

// Column names of a measurement row, in order; with walls four more columns
// (z_inner, wall_contacts, sigma1_wall, sigma2_wall) follow.
std::vector<std::string> measurement_columns(bool walls = false);
// The values of m in the order of measurement_columns(walls).
std::vector<double> measurement_row(const Measurements& m, bool walls = false);
// Adds the measured quantities of a state to a summary object.
void add_measurements(JsonObject& json, const Measurements& m);

}  // namespace grains::io
