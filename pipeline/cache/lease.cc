#include "pipeline/cache/lease.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <fmt/format.h>

#include <cerrno>
#include <cstring>
#include <mutex>
#include <unordered_set>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/log.h"

namespace recon {
namespace {

namespace fs = std::filesystem;

constexpr const char* kGcLockName = "gc.lock";
constexpr const char* kLeaseSuffix = ".lease";

bool IsLeaseName(const std::string& name) {
  return name.size() > std::strlen(kLeaseSuffix) &&
         name.compare(name.size() - std::strlen(kLeaseSuffix), std::string::npos, kLeaseSuffix) == 0;
}

int OpenLockFile(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  return ::open((dir / kGcLockName).c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
}

// flock, retried when a signal interrupts it.
int Flock(int fd, int op) {
  int r;
  do {
    r = ::flock(fd, op);
  } while (r != 0 && errno == EINTR);
  return r;
}

bool WriteAll(int fd, std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = ::write(fd, bytes.data(), bytes.size());
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    bytes.remove_prefix(static_cast<size_t>(n));
  }
  return true;
}

enum class Owner { kLive, kDead, kUnknown };

// Whether a lease's owner still runs: its lock can be taken only when nobody holds it. A dead
// lease is unlinked while we hold its lock (so its owner cannot be mid-way through anything).
Owner TestAndRemoveIfDead(const fs::path& lease) {
  const int fd = ::open(lease.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return errno == ENOENT ? Owner::kDead : Owner::kUnknown;
  Owner owner;
  if (Flock(fd, LOCK_EX | LOCK_NB) == 0) {
    ::unlink(lease.c_str());
    owner = Owner::kDead;
  } else {
    owner = errno == EWOULDBLOCK ? Owner::kLive : Owner::kUnknown;
  }
  ::close(fd);
  return owner;
}

}  // namespace

struct Lease::State {
  fs::path dir;
  Logger* log = nullptr;
  std::mutex mutex;
  int lock_fd = -1;   // gc.lock, shared while pinning
  int lease_fd = -1;  // our lease, exclusively locked for our life
  fs::path lease_path;
  bool failed = false;  // leases do not work here (warned once)
  std::unordered_set<std::string> pinned;

  void Fail(const std::string& why) {
    failed = true;
    if (log != nullptr)
      log->Warn("cache leases in {} do not work ({}): `recon gc` cannot see what this run uses", dir.string(), why);
  }

  // Creates the lease under a temporary name, locks it, and only then gives it its .lease name, so
  // that a lease visible to the collector is always locked by a live owner.
  bool Open() {
    lock_fd = OpenLockFile(dir);
    if (lock_fd < 0) {
      Fail(fmt::format("{}: {}", (dir / kGcLockName).string(), std::strerror(errno)));
      return false;
    }
    const fs::path tmp = dir / UniqueTempName("lease");
    lease_fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_APPEND | O_CLOEXEC, 0644);
    if (lease_fd < 0) {
      Fail(fmt::format("{}: {}", tmp.string(), std::strerror(errno)));
      return false;
    }
    if (Flock(lease_fd, LOCK_EX | LOCK_NB) != 0) {
      Fail(fmt::format("cannot lock {}: {}", tmp.string(), std::strerror(errno)));
      ::unlink(tmp.c_str());
      return false;
    }
    lease_path = tmp;
    lease_path += kLeaseSuffix;
    if (::rename(tmp.c_str(), lease_path.c_str()) != 0) {
      Fail(fmt::format("cannot name {}: {}", lease_path.string(), std::strerror(errno)));
      ::unlink(tmp.c_str());
      return false;
    }
    return true;
  }
};

Lease::Lease(fs::path cache_root, Logger* log) : state_(std::make_unique<State>()) {
  state_->dir = cache_root / kLeaseDir;
  state_->log = log;
}

Lease::~Lease() {
  if (state_->lease_fd >= 0) {
    ::unlink(state_->lease_path.c_str());
    ::close(state_->lease_fd);
  }
  if (state_->lock_fd >= 0) ::close(state_->lock_fd);
}

void Lease::Pin(std::string_view stage, std::string_view key) {
  State& s = *state_;
  std::string line = fmt::format("{}/{}\n", stage, key);
  const std::lock_guard<std::mutex> guard(s.mutex);
  if (s.failed || s.pinned.count(line)) return;
  if (s.lease_fd < 0 && !s.Open()) return;
  if (Flock(s.lock_fd, LOCK_SH) != 0) {
    s.Fail(fmt::format("cannot lock {}: {}", (s.dir / kGcLockName).string(), std::strerror(errno)));
    return;
  }
  const bool written = WriteAll(s.lease_fd, line);
  Flock(s.lock_fd, LOCK_UN);
  if (!written) {
    s.Fail(fmt::format("cannot write {}: {}", s.lease_path.string(), std::strerror(errno)));
    return;
  }
  s.pinned.insert(std::move(line));
}

ExclusiveLeaseLock::ExclusiveLeaseLock(const fs::path& cache_root) : root_(cache_root / kLeaseDir) {
  fd_ = OpenLockFile(root_);
  if (fd_ < 0) throw IoError(fmt::format("{}: cannot open: {}", (root_ / kGcLockName).string(), std::strerror(errno)));
  if (Flock(fd_, LOCK_EX) != 0) {
    const int err = errno;
    ::close(fd_);
    throw IoError(fmt::format("{}: cannot lock: {}", (root_ / kGcLockName).string(), std::strerror(err)));
  }
}

ExclusiveLeaseLock::~ExclusiveLeaseLock() {
  Flock(fd_, LOCK_UN);
  ::close(fd_);
}

LeaseScan ExclusiveLeaseLock::Scan() const {
  LeaseScan scan;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(root_, ec)) {
    const std::string name = e.path().filename().string();
    if (!IsLeaseName(name)) {
      if (IsStaleTempName(name)) fs::remove(e.path(), ec);  // a lease its owner was killed before naming
      continue;
    }
    const Owner owner = TestAndRemoveIfDead(e.path());
    if (owner == Owner::kDead) {
      ++scan.dead_removed;
      continue;
    }
    ++(owner == Owner::kLive ? scan.live : scan.unknown);
    // Pins are appended under the shared lock, which we exclude: the file is complete.
    const auto text = TryReadFile(e.path());
    if (!text) continue;  // ended between the test and the read: its pins no longer matter
    size_t start = 0;
    while (start < text->size()) {
      size_t end = text->find('\n', start);
      if (end == std::string::npos) end = text->size();
      if (end > start) scan.pinned.insert(text->substr(start, end - start));
      start = end + 1;
    }
  }
  return scan;
}

int RemoveDeadLeases(const fs::path& cache_root) {
  int removed = 0;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(cache_root / kLeaseDir, ec)) {
    const std::string name = e.path().filename().string();
    if (!IsLeaseName(name)) {
      if (IsStaleTempName(name)) fs::remove(e.path(), ec);
    } else if (TestAndRemoveIfDead(e.path()) == Owner::kDead) {
      ++removed;
    }
  }
  return removed;
}

}  // namespace recon
