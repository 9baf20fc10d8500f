// StereoIntrinsics: the rectified stereo pair as the estimator sees it, and its projection.
#pragma once

#include <Eigen/Core>

namespace fathom {

// Both rectified cameras share fx, fy, cx, cy; the right camera sits `baseline_m` along +x of
// the left one, so a point (x, y, z) in the left rectified frame projects to the left pixel
// (u, v) and to the right column u_r = u − fx·b/z on the same row.
struct StereoIntrinsics {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
  double baseline_m = 0.0;
  int width = 0;
  int height = 0;

  double Bf() const { return fx * baseline_m; }

  // (u, v, u_r) of a point in the left rectified frame; false when z ≤ `min_depth`.
  bool Project(const Eigen::Vector3d& p, Eigen::Vector3d* uvr, double min_depth = 1e-6) const {
    if (p.z() <= min_depth) return false;
    const double inv_z = 1.0 / p.z();
    const double u = fx * p.x() * inv_z + cx;
    (*uvr) << u, fy * p.y() * inv_z + cy, u - Bf() * inv_z;
    return true;
  }

  // d(u, v, u_r)/d(x, y, z) at `p` (z > 0).
  Eigen::Matrix3d ProjectionJacobian(const Eigen::Vector3d& p) const {
    const double inv_z = 1.0 / p.z();
    const double inv_z2 = inv_z * inv_z;
    Eigen::Matrix3d j;
    j << fx * inv_z, 0.0, -fx * p.x() * inv_z2,  //
        0.0, fy * inv_z, -fy * p.y() * inv_z2,   //
        fx * inv_z, 0.0, -fx * p.x() * inv_z2 + Bf() * inv_z2;
    return j;
  }

  // The point in the left rectified frame seen at (u, v) with right column u_r; false when
  // the disparity is not positive.
  bool Triangulate(double u, double v, double u_r, Eigen::Vector3d* p) const {
    const double disparity = u - u_r;
    if (disparity <= 0.0) return false;
    const double z = Bf() / disparity;
    *p << (u - cx) * z / fx, (v - cy) * z / fy, z;
    return true;
  }

  bool InImage(double u, double v, double margin = 0.0) const {
    return u >= margin - 0.5 && v >= margin - 0.5 && u <= width - 0.5 - margin &&
           v <= height - 0.5 - margin;
  }
};

}  // namespace fathom
