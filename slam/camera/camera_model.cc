#include "slam/camera/camera_model.h"

#include <Eigen/LU>

#include <algorithm>
#include <cmath>

namespace fathom {
namespace {

// Largest angle from the axis a KB4 fisheye is trusted to image (beyond ~100° the polynomial
// of a typical calibration is no longer monotonic).
constexpr double kMaxFisheyeThetaRad = 1.745;  // 100°
constexpr double kMinDepth = 1e-6;

// Radtan distortion of normalised coordinates, and its 2×2 Jacobian.
Eigen::Vector2d DistortRadtan(const std::array<double, 5>& d, const Eigen::Vector2d& xy,
                              Eigen::Matrix2d* jacobian) {
  const double k1 = d[0], k2 = d[1], p1 = d[2], p2 = d[3], k3 = d[4];
  const double x = xy.x(), y = xy.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const Eigen::Vector2d out(x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y);
  if (jacobian != nullptr) {
    const double dradial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
    (*jacobian)(0, 0) = radial + 2.0 * x * x * dradial_dr2 + 2.0 * p1 * y + 6.0 * p2 * x;
    (*jacobian)(0, 1) = 2.0 * x * y * dradial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y;
    (*jacobian)(1, 0) = 2.0 * x * y * dradial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y;
    (*jacobian)(1, 1) = radial + 2.0 * y * y * dradial_dr2 + 6.0 * p1 * y + 2.0 * p2 * x;
  }
  return out;
}

// θd(θ) of the KB4 model and its derivative.
double Kb4ThetaD(const std::array<double, 5>& d, double theta, double* derivative) {
  const double t2 = theta * theta;
  const double poly = 1.0 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3])));
  if (derivative != nullptr) {
    *derivative = 1.0 + t2 * (3.0 * d[0] + t2 * (5.0 * d[1] + t2 * (7.0 * d[2] + t2 * 9.0 * d[3])));
  }
  return theta * poly;
}

}  // namespace

std::string_view CameraModelName(CameraModelType type) {
  return type == CameraModelType::kFisheyeKb4 ? "fisheye-kb4" : "pinhole-radtan";
}

bool ParseCameraModel(std::string_view name, CameraModelType* type) {
  if (name == "pinhole-radtan") {
    *type = CameraModelType::kPinholeRadtan;
    return true;
  }
  if (name == "fisheye-kb4") {
    *type = CameraModelType::kFisheyeKb4;
    return true;
  }
  return false;
}

CameraModel CameraModel::Pinhole(int width, int height, double fx, double fy, double cx,
                                 double cy) {
  CameraModel model;
  model.width = width;
  model.height = height;
  model.fx = fx;
  model.fy = fy;
  model.cx = cx;
  model.cy = cy;
  return model;
}

bool CameraModel::HasDistortion() const {
  for (double k : distortion) {
    if (k != 0.0) return true;
  }
  return false;
}

bool CameraModel::Project(const Eigen::Vector3d& p, Eigen::Vector2d* pixel,
                          Eigen::Matrix<double, 2, 3>* jacobian) const {
  if (type == CameraModelType::kPinholeRadtan) {
    if (p.z() < kMinDepth) return false;
    const double inv_z = 1.0 / p.z();
    const Eigen::Vector2d xy(p.x() * inv_z, p.y() * inv_z);
    Eigen::Matrix2d d_dist;
    const Eigen::Vector2d xd = DistortRadtan(distortion, xy, jacobian ? &d_dist : nullptr);
    *pixel = Eigen::Vector2d(fx * xd.x() + cx, fy * xd.y() + cy);
    if (jacobian != nullptr) {
      Eigen::Matrix<double, 2, 3> d_xy;
      d_xy << inv_z, 0.0, -xy.x() * inv_z, 0.0, inv_z, -xy.y() * inv_z;
      const Eigen::Matrix2d f = Eigen::Vector2d(fx, fy).asDiagonal();
      *jacobian = f * d_dist * d_xy;
    }
    return true;
  }

  // Kannala–Brandt: m = θd · (x, y)/ρ with θ the angle from the axis.
  const double rho2 = p.x() * p.x() + p.y() * p.y();
  const double rho = std::sqrt(rho2);
  const double theta = std::atan2(rho, p.z());
  if (theta > kMaxFisheyeThetaRad) return false;
  double dthetad = 0.0;
  const double thetad = Kb4ThetaD(distortion, theta, &dthetad);
  if (rho < 1e-9 * std::max(1.0, std::abs(p.z()))) {
    // On the axis the model is a pinhole to first order.
    if (p.z() < kMinDepth) return false;
    const double inv_z = 1.0 / p.z();
    *pixel = Eigen::Vector2d(fx * p.x() * inv_z + cx, fy * p.y() * inv_z + cy);
    if (jacobian != nullptr) {
      *jacobian << fx * inv_z, 0.0, -fx * p.x() * inv_z * inv_z, 0.0, fy * inv_z,
          -fy * p.y() * inv_z * inv_z;
    }
    return true;
  }
  const double s = thetad / rho;
  *pixel = Eigen::Vector2d(fx * s * p.x() + cx, fy * s * p.y() + cy);
  if (jacobian != nullptr) {
    const double r2z2 = rho2 + p.z() * p.z();
    // dθ/d(x, y, z)
    const Eigen::RowVector3d dtheta(p.z() * p.x() / (rho * r2z2), p.z() * p.y() / (rho * r2z2),
                                    -rho / r2z2);
    // dρ/d(x, y, z)
    const Eigen::RowVector3d drho(p.x() / rho, p.y() / rho, 0.0);
    // ds = (θd'·dθ·ρ − θd·dρ)/ρ²
    const Eigen::RowVector3d ds = (dthetad * dtheta * rho - thetad * drho) / rho2;
    Eigen::Matrix<double, 2, 3> dm;
    dm.row(0) = p.x() * ds;
    dm.row(1) = p.y() * ds;
    dm(0, 0) += s;
    dm(1, 1) += s;
    jacobian->row(0) = fx * dm.row(0);
    jacobian->row(1) = fy * dm.row(1);
  }
  return true;
}

bool CameraModel::Unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const {
  const Eigen::Vector2d m((pixel.x() - cx) / fx, (pixel.y() - cy) / fy);
  if (type == CameraModelType::kPinholeRadtan) {
    // Gauss–Newton on distort(xy) = m, starting from the distorted point itself.
    Eigen::Vector2d xy = m;
    if (HasDistortion()) {
      for (int iter = 0; iter < 20; ++iter) {
        Eigen::Matrix2d j;
        const Eigen::Vector2d r = DistortRadtan(distortion, xy, &j) - m;
        if (r.squaredNorm() < 1e-24) break;
        const Eigen::Vector2d step = j.inverse() * r;
        xy -= step;
        if (!xy.allFinite()) return false;
      }
      Eigen::Matrix2d unused;
      if ((DistortRadtan(distortion, xy, &unused) - m).norm() > 1e-8) return false;
    }
    *bearing = Eigen::Vector3d(xy.x(), xy.y(), 1.0).normalized();
    return true;
  }

  const double thetad = m.norm();
  if (thetad < 1e-12) {
    *bearing = Eigen::Vector3d::UnitZ();
    return true;
  }
  // Newton on θd(θ) = thetad.
  double theta = thetad;
  for (int iter = 0; iter < 20; ++iter) {
    double derivative = 0.0;
    const double r = Kb4ThetaD(distortion, theta, &derivative) - thetad;
    if (std::abs(r) < 1e-14) break;
    if (derivative <= 1e-9) return false;
    theta -= r / derivative;
  }
  if (!(theta >= 0.0) || theta > kMaxFisheyeThetaRad) return false;
  if (std::abs(Kb4ThetaD(distortion, theta, nullptr) - thetad) > 1e-9) return false;
  const double sin_theta = std::sin(theta);
  *bearing =
      Eigen::Vector3d(sin_theta * m.x() / thetad, sin_theta * m.y() / thetad, std::cos(theta));
  return true;
}

namespace {

// Angle between the bearings of two pixels.
double AngleBetween(const CameraModel& model, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  Eigen::Vector3d ra, rb;
  if (!model.Unproject(a, &ra) || !model.Unproject(b, &rb)) return 0.0;
  return std::acos(std::clamp(ra.dot(rb), -1.0, 1.0));
}

}  // namespace

double CameraModel::HorizontalFovRad() const {
  return AngleBetween(*this, {-0.5, cy}, {cx, cy}) +
         AngleBetween(*this, {cx, cy}, {width - 0.5, cy});
}

double CameraModel::VerticalFovRad() const {
  return AngleBetween(*this, {cx, -0.5}, {cx, cy}) +
         AngleBetween(*this, {cx, cy}, {cx, height - 0.5});
}

}  // namespace fathom
