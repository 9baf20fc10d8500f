// Fuzz harness: fathom.yaml (firmware/app/config.h), parsed and validated from text.
#include "firmware/app/config.h"

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  fathom::FathomConfig config;
  std::string error;
  if (!fathom::ParseConfig(text, "fathom.yaml", "/nonexistent", &config, &error) && error.empty()) {
    __builtin_trap();  // a refusal always says why
  }
  return 0;
}
