#include "drivers/virtual/camera_path.h"

#include <gtest/gtest.h>

#include <cmath>

namespace fathom {
namespace {

PathSpec Square(bool closed) {
  PathSpec spec;
  spec.waypoints = {{0, 0, 1}, {4, 0, 1}, {4, 4, 1}, {0, 4, 1}};
  spec.closed = closed;
  spec.speed_mps = 0.5;
  spec.corner_radius_m = 1.0;
  spec.shake_translation_m = 0.0;
  spec.shake_rotation_deg = 0.0;
  return spec;
}

TEST(CameraPathTest, ClosedLoopHasRoundedLengthAndConstantSpeed) {
  CameraPath path;
  std::string error;
  ASSERT_TRUE(path.Build(Square(true), &error)) << error;
  // Four corners of 90° with r = 1 replace 2 m of straight line by a quarter circle each.
  EXPECT_NEAR(path.LengthM(), 16.0 - 4 * 2.0 + 4 * M_PI / 2.0, 1e-9);
  const double dt = 0.01;
  for (double t = 0.0; t < path.PassDurationS(); t += 0.37) {
    const Eigen::Vector3d a = path.WorldFromRig(t).translation();
    const Eigen::Vector3d b = path.WorldFromRig(t + dt).translation();
    EXPECT_NEAR((b - a).norm() / dt, 0.5, 1e-3) << "t=" << t;
  }
  // A lap later the rig is back where it started.
  EXPECT_LT(
      (path.WorldFromRig(path.PassDurationS()).translation() - path.WorldFromRig(0.0).translation())
          .norm(),
      1e-9);
}

TEST(CameraPathTest, TangentOrientationLooksAlongTheMotion) {
  CameraPath path;
  ASSERT_TRUE(path.Build(Square(true), nullptr));
  for (double t : {0.5, 3.0, 6.0, 9.0}) {
    const Rigid3d pose = path.WorldFromRig(t);
    const Eigen::Vector3d motion =
        (path.WorldFromRig(t + 1e-3).translation() - pose.translation()).normalized();
    const Eigen::Vector3d forward = pose.RotationMatrix().col(2);
    EXPECT_GT(forward.dot(motion), 0.9999) << "t=" << t;
    EXPECT_NEAR(pose.RotationMatrix().col(1).z(), -1.0, 1e-9);  // image down is world down
  }
}

TEST(CameraPathTest, OpenPathEasesAndReturns) {
  PathSpec spec = Square(false);
  spec.orientation = PathSpec::Orientation::kWaypoints;
  spec.yaw_pitch_roll_deg.assign(4, Eigen::Vector3d(90, 0, 0));
  CameraPath path;
  ASSERT_TRUE(path.Build(spec, nullptr));
  const double pass = path.PassDurationS();
  EXPECT_LT((path.WorldFromRig(0).translation() - spec.waypoints[0]).norm(), 1e-9);
  EXPECT_LT((path.WorldFromRig(pass).translation() - spec.waypoints[3]).norm(), 1e-9);
  EXPECT_LT((path.WorldFromRig(2 * pass).translation() - spec.waypoints[0]).norm(), 1e-9);
  // At rest at the ends, cruising in the middle.
  const double v_end =
      (path.WorldFromRig(0.01).translation() - path.WorldFromRig(0).translation()).norm() / 0.01;
  const double v_mid =
      (path.WorldFromRig(pass / 2 + 0.01).translation() - path.WorldFromRig(pass / 2).translation())
          .norm() /
      0.01;
  EXPECT_LT(v_end, 0.05);
  EXPECT_NEAR(v_mid, 0.5, 1e-3);
  // Fixed orientation: looking along +y.
  EXPECT_NEAR(path.WorldFromRig(pass / 3).RotationMatrix().col(2).y(), 1.0, 1e-9);
}

TEST(CameraPathTest, ShakeIsSmallAndSmooth) {
  PathSpec spec = Square(true);
  CameraPath smooth;
  ASSERT_TRUE(smooth.Build(spec, nullptr));
  spec.shake_translation_m = 0.003;
  spec.shake_rotation_deg = 0.3;
  CameraPath shaky;
  ASSERT_TRUE(shaky.Build(spec, nullptr));
  double max_offset = 0.0, max_angle = 0.0;
  for (double t = 0.0; t < 20.0; t += 0.05) {
    const Rigid3d d = smooth.WorldFromRig(t).Inverse() * shaky.WorldFromRig(t);
    max_offset = std::max(
        max_offset,
        (shaky.WorldFromRig(t).translation() - smooth.WorldFromRig(t).translation()).norm());
    max_angle = std::max(max_angle, d.AngleRad());
  }
  EXPECT_GT(max_offset, 0.001);
  EXPECT_LT(max_offset, 0.006);
  EXPECT_GT(max_angle, 0.1 * M_PI / 180);
  EXPECT_LT(max_angle, 0.6 * M_PI / 180);
}

TEST(CameraPathTest, RejectsBadSpecs) {
  PathSpec spec;
  std::string error;
  CameraPath path;
  EXPECT_FALSE(path.Build(spec, &error));
  EXPECT_NE(error.find("waypoints"), std::string::npos);
  spec.waypoints = {{0, 0, 0}, {0, 0, 0}};
  EXPECT_FALSE(path.Build(spec, &error));
  EXPECT_NE(error.find("coincide"), std::string::npos);
  spec.waypoints = {{0, 0, 0}, {1, 0, 0}};
  spec.speed_mps = 0.0;
  EXPECT_FALSE(path.Build(spec, &error));
  EXPECT_NE(error.find("speed"), std::string::npos);
}

}  // namespace
}  // namespace fathom
