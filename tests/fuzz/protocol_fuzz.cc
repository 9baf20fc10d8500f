// Fuzz harness: the phone protocol (firmware/web/protocol.h): a viewer's text frame and a
// binary frame header, as the web server parses them from the network.
#include "firmware/web/protocol.h"

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  fathom::web::ClientMessage message;
  std::string error;
  if (!fathom::web::ParseClientMessage(text, &message, &error) && error.empty()) __builtin_trap();
  fathom::web::BinaryHeader header;
  fathom::web::ParseBinaryHeader(std::span<const uint8_t>(data, size), &header, &error);
  return 0;
}
