#include "pipeline/core/text.h"

#include <fmt/format.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>

#include "pipeline/core/error.h"

namespace recon {

void ForEachDataLine(std::string_view text,
                     const std::function<void(int, const std::vector<std::string_view>&)>& fn) {
  int line_no = 0;
  size_t pos = 0;
  std::vector<std::string_view> fields;
  while (pos <= text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    ++line_no;
    pos = end + 1;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    fields.clear();
    size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == ',')) ++i;
      size_t j = i;
      while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != ',') ++j;
      if (j > i) fields.push_back(line.substr(i, j - i));
      i = j;
    }
    if (fields.empty() || fields[0].front() == '#') {
      if (end == text.size()) break;
      continue;
    }
    fn(line_no, fields);
    if (end == text.size()) break;
  }
}

bool ParseDouble(std::string_view s, double* out) {
  if (s.empty() || s.size() > 64) return false;
  // Plain decimal numbers through std::from_chars (correctly rounded like strtod, ~5x faster: a
  // session's ground truth, ~8,000 lines of 8 numbers, is read three times per run); anything else
  // (a leading '+', hex, out of range) takes strtod's path below, so what is accepted is unchanged.
  {
    double v = 0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec == std::errc() && end == s.data() + s.size()) {
      *out = v;
      return true;
    }
  }
  char buf[65];
  s.copy(buf, s.size());
  buf[s.size()] = '\0';
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(buf, &end);
  if (end != buf + s.size() || errno == ERANGE) return false;
  *out = v;
  return true;
}

bool ParseInt(std::string_view s, long long* out) {
  if (s.empty() || s.size() > 32) return false;
  char buf[33];
  s.copy(buf, s.size());
  buf[s.size()] = '\0';
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(buf, &end, 10);
  if (end != buf + s.size() || errno == ERANGE) return false;
  *out = v;
  return true;
}

double ParseDoubleField(std::string_view field, const std::string& source, int line) {
  double v;
  if (!ParseDouble(field, &v) || !std::isfinite(v))
    throw InputError(fmt::format("{}:{}: '{}' is not a number", source, line, field));
  return v;
}

std::string HtmlEscape(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

}  // namespace recon
