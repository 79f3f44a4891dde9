// `recon report`: one self-contained HTML page about a run folder (WORK/runs/NAME): summary and
// metrics, the trajectory against the ground truth (inline SVG), ATE / RPE over time, stage timings,
// registration and loop-closure statistics, and an interactive 3D view of mesh.glb (three.js). The
// page needs no network and no other file: the plots are inline SVG, three.js is inlined as ES
// modules in data: URLs behind an import map, the mesh is embedded as base64 (file:// pages may
// neither import modules from other files nor fetch them in Chromium).
#pragma once

#include <cstddef>
#include <filesystem>
#include <string>

namespace recon {

// Options of the report.
struct ReportOptions {
  // The viewer's asset folder: viewer.js and node_modules/three (installed by scripts/install-node-tools).
  std::filesystem::path assets_dir;
  bool embed_mesh = true;                  // embed mesh.glb for the 3D view when the run has one
  size_t max_mesh_bytes = size_t{96} << 20;  // a larger mesh.glb is not embedded (the page says so), bytes
};

// The asset folder to use: $RECON_REPORT_ASSETS when set, else pipeline/report/web of the source tree
// this library was built from.
std::filesystem::path DefaultReportAssetsDir();

// Throws IoError naming the missing file and saying to run scripts/install-node-tools when
// `assets_dir` lacks viewer.js or the three.js modules the page inlines.
void CheckReportAssets(const std::filesystem::path& assets_dir);

// The HTML page of the run folder `run_dir`. Throws InputError (naming the file) when run.json is
// missing or malformed, IoError when the assets are missing. Side files that are missing or
// unreadable (eval.json, edges.json, loops.json, pose_graph.json, mesh.glb, the ground truth) leave
// their sections with a note instead.
std::string RenderReport(const std::filesystem::path& run_dir, const ReportOptions& options);

// RenderReport written to `out` atomically (temporary name + rename); returns the page's size in
// bytes. Throws as RenderReport, and IoError when `out` cannot be written.
size_t WriteReport(const std::filesystem::path& run_dir, const std::filesystem::path& out,
                   const ReportOptions& options);

}  // namespace recon
