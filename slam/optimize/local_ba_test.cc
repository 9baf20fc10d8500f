// Tests for local bundle adjustment on a synthetic window with fixed boundary keyframes.
#include "slam/optimize/local_ba.h"

#include "slam/optimize/local_ba_synthetic.h"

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

struct Scene {
  std::vector<Rigid3d> truth_poses;
  std::vector<Eigen::Vector3d> truth_points;
  std::vector<BaKeyframe> keyframes;
  std::vector<BaPoint> points;
  std::vector<BaObservation> observations;
  std::vector<bool> gross;
};

// Six keyframes walking along x past a wall of points 3–5 m away; the first two are fixed.
Scene MakeScene(double outlier_fraction, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.5);
  const StereoIntrinsics camera = TestCamera();
  Scene s;
  for (int k = 0; k < 6; ++k) {
    const Eigen::Vector3d centre(0.15 * k, 0.01 * k, 0.0);
    const Eigen::Quaterniond q(Eigen::AngleAxisd(0.02 * k, Eigen::Vector3d::UnitY()));
    s.truth_poses.push_back(Rigid3d(q, centre).Inverse());  // cam_from_world
  }
  for (int i = 0; i < 300; ++i) {
    s.truth_points.emplace_back(-2.0 + 5.0 * u01(rng), -1.5 + 3.0 * u01(rng), 3.0 + 2.0 * u01(rng));
  }
  std::normal_distribution<double> pose_noise(0.0, 0.02);
  for (int k = 0; k < 6; ++k) {
    BaKeyframe kf;
    kf.fixed = k < 2;
    kf.cam_from_world = s.truth_poses[k];
    if (!kf.fixed) {
      Vector6d d;
      for (int j = 0; j < 6; ++j) d[j] = pose_noise(rng);
      kf.cam_from_world = Rigid3d::Exp(d) * kf.cam_from_world;
    }
    s.keyframes.push_back(kf);
  }
  for (const auto& p : s.truth_points) {
    BaPoint bp;
    bp.position_world = p + Eigen::Vector3d(pose_noise(rng), pose_noise(rng), pose_noise(rng));
    s.points.push_back(bp);
  }
  for (int k = 0; k < 6; ++k) {
    for (int i = 0; i < static_cast<int>(s.truth_points.size()); ++i) {
      Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
      if (!camera.Project(s.truth_poses[k] * s.truth_points[i], &uvr)) continue;
      if (!camera.InImage(uvr.x(), uvr.y())) continue;
      BaObservation o;
      o.keyframe = k;
      o.point = i;
      o.pixel = uvr.head<2>() + Eigen::Vector2d(noise(rng), noise(rng));
      o.right_u = (i + k) % 4 == 0 ? -1.0 : uvr.z() + noise(rng);
      const bool gross = u01(rng) < outlier_fraction;
      if (gross) o.pixel.x() += 25.0 + 20.0 * u01(rng);
      s.gross.push_back(gross);
      s.observations.push_back(o);
    }
  }
  return s;
}

TEST(LocalBaTest, ConvergesWithFixedBoundaryAndFlagsOutliers) {
  Scene s = MakeScene(0.05, 5);
  std::vector<uint8_t> is_outlier;
  const LocalBaResult result =
      SolveLocalBa(TestCamera(), &s.keyframes, &s.points, s.observations, &is_outlier);
  ASSERT_TRUE(result.solved);
  EXPECT_LT(result.final_cost, 0.1 * result.initial_cost);
  // Fixed keyframes did not move; free ones came back within a few millimetres.
  for (int k = 0; k < 2; ++k) {
    EXPECT_LT((s.keyframes[k].cam_from_world * s.truth_poses[k].Inverse()).translation().norm(),
              1e-12);
  }
  for (int k = 2; k < 6; ++k) {
    const Rigid3d error = s.keyframes[k].cam_from_world * s.truth_poses[k].Inverse();
    EXPECT_LT(error.translation().norm(), 0.01) << "keyframe " << k;
    EXPECT_LT(error.AngleRad(), 2e-3) << "keyframe " << k;
  }
  int caught = 0, gross_count = 0, false_rejects = 0;
  for (size_t i = 0; i < s.observations.size(); ++i) {
    gross_count += s.gross[i];
    caught += s.gross[i] && is_outlier[i];
    false_rejects += !s.gross[i] && is_outlier[i];
  }
  EXPECT_GT(gross_count, 10);
  EXPECT_GE(caught, gross_count * 9 / 10);
  EXPECT_LT(false_rejects, static_cast<int>(s.observations.size()) / 20);
  EXPECT_EQ(result.outliers, caught + false_rejects);
}

// The hand-written solver against Ceres (its oracle, auto-diff and analytic Jacobians) on a
// realistic window: the same final cost, the same outliers, truth recovered.
TEST(LocalBaTest, MatchesCeresOnACorridorWindow) {
  SyntheticBaOptions options;
  options.points = 800;
  const SyntheticBaProblem s = MakeSyntheticBaProblem(options);
  std::vector<BaKeyframe> kf_schur = s.keyframes, kf_ceres = s.keyframes, kf_analytic = s.keyframes;
  std::vector<BaPoint> pt_schur = s.points, pt_ceres = s.points, pt_analytic = s.points;
  std::vector<uint8_t> out_schur, out_ceres, out_analytic;
  const LocalBaResult schur =
      SolveLocalBa(s.camera, &kf_schur, &pt_schur, s.observations, &out_schur);
  const LocalBaResult ceres =
      SolveLocalBaCeres(s.camera, &kf_ceres, &pt_ceres, s.observations, &out_ceres);
  CeresBaOptions analytic_options;
  analytic_options.analytic_jacobians = true;
  const LocalBaResult analytic = SolveLocalBaCeres(
      s.camera, &kf_analytic, &pt_analytic, s.observations, &out_analytic, {}, analytic_options);
  ASSERT_TRUE(schur.solved && ceres.solved && analytic.solved);
  EXPECT_NEAR(schur.initial_cost, ceres.initial_cost, 1e-9 * ceres.initial_cost);
  const double cost_schur = BaCost(s.camera, kf_schur, pt_schur, s.observations, out_schur);
  const double cost_ceres = BaCost(s.camera, kf_ceres, pt_ceres, s.observations, out_ceres);
  const double cost_analytic =
      BaCost(s.camera, kf_analytic, pt_analytic, s.observations, out_analytic);
  EXPECT_LT(cost_schur, 1.001 * cost_ceres);
  EXPECT_NEAR(cost_analytic, cost_ceres, 1e-3 * cost_ceres);
  EXPECT_LT(cost_ceres, 0.1 * ceres.initial_cost);
  int differ = 0, caught = 0, gross = 0;
  for (size_t i = 0; i < s.observations.size(); ++i) {
    differ += out_schur[i] != out_ceres[i];
    gross += s.gross[i];
    caught += s.gross[i] && out_schur[i];
  }
  EXPECT_LE(differ, 3);
  EXPECT_GE(caught, gross * 95 / 100);
  // Both reach the same optimum; truth is as near as the noise allows.
  for (int k = options.fixed_keyframes; k < static_cast<int>(s.keyframes.size()); ++k) {
    const Rigid3d apart = kf_schur[k].cam_from_world * kf_ceres[k].cam_from_world.Inverse();
    EXPECT_LT(apart.translation().norm(), 1e-3) << "keyframe " << k;
    EXPECT_LT(apart.AngleRad(), 1e-4) << "keyframe " << k;
    const Rigid3d error = kf_schur[k].cam_from_world * s.truth_poses[k].Inverse();
    EXPECT_LT(error.translation().norm(), 0.02) << "keyframe " << k;
    EXPECT_LT(error.AngleRad(), 5e-3) << "keyframe " << k;
  }
}

TEST(LocalBaTest, EmptyProblemIsNotSolved) {
  std::vector<BaKeyframe> keyframes;
  std::vector<BaPoint> points;
  std::vector<uint8_t> is_outlier;
  EXPECT_FALSE(SolveLocalBa(TestCamera(), &keyframes, &points, {}, &is_outlier).solved);
}

}  // namespace
}  // namespace fathom
