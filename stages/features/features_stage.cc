#include "stages/features/features_stage.h"

#include <fmt/format.h>

#include <stdexcept>

namespace recon {

std::string IntrinsicsKeyText(const Intrinsics& k) {
  return fmt::format("{}x{};{:.17g};{:.17g};{:.17g};{:.17g};{:.17g};{:.17g};{:.17g};{:.17g};{:.17g}", k.width,
                     k.height, k.fx, k.fy, k.cx, k.cy, k.dist[0], k.dist[1], k.dist[2], k.dist[3], k.dist[4]);
}

FeaturesStage::FeaturesStage(RunContext* ctx, const FrameInputs& in, const OrbOptions& options)
    : decode_(&in.decode), depth_(&in.depth), options_(options), intrinsics_(in.decode.intrinsics()),
      frames_(in.decode.good_frames()) {
  const DecodeStage& decode = in.decode;
  const DepthFilterStage& depth = in.depth;
  ItemStageDef<FrameFeatures> def;
  def.stage = kName;
  def.version = kVersion;
  const std::string canonical = CanonicalOf(options);
  const std::string camera = IntrinsicsKeyText(intrinsics_);  // back-projection depends on it
  for (size_t frame : frames_) {
    item_of_frame_[frame] = def.keys.size();
    KeyBuilder b(kName, kVersion);
    b.Options(canonical).Value("camera", camera).Input("colour", decode.key(frame)).Input("depth", depth.key(frame));
    def.keys.push_back(MakeKey(b));
    def.labels.push_back(fmt::format("frame {}", frame));
    def.frames.push_back(frame);
  }
  def.compute = [this](size_t i) {
    const size_t frame = frames_[i];
    return ExtractOrb(decode_->Colour(frame), depth_->Depth(frame), intrinsics_, options_);
  };
  def.save = [](const FrameFeatures& f, EntryWriter* w) {
    w->AddFile("orb.bin", EncodeFeatures(f));
    w->SetMeta({{"keypoints", f.size()}, {"with_depth", f.WithDepth()}});
  };
  def.load = [](const CacheEntry& e) {
    FrameFeatures f;
    std::string error;
    if (!DecodeFeatures(e.File("orb.bin"), &f, &error)) throw std::runtime_error("orb.bin: " + error);
    return f;
  };
  items_ = std::make_unique<ItemStage<FrameFeatures>>(ctx, std::move(def));
}

void FeaturesStage::Run() { items_->Run(); }

size_t FeaturesStage::Item(size_t frame) const {
  const auto it = item_of_frame_.find(frame);
  if (it == item_of_frame_.end()) throw std::logic_error(fmt::format("features: frame {} has no features", frame));
  return it->second;
}

}  // namespace recon
