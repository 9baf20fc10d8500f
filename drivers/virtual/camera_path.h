// CameraPath: a scripted rig trajectory (waypoints, speed, rounded corners, hand-held shake).
#pragma once

#include "slam/base/rigid3.h"

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

namespace fathom {

// Orientations are given as yaw/pitch/roll in degrees in a z-up world: yaw is the heading of
// the viewing direction in the x/y plane (0 = +x, 90 = +y), pitch lifts it (−90 looks straight
// down), roll turns the image clockwise about it. The rig frame follows the camera convention
// (x right, y down, z forward) and sits midway between the two cameras.
struct PathSpec {
  enum class Orientation {
    kTangent,    // look along the direction of travel, turned by yaw/pitch offsets
    kWaypoints,  // each waypoint's own yaw/pitch/roll, eased between waypoints
  };
  std::vector<Eigen::Vector3d> waypoints;
  std::vector<Eigen::Vector3d> yaw_pitch_roll_deg;  // one per waypoint (kWaypoints)
  Orientation orientation = Orientation::kTangent;
  double yaw_offset_deg = 0.0;  // kTangent
  double pitch_deg = 0.0;       // kTangent
  bool closed = false;          // a loop: the last waypoint joins the first
  double speed_mps = 0.4;
  double corner_radius_m = 0.5;
  double ramp_s = 1.0;  // open paths speed up and slow down over this time at each end
  double shake_translation_m = 0.003;
  double shake_rotation_deg = 0.3;
  uint32_t shake_seed = 1;
};

// The rig pose at any time, exactly. Closed paths loop at constant speed; open paths run to the
// end with eased start and stop and then come back (and so on), so any duration is valid.
// Immutable after Build, safe to query from several threads.
class CameraPath {
 public:
  // False with one sentence in `error` when the spec is unusable (fewer than two waypoints,
  // coincident waypoints, non-positive speed, orientation list of the wrong size).
  bool Build(const PathSpec& spec, std::string* error);

  double LengthM() const { return length_m_; }
  // Time for one pass (a lap of a closed path, one way along an open one).
  double PassDurationS() const;
  // world_from_rig at time `t_s` (t = 0: the first waypoint), with shake.
  Rigid3d WorldFromRig(double t_s) const;
  // The same without shake (the scripted path only).
  Rigid3d SmoothWorldFromRig(double t_s) const;

 private:
  struct Segment {
    bool arc = false;
    double s0 = 0.0, length = 0.0;
    Eigen::Vector3d start = Eigen::Vector3d::Zero();  // line: start + dir·s
    Eigen::Vector3d dir = Eigen::Vector3d::Zero();
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // arc: centre + r(−n cos α + a sin α)
    Eigen::Vector3d n = Eigen::Vector3d::Zero();       // with α = s/r
    Eigen::Vector3d a = Eigen::Vector3d::Zero();
    double radius = 0.0;
  };
  double ArcLengthAt(double t_s, bool* backwards) const;
  void PointAt(double s, Eigen::Vector3d* position, Eigen::Vector3d* tangent) const;
  Eigen::Matrix3d OrientationAt(double s, const Eigen::Vector3d& tangent) const;

  PathSpec spec_;
  std::vector<Segment> segments_;
  std::vector<double> waypoint_s_;  // arc length nearest each waypoint
  std::vector<Eigen::Quaterniond> waypoint_rotations_;
  double length_m_ = 0.0;
  // Shake: three sinusoids per axis.
  Eigen::Matrix<double, 6, 3> shake_frequency_hz_, shake_phase_;
};

// world_from_rig rotation for yaw/pitch/roll in degrees (convention above).
Eigen::Matrix3d RotationFromYawPitchRoll(double yaw_deg, double pitch_deg, double roll_deg);

}  // namespace fathom
