// Finding the sessions under a batch root, and saying why every other folder there is not one
// (pipeline/run/batch.h).
#include <fmt/format.h>

#include <algorithm>
#include <set>

#include "pipeline/core/error.h"
#include "pipeline/run/batch.h"

namespace recon {
namespace {

namespace fs = std::filesystem;

bool IsHidden(const fs::path& p) { return p.filename().string().rfind('.', 0) == 0; }

// A folder's entries sorted by name, or the OS error when it cannot be listed.
struct Listing {
  std::vector<fs::directory_entry> entries;
  std::error_code error;
};

Listing List(const fs::path& dir) {
  Listing l;
  fs::directory_iterator it(dir, l.error);
  for (; !l.error && it != fs::directory_iterator(); it.increment(l.error)) l.entries.push_back(*it);
  std::sort(l.entries.begin(), l.entries.end());
  return l;
}

// The folders (symlinks to folders included) of a listing, leaving out hidden ones and `skip`. A
// symlink whose target is missing is most likely a session on a disk not mounted: it goes to
// `broken` when given.
std::vector<fs::path> SubFolders(const Listing& l, const fs::path& skip, std::vector<fs::path>* broken = nullptr) {
  std::vector<fs::path> out;
  for (const fs::directory_entry& e : l.entries) {
    std::error_code ec;
    if (IsHidden(e.path())) continue;
    if (!e.is_directory(ec)) {
      if (broken && e.is_symlink(ec) && !fs::exists(e.path(), ec)) broken->push_back(e.path());
      continue;
    }
    if (!skip.empty() && fs::weakly_canonical(e.path(), ec) == skip) continue;
    out.push_back(e.path());
  }
  return out;
}

// A telling sign in a folder that is not a session, looking `levels` folders further down: a known
// layout we do not read, part of one we do, or sessions deeper than batch looks; "" when none.
// `rel` is the folder's path below the reported one ("" or "seq-01/").
std::string Sign(const fs::path& dir, int levels, const std::string& rel = "") {
  const Listing l = List(dir);
  std::string color;  // the colour folder's name, if any
  bool depth = false, rgb = false;
  for (const fs::directory_entry& e : l.entries) {
    const std::string n = e.path().filename().string();
    std::error_code ec;
    if (e.is_directory(ec)) {
      if (n == "mav0" || n == "cam0")
        return fmt::format("looks like a EuRoC/ASL recording ({}{}/): not a supported layout yet", rel, n);
      if (n == "color" || n == "colour" || n == "image") color = n;
      depth |= n == "depth";
      rgb |= n == "rgb";
    }
  }
  if (rgb && depth && color.empty())
    return fmt::format("{}rgb/ and depth/ but not the TUM layout's rgb.txt/depth.txt", rel);
  if (!color.empty() && !depth) return fmt::format("{}{}/ without depth/ beside it", rel, color);
  if (color.empty() && depth) return fmt::format("{}depth/ without color/ (colour/, image/) beside it", rel);
  if (levels <= 0) return "";
  for (const fs::path& sub : SubFolders(l, {})) {
    const std::string name = rel + sub.filename().string() + "/";
    if (LooksLikeSession(sub))
      return fmt::format("holds a session deeper than batch looks ({}; sessions must be one or two levels below ROOT)",
                         name);
    const std::string sign = Sign(sub, levels - 1, name);
    if (!sign.empty()) return sign;
  }
  return "";
}

// Why a folder with listing `l` is skipped: what was expected, then what was found.
std::string SkipReason(const fs::path& dir, const Listing& l, const std::string& expected, int levels) {
  if (l.error) return "cannot read the folder: " + l.error.message();
  if (l.entries.empty()) return expected + "; empty folder";
  if (const std::string sign = Sign(dir, levels); !sign.empty()) return expected + "; " + sign;
  std::string found;  // the first few names, for a layout nothing above recognises
  for (size_t i = 0; i < std::min<size_t>(l.entries.size(), 3); ++i) {
    std::error_code ec;
    found += (i ? ", " : "") + l.entries[i].path().filename().string() + (l.entries[i].is_directory(ec) ? "/" : "");
  }
  if (l.entries.size() > 3) found += fmt::format(" and {} more", l.entries.size() - 3);
  return expected + "; found " + found;
}

std::string BrokenLinkReason(const fs::path& link) {
  std::error_code ec;
  return "symlink to " + fs::read_symlink(link, ec).string() + ", which does not exist";
}

}  // namespace

bool LooksLikeSession(const fs::path& dir) {
  std::error_code ec;
  auto file = [&](const char* n) { return fs::is_regular_file(dir / n, ec); };
  auto folder = [&](const char* n) { return fs::is_directory(dir / n, ec); };
  if (file("rgb.txt") || file("depth.txt") ||
      (folder("depth") && (folder("color") || folder("colour") || folder("image"))))
    return true;
  // 7-Scenes / 3DMatch: frame-NNNNNN.color.png files.
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.rfind("frame-", 0) == 0 && n.find(".color.") != std::string::npos) return true;
  }
  return false;
}

FoundSessions FindSessions(const fs::path& root, const fs::path& skip) {
  std::error_code ec;
  if (!fs::is_directory(root, ec)) throw InputError(root.string() + ": batch root folder does not exist");
  const Listing top = List(root);
  if (top.error) throw InputError(fmt::format("{}: cannot read the batch root folder: {}", root.string(),
                                              top.error.message()));
  const fs::path skip_canonical = skip.empty() ? fs::path() : fs::weakly_canonical(skip, ec);
  constexpr const char* kExpected = "no rgb.txt/depth.txt or color/depth folders";
  FoundSessions out;
  std::vector<std::string> found;  // relative paths, from the names as written (symlinks not resolved)
  auto skipped = [&](const std::string& relative, std::string reason) {
    out.skipped.push_back({relative, std::move(reason)});
  };
  std::vector<fs::path> broken;
  for (const fs::path& d : SubFolders(top, skip_canonical, &broken)) {
    const std::string name = d.filename().string();
    if (LooksLikeSession(d)) {
      found.push_back(name);
      continue;
    }
    const Listing l = List(d);
    std::vector<fs::path> sub_broken;
    std::vector<std::string> sessions, others;
    for (const fs::path& e : SubFolders(l, skip_canonical, &sub_broken))
      (LooksLikeSession(e) ? sessions : others).push_back(e.filename().string());
    if (sessions.empty()) {  // not a grouping folder: this is the folder the user will look for
      skipped(name, SkipReason(d, l, std::string(kExpected) + ", here or in a subfolder", 2));
      continue;
    }
    for (const std::string& s : sessions) found.push_back(name + "/" + s);
    for (const std::string& o : others) skipped(name + "/" + o, SkipReason(d / o, List(d / o), kExpected, 1));
    for (const fs::path& b : sub_broken) skipped(name + "/" + b.filename().string(), BrokenLinkReason(b));
  }
  for (const fs::path& b : broken) skipped(b.filename().string(), BrokenLinkReason(b));
  std::sort(out.skipped.begin(), out.skipped.end(), [](const SkippedFolder& a, const SkippedFolder& b) {
    return fs::path(a.relative) < fs::path(b.relative);
  });
  std::set<std::string> names;
  for (const std::string& relative : found) {
    BatchSession s;
    s.path = root / relative;
    s.relative = relative;
    std::string name = s.relative;
    for (size_t pos = 0; (pos = name.find('/', pos)) != std::string::npos; pos += 2) name.replace(pos, 1, "__");
    s.run_name = name;
    for (int k = 2; names.count(s.run_name); ++k) s.run_name = fmt::format("{}~{}", name, k);
    names.insert(s.run_name);
    out.sessions.push_back(s);
  }
  return out;
}

}  // namespace recon
