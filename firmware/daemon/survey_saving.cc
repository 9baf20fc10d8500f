#include "firmware/daemon/survey_saving.h"

#include "firmware/daemon/tracking_pipeline.h"
#include "firmware/web/web_server.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <mutex>

namespace fathom {

namespace {
constexpr double kSparseCheckpointS = 10.0;  // sparse.ply from the mirror this often
double Seconds(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double>(d).count();
}
}  // namespace

SurveySaving::SurveySaving(Parts parts) : parts_(std::move(parts)) {
  recorder_.policy().SetTargets(parts_.targets);
}

void SurveySaving::Attach(std::unique_ptr<SurveyWriter> writer) {
  writer_ = std::move(writer);
  opened_at_ = last_sparse_ = Clock::now();
  warned_stopped_ = false;
  recorder_.Reset();
  anchors_.Clear();
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    parts_.stats->pairs_saved = 0;
    parts_.stats->pairs_durable = 0;
    parts_.stats->saving_stopped = false;
    parts_.stats->saving_warning.clear();
  }
  parts_.mirror->ResetMultiplicity();
  if (parts_.web) parts_.web->ClearSavedPoses();
}

ActionResult SurveySaving::Detach() {
  ActionResult r;
  if (!writer_) return r;
  writer_->SetMapPoints(SparsePoints());
  {
    StereoSlam& slam = parts_.pipeline->slam();
    std::lock_guard lock(slam.map().mutex());
    r.corrections = anchors_.CorrectionsByKey(slam.map());
  }
  anchors_.Clear();
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    r.summary["pairs_saved"] = parts_.stats->pairs_saved;
    r.summary["frames_tracked"] = parts_.stats->frames_tracked;
    r.summary["times_lost"] = parts_.stats->times_lost;
  }
  r.summary["targets_left"] = recorder_.policy().RemainingTargets();
  r.summary["held_blurred"] = recorder_.policy().counters().held_blurred;
  r.summary["held_low_confidence"] = recorder_.policy().counters().held_low_confidence;
  r.writer = std::move(writer_);
  mark_pending_ = false;
  return r;
}

std::vector<SparsePoint> SurveySaving::SparsePoints() const {
  std::vector<SparsePoint> points = parts_.mirror->SparsePoints();
  recorder_.FillSparse(parts_.pipeline->PhotoFocalPx(), guidance_, &points);
  std::sort(points.begin(), points.end(),
            [](const SparsePoint& a, const SparsePoint& b) { return a.id < b.id; });
  return points;
}

bool SurveySaving::OnFrame(const StereoFrame& frame, const FrameReport& report,
                           const GuidanceOutput& g, const Rigid3d& world_from_cam0, bool saving) {
  if (!writer_) return false;
  if (report.Trusted()) recorder_.Observe(report);
  const bool saved = saving && report.Trusted() && SaveIfDue(frame, report, g, world_from_cam0);
  if (report.Trusted()) {
    writer_->AddFrame(MakeTrajectoryRow(frame.trigger_time_ns, world_from_cam0, report, g,
                                        frame.exposure_us, frame.gain_db, saved));
    anchors_.Add(report, frame.trigger_time_ns);
  }
  if (Seconds(Clock::now() - last_sparse_) > kSparseCheckpointS) {
    last_sparse_ = Clock::now();
    writer_->SetMapPoints(SparsePoints());
  }
  return saved;
}

bool SurveySaving::SaveIfDue(const StereoFrame& frame, const FrameReport& report,
                             const GuidanceOutput& g, const Rigid3d& world_from_cam0) {
  const CaptureDecision decision = recorder_.Decide(
      frame.trigger_time_ns, world_from_cam0, g, parts_.pipeline->tracking_camera(), mark_pending_);
  if (!decision.save) return false;
  const ImageRow row = recorder_.MakeImageRow(frame.trigger_time_ns, world_from_cam0,
                                              parts_.rig.cam1_from_cam0.Inverse(), g,
                                              frame.exposure_us, frame.gain_db, decision);
  observations_.clear();
  if (report.points != nullptr) {
    parts_.pipeline->AppendObservations(*report.points, row.t_ns, &observations_);
  }
  if (!writer_->SavePair(frame.left, frame.right, row, observations_)) return false;
  OnSaved(frame, g, world_from_cam0, decision);
  return true;
}

void SurveySaving::OnSaved(const StereoFrame& frame, const GuidanceOutput& g,
                           const Rigid3d& world_from_cam0, const CaptureDecision& decision) {
  recorder_.OnSaved(g, decision);
  // Multiplicity and speed class at capture for the viewers' dots (sparse.ply's come from
  // the recorder).
  parts_.mirror->CountSavedObservations(recorder_.point_ids(), g.speed_class);
  if (decision.reason == CaptureReason::kRequested) mark_pending_ = false;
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
  // Only what the writer has fsynced counts as durable (not what is queued for it).
  st->pairs_durable = static_cast<int>(ws.pairs_written);
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    parts_.stats->pairs_durable = st->pairs_durable;
  }
  if (ws.saving_stopped && !warned_stopped_) {
    warned_stopped_ = true;
    spdlog::error("fathomd: SAVING STOPPED in survey {}: {}", writer_->dir(), ws.warning);
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    parts_.stats->saving_stopped = true;
    parts_.stats->saving_warning = ws.warning;
  }
}

}  // namespace fathom
