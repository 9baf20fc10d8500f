// Texture: a square, power-of-two, mip-mapped RGBA8 image that scene pieces are painted with.
#pragma once

#include <opencv2/core/mat.hpp>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace fathom {

// A tiling texture (coordinates wrap) with a full mip pyramid, so that a surface seen from far
// away is sampled from a pre-filtered level instead of aliasing. Texels are packed as 0xAABBGGRR
// (R in the low byte); values are albedo × 255, used linearly by the renderer. Immutable after
// construction, so one texture may be sampled from any number of threads.
class Texture {
 public:
  Texture() = default;

  // From a greyscale or BGR(A) image: the centre square is cropped and resized to
  // `size`×`size` (`size` a power of two), then the pyramid is built by 2×2 box filtering.
  static Texture FromMat(const cv::Mat& image, int size);
  // Loads an image file (any format OpenCV reads); false with one sentence in `error` when the
  // file is missing or unreadable.
  static bool Load(const std::string& path, int size, Texture* texture, std::string* error);

  bool empty() const { return levels_.empty(); }
  int levels() const { return static_cast<int>(levels_.size()); }
  int log2_size() const { return log2_size_; }
  // Level `level` (0 = full size), (size >> level)² texels, row-major.
  const uint32_t* level(int level) const { return levels_[level].data(); }
  // The same level as luminance (0.299 R + 0.587 G + 0.114 B), one byte a texel, for Mono8
  // rendering (a quarter of the memory traffic of RGBA).
  const uint8_t* luma(int level) const { return luma_[level].data(); }
  // One colour channel (0 R, 1 G, 2 B) of the same level, one byte a texel, for Bayer mosaics.
  const uint8_t* channel(int level, int ch) const { return channels_[level][ch].data(); }
  // Whether the source had colour (a greyscale source gives R = G = B).
  bool is_colour() const { return is_colour_; }

 private:
  std::vector<std::vector<uint32_t>> levels_;
  std::vector<std::vector<uint8_t>> luma_;
  std::vector<std::array<std::vector<uint8_t>, 3>> channels_;
  int log2_size_ = 0;
  bool is_colour_ = false;
};

}  // namespace fathom
