// Tests for the ATE tool: alignment, error figures and TUM I/O.
#include "tests/eval/trajectory_eval.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <random>

namespace fathom {
namespace {

// A curved walk of `n` poses, 1 cm apart.
std::vector<StampedPose> Walk(int n) {
  std::vector<StampedPose> poses;
  for (int i = 0; i < n; ++i) {
    StampedPose p;
    p.t_s = 0.05 * i;
    const double a = 0.01 * i;
    p.world_from_cam =
        Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY())),
                Eigen::Vector3d(std::sin(a), 0.1 * std::sin(3 * a), 1 - std::cos(a)));
    poses.push_back(p);
  }
  return poses;
}

// The same trajectory seen in another world frame and scale.
std::vector<StampedPose> Transformed(const std::vector<StampedPose>& poses, const Rigid3d& t,
                                     double scale) {
  std::vector<StampedPose> out = poses;
  for (auto& p : out) {
    const Rigid3d w = t * p.world_from_cam;
    p.world_from_cam = Rigid3d(w.rotation(), scale * w.translation());
  }
  return out;
}

TEST(TrajectoryEvalTest, RigidCopyHasZeroError) {
  const auto gt = Walk(200);
  const Rigid3d other(
      Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d(1, 2, 3).normalized())),
      Eigen::Vector3d(5, -2, 1));
  const AteResult r = EvaluateTrajectory(gt, Transformed(gt, other, 1.0));
  EXPECT_EQ(r.matched, 200);
  EXPECT_LT(r.rmse_m, 1e-9);
  EXPECT_NEAR(r.scale, 1.0, 1e-9);
  EXPECT_LT(r.drift_percent, 1e-6);
  EXPECT_GT(r.path_length_m, 1.9);
}

TEST(TrajectoryEvalTest, ScaleErrorShowsInRigidButNotSimilarity) {
  const auto gt = Walk(200);
  const auto est = Transformed(gt, Rigid3d(), 1.01);  // 1% too long
  const AteResult r = EvaluateTrajectory(gt, est);
  EXPECT_NEAR(r.scale, 1.0 / 1.01, 1e-6);
  EXPECT_NEAR(r.scale_error_percent, 100.0 * (1.0 - 1.0 / 1.01), 1e-4);
  EXPECT_LT(r.sim3_rmse_m, 1e-9);
  EXPECT_GT(r.rmse_m, 1e-3);
  EXPECT_NEAR(r.drift_percent, 1.0, 0.05);  // 1% longer everywhere
}

TEST(TrajectoryEvalTest, NoiseGivesItsRms) {
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 0.001);
  const auto gt = Walk(2000);
  auto est = gt;
  for (auto& p : est) {
    p.world_from_cam = Rigid3d(
        p.world_from_cam.rotation(),
        p.world_from_cam.translation() + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
  }
  const AteResult r = EvaluateTrajectory(gt, est);
  EXPECT_NEAR(r.rmse_m, std::sqrt(3.0) * 0.001, 1e-4);
  EXPECT_NEAR(r.rmse_percent_of_path, 100.0 * r.rmse_m / r.path_length_m, 1e-9);
}

TEST(TrajectoryEvalTest, UmeyamaRecoversSimilarity) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::Vector3d> src, dst;
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.3, -1, 0.2).normalized()).toRotationMatrix();
  for (int i = 0; i < 50; ++i) {
    src.emplace_back(u(rng), u(rng), u(rng));
    dst.push_back(2.5 * rotation * src.back() + Eigen::Vector3d(1, 2, 3));
  }
  const Similarity s = UmeyamaAlignment(src, dst, true);
  EXPECT_NEAR(s.scale, 2.5, 1e-9);
  EXPECT_LT((s.rotation - rotation).norm(), 1e-9);
  EXPECT_LT((s.translation - Eigen::Vector3d(1, 2, 3)).norm(), 1e-9);
  const Similarity rigid = UmeyamaAlignment(src, dst, false);
  EXPECT_EQ(rigid.scale, 1.0);
  EXPECT_LT((rigid.rotation - rotation).norm(), 1e-9);
}

TEST(TrajectoryEvalTest, TumRoundTripAndAssociation) {
  const std::string path = std::string(FATHOM_BINARY_DIR) + "/trajectory_eval_test.tum";
  const auto poses = Walk(20);
  std::string error;
  ASSERT_TRUE(WriteTumTrajectory(path, poses, &error)) << error;
  std::vector<StampedPose> read;
  ASSERT_TRUE(ReadTumTrajectory(path, &read, &error)) << error;
  ASSERT_EQ(read.size(), poses.size());
  EXPECT_NEAR(read[7].t_s, poses[7].t_s, 1e-9);
  EXPECT_LT((read[7].world_from_cam.translation() - poses[7].world_from_cam.translation()).norm(),
            1e-7);
  // Every other estimate, shifted by 0.5 ms, associates with its ground truth.
  std::vector<StampedPose> est;
  for (size_t i = 0; i < poses.size(); i += 2) {
    est.push_back(poses[i]);
    est.back().t_s += 0.0005;
  }
  std::vector<StampedPose> mg, me;
  AssociateByTime(poses, est, 0.001, &mg, &me);
  ASSERT_EQ(mg.size(), 10u);
  EXPECT_NEAR(mg[3].t_s, poses[6].t_s, 1e-12);
  AssociateByTime(poses, est, 0.0001, &mg, &me);
  EXPECT_TRUE(mg.empty());
  std::remove(path.c_str());
}

TEST(TrajectoryEvalTest, MalformedLineNamesFileAndLine) {
  const std::string path = std::string(FATHOM_BINARY_DIR) + "/trajectory_eval_bad.tum";
  {
    std::ofstream out(path);
    out << "# comment\n0.0 0 0 0 0 0 0 1\n0.1 0 0 zero 0 0 0 1\n";
  }
  std::vector<StampedPose> read;
  std::string error;
  EXPECT_FALSE(ReadTumTrajectory(path, &read, &error));
  EXPECT_NE(error.find("trajectory_eval_bad.tum:3"), std::string::npos) << error;
  std::remove(path.c_str());
}

}  // namespace
}  // namespace fathom
