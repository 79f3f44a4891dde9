// Progress of one stage: a redrawn bar on a terminal (items done/total, rate, ETA), plain log lines
// otherwise (at most one every few seconds).
#pragma once

#include <atomic>
#include <chrono>
#include <mutex>
#include <string>

#include "pipeline/core/log.h"

namespace recon {

class Progress {
 public:
  Progress(Logger* log, std::string stage, size_t total);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // Marks one item done; thread-safe.
  void Tick();
  // Clears the bar (called by the destructor too).
  void Finish();

 private:
  void Draw(size_t done, bool force);

  Logger* log_;
  std::string stage_;
  size_t total_;
  std::atomic<size_t> done_{0};
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
  std::mutex mutex_;
  bool finished_ = false;
};

}  // namespace recon
