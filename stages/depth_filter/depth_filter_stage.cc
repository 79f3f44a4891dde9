#include "stages/depth_filter/depth_filter_stage.h"

#include <fmt/format.h>

#include <stdexcept>

#include "pipeline/core/image_io.h"

namespace recon {

DepthFilterStage::DepthFilterStage(RunContext* ctx, const DecodeStage& decode, const DepthFilterOptions& options)
    : decode_(&decode), options_(options) {
  ItemStageDef<Result> def;
  def.stage = kName;
  def.version = kVersion;
  const std::string canonical = CanonicalOf(options);
  if (options.enabled) {
    for (size_t frame : decode.good_frames()) {
      item_of_frame_[frame] = def.keys.size();
      KeyBuilder b(kName, kVersion);
      b.Options(canonical).Input("decode", decode.key(frame));
      def.keys.push_back(MakeKey(b));
      def.labels.push_back(fmt::format("frame {}", frame));
      def.frames.push_back(frame);
    }
  }
  std::vector<size_t> frames = decode.good_frames();
  def.compute = [this, frames](size_t i) {
    Result r;
    r.depth = FilterDepth(decode_->Depth(frames[i]), options_, &r.stats);
    return r;
  };
  def.save = [scale = decode.session().depth_scale](const Result& r, EntryWriter* w) {
    w->AddFile("depth.rcdz", EncodeDepthBlob(r.depth, scale));
    const DepthFilterStats& s = r.stats;
    w->SetMeta({{"valid_in", s.valid_in},
                {"valid_out", s.valid_out},
                {"peaks_replaced", s.peaks_replaced},
                {"peaks_invalidated", s.peaks_invalidated},
                {"holes_filled", s.holes_filled},
                {"out_of_range", s.out_of_range}});
  };
  def.load = [](const CacheEntry& e) {
    Result r;
    std::string error;
    if (!DecodeDepthBlob(e.File("depth.rcdz"), &r.depth, &error)) throw std::runtime_error("depth.rcdz: " + error);
    return r;
  };
  items_ = std::make_unique<ItemStage<Result>>(ctx, std::move(def));
}

void DepthFilterStage::Run() { items_->Run(); }

size_t DepthFilterStage::Item(size_t frame) const {
  const auto it = item_of_frame_.find(frame);
  if (it == item_of_frame_.end()) throw std::logic_error(fmt::format("depth_filter: frame {} was not decoded", frame));
  return it->second;
}

cv::Mat DepthFilterStage::Depth(size_t frame) const {
  if (!options_.enabled) return decode_->Depth(frame);
  return items_->Get(Item(frame)).depth;
}

const Digest& DepthFilterStage::key(size_t frame) const {
  if (!options_.enabled) return decode_->key(frame);
  return items_->key(Item(frame));
}

}  // namespace recon
