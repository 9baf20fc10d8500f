// CameraModel: pinhole with radial-tangential distortion, and fisheye Kannala–Brandt (KB4).
#pragma once

#include <Eigen/Core>

#include <array>
#include <string>
#include <string_view>

namespace fathom {

enum class CameraModelType {
  kPinholeRadtan,  // OpenCV's k1 k2 p1 p2 k3 (k3 may be 0)
  kFisheyeKb4,  // OpenCV fisheye / Kalibr "equidistant": θd = θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸)
};

// "pinhole-radtan" / "fisheye-kb4", the names used in calibration files.
std::string_view CameraModelName(CameraModelType type);
bool ParseCameraModel(std::string_view name, CameraModelType* type);

// One camera's intrinsics. Pixel coordinates have (0, 0) at the centre of the top-left pixel
// (OpenCV's convention). Points are in the camera frame: x right, y down, z along the axis.
struct CameraModel {
  CameraModelType type = CameraModelType::kPinholeRadtan;
  int width = 0;
  int height = 0;
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
  // radtan: k1 k2 p1 p2 k3; KB4: k1 k2 k3 k4 (the fifth is unused and must be 0).
  std::array<double, 5> distortion = {0.0, 0.0, 0.0, 0.0, 0.0};
  double pixel_pitch_um = 0.0;  // physical pixel size; 0 if unknown

  static CameraModel Pinhole(int width, int height, double fx, double fy, double cx, double cy);

  // Projects a point; false when it cannot be imaged (behind the camera or beyond the model's
  // valid field). Does not test the image bounds (see InImage). `jacobian` (optional) receives
  // d(u,v)/d(x,y,z).
  bool Project(const Eigen::Vector3d& point_cam, Eigen::Vector2d* pixel,
               Eigen::Matrix<double, 2, 3>* jacobian = nullptr) const;
  // The bearing (unit vector) of a pixel; false when the distortion cannot be inverted there.
  bool Unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const;

  bool InImage(const Eigen::Vector2d& pixel, double margin = 0.0) const {
    return pixel.x() >= -0.5 + margin && pixel.y() >= -0.5 + margin &&
           pixel.x() <= width - 0.5 - margin && pixel.y() <= height - 0.5 - margin;
  }
  bool HasDistortion() const;
  // Horizontal and vertical field of view in radians, through the principal point.
  double HorizontalFovRad() const;
  double VerticalFovRad() const;
};

}  // namespace fathom
