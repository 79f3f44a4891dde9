#include "stages/features/cloud_stage.h"

#include <fmt/format.h>

#include <stdexcept>

#include "stages/features/features_stage.h"

namespace recon {

CloudStage::CloudStage(RunContext* ctx, const FrameInputs& in, const CloudStageConfig& config)
    : decode_(&in.decode), depth_(&in.depth), options_(config.cloud) {
  const DecodeStage& decode = in.decode;
  const DepthFilterStage& depth = in.depth;
  const CloudOptions& options = config.cloud;
  const bool enabled = config.needed;
  ItemStageDef<CloudFeatures> def;
  def.stage = kName;
  def.version = kVersion;
  const std::string canonical = CanonicalOf(options);
  const std::string camera = IntrinsicsKeyText(decode.intrinsics());
  const auto& good = decode.good_frames();
  // Every k-th of the session's good frames (a shard starts counting where its first frame would be).
  const size_t every = static_cast<size_t>(options.every);
  const size_t first = (every - decode.good_index_offset() % every) % every;
  for (size_t k = first; enabled && k < good.size(); k += every) {
    const size_t frame = good[k];
    item_of_frame_[frame] = def.keys.size();
    frames_.push_back(frame);
    KeyBuilder b(kName, kVersion);
    b.Options(canonical).Value("camera", camera).Input("colour", decode.key(frame)).Input("depth", depth.key(frame));
    def.keys.push_back(MakeKey(b));
    def.labels.push_back(fmt::format("frame {}", frame));
    def.frames.push_back(frame);
  }
  def.compute = [this](size_t i) {
    const size_t frame = frames_[i];
    return ComputeCloudFeatures(decode_->Colour(frame), depth_->Depth(frame), decode_->intrinsics(), options_);
  };
  def.save = [](const CloudFeatures& c, EntryWriter* w) {
    w->AddFile("cloud.bin", EncodeCloud(c));
    w->SetMeta({{"points", c.size()}, {"voxel_size", c.voxel_size}});
  };
  def.load = [](const CacheEntry& e) {
    CloudFeatures c;
    std::string error;
    if (!DecodeCloud(e.File("cloud.bin"), &c, &error)) throw std::runtime_error("cloud.bin: " + error);
    return c;
  };
  items_ = std::make_unique<ItemStage<CloudFeatures>>(ctx, std::move(def));
}

void CloudStage::Run() { items_->Run(); }

size_t CloudStage::Item(size_t frame) const {
  const auto it = item_of_frame_.find(frame);
  if (it == item_of_frame_.end()) throw std::logic_error(fmt::format("features_3d: frame {} has no cloud", frame));
  return it->second;
}

}  // namespace recon
