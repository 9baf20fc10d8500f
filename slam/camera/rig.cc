#include "slam/camera/rig.h"

#include <algorithm>
#include <cmath>

namespace fathom {

double RigCalibration::ConvergenceRad() const {
  // The right camera's optical axis expressed in the left camera's frame.
  const Eigen::Vector3d axis1_in_cam0 =
      cam1_from_cam0.rotation().conjugate() * Eigen::Vector3d::UnitZ();
  return std::acos(std::clamp(axis1_in_cam0.z(), -1.0, 1.0));
}

}  // namespace fathom
