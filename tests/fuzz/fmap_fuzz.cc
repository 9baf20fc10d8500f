// Fuzz harness: map files (slam/map/map_io.h). The input is the body after the magic and the
// version; the harness adds the header, a valid checksum and the end marker, so every input
// reaches the decoder instead of stopping at the checksum. The first byte picks the version
// (even 1, odd 2). A map that reads is restored into a live Map, as load_map does.
#include "slam/map/map.h"
#include "slam/map/map_io.h"
#include "tests/fuzz/fuzz_support.h"

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

namespace {
uint64_t Fnv1a(const std::string& s) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (const unsigned char c : s) {
    h ^= c;
    h *= 0x100000001b3ull;
  }
  return h;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const uint32_t version = (data[0] & 1) ? 2 : 1;
  std::string file = "FATHOMAP";
  file.append(reinterpret_cast<const char*>(&version), 4);
  file.append(reinterpret_cast<const char*>(data + 1), size - 1);
  const uint64_t sum = Fnv1a(file);
  file.append(reinterpret_cast<const char*>(&sum), 8);
  file.append("FMAPEND\0", 8);
  const auto path = fathom::fuzz::ScratchDir() / "map.fmap";
  fathom::fuzz::WriteWhole(path, file);
  fathom::MapSnapshot snapshot;
  std::string error;
  if (fathom::ReadMapFile(path.string(), &snapshot, &error)) {
    fathom::Map map;
    std::lock_guard<std::mutex> lock(map.mutex());
    fathom::RestoreMap(snapshot, &map);
  } else if (error.empty()) {
    __builtin_trap();
  }
  return 0;
}
