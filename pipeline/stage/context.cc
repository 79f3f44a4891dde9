#include "pipeline/stage/context.h"

#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <opencv2/core/utility.hpp>

#include <atomic>
#include <charconv>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace recon {

#if defined(RECON_PLAIN_THREADS)
namespace {
// ThreadSanitizer builds: oneTBB may use no worker thread of its own, so every TBB loop inside a stage
// (the depth filter's rows, ICP's chunks, the TSDF's blocks) runs on the thread that calls it. TSan
// cannot see the synchronisation inside Debian's uninstrumented libtbb, and reported each such loop's
// result, read after the loop, as a race; the threads left are ours (ParallelFor below), all visible.
const tbb::global_control serial_tbb(tbb::global_control::max_allowed_parallelism, 1);
}  // namespace
#endif

int DefaultThreadCount() {
  if (const char* slurm = std::getenv("SLURM_CPUS_PER_TASK")) {
    int n = 0;
    const char* end = slurm + std::strlen(slurm);
    const auto [ptr, ec] = std::from_chars(slurm, end, n);
    if (ec == std::errc() && ptr == end && n > 0) return n;
  }
  return static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

// The run's own arena for ParallelFor, and two process-wide bounds held while the run lives: TBB's
// (every tbb::parallel_for anywhere, also one a stage calls outside ParallelFor, which would otherwise
// use TBB's default arena with a thread per core) and OpenCV's (its parallel_for_ runs on TBB too, in an
// arena of its own sized by cv::setNumThreads).
// The bound is declared first so that it is lifted last, after the arena is gone: lifting it while an
// arena exists makes TBB start workers for that arena at once.
struct RunContext::Arena {
  explicit Arena(int n)
      : bound(tbb::global_control::max_allowed_parallelism, static_cast<size_t>(n)), arena(n),
        opencv_before(cv::getNumThreads()) {
    cv::setNumThreads(n);
  }
  ~Arena() { cv::setNumThreads(opencv_before); }
  tbb::global_control bound;
  tbb::task_arena arena;
  int opencv_before;
};

RunContext::RunContext(Cache* cache, Logger* log, int threads, std::set<std::string> force)
    : cache_(cache), log_(log), force_(std::move(force)) {
  threads_ = threads > 0 ? threads : DefaultThreadCount();
  arena_ = std::make_unique<Arena>(threads_);
}

RunContext::~RunContext() = default;

void RunContext::ParallelFor(size_t n, const std::function<void(size_t)>& fn) const {
  if (n == 0) return;
  if (threads_ == 1) {
    for (size_t i = 0; i < n; ++i) fn(i);
    return;
  }
#if defined(RECON_PLAIN_THREADS)
  // ThreadSanitizer builds (RECON_SANITIZE=thread): the items run on std::threads taking the next index
  // from an atomic counter, whose synchronisation TSan sees, instead of in oneTBB's uninstrumented
  // scheduler, whose hand-offs it cannot see (every TBB task would be a false race, see
  // tests/sanitizers/tsan.supp). So the stage-level parallelism (frames and pairs at once, each writing
  // its cache entry) is checked by TSan; the results are the same, as for any thread count.
  // As with TBB, the first exception stops the loop and is rethrown here.
  std::atomic<size_t> next{0};
  std::mutex failure_mutex;
  std::exception_ptr failure;
  auto work = [&] {
    for (size_t i = next++; i < n; i = next++) {
      try {
        fn(i);
      } catch (...) {
        std::lock_guard<std::mutex> lock(failure_mutex);
        if (!failure) failure = std::current_exception();
        next = n;
      }
    }
  };
  std::vector<std::thread> workers;
  const size_t helpers = std::min(n, static_cast<size_t>(threads_)) - 1;
  for (size_t t = 0; t < helpers; ++t) workers.emplace_back(work);
  work();
  for (std::thread& t : workers) t.join();
  if (failure) std::rethrow_exception(failure);
  return;
#endif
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
