// The decode stage: one cache entry per frame (float32 EXR depth in metres, undistorted colour as a
// zstd-compressed image blob).
#pragma once

#include <cstddef>
#include <memory>
#include <optional>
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
  // With `range`, only those frames are keyed and decoded: the frames of one shard.
  DecodeStage(RunContext* ctx, const SessionInfo& session, const DecodeOptions& options,
              std::optional<FrameRange> range = std::nullopt);

  // Decodes or verifies every frame. Undecodable frames are failures of this stage; with
  // on_bad_frame = fail the first one is thrown as an InputError, with skip they are reported.
  void Run();

  const SessionInfo& session() const { return *session_; }
  const Intrinsics& intrinsics() const { return decoder_.output_intrinsics(); }
  // Session frame indices that decoded, in time order: the frames every later stage works on.
  const std::vector<size_t>& good_frames() const { return good_; }
  // Skipped frames with the reason (empty unless on_bad_frame = skip).
  const std::vector<StageStats::Failure>& skipped() const { return skipped_; }
  // What good_frames()[0] is counted as among the whole session's good frames, for the stages that
  // take every k-th one: 0, or a shard's first frame (assuming the frames before it decode; when
  // one does not, the shard's selection is off by one and the full run computes the difference).
  size_t good_index_offset() const { return first_; }

  // Frames keyed (the session's, or the shard's).
  size_t size() const { return items_->size(); }
  const Digest& key(size_t frame) const { return items_->key(Item(frame)); }
  DecodedFrame Get(size_t frame) const { return items_->Get(Item(frame)); }
  // Depth only (skips decoding the colour image).
  cv::Mat Depth(size_t frame) const;
  // Colour only (skips decoding the depth image).
  cv::Mat Colour(size_t frame) const;

 private:
  // The item of session frame `frame`; std::logic_error outside the range.
  size_t Item(size_t frame) const;

  const SessionInfo* session_;
  DecodeOptions options_;
  size_t first_ = 0;  // session frame of item 0
  FrameDecoder decoder_;
  RunContext* ctx_;
  std::unique_ptr<ItemStage<DecodedFrame>> items_;
  std::vector<size_t> good_;
  std::vector<StageStats::Failure> skipped_;
};

}  // namespace recon
