#include "tests/e2e/e2e_support.h"

#include <fcntl.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "pipeline/core/hash.h"
#include "pipeline/core/text.h"
#include "pipeline/manifest/run_layout.h"
#include "pipeline/manifest/run_manifest.h"

namespace recon::test {

void CopyTree(const std::filesystem::path& from, const std::filesystem::path& to) {
  std::filesystem::copy(from, to, std::filesystem::copy_options::recursive);
}

std::map<std::string, std::string> TreeDigest(const std::filesystem::path& root) {
  std::map<std::string, std::string> out;
  if (!std::filesystem::exists(root)) return out;
  for (auto it = std::filesystem::recursive_directory_iterator(root); it != std::filesystem::recursive_directory_iterator();
       ++it) {
    const std::string name = it->path().filename().string();
    if (it->is_directory() && (name == ".tmp" || name == ".trash")) {
      it.disable_recursion_pending();
      continue;
    }
    if (it->is_regular_file())
      out[std::filesystem::relative(it->path(), root).string()] = HashFile(it->path()).Hex();
  }
  return out;
}

CommandResult Recon(const std::vector<std::string>& args) {
  std::vector<std::string> full = {ReconBinary().string()};
  full.insert(full.end(), args.begin(), args.end());
  return RunCommand(full);
}

nlohmann::json RunJson(const std::filesystem::path& work, const std::string& name) {
  const ManifestFile file = ReadManifestFile(work / "runs" / name / kRunManifestName);
  // Every run.json an end-to-end test reads is also one the typed manifest writes back unchanged.
  EXPECT_EQ(ToJson(file.manifest).dump(1), file.json.dump(1)) << file.path << " does not survive RunManifest";
  return file.json;
}

nlohmann::json StageOf(const nlohmann::json& run, const std::string& stage) {
  for (const auto& s : run.at("stages"))
    if (s.at("name") == stage) return s;
  ADD_FAILURE() << "no stage " << stage << " in run manifest";
  return nlohmann::json::object();
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty()) out.push_back(line);
  return out;
}

std::filesystem::path DeskSession() { return SourceDir() / "sample_data" / "rgbd_dataset_freiburg1_desk_9frames"; }

pid_t SpawnQuiet(const std::vector<std::string>& args) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, 1);
    ::dup2(null, 2);
    std::vector<char*> argv;
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

void CutSession(const std::filesystem::path& from, const std::filesystem::path& to, size_t first, size_t end) {
  namespace fs = std::filesystem;
  fs::create_directories(to);
  std::vector<double> times;
  ForEachDataLine(ReadFileOrDie(from / "rgb.txt"),
                  [&](int, const std::vector<std::string_view>& f) { times.push_back(std::stod(std::string(f[0]))); });
  ASSERT_LT(first, end);
  ASSERT_LE(end, times.size());
  const double t0 = times[first] - 1e-4, t1 = end < times.size() ? times[end] - 1e-4 : 1e18;
  for (const char* list : {"rgb.txt", "depth.txt"}) {
    std::ofstream out(to / list);
    ForEachDataLine(ReadFileOrDie(from / list), [&](int, const std::vector<std::string_view>& f) {
      const double t = std::stod(std::string(f[0]));
      if (t >= t0 && t < t1) out << f[0] << " " << f[1] << "\n";
    });
  }
  for (const char* name : {"rgb", "depth"}) fs::create_directory_symlink(fs::absolute(from / name), to / name);
  for (const char* name : {"groundtruth.txt", "session.yaml"})
    if (fs::exists(from / name)) fs::copy_file(from / name, to / name);
}

}  // namespace recon::test
