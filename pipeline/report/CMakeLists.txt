# recon_report: the self-contained HTML report of a run folder (`recon report`). The 3D view inlines
# three.js from web/node_modules (installed by scripts/install-node-tools with `npm ci`); the library
# finds web/ in this source tree unless RECON_REPORT_ASSETS says otherwise.
recon_add_module(recon_report
  SOURCES report.cc run_data.cc summary_sections.cc trajectory_sections.cc graph_sections.cc viewer_assets.cc
          svg_plots.cc html_util.cc
  PUBLIC_DEPS recon_core recon_eval recon_manifest nlohmann_json::nlohmann_json
  PRIVATE_DEPS fmt::fmt)
target_compile_definitions(recon_report PRIVATE RECON_REPORT_ASSETS_DEFAULT="${CMAKE_CURRENT_SOURCE_DIR}/web")
