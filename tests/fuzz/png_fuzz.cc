// Fuzz harness: the replay's PNG decoder (drivers/camera/replay/png_decoder.h). Chunk CRCs are
// recomputed before decoding (a fuzzer cannot guess them), so inputs reach the IHDR checks, the
// inflate and the unfiltering instead of stopping at the first CRC; the zlib stream's own
// Adler-32 is left as it is. One decoder is reused input after input, as the replay does.
#include "drivers/camera/replay/png_decoder.h"

#include <zlib.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace {
uint32_t Be32(const uint8_t* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | p[3];
}
// Rewrites the CRC of every whole chunk after the 8-byte signature.
void FixCrcs(std::vector<uint8_t>* png) {
  size_t at = 8;
  while (at + 12 <= png->size()) {
    const uint32_t length = Be32(png->data() + at);
    if (length > png->size() - at - 12) break;
    const uLong crc = crc32(0, png->data() + at + 4, static_cast<uInt>(length + 4));
    uint8_t* out = png->data() + at + 8 + length;
    out[0] = static_cast<uint8_t>(crc >> 24);
    out[1] = static_cast<uint8_t>(crc >> 16);
    out[2] = static_cast<uint8_t>(crc >> 8);
    out[3] = static_cast<uint8_t>(crc);
    at += 12 + length;
  }
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static fathom::PngDecoder decoder;
  static cv::Mat image;
  std::vector<uint8_t> png(data, data + size);
  FixCrcs(&png);
  std::string error;
  const auto result = decoder.Decode(png.data(), png.size(), &image, &error);
  if (result == fathom::PngDecoder::Result::kCorrupt && error.empty()) __builtin_trap();
  fathom::PngHeader header;
  fathom::ReadPngHeader(png.data(), png.size(), &header);
  return 0;
}
