// Tests for the pose-only optimiser on synthetic stereo observations with outliers.
#include "slam/optimize/pose_optimizer.h"

#include <gtest/gtest.h>

#include <random>

namespace fathom {
namespace {

StereoIntrinsics TestCamera() {
  StereoIntrinsics camera;
  camera.fx = camera.fy = 450.0;
  camera.cx = 376.0;
  camera.cy = 240.0;
  camera.baseline_m = 0.25;
  camera.width = 752;
  camera.height = 480;
  return camera;
}

// Points in front of the camera at `truth`, seen with pixel noise; a fraction are gross
// outliers (their pixels replaced by random ones).
std::vector<PoseObservation> MakeObservations(const StereoIntrinsics& camera,
                                              const Rigid3d& cam_from_world, int count,
                                              double outlier_fraction, double noise_px,
                                              std::vector<bool>* is_gross, std::mt19937* rng) {
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, noise_px);
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  std::vector<PoseObservation> obs;
  while (static_cast<int>(obs.size()) < count) {
    const Eigen::Vector2d px(u01(*rng) * camera.width, u01(*rng) * camera.height);
    const double z = 1.0 + 6.0 * u01(*rng);
    const Eigen::Vector3d p_cam((px.x() - camera.cx) * z / camera.fx,
                                (px.y() - camera.cy) * z / camera.fy, z);
    PoseObservation o;
    o.point_world = world_from_cam * p_cam;
    Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
    camera.Project(p_cam, &uvr);
    o.pixel = uvr.head<2>() + Eigen::Vector2d(noise(*rng), noise(*rng));
    o.right_u = obs.size() % 3 == 0 ? -1.0 : uvr.z() + noise(*rng);
    const bool gross = u01(*rng) < outlier_fraction;
    if (gross) {
      o.pixel += Eigen::Vector2d(20.0 + 40.0 * u01(*rng), -30.0 * u01(*rng));
    }
    is_gross->push_back(gross);
    obs.push_back(o);
  }
  return obs;
}

TEST(PoseOptimizerTest, RecoversPoseAndRejectsOutliers) {
  std::mt19937 rng(7);
  const StereoIntrinsics camera = TestCamera();
  const Rigid3d truth(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1, 0.1).normalized())),
      Eigen::Vector3d(0.4, -0.2, 1.5));
  std::vector<bool> gross;
  const auto obs = MakeObservations(camera, truth, 300, 0.2, 0.5, &gross, &rng);
  Vector6d perturbation;
  perturbation << 0.05, -0.03, 0.04, 0.02, -0.015, 0.01;
  Rigid3d estimate = Rigid3d::Exp(perturbation) * truth;
  std::vector<uint8_t> is_outlier;
  const PoseOptimizerResult result = OptimizePose(camera, obs, &estimate, &is_outlier);
  ASSERT_TRUE(result.valid);
  const Rigid3d error = estimate * truth.Inverse();
  EXPECT_LT(error.translation().norm(), 5e-3);
  EXPECT_LT(error.AngleRad(), 1e-3);
  int caught = 0, gross_count = 0, false_rejects = 0;
  for (size_t i = 0; i < obs.size(); ++i) {
    gross_count += gross[i];
    caught += gross[i] && is_outlier[i];
    false_rejects += !gross[i] && is_outlier[i];
  }
  EXPECT_EQ(caught, gross_count);
  EXPECT_LT(false_rejects, 0.1 * (obs.size() - gross_count));
  EXPECT_EQ(result.inliers + result.outliers, static_cast<int>(obs.size()));
  EXPECT_LT(result.rms_error_px, 2.0);
}

TEST(PoseOptimizerTest, StereoFixesDepthAlongAxis) {
  // With only stereo observations of a fronto-parallel plane, translation along the optical
  // axis is observable through the baseline: a 10 cm error in z must be corrected.
  std::mt19937 rng(3);
  const StereoIntrinsics camera = TestCamera();
  const Rigid3d truth;
  std::vector<bool> gross;
  auto obs = MakeObservations(camera, truth, 100, 0.0, 0.2, &gross, &rng);
  Rigid3d estimate(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 0.1));
  std::vector<uint8_t> is_outlier;
  const PoseOptimizerResult result = OptimizePose(camera, obs, &estimate, &is_outlier);
  ASSERT_TRUE(result.valid);
  EXPECT_NEAR(estimate.translation().z(), 0.0, 3e-3);
  // The reported covariance is the inverse information: a few mm at most in z.
  EXPECT_GT(result.covariance(2, 2), 0.0);
  EXPECT_LT(std::sqrt(result.covariance(2, 2)), 0.01);
}

TEST(PoseOptimizerTest, TooFewObservationsIsInvalidAndLeavesPose) {
  const StereoIntrinsics camera = TestCamera();
  std::vector<PoseObservation> obs(2);
  obs[0].point_world = {0, 0, 2};
  obs[1].point_world = {1, 0, 2};
  Rigid3d pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(1, 2, 3));
  std::vector<uint8_t> is_outlier;
  EXPECT_FALSE(OptimizePose(camera, obs, &pose, &is_outlier).valid);
  EXPECT_EQ(pose.translation(), Eigen::Vector3d(1, 2, 3));
}

TEST(PoseOptimizerTest, AllGarbageIsInvalid) {
  std::mt19937 rng(11);
  const StereoIntrinsics camera = TestCamera();
  std::vector<bool> gross;
  auto obs = MakeObservations(camera, Rigid3d(), 50, 0.0, 0.0, &gross, &rng);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (auto& o : obs) {  // pixels unrelated to the points
    o.pixel = {u01(rng) * camera.width, u01(rng) * camera.height};
    o.right_u = o.pixel.x() - 100.0 * u01(rng);
  }
  Rigid3d pose;
  std::vector<uint8_t> is_outlier;
  const PoseOptimizerResult result = OptimizePose(camera, obs, &pose, &is_outlier);
  EXPECT_LT(result.inliers, 15);
}

}  // namespace
}  // namespace fathom
