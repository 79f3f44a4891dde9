#include "pipeline/run/run_folder.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include <map>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/manifest/run_manifest.h"

namespace recon {
namespace {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool Exists(const fs::path& p) {
  std::error_code ec;
  return fs::exists(fs::symlink_status(p, ec));
}

void Rename(const fs::path& from, const fs::path& to) {
  if (std::rename(from.c_str(), to.c_str()) != 0)
    throw IoError(fmt::format("{}: cannot rename to {}: {}", from.string(), to.filename().string(),
                              std::strerror(errno)));
}

void RemoveAll(const fs::path& p) {
  std::error_code ec;
  fs::remove_all(p, ec);
  if (ec && Exists(p)) throw IoError(fmt::format("{}: cannot remove: {}", p.string(), ec.message()));
}

// An exclusive lock on runs/.NAME.lock for the renames of one publish, so that two runs of the same
// name finishing at once publish one after the other (each publish is complete on its own).
class PublishLock {
 public:
  explicit PublishLock(const fs::path& file) {
    fd_ = ::open(file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) throw IoError(fmt::format("{}: cannot create: {}", file.string(), std::strerror(errno)));
    while (::flock(fd_, LOCK_EX) != 0) {
      if (errno == EINTR) continue;
      const int saved = errno;
      ::close(fd_);
      throw IoError(fmt::format("{}: cannot lock: {}", file.string(), std::strerror(saved)));
    }
  }
  ~PublishLock() { ::close(fd_); }  // closing releases the lock
  PublishLock(const PublishLock&) = delete;
  PublishLock& operator=(const PublishLock&) = delete;

 private:
  int fd_ = -1;
};

// A publish stopped between its two renames leaves NAME.prev: with NAME missing it is the last
// complete run and goes back; with NAME present it is the replaced run and goes away.
void RecoverInterruptedPublish(const fs::path& final_dir) {
  const fs::path prev = final_dir.string() + kPreviousRunSuffix;
  if (!Exists(prev)) return;
  if (Exists(final_dir))
    RemoveAll(prev);
  else
    Rename(prev, final_dir);
}

// The hidden stem of a temporary folder of run NAME; '~' separates the fields of a temporary name,
// so it is kept out of the name part (IsStaleTempName must still recognise the folder).
std::string TempStem(const std::string& name, const char* suffix) {
  std::string stem = "." + name + suffix;
  for (char& c : stem)
    if (c == '~') c = '_';
  return stem;
}

}  // namespace

void CheckRunName(const std::string& name) {
  const bool plain = !name.empty() && name.find('/') == std::string::npos && name.front() != '.';
  if (!plain || EndsWith(name, kFailedRunSuffix) || EndsWith(name, kPreviousRunSuffix))
    throw UsageError(fmt::format(
        "--name {}: a run name must be a plain folder name, not hidden, not ending in {} or {}", name,
        kFailedRunSuffix, kPreviousRunSuffix));
}

std::vector<RunListing> ListRuns(const fs::path& runs_dir) {
  std::map<std::string, RunListing> by_name;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(runs_dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.empty() || n.front() == '.' || !e.is_directory(ec)) continue;
    if (EndsWith(n, kPreviousRunSuffix)) continue;  // a publish under way (or interrupted: see below)
    if (EndsWith(n, kFailedRunSuffix)) {
      const std::string name = n.substr(0, n.size() - std::strlen(kFailedRunSuffix));
      if (IsFailedRunDir(e.path())) {
        by_name[name].name = name;
        if (!by_name[name].failure) by_name[name].failure = e.path() / kFailedManifestName;
      }
    } else if (fs::is_regular_file(e.path() / "run.json", ec)) {
      RunListing& r = by_name[n];
      r.name = n;
      r.complete = e.path();
      r.failure = LatestFailure(e.path());
    } else if (IsFailedRunDir(e.path())) {  // older layout: a failed first attempt inside runs/NAME
      by_name[n].name = n;
      by_name[n].failure = e.path() / kFailedManifestName;
    }
  }
  // A publish interrupted between its renames: NAME.prev is still the last complete run.
  for (const auto& e : fs::directory_iterator(runs_dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.front() == '.' || !EndsWith(n, kPreviousRunSuffix)) continue;
    const std::string name = n.substr(0, n.size() - std::strlen(kPreviousRunSuffix));
    if (by_name.count(name) && by_name[name].complete) continue;
    if (!fs::is_regular_file(e.path() / "run.json", ec)) continue;
    by_name[name].name = name;
    by_name[name].complete = e.path();
  }
  std::vector<RunListing> out;
  for (auto& [name, listing] : by_name) out.push_back(std::move(listing));
  return out;
}

RunFolder::RunFolder(fs::path runs_dir, std::string name)
    : runs_dir_(std::move(runs_dir)), name_(std::move(name)), final_(runs_dir_ / name_) {
  CreateDirectories(runs_dir_);
  {
    const PublishLock lock(runs_dir_ / ("." + name_ + ".lock"));
    RecoverInterruptedPublish(final_);
  }
  // Staging folders of runs that were killed (any name: they are this host's dead processes').
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(runs_dir_, ec))
    if (IsStaleTempName(e.path().filename().string())) fs::remove_all(e.path(), ec);
  staging_ = runs_dir_ / UniqueTempName(TempStem(name_, ""));
  if (!fs::create_directory(staging_, ec))
    throw IoError(fmt::format("{}: cannot create the run's staging folder: {}", staging_.string(),
                              ec ? ec.message() : "it exists"));
}

RunFolder::~RunFolder() {
  std::error_code ec;
  fs::remove_all(staging_, ec);  // still there only when neither publish went through
}

void RunFolder::Publish() {
  const PublishLock lock(runs_dir_ / ("." + name_ + ".lock"));
  RecoverInterruptedPublish(final_);
  const fs::path prev = final_.string() + kPreviousRunSuffix;
  if (Exists(final_)) Rename(final_, prev);
  try {
    Rename(staging_, final_);
  } catch (const IoError&) {
    std::error_code ec;
    fs::rename(prev, final_, ec);  // put the previous run back; if that fails too, the next run recovers it
    throw;
  }
  SyncDirectory(runs_dir_);
  RemoveAll(prev);
  RemoveAll(FailedRunDir(final_));
}

void RunFolder::PublishFailure() {
  const PublishLock lock(runs_dir_ / ("." + name_ + ".lock"));
  const fs::path failed = FailedRunDir(final_);
  // The older failed attempt goes aside first (a folder cannot be renamed onto a non-empty one).
  const fs::path old = runs_dir_ / UniqueTempName(TempStem(name_, ".failed-old"));
  if (Exists(failed)) Rename(failed, old);
  Rename(staging_, failed);
  SyncDirectory(runs_dir_);
  RemoveAll(old);
}

}  // namespace recon
