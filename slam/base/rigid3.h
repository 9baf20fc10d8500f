// Rigid3d: a rigid transform on Eigen, named b_from_a, with SE(3) exp/log and TUM quaternion I/O.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>

namespace fathom {

using Vector6d = Eigen::Matrix<double, 6, 1>;

// A rigid transform x_b = R·x_a + t, read right to left: `world_from_cam * cam_from_point`.
// Tangent vectors are ordered [translation part v; rotation part ω] (ω an axis-angle vector),
// with Exp(ξ) the SE(3) exponential, so that `Exp(δ) * T` is a left perturbation.
class Rigid3d {
 public:
  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& rotation, const Eigen::Vector3d& translation)
      : rotation_(rotation.normalized()), translation_(translation) {}
  Rigid3d(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation)
      : rotation_(Eigen::Quaterniond(rotation).normalized()), translation_(translation) {}

  static Rigid3d Identity() { return {}; }
  // From a 4×4 (or 3×4) homogeneous matrix.
  static Rigid3d FromMatrix(const Eigen::Matrix<double, 3, 4>& m);
  static Rigid3d FromMatrix(const Eigen::Matrix4d& m) {
    return FromMatrix(Eigen::Matrix<double, 3, 4>(m.topRows<3>()));
  }

  const Eigen::Quaterniond& rotation() const { return rotation_; }
  const Eigen::Vector3d& translation() const { return translation_; }
  Eigen::Matrix3d RotationMatrix() const { return rotation_.toRotationMatrix(); }
  Eigen::Matrix4d Matrix() const;
  Eigen::Matrix<double, 3, 4> Matrix3x4() const;

  Rigid3d Inverse() const;
  Eigen::Vector3d operator*(const Eigen::Vector3d& x_a) const {
    return rotation_ * x_a + translation_;
  }
  Rigid3d operator*(const Rigid3d& a_from_c) const;

  // SE(3) exponential and logarithm, tangent order [v; ω].
  static Rigid3d Exp(const Vector6d& xi);
  Vector6d Log() const;

  // TUM order: tx ty tz qx qy qz qw.
  std::array<double, 7> ToTum() const;
  static Rigid3d FromTum(const std::array<double, 7>& tum);

  // Rotation angle in radians, in [0, π].
  double AngleRad() const;

 private:
  Eigen::Quaterniond rotation_ = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation_ = Eigen::Vector3d::Zero();
};

// SO(3) exponential of an axis-angle vector, and its logarithm.
Eigen::Matrix3d ExpSo3(const Eigen::Vector3d& omega);
Eigen::Vector3d LogSo3(const Eigen::Matrix3d& rotation);
// The skew-symmetric matrix [v]× with [v]× w = v × w.
Eigen::Matrix3d Skew(const Eigen::Vector3d& v);

}  // namespace fathom
