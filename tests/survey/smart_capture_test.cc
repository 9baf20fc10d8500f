// Smart capture on rendered surveys of the facade and tunnel scenes (ground-truth poses and
// depths from the virtual rig's scene): pairs saved by the overlap rule against timed 1 Hz,
// and coverage (share of surface points seen in ≥ 2 saved left images at ≤ the target GSD).
#include "drivers/virtual/camera_path.h"
#include "drivers/virtual/rig_model.h"
#include "drivers/virtual/scene.h"
#include "firmware/guidance/capture_policy.h"
#include "firmware/guidance/guidance.h"
#include "tests/survey/scene_ray_caster.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <random>
#include <vector>

namespace fathom {
namespace {

struct SurveyRun {
  int frames = 0;
  int overlap_saved = 0;
  int timed_saved = 0;
  double overlap_coverage = 0.0;  // share of the reachable surface points
  double timed_coverage = 0.0;
  double reachable_share = 0.0;  // reachable points / all surface points
};

// Counts, for each surface point, the images (poses) that see it at ≤ g_max, unoccluded.
std::vector<int> Views(const std::vector<Rigid3d>& world_from_cams, const CameraModel& camera,
                       const RayCaster& caster, const std::vector<Eigen::Vector3d>& points,
                       double max_depth_m) {
  std::vector<int> views(points.size(), 0);
  for (const Rigid3d& world_from_cam : world_from_cams) {
    const Rigid3d cam_from_world = world_from_cam.Inverse();
    for (size_t i = 0; i < points.size(); ++i) {
      const Eigen::Vector3d pc = cam_from_world * points[i];
      if (pc.z() <= 0.05 || pc.z() > max_depth_m) continue;
      Eigen::Vector2d px;
      if (!camera.Project(pc, &px) || !camera.InImage(px)) continue;
      const Eigen::Vector3d origin = world_from_cam.translation();
      const Eigen::Vector3d to = points[i] - origin;
      const double d = to.norm();
      if (caster.Cast(origin, to / d) < d - 0.01) continue;  // occluded
      ++views[i];
    }
  }
  return views;
}

// A survey as walked, not as a constant-speed path: a cycle of 10 s at the path's speed, a 5 s
// pause (reading the phone, repositioning) and 10 s at a quarter of it (a careful pass). Maps
// the time since the start to the path's time: 25 s of survey cover 12.5 s of path, so the
// mean speed is half the path's.
double WalkedPathTime(double t_s) {
  constexpr double kWalk = 10.0, kPause = 5.0, kSlow = 10.0, kSlowFactor = 0.25;
  constexpr double kCycle = kWalk + kPause + kSlow;
  const double cycles = std::floor(t_s / kCycle);
  const double r = t_s - cycles * kCycle;
  double path_s = cycles * (kWalk + kSlowFactor * kSlow) + std::min(r, kWalk);
  if (r > kWalk + kPause) path_s += kSlowFactor * (r - kWalk - kPause);
  return path_s;
}

// `speed_mps` > 0 replaces the scene's path speed (0.4 m/s); `duration_s` is at 0.4 m/s and
// scales with it, so the same path is flown. `walked`: the path is flown as WalkedPathTime
// says, taking twice as long.
SurveyRun RunSurvey(const std::string& name, double overlap, double gsd_max_m, double duration_s,
                    bool still = false, double speed_mps = 0.0, bool walked = false) {
  Scene scene;
  std::string error;
  EXPECT_TRUE(BuiltinScene(name, &scene, &error)) << error;
  if (speed_mps > 0.0) {
    duration_s *= scene.path.speed_mps / speed_mps;
    scene.path.speed_mps = speed_mps;
  }
  if (walked) duration_s *= 2.0;
  CameraPath path;
  EXPECT_TRUE(path.Build(scene.path, &error)) << error;
  const VirtualRigGeometry geometry = MakeRigGeometry(scene.rig);
  const CameraModel& camera = geometry.calibration.cameras[0];
  const RayCaster caster(scene);

  GuidanceConfig guidance_config;
  guidance_config.gsd_min_m = 0.0005;
  guidance_config.gsd_max_m = gsd_max_m;
  Guidance guidance(guidance_config);
  CaptureConfig overlap_config;
  overlap_config.overlap = overlap;
  CapturePolicy overlap_policy(overlap_config);
  CaptureConfig timed_config;
  timed_config.mode = CaptureMode::kTimed;
  CapturePolicy timed_policy(timed_config);

  // Stereo points: a grid of rays with their true depths.
  std::vector<StereoPoint> points;
  std::vector<Eigen::Vector3d> bearings;
  std::vector<Eigen::Vector2d> pixels;
  for (int y = 16; y < camera.height; y += 64) {
    for (int x = 16; x < camera.width; x += 64) {
      Eigen::Vector3d b;
      if (camera.Unproject(Eigen::Vector2d(x, y), &b)) {
        bearings.push_back(b);
        pixels.emplace_back(x, y);
      }
    }
  }
  const double rate_hz = 20.0;
  std::vector<Rigid3d> overlap_saved, timed_saved, dense;
  SurveyRun run;
  for (int k = 0; k < static_cast<int>(duration_s * rate_hz); ++k) {
    const double t = still ? 2.0 : walked ? WalkedPathTime(k / rate_hz) : k / rate_hz;
    const Rigid3d world_from_cam0 = path.WorldFromRig(t) * geometry.rig_from_cam[0];
    points.clear();
    for (size_t i = 0; i < bearings.size(); ++i) {
      const Eigen::Vector3d dir = world_from_cam0.rotation() * bearings[i];
      const double d = caster.Cast(world_from_cam0.translation(), dir.normalized());
      if (!std::isfinite(d) || d > 12.0) continue;  // beyond stereo range
      points.push_back(
          {float(pixels[i].x()), float(pixels[i].y()), float(d * bearings[i].normalized().z())});
    }
    GuidanceInput in;
    in.t_ns = static_cast<int64_t>(k * 1e9 / rate_hz);
    in.world_from_cam0 = world_from_cam0;
    in.state = TrackingState::kTracking;
    in.confidence = 0.9;
    in.points = points;
    in.exposure_us = scene.rig.exposure_us;
    in.focal_px = camera.fx;
    in.width = camera.width;
    in.height = camera.height;
    const GuidanceOutput g = guidance.Update(in);
    CaptureInput c;
    c.t_ns = in.t_ns;
    c.world_from_cam0 = world_from_cam0;
    c.guidance = g;
    c.width = camera.width;
    c.height = camera.height;
    c.focal_px = camera.fx;
    if (overlap_policy.Decide(c).save) overlap_saved.push_back(world_from_cam0);
    if (timed_policy.Decide(c).save) timed_saved.push_back(world_from_cam0);
    if (k % 5 == 0) dense.push_back(world_from_cam0);  // 4 Hz: the reachable surface
    ++run.frames;
  }
  run.overlap_saved = static_cast<int>(overlap_saved.size());
  run.timed_saved = static_cast<int>(timed_saved.size());
  if (still) return run;

  const std::vector<Eigen::Vector3d> surface = caster.Sample(3000, 42);
  const double max_depth = gsd_max_m * camera.fx;
  const std::vector<int> reach = Views(dense, camera, caster, surface, max_depth);
  const std::vector<int> by_overlap = Views(overlap_saved, camera, caster, surface, max_depth);
  const std::vector<int> by_timed = Views(timed_saved, camera, caster, surface, max_depth);
  int reachable = 0, covered_overlap = 0, covered_timed = 0;
  for (size_t i = 0; i < surface.size(); ++i) {
    if (reach[i] < 2) continue;
    ++reachable;
    covered_overlap += by_overlap[i] >= 2;
    covered_timed += by_timed[i] >= 2;
  }
  if (std::getenv("FATHOM_SMART_CAPTURE_DEBUG") != nullptr) {
    for (size_t i = 0; i < surface.size(); ++i) {
      if (reach[i] < 2 || by_overlap[i] >= 2) continue;
      // Where the dense frames that see it were (the stretch of path it is visible from).
      Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e9), hi = -lo;
      for (const Rigid3d& pose : dense) {
        if (Views({pose}, camera, caster, {surface[i]}, max_depth)[0] == 0) continue;
        lo = lo.cwiseMin(pose.translation());
        hi = hi.cwiseMax(pose.translation());
      }
      std::printf(
          "missed %s %.2f %.2f %.2f reach %d overlap %d timed %d seen from x %.2f..%.2f "
          "z %.2f..%.2f\n",
          name.c_str(), surface[i].x(), surface[i].y(), surface[i].z(), reach[i], by_overlap[i],
          by_timed[i], lo.x(), hi.x(), lo.z(), hi.z());
    }
    for (const Rigid3d& p : overlap_saved) {
      std::printf("saved %s %.2f %.2f %.2f\n", name.c_str(), p.translation().x(),
                  p.translation().y(), p.translation().z());
    }
  }
  run.reachable_share = double(reachable) / surface.size();
  run.overlap_coverage = reachable ? double(covered_overlap) / reachable : 0.0;
  run.timed_coverage = reachable ? double(covered_timed) / reachable : 0.0;
  return run;
}

void Report(const char* name, double overlap, const SurveyRun& run, double speed_mps = 0.4) {
  std::printf(
      "%s at %.2f m/s, overlap %.0f%%: %d frames; overlap rule %d pairs, timed 1 Hz %d pairs "
      "(%.1fx fewer); coverage of the reachable surface (%.0f%% of all) %.1f%% vs "
      "%.1f%%\n",
      name, speed_mps, overlap * 100, run.frames, run.overlap_saved, run.timed_saved,
      double(run.timed_saved) / std::max(1, run.overlap_saved), run.reachable_share * 100,
      run.overlap_coverage * 100, run.timed_coverage * 100);
}

// Measured (20 Hz, the scenes' 0.4 m/s, target GSD ≤ 4 mm, overlap 80 %; docs in
// firmware/guidance/README.md): facade 40 pairs vs 62 timed, coverage 97.4 % vs 98.4 %; tunnel
// 102 vs 95, 92.8 % vs 91.9 %. Timed 1 Hz spaces pairs v·1 s apart and the overlap rule B apart,
// so the ratio is B/v: see the slow walk and the sweep.
TEST(SmartCaptureTest, FacadeOverlapRuleAgainstTimed) {
  // One pass along both strips (≈ 23 m at 0.4 m/s), target GSD ≤ 4 mm (depth ≤ 3.3 m).
  const SurveyRun run = RunSurvey("facade", 0.8, 0.004, 62.0);
  Report("facade", 0.8, run);
  EXPECT_GE(run.timed_saved * 10, 14 * run.overlap_saved);  // ≥ 1.4× fewer
  EXPECT_GE(run.overlap_coverage, run.timed_coverage - 0.02);
  EXPECT_GT(run.timed_coverage, 0.9);
}

TEST(SmartCaptureTest, TunnelOverlapRuleAgainstTimed) {
  // One lap (44 m at 0.4 m/s).
  const SurveyRun run = RunSurvey("tunnel", 0.8, 0.004, 110.0);
  Report("tunnel", 0.8, run);
  EXPECT_LE(run.overlap_saved * 10, run.timed_saved * 11);
  EXPECT_GE(run.overlap_coverage, run.timed_coverage - 0.02);
  EXPECT_GT(run.timed_coverage, 0.85);
}

// A slower walk (0.2 m/s: the slow end of DESIGN.md's walking range, a diver's transect speed):
// timed 1 Hz saves twice as many pairs, the overlap rule the same. Measured: 41 vs 124 pairs
// (3.0×), coverage 97.4 % vs 99.1 % (1.7 points; 96.3 % with 37 pairs before the strip ends got
// half baselines: the wall's ends are seen only from the corners' short stretch of path).
TEST(SmartCaptureTest, FacadeAtASlowWalk) {
  const SurveyRun run = RunSurvey("facade", 0.8, 0.004, 62.0, false, 0.2);
  Report("facade", 0.8, run, 0.2);
  EXPECT_GE(run.timed_saved * 10, 28 * run.overlap_saved);  // ≥ 2.8× fewer
  EXPECT_GE(run.overlap_coverage, 0.96);
  EXPECT_GE(run.overlap_coverage, run.timed_coverage - 0.02);
}

// The facade walked with pauses and slow passes (WalkedPathTime: 0.4 m/s, stopped, 0.1 m/s;
// 0.2 m/s on average over 124 s): timed capture keeps saving while the surveyor stands or
// creeps, the overlap rule saves by distance, so the ratio is B over the mean distance walked
// per second (GuPho's own survey: 1080 timed vs 271 saved, 4.0×). Measured: 42 vs 124 pairs
// (3.0×), coverage 97.1 % vs 98.6 %.
TEST(SmartCaptureTest, FacadeWalkedWithPauses) {
  const SurveyRun run = RunSurvey("facade", 0.8, 0.004, 62.0, false, 0.0, /*walked=*/true);
  Report("facade walked with pauses", 0.8, run, 0.2);
  EXPECT_GE(run.timed_saved * 10, 25 * run.overlap_saved);  // ≥ 2.5× fewer
  EXPECT_GE(run.overlap_coverage, run.timed_coverage - 0.02);
}

TEST(SmartCaptureTest, DISABLED_Sweep) {
  for (double v : {0.4, 0.2, 0.1}) {
    for (double o : {0.6, 0.7, 0.8}) {
      Report("facade", o, RunSurvey("facade", o, 0.004, 62.0, false, v), v);
      Report("tunnel", o, RunSurvey("tunnel", o, 0.004, 110.0, false, v), v);
    }
  }
}

TEST(SmartCaptureTest, StillRigSavesOnlyTheFirstPair) {
  const SurveyRun run = RunSurvey("facade", 0.6, 0.004, 30.0, /*still=*/true);
  std::printf("still rig for 30 s: overlap rule %d pairs, timed 1 Hz %d\n", run.overlap_saved,
              run.timed_saved);
  EXPECT_EQ(run.overlap_saved, 1);
  EXPECT_EQ(run.timed_saved, 30);
}

}  // namespace
}  // namespace fathom
