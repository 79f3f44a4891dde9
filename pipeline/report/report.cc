#include "pipeline/report/report.h"

#include <fmt/format.h>

#include <string>

#include "pipeline/core/fs.h"
#include "pipeline/report/html_sections.h"
#include "pipeline/report/html_util.h"
#include "pipeline/report/run_data.h"

namespace recon {
namespace {

constexpr const char* kStyle = R"css(
:root { --fg: #1d2330; --muted: #5c6370; --line: #d8dbe0; --accent: #1f5fbf; }
* { box-sizing: border-box; }
body { margin: 0; font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: var(--fg);
       background: #f6f7f9; }
main { max-width: 1220px; margin: 0 auto; padding: 12px 20px 40px; }
header h1 { font-size: 22px; margin: 8px 0 2px; }
.sub { color: var(--muted); margin: 0 0 8px; }
nav { position: sticky; top: 0; background: #f6f7f9ee; padding: 6px 0; border-bottom: 1px solid var(--line);
      z-index: 2; }
nav a { color: var(--accent); text-decoration: none; margin-right: 14px; }
section { background: #fff; border: 1px solid var(--line); border-radius: 6px; padding: 10px 16px 14px;
          margin: 14px 0; }
h2 { font-size: 17px; margin: 4px 0 10px; }
h3 { font-size: 14px; margin: 14px 0 6px; }
table { border-collapse: collapse; margin: 6px 0; }
th, td { border-bottom: 1px solid var(--line); padding: 3px 8px; text-align: left; vertical-align: top; }
th { background: #f0f2f5; font-weight: 600; }
table.num td { font-variant-numeric: tabular-nums; }
table.kv td:first-child { color: var(--muted); white-space: nowrap; }
td.text { max-width: 560px; font-size: 12px; }
tr.total td { font-weight: 600; }
tr.bad td { background: #fff0f0; }
tr.goodrow td { background: #effaf1; }
.k { color: var(--muted); }
.cols { display: flex; flex-wrap: wrap; gap: 24px; align-items: flex-start; }
.plots { display: flex; flex-wrap: wrap; gap: 12px; }
svg.plot { background: #fff; border: 1px solid #eceef1; }
svg text { font: 11px system-ui, sans-serif; fill: #333; }
svg text.plot-title { font-size: 13px; font-weight: 600; }
svg text.tick { fill: #666; }
.status.ok { color: #1a7f37; font-weight: 600; }
.status.bad { color: #c62828; font-weight: 600; }
.note { color: #8a5a00; background: #fff8e6; padding: 6px 10px; border-radius: 4px; }
.good { color: #1a7f37; }
.small { color: var(--muted); font-size: 12px; }
ul.notes { color: #8a5a00; font-size: 12px; }
.cache { display: inline-block; width: 60px; height: 9px; background: #f2a65a; border-radius: 2px; }
.cache span { display: block; height: 9px; background: #54a24b; border-radius: 2px; }
#viewer { position: relative; border: 1px solid var(--line); border-radius: 4px; overflow: hidden;
          background: #f3f4f6; min-height: 120px; }
#viewer canvas { display: block; }
.viewer-bar { position: absolute; top: 6px; left: 8px; background: #ffffffd0; padding: 2px 8px; border-radius: 4px;
              font-size: 12px; }
#viewer-message { padding: 10px; margin: 30px 0 0; }
footer { color: var(--muted); font-size: 12px; text-align: center; }
)css";

}  // namespace

std::string RenderReport(const fs::path& run_dir, const ReportOptions& options) {
  CheckReportAssets(options.assets_dir);
  const report::RunData d = report::LoadRunData(run_dir, options.embed_mesh, options.max_mesh_bytes);
  const std::string title = "recon report: " + report::JsonText(d.run, "run", run_dir.filename().string());
  std::string page = fmt::format(
      "<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
      "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>{}</title>\n"
      "<style>{}</style>\n</head>\n<body>\n<main>\n",
      report::Escape(title), kStyle);
  const std::string summary = report::SummarySection(d);
  // The header (first part of the summary) comes before the navigation bar.
  const size_t header_end = summary.find("</header>");
  const size_t split = header_end == std::string::npos ? 0 : header_end + 10;
  page += summary.substr(0, split);
  page += "<nav><a href=\"#summary\">Summary</a><a href=\"#trajectory\">Trajectory</a><a href=\"#errors\">Errors"
          "</a><a href=\"#stages\">Stages</a><a href=\"#registration\">Registration</a><a href=\"#loops\">Loop "
          "closures</a><a href=\"#mesh\">Mesh</a></nav>\n";
  page += summary.substr(split);
  page += report::TrajectorySection(d);
  page += report::ErrorsSection(d);
  page += report::StagesSection(d);
  page += report::RegistrationSection(d);
  page += report::LoopsSection(d);
  page += report::MeshSection(d, options.assets_dir);
  page += fmt::format("<footer>Written by <code>recon report</code> (recon {}) from {}.</footer>\n",
                      report::Escape(report::JsonText(d.run, "recon_version", "?")), report::Escape(run_dir.string()));
  return page + "</main>\n</body>\n</html>\n";
}

size_t WriteReport(const fs::path& run_dir, const fs::path& out, const ReportOptions& options) {
  const std::string page = RenderReport(run_dir, options);
  if (out.has_parent_path()) CreateDirectories(out.parent_path());
  WriteFileAtomic(out, page);
  return page.size();
}

}  // namespace recon
