// The depth_filter stage: one cache entry per decoded frame (filtered float32 EXR depth).
#pragma once

#include <map>
#include <memory>

#include "pipeline/stage/item_stage.h"
#include "stages/decode/decode_stage.h"
#include "stages/depth_filter/depth_filter.h"

namespace recon {

class DepthFilterStage {
 public:
  static constexpr const char* kName = "depth_filter";
  // 2: depth stored as a lossless RCDZ blob (depth.rcdz) instead of an uncompressed EXR.
  static constexpr int kVersion = 2;

  DepthFilterStage(RunContext* ctx, const DecodeStage& decode, const DepthFilterOptions& options);

  // Filters or verifies every decoded frame (nothing to do when the filter is disabled).
  void Run();

  // Filtered depth of a session frame (one of decode.good_frames()); the decoded depth when the
  // filter is disabled.
  cv::Mat Depth(size_t frame) const;
  // The key downstream stages depend on for this frame's depth.
  const Digest& key(size_t frame) const;

 private:
  struct Result {
    cv::Mat depth;
    DepthFilterStats stats;
  };
  size_t Item(size_t frame) const;

  const DecodeStage* decode_;
  DepthFilterOptions options_;
  std::map<size_t, size_t> item_of_frame_;
  std::unique_ptr<ItemStage<Result>> items_;
};

// What the per-frame stages after depth_filter read: decoded colour and filtered depth.
struct FrameInputs {
  const DecodeStage& decode;
  const DepthFilterStage& depth;
};

}  // namespace recon
