#include "pipeline/stage/context.h"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <thread>

namespace recon {

struct RunContext::Arena {
  explicit Arena(int n) : arena(n) {}
  tbb::task_arena arena;
};

RunContext::RunContext(Cache* cache, Logger* log, int threads, std::set<std::string> force)
    : cache_(cache), log_(log), force_(std::move(force)) {
  threads_ = threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  arena_ = std::make_unique<Arena>(threads_);
}

RunContext::~RunContext() = default;

void RunContext::ParallelFor(size_t n, const std::function<void(size_t)>& fn) const {
  if (n == 0) return;
  if (threads_ == 1) {
    for (size_t i = 0; i < n; ++i) fn(i);
    return;
  }
  arena_->arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 1), [&](const tbb::blocked_range<size_t>& r) {
      for (size_t i = r.begin(); i != r.end(); ++i) fn(i);
    });
  });
}

StageStats& RunContext::Stats(const std::string& stage) {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  for (auto& s : stats_)
    if (s->name == stage) return *s;
  stats_.push_back(std::make_unique<StageStats>());
  stats_.back()->name = stage;
  return *stats_.back();
}

std::vector<StageStats> RunContext::AllStats() const {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  std::vector<StageStats> out;
  for (const auto& s : stats_) out.push_back(*s);
  return out;
}

void RunContext::AddFrameSeconds(const std::string& stage, size_t frame, double seconds) {
  std::lock_guard<std::mutex> lock(frame_seconds_mutex_);
  std::vector<double>& v = frame_seconds_[stage];
  if (v.size() <= frame) v.resize(frame + 1, 0.0);
  v[frame] += seconds;
}

std::map<std::string, std::vector<double>> RunContext::FrameSeconds() const {
  std::lock_guard<std::mutex> lock(frame_seconds_mutex_);
  return frame_seconds_;
}

}  // namespace recon
