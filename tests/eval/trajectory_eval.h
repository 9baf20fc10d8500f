// Trajectory evaluation: TUM I/O, timestamp association, Umeyama alignment, ATE and drift.
#pragma once

#include "slam/base/rigid3.h"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace fathom {

struct StampedPose {
  double t_s = 0.0;
  Rigid3d world_from_cam;
};

// Reads a TUM file ("t tx ty tz qx qy qz qw" per line, '#' comments). On a malformed line
// returns false with `error` naming the file and line.
bool ReadTumTrajectory(const std::string& path, std::vector<StampedPose>* poses,
                       std::string* error);
bool WriteTumTrajectory(const std::string& path, const std::vector<StampedPose>& poses,
                        std::string* error);

// Pairs each estimate with the ground-truth pose closest in time, within `max_dt_s`; the
// outputs are parallel vectors in estimate order.
void AssociateByTime(const std::vector<StampedPose>& ground_truth,
                     const std::vector<StampedPose>& estimate, double max_dt_s,
                     std::vector<StampedPose>* matched_gt, std::vector<StampedPose>* matched_est);

// x_dst ≈ scale·R·x_src + t, least squares (Umeyama 1991). `with_scale` false gives the rigid
// fit (scale 1). Needs at least 3 non-collinear points for a unique rotation.
struct Similarity {
  double scale = 1.0;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const {
    return scale * (rotation * x) + translation;
  }
};
Similarity UmeyamaAlignment(const std::vector<Eigen::Vector3d>& src,
                            const std::vector<Eigen::Vector3d>& dst, bool with_scale);

struct AteResult {
  int matched = 0;
  double path_length_m = 0.0;  // of the ground truth over matched poses
  double rmse_m = 0.0;         // after rigid alignment
  double max_m = 0.0;
  double rmse_percent_of_path = 0.0;
  double sim3_rmse_m = 0.0;          // after similarity alignment
  double scale = 1.0;                // similarity scale (estimate → ground truth)
  double scale_error_percent = 0.0;  // |scale − 1|·100
  // Mean translational drift over segments of `segment_m` path length (KITTI-style), % of
  // the segment length; 0 when the path is shorter than one segment.
  double segment_m = 0.0;
  double drift_percent = 0.0;
  double rotation_drift_deg_per_m = 0.0;
};

// Scores matched, parallel pose lists. `segment_m` ≤ 0 picks a quarter of the path length.
AteResult EvaluateTrajectory(const std::vector<StampedPose>& gt,
                             const std::vector<StampedPose>& est, double segment_m = 0.0);

// The result as one JSON object (for fathom-ate and the benchmark scripts).
std::string AteResultJson(const AteResult& result);

}  // namespace fathom
