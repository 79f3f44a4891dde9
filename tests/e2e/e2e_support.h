// Helpers for the end-to-end tests that drive the `recon` executable.
#pragma once

#include <nlohmann/json.hpp>

#include <sys/types.h>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "tests/support/test_support.h"

namespace recon::test {

// Copies a directory tree.
void CopyTree(const std::filesystem::path& from, const std::filesystem::path& to);

// Relative path -> content digest (hex) of every file under `root`, skipping the cache's .tmp and
// .trash areas. Two equal maps mean bit-identical trees.
std::map<std::string, std::string> TreeDigest(const std::filesystem::path& root);

// Runs build/recon with `args`.
CommandResult Recon(const std::vector<std::string>& args);

// runs/<name>/run.json of a work directory, read through the manifest module (pipeline/manifest):
// it fails the test unless the typed manifest writes it back unchanged. Throws InputError as
// ReadManifestFile.
nlohmann::json RunJson(const std::filesystem::path& work, const std::string& name);

// The stage record of a run manifest; fails the test when absent.
nlohmann::json StageOf(const nlohmann::json& run, const std::string& stage);

// The non-empty lines of a text.
std::vector<std::string> Lines(const std::string& text);

// The fr1/desk 9-frame sample session in the repository.
std::filesystem::path DeskSession();

// The frames [first, end) of a TUM session by colour index: rgb.txt and depth.txt cut to their time
// window, the image folders linked, the ground truth (whole) and session.yaml copied.
void CutSession(const std::filesystem::path& from, const std::filesystem::path& to, size_t first, size_t end);

// Starts args[0] (a path) with args as its argv, stdout and stderr to /dev/null, and returns at once
// with its pid (the caller signals and waits for it).
pid_t SpawnQuiet(const std::vector<std::string>& args);

}  // namespace recon::test
