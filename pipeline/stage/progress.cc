#include "pipeline/stage/progress.h"

#include <fmt/format.h>

#include <cmath>

namespace recon {
namespace {

std::string FormatSeconds(double s) {
  if (s < 60) return fmt::format("{:.0f}s", s);
  if (s < 3600) return fmt::format("{:.0f}m{:02.0f}s", std::floor(s / 60), std::fmod(s, 60));
  return fmt::format("{:.0f}h{:02.0f}m", std::floor(s / 3600), std::fmod(s / 60, 60));
}

}  // namespace

Progress::Progress(Logger* log, std::string stage, size_t total)
    : log_(log), stage_(std::move(stage)), total_(total), start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

Progress::~Progress() { Finish(); }

void Progress::Tick() {
  const size_t done = done_.fetch_add(1) + 1;
  Draw(done, done == total_);
}

void Progress::Draw(size_t done, bool force) {
  if (log_ == nullptr || total_ == 0) return;
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard<std::mutex> lock(mutex_);
  if (finished_) return;
  const double since_draw = std::chrono::duration<double>(now - last_draw_).count();
  const bool tty = log_->IsTerminal();
  if (!force && since_draw < (tty ? 0.1 : 10.0)) return;
  last_draw_ = now;
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double rate = elapsed > 0 ? static_cast<double>(done) / elapsed : 0.0;
  const double eta = rate > 0 ? static_cast<double>(total_ - done) / rate : 0.0;
  if (tty) {
    const int width = 24;
    const int filled = static_cast<int>(width * done / total_);
    log_->Status(fmt::format("  {:<13} [{}{}] {}/{}  {:.1f}/s  ETA {}", stage_, std::string(filled, '#'),
                             std::string(width - filled, '.'), done, total_, rate, FormatSeconds(eta)));
  } else if (done < total_) {
    log_->Info("  {:<13} {}/{} ({:.1f}/s, ETA {})", stage_, done, total_, rate, FormatSeconds(eta));
  }
}

void Progress::Finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (finished_) return;
  finished_ = true;
  if (log_ != nullptr && log_->IsTerminal()) log_->Status("");
}

}  // namespace recon
