// Pose-only optimisation: hand-written LM on Eigen, since it runs for every frame.
#include "slam/optimize/pose_optimizer.h"

#include <cmath>

namespace fathom {
namespace {

using Matrix6d = Eigen::Matrix<double, 6, 6>;

// Huber weight for a whitened squared error `e2` with threshold δ² = `delta2`.
double HuberWeight(double e2, double delta2) { return e2 <= delta2 ? 1.0 : std::sqrt(delta2 / e2); }

struct Accumulated {
  Matrix6d h = Matrix6d::Zero();
  Vector6d g = Vector6d::Zero();
  double cost = 0.0;
  int count = 0;
};

// Builds the normal equations of the active observations at `pose`. Jacobian of the camera
// point with respect to the left perturbation Exp(δ)·T: d p_c / d[v; ω] = [I, −[p_c]×].
Accumulated Accumulate(const StereoIntrinsics& camera, const std::vector<PoseObservation>& obs,
                       const std::vector<uint8_t>& is_outlier, const Rigid3d& pose, bool robust,
                       const PoseOptimizerOptions& options, bool build) {
  Accumulated acc;
  const Eigen::Matrix3d rotation = pose.RotationMatrix();
  const Eigen::Vector3d& translation = pose.translation();
  for (size_t i = 0; i < obs.size(); ++i) {
    if (is_outlier[i]) continue;
    const PoseObservation& o = obs[i];
    const Eigen::Vector3d p = rotation * o.point_world + translation;
    if (p.z() < options.min_depth_m) continue;
    Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
    camera.Project(p, &uvr);
    const bool stereo = o.right_u >= 0.0;
    Eigen::Vector3d r(uvr.x() - o.pixel.x(), uvr.y() - o.pixel.y(),
                      stereo ? uvr.z() - o.right_u : 0.0);
    const double e2 = o.information * r.squaredNorm();
    const double delta2 = stereo ? options.chi2_stereo : options.chi2_mono;
    const double w = robust ? HuberWeight(e2, delta2) : 1.0;
    acc.cost += robust && e2 > delta2 ? 2.0 * std::sqrt(delta2 * e2) - delta2 : e2;
    ++acc.count;
    if (!build) continue;
    Eigen::Matrix<double, 3, 6> dp;
    dp.leftCols<3>().setIdentity();
    dp.rightCols<3>() = -Skew(p);
    Eigen::Matrix<double, 3, 6> j = camera.ProjectionJacobian(p) * dp;
    if (!stereo) j.row(2).setZero();
    const double wi = w * o.information;
    acc.h.noalias() += wi * j.transpose() * j;
    acc.g.noalias() += wi * j.transpose() * r;
  }
  return acc;
}

// Runs LM iterations on the current inlier set.
void Iterate(const StereoIntrinsics& camera, const std::vector<PoseObservation>& obs,
             const std::vector<uint8_t>& is_outlier, bool robust,
             const PoseOptimizerOptions& options, Rigid3d* pose) {
  double lambda = 1e-4;
  for (int it = 0; it < options.iterations_per_round; ++it) {
    const Accumulated acc = Accumulate(camera, obs, is_outlier, *pose, robust, options, true);
    if (acc.count < 3) return;
    bool accepted = false;
    for (int attempt = 0; attempt < 6 && !accepted; ++attempt) {
      Matrix6d h = acc.h;
      h.diagonal() += lambda * acc.h.diagonal().cwiseMax(1e-9);
      const Vector6d delta = h.ldlt().solve(-acc.g);
      if (!delta.allFinite()) return;
      const Rigid3d candidate = Rigid3d::Exp(delta) * *pose;
      const double cost =
          Accumulate(camera, obs, is_outlier, candidate, robust, options, false).cost;
      if (cost <= acc.cost) {
        *pose = candidate;
        lambda = std::max(lambda * 0.1, 1e-8);
        accepted = true;
        if (delta.squaredNorm() < 1e-14) return;
      } else {
        lambda *= 10.0;
      }
    }
    if (!accepted) return;
  }
}

}  // namespace

PoseOptimizerResult OptimizePose(const StereoIntrinsics& camera,
                                 const std::vector<PoseObservation>& observations,
                                 Rigid3d* cam_from_world, std::vector<uint8_t>* is_outlier,
                                 const PoseOptimizerOptions& options) {
  PoseOptimizerResult result;
  is_outlier->assign(observations.size(), 0);
  if (observations.size() < 3) return result;
  Rigid3d pose = *cam_from_world;
  for (int round = 0; round < options.rounds; ++round) {
    const bool robust = options.robust && round + 1 < options.rounds;
    Iterate(camera, observations, *is_outlier, robust, options, &pose);
    // Re-classify every observation (an outlier may come back as the pose improves).
    const Eigen::Matrix3d rotation = pose.RotationMatrix();
    int inliers = 0;
    for (size_t i = 0; i < observations.size(); ++i) {
      const PoseObservation& o = observations[i];
      const Eigen::Vector3d p = rotation * o.point_world + pose.translation();
      Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
      bool inlier = false;
      if (camera.Project(p, &uvr, options.min_depth_m)) {
        const bool stereo = o.right_u >= 0.0;
        Eigen::Vector3d r(uvr.x() - o.pixel.x(), uvr.y() - o.pixel.y(),
                          stereo ? uvr.z() - o.right_u : 0.0);
        inlier =
            o.information * r.squaredNorm() <= (stereo ? options.chi2_stereo : options.chi2_mono);
      }
      (*is_outlier)[i] = inlier ? 0 : 1;
      inliers += inlier;
    }
    if (inliers < 3) break;
  }
  const Accumulated acc = Accumulate(camera, observations, *is_outlier, pose, false, options, true);
  result.inliers = acc.count;
  result.outliers = static_cast<int>(observations.size()) - acc.count;
  result.rms_error_px = acc.count > 0 ? std::sqrt(acc.cost / acc.count) : 0.0;
  Eigen::LDLT<Matrix6d> ldlt(acc.h);
  result.valid = acc.count >= 6 && ldlt.info() == Eigen::Success && ldlt.isPositive() &&
                 acc.h.diagonal().minCoeff() > 0.0;
  if (result.valid) {
    result.covariance = ldlt.solve(Matrix6d::Identity());
    *cam_from_world = pose;
  }
  return result;
}

}  // namespace fathom
