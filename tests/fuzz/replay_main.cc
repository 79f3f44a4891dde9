// The harnesses without libFuzzer (normal build): every file named on the command line, or found in a
// folder named there, is fed once to LLVMFuzzerTestOneInput. A harness aborts on a contract violation,
// so a failing input fails the replay test; the input's path is printed before it runs. A folder that
// does not exist holds no inputs (a harness whose fuzzing found nothing has no regressions/ folder).
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

int main(int argc, char** argv) {
  std::vector<std::filesystem::path> files;
  for (int i = 1; i < argc; ++i) {
    const std::filesystem::path arg(argv[i]);
    std::error_code ec;
    if (std::filesystem::is_directory(arg, ec)) {
      for (const auto& e : std::filesystem::recursive_directory_iterator(arg))
        if (e.is_regular_file()) files.push_back(e.path());
    } else if (std::filesystem::is_regular_file(arg, ec)) {
      files.push_back(arg);
    } else if (std::filesystem::exists(arg, ec)) {
      std::fprintf(stderr, "replay: %s: neither a file nor a folder\n", argv[i]);
      return 2;
    }  // a folder that does not exist (no regression input yet) has no inputs
  }
  if (files.empty()) {
    std::fprintf(stderr, "replay: no inputs (expected files or folders of them)\n");
    return 2;
  }
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    std::ifstream in(f, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (!in.good() && !in.eof()) {
      std::fprintf(stderr, "replay: cannot read %s\n", f.c_str());
      return 2;
    }
    std::fprintf(stderr, "replay: %s (%zu bytes)\n", f.c_str(), bytes.size());
    LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
  }
  std::printf("replay: %zu input(s), no contract violation\n", files.size());
  return 0;
}
