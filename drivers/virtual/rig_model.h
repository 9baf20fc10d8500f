// Rig model of the virtual rig: both cameras' intrinsics and where they sit in the rig frame.
#pragma once

#include "drivers/virtual/scene.h"
#include "slam/base/rigid3.h"
#include "slam/camera/rig.h"

namespace fathom {

// The rig as rendered: the calibration a consumer gets (cam0 left, cam1 right) and each
// camera's pose in the rig frame (the path's frame, midway between the cameras, looking along
// the bisector of the two axes). With convergence γ each camera is turned inwards by γ/2.
struct VirtualRigGeometry {
  RigCalibration calibration;
  Rigid3d rig_from_cam[2];
};

// Builds the rig for `spec` at `width`×`height` (0 = the spec's size): the focal length and
// pixel pitch scale with the width; cam1 differs slightly from cam0 (focal length +0.2 %,
// principal point, distortion), as two real cameras do.
VirtualRigGeometry MakeRigGeometry(const SceneRigSpec& spec, int width = 0, int height = 0);

// The same camera at another resolution (intrinsics scaled by the width ratio, as a binned or
// scaled sensor would be).
CameraModel ScaleCamera(const CameraModel& camera, int width, int height);

}  // namespace fathom
