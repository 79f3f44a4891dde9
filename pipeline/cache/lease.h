// Leases: which cache entries running processes use, so that `recon gc` never removes one of them.
//
// Every Cache object that looks up or writes an entry records it ("pins" it) in its own lease file,
// cache/.leases/<host>.<pid>.<unique>.lease, one "stage/key" line per entry, before it reads or
// writes the entry. The process holds an exclusive flock on its lease for as long as the Cache
// lives, and the kernel drops the lock when the process ends however it ends, so a lease whose
// lock can be taken belongs to nobody. A pin is written under a shared flock on cache/.leases/
// gc.lock and the garbage collector decides what to remove under an exclusive one: every pin is
// either seen by the collector or made after it has finished, when a removed entry is simply a
// miss that the reader recomputes. flock works across hosts on NFS (Linux emulates it with
// POSIX locks there), which is how a cluster shares a cache.
#pragma once

#include <filesystem>
#include <memory>
#include <set>
#include <string>
#include <string_view>

namespace recon {

class Logger;

// The folder under the cache root that holds the leases and the collector's lock.
inline constexpr const char* kLeaseDir = ".leases";

// One process's lease (thread-safe). Created on the first pin, removed with the object.
class Lease {
 public:
  Lease(std::filesystem::path cache_root, Logger* log);
  ~Lease();
  Lease(const Lease&) = delete;
  Lease& operator=(const Lease&) = delete;

  // Records that this process uses stage/key (once per entry). Never throws: a cache on a
  // filesystem without locks or write access still works, only unprotected (one warning).
  void Pin(std::string_view stage, std::string_view key);

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// What the live leases pin, taken while the collector holds the lock exclusively.
struct LeaseScan {
  std::set<std::string> pinned;  // "stage/key"
  int live = 0;                  // leases of running processes
  int dead_removed = 0;          // leases of ended processes, removed
  int unknown = 0;               // leases whose lock state could not be tested (counted as live)
};

// The collector's side: holds cache/.leases/gc.lock exclusively while it lives (blocking until
// pins in progress finish). Throws IoError when the lock cannot be taken.
class ExclusiveLeaseLock {
 public:
  explicit ExclusiveLeaseLock(const std::filesystem::path& cache_root);
  ~ExclusiveLeaseLock();
  ExclusiveLeaseLock(const ExclusiveLeaseLock&) = delete;
  ExclusiveLeaseLock& operator=(const ExclusiveLeaseLock&) = delete;

  // Reads every live lease and removes the dead ones. Call only while holding the lock.
  LeaseScan Scan() const;

 private:
  std::filesystem::path root_;
  int fd_ = -1;
};

// Removes the leases of ended processes (a killed run's), without the exclusive lock: a lease is
// removed only after its own lock was taken, which a live owner never lets go. Returns how many.
int RemoveDeadLeases(const std::filesystem::path& cache_root);

}  // namespace recon
