// SurveySink: `fathom replay`'s survey folder, written by the guidance, capture policy and survey
// writer fathomd runs, so an offline run on a dataset produces the same survey a live one does.
#pragma once

#include "firmware/app/replay.h"
#include "firmware/daemon/survey_recorder.h"
#include "firmware/guidance/capture_policy.h"
#include "firmware/guidance/guidance.h"
#include "firmware/survey/survey_format.h"
#include "firmware/survey/survey_writer.h"
#include "slam/track/anchored_poses.h"

#include <memory>
#include <string>
#include <vector>

namespace fathom {

// Datasets carry no exposure or gain: the configured manual values (fathom.yaml
// cameras.exposure_us / gain_db) are recorded for every frame and feed the blur gate.
struct SurveySinkOptions {
  SurveyWriterOptions writer;
};

// Writes OUT as a survey folder (survey.json, calibration.yaml, images/left|right/<t_ns>.png,
// trajectory.csv, trajectory.tum, images.csv, observations.csv, sparse.ply). Unlike fathomd it
// never drops a pair: when the writer's slots are full the replay waits (offline, nothing is
// lost by waiting). OUT must be empty, missing, or hold a previous replay's output, which is
// replaced; anything else (a live survey, other files) is an error, nothing is deleted.
// Called on the replay's tracking thread.
class SurveySink : public ReplaySink {
 public:
  explicit SurveySink(const SurveySinkOptions& options = {});
  ~SurveySink() override;

  bool Begin(const ReplayContext& context, std::string* error) override;
  void OnFrame(const ReplayFrame& frame) override;
  bool End(std::string* error) override;
  bool WritesTrajectoryTum() const override { return true; }

  int pairs_saved() const { return pairs_saved_; }
  const CapturePolicyCounters& policy_counters() const { return recorder_.policy().counters(); }

 private:
  SurveySinkOptions options_;
  ReplayContext context_;
  std::unique_ptr<SurveyWriter> writer_;
  Guidance guidance_;
  SurveyRecorder recorder_;  // policy, new points, point statistics: as fathomd's SurveySaving
  Rigid3d cam0_from_cam1_;
  int pairs_saved_ = 0;
  int64_t frames_ = 0;
  double exposure_us_ = 0.0;
  double gain_db_ = 0.0;
  std::vector<StereoPoint> points_;
  std::vector<Observation> observations_;
  AnchoredPoses anchors_;  // every trajectory row's frame, for the poses corrected at close
};

// Clears OUT of a previous `fathom replay`'s files (the survey's and stats.json) so it can be
// written again; refuses a folder holding anything else. True when OUT is now empty or missing.
bool ClearPreviousReplay(const std::string& out_dir, std::string* error);

}  // namespace fathom
