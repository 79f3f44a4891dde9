// A stage made of independent items (frames, frame pairs, or one session-wide item), each with its
// own cache entry. Run() makes sure every item has a valid entry, computing the missing ones in
// parallel; Get(i) then streams an item's result back from its entry, so that no stage has to keep
// the whole session in memory.
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/cache/cache.h"
#include "pipeline/core/error.h"
#include "pipeline/stage/context.h"
#include "pipeline/stage/progress.h"

namespace recon {

// How one stage computes, stores and loads an item of type T.
template <class T>
struct ItemStageDef {
  std::string stage;                                   // cache folder name and stats label
  int version = 1;                                     // bump when results change for equal inputs
  std::vector<StageKey> keys;                          // one per item
  std::vector<std::string> labels;                     // one per item, for messages ("frame 12")
  std::vector<size_t> frames;                          // optional, one per item: the frame whose share
                                                       // of the work the item is (timings.json)
  std::function<T(size_t)> compute;                    // may call upstream stages' Get()
  std::function<void(const T&, EntryWriter*)> save;    // files + meta of the entry
  std::function<T(const CacheEntry&)> load;            // inverse of save; throws if undecodable
};

template <class T>
class ItemStage {
 public:
  ItemStage(RunContext* ctx, ItemStageDef<T> def) : ctx_(ctx), def_(std::move(def)) {
    failures_.resize(def_.keys.size());
  }

  size_t size() const { return def_.keys.size(); }
  const Digest& key(size_t i) const { return def_.keys[i].digest; }
  const std::string& label(size_t i) const { return def_.labels[i]; }
  // False when the item failed with an input error in Run() (reason in failure(i)).
  bool ok(size_t i) const { return !failures_[i].has_value(); }
  const std::optional<std::string>& failure(size_t i) const { return failures_[i]; }

  // Verifies or computes every item. An InputError thrown by compute() marks that item failed;
  // any other exception propagates after the items already finished have been stored.
  void Run() {
    const auto start = std::chrono::steady_clock::now();
    StageStats& stats = ctx_->Stats(def_.stage);
    const bool forced = ctx_->Forced(def_.stage);
    std::atomic<size_t> hits{0}, computed{0}, damaged{0};
    std::atomic<double> compute_seconds{0};
    {
      Progress progress(&ctx_->log(), def_.stage, size());
      ctx_->ParallelFor(size(), [&](size_t i) {
        if (!forced) {
          bool was_damaged = false;
          if (ctx_->cache().Lookup(def_.stage, key(i), Cache::Load::kVerifyOnly, &was_damaged)) {
            hits.fetch_add(1);
            progress.Tick();
            return;
          }
          if (was_damaged) damaged.fetch_add(1);
        }
        const auto t0 = std::chrono::steady_clock::now();
        try {
          Store(i, def_.compute(i), forced);
          computed.fetch_add(1);
        } catch (const InputError& e) {
          failures_[i] = e.what();
        }
        const double dt = AddSeconds(&compute_seconds, t0);
        if (i < def_.frames.size()) ctx_->AddFrameSeconds(def_.stage, def_.frames[i], dt);
        progress.Tick();
      });
    }
    std::lock_guard<std::mutex> lock(ctx_->stats_mutex());
    stats.version = def_.version;
    stats.items = size();
    stats.hits = hits;
    stats.computed += computed;
    stats.damaged += damaged;
    stats.forced = forced ? computed.load() : 0;
    stats.compute_seconds += compute_seconds;
    stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    stats.keys.clear();
    stats.labels = def_.labels;
    Hasher all;
    for (size_t i = 0; i < size(); ++i) {
      stats.keys.push_back(key(i).Hex());
      all.Field(stats.keys.back());
    }
    stats.digest = all.Finish().Hex();
    stats.failed = 0;
    stats.failures.clear();
    for (size_t i = 0; i < size(); ++i)
      if (failures_[i]) {
        ++stats.failed;
        stats.failures.push_back({i, def_.labels[i], *failures_[i]});
      }
  }

  // Item i's result, read back from its entry; recomputed (and stored again) if the entry has gone
  // missing or is damaged. Thread-safe.
  T Get(size_t i) const { return GetPart<T>(i, def_.load, [](const T& v) { return v; }); }

  // Part of item i's result: `load_part` reads it from the entry (e.g. one file of several);
  // `from_full` takes it from a recomputed result when the entry is missing or damaged.
  template <class U>
  U GetPart(size_t i, const std::function<U(const CacheEntry&)>& load_part,
            const std::function<U(const T&)>& from_full) const {
    if (failures_[i]) throw std::logic_error("ItemStage::Get on failed item " + def_.labels[i]);
    bool was_damaged = false;
    if (auto entry = ctx_->cache().Lookup(def_.stage, key(i), Cache::Load::kKeepFiles, &was_damaged)) {
      try {
        return load_part(*entry);
      } catch (const std::exception& e) {
        ctx_->cache().Discard(def_.stage, key(i), std::string("cannot decode: ") + e.what());
        was_damaged = true;
      }
    }
    return from_full(Recompute(i, was_damaged));
  }

 private:
  T Recompute(size_t i, bool was_damaged) const {
    T value = def_.compute(i);
    Store(i, value, false);
    StageStats& stats = ctx_->Stats(def_.stage);
    std::lock_guard<std::mutex> lock(ctx_->stats_mutex());
    ++stats.computed;
    if (was_damaged) ++stats.damaged;
    return value;
  }

  static double AddSeconds(std::atomic<double>* total, std::chrono::steady_clock::time_point t0) {
    const double dt = SecondsSince(t0);
    double cur = total->load();
    while (!total->compare_exchange_weak(cur, cur + dt)) {
    }
    return dt;
  }

  void Store(size_t i, const T& value, bool replace) const {
    auto writer = ctx_->cache().Create(def_.stage, def_.keys[i], def_.version);
    def_.save(value, writer.get());
    writer->Commit(replace);
  }

  RunContext* ctx_;
  ItemStageDef<T> def_;
  std::vector<std::optional<std::string>> failures_;
};

}  // namespace recon
