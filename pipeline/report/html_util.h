// Small helpers of the report's HTML writers: escaping, number formatting and tolerant JSON reads
// (the side files of a run come from several stages and versions; a missing field shows as "–").
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <string_view>

#include "pipeline/core/text.h"

namespace recon::report {

// Text made safe for HTML element content and attribute values.
inline std::string Escape(std::string_view text) { return HtmlEscape(text); }

// A number with `decimals` decimals; "–" when not finite.
std::string Fixed(double value, int decimals);

// The number at j[key] (or `fallback` when absent or not a number).
double JsonNumber(const nlohmann::json& j, const char* key, double fallback = 0.0);

// The string at j[key] (or `fallback`); numbers and booleans are printed.
std::string JsonText(const nlohmann::json& j, const char* key, const std::string& fallback = "");

// The metric j[stats][field] formatted with `decimals`, or "–".
std::string StatText(const nlohmann::json& j, const char* stats, const char* field, int decimals);

// One table row of cells (already HTML); `header` gives <th> cells.
std::string Row(std::initializer_list<std::string> cells, bool header = false);

}  // namespace recon::report
