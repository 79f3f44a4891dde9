// One cached item computed on demand, for stages whose items depend on each other and so run in
// order (registration's chain of frame pairs). Counts go into the stage's StageStats.
#pragma once

#include <chrono>
#include <functional>
#include <string>

#include "pipeline/cache/cache.h"
#include "pipeline/stage/context.h"

namespace recon {

// Accumulates a sequential stage's statistics and writes them into its StageStats record.
class SequentialStats {
 public:
  SequentialStats(RunContext* ctx, std::string stage, int version);
  void Hit() { ++hits_; }
  void Computed(bool damaged, bool forced, double seconds);
  void Add(const Digest& key, std::string label);
  // Writes the counts, keys and digest (call once, at the end of the stage).
  void Finish(double seconds);

 private:
  RunContext* ctx_;
  std::string stage_;
  int version_;
  size_t hits_ = 0, computed_ = 0, damaged_ = 0, forced_ = 0;
  double compute_seconds_ = 0;
  std::vector<std::string> keys_, labels_;
};

// The item's value from its entry, or computed, stored and returned (always computed when the stage
// is forced). A damaged entry is recomputed.
// `hit` (optional) tells whether the value came from the cache.
template <class T>
T GetOrCompute(RunContext* ctx, const std::string& stage, int version, const StageKey& key,
               const std::function<T()>& compute, const std::function<void(const T&, EntryWriter*)>& save,
               const std::function<T(const CacheEntry&)>& load, SequentialStats* stats, bool* hit = nullptr) {
  const bool forced = ctx->Forced(stage);
  bool damaged = false;
  if (hit != nullptr) *hit = false;
  if (!forced) {
    if (auto entry = ctx->cache().Lookup(stage, key.digest, Cache::Load::kKeepFiles, &damaged)) {
      try {
        T value = load(*entry);
        stats->Hit();
        if (hit != nullptr) *hit = true;
        return value;
      } catch (const std::exception& e) {
        ctx->cache().Discard(stage, key.digest, std::string("cannot decode: ") + e.what());
        damaged = true;
      }
    }
  }
  const auto t0 = std::chrono::steady_clock::now();
  T value = compute();
  auto writer = ctx->cache().Create(stage, key, version);
  save(value, writer.get());
  writer->Commit(forced);
  stats->Computed(damaged, forced, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return value;
}

}  // namespace recon
