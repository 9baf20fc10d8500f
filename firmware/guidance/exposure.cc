// Exposure control: object-only metering around in-range stereo points and a log-domain
// proportional controller capped by the motion-blur budget.
#include "firmware/guidance/exposure.h"

#include <algorithm>
#include <cmath>

namespace fathom {

const char* ExposureModeName(ExposureMode mode) {
  switch (mode) {
    case ExposureMode::kAuto:
      return "auto";
    case ExposureMode::kManual:
      return "manual";
    case ExposureMode::kFixed:
      return "fixed";
  }
  return "auto";
}
namespace {

constexpr int kPatchRadius = 2;  // 5×5
constexpr int kGridStep = 4;     // sampling step of the whole-image and centre-weighted means
constexpr double kSaturatedLevel = 250.0;
constexpr double kDarkLevel = 1.0;

// Mean of the channels of one pixel.
inline int PixelSum(const uint8_t* p, int channels) {
  int sum = p[0];
  if (channels == 3) sum += p[1] + p[2];
  return sum;
}

MeterResult MeterGrid(const Image& image, bool centre_weighted) {
  MeterResult result;
  result.mode_used = centre_weighted ? MeteringMode::kCentreWeighted : MeteringMode::kWholeImage;
  const int channels = BytesPerPixel(image.format());
  const double cx = 0.5 * (image.width() - 1);
  const double cy = 0.5 * (image.height() - 1);
  const double sigma = 0.25 * std::min(image.width(), image.height());
  const double inv_two_sigma2 = 1.0 / (2.0 * sigma * sigma);
  double sum = 0.0;
  double weight_sum = 0.0;
  for (int y = kGridStep / 2; y < image.height(); y += kGridStep) {
    const uint8_t* row = image.row(y);
    const double dy2 = (y - cy) * (y - cy);
    for (int x = kGridStep / 2; x < image.width(); x += kGridStep) {
      const double w =
          centre_weighted ? std::exp(-((x - cx) * (x - cx) + dy2) * inv_two_sigma2) : 1.0;
      sum += w * PixelSum(row + x * channels, channels) / channels;
      weight_sum += w;
    }
  }
  result.level = weight_sum > 0.0 ? sum / weight_sum : 0.0;
  return result;
}

}  // namespace

MeterResult MeterImage(const Image& image, std::span<const StereoPoint> points, double min_depth_m,
                       double max_depth_m, MeteringMode mode) {
  if (image.empty()) return {};
  if (mode == MeteringMode::kWholeImage) return MeterGrid(image, false);
  if (mode == MeteringMode::kCentreWeighted) return MeterGrid(image, true);

  const int channels = BytesPerPixel(image.format());
  int64_t sum = 0;
  int patches = 0;
  for (const StereoPoint& p : points) {
    if (!(p.depth_m >= min_depth_m && p.depth_m <= max_depth_m)) continue;
    const int x0 = static_cast<int>(std::lround(p.u)) - kPatchRadius;
    const int y0 = static_cast<int>(std::lround(p.v)) - kPatchRadius;
    if (x0 < 0 || y0 < 0 || x0 + 2 * kPatchRadius >= image.width() ||
        y0 + 2 * kPatchRadius >= image.height()) {
      continue;
    }
    for (int y = y0; y <= y0 + 2 * kPatchRadius; ++y) {
      const uint8_t* row = image.row(y);
      for (int x = x0; x <= x0 + 2 * kPatchRadius; ++x)
        sum += PixelSum(row + x * channels, channels);
    }
    ++patches;
  }
  if (patches == 0) {
    MeterResult result = MeterGrid(image, true);
    result.fallback = true;
    return result;
  }
  MeterResult result;
  result.mode_used = MeteringMode::kObject;
  result.patch_count = patches;
  constexpr int kPatchPixels = (2 * kPatchRadius + 1) * (2 * kPatchRadius + 1);
  result.level =
      static_cast<double>(sum) / (static_cast<double>(patches) * kPatchPixels * channels);
  return result;
}

ExposureCommand ExposureController::Split(double product_us, double exposure_cap_us) const {
  const ExposureLimits& lim = config_.limits;
  const double cap = std::clamp(exposure_cap_us, lim.exposure_min_us, lim.exposure_max_us);
  ExposureCommand cmd;
  cmd.exposure_us = std::clamp(product_us, lim.exposure_min_us, cap);
  cmd.blur_capped = product_us > cap && cap < lim.exposure_max_us;
  const double gain_db = 20.0 * std::log10(product_us / cmd.exposure_us);
  cmd.gain_db = std::clamp(gain_db, lim.gain_min_db, lim.gain_max_db);
  return cmd;
}

double ExposureController::BlurCapUs(const ExposureInput& input) const {
  const double max_us = config_.limits.exposure_max_us;
  if (!input.has_speed || input.gsd_m <= 0.0) return max_us;
  // Blur rate in pixels per second.
  const double px_per_s = config_.speed_margin * (input.speed_mps / input.gsd_m +
                                                  input.angular_rate_radps * input.focal_px);
  if (px_per_s <= 0.0) return max_us;
  return std::min(max_us, config_.blur_tolerance_px / px_per_s * 1e6);
}

ExposureCommand ExposureController::Update(const ExposureInput& input) const {
  const ExposureLimits& lim = config_.limits;
  ExposureCommand cmd;
  switch (config_.mode) {
    case ExposureMode::kFixed:
      cmd.exposure_us = input.exposure_us;
      cmd.gain_db = input.gain_db;
      return cmd;
    case ExposureMode::kManual:
      cmd.exposure_us =
          std::clamp(config_.manual_exposure_us, lim.exposure_min_us, lim.exposure_max_us);
      cmd.gain_db = std::clamp(config_.manual_gain_db, lim.gain_min_db, lim.gain_max_db);
      cmd.changed = cmd.exposure_us != input.exposure_us || cmd.gain_db != input.gain_db;
      return cmd;
    case ExposureMode::kAuto:
      break;
  }

  const double cap_us = BlurCapUs(input);

  // Log-domain error; saturated and black frames carry no ratio, so take the largest step.
  double error_log = 0.0;
  const double level = input.meter.level;
  if (level >= kSaturatedLevel) {
    error_log = -config_.max_step_log;
  } else if (level <= kDarkLevel) {
    error_log = config_.max_step_log;
  } else {
    error_log = std::log(config_.target_level / level);
  }
  const bool clipped = level >= kSaturatedLevel || level <= kDarkLevel;
  const double step = clipped ? error_log
                              : std::clamp(config_.damping * error_log, -config_.max_step_log,
                                           config_.max_step_log);
  const double product_us = input.exposure_us * std::pow(10.0, input.gain_db / 20.0);
  const bool within_deadband = std::abs(error_log) < config_.deadband_log;
  const bool over_cap = input.exposure_us > cap_us * 1.001;
  if (within_deadband && !over_cap) {
    cmd.exposure_us = input.exposure_us;
    cmd.gain_db = input.gain_db;
    cmd.blur_capped = cap_us < lim.exposure_max_us && input.exposure_us >= cap_us * 0.999;
    return cmd;
  }
  cmd = Split(product_us * std::exp(within_deadband ? 0.0 : step), cap_us);
  cmd.changed = std::abs(cmd.exposure_us - input.exposure_us) > 1e-6 ||
                std::abs(cmd.gain_db - input.gain_db) > 1e-6;
  return cmd;
}

}  // namespace fathom
