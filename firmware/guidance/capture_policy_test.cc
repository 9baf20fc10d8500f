// Tests of the capture policy: overlap baseline, rotation, timed, targets, gates, still rig.
#include "firmware/guidance/capture_policy.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <vector>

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
  config.end_min_progress = 1.0;  // the baselines alone (this path turns at every step)
  config.end_pairs = 0;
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

// Strip ends: a pair where the path turns or stops after part of a baseline, not before.
TEST(CapturePolicyTest, PairsAtTurnsAndStopsAfterPartOfABaseline) {
  CaptureConfig config;  // overlap 0.8: B = 0.4 m sideways, 0.32 m vertically (Input)
  config.end_pairs = 0;  // the full baseline after each pair (see the next test)
  CapturePolicy policy(config);
  int64_t t = 0;
  const int64_t dt = 50'000'000;  // 20 Hz
  auto step = [&](double x, double y, double speed) {
    CaptureInput in = Input(t += dt, At(x, y));
    in.guidance.has_speed = true;
    in.guidance.speed_mps = speed;
    return policy.Decide(in);
  };
  ASSERT_TRUE(step(0.0, 0.0, 0.2).save);  // first
  // Sideways 0.2 m (half a baseline) at 0.2 m/s, then straight down (+y): a turn.
  double x = 0.0, y = 0.0;
  for (int k = 0; k < 20; ++k) EXPECT_FALSE(step(x += 0.01, y, 0.2).save) << k;
  CaptureDecision d;
  int k = 0;
  for (; k < 10 && !d.save; ++k) d = step(x, y += 0.01, 0.2);
  EXPECT_TRUE(d.save);
  EXPECT_EQ(d.reason, CaptureReason::kTurn);
  EXPECT_LE(k, 6);  // within 6 cm of the corner
  // A turn right after a pair (under a quarter of a baseline) saves nothing.
  for (int j = 0; j < 5; ++j) EXPECT_FALSE(step(x -= 0.01, y, 0.2).save) << j;
  // Onwards to 0.15 m from the last pair and stop: one pair, then nothing while still.
  for (int j = 0; j < 10; ++j) step(x -= 0.01, y, 0.2);
  d = step(x, y, 0.0);
  EXPECT_TRUE(d.save);
  EXPECT_EQ(d.reason, CaptureReason::kStop);
  for (int j = 0; j < 40; ++j) EXPECT_FALSE(step(x, y, 0.0).save) << j;
}

// After a strip's start, end or corner the next two pairs come at half a baseline: the surface
// beyond the end is seen only from the stretch of path there.
TEST(CapturePolicyTest, HalfBaselinesAfterAStripsStartAndCorners) {
  CapturePolicy policy;  // B = 0.4 m sideways, 0.32 m vertically
  int64_t t = 0;
  const int64_t dt = 50'000'000;  // 20 Hz
  std::vector<double> saved_x, saved_y;
  auto walk = [&](double x0, double y0, double x1, double y1) {
    const int n = static_cast<int>(std::hypot(x1 - x0, y1 - y0) / 0.01 + 0.5);
    for (int k = 1; k <= n; ++k) {
      const double x = x0 + (x1 - x0) * k / n, y = y0 + (y1 - y0) * k / n;
      CaptureInput in = Input(t += dt, At(x, y));
      in.guidance.has_speed = true;
      in.guidance.speed_mps = 0.2;
      if (policy.Decide(in).save) {
        saved_x.push_back(x);
        saved_y.push_back(y);
      }
    }
  };
  ASSERT_TRUE(policy.Decide(Input(t, At(0))).save);
  saved_x.push_back(0.0);
  saved_y.push_back(0.0);
  walk(0.0, 0.0, 2.0, 0.0);  // along a strip: 0, 0.2, 0.4 (half baselines), then 0.8, 1.2...
  ASSERT_GE(saved_x.size(), 6u);
  EXPECT_NEAR(saved_x[1], 0.2, 0.015);
  EXPECT_NEAR(saved_x[2], 0.4, 0.015);
  EXPECT_NEAR(saved_x[3], 0.8, 0.015);
  EXPECT_NEAR(saved_x[4], 1.2, 0.015);
  const size_t along = saved_x.size();
  walk(2.0, 0.0, 2.0, 1.0);  // the corner, then down: half the vertical baseline (0.16 m)
  ASSERT_GE(saved_y.size(), along + 3);
  const size_t corner = along;  // the first pair below the strip
  EXPECT_NEAR(saved_y[corner + 1] - saved_y[corner], 0.16, 0.015);
  EXPECT_NEAR(saved_y[corner + 2] - saved_y[corner + 1], 0.16, 0.015);
  // ...and then the full baseline again.
  if (saved_y.size() > corner + 3) {
    EXPECT_NEAR(saved_y[corner + 3] - saved_y[corner + 2], 0.32, 0.015);
  }
}

TEST(CapturePolicyTest, RotationShareOfFov) {
  CaptureConfig config;
  config.end_pairs = 0;
  CapturePolicy policy(config);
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

// The counter with the rule: a rig slides over a strip of map points (ids = their position in
// mm, one every 5 mm; the view holds 400 of them); it saves when 150 points are new to the
// survey, nothing more when standing still, and nothing when it goes back over saved ground.
// Fresh points among the survey's own (a revisit's duplicates) are not new surface.
TEST(CapturePolicyTest, NewPointCounterCountsOnlyNewSurface) {
  NewPointCounter counter;
  const std::vector<uint64_t> old_ids = {1, 2};
  counter.MarkSaved(old_ids);
  // 160 x 100 image, 16 cells across: 10 px cells. Points 1 and 2 (in the survey) sit in the
  // cells at (5, 5) and (55, 5); 3 and 4 share those cells, 5 and 6 are on bare ground.
  const std::vector<uint64_t> ids = {1, 2, 3, 4, 5, 6};
  const std::vector<Eigen::Vector2f> pixels = {{5, 5},  {55, 5},  {8, 2},
                                               {51, 9}, {95, 55}, {159, 99}};
  EXPECT_EQ(counter.Count(ids), 4);
  EXPECT_EQ(counter.CountOnNewSurface(ids, pixels, 160, 100), 2);
  // With nothing saved every point is new surface.
  counter.Reset();
  EXPECT_EQ(counter.CountOnNewSurface(ids, pixels, 160, 100), 6);
}

TEST(CapturePolicyTest, NewPointCounterCountsPointsNoSavedPairHolds) {
  NewPointCounter counter;
  const std::vector<uint64_t> first = {1, 2, 3, 4};
  EXPECT_EQ(counter.Count(first), 4);
  counter.MarkSaved(first);
  EXPECT_EQ(counter.Count(first), 0);
  const std::vector<uint64_t> later = {3, 4, 5, 6, 7};
  EXPECT_EQ(counter.Count(later), 3);
  EXPECT_EQ(counter.points_in_survey(), 4u);
  counter.Reset();
  EXPECT_EQ(counter.Count(later), 5);

  CaptureConfig config;
  config.mode = CaptureMode::kNewPoints;
  config.new_points_min = 150;
  CapturePolicy policy(config);
  counter.Reset();
  std::vector<uint64_t> view;
  auto step = [&](int64_t t, int start_mm) {
    view.clear();
    for (int i = 0; i < 400; ++i) view.push_back(static_cast<uint64_t>(start_mm + 5 * i));
    CaptureInput in = Input(t, At(start_mm * 1e-3));
    in.new_points = counter.Count(view);
    const bool saved = policy.Decide(in).save;
    if (saved) counter.MarkSaved(view);
    return saved;
  };
  int saved = 0;
  int64_t t = 0;
  for (int x = 0; x <= 2000; x += 10) saved += step(t++, x);  // 2 m forward, 1 cm a frame
  // 150 new points = 0.75 m of strip: the first pair, then one at 0.75 m and 1.5 m.
  EXPECT_EQ(saved, 3);
  for (int k = 0; k < 100; ++k) saved += step(t++, 2000);  // still
  EXPECT_EQ(saved, 3);
  for (int x = 2000; x >= 1000; x -= 10) saved += step(t++, x);  // back over saved ground
  EXPECT_EQ(saved, 3);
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
  const CaptureDecision first = policy.Decide(Input(0, At(0.05)));
  EXPECT_TRUE(first.save);
  EXPECT_EQ(first.targets_taken, "a");                   // images.csv's label
  EXPECT_FALSE(policy.Decide(Input(1, At(0.06))).save);  // a already taken
  EXPECT_FALSE(policy.Decide(Input(2, At(0.5))).save);
  const CaptureDecision second = policy.Decide(Input(3, At(1.1)));
  EXPECT_TRUE(second.save);
  EXPECT_EQ(second.targets_taken, "b");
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
