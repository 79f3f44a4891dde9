// Parsing helpers for the whitespace-separated text lists of RGB-D datasets.
#pragma once

#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace recon {

// Calls `fn(line_number, fields)` for every non-blank line not starting with '#'. Fields are split
// on spaces, tabs and commas. Line numbers start at 1.
void ForEachDataLine(std::string_view text,
                     const std::function<void(int, const std::vector<std::string_view>&)>& fn);

// Parses a double, throwing InputError("source:line: ...") when the field is not a finite number.
double ParseDoubleField(std::string_view field, const std::string& source, int line);

// Strict number parsing; false when `s` is not entirely a number.
bool ParseDouble(std::string_view s, double* out);
bool ParseInt(std::string_view s, long long* out);

// `text` with & < > " ' as HTML character references, for text and attribute values.
std::string HtmlEscape(std::string_view text);

}  // namespace recon
