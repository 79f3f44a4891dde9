// `recon batch --engine kubernetes`: the manifests it writes (Indexed Jobs, their failure policy, the
// shared volume), and the tasks they run, driven here through submit.sh by a stand-in for kubectl
// that runs each Job's pods on this machine, one per index with JOB_COMPLETION_INDEX set, as the Job
// controller would. No cluster is involved (there is none in CI): what a real API server would
// reject beyond these checks is not tested.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <cstdlib>
#include <fstream>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

void CopyDesk(const fs::path& to) {
  fs::create_directories(to.parent_path());
  CopyTree(DeskSession(), to);
}

TEST(KubernetesBatchTest, DryRunPrintsIndexedJobsThatDoNotRetryBadInput) {
  TempDir dir("recon-k8s");
  const fs::path root = dir / "data" / "sessions", work = dir / "data" / "work";
  CopyDesk(root / "a" / "rgbd_dataset_freiburg1_desk");
  CopyDesk(root / "b" / "rgbd_dataset_freiburg1_desk");
  const CommandResult r = Recon({"batch", root.string(), "--work", work.string(), "--engine", "kubernetes",
                                 "--image", "registry.example/recon:1", "--volume-claim", "recon-data",
                                 "--cpus-per-task", "2", "--mem", "6G", "--max-running", "1", "--shard-frames", "4",
                                 "--job-name", "lab", "--dry-run"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_FALSE(fs::exists(work)) << "a dry run writes nothing";
  // The printed documents, each after a "# FILE" line.
  std::map<std::string, std::string> docs;
  std::string current;
  for (const std::string& line : Lines(r.out)) {
    if (line.rfind("# " + work.string(), 0) == 0) current = fs::path(line.substr(2)).filename().string();
    else if (!current.empty()) docs[current] += line + "\n";
  }
  ASSERT_EQ(docs.count("sessions.yaml"), 1u) << r.out;
  ASSERT_EQ(docs.count("shards.yaml"), 1u) << r.out;
  const YAML::Node job = YAML::Load(docs["sessions.yaml"]);
  EXPECT_EQ(job["kind"].as<std::string>(), "Job");
  EXPECT_EQ(job["metadata"]["name"].as<std::string>(), "lab-sessions");
  const YAML::Node spec = job["spec"];
  EXPECT_EQ(spec["completionMode"].as<std::string>(), "Indexed");
  EXPECT_EQ(spec["completions"].as<int>(), 2);
  EXPECT_EQ(spec["parallelism"].as<int>(), 1);
  EXPECT_EQ(spec["backoffLimitPerIndex"].as<int>(), 1);
  const YAML::Node rule = spec["podFailurePolicy"]["rules"][0];
  EXPECT_EQ(rule["action"].as<std::string>(), "FailIndex");
  EXPECT_EQ(rule["onExitCodes"]["values"].as<std::vector<int>>(), (std::vector<int>{2, 3}));
  const YAML::Node pod = spec["template"]["spec"];
  EXPECT_EQ(pod["restartPolicy"].as<std::string>(), "Never");  // what a pod failure policy requires
  const YAML::Node c = pod["containers"][0];
  EXPECT_EQ(c["name"].as<std::string>(), rule["onExitCodes"]["containerName"].as<std::string>());
  EXPECT_EQ(c["command"].as<std::vector<std::string>>(),
            (std::vector<std::string>{"/usr/local/bin/recon", "batch", "--task",
                                      (work / "batch" / "kubernetes" / "plan.json").string()}));
  EXPECT_EQ(c["resources"]["limits"]["cpu"].as<std::string>(), "2");
  EXPECT_EQ(c["resources"]["limits"]["memory"].as<std::string>(), "6Gi");
  EXPECT_EQ(c["volumeMounts"][0]["mountPath"].as<std::string>(), (dir / "data").string());  // ROOT's and WORK's parent
  EXPECT_EQ(pod["volumes"][0]["persistentVolumeClaim"]["claimName"].as<std::string>(), "recon-data");
  const YAML::Node shards = YAML::Load(docs["shards.yaml"]);
  EXPECT_EQ(shards["spec"]["completions"].as<int>(), 6);  // two 9-frame sessions in shards of 4
  EXPECT_EQ(shards["spec"]["template"]["spec"]["containers"][0]["command"][2].as<std::string>(), "--shard-task");
  EXPECT_NE(docs["submit.sh"].find("wait_job lab-shards"), std::string::npos) << docs["submit.sh"];

  // Missing or impossible settings fail before anything is written.
  const std::vector<std::pair<std::vector<std::string>, std::string>> bad = {
      {{}, "--image is required"},
      {{"--image", "x"}, "--volume-claim is required"},
      {{"--image", "x", "--volume-claim", "v", "--mount-path", (dir / "elsewhere").string()}, "is not below the mount"},
      {{"--image", "x", "--volume-claim", "v", "--mem", "lots"}, "--mem lots"},
      {{"--image", "x", "--volume-claim", "v", "--job-name", "Lab_1"}, "--job-name Lab_1"},
  };
  for (const auto& [more, message] : bad) {
    std::vector<std::string> args = {"batch", root.string(), "--work", work.string(), "--engine", "kubernetes"};
    args.insert(args.end(), more.begin(), more.end());
    const CommandResult b = Recon(args);
    EXPECT_EQ(b.exit_code, 2) << message << ": " << b.err;
    EXPECT_NE(b.err.find(message), std::string::npos) << b.err;
  }
  EXPECT_FALSE(fs::exists(work));
}

// The stand-in for kubectl: `apply -f JOB.yaml` runs the Job's pods here, one per index in turn with
// JOB_COMPLETION_INDEX set (a failed index does not stop the others, as with maxFailedIndexes);
// `get job` reports the Job complete; `delete` has nothing to delete.
constexpr const char* kKubectl = R"(#!/bin/sh
case "$1" in
  apply)
    n=$(sed -n 's/^  completions: *\([0-9]*\)$/\1/p' "$3"); n=${n:-1}
    cmd=$(sed -n 's/^ *command: \[\(.*\)\]$/\1/p' "$3" | tr -d '",')
    i=0
    while [ "$i" -lt "$n" ]; do JOB_COMPLETION_INDEX=$i $cmd || true; i=$((i + 1)); done
    echo "$3" >> "$KUBECTL_LOG" ;;
  get) echo Complete ;;
  delete) ;;
esac
)";

TEST(KubernetesBatchTest, SubmitScriptRunsShardsSessionsAndSummaryAndExitsWithTheBatchsCode) {
  TempDir dir("recon-k8s");
  const fs::path root = dir / "sessions";
  const CommandResult g = Recon({"synth", (root / "room").string(), "--frames", "70"});
  ASSERT_EQ(g.exit_code, 0) << g.err;
  CopyDesk(root / "broken" / "rgbd_dataset_freiburg1_desk");
  fs::remove(root / "broken" / "rgbd_dataset_freiburg1_desk" / "depth.txt");
  const fs::path work = dir / "work", local = dir / "local";
  const CommandResult w = Recon({"batch", root.string(), "--work", work.string(), "--engine", "kubernetes", "--image",
                                 "x", "--volume-claim", "v", "--cpus-per-task", "1", "--shard-frames", "25",
                                 "--recon-path", ReconBinary().string()});
  ASSERT_EQ(w.exit_code, 0) << w.err;
  const fs::path submit = work / "batch" / "kubernetes" / "submit.sh";
  EXPECT_EQ(Lines(w.out), std::vector<std::string>{submit.string()});

  fs::create_directories(dir / "bin");
  std::ofstream(dir / "bin" / "kubectl") << kKubectl;
  fs::permissions(dir / "bin" / "kubectl", fs::perms::owner_all);
  const std::string path = (dir / "bin").string() + ":" + std::getenv("PATH");
  const std::string log = (dir / "kubectl.log").string();
  const CommandResult s = RunCommand({"env", "PATH=" + path, "KUBECTL_LOG=" + log, "sh", submit.string()});
  EXPECT_EQ(s.exit_code, 3) << s.out << s.err;  // the broken session's, as the local batch
  EXPECT_EQ(Lines(ReadFileOrDie(log)),
            (std::vector<std::string>{(submit.parent_path() / "shards.yaml").string(),
                                      (submit.parent_path() / "sessions.yaml").string(),
                                      (submit.parent_path() / "summary.yaml").string()}));
  for (const char* shard : {"room.frames-0-25", "room.frames-25-50", "room.frames-50-70"})
    EXPECT_EQ(RunJson(work, shard)["status"], "ok") << shard;
  const auto room = RunJson(work, "room");
  for (const char* stage : {"decode", "depth_filter", "features", "features_3d"})
    EXPECT_EQ(StageOf(room, stage)["computed"], 0) << stage;
  EXPECT_EQ(room["threads"], 1);  // the plan's CPUs per task, not the machine's

  ASSERT_EQ(Recon({"batch", root.string(), "--work", local.string(), "-q"}).exit_code, 3);
  const auto a = nlohmann::json::parse(ReadFileOrDie(local / "batch" / "summary.json"));
  const auto b = nlohmann::json::parse(ReadFileOrDie(work / "batch" / "summary.json"));
  EXPECT_EQ(a["ok"], b["ok"]);
  EXPECT_EQ(a["failed"], b["failed"]);
  for (size_t i = 0; i < a["sessions"].size(); ++i)
    for (const char* key : {"run", "status", "exit_code", "error", "frames"})
      EXPECT_EQ(a["sessions"][i][key], b["sessions"][i][key]) << key;
  for (const char* file : {"trajectory.txt", "mesh.glb", "map.bt"})
    EXPECT_EQ(ReadFileOrDie(local / "runs" / "room" / file), ReadFileOrDie(work / "runs" / "room" / file)) << file;
}

}  // namespace
}  // namespace recon::test
