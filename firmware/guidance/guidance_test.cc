// Tests of the per-frame guidance: GSD classes, medians, speed, v_max, blur and gating.
#include "firmware/guidance/guidance.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace fathom {
namespace {

constexpr double kFocal = 1000.0;

GuidanceInput Frame(int64_t t_ns, const Eigen::Vector3d& position, std::span<const StereoPoint> pts,
                    double exposure_us = 2000.0) {
  GuidanceInput in;
  in.t_ns = t_ns;
  in.world_from_cam0 = Rigid3d(Eigen::Quaterniond::Identity(), position);
  in.state = TrackingState::kTracking;
  in.confidence = 0.9;
  in.points = pts;
  in.exposure_us = exposure_us;
  in.focal_px = kFocal;
  in.width = 1280;
  in.height = 1024;
  return in;
}

TEST(GuidanceTest, ClassifiesPointsAndTakesMedians) {
  GuidanceConfig config;
  config.gsd_min_m = 0.001;  // depth 1..2 m at f = 1000
  config.gsd_max_m = 0.002;
  Guidance guidance(config);
  const std::vector<StereoPoint> pts = {
      {10, 10, 0.5f}, {20, 20, 1.5f}, {30, 30, 1.6f}, {40, 40, 3.0f}, {50, 50, -1.0f}};
  std::vector<GsdClass> classes(pts.size());
  const GuidanceOutput out = guidance.Update(Frame(0, {0, 0, 0}, pts), classes);
  EXPECT_EQ(classes[0], GsdClass::kTooClose);
  EXPECT_EQ(classes[1], GsdClass::kInRange);
  EXPECT_EQ(classes[2], GsdClass::kInRange);
  EXPECT_EQ(classes[3], GsdClass::kTooFar);
  EXPECT_EQ(classes[4], GsdClass::kUnknown);
  EXPECT_EQ(out.point_count, 4);
  EXPECT_EQ(out.in_range_count, 2);
  EXPECT_NEAR(out.median_distance_m, 1.55, 1e-6);  // even count: mean of the middle two
  EXPECT_NEAR(out.median_gsd_m, 0.00155, 1e-9);
  EXPECT_EQ(out.gsd_class, GsdClass::kInRange);
  EXPECT_FALSE(out.has_speed);
  EXPECT_FALSE(out.can_save);  // speed not yet known
}

TEST(GuidanceTest, SpeedVmaxAndBlur) {
  Guidance guidance;
  const std::vector<StereoPoint> pts(9, StereoPoint{100, 100, 2.0f});  // GSD 2 mm
  guidance.Update(Frame(0, {0, 0, 0}, pts, 2000.0));
  // 0.05 m in 0.1 s: 0.5 m/s; v_max = 1 px · 2 mm / 2 ms = 1 m/s; blur = 0.5·0.002/0.002 = 0.5 px.
  GuidanceOutput out = guidance.Update(Frame(100'000'000, {0.05, 0, 0}, pts, 2000.0));
  ASSERT_TRUE(out.has_speed);
  EXPECT_NEAR(out.speed_mps, 0.5, 1e-9);
  EXPECT_NEAR(out.v_max_mps, 1.0, 1e-9);
  EXPECT_NEAR(out.blur_translation_px, 0.5, 1e-9);
  EXPECT_NEAR(out.blur_rotation_px, 0.0, 1e-9);
  EXPECT_EQ(out.speed_class, SpeedClass::kOk);
  EXPECT_TRUE(out.can_save);
  // Twice as fast as v_max: red, not saveable.
  out = guidance.Update(Frame(200'000'000, {0.25, 0, 0}, pts, 2000.0));
  EXPECT_NEAR(out.speed_mps, 2.0, 1e-9);
  EXPECT_NEAR(out.blur_px, 2.0, 1e-9);
  EXPECT_EQ(out.speed_class, SpeedClass::kTooFast);
  EXPECT_FALSE(out.can_save);
}

TEST(GuidanceTest, RotationBlur) {
  Guidance guidance;
  const std::vector<StereoPoint> pts(3, StereoPoint{100, 100, 2.0f});
  GuidanceInput a = Frame(0, {0, 0, 0}, pts, 1000.0);
  guidance.Update(a);
  GuidanceInput b = Frame(50'000'000, {0, 0, 0}, pts, 1000.0);
  // 0.01 rad in 50 ms = 0.2 rad/s; blur = 0.2 · 1 ms · 1000 px = 0.2 px.
  b.world_from_cam0 = Rigid3d(ExpSo3(Eigen::Vector3d(0, 0.01, 0)), Eigen::Vector3d::Zero());
  const GuidanceOutput out = guidance.Update(b);
  EXPECT_NEAR(out.angular_rate_radps, 0.2, 1e-9);
  EXPECT_NEAR(out.blur_rotation_px, 0.2, 1e-9);
  EXPECT_TRUE(out.sharp);
}

TEST(GuidanceTest, LowConfidenceAndLostGate) {
  Guidance guidance;
  const std::vector<StereoPoint> pts(3, StereoPoint{100, 100, 1.5f});
  guidance.Update(Frame(0, {0, 0, 0}, pts));
  GuidanceInput in = Frame(50'000'000, {0.001, 0, 0}, pts);
  in.confidence = 0.2;
  GuidanceOutput out = guidance.Update(in);
  EXPECT_TRUE(out.sharp);
  EXPECT_FALSE(out.confident);
  EXPECT_FALSE(out.can_save);
  in = Frame(100'000'000, {0.002, 0, 0}, pts);
  in.state = TrackingState::kLost;
  out = guidance.Update(in);
  EXPECT_FALSE(out.can_save);
  EXPECT_FALSE(out.has_speed);
  // After a lost frame the speed restarts from the next trusted pose (no jump across the gap).
  out = guidance.Update(Frame(150'000'000, {1.0, 0, 0}, pts));
  EXPECT_FALSE(out.has_speed);
  out = guidance.Update(Frame(200'000'000, {1.001, 0, 0}, pts));
  EXPECT_TRUE(out.has_speed);
  EXPECT_NEAR(out.speed_mps, 0.02, 1e-9);
}

TEST(GuidanceTest, FormulasMatchDesign) {
  EXPECT_DOUBLE_EQ(GsdM(2.0, 1000.0), 0.002);
  EXPECT_NEAR(MaxSpeedMps(0.002, 4000.0, 1.0), 0.5, 1e-12);
  EXPECT_NEAR(MaxExposureUs(0.002, 0.5, 1.0), 4000.0, 1e-9);
  EXPECT_TRUE(std::isinf(MaxExposureUs(0.002, 0.0, 1.0)));
}

}  // namespace
}  // namespace fathom
