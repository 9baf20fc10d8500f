// Per-frame guidance: GSD and its class, distance, speed, allowed speed, predicted blur, gating.
#include "firmware/guidance/guidance.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace fathom {

const char* GsdClassName(GsdClass gsd_class) {
  switch (gsd_class) {
    case GsdClass::kUnknown:
      return "unknown";
    case GsdClass::kTooClose:
      return "blue";
    case GsdClass::kInRange:
      return "green";
    case GsdClass::kTooFar:
      return "red";
  }
  return "unknown";
}

const char* SpeedClassName(SpeedClass speed_class) {
  switch (speed_class) {
    case SpeedClass::kUnknown:
      return "unknown";
    case SpeedClass::kOk:
      return "green";
    case SpeedClass::kTooFast:
      return "red";
  }
  return "unknown";
}

GsdClass ClassifyGsd(double gsd_m, const GuidanceConfig& config) {
  if (!(gsd_m > 0.0)) return GsdClass::kUnknown;
  if (gsd_m < config.gsd_min_m) return GsdClass::kTooClose;
  if (gsd_m > config.gsd_max_m) return GsdClass::kTooFar;
  return GsdClass::kInRange;
}

double MaxSpeedMps(double gsd_m, double exposure_us, double blur_tolerance_px) {
  if (exposure_us <= 0.0) return std::numeric_limits<double>::infinity();
  return blur_tolerance_px * gsd_m / (exposure_us * 1e-6);
}

double MaxExposureUs(double gsd_m, double speed_mps, double blur_tolerance_px) {
  if (speed_mps <= 0.0) return std::numeric_limits<double>::infinity();
  return blur_tolerance_px * gsd_m / speed_mps * 1e6;
}

Guidance::Guidance(const GuidanceConfig& config) : config_(config) { scratch_.reserve(4096); }

namespace {

// Median of `values` (reordered in place); 0 for an empty span.
double MedianInPlace(std::span<float> values) {
  if (values.empty()) return 0.0;
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  double median = values[mid];
  if (values.size() % 2 == 0) {
    median = 0.5 * (median + *std::max_element(values.begin(), values.begin() + mid));
  }
  return median;
}

}  // namespace

GuidanceOutput Guidance::Update(const GuidanceInput& input, std::span<GsdClass> classes) {
  GuidanceOutput out;
  out.t_ns = input.t_ns;
  out.state = input.state;
  out.confidence = input.confidence;
  const bool tracking = IsTrusted(input.state);
  out.confident = tracking && input.confidence >= config_.min_confidence;

  // Depths of valid points; the view's distance and GSD are their medians.
  scratch_.clear();
  const double f = input.focal_px;
  for (size_t i = 0; i < input.points.size(); ++i) {
    const float z = input.points[i].depth_m;
    const bool valid = std::isfinite(z) && z > 0.0f && f > 0.0;
    const GsdClass c = valid ? ClassifyGsd(GsdM(z, f), config_) : GsdClass::kUnknown;
    if (!classes.empty() && i < classes.size()) classes[i] = c;
    if (!valid) continue;
    scratch_.push_back(z);
    if (c == GsdClass::kInRange) ++out.in_range_count;
  }
  out.point_count = static_cast<int>(scratch_.size());
  out.median_distance_m = MedianInPlace(scratch_);
  if (!scratch_.empty()) {
    // After nth_element the lower half sits before the median: its middle is the quartile.
    const auto lower_end = scratch_.begin() + scratch_.size() / 2;
    const auto quartile = scratch_.begin() + scratch_.size() / 4;
    std::nth_element(scratch_.begin(), quartile, std::max(lower_end, quartile + 1));
    out.near_distance_m = *quartile;
  }
  out.median_gsd_m = f > 0.0 ? GsdM(out.median_distance_m, f) : 0.0;
  out.gsd_class = ClassifyGsd(out.median_gsd_m, config_);

  // Speed and angular rate from this pose and the previous trusted one.
  if (tracking && has_previous_ && input.t_ns > previous_t_ns_ &&
      input.t_ns - previous_t_ns_ <= config_.max_speed_gap_ns) {
    const double dt = (input.t_ns - previous_t_ns_) * 1e-9;
    const Rigid3d prev_from_cur = previous_world_from_cam0_.Inverse() * input.world_from_cam0;
    out.speed_mps = prev_from_cur.translation().norm() / dt;
    out.angular_rate_radps = prev_from_cur.AngleRad() / dt;
    out.has_speed = true;
  }
  if (tracking) {
    has_previous_ = true;
    previous_t_ns_ = input.t_ns;
    previous_world_from_cam0_ = input.world_from_cam0;
  } else {
    has_previous_ = false;
  }

  // Blur budget. Translation blur assumes the imaged surface at the median depth moves across
  // the image at the rig's speed (the worst case: motion parallel to the image plane).
  const double t_s = input.exposure_us * 1e-6;
  if (out.median_gsd_m > 0.0) {
    out.v_max_mps = MaxSpeedMps(out.median_gsd_m, input.exposure_us, config_.blur_tolerance_px);
  }
  if (out.has_speed && out.median_gsd_m > 0.0) {
    out.blur_translation_px = out.speed_mps * t_s / out.median_gsd_m;
    out.blur_rotation_px = out.angular_rate_radps * t_s * f;
    out.blur_px = out.blur_translation_px + out.blur_rotation_px;
    out.sharp = out.blur_px <= config_.blur_tolerance_px;
    out.speed_class = out.sharp ? SpeedClass::kOk : SpeedClass::kTooFast;
  }
  out.can_save = out.confident && out.sharp && out.median_gsd_m > 0.0;
  return out;
}

}  // namespace fathom
