// What the fuzz harnesses share: a private scratch folder per process and whole-file writes, so
// harnesses of parsers that take a path can hand them the fuzzer's bytes.
// Called from LLVMFuzzerTestOneInput (one thread).
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace fathom::fuzz {

// A folder of this process under the temporary directory, made on first use.
inline const std::filesystem::path& ScratchDir() {
  static const std::filesystem::path dir = [] {
    std::filesystem::path p =
        std::filesystem::temp_directory_path() / ("fathom-fuzz-" + std::to_string(::getpid()));
    std::filesystem::create_directories(p);
    return p;
  }();
  return dir;
}

// Writes `bytes` to `path` (its folders made), replacing what was there.
inline void WriteWhole(const std::filesystem::path& path, std::string_view bytes) {
  std::error_code ec;
  std::filesystem::create_directories(path.parent_path(), ec);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Splits the input into parts at every "\n----\n" (the harnesses of multi-file parsers give
// each part a file of their own); at most `max_parts`, the last taking the rest.
inline std::vector<std::string_view> SplitParts(std::string_view in, size_t max_parts) {
  std::vector<std::string_view> parts;
  constexpr std::string_view kSep = "\n----\n";
  while (parts.size() + 1 < max_parts) {
    const size_t at = in.find(kSep);
    if (at == std::string_view::npos) break;
    parts.push_back(in.substr(0, at));
    in.remove_prefix(at + kSep.size());
  }
  parts.push_back(in);
  return parts;
}

}  // namespace fathom::fuzz
