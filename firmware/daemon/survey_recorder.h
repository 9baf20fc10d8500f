// SurveyRecorder: the per-frame survey bookkeeping fathomd (SurveySaving) and `fathom replay`
// (SurveySink) share, so a live survey and a replay of the same frames write the same files.
// One instance per open survey, called from the one thread that tracks (fathomd's tracking
// thread, the replay's loop); not thread-safe.
#pragma once

#include "firmware/app/config.h"
#include "firmware/guidance/capture_policy.h"
#include "firmware/guidance/guidance.h"
#include "firmware/survey/sparse_filter.h"
#include "firmware/survey/survey_format.h"
#include "slam/camera/rectification.h"
#include "slam/track/publisher.h"

#include <Eigen/Core>

#include <cstdint>
#include <span>
#include <unordered_map>
#include <vector>

namespace fathom {

class SurveyRecorder {
 public:
  // What the survey knows of one map point.
  struct PointStats {
    double depth_sum_m = 0.0;  // over the trusted frames tracking it (its observations)
    uint32_t depth_count = 0;
    uint32_t multiplicity = 0;                      // saved pairs observing it
    SpeedClass speed_class = SpeedClass::kUnknown;  // at the last saved pair observing it
  };

  CapturePolicy& policy() { return policy_; }
  const CapturePolicy& policy() const { return policy_; }

  // A new survey: the policy, the new-point counter, the point statistics and the marks.
  void Reset();
  // One trusted frame: its tracked map points (ids, left-image pixels, depths into the means).
  void Observe(const FrameReport& report);
  // The capture policy on this frame (Observe first). `tracking` is the tracking images' camera
  // (the overlap rule's N·GSD is the same in either resolution); `requested`: a mark pending.
  CaptureDecision Decide(int64_t t_ns, const Rigid3d& world_from_cam0, const GuidanceOutput& g,
                         const RectifiedStereo& tracking, bool requested);
  // images.csv's row for a pair the decision saves: poses, guidance figures, reason and label
  // (a mark is labelled mark-1, mark-2, ... in the order of the survey's marks).
  ImageRow MakeImageRow(int64_t t_ns, const Rigid3d& world_from_cam0, const Rigid3d& cam0_from_cam1,
                        const GuidanceOutput& g, double exposure_us, double gain_db,
                        const CaptureDecision& decision);
  // The pair of the last Decide was written: its points are in the survey, their multiplicity
  // and speed class at capture follow.
  void OnSaved(const GuidanceOutput& g, const CaptureDecision& decision);

  // This frame's tracked map points (after Observe).
  std::span<const uint64_t> point_ids() const { return point_ids_; }
  // Fills mean_gsd_m (mean depth over the observations / f), multiplicity and GSD class of
  // `points` (ids and positions set by the caller; points never observed keep 0 / unknown).
  void FillSparse(double focal_px, const GuidanceConfig& guidance,
                  std::vector<SparsePoint>* points) const;
  const PointStats* Stats(uint64_t id) const;

 private:
  CapturePolicy policy_;
  NewPointCounter new_points_;
  int marks_ = 0;
  std::vector<uint64_t> point_ids_;
  std::vector<Eigen::Vector2f> point_pixels_;
  std::vector<float> point_depths_;  // the new-points rule leaves out points nearer than the range
  std::unordered_map<uint64_t, PointStats> stats_;
};

// fathom.yaml's survey.sparse.* as the writer's filter options (fathomd and `fathom replay`).
SparseFilterOptions SparseFilterFromConfig(const SurveyConfig& survey);

}  // namespace fathom
