#include "pipeline/core/fs.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <vector>

#include "pipeline/core/error.h"

namespace recon {

std::optional<std::string> TryReadFile(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return std::nullopt;
  // Read straight into a string of the file's size (one allocation, no copy); past that size, a
  // small buffer finds the end (or the part of a file that grew meanwhile).
  struct stat st {};
  std::string out(::fstat(fd, &st) == 0 && st.st_size > 0 ? static_cast<size_t>(st.st_size) : size_t{0}, '\0');
  size_t done = 0;
  char tail[1 << 16];
  for (;;) {
    const bool full = done == out.size();
    const ssize_t n = full ? ::read(fd, tail, sizeof(tail)) : ::read(fd, out.data() + done, out.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int saved = errno;
      ::close(fd);
      errno = saved;
      return std::nullopt;
    }
    if (n == 0) break;
    if (full) out.append(tail, static_cast<size_t>(n));
    done += static_cast<size_t>(n);
  }
  ::close(fd);
  out.resize(done);
  return out;
}

std::optional<MappedFile> MappedFile::Open(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return std::nullopt;
  struct stat st {};
  void* data = nullptr;
  const bool ok = ::fstat(fd, &st) == 0 &&
                  (st.st_size == 0 || (data = ::mmap(nullptr, static_cast<size_t>(st.st_size), PROT_READ,
                                                     MAP_PRIVATE | MAP_POPULATE, fd, 0)) != MAP_FAILED);
  const int saved = errno;
  ::close(fd);  // the mapping stays valid
  errno = saved;
  if (!ok) return std::nullopt;
  return MappedFile(data, static_cast<size_t>(st.st_size));
}

MappedFile::MappedFile(MappedFile&& other) noexcept : data_(other.data_), size_(other.size_) {
  other.data_ = nullptr;
  other.size_ = 0;
}

MappedFile& MappedFile::operator=(MappedFile&& other) noexcept {
  if (this != &other) {
    if (data_ != nullptr) ::munmap(data_, size_);
    data_ = other.data_;
    size_ = other.size_;
    other.data_ = nullptr;
    other.size_ = 0;
  }
  return *this;
}

MappedFile::~MappedFile() {
  if (data_ != nullptr) ::munmap(data_, size_);
}

std::string ReadInputFile(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path.string() + ": file does not exist");
  if (fs::is_directory(path, ec)) throw InputError(path.string() + ": is a directory, expected a file");
  auto data = TryReadFile(path);
  if (!data) throw InputError(path.string() + ": cannot read: " + std::strerror(errno));
  return std::move(*data);
}

void WriteFile(const fs::path& path, std::string_view data, bool sync) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw IoError(path.string() + ": cannot create: " + std::strerror(errno));
  size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::write(fd, data.data() + done, data.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int saved = errno;
      ::close(fd);
      throw IoError(path.string() + ": write failed: " + std::strerror(saved));
    }
    done += static_cast<size_t>(n);
  }
  if (sync && ::fsync(fd) != 0 && errno != EINVAL) {
    const int saved = errno;
    ::close(fd);
    throw IoError(path.string() + ": fsync failed: " + std::strerror(saved));
  }
  if (::close(fd) != 0) throw IoError(path.string() + ": close failed: " + std::strerror(errno));
}

void WriteFileAtomic(const fs::path& path, std::string_view data, bool sync) {
  const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
  const fs::path tmp = dir / UniqueTempName(path.filename().string());
  try {
    WriteFile(tmp, data, sync);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int saved = errno;
    std::error_code ec;
    fs::remove(tmp, ec);
    throw IoError(path.string() + ": cannot rename into place: " + std::strerror(saved));
  }
  if (sync) SyncDirectory(dir);
}

void CreateDirectories(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec && !fs::is_directory(dir)) throw IoError(dir.string() + ": cannot create directory: " + ec.message());
}

namespace {

std::string HostName() {
  char host[256] = {0};
  if (::gethostname(host, sizeof(host) - 1) != 0 || host[0] == '\0') return "localhost";
  for (char* c = host; *c; ++c)
    if (*c == '~' || *c == '/') *c = '_';
  return host;
}

}  // namespace

std::string UniqueTempName(std::string_view stem) {
  static std::atomic<unsigned long> counter{0};  // process-wide uniqueness, not program state
  thread_local std::mt19937_64 rng{std::random_device{}()};
  char buf[96];
  std::snprintf(buf, sizeof(buf), "~%d~%lu~%08llx.tmp", static_cast<int>(::getpid()), counter.fetch_add(1),
                static_cast<unsigned long long>(rng() & 0xffffffffULL));
  return std::string(stem) + "~" + HostName() + buf;
}

bool IsStaleTempName(const std::string& name) {
  // stem ~ host ~ pid ~ counter ~ random.tmp
  std::vector<std::string> parts;
  size_t start = 0;
  for (size_t i = 0; i <= name.size(); ++i)
    if (i == name.size() || name[i] == '~') {
      parts.push_back(name.substr(start, i - start));
      start = i + 1;
    }
  if (parts.size() != 5 || parts[1] != HostName()) return false;
  char* end = nullptr;
  const long pid = std::strtol(parts[2].c_str(), &end, 10);
  if (end == parts[2].c_str() || *end != '\0' || pid <= 0) return false;
  return ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH;
}

void SyncDirectory(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

}  // namespace recon
