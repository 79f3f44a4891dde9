// The features stage, 3D part: per keyframe (every `cloud.every`-th frame), the voxel-downsampled
// coloured cloud with normals, intensity gradients and FPFH, cached as a versioned blob.
#pragma once

#include <map>
#include <memory>
#include <optional>
#include <vector>

#include "pipeline/stage/item_stage.h"
#include "stages/decode/decode_stage.h"
#include "stages/depth_filter/depth_filter_stage.h"
#include "stages/features/cloud_features.h"

namespace recon {

// The 3D features' options, and whether registration needs them at all (registration.mode 2d does not:
// then the stage has no items).
struct CloudStageConfig {
  CloudOptions cloud;
  bool needed = true;
};

class CloudStage {
 public:
  static constexpr const char* kName = "features_3d";
  static constexpr int kVersion = 2;  // 2: FPFH on demand (blob v2)

  CloudStage(RunContext* ctx, const FrameInputs& in, const CloudStageConfig& config);

  void Run();

  // Whether a session frame has a cloud (a keyframe of the 3D path).
  bool Has(size_t frame) const { return item_of_frame_.count(frame) > 0; }
  CloudFeatures Get(size_t frame) const { return items_->Get(Item(frame)); }
  const Digest& key(size_t frame) const { return items_->key(Item(frame)); }
  const CloudOptions& options() const { return options_; }

 private:
  size_t Item(size_t frame) const;

  const DecodeStage* decode_;
  const DepthFilterStage* depth_;
  CloudOptions options_;
  std::vector<size_t> frames_;
  std::map<size_t, size_t> item_of_frame_;
  std::unique_ptr<ItemStage<CloudFeatures>> items_;
};

}  // namespace recon
