// SolveLocalBa: local bundle adjustment of keyframe poses and map points (hand-written
// Levenberg–Marquardt with a Schur complement on Eigen; a Ceres version is the test oracle).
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
  // Iterations count every LM step tried, accepted or not (as Ceres counts them).
  int first_pass_iterations = 4;
  int second_pass_iterations = 6;
  // A pass stops early once an accepted step lowers the cost by less than this fraction.
  double function_tolerance = 1e-5;
  double chi2_mono = 5.991;
  double chi2_stereo = 7.815;
  double min_depth_m = 0.05;
};

// Costs are Ceres' convention, ½ Σ ρ(‖r‖²) over whitened residuals: `initial_cost` with the
// Huber kernel before the first pass, `final_cost` without it over the inliers after the last.
struct LocalBaResult {
  double initial_cost = 0.0;
  double final_cost = 0.0;
  int outliers = 0;    // observations flagged in `is_outlier`
  int iterations = 0;  // LM steps tried over both passes
  bool solved = false;
};

// Refines the non-fixed keyframes and all points in place. `is_outlier` receives, per
// observation, whether it fails the χ² test (or lies behind its camera) at the solution: the
// caller removes those observations from the map. Single-threaded, on the calling thread (the
// local mapping thread), so tracking keeps its core. Poses move by left perturbations
// Exp(δ)·T (δ = [v; ω], Rigid3d's tangent); the reduced camera system is dense (6 per free
// keyframe), the point blocks 3×3, so a window of ten keyframes solves a 60×60 system.
LocalBaResult SolveLocalBa(const StereoIntrinsics& camera, std::vector<BaKeyframe>* keyframes,
                           std::vector<BaPoint>* points,
                           const std::vector<BaObservation>& observations,
                           std::vector<uint8_t>* is_outlier, const LocalBaOptions& options = {});

// The same problem on Ceres (quaternion + translation per keyframe, DENSE_SCHUR by default):
// the oracle of local_ba_test and the comparison of local_ba_bench.
struct CeresBaOptions {
  bool analytic_jacobians = false;  // SizedCostFunction instead of auto-diff
  enum class LinearSolver {
    kDenseSchur,
    kSparseSchur,
    kIterativeSchur
  } linear_solver = LinearSolver::kDenseSchur;
};
LocalBaResult SolveLocalBaCeres(const StereoIntrinsics& camera, std::vector<BaKeyframe>* keyframes,
                                std::vector<BaPoint>* points,
                                const std::vector<BaObservation>& observations,
                                std::vector<uint8_t>* is_outlier,
                                const LocalBaOptions& options = {},
                                const CeresBaOptions& ceres_options = {});

// Shared by both solvers: per observation, whether it fails the χ² test (or lies closer than
// `min_depth_m` to its camera) at the given estimate. Returns the count flagged.
int ClassifyBaObservations(const StereoIntrinsics& camera, const std::vector<BaKeyframe>& keyframes,
                           const std::vector<BaPoint>& points,
                           const std::vector<BaObservation>& observations,
                           const LocalBaOptions& options, std::vector<uint8_t>* is_outlier);

// ½ Σ ‖r‖² over the observations not flagged in `is_outlier` (no kernel): the figure both
// solvers' `final_cost` reports, for comparing them on one problem.
double BaCost(const StereoIntrinsics& camera, const std::vector<BaKeyframe>& keyframes,
              const std::vector<BaPoint>& points, const std::vector<BaObservation>& observations,
              const std::vector<uint8_t>& is_outlier);

}  // namespace fathom
