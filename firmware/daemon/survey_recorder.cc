#include "firmware/daemon/survey_recorder.h"

#include <string>

namespace fathom {

void SurveyRecorder::Reset() {
  policy_.Reset();
  new_points_.Reset();
  marks_ = 0;
  point_ids_.clear();
  point_pixels_.clear();
  point_depths_.clear();
  stats_.clear();
}

void SurveyRecorder::Observe(const FrameReport& report) {
  point_ids_.clear();
  point_pixels_.clear();
  point_depths_.clear();
  if (report.points == nullptr) return;
  for (const TrackedPoint& tp : *report.points) {
    if (tp.id == kNoId || tp.depth_m <= 0.0f) continue;
    const auto id = static_cast<uint64_t>(tp.id);
    point_ids_.push_back(id);
    point_pixels_.emplace_back(tp.u, tp.v);
    point_depths_.push_back(tp.depth_m);
    PointStats& s = stats_[id];
    s.depth_sum_m += tp.depth_m;
    ++s.depth_count;
  }
}

CaptureDecision SurveyRecorder::Decide(int64_t t_ns, const Rigid3d& world_from_cam0,
                                       const GuidanceOutput& g, const RectifiedStereo& tracking,
                                       bool requested) {
  CaptureInput cin;
  cin.t_ns = t_ns;
  cin.world_from_cam0 = world_from_cam0;
  cin.guidance = g;
  cin.width = tracking.width;
  cin.height = tracking.height;
  cin.focal_px = tracking.focal_px;
  cin.new_points = new_points_.CountOnNewSurface(
      point_ids_, point_pixels_, point_depths_,
      policy_.config().new_points_min_gsd_m * tracking.focal_px, tracking.width, tracking.height);
  cin.requested = requested;
  return policy_.Decide(cin);
}

ImageRow SurveyRecorder::MakeImageRow(int64_t t_ns, const Rigid3d& world_from_cam0,
                                      const Rigid3d& cam0_from_cam1, const GuidanceOutput& g,
                                      double exposure_us, double gain_db,
                                      const CaptureDecision& decision) {
  ImageRow row;
  row.t_ns = t_ns;
  row.world_from_cam0 = world_from_cam0;
  row.world_from_cam1 = world_from_cam0 * cam0_from_cam1;
  row.median_distance_m = g.median_distance_m;
  row.median_gsd_m = g.median_gsd_m;
  row.exposure_us = exposure_us;
  row.gain_db = gain_db;
  row.reason = CaptureReasonName(decision.reason);
  row.label = decision.reason == CaptureReason::kRequested ? "mark-" + std::to_string(marks_ + 1)
                                                           : decision.targets_taken;
  return row;
}

void SurveyRecorder::OnSaved(const GuidanceOutput& g, const CaptureDecision& decision) {
  if (decision.reason == CaptureReason::kRequested) ++marks_;
  new_points_.MarkSaved(point_ids_);
  for (const uint64_t id : point_ids_) {
    PointStats& s = stats_[id];
    ++s.multiplicity;
    s.speed_class = g.speed_class;
  }
}

void SurveyRecorder::FillSparse(double focal_px, const GuidanceConfig& guidance,
                                std::vector<SparsePoint>* points) const {
  for (SparsePoint& p : *points) {
    p.mean_gsd_m = 0.0f;
    p.multiplicity = 0;
    p.gsd_class = GsdClass::kUnknown;
    const PointStats* s = Stats(p.id);
    if (s == nullptr || s->depth_count == 0 || focal_px <= 0.0) continue;
    p.mean_gsd_m = static_cast<float>(s->depth_sum_m / s->depth_count / focal_px);
    p.multiplicity = s->multiplicity;
    p.gsd_class = ClassifyGsd(p.mean_gsd_m, guidance);
  }
}

const SurveyRecorder::PointStats* SurveyRecorder::Stats(uint64_t id) const {
  const auto it = stats_.find(id);
  return it == stats_.end() ? nullptr : &it->second;
}

SparseFilterOptions SparseFilterFromConfig(const SurveyConfig& survey) {
  SparseFilterOptions o;
  o.enabled = survey.sparse.filter;
  o.min_pairs = survey.sparse.min_pairs;
  o.min_parallax_deg = survey.sparse.min_parallax_deg;
  o.max_error_px = survey.sparse.max_error_px;
  return o;
}

}  // namespace fathom
