// PngDecoder: a fast decoder (libdeflate) for the 8-bit grey and colour PNGs datasets hold.
#pragma once

#include <opencv2/core/mat.hpp>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

struct libdeflate_decompressor;

namespace fathom {

// What a PNG's IHDR declares.
struct PngHeader {
  int width = 0;
  int height = 0;
  int bit_depth = 0;
  int color_type = 0;  // 0 grey, 2 RGB, 3 palette, 4 grey + alpha, 6 RGBA
  int interlace = 0;   // 0 none, 1 Adam7
};

// Reads the signature and IHDR of a PNG held in memory; false when it does not start like one.
bool ReadPngHeader(const uint8_t* data, size_t size, PngHeader* header);

// Decodes the PNG variants recorded datasets hold — 8-bit grey (colour type 0) and 8-bit RGB
// (colour type 2), not interlaced, no tRNS chunk — into an 8-bit grey or BGR cv::Mat, with the
// same pixels as cv::imdecode(..., IMREAD_UNCHANGED). The whole zlib stream is inflated at once
// by libdeflate (several times faster than libpng's zlib) and unfiltered straight into the
// caller's image, so a decoder reused frame after frame allocates nothing. Every other variant
// (16-bit, palette, alpha, sub-byte depths, interlaced, transparency) is kUnsupported: the
// caller falls back to cv::imdecode. Chunk CRCs and the zlib checksum are verified, as libpng
// does. Thread-compatible: one decoder per thread.
class PngDecoder {
 public:
  enum class Result {
    kOk,
    kUnsupported,  // a valid-looking PNG of a variant this decoder leaves to cv::imdecode
    kCorrupt,      // not a PNG, truncated, bad CRC or zlib data; `error` says which
  };

  PngDecoder();
  ~PngDecoder();
  PngDecoder(const PngDecoder&) = delete;
  PngDecoder& operator=(const PngDecoder&) = delete;

  // Decodes `data` into `image`: in place when it already has the PNG's size and type
  // (CV_8UC1 for grey, CV_8UC3 for colour), else `image` is (re)allocated. On kUnsupported and
  // kCorrupt `image` is left as it was; `error` (may be null) gets one sentence without a file
  // name.
  Result Decode(const uint8_t* data, size_t size, cv::Mat* image, std::string* error);

 private:
  libdeflate_decompressor* inflater_ = nullptr;
  std::vector<uint8_t> idat_;      // the IDAT chunks' data joined, when there are several
  std::vector<uint8_t> filtered_;  // the inflated scanlines, a filter byte before each
  std::vector<uint8_t> zeros_;     // the row "above" the first one
};

}  // namespace fathom
