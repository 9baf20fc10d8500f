#include "drivers/virtual/texture.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cassert>

namespace fathom {
namespace {

uint32_t Pack(int r, int g, int b) {
  return static_cast<uint32_t>(r) | (static_cast<uint32_t>(g) << 8) |
         (static_cast<uint32_t>(b) << 16) | 0xff000000u;
}

int Channel(uint32_t texel, int c) { return static_cast<int>((texel >> (8 * c)) & 0xffu); }

}  // namespace

Texture Texture::FromMat(const cv::Mat& image, int size) {
  assert(size > 0 && (size & (size - 1)) == 0);
  Texture texture;
  cv::Mat bgr;
  if (image.channels() == 1) {
    cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, bgr, cv::COLOR_BGRA2BGR);
  } else {
    bgr = image;
  }
  if (bgr.depth() != CV_8U) bgr.convertTo(bgr, CV_8U);
  texture.is_colour_ = false;
  if (image.channels() >= 3) {
    cv::Mat channels[3];
    cv::split(bgr, channels);
    texture.is_colour_ = cv::norm(channels[0], channels[1], cv::NORM_INF) > 8 ||
                         cv::norm(channels[1], channels[2], cv::NORM_INF) > 8;
  }
  const int side = std::min(bgr.cols, bgr.rows);
  cv::Mat square = bgr(cv::Rect((bgr.cols - side) / 2, (bgr.rows - side) / 2, side, side));
  cv::Mat resized;
  cv::resize(square, resized, cv::Size(size, size), 0, 0,
             side > size ? cv::INTER_AREA : cv::INTER_CUBIC);

  while ((1 << texture.log2_size_) < size) ++texture.log2_size_;
  std::vector<uint32_t> level0(static_cast<size_t>(size) * size);
  for (int y = 0; y < size; ++y) {
    const uint8_t* row = resized.ptr<uint8_t>(y);
    for (int x = 0; x < size; ++x) {
      level0[static_cast<size_t>(y) * size + x] =
          Pack(row[3 * x + 2], row[3 * x + 1], row[3 * x + 0]);
    }
  }
  texture.levels_.push_back(std::move(level0));
  for (int s = size / 2; s >= 1; s /= 2) {
    const std::vector<uint32_t>& finer = texture.levels_.back();
    const int fs = s * 2;
    std::vector<uint32_t> coarser(static_cast<size_t>(s) * s);
    for (int y = 0; y < s; ++y) {
      for (int x = 0; x < s; ++x) {
        const uint32_t a = finer[static_cast<size_t>(2 * y) * fs + 2 * x];
        const uint32_t b = finer[static_cast<size_t>(2 * y) * fs + 2 * x + 1];
        const uint32_t c = finer[static_cast<size_t>(2 * y + 1) * fs + 2 * x];
        const uint32_t d = finer[static_cast<size_t>(2 * y + 1) * fs + 2 * x + 1];
        int rgb[3];
        for (int ch = 0; ch < 3; ++ch) {
          rgb[ch] = (Channel(a, ch) + Channel(b, ch) + Channel(c, ch) + Channel(d, ch) + 2) / 4;
        }
        coarser[static_cast<size_t>(y) * s + x] = Pack(rgb[0], rgb[1], rgb[2]);
      }
    }
    texture.levels_.push_back(std::move(coarser));
  }
  for (const std::vector<uint32_t>& level : texture.levels_) {
    std::vector<uint8_t> luma(level.size());
    std::array<std::vector<uint8_t>, 3> planes;
    for (std::vector<uint8_t>& plane : planes) plane.resize(level.size());
    for (size_t i = 0; i < level.size(); ++i) {
      luma[i] = static_cast<uint8_t>((299 * Channel(level[i], 0) + 587 * Channel(level[i], 1) +
                                      114 * Channel(level[i], 2) + 500) /
                                     1000);
      for (int ch = 0; ch < 3; ++ch) planes[ch][i] = static_cast<uint8_t>(Channel(level[i], ch));
    }
    texture.luma_.push_back(std::move(luma));
    texture.channels_.push_back(std::move(planes));
  }
  return texture;
}

bool Texture::Load(const std::string& path, int size, Texture* texture, std::string* error) {
  cv::Mat image = cv::imread(path, cv::IMREAD_ANYCOLOR);
  if (image.empty()) {
    if (error != nullptr) {
      *error = path +
               ": cannot read the texture image (is the Debian package that ships it "
               "installed? see toolchain/packages-apt.txt)";
    }
    return false;
  }
  *texture = FromMat(image, size);
  return true;
}

}  // namespace fathom
