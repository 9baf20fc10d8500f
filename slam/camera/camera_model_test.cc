#include "slam/camera/camera_model.h"

#include "slam/camera/rig.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace fathom {
namespace {

CameraModel Radtan() {
  CameraModel m = CameraModel::Pinhole(1280, 1024, 833.0, 835.0, 642.0, 509.0);
  m.distortion = {-0.28, 0.07, 0.0002, 0.00002, 0.0};
  return m;
}

CameraModel Kb4() {
  CameraModel m = CameraModel::Pinhole(1280, 1024, 385.0, 385.0, 640.0, 512.0);
  m.type = CameraModelType::kFisheyeKb4;
  m.distortion = {0.01, -0.006, 0.0008, -0.0002, 0.0};
  return m;
}

void ExpectJacobianMatchesNumerical(const CameraModel& model, const Eigen::Vector3d& p) {
  Eigen::Vector2d uv;
  Eigen::Matrix<double, 2, 3> j;
  ASSERT_TRUE(model.Project(p, &uv, &j));
  for (int k = 0; k < 3; ++k) {
    const double h = 1e-6;
    Eigen::Vector3d dp = Eigen::Vector3d::Zero();
    dp[k] = h;
    Eigen::Vector2d plus, minus;
    ASSERT_TRUE(model.Project(p + dp, &plus));
    ASSERT_TRUE(model.Project(p - dp, &minus));
    const Eigen::Vector2d numerical = (plus - minus) / (2 * h);
    EXPECT_LT((numerical - j.col(k)).norm(), 1e-4 * (1.0 + numerical.norm()))
        << "column " << k << " at " << p.transpose();
  }
}

TEST(CameraModelTest, UndistortedPinholeProjects) {
  const CameraModel m = CameraModel::Pinhole(640, 480, 500, 500, 320, 240);
  Eigen::Vector2d uv;
  ASSERT_TRUE(m.Project({0.2, -0.1, 2.0}, &uv));
  EXPECT_NEAR(uv.x(), 370.0, 1e-12);
  EXPECT_NEAR(uv.y(), 215.0, 1e-12);
  EXPECT_FALSE(m.Project({0.0, 0.0, -1.0}, &uv));
  EXPECT_FALSE(m.HasDistortion());
  // Pixel edges at -0.5 and 639.5 with the principal point at 320.
  EXPECT_NEAR(m.HorizontalFovRad(), std::atan(320.5 / 500.0) + std::atan(319.5 / 500.0), 1e-9);
}

TEST(CameraModelTest, RadtanRoundTripAndJacobian) {
  const CameraModel m = Radtan();
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector2d pixel(u(rng) * 1279, u(rng) * 1023);
    Eigen::Vector3d bearing;
    ASSERT_TRUE(m.Unproject(pixel, &bearing)) << pixel.transpose();
    EXPECT_NEAR(bearing.norm(), 1.0, 1e-12);
    Eigen::Vector2d back;
    ASSERT_TRUE(m.Project(3.0 * bearing, &back));
    EXPECT_LT((back - pixel).norm(), 1e-6);
    ExpectJacobianMatchesNumerical(m, 2.5 * bearing);
  }
}

TEST(CameraModelTest, Kb4RoundTripAndJacobianUpTo90Degrees) {
  const CameraModel m = Kb4();
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> angle(0.0, 1.55), azimuth(-M_PI, M_PI);
  for (int i = 0; i < 200; ++i) {
    const double theta = angle(rng), phi = azimuth(rng);
    const Eigen::Vector3d ray(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                              std::cos(theta));
    Eigen::Vector2d uv;
    ASSERT_TRUE(m.Project(4.0 * ray, &uv));
    Eigen::Vector3d bearing;
    ASSERT_TRUE(m.Unproject(uv, &bearing));
    EXPECT_LT((bearing - ray).norm(), 1e-9);
    ExpectJacobianMatchesNumerical(m, 4.0 * ray);
  }
  // On the axis.
  Eigen::Vector2d uv;
  ASSERT_TRUE(m.Project({0, 0, 2}, &uv));
  EXPECT_NEAR(uv.x(), 640.0, 1e-12);
  ExpectJacobianMatchesNumerical(m, {1e-4, -1e-4, 2.0});
  // A fisheye images points beside it but not behind it.
  EXPECT_TRUE(m.Project({1.0, 0.0, -0.1}, &uv));
  EXPECT_FALSE(m.Project({0.1, 0.0, -1.0}, &uv));
  EXPECT_GT(m.HorizontalFovRad(), M_PI * 0.9);
}

TEST(CameraModelTest, ModelNamesRoundTrip) {
  CameraModelType t;
  ASSERT_TRUE(ParseCameraModel("fisheye-kb4", &t));
  EXPECT_EQ(t, CameraModelType::kFisheyeKb4);
  ASSERT_TRUE(ParseCameraModel(CameraModelName(CameraModelType::kPinholeRadtan), &t));
  EXPECT_EQ(t, CameraModelType::kPinholeRadtan);
  EXPECT_FALSE(ParseCameraModel("omni", &t));
}

TEST(RigCalibrationTest, BaselineAndConvergence) {
  RigCalibration rig;
  rig.cameras = {Radtan(), Radtan()};
  const double half = 11.0 * M_PI / 180.0;
  // Right camera 0.28 m to the right, toed in by 22°: its axis turns towards the left camera.
  const Eigen::Matrix3d cam0_from_cam1_rot =
      Eigen::AngleAxisd(-2 * half, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Rigid3d cam0_from_cam1(cam0_from_cam1_rot, Eigen::Vector3d(0.28, 0, 0));
  rig.cam1_from_cam0 = cam0_from_cam1.Inverse();
  EXPECT_NEAR(rig.BaselineM(), 0.28, 1e-12);
  EXPECT_NEAR(rig.ConvergenceRad(), 2 * half, 1e-9);
}

}  // namespace
}  // namespace fathom
