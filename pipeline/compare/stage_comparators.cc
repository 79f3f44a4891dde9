// The comparator table, the helpers the comparators share, and the per-frame stages: decode,
// depth_filter, features (ORB) and features_3d (keyframe clouds).
#include "pipeline/compare/stage_comparators.h"

#include <fmt/format.h>

#include <cmath>
#include <map>
#include <opencv2/core.hpp>

#include "pipeline/core/cloud_blob.h"
#include "pipeline/core/features_blob.h"
#include "pipeline/core/hash.h"
#include "pipeline/core/image_io.h"

namespace recon {

std::map<std::string, StageComparator> StageComparators() {
  return {{"decode", CompareDecode},
          {"depth_filter", CompareDepthFilter},
          {"features", CompareFeatures},
          {"features_3d", CompareFeatures3d},
          {"registration", CompareRegistration},
          {"loop_closure", CompareLoopClosure},
          {"optimisation", CompareOptimisation},
          {"export", CompareExport}};
}

std::vector<std::pair<std::string, std::string>> StageItems(const nlohmann::json& stage) {
  std::vector<std::pair<std::string, std::string>> out;
  if (!stage.is_object() || !stage.contains("keys") || !stage["keys"].is_array()) return out;
  const nlohmann::json& keys = stage["keys"];
  const nlohmann::json labels = stage.value("labels", nlohmann::json::array());
  for (size_t i = 0; i < keys.size(); ++i) {
    const std::string label =
        i < labels.size() && labels[i].is_string() ? labels[i].get<std::string>() : fmt::format("item {}", i);
    out.emplace_back(label, keys[i].is_string() ? keys[i].get<std::string>() : "");
  }
  return out;
}

std::vector<MatchedItem> MatchItemsByLabel(const nlohmann::json& stage_a, const nlohmann::json& stage_b) {
  std::map<std::string, std::string> b;
  for (const auto& [label, key] : StageItems(stage_b)) b.emplace(label, key);
  std::vector<MatchedItem> out;
  for (const auto& [label, key] : StageItems(stage_a)) {
    const auto it = b.find(label);
    if (it != b.end()) out.push_back({label, key, it->second});
  }
  return out;
}

std::vector<size_t> EvenSample(size_t n, size_t max) {
  std::vector<size_t> out;
  if (n == 0 || max == 0) return out;
  if (n <= max) {
    for (size_t i = 0; i < n; ++i) out.push_back(i);
    return out;
  }
  for (size_t k = 0; k < max; ++k)
    out.push_back(max == 1 ? 0 : static_cast<size_t>(std::llround(static_cast<double>(k) * (n - 1) / (max - 1))));
  return out;
}

std::optional<CacheEntry> LoadEntry(const Cache* cache, const std::string& stage, const std::string& key_hex) {
  Digest key;
  if (cache == nullptr || !Digest::FromHex(key_hex, &key)) return std::nullopt;
  return cache->Lookup(stage, key);
}

std::string Num(double v, int decimals) { return fmt::format("{:.{}f}", v, decimals); }

CompareRow NumberRow(const std::string& label, std::optional<double> a, std::optional<double> b, int decimals,
                     const std::string& unit) {
  auto text = [&](std::optional<double> v) { return v ? Num(*v, decimals) + unit : std::string("-"); };
  CompareRow row{label, text(a), text(b), ""};
  if (a && b && text(a) != text(b)) {
    row.note = fmt::format("{:+.{}f}{}", *b - *a, decimals, unit);
    if (*a != 0) row.note += fmt::format(" ({:+.1f} %)", 100.0 * (*b - *a) / std::fabs(*a));
  }
  return row;
}

namespace {

std::optional<double> JsonNumber(const nlohmann::json& j, const char* key) {
  if (j.is_object() && j.contains(key) && j[key].is_number()) return j[key].get<double>();
  return std::nullopt;
}

bool ValidDepth(float d) { return std::isfinite(d) && d > 0.0f; }

// Pixel statistics of one depth pair.
struct DepthDiff {
  double valid_union = 0, changed = 0, both_valid = 0, sum_abs = 0, valid_a = 0, valid_b = 0;
  void Add(const cv::Mat& a, const cv::Mat& b, double threshold) {
    for (int y = 0; y < a.rows; ++y) {
      const float* pa = a.ptr<float>(y);
      const float* pb = b.ptr<float>(y);
      for (int x = 0; x < a.cols; ++x) {
        const bool va = ValidDepth(pa[x]), vb = ValidDepth(pb[x]);
        valid_a += va;
        valid_b += vb;
        if (!va && !vb) continue;
        ++valid_union;
        if (va && vb) {
          const double d = std::fabs(static_cast<double>(pa[x]) - pb[x]);
          ++both_valid;
          sum_abs += d;
          if (d > threshold) ++changed;
        } else {
          ++changed;  // valid on one side only
        }
      }
    }
  }
};

// Depth as the entry holds it: an RCDZ blob, or (entries of stage version 1) an uncompressed EXR.
bool LoadDepth(const std::optional<CacheEntry>& e, cv::Mat* depth) {
  if (!e) return false;
  std::string error;
  if (e->Has("depth.rcdz")) return DecodeDepthBlob(e->File("depth.rcdz"), depth, &error);
  return e->Has("depth.exr") && DecodeDepthExr(e->File("depth.exr"), depth, &error);
}

// A per-item count (keypoints, points) read from sampled cache entries of both runs.
struct CountStats {
  double sum_a = 0, sum_b = 0, sum_extra_a = 0, sum_extra_b = 0;
  size_t compared = 0, differ = 0, missing = 0;
};

template <class Count>
CountStats SampleCounts(const StageInputs& in, const std::string& stage, const Count& count) {
  CountStats s;
  const std::vector<MatchedItem> items = MatchItemsByLabel(in.stage_a, in.stage_b);
  for (size_t idx : EvenSample(items.size(), static_cast<size_t>(in.options.max_items))) {
    const MatchedItem& m = items[idx];
    const auto ea = LoadEntry(in.cache_a, stage, m.key_a);
    const auto eb = m.key_a == m.key_b ? ea : LoadEntry(in.cache_b, stage, m.key_b);
    std::pair<double, double> ca, cb;
    if (!ea || !eb || !count(*ea, &ca) || !count(*eb, &cb)) {
      ++s.missing;
      continue;
    }
    ++s.compared;
    s.sum_a += ca.first;
    s.sum_b += cb.first;
    s.sum_extra_a += ca.second;
    s.sum_extra_b += cb.second;
    if (ca != cb) ++s.differ;
  }
  return s;
}

void AddCountRows(const CountStats& s, const std::string& what, const std::string& extra, size_t matched,
                  StageComparison* out) {
  if (s.compared == 0) {
    out->notes.push_back("no cache entries could be read: compared by keys only");
    return;
  }
  const double n = static_cast<double>(s.compared);
  out->rows.push_back(NumberRow(what + " (mean)", s.sum_a / n, s.sum_b / n, 1));
  if (!extra.empty()) out->rows.push_back(NumberRow(extra + " (mean)", s.sum_extra_a / n, s.sum_extra_b / n, 1));
  out->rows.push_back({"items whose count differs", fmt::format("{} of {}", s.differ, s.compared), "", ""});
  out->values["count_mean_a"] = s.sum_a / n;
  out->values["count_mean_b"] = s.sum_b / n;
  out->values["items_count_differs"] = s.differ;
  if (s.compared < matched)
    out->notes.push_back(fmt::format("sampled {} of {} items (evenly spread)", s.compared, matched));
  if (s.missing > 0) out->notes.push_back(fmt::format("{} sampled items not readable from the cache", s.missing));
}

}  // namespace

void CompareDecode(const StageInputs& in, StageComparison* out) {
  out->rows.push_back(NumberRow("frames", static_cast<double>(out->items_a), static_cast<double>(out->items_b), 0));
  out->rows.push_back(
      NumberRow("frames used", JsonNumber(in.a.manifest, "frames_used"), JsonNumber(in.b.manifest, "frames_used"), 0));
  const auto skipped = [](const RunInfo& r) -> std::optional<double> {
    const nlohmann::json s = r.manifest.value("skipped_frames", nlohmann::json());
    if (!s.is_array()) return std::nullopt;
    return static_cast<double>(s.size());
  };
  out->rows.push_back(NumberRow("skipped frames", skipped(in.a), skipped(in.b), 0));
  out->values["frames_a"] = out->items_a;
  out->values["frames_b"] = out->items_b;
  out->values["frames_differ"] = out->differing_items;
  out->notes.push_back(out->identical() ? "identical decoded frames (same keys)"
                                        : fmt::format("{} frame(s) decoded differently", out->differing_items));
}

void CompareDepthFilter(const StageInputs& in, StageComparison* out) {
  out->rows.push_back(NumberRow("frames", static_cast<double>(out->items_a), static_cast<double>(out->items_b), 0));
  if (out->identical()) {
    out->values["changed_fraction"] = 0.0;
    out->values["mean_abs_m"] = 0.0;
    out->notes.push_back("identical filtered depth (same keys)");
    return;
  }
  const std::vector<MatchedItem> items = MatchItemsByLabel(in.stage_a, in.stage_b);
  DepthDiff diff;
  size_t compared = 0, missing = 0;
  for (size_t idx : EvenSample(items.size(), static_cast<size_t>(in.options.depth_frames))) {
    const MatchedItem& m = items[idx];
    cv::Mat da, db;
    const auto ea = LoadEntry(in.cache_a, "depth_filter", m.key_a);
    if (!LoadDepth(ea, &da)) {
      ++missing;
      continue;
    }
    if (m.key_a == m.key_b) {
      db = da;
    } else if (!LoadDepth(LoadEntry(in.cache_b, "depth_filter", m.key_b), &db) || db.size() != da.size()) {
      ++missing;
      continue;
    }
    diff.Add(da, db, in.options.depth_change_m);
    ++compared;
  }
  if (compared == 0) {
    out->notes.push_back("no depth entries could be read from the caches: compared by keys only");
    return;
  }
  const double changed = diff.valid_union > 0 ? diff.changed / diff.valid_union : 0.0;
  const double mean_abs = diff.both_valid > 0 ? diff.sum_abs / diff.both_valid : 0.0;
  // Small changes (a filter option that touches only peaks) stay visible: significant digits, and the count.
  out->rows.push_back({fmt::format("valid pixels changed (|d| > {} mm)", in.options.depth_change_m * 1000),
                       fmt::format("{:.3g} %", 100.0 * changed), "",
                       fmt::format("{:.0f} of {:.0f} px", diff.changed, diff.valid_union)});
  out->rows.push_back(
      {"mean |depth A - depth B|", fmt::format("{:.3g} mm", mean_abs * 1000), "", "over pixels valid in both"});
  out->rows.push_back(NumberRow("valid pixels per frame", diff.valid_a / compared, diff.valid_b / compared, 0));
  out->values["changed_fraction"] = changed;
  out->values["mean_abs_m"] = mean_abs;
  out->values["frames_compared"] = compared;
  out->notes.push_back(fmt::format("{} of {} frames compared pixel by pixel{}", compared, items.size(),
                                   compared < items.size() ? " (sampled evenly, for speed)" : ""));
  if (missing > 0) out->notes.push_back(fmt::format("{} sampled frames not readable from the cache", missing));
}

void CompareFeatures(const StageInputs& in, StageComparison* out) {
  if (out->identical()) {
    out->notes.push_back("identical features (same keys)");
    return;
  }
  const CountStats s = SampleCounts(in, "features", [](const CacheEntry& e, std::pair<double, double>* c) {
    FrameFeatures f;
    std::string error;
    if (!e.Has("orb.bin") || !DecodeFeatures(e.File("orb.bin"), &f, &error)) return false;
    *c = {static_cast<double>(f.size()), static_cast<double>(f.WithDepth())};
    return true;
  });
  AddCountRows(s, "keypoints per frame", "keypoints with depth", MatchItemsByLabel(in.stage_a, in.stage_b).size(), out);
}

void CompareFeatures3d(const StageInputs& in, StageComparison* out) {
  out->rows.push_back(NumberRow("clouds", static_cast<double>(out->items_a), static_cast<double>(out->items_b), 0));
  if (out->identical()) {
    out->notes.push_back("identical clouds (same keys)");
    return;
  }
  const CountStats s = SampleCounts(in, "features_3d", [](const CacheEntry& e, std::pair<double, double>* c) {
    CloudFeatures cloud;
    std::string error;
    if (!e.Has("cloud.bin") || !DecodeCloud(e.File("cloud.bin"), &cloud, &error)) return false;
    *c = {static_cast<double>(cloud.size()), cloud.voxel_size};
    return true;
  });
  AddCountRows(s, "points per cloud", "", MatchItemsByLabel(in.stage_a, in.stage_b).size(), out);
}

}  // namespace recon
