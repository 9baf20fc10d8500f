// Exposure control in a closed loop on the virtual rig's bright-background scene: render →
// meter → control → render. The object (what lies in the target GSD range) must reach the target
// level ±10% within 15 frames and stay; whole-image metering leaves it ≥ 30% off; moving faster
// shortens the exposure and raises the gain so that the predicted blur stays ≤ b.
#include "drivers/virtual/renderer.h"
#include "drivers/virtual/scene.h"
#include "firmware/guidance/exposure.h"
#include "firmware/guidance/guidance.h"
#include "tests/survey/scene_ray_caster.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <vector>

namespace fathom {
namespace {

constexpr int kWidth = 640, kHeight = 512;
constexpr double kRateHz = 20.0;

struct LoopResult {
  std::vector<double> object_level;  // true mean level of the in-range surface, per frame
  std::vector<double> exposure_us, gain_db, predicted_blur_px, rendered_blur_px;
};

LoopResult RunLoop(double speed_mps, MeteringMode mode, int frames) {
  auto scene = std::make_shared<Scene>();
  std::string error;
  EXPECT_TRUE(BuiltinScene("bright-background", scene.get(), &error)) << error;
  scene->path.speed_mps = speed_mps;
  scene->path.ramp_s = 0.01;
  SensorModel sensor;
  sensor.noise = true;
  RigRenderer renderer(scene, sensor, kWidth, kHeight);
  const CameraModel camera = renderer.Calibration().cameras[0];
  const RayCaster caster(*scene);

  GuidanceConfig guidance_config;  // the object's front at ≈ 2.2 m: GSD ≈ 5 mm at f ≈ 417 px
  guidance_config.gsd_min_m = 0.004;
  guidance_config.gsd_max_m = 0.007;
  Guidance guidance(guidance_config);
  ExposureController controller;
  const double min_depth = guidance_config.gsd_min_m * camera.fx;
  const double max_depth = guidance_config.gsd_max_m * camera.fx;

  // Ground truth per pixel grid: "stereo points" every 24 px, object pixels every 4 px.
  auto depth_at = [&](const Rigid3d& world_from_cam, int x, int y) {
    Eigen::Vector3d b;
    if (!camera.Unproject(Eigen::Vector2d(x, y), &b)) return -1.0;
    b.normalize();
    const double d = caster.Cast(world_from_cam.translation(), world_from_cam.rotation() * b);
    return std::isfinite(d) ? d * b.z() : -1.0;
  };

  LoopResult result;
  ExposureSettings settings;
  settings.exposure_us = 2000.0;  // a camera's power-on default
  settings.gain_db = 0.0;
  ExposureCommand pending{settings.exposure_us, settings.gain_db, false, false};
  std::vector<StereoPoint> points;
  for (int k = 0; k < frames; ++k) {
    const double t = 0.5 + k / kRateHz;
    const Rigid3d world_from_cam0 = renderer.WorldFromCam(0, t);
    const Image image = renderer.Render(0, t, settings, 1000 + k);
    points.clear();
    for (int y = 12; y < kHeight; y += 24) {
      for (int x = 12; x < kWidth; x += 24) {
        const double z = depth_at(world_from_cam0, x, y);
        if (z > 0.0 && z < 12.0) points.push_back({float(x), float(y), float(z)});
      }
    }
    double sum = 0.0;
    int n = 0;
    for (int y = 2; y < kHeight; y += 4) {
      for (int x = 2; x < kWidth; x += 4) {
        const double z = depth_at(world_from_cam0, x, y);
        if (z < min_depth || z > max_depth) continue;
        sum += image.row(y)[x];
        ++n;
      }
    }
    result.object_level.push_back(n ? sum / n : 0.0);
    result.exposure_us.push_back(settings.exposure_us);
    result.gain_db.push_back(settings.gain_db);

    GuidanceInput gin;
    gin.t_ns = static_cast<int64_t>(t * 1e9);
    gin.world_from_cam0 = world_from_cam0;
    gin.state = TrackingState::kTracking;
    gin.confidence = 0.9;
    gin.points = points;
    gin.exposure_us = settings.exposure_us;
    gin.gain_db = settings.gain_db;
    gin.focal_px = camera.fx;
    gin.width = kWidth;
    gin.height = kHeight;
    const GuidanceOutput g = guidance.Update(gin);
    result.predicted_blur_px.push_back(g.blur_px);
    result.rendered_blur_px.push_back(renderer.BlurPixels(0, t, settings.exposure_us));

    ExposureInput ein;
    ein.meter = MeterImage(image, points, min_depth, max_depth, mode);
    ein.exposure_us = settings.exposure_us;
    ein.gain_db = settings.gain_db;
    ein.has_speed = g.has_speed;
    ein.speed_mps = g.speed_mps;
    ein.angular_rate_radps = g.angular_rate_radps;
    ein.gsd_m = g.median_gsd_m;
    ein.focal_px = camera.fx;
    const ExposureCommand cmd = controller.Update(ein);
    // The previous command reaches the cameras between this pair and the next.
    settings.exposure_us = pending.exposure_us;
    settings.gain_db = pending.gain_db;
    pending = cmd;
  }
  return result;
}

TEST(ExposureLoopTest, ObjectMeteringConvergesWholeImageDoesNot) {
  const double target = ExposureControlConfig{}.target_level;
  const LoopResult object = RunLoop(0.2, MeteringMode::kObject, 30);
  int first_in = -1;
  for (size_t i = 0; i < object.object_level.size(); ++i) {
    const bool in = std::abs(object.object_level[i] / target - 1.0) <= 0.10;
    if (in && first_in < 0) first_in = static_cast<int>(i);
    if (first_in >= 0) {
      EXPECT_TRUE(in) << "frame " << i << ": object level " << object.object_level[i];
    }
  }
  std::printf(
      "object metering: object level %.1f → %.1f (target %.0f), in band from frame %d; "
      "exposure %.0f µs gain %.1f dB\n",
      object.object_level.front(), object.object_level.back(), target, first_in,
      object.exposure_us.back(), object.gain_db.back());
  ASSERT_GE(first_in, 0);
  EXPECT_LE(first_in, 15);

  const LoopResult whole = RunLoop(0.2, MeteringMode::kWholeImage, 30);
  const double off = std::abs(whole.object_level.back() / target - 1.0);
  std::printf("whole-image metering: object level %.1f (%.0f%% off), exposure %.0f µs\n",
              whole.object_level.back(), off * 100, whole.exposure_us.back());
  EXPECT_GE(off, 0.30);
}

TEST(ExposureLoopTest, FasterMotionShortensExposureKeepsBlurWithinBudget) {
  const LoopResult slow = RunLoop(0.2, MeteringMode::kObject, 30);
  const LoopResult fast = RunLoop(1.5, MeteringMode::kObject, 30);
  std::printf(
      "0.2 m/s: %.0f µs %.1f dB, blur %.2f px (rendered %.2f); 1.5 m/s: %.0f µs %.1f dB, "
      "blur %.2f px (rendered %.2f)\n",
      slow.exposure_us.back(), slow.gain_db.back(), slow.predicted_blur_px.back(),
      slow.rendered_blur_px.back(), fast.exposure_us.back(), fast.gain_db.back(),
      fast.predicted_blur_px.back(), fast.rendered_blur_px.back());
  EXPECT_LT(fast.exposure_us.back(), slow.exposure_us.back());
  EXPECT_GT(fast.gain_db.back(), slow.gain_db.back());
  for (size_t i = 20; i < fast.predicted_blur_px.size(); ++i) {
    EXPECT_LE(fast.predicted_blur_px[i], 1.0) << "frame " << i;
  }
  // Still exposed right (gain made up for the shorter exposure).
  EXPECT_NEAR(fast.object_level.back() / ExposureControlConfig{}.target_level, 1.0, 0.10);
}

}  // namespace
}  // namespace fathom
