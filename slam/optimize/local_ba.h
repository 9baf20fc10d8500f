// SolveLocalBa: local bundle adjustment of keyframe poses and map points (Ceres).
#pragma once

#include "slam/base/rigid3.h"
#include "slam/optimize/stereo_projection.h"

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace fathom {

// A keyframe in the window. Fixed keyframes (the boundary: those that see window points but
// are not in the window, and the map's first keyframe) anchor the gauge and are not moved.
struct BaKeyframe {
  Rigid3d cam_from_world;  // left rectified camera
  bool fixed = false;
};

struct BaPoint {
  Eigen::Vector3d position_world = Eigen::Vector3d::Zero();
};

// One keypoint of keyframe `keyframe` (index into the keyframe vector) observing point
// `point`; `right_u` ≥ 0 for a stereo observation (three residual rows), else monocular.
struct BaObservation {
  int keyframe = 0;
  int point = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  double right_u = -1.0;
  double information = 1.0;  // 1/σ², pixels⁻²
};

struct LocalBaOptions {
  // Two passes as in ORB-SLAM: robust solve, drop χ² outliers, solve again without them.
  int first_pass_iterations = 4;
  int second_pass_iterations = 6;
  double chi2_mono = 5.991;
  double chi2_stereo = 7.815;
  double min_depth_m = 0.05;
};

struct LocalBaResult {
  double initial_cost = 0.0;
  double final_cost = 0.0;
  int outliers = 0;  // observations flagged in `is_outlier`
  bool solved = false;
};

// Refines the non-fixed keyframes and all points in place. `is_outlier` receives, per
// observation, whether it fails the χ² test (or lies behind its camera) at the solution: the
// caller removes those observations from the map. Runs on the calling thread (the local
// mapping thread) with a single Ceres thread so tracking keeps its core.
LocalBaResult SolveLocalBa(const StereoIntrinsics& camera, std::vector<BaKeyframe>* keyframes,
                           std::vector<BaPoint>* points,
                           const std::vector<BaObservation>& observations,
                           std::vector<uint8_t>* is_outlier, const LocalBaOptions& options = {});

}  // namespace fathom
