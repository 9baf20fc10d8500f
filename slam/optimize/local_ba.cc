// Local bundle adjustment: Levenberg–Marquardt on Eigen, the points eliminated by a Schur
// complement (3×3 blocks) into a dense reduced system over the free keyframes (6×6 blocks).
#include "slam/optimize/local_ba.h"

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>

namespace fathom {
namespace {

using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Matrix63d = Eigen::Matrix<double, 6, 3>;

// Huber ρ(s) on a squared whitened error and its derivative ρ'(s) (the IRLS weight).
double Huber(double e2, double delta2) {
  return e2 <= delta2 ? e2 : 2.0 * std::sqrt(delta2 * e2) - delta2;
}
double HuberWeight(double e2, double delta2) { return e2 <= delta2 ? 1.0 : std::sqrt(delta2 / e2); }

// Whitened residual (u, v[, u_r]) of `o` at camera point `p`; the third row is zero for a
// monocular observation.
Eigen::Vector3d Residual(const StereoIntrinsics& camera, const BaObservation& o,
                         const Eigen::Vector3d& p, double sqrt_info) {
  const double inv_z = 1.0 / p.z();
  const double u = camera.fx * p.x() * inv_z + camera.cx;
  const double v = camera.fy * p.y() * inv_z + camera.cy;
  return sqrt_info * Eigen::Vector3d(u - o.pixel.x(), v - o.pixel.y(),
                                     o.right_u >= 0.0 ? u - camera.Bf() * inv_z - o.right_u : 0.0);
}

// The problem's state and its normal equations, sized once per call and reused by every
// iteration of both passes.
class SchurProblem {
 public:
  SchurProblem(const StereoIntrinsics& camera, const std::vector<BaKeyframe>& keyframes,
               const std::vector<BaPoint>& points, const std::vector<BaObservation>& observations,
               const LocalBaOptions& options)
      : camera_(camera), options_(options), observations_(observations) {
    free_index_.assign(keyframes.size(), -1);
    for (size_t k = 0; k < keyframes.size(); ++k) {
      poses_.push_back(keyframes[k].cam_from_world);
      if (!keyframes[k].fixed) free_index_[k] = num_free_++;
    }
    positions_.reserve(points.size());
    for (const BaPoint& p : points) positions_.push_back(p.position_world);
    // Observations grouped by point (counting sort), for the per-point elimination.
    point_begin_.assign(points.size() + 1, 0);
    for (const BaObservation& o : observations) ++point_begin_[o.point + 1];
    for (size_t i = 1; i < point_begin_.size(); ++i) point_begin_[i] += point_begin_[i - 1];
    by_point_.resize(observations.size());
    std::vector<int> fill(point_begin_.begin(), point_begin_.end() - 1);
    for (size_t i = 0; i < observations.size(); ++i) {
      by_point_[fill[observations[i].point]++] = static_cast<int>(i);
    }
    sqrt_info_.resize(observations.size());
    for (size_t i = 0; i < observations.size(); ++i) {
      sqrt_info_[i] = std::sqrt(observations[i].information);
    }
    u_.resize(num_free_);
    gp_.resize(num_free_);
    v_.resize(points.size());
    gl_.resize(points.size());
    v_inv_.resize(points.size());
    w_.resize(observations.size());
    dl_.resize(points.size());
    s_.resize(6 * num_free_, 6 * num_free_);
    b_.resize(6 * num_free_);
  }

  // Runs one pass of at most `max_iterations` LM steps on the observations not flagged in
  // `is_outlier`, robust or not. Returns false when no observation is active.
  bool Pass(const std::vector<uint8_t>& is_outlier, bool robust, int max_iterations,
            double* initial_cost, double* final_cost, int* iterations) {
    active_ = &is_outlier;
    robust_ = robust;
    bool any = false;
    for (uint8_t o : is_outlier) any |= o == 0;
    if (!any) return false;
    double cost = Linearize();
    *initial_cost = cost;
    double lambda = 1e-4, nu = 2.0;
    std::vector<Rigid3d> saved_poses;
    std::vector<Eigen::Vector3d> saved_positions;
    for (int it = 0; it < max_iterations; ++it) {
      ++*iterations;
      double predicted = 0.0;
      if (!Step(lambda, &predicted)) {
        lambda *= nu;
        nu *= 2.0;
        continue;
      }
      saved_poses = poses_;
      saved_positions = positions_;
      Apply();
      const double new_cost = Cost();
      if (std::isfinite(new_cost) && new_cost < cost && predicted > 0.0) {
        const double rho = (cost - new_cost) / predicted;
        lambda *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho - 1.0, 3));
        nu = 2.0;
        const bool converged = cost - new_cost < options_.function_tolerance * cost;
        // The last step needs no linearisation: the cost at the new state is new_cost.
        if (converged || it + 1 == max_iterations) {
          cost = new_cost;
          break;
        }
        cost = Linearize();
      } else {
        poses_.swap(saved_poses);
        positions_.swap(saved_positions);
        lambda *= nu;
        nu *= 2.0;
      }
    }
    *final_cost = cost;
    return std::isfinite(cost);
  }

  void Export(std::vector<BaKeyframe>* keyframes, std::vector<BaPoint>* points) const {
    for (size_t k = 0; k < keyframes->size(); ++k) {
      if (free_index_[k] >= 0) (*keyframes)[k].cam_from_world = poses_[k];
    }
    for (size_t i = 0; i < points->size(); ++i) (*points)[i].position_world = positions_[i];
  }

 private:
  double Delta2(const BaObservation& o) const {
    return o.right_u >= 0.0 ? options_.chi2_stereo : options_.chi2_mono;
  }

  // An observation closer than min_depth to its camera adds the cost of a χ² outlier and no
  // gradient, so that a step pushing a point behind a camera is not rewarded.
  double ObservationCost(double e2, double delta2) const {
    return 0.5 * (robust_ ? Huber(e2, delta2) : e2);
  }

  double Cost() {
    Rotations();
    double cost = 0.0;
    for (size_t i = 0; i < observations_.size(); ++i) {
      if ((*active_)[i]) continue;
      const BaObservation& o = observations_[i];
      const Eigen::Vector3d p =
          rotations_[o.keyframe] * positions_[o.point] + poses_[o.keyframe].translation();
      if (p.z() <= options_.min_depth_m) {
        cost += 0.5 * Delta2(o);
        continue;
      }
      cost += ObservationCost(Residual(camera_, o, p, sqrt_info_[i]).squaredNorm(), Delta2(o));
    }
    return cost;
  }

  // Builds U, g_p per free keyframe, V, g_l per point and W per observation at the current
  // state; returns the cost there.
  double Linearize() {
    Rotations();
    for (int f = 0; f < num_free_; ++f) {
      u_[f].setZero();
      gp_[f].setZero();
    }
    double cost = 0.0;
    for (size_t l = 0; l < positions_.size(); ++l) {
      Eigen::Matrix3d v = Eigen::Matrix3d::Zero();
      Eigen::Vector3d gl = Eigen::Vector3d::Zero();
      for (int k = point_begin_[l]; k < point_begin_[l + 1]; ++k) {
        const int i = by_point_[k];
        if ((*active_)[i]) continue;
        const BaObservation& o = observations_[i];
        const Eigen::Matrix3d& r_kf = rotations_[o.keyframe];
        const Eigen::Vector3d p = r_kf * positions_[l] + poses_[o.keyframe].translation();
        if (p.z() <= options_.min_depth_m) {
          cost += 0.5 * Delta2(o);
          w_[i].setZero();
          continue;
        }
        const Eigen::Vector3d r = Residual(camera_, o, p, sqrt_info_[i]);
        const double e2 = r.squaredNorm();
        const double delta2 = Delta2(o);
        cost += ObservationCost(e2, delta2);
        const double w = robust_ ? HuberWeight(e2, delta2) : 1.0;
        Eigen::Matrix3d j_proj = sqrt_info_[i] * camera_.ProjectionJacobian(p);
        if (o.right_u < 0.0) j_proj.row(2).setZero();
        const Eigen::Matrix3d j_point = j_proj * r_kf;
        const Eigen::Matrix3d wj_point_t = w * j_point.transpose();
        v.noalias() += wj_point_t * j_point;
        gl.noalias() += wj_point_t * r;
        const int f = free_index_[o.keyframe];
        if (f < 0) continue;
        // d p / d[v; ω] of the left perturbation Exp(δ)·T: [I, −[p]×].
        Eigen::Matrix<double, 3, 6> j_pose;
        j_pose.leftCols<3>() = j_proj;
        j_pose.rightCols<3>().noalias() = -j_proj * Skew(p);
        const Eigen::Matrix<double, 6, 3> wj_pose_t = w * j_pose.transpose();
        u_[f].noalias() += wj_pose_t * j_pose;
        gp_[f].noalias() += wj_pose_t * r;
        w_[i].noalias() = wj_pose_t * j_point;
      }
      v_[l] = v;
      gl_[l] = gl;
    }
    return cost;
  }

  // Solves the damped normal equations (H + λ·diag H) δ = −g by eliminating the points;
  // leaves the step in dp_, dl_ and the model's predicted cost decrease in `predicted`.
  bool Step(double lambda, double* predicted) {
    s_.setZero();
    for (int f = 0; f < num_free_; ++f) {
      s_.block<6, 6>(6 * f, 6 * f) = u_[f];
      s_.diagonal().segment<6>(6 * f) *= 1.0 + lambda;
      b_.segment<6>(6 * f) = -gp_[f];
    }
    for (size_t l = 0; l < positions_.size(); ++l) {
      Eigen::Matrix3d v = v_[l];
      if (v.diagonal().maxCoeff() <= 0.0) {  // no active observation
        v_inv_[l].setZero();
        continue;
      }
      v.diagonal() = v.diagonal() * (1.0 + lambda) + Eigen::Vector3d::Constant(1e-12);
      v_inv_[l] = v.inverse();
      if (num_free_ == 0) continue;
      // Y_i = W_i V⁻¹ for the free observations; S −= Y_i W_jᵀ, b += Y_i g_l.
      ys_.clear();
      for (int k = point_begin_[l]; k < point_begin_[l + 1]; ++k) {
        const int i = by_point_[k];
        if ((*active_)[i]) continue;
        const int f = free_index_[observations_[i].keyframe];
        if (f < 0) continue;
        ys_.push_back({f, i, w_[i] * v_inv_[l]});
        b_.segment<6>(6 * f).noalias() += ys_.back().y * gl_[l];
      }
      for (size_t a = 0; a < ys_.size(); ++a) {
        for (size_t c = a; c < ys_.size(); ++c) {
          const FreeObservation& lo = ys_[a].f <= ys_[c].f ? ys_[a] : ys_[c];
          const FreeObservation& hi = ys_[a].f <= ys_[c].f ? ys_[c] : ys_[a];
          s_.block<6, 6>(6 * lo.f, 6 * hi.f).noalias() -= lo.y * w_[hi.i].transpose();
        }
      }
    }
    if (num_free_ > 0) {
      ldlt_.compute(s_);
      if (ldlt_.info() != Eigen::Success) return false;
      dp_ = ldlt_.solve(b_);
      if (!dp_.allFinite()) return false;
    }
    double model = 0.0;
    for (int f = 0; f < num_free_; ++f) {
      const Vector6d d = dp_.segment<6>(6 * f);
      model += lambda * d.dot(u_[f].diagonal().cwiseProduct(d)) - gp_[f].dot(d);
    }
    for (size_t l = 0; l < positions_.size(); ++l) {
      Eigen::Vector3d rhs = -gl_[l];
      for (int k = point_begin_[l]; k < point_begin_[l + 1]; ++k) {
        const int i = by_point_[k];
        if ((*active_)[i]) continue;
        const int f = free_index_[observations_[i].keyframe];
        if (f >= 0) rhs.noalias() -= w_[i].transpose() * dp_.segment<6>(6 * f);
      }
      dl_[l] = v_inv_[l] * rhs;
      model += lambda * dl_[l].dot(v_[l].diagonal().cwiseProduct(dl_[l])) - gl_[l].dot(dl_[l]);
      if (!dl_[l].allFinite()) return false;
    }
    *predicted = 0.5 * model;
    return true;
  }

  void Apply() {
    for (size_t k = 0; k < poses_.size(); ++k) {
      const int f = free_index_[k];
      if (f >= 0) poses_[k] = Rigid3d::Exp(dp_.segment<6>(6 * f)) * poses_[k];
    }
    for (size_t l = 0; l < positions_.size(); ++l) positions_[l] += dl_[l];
  }

  void Rotations() {
    rotations_.resize(poses_.size());
    for (size_t k = 0; k < poses_.size(); ++k) rotations_[k] = poses_[k].RotationMatrix();
  }

  struct FreeObservation {
    int f;  // free keyframe index
    int i;  // observation index
    Matrix63d y;
  };

  const StereoIntrinsics& camera_;
  const LocalBaOptions& options_;
  const std::vector<BaObservation>& observations_;
  const std::vector<uint8_t>* active_ = nullptr;  // is_outlier: nonzero = inactive
  bool robust_ = true;

  std::vector<Rigid3d> poses_;
  std::vector<Eigen::Matrix3d> rotations_;
  std::vector<Eigen::Vector3d> positions_;
  std::vector<int> free_index_;  // per keyframe, −1 when fixed
  int num_free_ = 0;
  std::vector<int> point_begin_, by_point_;
  std::vector<double> sqrt_info_;

  std::vector<Matrix6d> u_;
  std::vector<Vector6d> gp_;
  std::vector<Eigen::Matrix3d> v_, v_inv_;
  std::vector<Eigen::Vector3d> gl_, dl_;
  std::vector<Matrix63d> w_;
  std::vector<FreeObservation> ys_;
  Eigen::MatrixXd s_;
  Eigen::VectorXd b_, dp_;
  Eigen::LDLT<Eigen::MatrixXd, Eigen::Upper> ldlt_;
};

}  // namespace

int ClassifyBaObservations(const StereoIntrinsics& camera, const std::vector<BaKeyframe>& keyframes,
                           const std::vector<BaPoint>& points,
                           const std::vector<BaObservation>& observations,
                           const LocalBaOptions& options, std::vector<uint8_t>* is_outlier) {
  int flagged = 0;
  for (size_t i = 0; i < observations.size(); ++i) {
    const BaObservation& o = observations[i];
    const Eigen::Vector3d p = keyframes[o.keyframe].cam_from_world * points[o.point].position_world;
    Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
    bool outlier = true;
    if (camera.Project(p, &uvr, options.min_depth_m)) {
      const bool stereo = o.right_u >= 0.0;
      const Eigen::Vector3d r(uvr.x() - o.pixel.x(), uvr.y() - o.pixel.y(),
                              stereo ? uvr.z() - o.right_u : 0.0);
      outlier =
          o.information * r.squaredNorm() > (stereo ? options.chi2_stereo : options.chi2_mono);
    }
    (*is_outlier)[i] = outlier;
    flagged += outlier;
  }
  return flagged;
}

double BaCost(const StereoIntrinsics& camera, const std::vector<BaKeyframe>& keyframes,
              const std::vector<BaPoint>& points, const std::vector<BaObservation>& observations,
              const std::vector<uint8_t>& is_outlier) {
  double cost = 0.0;
  for (size_t i = 0; i < observations.size(); ++i) {
    if (is_outlier[i]) continue;
    const BaObservation& o = observations[i];
    const Eigen::Vector3d p = keyframes[o.keyframe].cam_from_world * points[o.point].position_world;
    cost += 0.5 * Residual(camera, o, p, std::sqrt(o.information)).squaredNorm();
  }
  return cost;
}

LocalBaResult SolveLocalBa(const StereoIntrinsics& camera, std::vector<BaKeyframe>* keyframes,
                           std::vector<BaPoint>* points,
                           const std::vector<BaObservation>& observations,
                           std::vector<uint8_t>* is_outlier, const LocalBaOptions& options) {
  LocalBaResult result;
  is_outlier->assign(observations.size(), 0);
  if (keyframes->empty() || points->empty() || observations.empty()) return result;
  SchurProblem problem(camera, *keyframes, *points, observations, options);
  const int iterations[2] = {options.first_pass_iterations, options.second_pass_iterations};
  for (int pass = 0; pass < 2; ++pass) {
    double initial = 0.0, final = 0.0;
    if (!problem.Pass(*is_outlier, pass == 0, iterations[pass], &initial, &final,
                      &result.iterations)) {
      break;
    }
    if (pass == 0) result.initial_cost = initial;
    result.final_cost = final;
    result.solved = true;
    problem.Export(keyframes, points);
    ClassifyBaObservations(camera, *keyframes, *points, observations, options, is_outlier);
  }
  result.outliers = 0;
  for (uint8_t o : *is_outlier) result.outliers += o;
  return result;
}

}  // namespace fathom
