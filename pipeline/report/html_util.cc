#include "pipeline/report/html_util.h"

#include <fmt/format.h>

#include <cmath>

namespace recon::report {

std::string Fixed(double value, int decimals) {
  if (!std::isfinite(value)) return "–";
  return fmt::format("{:.{}f}", value, decimals);
}

double JsonNumber(const nlohmann::json& j, const char* key, double fallback) {
  if (!j.is_object()) return fallback;
  const auto it = j.find(key);
  return it != j.end() && it->is_number() ? it->get<double>() : fallback;
}

std::string JsonText(const nlohmann::json& j, const char* key, const std::string& fallback) {
  if (!j.is_object()) return fallback;
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) return fallback;
  if (it->is_string()) return it->get<std::string>();
  if (it->is_number_float()) return fmt::format("{:.6g}", it->get<double>());
  return it->dump();
}

std::string StatText(const nlohmann::json& j, const char* stats, const char* field, int decimals) {
  if (!j.is_object() || !j.contains(stats)) return "–";
  const double v = JsonNumber(j[stats], field, NAN);
  return Fixed(v, decimals);
}

std::string Row(std::initializer_list<std::string> cells, bool header) {
  std::string out = "<tr>";
  for (const std::string& c : cells) out += fmt::format(header ? "<th>{}</th>" : "<td>{}</td>", c);
  return out + "</tr>\n";
}

}  // namespace recon::report
