#include "slam/base/image.h"

#include <array>
#include <cstring>
#include <utility>

namespace fathom {
namespace {

struct FormatInfo {
  PixelFormat format;
  std::string_view name;
  int bytes_per_pixel;
};

constexpr std::array<FormatInfo, 7> kFormats = {{
    {PixelFormat::kMono8, "Mono8", 1},
    {PixelFormat::kBayerRG8, "BayerRG8", 1},
    {PixelFormat::kBayerGR8, "BayerGR8", 1},
    {PixelFormat::kBayerGB8, "BayerGB8", 1},
    {PixelFormat::kBayerBG8, "BayerBG8", 1},
    {PixelFormat::kRgb8, "RGB8", 3},
    {PixelFormat::kBgr8, "BGR8", 3},
}};

const FormatInfo& Info(PixelFormat format) {
  for (const FormatInfo& info : kFormats) {
    if (info.format == format) return info;
  }
  return kFormats[0];
}

}  // namespace

int BytesPerPixel(PixelFormat format) { return Info(format).bytes_per_pixel; }

bool IsBayer(PixelFormat format) {
  return format == PixelFormat::kBayerRG8 || format == PixelFormat::kBayerGR8 ||
         format == PixelFormat::kBayerGB8 || format == PixelFormat::kBayerBG8;
}

std::string_view PixelFormatName(PixelFormat format) { return Info(format).name; }

bool ParsePixelFormat(std::string_view name, PixelFormat* format) {
  for (const FormatInfo& info : kFormats) {
    if (info.name == name) {
      *format = info.format;
      return true;
    }
  }
  return false;
}

Image Image::Allocate(int width, int height, PixelFormat format) {
  const int stride = width * BytesPerPixel(format);
  std::shared_ptr<uint8_t[]> pixels(new uint8_t[static_cast<size_t>(stride) * height]);
  uint8_t* data = pixels.get();
  return Wrap(data, width, height, stride, format, std::move(pixels));
}

Image Image::Wrap(uint8_t* data, int width, int height, int stride, PixelFormat format,
                  std::shared_ptr<const void> keep_alive) {
  Image image;
  image.owner_ = std::move(keep_alive);
  image.data_ = data;
  image.width_ = width;
  image.height_ = height;
  image.stride_ = stride;
  image.format_ = format;
  return image;
}

Image Image::FromMat(const cv::Mat& mat, PixelFormat format) {
  Image image = Allocate(mat.cols, mat.rows, format);
  const size_t row_bytes = static_cast<size_t>(mat.cols) * mat.elemSize();
  for (int y = 0; y < mat.rows; ++y) std::memcpy(image.row(y), mat.ptr(y), row_bytes);
  return image;
}

cv::Mat Image::Mat() const {
  if (empty()) return {};
  const int type = BytesPerPixel(format_) == 3 ? CV_8UC3 : CV_8UC1;
  return cv::Mat(height_, width_, type, data_, static_cast<size_t>(stride_));
}

Image Image::Clone() const {
  if (empty()) return {};
  Image copy = Allocate(width_, height_, format_);
  const size_t row_bytes = static_cast<size_t>(width_) * BytesPerPixel(format_);
  for (int y = 0; y < height_; ++y) std::memcpy(copy.row(y), row(y), row_bytes);
  return copy;
}

}  // namespace fathom
