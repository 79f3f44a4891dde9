// The decode stage: one cache entry per frame (float32 EXR depth in metres, undistorted colour as a
// zstd-compressed image blob).
#pragma once

#include <memory>
#include <vector>

#include "pipeline/stage/item_stage.h"
#include "stages/decode/frame_decoder.h"
#include "stages/decode/session.h"

namespace recon {

class DecodeStage {
 public:
  static constexpr const char* kName = "decode";
  // 2: depth stored as a lossless RCDZ blob (depth.rcdz), colour as predicted planes.
  static constexpr int kVersion = 3;

  // Computes the frame keys: content hashes of each frame's files plus what decoding depends on.
  DecodeStage(RunContext* ctx, const SessionInfo& session, const DecodeOptions& options);

  // Decodes or verifies every frame. Undecodable frames are failures of this stage; with
  // on_bad_frame = fail the first one is thrown as an InputError, with skip they are reported.
  void Run();

  const SessionInfo& session() const { return *session_; }
  const Intrinsics& intrinsics() const { return decoder_.output_intrinsics(); }
  // Session frame indices that decoded, in time order: the frames every later stage works on.
  const std::vector<size_t>& good_frames() const { return good_; }
  // Skipped frames with the reason (empty unless on_bad_frame = skip).
  const std::vector<StageStats::Failure>& skipped() const { return skipped_; }

  size_t size() const { return items_->size(); }
  const Digest& key(size_t frame) const { return items_->key(frame); }
  DecodedFrame Get(size_t frame) const { return items_->Get(frame); }
  // Depth only (skips decoding the colour image).
  cv::Mat Depth(size_t frame) const;
  // Colour only (skips decoding the depth image).
  cv::Mat Colour(size_t frame) const;

 private:
  const SessionInfo* session_;
  DecodeOptions options_;
  FrameDecoder decoder_;
  RunContext* ctx_;
  std::unique_ptr<ItemStage<DecodedFrame>> items_;
  std::vector<size_t> good_;
  std::vector<StageStats::Failure> skipped_;
};

}  // namespace recon
