#include "pipeline/stage/cached_item.h"

namespace recon {

SequentialStats::SequentialStats(RunContext* ctx, std::string stage, int version)
    : ctx_(ctx), stage_(std::move(stage)), version_(version) {}

void SequentialStats::Computed(bool damaged, bool forced, double seconds) {
  ++computed_;
  if (damaged) ++damaged_;
  if (forced) ++forced_;
  compute_seconds_ += seconds;
}

void SequentialStats::Add(const Digest& key, std::string label) {
  keys_.push_back(key.Hex());
  labels_.push_back(std::move(label));
}

void SequentialStats::Finish(double seconds) {
  StageStats& s = ctx_->Stats(stage_);
  std::lock_guard<std::mutex> lock(ctx_->stats_mutex());
  s.version = version_;
  s.items = keys_.size();
  s.hits = hits_;
  s.computed = computed_;
  s.damaged = damaged_;
  s.forced = forced_;
  s.compute_seconds = compute_seconds_;
  s.seconds = seconds;
  s.keys = keys_;
  s.labels = labels_;
  Hasher all;
  for (const std::string& k : keys_) all.Field(k);
  s.digest = all.Finish().Hex();
}

}  // namespace recon
