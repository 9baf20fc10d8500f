// Exposure control: object-only metering around in-range stereo points and a log-domain
// proportional controller capped by the motion-blur budget.
#pragma once

#include "firmware/guidance/guidance.h"
#include "slam/base/image.h"

#include <span>

namespace fathom {

enum class MeteringMode : uint8_t {
  kObject,          // 5×5 patches around stereo points in the target depth range (GuPho)
  kWholeImage,      // the plain mean of the image (for comparison; what cameras do)
  kCentreWeighted,  // a Gaussian-weighted mean around the centre
};

struct MeterResult {
  double level = 0.0;     // mean pixel value, 0..255
  int patch_count = 0;    // patches used (kObject)
  bool fallback = false;  // kObject found no point in range and used the centre-weighted mean
  MeteringMode mode_used = MeteringMode::kObject;
};

// Meters `image` (Mono8, a Bayer mosaic — read as raw values —, Rgb8 or Bgr8). For kObject,
// only points whose depth lies in [min_depth_m, max_depth_m] count (the target GSD range
// times the focal length); a patch is skipped when it leaves the image. Allocates nothing.
MeterResult MeterImage(const Image& image, std::span<const StereoPoint> points, double min_depth_m,
                       double max_depth_m, MeteringMode mode = MeteringMode::kObject);

enum class ExposureMode : uint8_t {
  kAuto,    // the controller below
  kManual,  // the surveyor's exposure and gain
  kFixed,   // keep whatever the cameras use now
};
// "auto", "manual", "fixed" (the names fathom.yaml and the viewer use).
const char* ExposureModeName(ExposureMode mode);

struct ExposureLimits {
  double exposure_min_us = 20.0;
  double exposure_max_us = 30000.0;
  double gain_min_db = 0.0;
  double gain_max_db = 24.0;
};

struct ExposureControlConfig {
  ExposureMode mode = ExposureMode::kAuto;
  double target_level = 118.0;  // wanted mean level of the metered pixels (0..255)
  // Share of the log error corrected per frame (0 < k ≤ 1): below 1 damps the loop so that
  // sensor noise, saturation and a command latency of a frame or two do not make it ring.
  double damping = 0.6;
  double deadband_log = 0.03;   // |ln(target/level)| below this leaves the settings alone
  double max_step_log = 1.386;  // at most ×4 per frame (also the step used when saturated)
  double blur_tolerance_px = 1.0;
  // The exposure cap assumes this much more speed (and angular rate) than measured, so a rig
  // that speeds up between pairs still stays within b.
  double speed_margin = 1.5;
  ExposureLimits limits;
  double manual_exposure_us = 5000.0;
  double manual_gain_db = 0.0;
};

// Where the metered frame stood, and how fast the rig moves.
struct ExposureInput {
  MeterResult meter;
  double exposure_us = 0.0;  // the settings the metered frame was taken with
  double gain_db = 0.0;
  bool has_speed = false;
  double speed_mps = 0.0;
  double angular_rate_radps = 0.0;
  double gsd_m = 0.0;     // the view's median GSD (0 when unknown)
  double focal_px = 0.0;  // for the rotation blur ω·t·f (0: rotation ignored)
};

// A command for the capture source, applied between pairs.
struct ExposureCommand {
  double exposure_us = 0.0;
  double gain_db = 0.0;
  bool changed = false;      // differs from the metered frame's settings
  bool blur_capped = false;  // the exposure was shortened by the blur budget
};

// The controller. Stateless between frames on purpose: each command is computed from the
// settings the metered frame was actually taken with, so a command that takes a frame or two
// to reach the cameras is not integrated twice (no wind-up, no ringing). Tracking thread.
class ExposureController {
 public:
  explicit ExposureController(const ExposureControlConfig& config = {}) : config_(config) {}
  const ExposureControlConfig& config() const { return config_; }
  void set_config(const ExposureControlConfig& config) { config_ = config; }

  ExposureCommand Update(const ExposureInput& input) const;

  // The longest exposure whose predicted blur (translation v·t/GSD plus rotation ω·t·f, with
  // the speed margin) stays within b; the limits' maximum when the motion is unknown.
  double BlurCapUs(const ExposureInput& input) const;

  // Splits an exposure product (µs at 0 dB) into exposure time and gain: the longest exposure
  // the cap allows, gain for the rest, so gain comes down first when there is headroom.
  ExposureCommand Split(double product_us, double exposure_cap_us) const;

 private:
  ExposureControlConfig config_;
};

}  // namespace fathom
