// RigCalibration: both cameras of the stereo rig and the transform between them.
#pragma once

#include "slam/base/rigid3.h"
#include "slam/camera/camera_model.h"

#include <array>

namespace fathom {

// cam0 is the left camera, cam1 the right. `cam1_from_cam0` maps points from the left camera's
// frame into the right's (for a parallel rig with baseline b: translation ≈ (−b, 0, 0)).
struct RigCalibration {
  std::array<CameraModel, 2> cameras;
  Rigid3d cam1_from_cam0;

  double BaselineM() const { return cam1_from_cam0.translation().norm(); }
  // Angle between the two optical axes, radians (0 for a parallel rig).
  double ConvergenceRad() const;
};

}  // namespace fathom
