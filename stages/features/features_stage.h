// The features stage (2D part): ORB keypoints, descriptors and back-projected 3D points per frame,
// cached as a versioned binary blob.
#pragma once

#include <map>
#include <memory>
#include <vector>

#include "pipeline/stage/item_stage.h"
#include "stages/decode/decode_stage.h"
#include "stages/depth_filter/depth_filter_stage.h"
#include "stages/features/orb_features.h"

namespace recon {

class FeaturesStage {
 public:
  static constexpr const char* kName = "features";
  static constexpr int kVersion = 1;

  FeaturesStage(RunContext* ctx, const FrameInputs& in, const OrbOptions& options);

  void Run();

  // Session frame indices with features (decode's good frames), in time order.
  const std::vector<size_t>& frames() const { return frames_; }
  FrameFeatures Get(size_t frame) const { return items_->Get(Item(frame)); }
  const Digest& key(size_t frame) const { return items_->key(Item(frame)); }
  const Intrinsics& intrinsics() const { return intrinsics_; }

 private:
  size_t Item(size_t frame) const;

  const DecodeStage* decode_;
  const DepthFilterStage* depth_;
  OrbOptions options_;
  Intrinsics intrinsics_;
  std::vector<size_t> frames_;
  std::map<size_t, size_t> item_of_frame_;
  std::unique_ptr<ItemStage<FrameFeatures>> items_;
};

// Canonical text of intrinsics for cache keys (17 significant digits).
std::string IntrinsicsKeyText(const Intrinsics& k);

}  // namespace recon
