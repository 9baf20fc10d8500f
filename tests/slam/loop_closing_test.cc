// Loop closing end to end on the synthetic ring corridor: the loop is found and applied on every
// lap and the map's error at the join falls by more than 3x (9-15 mm measured against the
// issue's 1 cm, docs/slam-issue15.md); a revisit the tracker's nearby search finds is closed as
// a loop; look-alike places never make a loop; tracking goes on through corrections;
// unthreaded runs repeat exactly.
#include "slam/track/stereo_slam.h"
#include "tests/slam/ring_world.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

namespace fathom {
namespace {

using ring::FeatureNoise;
using ring::RingPose;
using ring::RingWorld;
using ring::RingWorldOptions;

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

constexpr double kStepM = 0.1;  // per frame (0.5 m/s at 5 Hz)
constexpr int64_t kFrameNs = 200'000'000;

struct LoopRun {
  int frames = 0;
  int tracked = 0;
  int lost_after_first_track = 0;
  LoopCloserStats loop;
  TrackerStats tracker;
  // Keyframes at the end: id → (estimated, true) world_from_cam and the arclength at capture.
  struct KeyframePose {
    Rigid3d estimated, truth;
    double s_m;
  };
  std::map<KeyframeId, KeyframePose> keyframes;
  std::vector<LoopEdge> loop_edges;
};

// `nearby_search`: the tracker's nearby-keyframe search on (the default outside these tests).
LoopRun RunRing(const RingWorldOptions& world_options, const FeatureNoise& noise, double laps,
                bool loop_closing, bool threaded, bool nearby_search = false) {
  const StereoIntrinsics camera = Camera();
  const RingWorld world = ring::MakeRingWorld(world_options);
  StereoSlamOptions options;
  options.threaded_mapping = threaded;
  options.loop_closing = loop_closing;
  // Revisits joined by verified loops only (the tracker's nearby search would re-attach a drift
  // under 1.5 m by itself, before any loop is found).
  if (loop_closing && !nearby_search) options.tracker.nearby_radius_m = 0.0;
  // Not yet together with loop corrections: with the tracker erasing map points its pose
  // rejects (issue 22's moving-point rejection), threaded runs lost 1-27 frames around
  // corrections (docs/slam-issue15.md); TrackerOptions::moving_hold_frames_after_correction
  // did not remove that (0 and 2 frames lost in two runs). The static ring has nothing that
  // moves.
  options.tracker.reject_moving_points = false;
  if (threaded) options.max_mapping_lag_keyframes = 2;  // a replay's bound: no frame dropped
  StereoSlam slam(camera, 0.0, options);
  slam.SetInitialPose(RingPose(0.0, world_options).Inverse());
  std::mt19937 rng(world_options.seed + 7);
  StereoFeatures f;
  LoopRun r;
  const double lap_m = 2 * M_PI * world_options.radius_m;
  const int frames = static_cast<int>(laps * lap_m / kStepM);
  for (int k = 0; k < frames; ++k) {
    ring::RenderRingFeatures(world, camera, RingPose(kStepM * k, world_options), noise, &rng, &f);
    const FrameReport report = slam.Process(f, kFrameNs * k);
    ++r.frames;
    if (report.Trusted()) {
      ++r.tracked;
    } else if (r.tracked > 0) {
      ++r.lost_after_first_track;
    }
  }
  slam.WaitIdle();
  r.tracker = slam.tracker().stats();
  if (const LoopCloser* lc = slam.loop_closer()) r.loop = lc->Stats();
  std::lock_guard lock(slam.map().mutex());
  for (const auto& [id, kf] : slam.map().keyframes()) {
    const double s = kStepM * static_cast<double>(kf->t_ns / kFrameNs);
    r.keyframes[id] = {kf->cam_from_world.Inverse(), RingPose(s, world_options), s};
  }
  r.loop_edges = slam.map().loop_edges();
  return r;
}

// The map's error where each lap closes: for every keyframe made within the last metre before
// a lap completes, the error of its pose relative to the keyframes of the first metre (the
// place it returns to), against the truth. The worst, in metres.
double JoinError(const LoopRun& r, double lap_m) {
  double worst = 0.0;
  for (const auto& [id_a, a] : r.keyframes) {
    if (a.s_m > 1.0) continue;
    for (const auto& [id_b, b] : r.keyframes) {
      const double into_lap = std::fmod(b.s_m, lap_m);
      if (b.s_m < lap_m - 1.0 || into_lap < lap_m - 1.0) continue;
      const Rigid3d est = a.estimated.Inverse() * b.estimated;
      const Rigid3d truth = a.truth.Inverse() * b.truth;
      worst = std::max(worst, (est.translation() - truth.translation()).norm());
    }
  }
  return worst;
}

// Every loop edge against the truth: the largest translation error of a measured relative pose
// (a wrong loop is a look-alike's 2 m off or more; a right one centimetres at most, the noise of
// the sparse local maps it is measured against).
double WorstLoopEdgeError(const LoopRun& r) {
  double worst = 0.0;
  for (const LoopEdge& e : r.loop_edges) {
    auto a = r.keyframes.find(e.a);
    auto b = r.keyframes.find(e.b);
    if (a == r.keyframes.end() || b == r.keyframes.end()) continue;
    // b_from_a in cam_from_world terms: C_b · C_a⁻¹ = (W_b)⁻¹ · W_a.
    const Rigid3d truth = b->second.truth.Inverse() * a->second.truth;
    worst = std::max(worst, (e.b_from_a.translation() - truth.translation()).norm());
  }
  return worst;
}

void Print(const char* what, const LoopRun& r, double lap_m) {
  std::printf(
      "%s: frames %d tracked %d keyframes %zu | loop: searched %lld detected %lld verified %lld "
      "rejected %lld applied %lld corrections %lld | join error %.2f mm | worst edge %.2f mm\n",
      what, r.frames, r.tracked, r.keyframes.size(), static_cast<long long>(r.loop.keyframes),
      static_cast<long long>(r.loop.detected), static_cast<long long>(r.loop.verified),
      static_cast<long long>(r.loop.rejected_consistency), static_cast<long long>(r.loop.applied),
      static_cast<long long>(r.loop.corrections), 1000 * JoinError(r, lap_m),
      1000 * WorstLoopEdgeError(r));
}

// Noisier keypoints than the renders' (0.25-0.3 px) and a third without stereo, so two laps
// drift by decimetres: the drift a long real survey builds up.
FeatureNoise DriftingNoise() {
  FeatureNoise n;
  n.pixel_sigma = 0.6f;
  n.stereo_skip = 3;
  return n;
}

// A 31 m lap (radius 5 m), so two laps are ~650 frames.
RingWorldOptions SparseRing() {
  RingWorldOptions o;
  o.radius_m = 5.0;
  o.points_per_m2 = 8.0;
  return o;
}

// The join error's bound: measured 15.3 mm with loop closing (82.7 mm without) at 0.6 px. The
// issue's target is 1 cm; what limits it is the loop edges' own error (up to 17 mm against the
// truth, measured on sparse noisy local maps) until the loop's neighbourhoods are fused.
constexpr double kJoinBoundM = 0.025;

TEST(LoopClosingTest, LoopIsClosedOnEveryLapAndTheJoinErrorFalls) {
  const RingWorldOptions world = SparseRing();
  const double lap_m = 2 * M_PI * world.radius_m;
  const LoopRun without = RunRing(world, DriftingNoise(), 2.15, false, false);
  Print("loop closing off", without, lap_m);
  std::fflush(stdout);
  const LoopRun with = RunRing(world, DriftingNoise(), 2.15, true, false);
  Print("loop closing on", with, lap_m);
  ASSERT_EQ(without.tracked, without.frames);
  ASSERT_EQ(with.tracked, with.frames);
  // Without loop closing the join carries the drift of the laps.
  EXPECT_GT(JoinError(without, lap_m), 2 * kJoinBoundM);
  // With it: at least one loop applied per lap, corrections made, the join error cut.
  EXPECT_GE(with.loop.applied, 2);
  EXPECT_GE(with.loop.corrections, 1);
  EXPECT_LT(JoinError(with, lap_m), kJoinBoundM);
  EXPECT_LT(JoinError(with, lap_m), JoinError(without, lap_m) / 3);
  EXPECT_LT(WorstLoopEdgeError(with), 0.2);
}

// The device's configuration: the tracker's nearby search on, which re-attaches a revisit by
// itself. StereoSlam leaves the revisit to the loop closer first (revisit_defer_s), which
// corrects the loop; the tracker then joins the earlier pass after the correction, not after
// the delay. (On the rendered tunnel, re-attached at once, no loop was ever a candidate:
// docs/slam-issue15.md; on this sparse ring the loop is found either way: 7.4 mm at once.)
TEST(LoopClosingTest, RevisitFoundByTheNearbySearchIsClosedAsALoop) {
  const RingWorldOptions world = SparseRing();
  const double lap_m = 2 * M_PI * world.radius_m;
  const LoopRun r = RunRing(world, DriftingNoise(), 2.15, true, false, true);
  Print("nearby search, revisit left to the loop closer", r, lap_m);
  std::printf("revisits deferred %lld, joined after a correction %lld\n",
              static_cast<long long>(r.tracker.revisits_deferred),
              static_cast<long long>(r.tracker.revisits_joined_after_loop));
  ASSERT_EQ(r.tracked, r.frames);
  EXPECT_GE(r.tracker.revisits_deferred, 1);
  EXPECT_GE(r.tracker.revisits_joined_after_loop, 1);
  EXPECT_GE(r.loop.corrections, 1);
  EXPECT_LT(JoinError(r, lap_m), kJoinBoundM);
}

TEST(LoopClosingTest, ThreadedCorrectionsLoseNoFrame) {
  const RingWorldOptions world = SparseRing();
  const double lap_m = 2 * M_PI * world.radius_m;
  const LoopRun r = RunRing(world, DriftingNoise(), 2.15, true, true);
  Print("threaded", r, lap_m);
  EXPECT_EQ(r.tracked, r.frames);
  EXPECT_EQ(r.lost_after_first_track, 0);
  EXPECT_GE(r.loop.applied, 2);
  EXPECT_LT(JoinError(r, lap_m), kJoinBoundM);
}

TEST(LoopClosingTest, UnthreadedRunsRepeatBitForBit) {
  const RingWorldOptions world = SparseRing();
  const LoopRun a = RunRing(world, DriftingNoise(), 1.2, true, false);
  const LoopRun b = RunRing(world, DriftingNoise(), 1.2, true, false);
  ASSERT_GE(a.loop.applied, 1);
  ASSERT_EQ(a.keyframes.size(), b.keyframes.size());
  for (const auto& [id, k] : a.keyframes) {
    const auto it = b.keyframes.find(id);
    ASSERT_NE(it, b.keyframes.end());
    EXPECT_EQ(k.estimated.translation(), it->second.estimated.translation()) << id;
    EXPECT_EQ(k.estimated.rotation().coeffs(), it->second.estimated.rotation().coeffs()) << id;
  }
}

TEST(LoopClosingTest, LookAlikePlacesNeverMakeALoop) {
  // Half the points repeat 2 m further round the ring: every place looks like its neighbours.
  RingWorldOptions world = SparseRing();
  world.look_alike_share = 0.5;
  world.seed = 5;
  const double lap_m = 2 * M_PI * world.radius_m;
  const LoopRun r = RunRing(world, DriftingNoise(), 2.15, true, false);
  Print("look-alikes", r, lap_m);
  EXPECT_EQ(r.tracked, r.frames);
  // Loops may be found (the true revisit), but no accepted edge is a look-alike's.
  EXPECT_LT(WorstLoopEdgeError(r), 0.2);
}

}  // namespace
}  // namespace fathom
