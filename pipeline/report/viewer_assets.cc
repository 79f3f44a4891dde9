// The report's 3D view: three.js and its addons inlined as ES modules in data: URLs behind an import
// map, the viewer module (web/viewer.js) inline, the mesh embedded as base64. Chromium refuses module
// imports across file:// URLs and fetch() of local files, so nothing may be a separate file; data:
// URLs, by contrast, load as modules from any page (tested with 4 MB ones).
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string_view>
#include <system_error>
#include <vector>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/report/html_sections.h"
#include "pipeline/report/html_util.h"
#include "pipeline/report/report.h"

namespace recon {
namespace {

// The modules viewer.js imports by bare name, and their files in the three package.
struct EntryModule {
  const char* specifier;
  const char* path;  // relative to node_modules/three
};
constexpr std::array<EntryModule, 3> kEntryModules = {{
    {"three", "build/three.module.js"},
    {"three/addons/controls/OrbitControls.js", "examples/jsm/controls/OrbitControls.js"},
    {"three/addons/loaders/GLTFLoader.js", "examples/jsm/loaders/GLTFLoader.js"},
}};

fs::path ThreeDir(const fs::path& assets) { return assets / "node_modules" / "three"; }

std::string Base64(std::string_view bytes) {
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const uint32_t v = static_cast<uint8_t>(bytes[i]) << 16 | static_cast<uint8_t>(bytes[i + 1]) << 8 |
                       static_cast<uint8_t>(bytes[i + 2]);
    for (int s : {18, 12, 6, 0}) out += kAlphabet[(v >> s) & 63];
  }
  if (i < bytes.size()) {
    uint32_t v = static_cast<uint8_t>(bytes[i]) << 16;
    if (i + 1 < bytes.size()) v |= static_cast<uint8_t>(bytes[i + 1]) << 8;
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += i + 1 < bytes.size() ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

bool IsIdentifierChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '$';
}

// The module graph: file (relative to the package) -> bare specifier, and the import map built from it.
class ModuleInliner {
 public:
  explicit ModuleInliner(fs::path root) : root_(std::move(root)) {
    for (const EntryModule& m : kEntryModules) Add(m.path, m.specifier);
  }

  // {"imports": {specifier: data URL}} of every module reachable from the entries.
  nlohmann::json ImportMap() {
    nlohmann::json imports = nlohmann::json::object();
    for (size_t k = 0; k < queue_.size(); ++k) {
      const fs::path rel = queue_[k];
      const std::string text = Rewrite(ReadInputFile(root_ / rel), rel);
      imports[specifiers_.at(rel.generic_string())] = "data:text/javascript;base64," + Base64(text);
    }
    return {{"imports", imports}};
  }

 private:
  const std::string& Add(const fs::path& rel, const std::string& specifier) {
    const auto [it, added] = specifiers_.emplace(rel.generic_string(), specifier);
    if (added) queue_.push_back(rel);
    return it->second;
  }

  // Relative specifiers (`from "./x.js"`, `import "../y.js"`) become bare names of the import map: a
  // data: URL has no base that relative URLs could resolve against.
  std::string Rewrite(const std::string& text, const fs::path& rel) {
    struct Edit {
      size_t begin, end;
      std::string specifier;
    };
    std::vector<Edit> edits;
    for (const char* keyword : {"from", "import"}) {
      const size_t len = std::strlen(keyword);
      for (size_t pos = text.find(keyword); pos != std::string::npos; pos = text.find(keyword, pos + len)) {
        if (pos > 0 && IsIdentifierChar(text[pos - 1])) continue;
        size_t q = pos + len;
        while (q < text.size() && (text[q] == ' ' || text[q] == '\t' || text[q] == '\n' || text[q] == '\r')) ++q;
        if (q >= text.size() || (text[q] != '\'' && text[q] != '"')) continue;
        const size_t end = text.find(text[q], q + 1);
        if (end == std::string::npos) continue;
        const std::string spec = text.substr(q + 1, end - q - 1);
        if (spec.rfind("./", 0) != 0 && spec.rfind("../", 0) != 0) continue;
        const fs::path target = (rel.parent_path() / spec).lexically_normal();
        std::error_code ec;
        if (!fs::is_regular_file(root_ / target, ec)) continue;  // e.g. a path in a comment
        edits.push_back({q + 1, end, Add(target, "three-pkg/" + target.generic_string())});
      }
    }
    std::sort(edits.begin(), edits.end(), [](const Edit& a, const Edit& b) { return a.begin > b.begin; });
    std::string out = text;
    for (const Edit& e : edits) out.replace(e.begin, e.end - e.begin, e.specifier);
    return out;
  }

  fs::path root_;
  std::map<std::string, std::string> specifiers_;
  std::vector<fs::path> queue_;
};

std::string ThreeVersion(const fs::path& assets) {
  const std::optional<std::string> text = TryReadFile(ThreeDir(assets) / "package.json");
  if (!text) return "?";
  try {
    return nlohmann::json::parse(*text).value("version", "?");
  } catch (const nlohmann::json::exception&) {
    return "?";
  }
}

}  // namespace

fs::path DefaultReportAssetsDir() {
  if (const char* env = std::getenv("RECON_REPORT_ASSETS"); env != nullptr && *env != '\0') return env;
  return RECON_REPORT_ASSETS_DEFAULT;
}

void CheckReportAssets(const fs::path& assets_dir) {
  std::vector<fs::path> required = {assets_dir / "viewer.js", ThreeDir(assets_dir) / "package.json"};
  for (const EntryModule& m : kEntryModules) required.push_back(ThreeDir(assets_dir) / m.path);
  std::error_code ec;
  for (const fs::path& p : required)
    if (!fs::is_regular_file(p, ec))
      throw IoError(fmt::format("report: the 3D viewer's assets are missing ({} not found): run "
                                "scripts/install-node-tools (it runs `npm ci` in pipeline/report/web), or set "
                                "RECON_REPORT_ASSETS to a folder that has viewer.js and node_modules/three",
                                p.string()));
}

namespace report {

std::string MeshSection(const RunData& d, const fs::path& assets_dir) {
  std::string out = "<section id=\"mesh\"><h2>Mesh</h2>\n";
  if (!d.mesh_glb) return out + "<p class=\"note\" id=\"mesh-note\">" + Escape(d.mesh_note) + "</p></section>\n";
  const std::string viewer = ReadInputFile(assets_dir / "viewer.js");
  if (viewer.find("</script") != std::string::npos)
    throw IoError((assets_dir / "viewer.js").string() + ": must not contain \"</script\" (it is inlined)");
  out += fmt::format(
      "<p class=\"small\">{} ({:.2f} MB; glTF: metres, +Y up), three.js {}. Drag to rotate, right-drag or "
      "shift-drag to pan, scroll to zoom. <span id=\"viewer-info\"></span></p>\n"
      "<div id=\"viewer\" data-status=\"loading\"><div class=\"viewer-bar\"><label><input type=\"checkbox\" "
      "id=\"viewer-unlit\"> colours only (no shading)</label> <button type=\"button\" id=\"viewer-reset\">reset view"
      "</button></div><p id=\"viewer-message\">Loading the mesh…</p></div>\n",
      Escape(d.mesh_file), static_cast<double>(d.mesh_glb->size()) / 1e6, Escape(ThreeVersion(assets_dir)));
  out += "<script type=\"application/octet-stream\" id=\"mesh-glb\">" + Base64(*d.mesh_glb) + "</script>\n";
  out += "<script type=\"importmap\">" + ModuleInliner(ThreeDir(assets_dir)).ImportMap().dump() + "</script>\n";
  out += "<script type=\"module\">\n" + viewer + "</script>\n";
  return out + "</section>\n";
}

}  // namespace report
}  // namespace recon
