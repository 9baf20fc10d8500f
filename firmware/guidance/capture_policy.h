// Smart capture: which stereo pairs are saved (overlap, new points, a target network, or timed),
// behind gates for blur and localisation confidence.
#pragma once

#include "firmware/guidance/guidance.h"
#include "slam/base/rigid3.h"

#include <cstdint>
#include <span>
#include <string>
#include <unordered_set>
#include <vector>

namespace fathom {

enum class CaptureMode : uint8_t {
  kOverlap,    // B = (1 − overlap)·N·GSD along the motion, or rotation > (1 − overlap)·FOV
  kNewPoints,  // enough newly triangulated points not yet in the map
  kTargets,    // a planned camera network: save on reaching a target not yet taken
  kTimed,      // a fixed period (1 Hz by default), for comparison
  kOff,        // nothing saved automatically
};
const char* CaptureModeName(CaptureMode mode);
bool ParseCaptureMode(const std::string& name, CaptureMode* mode);

enum class CaptureReason : uint8_t {
  kNone,
  kFirst,     // the first good frame of a survey
  kOverlap,   // translation budget reached
  kRotation,  // rotation budget reached
  kNewPoints,
  kTarget,
  kTimed,
  kRequested,  // the surveyor asked (mark-a-spot button)
  kTurn,       // overlap rule: the path turned (a strip's end) after part of a baseline
  kStop,       // overlap rule: the rig came to rest after part of a baseline
};
const char* CaptureReasonName(CaptureReason reason);

struct CaptureConfig {
  CaptureMode mode = CaptureMode::kOverlap;
  double overlap = 0.8;                     // wanted overlap between successive saved pairs
  int64_t timed_period_ns = 1'000'000'000;  // kTimed
  int new_points_min = 150;                 // kNewPoints
  // kNewPoints: points nearer than this GSD's depth (gsd·f: too close, e.g. a fish between the
  // rig and the surface) are not new surface (NewPointCounter::CountOnNewSurface); 0 counts all.
  double new_points_min_gsd_m = 0.0;
  double target_distance_m = 0.15;  // kTargets: within this distance...
  double target_angle_rad = 0.26;   // ...and this angle (15°) of a target
  bool save_first = true;           // the first good frame starts the survey's network
  // Strip ends (kOverlap): the surface beyond a strip's end is seen only from its last metres,
  // so a pair is also saved where the path turns (travel direction more than turn_angle_rad
  // away from the direction from the last saved pose) or stops (speed under stop_speed_mps),
  // once at least end_min_progress of a baseline has been travelled since the last pair.
  double end_min_progress = 0.25;
  double turn_angle_rad = 0.785;  // 45°
  double stop_speed_mps = 0.02;
  // After a turn or stop pair, the next end_pairs pairs come at end_spacing of the baseline:
  // the surface beyond the strip's end is seen only from the short stretch of path there.
  int end_pairs = 2;
  double end_spacing = 0.5;
};

// A target of the camera network: a pose of cam0 in the world to be taken.
struct CaptureTarget {
  std::string label;
  Rigid3d world_from_cam0;
  bool taken = false;
};

// One tracked frame as the policy sees it.
struct CaptureInput {
  int64_t t_ns = 0;
  Rigid3d world_from_cam0;
  GuidanceOutput guidance;  // gates (can_save, sharp, confident) and median GSD / distance
  int width = 0;            // image size, pixels
  int height = 0;
  double focal_px = 0.0;
  int new_points = 0;      // newly triangulated points the survey lacks (NewPointCounter)
  bool requested = false;  // save this one regardless of the rule (still gated)
};

struct CaptureDecision {
  bool save = false;
  CaptureReason reason = CaptureReason::kNone;
  // The rule wanted a pair but a gate held it back; the next good frame is saved instead.
  bool held_blurred = false;
  bool held_low_confidence = false;
  // A saved pair that took targets of the network: their labels, '+'-joined ("" otherwise).
  std::string targets_taken;
};

struct CapturePolicyCounters {
  int saved = 0;
  int held_blurred = 0;
  int held_low_confidence = 0;
};

// The policy. Decide() is called once per tracked frame from the tracking thread; it assumes a
// pair it says to save is saved (the survey writer counts what it actually wrote).
class CapturePolicy {
 public:
  explicit CapturePolicy(const CaptureConfig& config = {}) : config_(config) {}

  const CaptureConfig& config() const { return config_; }
  void set_config(const CaptureConfig& config) { config_ = config; }

  CaptureDecision Decide(const CaptureInput& input);

  // Starts over (a new survey): forgets the last saved pose; targets become untaken.
  void Reset();

  void SetTargets(std::vector<CaptureTarget> targets) { targets_ = std::move(targets); }
  const std::vector<CaptureTarget>& targets() const { return targets_; }
  int RemainingTargets() const;
  const CapturePolicyCounters& counters() const { return counters_; }

  // The overlap rule's progress towards the next pair: translation (1 = baseline reached) and
  // rotation (1 = the FOV share reached), relative to the last saved pose. Exposed for tests
  // and the viewer.
  struct Progress {
    double translation = 0.0;
    double rotation = 0.0;
  };
  Progress OverlapProgress(const CaptureInput& input) const;

 private:
  bool RuleWants(const CaptureInput& input, CaptureReason* reason);

  CaptureConfig config_;
  bool has_saved_ = false;
  int64_t last_saved_t_ns_ = 0;
  Rigid3d last_saved_world_from_cam0_;
  double last_saved_distance_m_ = 0.0;
  int end_pairs_left_ = 0;  // pairs still to be taken at end_spacing after a strip's end
  Eigen::Vector3d saved_velocity_ = Eigen::Vector3d::Zero();  // travel at the last saved pair
  std::vector<CaptureTarget> targets_;
  CapturePolicyCounters counters_;
  // Travel direction for the turn rule: velocity smoothed over ~0.25 s, world frame.
  bool has_previous_ = false;
  int64_t previous_t_ns_ = 0;
  Eigen::Vector3d previous_position_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d velocity_ = Eigen::Vector3d::Zero();
};

// The new-points rule's input: of the map points the SLAM triangulated and tracks in this frame,
// how many no saved pair observes yet. The SLAM adds a point to its map as soon as it is
// triangulated, so "not yet in the map" is judged against the survey's map: the points the saved
// pairs hold. Points without a map id (one-frame stereo matches, not yet confirmed by a keyframe)
// are not counted: they are noise until the SLAM keeps them. Called from the tracking thread;
// Count allocates nothing, MarkSaved grows the set.
class NewPointCounter {
 public:
  // Points among `point_ids` (this frame's tracked map points) that no saved pair observes.
  int Count(std::span<const uint64_t> point_ids) const;
  // The same, counting only the points on new surface: those in a cell of the image (a grid
  // of `cells_across` columns over `width`) that holds none of this frame's points the survey
  // already has. Going back over saved ground the SLAM triangulates fresh points among the old
  // ones (it does not fuse every duplicate); they are not new surface and are not counted.
  // `pixels` are the points' image positions, in the same order as `point_ids`.
  int CountOnNewSurface(std::span<const uint64_t> point_ids,
                        std::span<const Eigen::Vector2f> pixels, int width, int height,
                        int cells_across = 16);
  // The same, leaving out points nearer than `min_depth_m` (`depths_m` in the same order): a
  // fish between the rig and the surface (closer than the target GSD range) is not new surface,
  // however many points it brings.
  int CountOnNewSurface(std::span<const uint64_t> point_ids,
                        std::span<const Eigen::Vector2f> pixels, std::span<const float> depths_m,
                        double min_depth_m, int width, int height, int cells_across = 16);
  // A pair was saved: its points are in the survey from now on.
  void MarkSaved(std::span<const uint64_t> point_ids);
  // A new survey: no point is in it.
  void Reset() { in_survey_.clear(); }
  size_t points_in_survey() const { return in_survey_.size(); }

 private:
  std::unordered_set<uint64_t> in_survey_;
  std::vector<uint8_t> covered_;  // scratch: cells holding a survey point
};

// Reads a camera network: either a survey's images.csv (columns t_ns, left_tx..left_qw) or a
// planned CSV with a header naming label (optional), tx, ty, tz, qx, qy, qz, qw (cam0 in the
// world). False with one sentence in `error` naming the file, line and field on bad input.
bool ReadCaptureTargets(const std::string& path, std::vector<CaptureTarget>* targets,
                        std::string* error);

}  // namespace fathom
