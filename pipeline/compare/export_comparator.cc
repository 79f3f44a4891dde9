// The export comparator: the meshes (vertex and triangle counts, Chamfer distance between their
// vertices in both directions) and the OctoMaps (occupied-voxel IoU) in the two run folders.
#include <fmt/format.h>

#include <algorithm>
#include <filesystem>

#include "pipeline/compare/geometry_compare.h"
#include "pipeline/compare/stage_comparators.h"

namespace recon {
namespace {

// The run's output with extension `ext` (as run.json "outputs" names it), else `fallback`.
std::filesystem::path OutputFile(const RunInfo& run, const std::string& ext, const std::string& fallback) {
  const nlohmann::json outputs = run.manifest.value("outputs", nlohmann::json::object());
  if (outputs.is_object())
    for (const auto& [name, file] : outputs.items()) {
      if (!file.is_string()) continue;
      const std::string f = file.get<std::string>();
      if (f.size() > ext.size() && f.compare(f.size() - ext.size(), ext.size(), ext) == 0) return run.dir / f;
    }
  return run.dir / fallback;
}

std::string Missing(const std::filesystem::path& a, const std::filesystem::path& b) {
  const bool ha = std::filesystem::exists(a), hb = std::filesystem::exists(b);
  if (ha && hb) return "";
  return !ha && !hb ? "neither run" : ha ? "B" : "A";
}

void CompareMeshes(const StageInputs& in, StageComparison* out) {
  const auto fa = OutputFile(in.a, ".glb", "mesh.glb"), fb = OutputFile(in.b, ".glb", "mesh.glb");
  if (const std::string missing = Missing(fa, fb); !missing.empty()) {
    out->notes.push_back(fmt::format("{} missing in {}: meshes not compared", fa.filename().string(), missing));
    return;
  }
  MeshVertices ma, mb;
  std::string error;
  if (!LoadGltfVertices(fa, &ma, &error) || !LoadGltfVertices(fb, &mb, &error)) {
    out->notes.push_back("mesh not readable: " + error);
    return;
  }
  out->rows.push_back(
      NumberRow("mesh vertices", static_cast<double>(ma.vertices.size()), static_cast<double>(mb.vertices.size()), 0));
  out->rows.push_back(
      NumberRow("mesh triangles", static_cast<double>(ma.triangles), static_cast<double>(mb.triangles), 0));
  out->values["vertices_a"] = ma.vertices.size();
  out->values["vertices_b"] = mb.vertices.size();
  out->values["triangles_a"] = ma.triangles;
  out->values["triangles_b"] = mb.triangles;
  if (ma.vertices.empty() || mb.vertices.empty()) {
    out->notes.push_back("a mesh has no vertices: no Chamfer distance");
    return;
  }
  const DistanceStats ab = NearestDistances(ma.vertices, mb.vertices, in.options.chamfer_points);
  const DistanceStats ba = NearestDistances(mb.vertices, ma.vertices, in.options.chamfer_points);
  out->rows.push_back({"Chamfer A->B (vertices)",
                       fmt::format("mean {:.2f} mm, p95 {:.2f} mm", ab.mean * 1000, ab.p95 * 1000), "",
                       fmt::format("max {:.2f} mm", ab.max * 1000)});
  out->rows.push_back({"Chamfer B->A (vertices)",
                       fmt::format("mean {:.2f} mm, p95 {:.2f} mm", ba.mean * 1000, ba.p95 * 1000), "",
                       fmt::format("max {:.2f} mm", ba.max * 1000)});
  out->values["chamfer_ab_mean_m"] = ab.mean;
  out->values["chamfer_ab_p95_m"] = ab.p95;
  out->values["chamfer_ba_mean_m"] = ba.mean;
  out->values["chamfer_ba_p95_m"] = ba.p95;
  out->values["chamfer_mean_m"] = 0.5 * (ab.mean + ba.mean);
  out->values["chamfer_p95_m"] = std::max(ab.p95, ba.p95);
  if (ab.count < ma.vertices.size() || ba.count < mb.vertices.size())
    out->notes.push_back(fmt::format("Chamfer over {} / {} sampled vertices", ab.count, ba.count));
}

void CompareOctomaps(const StageInputs& in, StageComparison* out) {
  const auto fa = OutputFile(in.a, ".bt", "map.bt"), fb = OutputFile(in.b, ".bt", "map.bt");
  if (const std::string missing = Missing(fa, fb); !missing.empty()) {
    out->notes.push_back(fmt::format("{} missing in {}: occupancy maps not compared", fa.filename().string(), missing));
    return;
  }
  OccupiedVoxels va, vb;
  std::string error;
  if (!LoadOccupiedVoxels(fa, &va, &error) || !LoadOccupiedVoxels(fb, &vb, &error)) {
    out->notes.push_back("occupancy map not readable: " + error);
    return;
  }
  const VoxelOverlap o = CompareOccupancy(va, vb);
  out->rows.push_back(
      NumberRow("occupied voxels", static_cast<double>(o.occupied_a), static_cast<double>(o.occupied_b), 0));
  out->rows.push_back(
      {"occupied in both", std::to_string(o.both), "", fmt::format("on a {:.3f} m grid", o.resolution)});
  out->rows.push_back({"occupied-voxel IoU", Num(o.Iou(), 4), "", ""});
  if (va.resolution != vb.resolution)
    out->notes.push_back(fmt::format("map resolutions differ ({} m vs {} m): compared on the coarser grid",
                                     va.resolution, vb.resolution));
  out->values["occupied_a"] = o.occupied_a;
  out->values["occupied_b"] = o.occupied_b;
  out->values["octomap_iou"] = o.Iou();
}

}  // namespace

void CompareExport(const StageInputs& in, StageComparison* out) {
  CompareMeshes(in, out);
  CompareOctomaps(in, out);
}

}  // namespace recon
