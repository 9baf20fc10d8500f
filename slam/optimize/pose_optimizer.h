// OptimizePose: pose-only Gauss–Newton/Levenberg–Marquardt on the stereo reprojection error.
#pragma once

#include "slam/base/rigid3.h"
#include "slam/optimize/stereo_projection.h"

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace fathom {

// One 2D–3D correspondence of the current frame: a map point and where the left rectified
// image saw it; `right_u` ≥ 0 when the stereo matcher also found it in the right image (then
// the residual has three rows: u, v, u_r, and the known baseline constrains depth).
struct PoseObservation {
  Eigen::Vector3d point_world = Eigen::Vector3d::Zero();
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  double right_u = -1.0;
  double information = 1.0;  // 1/σ² of the keypoint's pyramid level, pixels⁻²
};

struct PoseOptimizerOptions {
  // ORB-SLAM's schedule: a few rounds; after each, observations are re-classified as inliers
  // or outliers by χ², and outliers sit out the next round (they may come back).
  int rounds = 4;
  int iterations_per_round = 10;
  // χ² at 95% for 2 and 3 degrees of freedom.
  double chi2_mono = 5.991;
  double chi2_stereo = 7.815;
  // Huber kernel (δ = √χ²) in every round but the last.
  bool robust = true;
  double min_depth_m = 0.05;
};

struct PoseOptimizerResult {
  int inliers = 0;
  int outliers = 0;
  double rms_error_px = 0.0;  // over inliers, whitened
  // Covariance of the left-perturbation tangent [v; ω] at the solution (inliers only).
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();
  bool valid = false;  // false when too few inliers remain to constrain the pose
};

// Refines `cam_from_world` (the left rectified camera) from `observations`, starting at its
// value. `is_outlier` is resized to observations.size() and receives the final classification;
// entries set on entry are ignored (every observation starts as an inlier). Allocates nothing
// once `is_outlier` has the capacity. Safe to call from any thread; touches only its arguments.
PoseOptimizerResult OptimizePose(const StereoIntrinsics& camera,
                                 const std::vector<PoseObservation>& observations,
                                 Rigid3d* cam_from_world, std::vector<uint8_t>* is_outlier,
                                 const PoseOptimizerOptions& options = {});

}  // namespace fathom
