// SurveySaving: the open survey as fathomd's tracking thread sees it: which pairs the capture
// policy keeps, the trajectory, sparse.ply checkpoints and the writer's health in the status.
// Tracking thread only; the control thread opens and closes the folder (ControlPath) and
// hands the writer over through TrackingActions.
#pragma once

#include "firmware/daemon/daemon_stats.h"
#include "firmware/daemon/map_mirror.h"
#include "firmware/daemon/survey_recorder.h"
#include "firmware/daemon/tracking_actions.h"
#include "firmware/guidance/capture_policy.h"
#include "firmware/guidance/guidance.h"
#include "firmware/survey/survey_writer.h"
#include "firmware/web/protocol.h"
#include "slam/base/stereo_frame.h"
#include "slam/camera/rig.h"
#include "slam/track/anchored_poses.h"
#include "slam/track/publisher.h"

#include <Eigen/Core>

#include <chrono>
#include <cstdint>
#include <memory>
#include <vector>

namespace fathom {

class TrackingPipeline;
namespace web {
class WebServer;
}

class SurveySaving {
 public:
  struct Parts {
    RigCalibration rig;
    TrackingPipeline* pipeline = nullptr;
    MapMirror* mirror = nullptr;
    DaemonStats* stats = nullptr;
    web::WebServer* web = nullptr;  // saved poses for the viewers; may be null
    std::vector<CaptureTarget> targets;
  };
  explicit SurveySaving(Parts parts);

  void set_config(const CaptureConfig& config) { recorder_.policy().set_config(config); }
  // The GSD range sparse.ply's classes are taken in (the live settings').
  void set_guidance(const GuidanceConfig& config) { guidance_ = config; }
  const CaptureConfig& config() const { return recorder_.policy().config(); }
  int RemainingTargets() const { return recorder_.policy().RemainingTargets(); }
  bool open() const { return writer_ != nullptr; }

  // An opened writer to save into: the policy, the new-point counter, the pair count and the
  // viewers' saved frusta start afresh.
  void Attach(std::unique_ptr<SurveyWriter> writer);
  // The writer back, with sparse.ply's points set and the summary for survey.json; the
  // caller closes it. Empty when none is attached.
  ActionResult Detach();
  // The map was replaced (a map loaded): keyframe ids start afresh, so the rows saved so far
  // keep their poses as tracked at close; later rows follow the new map.
  void MapReplaced() { anchors_.Clear(); }
  // The surveyor asked for this place: the next trusted pair is saved.
  void Mark() { mark_pending_ = true; }

  // One tracked pair: saves it when the policy says so (only while `saving` and trusted),
  // appends the trajectory row, checkpoints sparse.ply every 10 s. True when the pair was
  // queued for saving.
  bool OnFrame(const StereoFrame& frame, const FrameReport& report, const GuidanceOutput& g,
               const Rigid3d& world_from_cam0, bool saving);
  // The writer's drops, time left and saving-stopped warning, into the status; also copies
  // the saving-stopped state into DaemonStats (the LED and stats.json read it there).
  void FillStatus(web::Status* st);

 private:
  bool SaveIfDue(const StereoFrame& frame, const FrameReport& report, const GuidanceOutput& g,
                 const Rigid3d& world_from_cam0);
  void OnSaved(const StereoFrame& frame, const GuidanceOutput& g, const Rigid3d& world_from_cam0,
               const CaptureDecision& decision);
  // The mirror's positions with the survey's statistics (mean GSD, multiplicity, class).
  std::vector<SparsePoint> SparsePoints() const;

  using Clock = std::chrono::steady_clock;
  Parts parts_;
  SurveyRecorder recorder_;  // policy, new points, point statistics: as `fathom replay`
  GuidanceConfig guidance_;
  std::unique_ptr<SurveyWriter> writer_;
  Clock::time_point opened_at_;  // for the survey's average saving rate
  Clock::time_point last_sparse_;
  bool mark_pending_ = false;
  AnchoredPoses anchors_;  // the trajectory's frames, for the poses corrected at close
  bool warned_stopped_ = false;
  std::vector<Observation> observations_;
};

}  // namespace fathom
