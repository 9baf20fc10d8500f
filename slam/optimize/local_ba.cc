// Local bundle adjustment on Ceres: quaternion + translation per keyframe, stereo residuals.
#include "slam/optimize/local_ba.h"

#include <ceres/ceres.h>
#include <ceres/product_manifold.h>
#include <ceres/rotation.h>

#include <array>
#include <cmath>
#include <memory>

namespace fathom {
namespace {

// Whitened stereo (u, v, u_r) or mono (u, v) residual of a point in a keyframe.
template <int kRows>
struct ReprojectionCost {
  ReprojectionCost(const StereoIntrinsics& camera, const BaObservation& o)
      : fx(camera.fx),
        fy(camera.fy),
        cx(camera.cx),
        cy(camera.cy),
        bf(camera.Bf()),
        u(o.pixel.x()),
        v(o.pixel.y()),
        u_r(o.right_u),
        sqrt_info(std::sqrt(o.information)) {}

  // `pose` is one block: Eigen's quaternion x y z w, then the translation.
  template <typename T>
  bool operator()(const T* pose, const T* point, T* residual) const {
    const T* t = pose + 4;
    // Ceres' QuaternionRotatePoint wants w first.
    const T q_wxyz[4] = {pose[3], pose[0], pose[1], pose[2]};
    T p[3];
    ceres::UnitQuaternionRotatePoint(q_wxyz, point, p);
    p[0] += t[0];
    p[1] += t[1];
    p[2] += t[2];
    const T inv_z = T(1.0) / p[2];
    const T pu = fx * p[0] * inv_z + cx;
    residual[0] = sqrt_info * (pu - u);
    residual[1] = sqrt_info * (fy * p[1] * inv_z + cy - v);
    if constexpr (kRows == 3) residual[2] = sqrt_info * (pu - bf * inv_z - u_r);
    return true;
  }

  double fx, fy, cx, cy, bf, u, v, u_r, sqrt_info;
};

struct Block {
  std::array<double, 7> pose;  // quaternion x y z w, translation
  const double* q() const { return pose.data(); }
  const double* t() const { return pose.data() + 4; }
};

using PoseManifold =
    ceres::ProductManifold<ceres::EigenQuaternionManifold, ceres::EuclideanManifold<3>>;

void Classify(const StereoIntrinsics& camera, const std::vector<Block>& poses,
              const std::vector<BaPoint>& points, const std::vector<BaObservation>& observations,
              const LocalBaOptions& options, std::vector<uint8_t>* is_outlier) {
  for (size_t i = 0; i < observations.size(); ++i) {
    const BaObservation& o = observations[i];
    const Block& b = poses[o.keyframe];
    const Eigen::Quaterniond q(b.q()[3], b.q()[0], b.q()[1], b.q()[2]);
    const Eigen::Vector3d p =
        q * points[o.point].position_world + Eigen::Vector3d(b.t()[0], b.t()[1], b.t()[2]);
    Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
    if (!camera.Project(p, &uvr, options.min_depth_m)) {
      (*is_outlier)[i] = 1;
      continue;
    }
    const bool stereo = o.right_u >= 0.0;
    const Eigen::Vector3d r(uvr.x() - o.pixel.x(), uvr.y() - o.pixel.y(),
                            stereo ? uvr.z() - o.right_u : 0.0);
    (*is_outlier)[i] =
        o.information * r.squaredNorm() > (stereo ? options.chi2_stereo : options.chi2_mono);
  }
}

}  // namespace

LocalBaResult SolveLocalBa(const StereoIntrinsics& camera, std::vector<BaKeyframe>* keyframes,
                           std::vector<BaPoint>* points,
                           const std::vector<BaObservation>& observations,
                           std::vector<uint8_t>* is_outlier, const LocalBaOptions& options) {
  LocalBaResult result;
  is_outlier->assign(observations.size(), 0);
  if (keyframes->empty() || points->empty() || observations.empty()) return result;

  std::vector<Block> poses(keyframes->size());
  for (size_t k = 0; k < keyframes->size(); ++k) {
    const Rigid3d& pose = (*keyframes)[k].cam_from_world;
    poses[k].pose = {pose.rotation().x(),   pose.rotation().y(),    pose.rotation().z(),
                     pose.rotation().w(),   pose.translation().x(), pose.translation().y(),
                     pose.translation().z()};
  }

  for (int pass = 0; pass < 2; ++pass) {
    ceres::Problem::Options problem_options;
    problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(problem_options);
    PoseManifold pose_manifold;
    ceres::HuberLoss huber_mono(std::sqrt(options.chi2_mono));
    ceres::HuberLoss huber_stereo(std::sqrt(options.chi2_stereo));
    int residual_blocks = 0;
    for (size_t i = 0; i < observations.size(); ++i) {
      if ((*is_outlier)[i]) continue;
      const BaObservation& o = observations[i];
      Block& b = poses[o.keyframe];
      double* point = (*points)[o.point].position_world.data();
      if (o.right_u >= 0.0) {
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<ReprojectionCost<3>, 3, 7, 3>(
                                     new ReprojectionCost<3>(camera, o)),
                                 pass == 0 ? &huber_stereo : nullptr, b.pose.data(), point);
      } else {
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<ReprojectionCost<2>, 2, 7, 3>(
                                     new ReprojectionCost<2>(camera, o)),
                                 pass == 0 ? &huber_mono : nullptr, b.pose.data(), point);
      }
      ++residual_blocks;
    }
    if (residual_blocks == 0) break;
    bool any_free = false;
    for (size_t k = 0; k < keyframes->size(); ++k) {
      double* pose = poses[k].pose.data();
      if (!problem.HasParameterBlock(pose)) continue;
      problem.SetManifold(pose, &pose_manifold);
      if ((*keyframes)[k].fixed) {
        problem.SetParameterBlockConstant(pose);
      } else {
        any_free = true;
      }
    }
    (void)any_free;
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::DENSE_SCHUR;
    solver_options.max_num_iterations =
        pass == 0 ? options.first_pass_iterations : options.second_pass_iterations;
    solver_options.num_threads = 1;
    solver_options.function_tolerance = 1e-5;
    solver_options.logging_type = ceres::SILENT;
    solver_options.minimizer_progress_to_stdout = false;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
    if (pass == 0) result.initial_cost = summary.initial_cost;
    result.final_cost = summary.final_cost;
    result.solved = summary.IsSolutionUsable();
    if (!result.solved) break;
    Classify(camera, poses, *points, observations, options, is_outlier);
  }

  if (result.solved) {
    for (size_t k = 0; k < keyframes->size(); ++k) {
      if ((*keyframes)[k].fixed) continue;
      const Block& b = poses[k];
      (*keyframes)[k].cam_from_world =
          Rigid3d(Eigen::Quaterniond(b.q()[3], b.q()[0], b.q()[1], b.q()[2]),
                  Eigen::Vector3d(b.t()[0], b.t()[1], b.t()[2]));
    }
  }
  result.outliers = 0;
  for (uint8_t o : *is_outlier) result.outliers += o;
  return result;
}

}  // namespace fathom
