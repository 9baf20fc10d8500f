// Smart capture: which stereo pairs are saved (overlap, new points, a target network, or timed),
// behind gates for blur and localisation confidence.
#include "firmware/guidance/capture_policy.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

namespace fathom {

const char* CaptureModeName(CaptureMode mode) {
  switch (mode) {
    case CaptureMode::kOverlap:
      return "overlap";
    case CaptureMode::kNewPoints:
      return "new_points";
    case CaptureMode::kTargets:
      return "targets";
    case CaptureMode::kTimed:
      return "timed";
    case CaptureMode::kOff:
      return "off";
  }
  return "off";
}

bool ParseCaptureMode(const std::string& name, CaptureMode* mode) {
  for (CaptureMode m : {CaptureMode::kOverlap, CaptureMode::kNewPoints, CaptureMode::kTargets,
                        CaptureMode::kTimed, CaptureMode::kOff}) {
    if (name == CaptureModeName(m)) {
      *mode = m;
      return true;
    }
  }
  return false;
}

const char* CaptureReasonName(CaptureReason reason) {
  switch (reason) {
    case CaptureReason::kNone:
      return "none";
    case CaptureReason::kFirst:
      return "first";
    case CaptureReason::kOverlap:
      return "overlap";
    case CaptureReason::kRotation:
      return "rotation";
    case CaptureReason::kNewPoints:
      return "new_points";
    case CaptureReason::kTarget:
      return "target";
    case CaptureReason::kTimed:
      return "timed";
    case CaptureReason::kRequested:
      return "requested";
    case CaptureReason::kTurn:
      return "turn";
    case CaptureReason::kStop:
      return "stop";
  }
  return "none";
}

void CapturePolicy::Reset() {
  has_saved_ = false;
  end_pairs_left_ = 0;
  saved_velocity_ = Eigen::Vector3d::Zero();
  has_previous_ = false;
  velocity_ = Eigen::Vector3d::Zero();
  counters_ = {};
  for (CaptureTarget& t : targets_) t.taken = false;
}

int CapturePolicy::RemainingTargets() const {
  return static_cast<int>(
      std::count_if(targets_.begin(), targets_.end(), [](const auto& t) { return !t.taken; }));
}

CapturePolicy::Progress CapturePolicy::OverlapProgress(const CaptureInput& input) const {
  Progress progress;
  if (!has_saved_ || input.focal_px <= 0.0 || input.width <= 0 || input.height <= 0) {
    return progress;
  }
  const double share = std::max(1.0 - config_.overlap, 1e-3);
  // Motion since the last saved pair, in that pair's camera frame.
  const Rigid3d saved_from_now = last_saved_world_from_cam0_.Inverse() * input.world_from_cam0;
  const Eigen::Vector3d t = saved_from_now.translation();

  // Conservative scene scale: the nearer of the two views' medians.
  auto nearer = [](double a, double b) { return a > 0.0 && b > 0.0 ? std::min(a, b) : a + b; };
  const double now_distance = input.guidance.near_distance_m > 0.0
                                  ? input.guidance.near_distance_m
                                  : input.guidance.median_distance_m;
  const double distance = nearer(last_saved_distance_m_, now_distance);
  const double gsd = input.focal_px > 0.0 ? distance / input.focal_px : 0.0;
  if (gsd > 0.0 && distance > 0.0) {
    // Across the image: N = the image's extent (pixels) along the motion's image direction.
    const double lateral = std::hypot(t.x(), t.y());
    double lateral_progress = 0.0;
    if (lateral > 0.0) {
      const double dx = std::abs(t.x()) / lateral;
      const double dy = std::abs(t.y()) / lateral;
      const double n_px =
          std::min(dx > 1e-9 ? input.width / dx : 1e18, dy > 1e-9 ? input.height / dy : 1e18);
      lateral_progress = lateral / (share * n_px * gsd);
    }
    // Along the axis the footprint shrinks or grows by Δz/Z.
    const double axial_progress = std::abs(t.z()) / (share * distance);
    progress.translation = std::hypot(lateral_progress, axial_progress);
  }
  // Rotation against the FOV across the rotation's image direction (yaw: horizontal FOV,
  // pitch: vertical; roll is judged against the horizontal FOV).
  const double angle = saved_from_now.AngleRad();
  if (angle > 0.0) {
    const Eigen::AngleAxisd aa(saved_from_now.rotation());
    const double ax = std::abs(aa.axis().x());
    const double ay = std::abs(aa.axis().y());
    const double hfov = 2.0 * std::atan(0.5 * input.width / input.focal_px);
    const double vfov = 2.0 * std::atan(0.5 * input.height / input.focal_px);
    const double fov = ax + ay > 1e-9 ? (ay * hfov + ax * vfov) / (ax + ay) : hfov;
    progress.rotation = angle / (share * fov);
  }
  return progress;
}

bool CapturePolicy::RuleWants(const CaptureInput& input, CaptureReason* reason) {
  if (input.requested) {
    *reason = CaptureReason::kRequested;
    return true;
  }
  if (config_.mode == CaptureMode::kOff) return false;
  if (!has_saved_ && config_.save_first && config_.mode != CaptureMode::kTargets) {
    *reason = CaptureReason::kFirst;
    return true;
  }
  switch (config_.mode) {
    case CaptureMode::kOverlap: {
      Progress p = OverlapProgress(input);
      if (end_pairs_left_ > 0 && config_.end_spacing > 0.0) {
        p.translation /= config_.end_spacing;
        p.rotation /= config_.end_spacing;
      }
      if (p.translation >= 1.0) {
        *reason = CaptureReason::kOverlap;
        return true;
      }
      if (p.rotation >= 1.0) {
        *reason = CaptureReason::kRotation;
        return true;
      }
      if (std::max(p.translation, p.rotation) < config_.end_min_progress) return false;
      const GuidanceOutput& g = input.guidance;
      if (g.has_speed && g.speed_mps < config_.stop_speed_mps) {
        *reason = CaptureReason::kStop;
        return true;
      }
      const Eigen::Vector3d chord =
          input.world_from_cam0.translation() - last_saved_world_from_cam0_.translation();
      const double speed = velocity_.norm();
      if (speed > config_.stop_speed_mps && chord.norm() > 1e-6 &&
          velocity_.dot(chord) < std::cos(config_.turn_angle_rad) * speed * chord.norm()) {
        *reason = CaptureReason::kTurn;
        return true;
      }
      return false;
    }
    case CaptureMode::kNewPoints:
      if (input.new_points >= config_.new_points_min) {
        *reason = CaptureReason::kNewPoints;
        return true;
      }
      return false;
    case CaptureMode::kTargets:
      for (const CaptureTarget& target : targets_) {
        if (target.taken) continue;
        const Rigid3d d = target.world_from_cam0.Inverse() * input.world_from_cam0;
        if (d.translation().norm() <= config_.target_distance_m &&
            d.AngleRad() <= config_.target_angle_rad) {
          *reason = CaptureReason::kTarget;
          return true;
        }
      }
      return false;
    case CaptureMode::kTimed:
      if (!has_saved_ || input.t_ns - last_saved_t_ns_ >= config_.timed_period_ns) {
        *reason = CaptureReason::kTimed;
        return true;
      }
      return false;
    case CaptureMode::kOff:
      return false;
  }
  return false;
}

CaptureDecision CapturePolicy::Decide(const CaptureInput& input) {
  // Travel direction, whatever the rule decides.
  const Eigen::Vector3d position = input.world_from_cam0.translation();
  const double dt = (input.t_ns - previous_t_ns_) * 1e-9;
  if (has_previous_ && dt > 0.0 && dt < 0.5) {
    const double a = 1.0 - std::exp(-dt / 0.25);
    velocity_ += a * ((position - previous_position_) / dt - velocity_);
  } else {
    velocity_ = Eigen::Vector3d::Zero();
  }
  has_previous_ = true;
  previous_t_ns_ = input.t_ns;
  previous_position_ = position;

  CaptureDecision decision;
  CaptureReason reason = CaptureReason::kNone;
  if (!RuleWants(input, &reason)) return decision;
  decision.reason = reason;
  const GuidanceOutput& g = input.guidance;
  if (!g.confident) {
    decision.held_low_confidence = true;
    ++counters_.held_low_confidence;
    return decision;
  }
  // Unknown speed (first frame, after a gap) counts as not known to be sharp.
  if (!g.sharp) {
    decision.held_blurred = true;
    ++counters_.held_blurred;
    return decision;
  }
  decision.save = true;
  ++counters_.saved;
  has_saved_ = true;
  last_saved_t_ns_ = input.t_ns;
  last_saved_world_from_cam0_ = input.world_from_cam0;
  last_saved_distance_m_ = g.near_distance_m > 0.0 ? g.near_distance_m : g.median_distance_m;
  // A strip's start, end or corner: the survey began, or this pair was taken where the travel
  // direction has turned from the one at the last pair taken while moving (whichever rule
  // fired). A pause is not an end: a stop pair leaves the direction as it was, and the
  // direction the rig moves off in decides.
  const double speed = velocity_.norm(), saved_speed = saved_velocity_.norm();
  const bool moving = speed > config_.stop_speed_mps;
  const bool turned =
      moving && saved_speed > config_.stop_speed_mps &&
      velocity_.dot(saved_velocity_) < std::cos(config_.turn_angle_rad) * speed * saved_speed;
  if (turned || reason == CaptureReason::kTurn || reason == CaptureReason::kFirst) {
    end_pairs_left_ = config_.end_pairs;
  } else if (end_pairs_left_ > 0) {
    --end_pairs_left_;
  }
  if (moving) saved_velocity_ = velocity_;
  if (reason == CaptureReason::kTarget || config_.mode == CaptureMode::kTargets) {
    for (CaptureTarget& target : targets_) {
      const Rigid3d d = target.world_from_cam0.Inverse() * input.world_from_cam0;
      if (d.translation().norm() <= config_.target_distance_m &&
          d.AngleRad() <= config_.target_angle_rad) {
        if (!target.taken) {
          if (!decision.targets_taken.empty()) decision.targets_taken += '+';
          decision.targets_taken += target.label;
        }
        target.taken = true;
      }
    }
  }
  return decision;
}

int NewPointCounter::Count(std::span<const uint64_t> point_ids) const {
  int n = 0;
  for (const uint64_t id : point_ids) n += in_survey_.count(id) == 0;
  return n;
}

int NewPointCounter::CountOnNewSurface(std::span<const uint64_t> point_ids,
                                       std::span<const Eigen::Vector2f> pixels, int width,
                                       int height, int cells_across) {
  return CountOnNewSurface(point_ids, pixels, {}, 0.0, width, height, cells_across);
}

int NewPointCounter::CountOnNewSurface(std::span<const uint64_t> point_ids,
                                       std::span<const Eigen::Vector2f> pixels,
                                       std::span<const float> depths_m, double min_depth_m,
                                       int width, int height, int cells_across) {
  const bool by_depth = depths_m.size() == point_ids.size() && min_depth_m > 0.0;
  auto near = [&](size_t i) { return by_depth && !(depths_m[i] >= min_depth_m); };
  if (width <= 0 || height <= 0 || cells_across <= 0 || pixels.size() != point_ids.size()) {
    int n = 0;
    for (size_t i = 0; i < point_ids.size(); ++i) {
      n += in_survey_.count(point_ids[i]) == 0 && !near(i);
    }
    return n;
  }
  const double cell = static_cast<double>(width) / cells_across;
  const int cols = cells_across, rows = std::max(1, static_cast<int>(std::ceil(height / cell)));
  covered_.assign(static_cast<size_t>(cols) * rows, 0);
  auto index = [&](const Eigen::Vector2f& px) {
    const int c = std::clamp(static_cast<int>(px.x() / cell), 0, cols - 1);
    const int r = std::clamp(static_cast<int>(px.y() / cell), 0, rows - 1);
    return static_cast<size_t>(r) * cols + c;
  };
  for (size_t i = 0; i < point_ids.size(); ++i) {
    if (in_survey_.count(point_ids[i]) != 0) covered_[index(pixels[i])] = 1;
  }
  int n = 0;
  for (size_t i = 0; i < point_ids.size(); ++i) {
    n += in_survey_.count(point_ids[i]) == 0 && covered_[index(pixels[i])] == 0 && !near(i);
  }
  return n;
}

void NewPointCounter::MarkSaved(std::span<const uint64_t> point_ids) {
  in_survey_.insert(point_ids.begin(), point_ids.end());
}

namespace {

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> fields;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, ',')) {
    while (!field.empty() && (field.back() == '\r' || field.back() == ' ')) field.pop_back();
    while (!field.empty() && field.front() == ' ') field.erase(field.begin());
    fields.push_back(field);
  }
  if (!line.empty() && line.back() == ',') fields.emplace_back();
  return fields;
}

}  // namespace

bool ReadCaptureTargets(const std::string& path, std::vector<CaptureTarget>* targets,
                        std::string* error) {
  auto fail = [&](const std::string& message) {
    if (error) *error = path + ": " + message;
    return false;
  };
  std::ifstream in(path);
  if (!in) return fail("cannot open the file");
  std::string line;
  if (!std::getline(in, line)) return fail("expected a header line, found an empty file");
  const std::vector<std::string> header = SplitCsv(line);
  auto column = [&](const std::string& name) {
    auto it = std::find(header.begin(), header.end(), name);
    return it == header.end() ? -1 : static_cast<int>(it - header.begin());
  };
  const char* kNames[7] = {"tx", "ty", "tz", "qx", "qy", "qz", "qw"};
  int cols[7];
  const bool survey = column("left_tx") >= 0;
  for (int i = 0; i < 7; ++i) {
    cols[i] = column((survey ? std::string("left_") : std::string()) + kNames[i]);
    if (cols[i] < 0) {
      return fail(std::string("header: expected a column '") + (survey ? "left_" : "") + kNames[i] +
                  "' (a survey's images.csv or a planned CSV: label,tx,ty,tz,qx,qy,qz,qw)");
    }
  }
  int label_col = column("label");
  if (label_col < 0) label_col = column("t_ns");
  std::vector<CaptureTarget> result;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    const std::vector<std::string> fields = SplitCsv(line);
    double v[7];
    bool torn = false;
    for (int i = 0; i < 7; ++i) {
      if (cols[i] >= static_cast<int>(fields.size())) {
        torn = true;
        break;
      }
      char* end = nullptr;
      v[i] = std::strtod(fields[cols[i]].c_str(), &end);
      if (end == fields[cols[i]].c_str() || *end != '\0' || !std::isfinite(v[i])) {
        return fail("line " + std::to_string(line_no) + ": " + kNames[i] +
                    ": expected a number, got '" + fields[cols[i]] + "'");
      }
    }
    if (torn) {
      // A survey's last line may be torn by a crash; anything else short is an error.
      if (in.peek() == EOF) break;
      return fail("line " + std::to_string(line_no) + ": expected " +
                  std::to_string(header.size()) + " fields, got " + std::to_string(fields.size()));
    }
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (std::abs(q.norm() - 1.0) > 1e-3) {
      return fail("line " + std::to_string(line_no) + ": qx..qw: expected a unit quaternion");
    }
    CaptureTarget target;
    target.label = label_col >= 0 && label_col < static_cast<int>(fields.size())
                       ? fields[label_col]
                       : std::to_string(result.size());
    target.world_from_cam0 = Rigid3d(q, Eigen::Vector3d(v[0], v[1], v[2]));
    result.push_back(std::move(target));
  }
  *targets = std::move(result);
  return true;
}

}  // namespace fathom
