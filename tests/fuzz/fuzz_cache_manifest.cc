// A cache entry's manifest.json, through Cache::Lookup on an entry folder that holds the manifest and
// one data file. A manifest that does not check out makes the entry a miss (moved aside, reported):
// Lookup returns std::nullopt; one that does must describe exactly the files it lists.
#include "pipeline/cache/cache.h"
#include "pipeline/core/error.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  static Cache* cache = new Cache(fuzz::ScratchDir() / "cache", nullptr);
  // The seeds' entry: stage "decode", key = HashString("fuzz"), one file "frame.bin".
  const Digest key = HashString("fuzz");
  const std::filesystem::path dir = cache->EntryDir("decode", key);
  fuzz::WriteBytes(dir / "frame.bin", "recon fuzz cache entry\n");
  fuzz::WriteBytes(dir / "manifest.json", fuzz::AsText(data, size));
  fuzz::ExpectReturnOrError("cache_manifest", [&] {
    bool damaged = true;
    const std::optional<CacheEntry> entry = cache->Lookup("decode", key, Cache::Load::kKeepFiles, &damaged);
    fuzz::Require(entry.has_value() != damaged, "cache_manifest", "an entry is both found and damaged (or neither)");
    if (entry) fuzz::Require(entry->meta().is_object(), "cache_manifest", "an entry without its meta object");
    if (entry)
      for (const auto& f : entry->manifest()["files"]) {
        const std::string name = f["name"].get<std::string>();
        fuzz::Require(entry->Has(name) && HashString(entry->File(name)).Hex() == f["xxh3_128"].get<std::string>(),
                      "cache_manifest", "a listed file is absent or differs from its checksum: " + name);
      }
  });
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  return 0;
}
