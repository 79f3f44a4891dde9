// What every stage of a run shares: the cache, the logger, the worker threads, the --force set
// and the per-stage statistics that end up in the run manifest.
#pragma once

#include <chrono>
#include <cstddef>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/cache/cache.h"
#include "pipeline/core/log.h"
#include "pipeline/manifest/run_manifest.h"

namespace recon {

// Session frames [first, end) (indices into SessionInfo::frames): one shard of a session's work
// (`recon run --frames A:B`, `--pairs A:B`).
struct FrameRange {
  size_t first = 0;
  size_t end = 0;
};

// Statistics of one stage in one run: exactly its record in run.json "stages" (pipeline/manifest).
using StageStats = StageRecord;

// Seconds of steady-clock time since t0.
inline double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The thread count a run takes when none is given (`--threads 0`): SLURM_CPUS_PER_TASK when Slurm sets
// it (the CPUs the job was allocated, which may be fewer than the node has), else one per core.
int DefaultThreadCount();

class RunContext {
 public:
  // `threads` (<= 0: DefaultThreadCount()) bounds every thread the run computes on, while the context
  // lives: its ParallelFor, any TBB loop a stage runs (inside ParallelFor or not) and OpenCV's own
  // parallel loops. The bound is process-wide (TBB's global_control), so one process runs one run.
  RunContext(Cache* cache, Logger* log, int threads, std::set<std::string> force);
  ~RunContext();

  Cache& cache() const { return *cache_; }
  Logger& log() const { return *log_; }
  int threads() const { return threads_; }
  bool Forced(const std::string& stage) const { return force_.count(stage) > 0 || force_.count("all") > 0; }

  // Runs fn(i) for i in [0, n) on the run's worker threads. Exceptions propagate (the first one).
  void ParallelFor(size_t n, const std::function<void(size_t)>& fn) const;

  // The statistics record of a stage, created on first use; stages appear in first-use order.
  StageStats& Stats(const std::string& stage);
  std::vector<StageStats> AllStats() const;
  std::mutex& stats_mutex() const { return stats_mutex_; }

  // Compute time spent on one frame's share of a stage's work in this run (timings.json): items
  // computed for the frame, or the frame's step of a pass over the session. Thread-safe.
  void AddFrameSeconds(const std::string& stage, size_t frame, double seconds);
  // Per stage, seconds per frame index (frames without work in the stage have 0).
  std::map<std::string, std::vector<double>> FrameSeconds() const;

 private:
  Cache* cache_;
  Logger* log_;
  int threads_;
  std::set<std::string> force_;
  struct Arena;
  std::unique_ptr<Arena> arena_;
  mutable std::mutex stats_mutex_;
  std::vector<std::unique_ptr<StageStats>> stats_;
  mutable std::mutex frame_seconds_mutex_;
  std::map<std::string, std::vector<double>> frame_seconds_;
};

// Adds the time from its construction to its destruction to a frame's share of a stage
// (RunContext::AddFrameSeconds).
class FrameTimer {
 public:
  FrameTimer(RunContext* ctx, std::string stage, size_t frame)
      : ctx_(ctx), stage_(std::move(stage)), frame_(frame), start_(std::chrono::steady_clock::now()) {}
  ~FrameTimer() { ctx_->AddFrameSeconds(stage_, frame_, SecondsSince(start_)); }
  FrameTimer(const FrameTimer&) = delete;
  FrameTimer& operator=(const FrameTimer&) = delete;

 private:
  RunContext* ctx_;
  std::string stage_;
  size_t frame_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace recon
