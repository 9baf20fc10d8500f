// End-to-end tests of the estimator on synthetic stereo features with exact ground truth:
// a room of textured points, distinct descriptors per point (one test adds rows of "bricks"
// sharing one), pixel noise, no images.
#include "slam/track/stereo_slam.h"

#include "tests/eval/trajectory_eval.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <random>

namespace fathom {
namespace {

StereoIntrinsics Camera() {
  StereoIntrinsics c;
  c.fx = c.fy = 460.0;
  c.cx = 376.0;
  c.cy = 240.0;
  c.baseline_m = 0.25;
  c.width = 752;
  c.height = 480;
  return c;
}

struct World {
  std::vector<Eigen::Vector3d> points;
  std::vector<OrbDescriptor> descriptors;
  std::vector<int> levels;
};

// Points on the walls of a 12 × 4 × 12 m room with the rig inside.
World MakeWorld(int count, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> byte(0, 255), level(0, 2);
  World w;
  for (int i = 0; i < count; ++i) {
    Eigen::Vector3d p(6.0 * u(rng), 2.0 * u(rng), 6.0 * u(rng));
    switch (i % 4) {
      case 0:
        p.z() = 6.0;
        break;
      case 1:
        p.z() = -6.0;
        break;
      case 2:
        p.x() = 6.0;
        break;
      default:
        p.x() = -6.0;
        break;
    }
    w.points.push_back(p);
    OrbDescriptor d;
    for (auto& b : d) b = static_cast<uint8_t>(byte(rng));
    w.descriptors.push_back(d);
    w.levels.push_back(level(rng));
  }
  return w;
}

// world_from_cam (rectified left) at step k of a walk that turns slowly.
Rigid3d PathPose(int k, bool still) {
  if (still) return Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.5, 0.1, 0.0));
  const double s = 0.02 * k;  // metres along the path (2 cm per frame)
  const double yaw = 0.25 * std::sin(0.4 * s) + 0.08 * s;
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY())),
                 Eigen::Vector3d(std::sin(0.5 * s) * 1.5, 0.1 * std::sin(s), 0.6 * s - 1.5));
}

void RenderFeatures(const World& w, const StereoIntrinsics& camera, const Rigid3d& world_from_cam,
                    std::mt19937* rng, StereoFeatures* f) {
  std::normal_distribution<float> noise(0.0f, 0.3f);
  std::uniform_int_distribution<int> bit(0, 255);
  f->left.keypoints.clear();
  f->left.descriptors.clear();
  f->right_x.clear();
  f->depth.clear();
  f->right_index.clear();
  const Rigid3d cam_from_world = world_from_cam.Inverse();
  for (size_t i = 0; i < w.points.size(); ++i) {
    const Eigen::Vector3d p = cam_from_world * w.points[i];
    Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
    if (!camera.Project(p, &uvr, 0.3) || !camera.InImage(uvr.x(), uvr.y(), 5.0)) continue;
    const float scale = std::pow(1.2f, static_cast<float>(w.levels[i]));
    Keypoint k;
    k.x = static_cast<float>(uvr.x()) + scale * noise(*rng);
    k.y = static_cast<float>(uvr.y()) + scale * noise(*rng);
    k.level = w.levels[i];
    f->left.keypoints.push_back(k);
    OrbDescriptor d = w.descriptors[i];
    for (int flips = 0; flips < 6; ++flips) {  // appearance changes a little between views
      const int b = bit(*rng);
      d[b / 8] ^= static_cast<uint8_t>(1u << (b % 8));
    }
    f->left.descriptors.push_back(d);
    const bool stereo = uvr.z() > 0.0 && i % 7 != 0;  // some features miss their right match
    f->right_x.push_back(stereo ? static_cast<float>(uvr.z()) + scale * noise(*rng) : -1.0f);
    f->depth.push_back(stereo ? static_cast<float>(camera.Bf() / (k.x - f->right_x.back()))
                              : -1.0f);
    f->right_index.push_back(stereo ? 0 : -1);
  }
}

struct RunResult {
  AteResult ate;
  int frames = 0;
  int tracked = 0;
  int64_t keyframes = 0;
  size_t points = 0;
  Rigid3d last_world_from_cam;
};

RunResult RunSequence(int frames, bool still, bool threaded, uint32_t seed, int mapping_lag = -1) {
  const StereoIntrinsics camera = Camera();
  const World world = MakeWorld(6000, seed);
  StereoSlamOptions options;
  options.threaded_mapping = threaded;
  options.max_mapping_lag_keyframes = mapping_lag;
  StereoSlam slam(camera, 0.0, options);
  slam.SetInitialPose(PathPose(0, still).Inverse());  // world frame = ground truth's
  std::mt19937 rng(seed + 1);
  StereoFeatures f;
  std::vector<StampedPose> gt, est;
  RunResult r;
  for (int k = 0; k < frames; ++k) {
    const Rigid3d truth = PathPose(k, still);
    RenderFeatures(world, camera, truth, &rng, &f);
    const FrameReport report = slam.Process(f, 50'000'000LL * k);
    ++r.frames;
    if (!report.Trusted()) continue;
    ++r.tracked;
    gt.push_back({0.05 * k, truth});
    est.push_back({0.05 * k, report.cam_from_world.Inverse()});
    r.last_world_from_cam = report.cam_from_world.Inverse();
  }
  slam.Finish();
  r.ate = EvaluateTrajectory(gt, est);
  r.keyframes = slam.tracker().stats().keyframes_created;
  std::lock_guard lock(slam.map().mutex());
  r.points = slam.map().NumPoints();
  std::printf("frames %d tracked %d keyframes %ld points %zu ate %s\n", r.frames, r.tracked,
              static_cast<long>(r.keyframes), r.points, AteResultJson(r.ate).c_str());
  return r;
}

TEST(StereoSlamTest, TracksEveryFrameOfAWalkAccurately) {
  const RunResult r = RunSequence(300, false, false, 1);
  EXPECT_EQ(r.tracked, r.frames);
  EXPECT_GT(r.ate.path_length_m, 4.0);
  EXPECT_LT(r.ate.rmse_percent_of_path, 0.5) << AteResultJson(r.ate);
  EXPECT_LT(r.ate.scale_error_percent, 0.5) << AteResultJson(r.ate);
  EXPECT_GT(r.keyframes, 3);
  EXPECT_LT(r.keyframes, 150);  // by need, not one per frame
}

TEST(StereoSlamTest, ThreadedMappingTracksToo) {
  const RunResult r = RunSequence(200, false, true, 2);
  EXPECT_EQ(r.tracked, r.frames);
  EXPECT_LT(r.ate.rmse_percent_of_path, 1.0) << AteResultJson(r.ate);
}

// A mapping lag of 0: the tracker waits for every keyframe's local mapping (BA included), so
// the threaded run is the unthreaded one, pose for pose, whatever the scheduler does.
TEST(StereoSlamTest, ThreadedMappingWithNoLagRepeatsTheUnthreadedRun) {
  const RunResult unthreaded = RunSequence(120, false, false, 4);
  const RunResult threaded = RunSequence(120, false, true, 4, 0);
  EXPECT_EQ(threaded.tracked, unthreaded.tracked);
  EXPECT_EQ(threaded.keyframes, unthreaded.keyframes);
  EXPECT_EQ(threaded.ate.rmse_m, unthreaded.ate.rmse_m);
  EXPECT_EQ(threaded.last_world_from_cam.translation(),
            unthreaded.last_world_from_cam.translation());
}

TEST(StereoSlamTest, StandingStillAddsNoKeyframesAndDoesNotDrift) {
  const RunResult r = RunSequence(200, true, false, 3);
  EXPECT_EQ(r.tracked, r.frames);
  EXPECT_EQ(r.keyframes, 1);
  const Rigid3d truth = PathPose(0, true);
  EXPECT_LT((r.last_world_from_cam.translation() - truth.translation()).norm(), 0.005);
}

// Local mapping on the caller's thread; the map's world is the ground truth's.
std::unique_ptr<StereoSlam> DeterministicSlam() {
  StereoSlamOptions options;
  options.threaded_mapping = false;
  auto slam = std::make_unique<StereoSlam>(Camera(), 0.0, options);
  slam->SetInitialPose(PathPose(0, false).Inverse());
  return slam;
}

TEST(StereoSlamTest, BlackoutIsReportedLostThenRelocalised) {
  const StereoIntrinsics camera = Camera();
  const World world = MakeWorld(6000, 4);
  const std::unique_ptr<StereoSlam> owned = DeterministicSlam();
  StereoSlam& slam = *owned;
  std::mt19937 rng(9);
  StereoFeatures f, empty;
  int lost = 0, relocalized_at = -1;
  double worst_after_m = 0.0;
  for (int k = 0; k < 160; ++k) {
    const Rigid3d truth = PathPose(k, false);
    const bool blackout = k >= 100 && k < 106;  // lens covered: no features at all
    if (!blackout) RenderFeatures(world, camera, truth, &rng, &f);
    const FrameReport report = slam.Process(blackout ? empty : f, 50'000'000LL * k);
    if (blackout) {
      EXPECT_FALSE(report.Trusted()) << "frame " << k;
      EXPECT_EQ(report.confidence, 0.0f);
      lost += report.state == TrackingState::kLost;
      continue;
    }
    if (k >= 106 && relocalized_at < 0) {
      ASSERT_EQ(report.state, TrackingState::kRelocalized) << "frame " << k;
      relocalized_at = k;
    }
    if (relocalized_at >= 0) {
      ASSERT_TRUE(report.Trusted()) << "frame " << k;
      worst_after_m =
          std::max(worst_after_m,
                   (report.cam_from_world.Inverse().translation() - truth.translation()).norm());
    }
  }
  EXPECT_EQ(lost, 6);
  EXPECT_EQ(relocalized_at, 106);
  EXPECT_LT(worst_after_m, 0.03);
  EXPECT_EQ(slam.tracker().stats().times_lost, 1);
  EXPECT_EQ(slam.tracker().stats().relocalizations, 1);
}

// Frames dropped (live, under load): from pair 40 to 120 only every 8th arrives, 16 cm apart
// instead of 2. The constant-velocity prediction scales the velocity by the interval, so it
// stays within a few centimetres through both changes of rate (unscaled, the first frame after
// each change would be predicted 14 cm off), and every frame is tracked.
TEST(StereoSlamTest, DroppedFramesArePredictedAtTheirInterval) {
  const StereoIntrinsics camera = Camera();
  const World world = MakeWorld(6000, 4);
  const std::unique_ptr<StereoSlam> owned = DeterministicSlam();
  StereoSlam& slam = *owned;
  std::mt19937 rng(5);
  StereoFeatures f;
  double worst_m = 0.0, worst_prediction_m = 0.0;
  int frames = 0;
  for (int k = 0; k < 180; ++k) {
    if (k >= 40 && k < 120 && k % 8 != 0) continue;
    const Rigid3d truth = PathPose(k, false);
    const int64_t t_ns = 50'000'000LL * k;
    if (k > 2) {
      const Rigid3d predicted = slam.tracker().PredictPose(t_ns).Inverse();
      worst_prediction_m =
          std::max(worst_prediction_m, (predicted.translation() - truth.translation()).norm());
    }
    RenderFeatures(world, camera, truth, &rng, &f);
    const FrameReport report = slam.Process(f, t_ns);
    ++frames;
    ASSERT_EQ(report.state, TrackingState::kTracking) << "frame " << k;
    worst_m = std::max(
        worst_m, (report.cam_from_world.Inverse().translation() - truth.translation()).norm());
  }
  EXPECT_EQ(slam.tracker().stats().frames_tracked, frames);
  EXPECT_LT(worst_prediction_m, 0.08);  // the first 8-step: one step's velocity noise × 8
  EXPECT_LT(worst_m, 0.03);
}

// StereoSlam::Reset empties the map (threaded: after local mapping went idle) and the next frame
// starts a new one from nothing, which then tracks and maps as the first did.
TEST(StereoSlamTest, ResetStartsANewMapFromTheNextFrame) {
  const StereoIntrinsics camera = Camera();
  const World world = MakeWorld(6000, 6);
  StereoSlamOptions options;
  options.threaded_mapping = true;
  options.max_mapping_lag_keyframes = 1;
  StereoSlam slam(camera, 0.0, options);
  std::mt19937 rng(7);
  StereoFeatures f;
  KeyframeId last_before = kNoId;
  for (int k = 0; k < 60; ++k) {
    RenderFeatures(world, camera, PathPose(k, false), &rng, &f);
    ASSERT_TRUE(slam.Process(f, 50'000'000LL * k).Trusted()) << "frame " << k;
  }
  {
    std::lock_guard lock(slam.map().mutex());
    ASSERT_GE(slam.map().NumKeyframes(), 2u);
    for (const auto& [id, kf] : slam.map().keyframes()) last_before = std::max(last_before, id);
  }
  slam.Reset();
  {
    std::lock_guard lock(slam.map().mutex());
    EXPECT_EQ(slam.map().NumKeyframes(), 0u);
    EXPECT_EQ(slam.map().NumPoints(), 0u);
  }
  EXPECT_EQ(slam.tracker().state(), TrackingState::kNotInitialized);
  for (int k = 60; k < 120; ++k) {
    RenderFeatures(world, camera, PathPose(k, false), &rng, &f);
    const FrameReport report = slam.Process(f, 50'000'000LL * k);
    ASSERT_TRUE(report.Trusted()) << "frame " << k;
    if (k == 60) {
      EXPECT_TRUE(report.is_keyframe);  // the new map's first keyframe
    }
  }
  slam.Finish();
  std::lock_guard lock(slam.map().mutex());
  EXPECT_GE(slam.map().NumKeyframes(), 2u);
  EXPECT_GT(slam.map().NumPoints(), 500u);
  for (const auto& [id, kf] : slam.map().keyframes()) EXPECT_GT(id, last_before);
}

// A rig that pans on the spot and stops, in a room with a "brick" course: rows of points sharing
// one descriptor a row, spaced on a cylinder around the camera centre by exactly one frame's
// yaw. When the pan starts (the motion model predicts standing still) and when it stops (it
// predicts one more step), every brick of the prediction lands on its neighbour's feature, with
// the neighbour's depth: the search finds only look-alikes (distinct points are a step, 15 px,
// off) and the pose optimisation agrees with a pose one step (1.9°, 15 px) wrong. Such a frame
// has far fewer inliers than the last one (46 against 575), and the tracker searches it again
// around the last pose (TrackerOptions::min_inlier_fraction_of_last). Without that retry the
// wrong pose is reported trusted, and the tracker stays locked on the bricks, its yaw frozen
// while the rig turns: 1.9° off at the start, 57° at the stop, every frame "tracked".
struct PanResult {
  int frames = 0;
  int trusted = 0;
  double worst_jump_deg = 0.0;  // rotation error at the pan's start and stop frames
  double worst_other_deg = 0.0;
  double worst_position_m = 0.0;  // every frame
  TrackerStats stats;
};

constexpr int kPanStart = 10, kPanStop = 40, kPanFrames = 60, kBrickColumns = 190;
constexpr double kPanStepRad = 2.0 * M_PI / kBrickColumns;

Rigid3d PanPose(int k) {  // world_from_cam
  const double yaw = kPanStepRad * std::clamp(k - kPanStart + 1, 0, kPanStop - kPanStart);
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY())),
                 Eigen::Vector3d(0.5, 0.1, 0.0));
}

// `brick_rows` rows 0.9 m apart (3) or 0.15 m apart (more), centred on the camera's height.
PanResult RunPan(float min_inlier_fraction_of_last, int brick_rows = 3) {
  const StereoIntrinsics camera = Camera();
  World world = MakeWorld(6000, 11);
  std::mt19937 rng(12);
  std::uniform_int_distribution<int> byte(0, 255);
  const Eigen::Vector3d centre = PanPose(0).translation();
  const double row_spacing_m = brick_rows <= 3 ? 0.9 : 0.15;
  for (int row = 0; row < brick_rows; ++row) {
    const double height = (row - 0.5 * (brick_rows - 1)) * row_spacing_m;
    OrbDescriptor brick;
    for (auto& b : brick) b = static_cast<uint8_t>(byte(rng));
    for (int c = 0; c < kBrickColumns; ++c) {
      const double a = kPanStepRad * c;
      world.points.push_back(centre +
                             Eigen::Vector3d(3.5 * std::sin(a), height, 3.5 * std::cos(a)));
      world.descriptors.push_back(brick);
      world.levels.push_back(0);
    }
  }
  StereoSlamOptions options;
  options.threaded_mapping = false;
  options.tracker.min_inlier_fraction_of_last = min_inlier_fraction_of_last;
  StereoSlam slam(camera, 0.0, options);
  slam.SetInitialPose(PanPose(0).Inverse());
  StereoFeatures f;
  PanResult r;
  for (int k = 0; k < kPanFrames; ++k) {
    const Rigid3d truth = PanPose(k);
    RenderFeatures(world, camera, truth, &rng, &f);
    const FrameReport report = slam.Process(f, 50'000'000LL * k);
    ++r.frames;
    if (!report.Trusted()) continue;
    ++r.trusted;
    const double error_deg = (report.cam_from_world * truth).AngleRad() * 180.0 / M_PI;
    const bool jump = k == kPanStart || k == kPanStop;
    double& worst = jump ? r.worst_jump_deg : r.worst_other_deg;
    worst = std::max(worst, error_deg);
    r.worst_position_m =
        std::max(r.worst_position_m,
                 (report.cam_from_world.Inverse().translation() - truth.translation()).norm());
  }
  slam.Finish();
  r.stats = slam.tracker().stats();
  std::printf(
      "fraction %.2f: trusted %d/%d, fallbacks %ld, lost %ld, worst rotation error %.3f deg "
      "at the jumps, %.3f deg elsewhere, worst position error %.4f m\n",
      min_inlier_fraction_of_last, r.trusted, r.frames,
      static_cast<long>(r.stats.reference_fallbacks), static_cast<long>(r.stats.times_lost),
      r.worst_jump_deg, r.worst_other_deg, r.worst_position_m);
  return r;
}

TEST(StereoSlamTest, AbruptPanStartAndStopAreSearchedAgainAroundTheLastPose) {
  const PanResult r = RunPan(TrackerOptions().min_inlier_fraction_of_last);
  EXPECT_EQ(r.trusted, r.frames);
  EXPECT_EQ(r.stats.times_lost, 0);
  EXPECT_LT(r.worst_jump_deg, 0.1);  // measured 0.028°
  EXPECT_LT(r.worst_other_deg, 0.1);
  EXPECT_LT(r.worst_position_m, 0.01);
  EXPECT_EQ(r.stats.reference_fallbacks, 2);  // the start and the stop, none while panning
  // The scene is a trap (else this test could not fail): without the retry the motion model's
  // wrong pose is reported.
  const PanResult without = RunPan(0.0f);
  EXPECT_GT(without.worst_jump_deg, 1.0);
}

// Known limit (docs/slam-issue6-audit.md): with 17 rows of bricks the wrong pose is reported
// tracked, 1.9° and then up to 57° off. The covariance confidence does not catch it (measured:
// the wrong-locked frames hold 818-1049 inliers and σ 0.41-0.52 mm / 0.07-0.09 mrad, the correct
// frames before them 575-598 and 0.60-0.63 mm / 0.11 mrad: a one-period shift of a periodic
// texture is as sharp a minimum as the true pose). Run with --gtest_also_run_disabled_tests.
TEST(StereoSlamTest, DISABLED_DenseLookAlikesAreNotTrackedToAWrongPose) {
  const PanResult r = RunPan(TrackerOptions().min_inlier_fraction_of_last, 17);
  EXPECT_LT(r.worst_jump_deg, 0.1);
  EXPECT_LT(r.worst_other_deg, 0.1);
}

// Records what the estimator publishes and applies each map update to a mirror of the map, as
// a viewer does.
class MirrorPublisher : public SlamPublisher {
 public:
  void OnFrame(const FrameReport& report) override {
    ++frames;
    if (!report.Trusted()) {
      untrusted_with_points += report.points != nullptr && !report.points->empty();
      return;
    }
    min_confidence = std::min(min_confidence, report.confidence);
    if (report.points == nullptr) return;
    tracked_points += static_cast<int64_t>(report.points->size());
    for (const TrackedPoint& t : *report.points) {
      points_without_depth += !(t.depth_m > 0.0f);
      points_without_id += t.id == kNoId;
    }
  }
  void OnMapUpdate(const MapUpdate& update) override {
    ++updates;
    overflowed += update.diff.overflowed;
    removed_keyframes += static_cast<int64_t>(update.diff.removed_keyframes.size());
    removed_points += static_cast<int64_t>(update.diff.removed_points.size());
    moved_points += static_cast<int64_t>(update.diff.moved_points.size());
    for (KeyframeId id : update.diff.removed_keyframes) keyframes.erase(id);
    for (PointId id : update.diff.removed_points) points.erase(id);
    for (const auto& [id, pose] : update.keyframe_poses) keyframes[id] = pose;
    for (const auto& [id, position] : update.point_positions) points[id] = position;
    last_num_keyframes = update.num_keyframes;
    last_num_points = update.num_points;
  }
  int64_t frames = 0, updates = 0, overflowed = 0, untrusted_with_points = 0;
  int64_t tracked_points = 0, points_without_depth = 0, points_without_id = 0;
  int64_t removed_keyframes = 0, removed_points = 0, moved_points = 0;
  float min_confidence = 1.0f;
  size_t last_num_keyframes = 0, last_num_points = 0;
  std::map<KeyframeId, Rigid3d> keyframes;
  std::map<PointId, Eigen::Vector3f> points;
};

// The publisher's per-frame reports and per-keyframe diffs: a viewer that applies the diffs
// (added, moved, removed keyframes and points) ends with the map itself, pose for pose and
// point for point, keyframe culling included; culled keyframes and their points are gone from
// the map, not only from the diffs.
TEST(StereoSlamTest, PublishedDiffsRebuildTheMapIncludingCulledKeyframes) {
  const StereoIntrinsics camera = Camera();
  const World world = MakeWorld(6000, 1);
  MirrorPublisher mirror;
  StereoSlamOptions options;
  options.threaded_mapping = false;
  StereoSlam slam(camera, 0.0, options, &mirror);
  slam.SetInitialPose(PathPose(0, false).Inverse());
  std::mt19937 rng(2);
  StereoFeatures f;
  constexpr int kFrames = 200;
  for (int k = 0; k < kFrames; ++k) {
    RenderFeatures(world, camera, PathPose(k, false), &rng, &f);
    ASSERT_TRUE(slam.Process(f, 50'000'000LL * k).Trusted()) << "frame " << k;
  }
  slam.Finish();
  const int64_t created = slam.tracker().stats().keyframes_created;
  const LocalMapperStats ms = slam.mapper().Stats();
  std::printf(
      "frames %ld updates %ld keyframes created %ld culled %ld, points culled %ld triangulated "
      "%ld fused %ld; diffs removed %ld keyframes, %ld points, moved %ld points\n",
      static_cast<long>(mirror.frames), static_cast<long>(mirror.updates),
      static_cast<long>(created), static_cast<long>(ms.keyframes_culled),
      static_cast<long>(ms.points_culled), static_cast<long>(ms.points_triangulated),
      static_cast<long>(ms.points_fused), static_cast<long>(mirror.removed_keyframes),
      static_cast<long>(mirror.removed_points), static_cast<long>(mirror.moved_points));
  // Per frame: every frame, trusted, with its tracked points' ids and depths.
  EXPECT_EQ(mirror.frames, kFrames);
  EXPECT_GT(mirror.min_confidence, 0.0f);
  EXPECT_GT(mirror.tracked_points, kFrames * 100);
  EXPECT_EQ(mirror.points_without_depth, 0);
  EXPECT_EQ(mirror.points_without_id, 0);
  // Per keyframe: one update each; culling and BA happened, so every kind of change was sent.
  EXPECT_EQ(mirror.updates, created);
  EXPECT_EQ(mirror.overflowed, 0);
  EXPECT_GT(ms.keyframes_culled, 0);
  EXPECT_GT(ms.points_triangulated, 0);  // across keyframes (the mono features), not stereo
  EXPECT_GT(ms.points_fused, 0);
  EXPECT_EQ(mirror.removed_keyframes, ms.keyframes_culled);
  EXPECT_GT(mirror.removed_points, 0);
  EXPECT_GT(mirror.moved_points, 0);
  std::lock_guard lock(slam.map().mutex());
  Map& map = slam.map();
  EXPECT_EQ(static_cast<int64_t>(map.NumKeyframes()), created - ms.keyframes_culled);
  EXPECT_EQ(mirror.last_num_keyframes, map.NumKeyframes());
  EXPECT_EQ(mirror.last_num_points, map.NumPoints());
  ASSERT_EQ(mirror.keyframes.size(), map.NumKeyframes());
  ASSERT_EQ(mirror.points.size(), map.NumPoints());
  for (const auto& [id, kf] : map.keyframes()) {
    const auto it = mirror.keyframes.find(id);
    ASSERT_NE(it, mirror.keyframes.end()) << "keyframe " << id;
    EXPECT_LT((it->second.translation() - kf->cam_from_world.translation()).norm(), 1e-9);
    EXPECT_LT(it->second.rotation().angularDistance(kf->cam_from_world.rotation()), 1e-9);
  }
  int64_t dangling = 0;
  for (const auto& [id, p] : map.points()) {
    const auto it = mirror.points.find(id);
    ASSERT_NE(it, mirror.points.end()) << "point " << id;
    EXPECT_LT((it->second - p->position_world.cast<float>()).norm(), 1e-6f) << "point " << id;
    for (const auto& o : p->observations) dangling += map.keyframe(o.first) == nullptr;
  }
  EXPECT_EQ(dangling, 0);  // no point still observed by a culled keyframe
}

// A rig lost for long that reappears far from where it was lost (kidnapped, or frames dropped
// while it moved on) is found by the sweep over the whole map (lost_frames_before_sweep): its
// nearest keyframes and their covisible ones are all at the other end of a 13 m wall. This short
// map keeps ~10 keyframes, so the candidates per frame are cut from 8 to 2 to stand for a real
// map's hundreds of keyframes against 8.
struct KidnapResult {
  int relocalized_at = -1;  // frame, or −1
  double error_m = 0.0;     // position error at that frame
  size_t keyframes = 0;
};

KidnapResult RunKidnap(int lost_frames_before_sweep) {
  const StereoIntrinsics camera = Camera();
  World world;
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::uniform_int_distribution<int> byte(0, 255), level(0, 2);
  for (int i = 0; i < 3000; ++i) {  // a wall 3 m ahead of the path, with some relief
    world.points.emplace_back(-2.0 + 13.0 * u(rng), -1.5 + 3.0 * u(rng), 3.0 + 0.3 * u(rng));
    OrbDescriptor d;
    for (auto& b : d) b = static_cast<uint8_t>(byte(rng));
    world.descriptors.push_back(d);
    world.levels.push_back(level(rng));
  }
  // Along the wall, 5 cm a frame, to x = 8 m; blacked out for 10 frames; then standing at x = 1.
  constexpr int kWalk = 160, kDark = 10, kFrames = kWalk + kDark + 40;
  auto truth = [](int k) {
    const double x = k <= kWalk ? 0.05 * k : 1.0;
    return Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(x, 0.0, 0.0));
  };
  StereoSlamOptions options;
  options.threaded_mapping = false;
  options.tracker.lost_frames_before_sweep = lost_frames_before_sweep;
  options.tracker.relocalization_candidates = 2;
  StereoSlam slam(camera, 0.0, options);
  slam.SetInitialPose(truth(0).Inverse());
  StereoFeatures f, empty;
  KidnapResult r;
  for (int k = 0; k < kFrames; ++k) {
    const bool dark = k > kWalk && k <= kWalk + kDark;
    if (!dark) RenderFeatures(world, camera, truth(k), &rng, &f);
    const FrameReport report = slam.Process(dark ? empty : f, 50'000'000LL * k);
    if (k <= kWalk) {
      EXPECT_TRUE(report.Trusted()) << "frame " << k;
    } else if (k > kWalk + kDark && report.Trusted()) {
      r.relocalized_at = k;
      r.error_m = (report.cam_from_world.Inverse().translation() - truth(k).translation()).norm();
      break;
    }
  }
  slam.Finish();
  std::lock_guard lock(slam.map().mutex());
  r.keyframes = slam.map().NumKeyframes();
  std::printf(
      "sweep after %d lost frames: %zu keyframes, relocalised %d frames after the rig "
      "reappeared (-1: never), %.4f m off\n",
      lost_frames_before_sweep, r.keyframes,
      r.relocalized_at < 0 ? -1 : r.relocalized_at - kWalk - kDark, r.error_m);
  return r;
}

TEST(StereoSlamTest, RigLostFarFromWhereItReappearsIsFoundBySweepingTheMap) {
  const KidnapResult r = RunKidnap(TrackerOptions().lost_frames_before_sweep);
  ASSERT_GE(r.relocalized_at, 0);
  EXPECT_LT(r.error_m, 0.03);
  // Without the sweep (never lost long enough) the nearest keyframes are all it tries.
  const KidnapResult without = RunKidnap(1 << 30);
  EXPECT_LT(without.relocalized_at, 0);
}

// Laps of a closed path (a circle of 1.2 m radius, 6 cm a frame, the rig looking outwards):
// once the first lap has mapped the room, later laps re-use the map, so the map stops growing
// and the error stops growing with it (issue 6: nothing grows without bound; a revisit adds no
// new layer of keyframes and points).
// Three laps of a room: the map of lap 1 must serve laps 2 and 3. `loops`: re-attached by the
// global map (loop closing and its fusion of the old map into the new keyframes) instead of the
// tracker's nearby-keyframe search, which is turned off.
void RunRevisitingLaps(bool loops) {
  const StereoIntrinsics camera = Camera();
  const World world = MakeWorld(6000, 31);
  constexpr int kLapFrames = 126, kLaps = 3;  // 2π · 1.2 m / 6 cm
  auto truth = [](int k) {
    const double a = 2.0 * M_PI * k / kLapFrames;
    return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY())),
                   Eigen::Vector3d(1.2 * std::sin(a), 0.1, 1.2 * std::cos(a)));
  };
  StereoSlamOptions options;
  options.threaded_mapping = false;
  if (loops) {
    options.loop_closing = true;
    options.tracker.nearby_radius_m = 0.0;
  }
  StereoSlam slam(camera, 0.0, options);
  slam.SetInitialPose(truth(0).Inverse());
  std::mt19937 rng(32);
  StereoFeatures f;
  size_t keyframes[kLaps] = {}, points[kLaps] = {};
  double worst_m[kLaps] = {};
  for (int k = 0; k < kLaps * kLapFrames; ++k) {
    const int lap = k / kLapFrames;
    RenderFeatures(world, camera, truth(k), &rng, &f);
    const FrameReport report = slam.Process(f, 50'000'000LL * k);
    ASSERT_TRUE(report.Trusted()) << "frame " << k;
    worst_m[lap] =
        std::max(worst_m[lap],
                 (report.cam_from_world.Inverse().translation() - truth(k).translation()).norm());
    if ((k + 1) % kLapFrames == 0) {
      std::lock_guard lock(slam.map().mutex());
      keyframes[lap] = slam.map().NumKeyframes();
      points[lap] = slam.map().NumPoints();
      std::printf("lap %d: %zu keyframes, %zu points, %ld created so far, worst error %.4f m\n",
                  lap + 1, keyframes[lap], points[lap],
                  static_cast<long>(slam.tracker().stats().keyframes_created), worst_m[lap]);
    }
  }
  if (const LoopCloser* closer = slam.loop_closer()) {
    const LoopCloserStats s = closer->Stats();
    std::printf("loops: %ld searched, %ld detected, %ld verified, %ld rejected, %ld applied\n",
                static_cast<long>(s.keyframes), static_cast<long>(s.detected),
                static_cast<long>(s.verified), static_cast<long>(s.rejected_consistency),
                static_cast<long>(s.applied));
  }
  EXPECT_LE(keyframes[kLaps - 1], keyframes[0] + 3);
  EXPECT_LT(static_cast<double>(points[kLaps - 1]), 1.2 * static_cast<double>(points[0]));
  EXPECT_LT(worst_m[kLaps - 1], worst_m[0] + 0.03);
}

TEST(StereoSlamTest, RevisitingLapsDoNotGrowTheMap) { RunRevisitingLaps(false); }

TEST(StereoSlamTest, RevisitingLapsDoNotGrowTheMapWithLoopClosing) { RunRevisitingLaps(true); }

TEST(StereoSlamTest, TooFewStereoMatchesDoesNotInitialise) {
  const StereoIntrinsics camera = Camera();
  StereoSlamOptions options;
  options.threaded_mapping = false;
  StereoSlam slam(camera, 0.0, options);
  StereoFeatures f;
  for (int i = 0; i < 20; ++i) {
    Keypoint k;
    k.x = 10.0f + 30.0f * i;
    k.y = 100.0f;
    f.left.keypoints.push_back(k);
    f.left.descriptors.push_back(OrbDescriptor{});
    f.right_x.push_back(k.x - 20.0f);
    f.depth.push_back(static_cast<float>(camera.Bf() / 20.0));
    f.right_index.push_back(i);
  }
  const FrameReport report = slam.Process(f, 0);
  EXPECT_EQ(report.state, TrackingState::kNotInitialized);
  EXPECT_FALSE(report.Trusted());
  EXPECT_EQ(report.confidence, 0.0f);
}

}  // namespace
}  // namespace fathom
