// Image: an 8-bit image that owns its pixels or lends a camera's buffer without copying.
#pragma once

#include <opencv2/core/mat.hpp>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string_view>

namespace fathom {

// Pixel layouts the cameras deliver and the pipeline uses. Bayer patterns are named as in
// GenICam SFNC (BayerRG8: the first row starts R G R G ...).
enum class PixelFormat : uint8_t {
  kMono8,
  kBayerRG8,
  kBayerGR8,
  kBayerGB8,
  kBayerBG8,
  kRgb8,  // interleaved R, G, B
  kBgr8,  // interleaved B, G, R (OpenCV's order)
};

// Bytes per pixel of `format` (1 or 3).
int BytesPerPixel(PixelFormat format);
// Whether `format` is a Bayer mosaic.
bool IsBayer(PixelFormat format);
// The SFNC name ("Mono8", "BayerRG8", "RGB8", ...).
std::string_view PixelFormatName(PixelFormat format);
// Parses an SFNC name; returns false for an unknown name.
bool ParsePixelFormat(std::string_view name, PixelFormat* format);

// An image whose pixels live either in memory it owns or in a buffer lent by its producer
// (a camera buffer from a pool). `keep_alive` holds the producer's buffer until the last copy
// of the Image is dropped; copying an Image copies the reference, not the pixels, and never
// allocates. Thread-compatible: an Image may be handed between threads, not written from two.
class Image {
 public:
  Image() = default;

  // A new image of the given size with its own (uninitialised) pixels.
  static Image Allocate(int width, int height, PixelFormat format);
  // Lends `data` (rows `stride` bytes apart) for as long as `keep_alive` lives.
  static Image Wrap(uint8_t* data, int width, int height, int stride, PixelFormat format,
                    std::shared_ptr<const void> keep_alive);
  // Copies `mat` (CV_8UC1 as Mono8 unless `format` says Bayer, CV_8UC3 as Bgr8).
  static Image FromMat(const cv::Mat& mat, PixelFormat format);

  bool empty() const { return data_ == nullptr; }
  int width() const { return width_; }
  int height() const { return height_; }
  int stride() const { return stride_; }
  PixelFormat format() const { return format_; }
  uint8_t* data() const { return data_; }
  uint8_t* row(int y) const { return data_ + static_cast<std::ptrdiff_t>(y) * stride_; }
  size_t size_bytes() const { return static_cast<size_t>(stride_) * height_; }

  // A cv::Mat header on the same pixels (no copy); valid while this Image (or a copy) lives.
  cv::Mat Mat() const;
  // A deep copy with its own pixels.
  Image Clone() const;

 private:
  std::shared_ptr<const void> owner_;
  uint8_t* data_ = nullptr;
  int width_ = 0;
  int height_ = 0;
  int stride_ = 0;
  PixelFormat format_ = PixelFormat::kMono8;
};

}  // namespace fathom
