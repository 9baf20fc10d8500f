// Pure helpers of the V4L2 backend: pixel format choice, fourcc names, control value mapping.
#include "drivers/camera/v4l2/v4l2_format.h"

#include <linux/videodev2.h>

#include <algorithm>
#include <cmath>

namespace fathom {
namespace {

int32_t ClampStep(double value, const V4l2ControlRange& range) {
  const int32_t step = std::max(1, range.step);
  double v =
      std::clamp(value, static_cast<double>(range.minimum), static_cast<double>(range.maximum));
  v = range.minimum + std::round((v - range.minimum) / step) * step;
  return static_cast<int32_t>(std::min(v, static_cast<double>(range.maximum)));
}

bool Offers(std::span<const uint32_t> offered, uint32_t fourcc) {
  return std::find(offered.begin(), offered.end(), fourcc) != offered.end();
}

}  // namespace

uint32_t V4l2FourccOf(PixelFormat format) {
  switch (format) {
    case PixelFormat::kMono8:
      return V4L2_PIX_FMT_GREY;
    case PixelFormat::kBayerRG8:
      return V4L2_PIX_FMT_SRGGB8;
    case PixelFormat::kBayerGR8:
      return V4L2_PIX_FMT_SGRBG8;
    case PixelFormat::kBayerGB8:
      return V4L2_PIX_FMT_SGBRG8;
    case PixelFormat::kBayerBG8:
      return V4L2_PIX_FMT_SBGGR8;
    case PixelFormat::kRgb8:
      return V4L2_PIX_FMT_RGB24;
    case PixelFormat::kBgr8:
      return V4L2_PIX_FMT_BGR24;
  }
  return 0;
}

bool ChooseV4l2Format(PixelFormat wanted, std::span<const uint32_t> offered,
                      V4l2FormatChoice* choice) {
  const uint32_t same = V4l2FourccOf(wanted);
  if (Offers(offered, same)) {
    *choice = {same, SourceLayout::kCopy, wanted};
    return true;
  }
  if (Offers(offered, V4L2_PIX_FMT_YUYV)) {
    if (wanted == PixelFormat::kMono8) {
      *choice = {V4L2_PIX_FMT_YUYV, SourceLayout::kYuyvToMono, PixelFormat::kMono8};
    } else {
      *choice = {V4L2_PIX_FMT_YUYV, SourceLayout::kYuyvToBgr, PixelFormat::kBgr8};
    }
    return true;
  }
  return false;
}

std::string FourccName(uint32_t fourcc) {
  std::string name(4, ' ');
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((fourcc >> (8 * i)) & 0xff);
    name[i] = (c >= 32 && c < 127) ? c : '?';
  }
  return name;
}

int32_t ExposureAbsoluteValue(double exposure_us, const V4l2ControlRange& range) {
  return ClampStep(exposure_us / 100.0, range);
}

int32_t ExposureLinesValue(double exposure_us, double line_time_us, const V4l2ControlRange& range) {
  return ClampStep(line_time_us > 0 ? exposure_us / line_time_us : range.minimum, range);
}

int32_t GainValue(double gain_db, double max_db, const V4l2ControlRange& range) {
  if (max_db <= 0 || range.maximum <= range.minimum) return range.minimum;
  const double db = std::clamp(gain_db, 0.0, max_db);
  const double fraction = (std::pow(10.0, db / 20.0) - 1.0) / (std::pow(10.0, max_db / 20.0) - 1.0);
  return ClampStep(range.minimum + fraction * (range.maximum - range.minimum), range);
}

double GainDbOfValue(int32_t value, double max_db, const V4l2ControlRange& range) {
  if (max_db <= 0 || range.maximum <= range.minimum) return 0.0;
  const double fraction = std::clamp(
      static_cast<double>(value - range.minimum) / (range.maximum - range.minimum), 0.0, 1.0);
  return 20.0 * std::log10(1.0 + fraction * (std::pow(10.0, max_db / 20.0) - 1.0));
}

}  // namespace fathom
