#include "slam/base/rigid3.h"

#include <cmath>

namespace fathom {
namespace {

// Left Jacobian of SO(3), V in the SE(3) exponential: t = V(ω)·v.
Eigen::Matrix3d LeftJacobianSo3(const Eigen::Vector3d& omega) {
  const double theta = omega.norm();
  const Eigen::Matrix3d w = Skew(omega);
  if (theta < 1e-6) return Eigen::Matrix3d::Identity() + 0.5 * w + (1.0 / 6.0) * w * w;
  const double t2 = theta * theta;
  return Eigen::Matrix3d::Identity() + (1.0 - std::cos(theta)) / t2 * w +
         (theta - std::sin(theta)) / (t2 * theta) * w * w;
}

Eigen::Matrix3d LeftJacobianSo3Inverse(const Eigen::Vector3d& omega) {
  const double theta = omega.norm();
  const Eigen::Matrix3d w = Skew(omega);
  if (theta < 1e-6) return Eigen::Matrix3d::Identity() - 0.5 * w + (1.0 / 12.0) * w * w;
  const double half = 0.5 * theta;
  const double cot_half = std::cos(half) / std::sin(half);
  return Eigen::Matrix3d::Identity() - 0.5 * w + (1.0 - half * cot_half) / (theta * theta) * w * w;
}

}  // namespace

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

Eigen::Matrix3d ExpSo3(const Eigen::Vector3d& omega) {
  const double theta = omega.norm();
  if (theta < 1e-10) return Eigen::Matrix3d::Identity() + Skew(omega);
  return Eigen::AngleAxisd(theta, omega / theta).toRotationMatrix();
}

Eigen::Vector3d LogSo3(const Eigen::Matrix3d& rotation) {
  const Eigen::AngleAxisd aa(rotation);
  return aa.angle() * aa.axis();
}

Rigid3d Rigid3d::FromMatrix(const Eigen::Matrix<double, 3, 4>& m) {
  return Rigid3d(Eigen::Matrix3d(m.leftCols<3>()), Eigen::Vector3d(m.col(3)));
}

Eigen::Matrix4d Rigid3d::Matrix() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = RotationMatrix();
  m.topRightCorner<3, 1>() = translation_;
  return m;
}

Eigen::Matrix<double, 3, 4> Rigid3d::Matrix3x4() const {
  Eigen::Matrix<double, 3, 4> m;
  m.leftCols<3>() = RotationMatrix();
  m.col(3) = translation_;
  return m;
}

Rigid3d Rigid3d::Inverse() const {
  const Eigen::Quaterniond inv = rotation_.conjugate();
  return Rigid3d(inv, -(inv * translation_));
}

Rigid3d Rigid3d::operator*(const Rigid3d& a_from_c) const {
  return Rigid3d(rotation_ * a_from_c.rotation_, rotation_ * a_from_c.translation_ + translation_);
}

Rigid3d Rigid3d::Exp(const Vector6d& xi) {
  const Eigen::Vector3d v = xi.head<3>();
  const Eigen::Vector3d omega = xi.tail<3>();
  return Rigid3d(ExpSo3(omega), LeftJacobianSo3(omega) * v);
}

Vector6d Rigid3d::Log() const {
  const Eigen::Vector3d omega = LogSo3(RotationMatrix());
  Vector6d xi;
  xi.head<3>() = LeftJacobianSo3Inverse(omega) * translation_;
  xi.tail<3>() = omega;
  return xi;
}

std::array<double, 7> Rigid3d::ToTum() const {
  return {translation_.x(), translation_.y(), translation_.z(), rotation_.x(),
          rotation_.y(),    rotation_.z(),    rotation_.w()};
}

Rigid3d Rigid3d::FromTum(const std::array<double, 7>& tum) {
  return Rigid3d(Eigen::Quaterniond(tum[6], tum[3], tum[4], tum[5]),
                 Eigen::Vector3d(tum[0], tum[1], tum[2]));
}

double Rigid3d::AngleRad() const {
  return 2.0 * std::atan2(rotation_.vec().norm(), std::abs(rotation_.w()));
}

}  // namespace fathom
