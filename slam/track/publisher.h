// SlamPublisher: what the estimator tells the daemon and viewers, per frame and per keyframe.
#pragma once

#include "slam/base/rigid3.h"
#include "slam/base/tracking_state.h"
#include "slam/map/map.h"

#include <cstdint>
#include <vector>

namespace fathom {

// A feature of the current frame matched to the map (inlier of the pose optimisation).
struct TrackedPoint {
  float u = 0.0f;  // rectified left pixel
  float v = 0.0f;
  float depth_m = -1.0f;  // in the current camera, from the map point (stereo depth if none)
  PointId id = kNoId;
};

// Per frame, from the tracking thread. `points` is valid only during the call.
struct FrameReport {
  int64_t frame_index = 0;
  int64_t t_ns = 0;
  TrackingState state = TrackingState::kNotInitialized;
  // 0 (no pose) .. 1 (exact), from the pose's covariance: 1 / (1 + r²) with r the larger of
  // the two σ below over their thresholds (TrackerOptions::confident_sigma_*). Below 0.5 the
  // pose is poorly constrained or held by look-alikes: no keyframe, no survey pair.
  float confidence = 0.0f;
  // Largest standard deviations of the pose (final pose optimisation, keypoint noise of the
  // map's model): of the camera centre in metres, of the rotation in radians; −1 when untrusted.
  double sigma_translation_m = -1.0;
  double sigma_rotation_rad = -1.0;
  Rigid3d cam_from_world;  // left rectified camera; meaningful when state is trusted
  // The pose relative to the tracker's reference keyframe at this frame (trusted frames; else
  // kNoId): a survey stores it so its poses follow the map when local BA or a loop correction
  // moves that keyframe later (AnchoredPoses).
  KeyframeId reference_keyframe = kNoId;
  Rigid3d cam_from_reference;
  int num_features = 0;
  int num_stereo = 0;
  int num_inliers = 0;
  bool is_keyframe = false;
  const std::vector<TrackedPoint>* points = nullptr;

  bool Trusted() const {
    return state == TrackingState::kTracking || state == TrackingState::kRelocalized;
  }
};

// Per processed keyframe, from the local mapping thread: what changed in the map, with the
// new positions (copied under the map lock, so the consumer needs no lock).
struct MapUpdate {
  MapDiff diff;
  std::vector<std::pair<PointId, Eigen::Vector3f>> point_positions;  // added and moved
  std::vector<std::pair<KeyframeId, Rigid3d>> keyframe_poses;  // added and moved, cam_from_world
  size_t num_keyframes = 0;
  size_t num_points = 0;
  // A loop correction moved these keyframes and points (a viewer redraws them in place; no
  // full resync is needed).
  bool loop_correction = false;
};

// Implementations must return quickly and never block (hand over to their own queue).
class SlamPublisher {
 public:
  virtual ~SlamPublisher() = default;
  // Called from the tracking thread for every frame.
  virtual void OnFrame(const FrameReport& report) = 0;
  // Called from the local mapping thread after each keyframe was processed.
  virtual void OnMapUpdate(const MapUpdate& update) = 0;
};

// Publishes nothing.
class NullPublisher : public SlamPublisher {
 public:
  void OnFrame(const FrameReport&) override {}
  void OnMapUpdate(const MapUpdate&) override {}
};

}  // namespace fathom
