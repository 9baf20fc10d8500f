// Tests of the capture policy: overlap baseline, rotation, timed, targets, gates, still rig.
#include "firmware/guidance/capture_policy.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>

namespace fathom {
namespace {

CaptureInput Input(int64_t t_ns, const Rigid3d& pose, bool sharp = true, bool confident = true) {
  CaptureInput in;
  in.t_ns = t_ns;
  in.world_from_cam0 = pose;
  in.guidance.median_gsd_m = 0.002;  // 2 m at f = 1000
  in.guidance.median_distance_m = 2.0;
  in.guidance.sharp = sharp;
  in.guidance.confident = confident;
  in.guidance.can_save = sharp && confident;
  in.width = 1000;
  in.height = 800;
  in.focal_px = 1000.0;
  return in;
}

Rigid3d At(double x, double y = 0, double z = 0) {
  return Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(x, y, z));
}

TEST(CapturePolicyTest, OverlapBaselineAlongEachImageAxis) {
  CaptureConfig config;
  config.overlap = 0.8;
  CapturePolicy policy(config);
  ASSERT_TRUE(policy.Decide(Input(0, At(0))).save);  // first
  // Sideways: B = 0.2 · 1000 px · 2 mm = 0.4 m.
  EXPECT_FALSE(policy.Decide(Input(1, At(0.39))).save);
  CaptureDecision d = policy.Decide(Input(2, At(0.41)));
  EXPECT_TRUE(d.save);
  EXPECT_EQ(d.reason, CaptureReason::kOverlap);
  // Vertically: N = 800 px, B = 0.32 m.
  EXPECT_FALSE(policy.Decide(Input(3, At(0.41, 0.31))).save);
  EXPECT_TRUE(policy.Decide(Input(4, At(0.41, 0.33))).save);
  // Along the axis: (1 − o)·Z = 0.4 m.
  EXPECT_FALSE(policy.Decide(Input(5, At(0.41, 0.33, 0.39))).save);
  EXPECT_TRUE(policy.Decide(Input(6, At(0.41, 0.33, 0.41))).save);
}

TEST(CapturePolicyTest, RotationShareOfFov) {
  CapturePolicy policy;
  ASSERT_TRUE(policy.Decide(Input(0, At(0))).save);
  const double hfov = 2.0 * std::atan(0.5);  // 1000 px at f = 1000
  auto yaw = [](double a) {
    return Rigid3d(ExpSo3(Eigen::Vector3d(0, a, 0)), Eigen::Vector3d::Zero());
  };
  EXPECT_FALSE(policy.Decide(Input(1, yaw(0.19 * hfov))).save);
  const CaptureDecision d = policy.Decide(Input(2, yaw(0.21 * hfov)));
  EXPECT_TRUE(d.save);
  EXPECT_EQ(d.reason, CaptureReason::kRotation);
}

TEST(CapturePolicyTest, StillRigSavesOnlyTheFirstPairTimedSavesEverySecond) {
  CapturePolicy overlap;
  CaptureConfig timed_config;
  timed_config.mode = CaptureMode::kTimed;
  CapturePolicy timed(timed_config);
  int overlap_saved = 0, timed_saved = 0;
  for (int i = 0; i < 20 * 60; ++i) {  // 60 s at 20 Hz, jitter of 0.1 mm
    const Rigid3d pose = At(1e-4 * std::sin(i), 1e-4 * std::cos(i));
    overlap_saved += overlap.Decide(Input(i * 50'000'000LL, pose)).save;
    timed_saved += timed.Decide(Input(i * 50'000'000LL, pose)).save;
  }
  EXPECT_EQ(overlap_saved, 1);
  EXPECT_EQ(timed_saved, 60);
}

TEST(CapturePolicyTest, GatesHoldTheSaveForTheNextGoodFrame) {
  CapturePolicy policy;
  ASSERT_TRUE(policy.Decide(Input(0, At(0))).save);
  CaptureDecision d = policy.Decide(Input(1, At(0.5), /*sharp=*/false));
  EXPECT_FALSE(d.save);
  EXPECT_TRUE(d.held_blurred);
  d = policy.Decide(Input(2, At(0.55), true, /*confident=*/false));
  EXPECT_FALSE(d.save);
  EXPECT_TRUE(d.held_low_confidence);
  d = policy.Decide(Input(3, At(0.6)));
  EXPECT_TRUE(d.save);
  EXPECT_EQ(policy.counters().held_blurred, 1);
  EXPECT_EQ(policy.counters().held_low_confidence, 1);
  EXPECT_EQ(policy.counters().saved, 2);
  // The first pair is gated too.
  CapturePolicy fresh;
  EXPECT_FALSE(fresh.Decide(Input(0, At(0), false)).save);
  EXPECT_TRUE(fresh.Decide(Input(1, At(0))).save);
}

TEST(CapturePolicyTest, NewPointsRule) {
  CaptureConfig config;
  config.mode = CaptureMode::kNewPoints;
  config.new_points_min = 100;
  CapturePolicy policy(config);
  ASSERT_TRUE(policy.Decide(Input(0, At(0))).save);
  CaptureInput in = Input(1, At(0.01));
  in.new_points = 99;
  EXPECT_FALSE(policy.Decide(in).save);
  in.new_points = 100;
  EXPECT_EQ(policy.Decide(in).reason, CaptureReason::kNewPoints);
}

TEST(CapturePolicyTest, TargetNetworkFromCsv) {
  const std::string path = testing::TempDir() + "/planned.csv";
  {
    std::ofstream out(path);
    out << "label,tx,ty,tz,qx,qy,qz,qw\n"
        << "a,0,0,0,0,0,0,1\n"
        << "b,1,0,0,0,0,0,1\n"
        << "c,2,0,0,0,0,0.7071068,0.7071068\n";
  }
  std::vector<CaptureTarget> targets;
  std::string error;
  ASSERT_TRUE(ReadCaptureTargets(path, &targets, &error)) << error;
  ASSERT_EQ(targets.size(), 3u);
  EXPECT_EQ(targets[1].label, "b");
  CaptureConfig config;
  config.mode = CaptureMode::kTargets;
  CapturePolicy policy(config);
  policy.SetTargets(targets);
  EXPECT_EQ(policy.RemainingTargets(), 3);
  EXPECT_TRUE(policy.Decide(Input(0, At(0.05))).save);
  EXPECT_FALSE(policy.Decide(Input(1, At(0.06))).save);  // a already taken
  EXPECT_FALSE(policy.Decide(Input(2, At(0.5))).save);
  EXPECT_TRUE(policy.Decide(Input(3, At(1.1))).save);
  EXPECT_FALSE(policy.Decide(Input(4, At(2.0))).save);  // c needs a 90° yaw about z
  EXPECT_EQ(policy.RemainingTargets(), 1);
  EXPECT_EQ(policy.targets()[2].label, "c");
  EXPECT_FALSE(policy.targets()[2].taken);

  // A bad number names the file, line and field.
  {
    std::ofstream out(path);
    out << "label,tx,ty,tz,qx,qy,qz,qw\na,0,zero,0,0,0,0,1\nb,0,0,0,0,0,0,1\n";
  }
  EXPECT_FALSE(ReadCaptureTargets(path, &targets, &error));
  EXPECT_NE(error.find("line 2: ty"), std::string::npos) << error;
  {
    std::ofstream out(path);
    out << "label,x,y\n";
  }
  EXPECT_FALSE(ReadCaptureTargets(path, &targets, &error));
  EXPECT_NE(error.find("'tx'"), std::string::npos) << error;
}

}  // namespace
}  // namespace fathom
