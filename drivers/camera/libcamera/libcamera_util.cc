// Pure helpers of the libcamera backend: camera selection, format choice, control conversion.
#include "drivers/camera/libcamera/libcamera_util.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>

namespace fathom {
namespace {

bool Has(std::span<const std::string> offered, std::string_view name) {
  return std::find(offered.begin(), offered.end(), name) != offered.end();
}

}  // namespace

int FindCameraId(std::span<const std::string> ids, std::string_view wanted, std::string* why) {
  for (size_t i = 0; i < ids.size(); ++i) {
    if (ids[i] == wanted) return static_cast<int>(i);
  }
  int index = -1;
  const auto [end, ec] = std::from_chars(wanted.data(), wanted.data() + wanted.size(), index);
  if (ec == std::errc() && end == wanted.data() + wanted.size() && !wanted.empty()) {
    if (index >= 0 && index < static_cast<int>(ids.size())) return index;
    *why = "there is no camera number " + std::string(wanted) + " (" + std::to_string(ids.size()) +
           " found)";
    return -1;
  }
  int found = -1;
  for (size_t i = 0; i < ids.size(); ++i) {
    if (!wanted.empty() && ids[i].find(wanted) != std::string::npos) {
      if (found >= 0) {
        *why = "'" + std::string(wanted) + "' matches both '" + ids[found] + "' and '" + ids[i] +
               "'; give the full id";
        return -1;
      }
      found = static_cast<int>(i);
    }
  }
  if (found < 0) {
    std::string list;
    for (const std::string& id : ids) list += (list.empty() ? "" : ", ") + id;
    *why = "no camera id matches '" + std::string(wanted) +
           "' (found: " + (list.empty() ? std::string("none") : list) + ")";
  }
  return found;
}

bool ChooseLibcameraFormat(PixelFormat wanted, std::span<const std::string> offered,
                           LibcameraFormatChoice* choice) {
  auto pick = [&](std::string_view name, SourceLayout layout, PixelFormat delivered) {
    if (!Has(offered, name)) return false;
    *choice = {std::string(name), layout, delivered};
    return true;
  };
  switch (wanted) {
    case PixelFormat::kMono8:
      return pick("R8", SourceLayout::kCopy, PixelFormat::kMono8) ||
             pick("YUV420", SourceLayout::kCopy, PixelFormat::kMono8) ||
             pick("NV12", SourceLayout::kCopy, PixelFormat::kMono8) ||
             pick("YUYV", SourceLayout::kYuyvToMono, PixelFormat::kMono8);
    case PixelFormat::kBgr8:
      return pick("RGB888", SourceLayout::kCopy, PixelFormat::kBgr8) ||
             pick("YUYV", SourceLayout::kYuyvToBgr, PixelFormat::kBgr8);
    case PixelFormat::kRgb8:
      return pick("BGR888", SourceLayout::kCopy, PixelFormat::kRgb8) ||
             pick("RGB888", SourceLayout::kCopy, PixelFormat::kBgr8);
    case PixelFormat::kBayerRG8:
      return pick("SRGGB8", SourceLayout::kCopy, wanted) ||
             pick("RGB888", SourceLayout::kCopy, PixelFormat::kBgr8);
    case PixelFormat::kBayerGR8:
      return pick("SGRBG8", SourceLayout::kCopy, wanted) ||
             pick("RGB888", SourceLayout::kCopy, PixelFormat::kBgr8);
    case PixelFormat::kBayerGB8:
      return pick("SGBRG8", SourceLayout::kCopy, wanted) ||
             pick("RGB888", SourceLayout::kCopy, PixelFormat::kBgr8);
    case PixelFormat::kBayerBG8:
      return pick("SBGGR8", SourceLayout::kCopy, wanted) ||
             pick("RGB888", SourceLayout::kCopy, PixelFormat::kBgr8);
  }
  return false;
}

float AnalogueGainOfDb(double gain_db) {
  return static_cast<float>(std::pow(10.0, std::max(0.0, gain_db) / 20.0));
}

double DbOfAnalogueGain(double gain) { return gain > 0 ? 20.0 * std::log10(gain) : 0.0; }

std::array<int64_t, 2> FrameDurationLimitsUs(double rate_hz) {
  if (rate_hz <= 0) return {0, 0};
  const int64_t us = static_cast<int64_t>(std::llround(1e6 / rate_hz));
  return {us, us};
}

}  // namespace fathom
