#include "io/records.hpp"

namespace grains::io {

std::vector<std::string> measurement_columns(bool walls) {
  std::vector<std::string> cols = {
      "step", "t", "l1", "l2", "phi", "sigma1", "sigma2", "q", "p", "sigma12",
      "sigma1_dyn", "sigma2_dyn", "p_dyn", "z", "x0", "xs", "ec", "erot", "erot_rattlers",
      "f2", "fmax", "torque_max", "cell_rate", "contacts", "sliding"};
  if (walls) cols.insert(cols.end(), {"z_inner", "wall_contacts", "sigma1_wall", "sigma2_wall"});
  return cols;
}

std::vector<double> measurement_row(const Measurements& m, bool walls) {
  std::vector<double> row = {
      static_cast<double>(m.step), m.time, m.l1, m.l2, m.phi, m.sigma1, m.sigma2, m.q, m.p,
      m.sigma12, m.sigma1_dyn, m.sigma2_dyn, m.p_dyn, m.z, m.x0, m.xs, m.ec, m.erot,
      m.erot_rattlers, m.f2, m.fmax, m.torque_max, m.cell_rate, static_cast<double>(m.contacts), static_cast<double>(m.sliding)};
  if (walls) {
    row.insert(row.end(), {m.z_inner, static_cast<double>(m.wall_contacts), m.sigma1_wall,
                           m.sigma2_wall});
  }
  return row;
}

void add_measurements(JsonObject& json, const Measurements& m) {
  json.set("phi", m.phi)
      .set("z", m.z)
      .set("x0", m.x0)
      .set("xs", m.xs)
      .set("ec", m.ec)
      .set("erot", m.erot)
      .set("erot_rattlers", m.erot_rattlers)
      .set("f2", m.f2)
      .set("fmax", m.fmax)
      .set("torque_max", m.torque_max)
      .set("pressure", m.p)
      .set("sigma1", m.sigma1)
      .set("sigma2", m.sigma2)
      .set("q", m.q)
      .set("stress_error", m.stress_error)
      .set("cell_rate", m.cell_rate)
      .set("contacts", static_cast<std::int64_t>(m.contacts))
      .set("time", m.time);
}

}  // namespace grains::io
