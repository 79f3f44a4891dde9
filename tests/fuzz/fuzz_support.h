// What every harness shares: the contract check and a private scratch folder.
//
// The contract of a recon parser under fuzzing: for any bytes it either returns or throws a
// recon::Error (InputError, ConfigError, IoError: an error the user is shown, exit code 2-4). Anything
// else is a crash: another exception (std::out_of_range, nlohmann::json::type_error, ...), a sanitizer
// report, a hang (-timeout) or a memory bomb (-rss_limit_mb / -malloc_limit_mb); see scripts/fuzz.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <string_view>

namespace recon::fuzz {

// Runs `parse`; a recon::Error is the expected outcome for bad input, any other exception aborts with
// its type and message (libFuzzer then saves the input as a crash; a replay test fails).
void ExpectReturnOrError(const char* harness, const std::function<void()>& parse);

// Aborts with `what` when `ok` is false: for properties of a successful parse (e.g. a decoded image
// has 1 to 4 channels).
void Require(bool ok, const char* harness, const std::string& what);

// A folder private to this process (under /dev/shm when there is one, else the temporary folder),
// created on first use and removed at exit.
const std::filesystem::path& ScratchDir();

// Writes `bytes` to `path` (parents created), replacing it.
void WriteBytes(const std::filesystem::path& path, std::string_view bytes);

inline std::string_view AsText(const uint8_t* data, size_t size) { return {reinterpret_cast<const char*>(data), size}; }

}  // namespace recon::fuzz
