#include "firmware/daemon/survey_saving.h"

#include "firmware/daemon/tracking_pipeline.h"
#include "firmware/web/web_server.h"

#include <spdlog/spdlog.h>

#include <mutex>

namespace fathom {

namespace {
constexpr double kSparseCheckpointS = 10.0;  // sparse.ply from the mirror this often
double Seconds(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double>(d).count();
}
}  // namespace

SurveySaving::SurveySaving(Parts parts) : parts_(std::move(parts)) {
  policy_.SetTargets(parts_.targets);
}

void SurveySaving::Attach(std::unique_ptr<SurveyWriter> writer) {
  writer_ = std::move(writer);
  opened_at_ = last_sparse_ = Clock::now();
  warned_stopped_ = false;
  policy_.Reset();
  new_points_.Reset();
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    parts_.stats->pairs_saved = 0;
    parts_.stats->saving_stopped = false;
    parts_.stats->saving_warning.clear();
  }
  parts_.mirror->ResetMultiplicity();
  if (parts_.web) parts_.web->ClearSavedPoses();
}

ActionResult SurveySaving::Detach() {
  ActionResult r;
  if (!writer_) return r;
  writer_->SetMapPoints(parts_.mirror->SparsePoints());
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    r.summary["pairs_saved"] = parts_.stats->pairs_saved;
    r.summary["frames_tracked"] = parts_.stats->frames_tracked;
    r.summary["times_lost"] = parts_.stats->times_lost;
  }
  r.summary["targets_left"] = policy_.RemainingTargets();
  r.writer = std::move(writer_);
  mark_pending_ = false;
  return r;
}

bool SurveySaving::OnFrame(const StereoFrame& frame, const FrameReport& report,
                           const GuidanceOutput& g, const Rigid3d& world_from_cam0, bool saving) {
  if (!writer_) return false;
  const bool saved = saving && report.Trusted() && SaveIfDue(frame, report, g, world_from_cam0);
  if (report.Trusted()) {
    writer_->AddFrame(MakeTrajectoryRow(frame.trigger_time_ns, world_from_cam0, report, g,
                                        frame.exposure_us, frame.gain_db, saved));
  }
  if (Seconds(Clock::now() - last_sparse_) > kSparseCheckpointS) {
    last_sparse_ = Clock::now();
    writer_->SetMapPoints(parts_.mirror->SparsePoints());
  }
  return saved;
}

void SurveySaving::CollectTrackedPoints(const FrameReport& report) {
  point_ids_.clear();
  point_pixels_.clear();
  point_depths_.clear();
  if (report.points == nullptr) return;
  for (const TrackedPoint& tp : *report.points) {
    if (tp.id == kNoId || tp.depth_m <= 0.0f) continue;
    point_ids_.push_back(tp.id);
    point_pixels_.emplace_back(tp.u, tp.v);
    point_depths_.push_back(tp.depth_m);
  }
}

bool SurveySaving::SaveIfDue(const StereoFrame& frame, const FrameReport& report,
                             const GuidanceOutput& g, const Rigid3d& world_from_cam0) {
  const RectifiedStereo& rect = parts_.pipeline->tracking_camera();
  CaptureInput cin;
  cin.t_ns = frame.trigger_time_ns;
  cin.world_from_cam0 = world_from_cam0;
  cin.guidance = g;
  // The overlap rule works in the tracking images (its N·GSD is the same in either).
  cin.width = rect.width;
  cin.height = rect.height;
  cin.focal_px = rect.focal_px;
  CollectTrackedPoints(report);
  cin.new_points = new_points_.CountOnNewSurface(
      point_ids_, point_pixels_, point_depths_,
      policy_.config().new_points_min_gsd_m * rect.focal_px, rect.width, rect.height);
  cin.requested = mark_pending_;
  if (!policy_.Decide(cin).save) return false;
  ImageRow row;
  row.t_ns = frame.trigger_time_ns;
  row.world_from_cam0 = world_from_cam0;
  row.world_from_cam1 = world_from_cam0 * parts_.rig.cam1_from_cam0.Inverse();
  row.median_distance_m = g.median_distance_m;
  row.median_gsd_m = g.median_gsd_m;
  row.exposure_us = frame.exposure_us;
  row.gain_db = frame.gain_db;
  observations_.clear();
  if (report.points != nullptr) {
    parts_.pipeline->AppendObservations(*report.points, row.t_ns, &observations_);
  }
  if (!writer_->SavePair(frame.left, frame.right, row, observations_)) return false;
  OnSaved(frame, g, world_from_cam0);
  return true;
}

void SurveySaving::OnSaved(const StereoFrame& frame, const GuidanceOutput& g,
                           const Rigid3d& world_from_cam0) {
  new_points_.MarkSaved(point_ids_);
  // Multiplicity: the saved pairs observing a point (sparse.ply), as fathom replay.
  parts_.mirror->CountSavedObservations(point_ids_);
  mark_pending_ = false;
  int pairs_saved;
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    pairs_saved = ++parts_.stats->pairs_saved;
  }
  if (parts_.web) {
    web::SavedPose pose;
    pose.id = static_cast<uint32_t>(pairs_saved);
    pose.t_s = frame.trigger_time_ns * 1e-9;
    pose.world_from_cam = world_from_cam0;
    pose.gsd_m = static_cast<float>(g.median_gsd_m);
    parts_.web->PublishSavedPose(pose);
  }
}

void SurveySaving::FillStatus(web::Status* st) {
  st->storage_left_s = 0;  // unknown until a survey has written for a while
  if (!writer_) return;
  const SurveyWriterStatus ws = writer_->status();
  st->drops.push_back({"writer", ws.pairs_dropped});
  // Time left at the survey's average saving rate so far (pauses included).
  const double elapsed_s = Seconds(Clock::now() - opened_at_);
  if (ws.bytes_written > 0 && elapsed_s >= 5.0) {
    st->storage_left_s = st->storage_free_bytes / (ws.bytes_written / elapsed_s);
  }
  st->saving_stopped = ws.saving_stopped;
  st->saving_warning = ws.warning;
  if (ws.saving_stopped && !warned_stopped_) {
    warned_stopped_ = true;
    spdlog::error("fathomd: SAVING STOPPED in survey {}: {}", writer_->dir(), ws.warning);
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    parts_.stats->saving_stopped = true;
    parts_.stats->saving_warning = ws.warning;
  }
}

}  // namespace fathom
