#include "drivers/virtual/camera_path.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <random>

namespace fathom {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;

double SmoothStep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3.0 - 2.0 * x);
}

}  // namespace

Eigen::Matrix3d RotationFromYawPitchRoll(double yaw_deg, double pitch_deg, double roll_deg) {
  const double yaw = yaw_deg * kDegToRad, pitch = pitch_deg * kDegToRad;
  const Eigen::Vector3d forward(std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw),
                                std::sin(pitch));
  const Eigen::Vector3d right(std::sin(yaw), -std::cos(yaw), 0.0);
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Matrix3d rotation;
  rotation.col(0) = right;
  rotation.col(1) = down;
  rotation.col(2) = forward;
  return rotation * Eigen::AngleAxisd(roll_deg * kDegToRad, Eigen::Vector3d::UnitZ());
}

bool CameraPath::Build(const PathSpec& spec, std::string* error) {
  auto fail = [&](const std::string& message) {
    if (error != nullptr) *error = message;
    return false;
  };
  spec_ = spec;
  segments_.clear();
  waypoint_s_.clear();
  waypoint_rotations_.clear();
  const size_t n = spec.waypoints.size();
  if (n < 2) return fail("path.waypoints: expected at least two waypoints");
  if (!(spec.speed_mps > 0.0)) return fail("path.speed_mps: expected a positive speed");
  if (spec.orientation == PathSpec::Orientation::kWaypoints &&
      spec.yaw_pitch_roll_deg.size() != n) {
    return fail(
        "path.waypoints: every waypoint needs yaw_pitch_roll_deg when orientation is "
        "'waypoints'");
  }
  const size_t n_edges = spec.closed ? n : n - 1;
  std::vector<Eigen::Vector3d> dirs(n_edges);
  std::vector<double> lengths(n_edges);
  for (size_t i = 0; i < n_edges; ++i) {
    const Eigen::Vector3d d = spec.waypoints[(i + 1) % n] - spec.waypoints[i];
    lengths[i] = d.norm();
    if (lengths[i] < 1e-6) {
      return fail("path.waypoints: waypoints " + std::to_string(i) + " and " +
                  std::to_string((i + 1) % n) + " coincide");
    }
    dirs[i] = d / lengths[i];
  }
  // Corner i sits at waypoint i between edge i-1 (incoming) and edge i (outgoing).
  std::vector<double> cut(n, 0.0);  // tangent length cut from both edges at each corner
  std::vector<double> radius(n, 0.0), angle(n, 0.0);
  for (size_t i = 0; i < n; ++i) {
    if (!spec.closed && (i == 0 || i == n - 1)) continue;
    const size_t in = (i + n_edges - 1) % n_edges, out = i % n_edges;
    const double c = std::clamp(dirs[in].dot(dirs[out]), -1.0, 1.0);
    const double phi = std::acos(c);
    if (phi < 1e-6 || spec.corner_radius_m <= 0.0) continue;
    double d = spec.corner_radius_m * std::tan(phi / 2.0);
    d = std::min({d, 0.45 * lengths[in], 0.45 * lengths[out]});
    cut[i] = d;
    angle[i] = phi;
    radius[i] = d / std::tan(phi / 2.0);
  }
  double s = 0.0;
  auto add_arc = [&](size_t i) {
    const size_t in = (i + n_edges - 1) % n_edges, out = i % n_edges;
    Segment arc;
    arc.arc = true;
    arc.s0 = s;
    arc.radius = radius[i];
    arc.length = radius[i] * angle[i];
    arc.a = dirs[in];
    const Eigen::Vector3d perp = dirs[out] - dirs[out].dot(dirs[in]) * dirs[in];
    arc.n = perp.normalized();
    const Eigen::Vector3d start = spec.waypoints[i] - cut[i] * dirs[in];
    arc.centre = start + radius[i] * arc.n;
    segments_.push_back(arc);
    s += arc.length;
  };
  waypoint_s_.assign(n, 0.0);
  for (size_t e = 0; e < n_edges; ++e) {
    const size_t i0 = e, i1 = (e + 1) % n;
    Segment line;
    line.s0 = s;
    line.dir = dirs[e];
    line.start = spec.waypoints[i0] + cut[i0] * dirs[e];
    line.length = lengths[e] - cut[i0] - cut[i1];
    segments_.push_back(line);
    s += line.length;
    const double arc_length = cut[i1] > 0.0 ? radius[i1] * angle[i1] : 0.0;
    if (i1 != 0) waypoint_s_[i1] = s + arc_length / 2.0;  // waypoint 0 stays at s = 0
    if (cut[i1] > 0.0) add_arc(i1);
  }
  length_m_ = s;
  if (spec.orientation == PathSpec::Orientation::kWaypoints) {
    for (const Eigen::Vector3d& ypr : spec.yaw_pitch_roll_deg) {
      waypoint_rotations_.emplace_back(RotationFromYawPitchRoll(ypr.x(), ypr.y(), ypr.z()));
    }
  }
  std::mt19937 rng(spec.shake_seed);
  std::uniform_real_distribution<double> frequency(0.3, 2.5), phase(0.0, 2.0 * kPi);
  for (int r = 0; r < 6; ++r) {
    for (int k = 0; k < 3; ++k) {
      shake_frequency_hz_(r, k) = frequency(rng);
      shake_phase_(r, k) = phase(rng);
    }
  }
  return true;
}

double CameraPath::PassDurationS() const {
  if (spec_.closed) return length_m_ / spec_.speed_mps;
  const double ramp = std::min(spec_.ramp_s, length_m_ / spec_.speed_mps);
  return length_m_ / spec_.speed_mps + ramp;
}

double CameraPath::ArcLengthAt(double t_s, bool* backwards) const {
  *backwards = false;
  const double v = spec_.speed_mps;
  if (spec_.closed) {
    double s = std::fmod(v * t_s, length_m_);
    if (s < 0.0) s += length_m_;
    return s;
  }
  // Trapezoidal speed: accelerate over `ramp`, cruise, decelerate; then the way back.
  const double ramp = std::min(spec_.ramp_s, length_m_ / v);
  const double pass = PassDurationS();
  double t = std::fmod(t_s, 2.0 * pass);
  if (t < 0.0) t += 2.0 * pass;
  if (t > pass) {
    t -= pass;
    *backwards = true;
  }
  double s;
  if (ramp <= 0.0) {
    s = v * t;
  } else if (t < ramp) {
    s = 0.5 * v * t * t / ramp;
  } else if (t < pass - ramp) {
    s = 0.5 * v * ramp + v * (t - ramp);
  } else {
    const double left = pass - t;
    s = length_m_ - 0.5 * v * left * left / ramp;
  }
  s = std::clamp(s, 0.0, length_m_);
  return *backwards ? length_m_ - s : s;
}

void CameraPath::PointAt(double s, Eigen::Vector3d* position, Eigen::Vector3d* tangent) const {
  auto it = std::upper_bound(segments_.begin(), segments_.end(), s,
                             [](double value, const Segment& seg) { return value < seg.s0; });
  const Segment& seg = it == segments_.begin() ? segments_.front() : *(it - 1);
  const double ds = std::clamp(s - seg.s0, 0.0, seg.length);
  if (!seg.arc) {
    *position = seg.start + ds * seg.dir;
    *tangent = seg.dir;
    return;
  }
  const double alpha = ds / seg.radius;
  *position = seg.centre + seg.radius * (-seg.n * std::cos(alpha) + seg.a * std::sin(alpha));
  *tangent = (seg.n * std::sin(alpha) + seg.a * std::cos(alpha)).normalized();
}

Eigen::Matrix3d CameraPath::OrientationAt(double s, const Eigen::Vector3d& tangent) const {
  if (spec_.orientation == PathSpec::Orientation::kTangent) {
    const double yaw = std::atan2(tangent.y(), tangent.x()) / kDegToRad;
    return RotationFromYawPitchRoll(yaw + spec_.yaw_offset_deg, spec_.pitch_deg, 0.0);
  }
  const size_t n = waypoint_s_.size();
  // Find the waypoints around s (waypoint_s_ is increasing; a closed path wraps).
  size_t i = 0;
  while (i + 1 < n && waypoint_s_[i + 1] <= s) ++i;
  size_t j = i + 1;
  double s_i = waypoint_s_[i], s_j;
  if (j >= n) {
    if (!spec_.closed) return waypoint_rotations_[n - 1].toRotationMatrix();
    j = 0;
    s_j = length_m_;
  } else {
    s_j = waypoint_s_[j];
  }
  const double f = s_j > s_i ? SmoothStep((s - s_i) / (s_j - s_i)) : 0.0;
  return waypoint_rotations_[i].slerp(f, waypoint_rotations_[j]).toRotationMatrix();
}

Rigid3d CameraPath::SmoothWorldFromRig(double t_s) const {
  bool backwards = false;
  const double s = ArcLengthAt(t_s, &backwards);
  Eigen::Vector3d position, tangent;
  PointAt(s, &position, &tangent);
  return Rigid3d(OrientationAt(s, tangent), position);
}

Rigid3d CameraPath::WorldFromRig(double t_s) const {
  const Rigid3d smooth = SmoothWorldFromRig(t_s);
  Eigen::Matrix<double, 6, 1> shake;
  for (int r = 0; r < 6; ++r) {
    double sum = 0.0;
    for (int k = 0; k < 3; ++k) {
      sum += std::sin(2.0 * kPi * shake_frequency_hz_(r, k) * t_s + shake_phase_(r, k));
    }
    shake(r) = sum / 3.0;
  }
  const Eigen::Vector3d dt = spec_.shake_translation_m * shake.head<3>();
  const Eigen::Vector3d dw = spec_.shake_rotation_deg * kDegToRad * shake.tail<3>();
  return Rigid3d(smooth.RotationMatrix() * ExpSo3(dw), smooth.translation() + dt);
}

}  // namespace fathom
