#include "slam/base/rigid3.h"

#include <gtest/gtest.h>

#include <random>

namespace fathom {
namespace {

Rigid3d RandomPose(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Vector6d xi;
  for (int i = 0; i < 6; ++i) xi[i] = n(rng);
  return Rigid3d::Exp(xi);
}

TEST(Rigid3dTest, ComposeAndInverseActOnPoints) {
  std::mt19937 rng(1);
  for (int i = 0; i < 50; ++i) {
    const Rigid3d b_from_a = RandomPose(rng);
    const Rigid3d c_from_b = RandomPose(rng);
    const Eigen::Vector3d x_a(0.3, -1.2, 2.5);
    EXPECT_LT(((c_from_b * b_from_a) * x_a - c_from_b * (b_from_a * x_a)).norm(), 1e-12);
    EXPECT_LT((b_from_a.Inverse() * (b_from_a * x_a) - x_a).norm(), 1e-12);
  }
}

TEST(Rigid3dTest, ExpLogRoundTrip) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  for (int i = 0; i < 100; ++i) {
    Vector6d xi;
    for (int k = 0; k < 6; ++k) xi[k] = u(rng);
    if (xi.tail<3>().norm() > 3.0) continue;  // stay inside the principal branch
    EXPECT_LT((Rigid3d::Exp(xi).Log() - xi).norm(), 1e-9) << xi.transpose();
  }
  // Near identity.
  Vector6d tiny;
  tiny << 1e-9, -2e-9, 3e-9, 1e-9, 1e-9, -1e-9;
  EXPECT_LT((Rigid3d::Exp(tiny).Log() - tiny).norm(), 1e-15);
}

TEST(Rigid3dTest, ExpMatchesNumericalDerivativeOfMatrixExponential) {
  // For small ξ the exponential is I + ξ^ to first order.
  Vector6d xi;
  xi << 1e-5, 2e-5, -3e-5, 4e-5, -1e-5, 2e-5;
  const Eigen::Matrix4d t = Rigid3d::Exp(xi).Matrix();
  Eigen::Matrix4d expected = Eigen::Matrix4d::Identity();
  expected.topLeftCorner<3, 3>() += Skew(xi.tail<3>());
  expected.topRightCorner<3, 1>() += xi.head<3>();
  EXPECT_LT((t - expected).norm(), 1e-8);
}

TEST(Rigid3dTest, TumOrderIsTranslationThenXyzw) {
  const Rigid3d pose(Eigen::Quaterniond(Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ())),
                     Eigen::Vector3d(1, 2, 3));
  const auto tum = pose.ToTum();
  EXPECT_DOUBLE_EQ(tum[0], 1.0);
  EXPECT_DOUBLE_EQ(tum[2], 3.0);
  EXPECT_NEAR(tum[5], std::sin(0.25), 1e-12);  // qz
  EXPECT_NEAR(tum[6], std::cos(0.25), 1e-12);  // qw last
  const Rigid3d back = Rigid3d::FromTum(tum);
  EXPECT_LT((back.Matrix() - pose.Matrix()).norm(), 1e-12);
  EXPECT_NEAR(pose.AngleRad(), 0.5, 1e-12);
}

TEST(Rigid3dTest, MatrixRoundTrip) {
  std::mt19937 rng(3);
  const Rigid3d pose = RandomPose(rng);
  EXPECT_LT((Rigid3d::FromMatrix(pose.Matrix()).Matrix() - pose.Matrix()).norm(), 1e-12);
}

}  // namespace
}  // namespace fathom
