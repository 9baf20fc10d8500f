// Local bundle adjustment on Ceres (quaternion + translation per keyframe, stereo residuals):
// the oracle the hand-written solver is tested against, and its comparison in local_ba_bench.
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
struct ReprojectionModel {
  ReprojectionModel(const StereoIntrinsics& camera, const BaObservation& o)
      : fx(camera.fx),
        fy(camera.fy),
        cx(camera.cx),
        cy(camera.cy),
        bf(camera.Bf()),
        u(o.pixel.x()),
        v(o.pixel.y()),
        u_r(o.right_u),
        sqrt_info(std::sqrt(o.information)) {}

  double fx, fy, cx, cy, bf, u, v, u_r, sqrt_info;
};

template <int kRows>
struct AutoDiffReprojection : ReprojectionModel {
  using ReprojectionModel::ReprojectionModel;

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
};

// The same residual with hand-derived Jacobians with respect to the 7 ambient pose parameters
// (the manifold maps them to the tangent) and the point. For a unit quaternion (w, v):
// R X = X + 2w v×X + 2 v×(v×X), so ∂/∂w = 2 v×X and ∂/∂v = −2w[X]× + 2((v·X)I + v Xᵀ − 2 X vᵀ).
template <int kRows>
class AnalyticReprojection : public ceres::SizedCostFunction<kRows, 7, 3>, ReprojectionModel {
 public:
  using ReprojectionModel::ReprojectionModel;

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const double* pose = parameters[0];
    const Eigen::Map<const Eigen::Vector3d> x(parameters[1]);
    const Eigen::Quaterniond q(pose[3], pose[0], pose[1], pose[2]);
    const Eigen::Matrix3d r = q.toRotationMatrix();
    const Eigen::Vector3d p = r * x + Eigen::Vector3d(pose[4], pose[5], pose[6]);
    const double inv_z = 1.0 / p.z();
    const double pu = fx * p.x() * inv_z + cx;
    residuals[0] = sqrt_info * (pu - u);
    residuals[1] = sqrt_info * (fy * p.y() * inv_z + cy - v);
    if constexpr (kRows == 3) residuals[2] = sqrt_info * (pu - bf * inv_z - u_r);
    if (jacobians == nullptr) return true;
    Eigen::Matrix<double, kRows, 3> j_proj;
    const double inv_z2 = inv_z * inv_z;
    j_proj.row(0) << fx * inv_z, 0.0, -fx * p.x() * inv_z2;
    j_proj.row(1) << 0.0, fy * inv_z, -fy * p.y() * inv_z2;
    if constexpr (kRows == 3) j_proj.row(2) << fx * inv_z, 0.0, (-fx * p.x() + bf) * inv_z2;
    j_proj *= sqrt_info;
    if (jacobians[0] != nullptr) {
      const Eigen::Vector3d vq = q.vec();
      const double w = q.w();
      Eigen::Matrix<double, 3, 7> dp;
      dp.leftCols<3>() = -2.0 * w * Skew(x) + 2.0 * (vq.dot(x) * Eigen::Matrix3d::Identity() +
                                                     vq * x.transpose() - 2.0 * x * vq.transpose());
      dp.col(3) = 2.0 * vq.cross(x);
      dp.rightCols<3>().setIdentity();
      Eigen::Map<Eigen::Matrix<double, kRows, 7, Eigen::RowMajor>> j_pose(jacobians[0]);
      j_pose = j_proj * dp;
    }
    if (jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, kRows, 3, Eigen::RowMajor>> j_point(jacobians[1]);
      j_point = j_proj * r;
    }
    return true;
  }
};

template <int kRows>
ceres::CostFunction* MakeCost(const StereoIntrinsics& camera, const BaObservation& o,
                              bool analytic) {
  if (analytic) return new AnalyticReprojection<kRows>(camera, o);
  return new ceres::AutoDiffCostFunction<AutoDiffReprojection<kRows>, kRows, 7, 3>(
      new AutoDiffReprojection<kRows>(camera, o));
}

ceres::LinearSolverType CeresSolverType(CeresBaOptions::LinearSolver s) {
  switch (s) {
    case CeresBaOptions::LinearSolver::kSparseSchur:
      return ceres::SPARSE_SCHUR;
    case CeresBaOptions::LinearSolver::kIterativeSchur:
      return ceres::ITERATIVE_SCHUR;
    case CeresBaOptions::LinearSolver::kDenseSchur:
      break;
  }
  return ceres::DENSE_SCHUR;
}

using PoseManifold =
    ceres::ProductManifold<ceres::EigenQuaternionManifold, ceres::EuclideanManifold<3>>;

}  // namespace

LocalBaResult SolveLocalBaCeres(const StereoIntrinsics& camera, std::vector<BaKeyframe>* keyframes,
                                std::vector<BaPoint>* points,
                                const std::vector<BaObservation>& observations,
                                std::vector<uint8_t>* is_outlier, const LocalBaOptions& options,
                                const CeresBaOptions& ceres_options) {
  LocalBaResult result;
  is_outlier->assign(observations.size(), 0);
  if (keyframes->empty() || points->empty() || observations.empty()) return result;

  std::vector<std::array<double, 7>> poses(keyframes->size());
  for (size_t k = 0; k < keyframes->size(); ++k) {
    const Rigid3d& pose = (*keyframes)[k].cam_from_world;
    poses[k] = {pose.rotation().x(),   pose.rotation().y(),    pose.rotation().z(),
                pose.rotation().w(),   pose.translation().x(), pose.translation().y(),
                pose.translation().z()};
  }
  const auto export_poses = [&] {
    for (size_t k = 0; k < keyframes->size(); ++k) {
      if ((*keyframes)[k].fixed) continue;
      const std::array<double, 7>& b = poses[k];
      (*keyframes)[k].cam_from_world =
          Rigid3d(Eigen::Quaterniond(b[3], b[0], b[1], b[2]), Eigen::Vector3d(b[4], b[5], b[6]));
    }
  };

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
      double* pose = poses[o.keyframe].data();
      double* point = (*points)[o.point].position_world.data();
      const bool stereo = o.right_u >= 0.0;
      ceres::CostFunction* cost = stereo ? MakeCost<3>(camera, o, ceres_options.analytic_jacobians)
                                         : MakeCost<2>(camera, o, ceres_options.analytic_jacobians);
      ceres::LossFunction* loss = pass > 0 ? nullptr : stereo ? &huber_stereo : &huber_mono;
      problem.AddResidualBlock(cost, loss, pose, point);
      ++residual_blocks;
    }
    if (residual_blocks == 0) break;
    for (size_t k = 0; k < keyframes->size(); ++k) {
      double* pose = poses[k].data();
      if (!problem.HasParameterBlock(pose)) continue;
      problem.SetManifold(pose, &pose_manifold);
      if ((*keyframes)[k].fixed) problem.SetParameterBlockConstant(pose);
    }
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = CeresSolverType(ceres_options.linear_solver);
    solver_options.max_num_iterations =
        pass == 0 ? options.first_pass_iterations : options.second_pass_iterations;
    solver_options.num_threads = 1;
    solver_options.function_tolerance = options.function_tolerance;
    solver_options.logging_type = ceres::SILENT;
    solver_options.minimizer_progress_to_stdout = false;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
    if (pass == 0) result.initial_cost = summary.initial_cost;
    result.final_cost = summary.final_cost;
    result.iterations += static_cast<int>(summary.iterations.size()) - 1;
    result.solved = summary.IsSolutionUsable();
    if (!result.solved) break;
    export_poses();
    ClassifyBaObservations(camera, *keyframes, *points, observations, options, is_outlier);
  }
  result.outliers = 0;
  for (uint8_t o : *is_outlier) result.outliers += o;
  return result;
}

}  // namespace fathom
