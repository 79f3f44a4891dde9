#include "tests/fuzz/fuzz_support.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <typeinfo>

#include "pipeline/core/error.h"

namespace recon::fuzz {
namespace {

std::filesystem::path* scratch = nullptr;

void RemoveScratch() {
  std::error_code ec;
  if (scratch != nullptr) std::filesystem::remove_all(*scratch, ec);
}

}  // namespace

void ExpectReturnOrError(const char* harness, const std::function<void()>& parse) {
  try {
    parse();
  } catch (const recon::Error&) {
    // A clear error for bad input: what the contract asks for.
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz_%s: contract violated: %s escaped the parser: %s\n", harness, typeid(e).name(),
                 e.what());
    std::abort();
  } catch (...) {
    std::fprintf(stderr, "fuzz_%s: contract violated: a non-std exception escaped the parser\n", harness);
    std::abort();
  }
}

void Require(bool ok, const char* harness, const std::string& what) {
  if (ok) return;
  std::fprintf(stderr, "fuzz_%s: %s\n", harness, what.c_str());
  std::abort();
}

const std::filesystem::path& ScratchDir() {
  if (scratch == nullptr) {
    std::error_code ec;
    const std::filesystem::path base = std::filesystem::is_directory("/dev/shm", ec)
                                           ? std::filesystem::path("/dev/shm")
                                           : std::filesystem::temp_directory_path();
    scratch = new std::filesystem::path(base / ("recon-fuzz-" + std::to_string(getpid())));
    std::filesystem::remove_all(*scratch, ec);
    std::filesystem::create_directories(*scratch);
    std::atexit(RemoveScratch);
  }
  return *scratch;
}

void WriteBytes(const std::filesystem::path& path, std::string_view bytes) {
  std::filesystem::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) {
    std::fprintf(stderr, "fuzz: cannot write %s\n", path.c_str());
    std::abort();
  }
}

}  // namespace recon::fuzz
