#include "firmware/daemon/tracking_loop.h"

#include "firmware/daemon/system_monitor.h"
#include "firmware/daemon/tracking_pipeline.h"
#include "firmware/daemon/wire.h"
#include "firmware/web/web_server.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <mutex>

namespace fathom {
namespace {

using std::chrono::milliseconds;
constexpr double kIdleLostNewMapS = 3.0;  // lost this long with no survey open: a new map

double Seconds(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double>(d).count();
}
float Ms(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<float, std::milli>(d).count();
}

}  // namespace

TrackingLoop::TrackingLoop(Parts parts)
    : parts_(std::move(parts)),
      saving_(
          {parts_.rig, parts_.pipeline, parts_.mirror, parts_.stats, parts_.web, parts_.targets}) {
  status_period_s_ = 1.0 / std::max(1.0, parts_.config->web.status_rate_hz);
  if (parts_.config->web.thumbnail_rate_hz > 0) {
    thumb_period_s_ = 1.0 / parts_.config->web.thumbnail_rate_hz;
  }
}

void TrackingLoop::Run() {
  fps_window_start_ = Clock::now();
  while (true) {
    parts_.heartbeat->fetch_add(1);
    ApplyActions();
    auto item = parts_.capture_queue->Pop(milliseconds(100));
    if (!item) {
      if (parts_.capture_queue->closed()) break;
      continue;
    }
    if (Decimated()) continue;
    TakeSettings();
    Step(*item);
  }
  // Stopping: whatever the control side handed over last, then close the survey cleanly.
  parts_.actions->Close();
  ApplyActions();
  ActionResult r = saving_.Detach();
  if (r.writer) {
    const std::string dir = r.writer->dir();
    r.writer->Close(r.summary, &r.corrections);
    spdlog::info("fathomd: survey closed: {}", dir);
  }
}

void TrackingLoop::ApplyActions() {
  while (auto a = parts_.actions->TryPop()) Apply(*a);
}

void TrackingLoop::Apply(TrackingAction& a) {
  ActionResult result;
  switch (a.kind) {
    case TrackingAction::Kind::kAttachSurvey:
      saving_.Attach(std::move(a.writer));
      break;
    case TrackingAction::Kind::kDetachSurvey:
      result = saving_.Detach();
      break;
    case TrackingAction::Kind::kMark:
      saving_.Mark();
      break;
    case TrackingAction::Kind::kLoadMap:
      ApplyLoadedMap(a);
      break;
  }
  a.done.set_value(std::move(result));
}

bool TrackingLoop::Decimated() {
  ++frame_counter_;
  const int skip = parts_.decimation->load();
  if (skip <= 1 || frame_counter_ % skip == 0) return false;
  std::lock_guard<std::mutex> lock(parts_.stats->mutex);
  ++parts_.stats->frames_skipped;
  return true;
}

void TrackingLoop::TakeSettings() {
  LiveSettings s;
  if (!parts_.control->TakeSettings(&seen_settings_version_, &s)) return;
  guidance_.set_config(s.guidance);
  saving_.set_config(s.capture);
  saving_.set_guidance(s.guidance);
  exposure_.set_config(s.exposure);
}

void TrackingLoop::Step(const StereoFrame& frame) {
  Times t;
  t.start = Clock::now();
  const bool saving = parts_.control->Survey().saving;
  ToGrey(frame.left, &grey_[0]);
  ToGrey(frame.right, &grey_[1]);
  t.grey = Clock::now();
  const FrameReport& report = parts_.pipeline->Process(grey_[0], grey_[1], frame.trigger_time_ns);
  t.tracked = Clock::now();
  const Rigid3d world_from_cam0 = parts_.pipeline->WorldFromCam0(report);
  if (report.Trusted()) parts_.mirror->SetLatestPose(report.cam_from_world);

  const GuidanceOutput g = Guide(frame, report, world_from_cam0);
  Expose(frame, g);
  saving_.OnFrame(frame, report, g, world_from_cam0, saving);
  t.saved = Clock::now();

  Count(report, t);
  const web::Status st = BuildStatus(frame, report, g, world_from_cam0);
  Publish(st, t.saved);
  PublishThumbnail(frame, t.saved);
  WatchLoss(report, t.saved);
}

// Guidance on every stereo-matched point of the frame.
GuidanceOutput TrackingLoop::Guide(const StereoFrame& frame, const FrameReport& report,
                                   const Rigid3d& world_from_cam0) {
  const StereoFeatures& features = parts_.pipeline->features();
  points_.clear();
  for (int i = 0; i < features.left.size(); ++i) {
    if (!features.HasDepth(i)) continue;
    points_.push_back(
        {features.left.keypoints[i].x, features.left.keypoints[i].y, features.depth[i]});
  }
  classes_.resize(points_.size());
  GuidanceInput gin;
  gin.t_ns = frame.trigger_time_ns;
  gin.world_from_cam0 = world_from_cam0;
  gin.state = report.state;
  gin.confidence = report.confidence;
  gin.points = points_;
  gin.exposure_us = frame.exposure_us;
  gin.gain_db = frame.gain_db;
  // GSD, blur and the metering depth range are about the saved photographs' pixels.
  gin.focal_px = parts_.pipeline->PhotoFocalPx();
  gin.width = parts_.rig.cameras[0].width;
  gin.height = parts_.rig.cameras[0].height;
  const GuidanceOutput g = guidance_.Update(gin, classes_);
  if (!report.Trusted()) guidance_.Reset();
  return g;
}

// Exposure on the object: patches around in-range stereo points.
void TrackingLoop::Expose(const StereoFrame& frame, const GuidanceOutput& g) {
  const double f = parts_.pipeline->PhotoFocalPx();
  const cv::Mat& left_rect = parts_.pipeline->rectified(0);
  const Image meter_image =
      Image::Wrap(left_rect.data, left_rect.cols, left_rect.rows,
                  static_cast<int>(left_rect.step[0]), PixelFormat::kMono8, nullptr);
  const MeterResult meter = MeterImage(meter_image, points_, guidance_.config().gsd_min_m * f,
                                       guidance_.config().gsd_max_m * f, MeteringMode::kObject);
  ExposureInput ein;
  ein.meter = meter;
  ein.exposure_us = frame.exposure_us;
  ein.gain_db = frame.gain_db;
  ein.has_speed = g.has_speed;
  ein.speed_mps = g.speed_mps;
  ein.angular_rate_radps = g.angular_rate_radps;
  ein.gsd_m = g.median_gsd_m;
  ein.focal_px = f;
  const ExposureCommand ecmd = exposure_.Update(ein);
  if (ecmd.changed) {
    parts_.source->SetExposure(ecmd.exposure_us);
    parts_.source->SetGain(ecmd.gain_db);
  }
}

// The loop closer's counters now (taken under its own lock, not DaemonStats').
static LoopCounts ReadLoopCounts(StereoSlam& slam) {
  LoopCounts c;
  const LoopCloser* closer = slam.loop_closer();
  if (closer == nullptr) return c;
  const LoopCloserStats l = closer->Stats();
  c.enabled = true;
  c.detected = l.detected;
  c.verified = l.verified;
  c.rejected_drift = l.rejected_drift;
  c.rejected_consistency = l.rejected_consistency;
  c.applied = l.applied;
  c.corrections = l.corrections;
  c.last_join_error_after_m = l.last_join_error_after_m;
  return c;
}

void TrackingLoop::Count(const FrameReport& report, const Times& t) {
  ++fps_frames_;
  const double window_s = Seconds(t.saved - fps_window_start_);
  const TrackingTimings& timings = parts_.pipeline->timings();
  const bool once_a_second = window_s >= 1.0;
  const LoopCounts loops = once_a_second ? ReadLoopCounts(parts_.pipeline->slam()) : LoopCounts();
  DaemonStats& s = *parts_.stats;
  std::lock_guard<std::mutex> lock(s.mutex);
  if (once_a_second) s.loops = loops;
  ++s.frames_in;
  if (report.Trusted()) ++s.frames_tracked;
  if (report.state == TrackingState::kLost && s.tracking_ok) ++s.times_lost;
  if (report.state == TrackingState::kRelocalized) ++s.relocalizations;
  s.tracking_ok = report.Trusted();
  if (once_a_second) {
    s.fps = fps_frames_ / window_s;
    fps_frames_ = 0;
    fps_window_start_ = t.saved;
  }
  s.t_grey.Add(Ms(t.grey - t.start));
  s.t_rectify.Add(timings.rectify_ms);
  s.t_features.Add(timings.features_ms);
  s.t_track.Add(timings.track_ms);
  s.t_guidance.Add(Ms(t.saved - t.tracked));
  s.t_frame.Add(Ms(t.saved - t.start));
}

web::Status TrackingLoop::BuildStatus(const StereoFrame& frame, const FrameReport& report,
                                      const GuidanceOutput& g, const Rigid3d& world_from_cam0) {
  web::Status st;
  st.t_s = frame.trigger_time_ns * 1e-9;
  st.pose_valid = report.Trusted();
  st.world_from_cam = world_from_cam0;
  st.gsd_m = g.median_gsd_m;
  st.gsd_class = ToWire(g.gsd_class);
  st.distance_m = g.median_distance_m;
  st.speed_mps = g.speed_mps;
  st.v_max_mps = g.v_max_mps;
  st.speed_class = ToWire(g.speed_class);
  st.blur_px = g.blur_px;
  st.angular_rate_radps = g.angular_rate_radps;
  st.exposure_us = frame.exposure_us;
  st.gain_db = frame.gain_db;
  SetStatusSettings(guidance_.config(), saving_.config(), exposure_.config(), &st);
  st.confidence = report.confidence;
  st.tracked_points = report.num_inliers;
  st.targets_left = saving_.RemainingTargets();
  const CaptureCounters cc = parts_.source->Counters();
  {
    const DaemonStats& s = *parts_.stats;
    std::lock_guard<std::mutex> lock(s.mutex);
    st.pairs_saved = s.pairs_saved;
    st.pairs_durable = s.pairs_durable;
    st.loops_closed = static_cast<int>(s.loops.applied);
    st.storage_free_bytes = static_cast<double>(s.system.storage_free_bytes);
    st.temperature_c = s.system.has_temperature ? s.system.cpu_temp_c : 0.0;
    st.throttled = s.system.has_throttle_flags && s.system.throttled_now();
    st.fps = s.fps;
    st.stage_ms = {{"grey", s.t_grey.last()},         {"rectify", s.t_rectify.last()},
                   {"features", s.t_features.last()}, {"track", s.t_track.last()},
                   {"guidance", s.t_guidance.last()}, {"frame", s.t_frame.last()}};
    st.drops = {{"capture_queue", parts_.capture_queue->stats().dropped},
                {"camera", cc.dropped},
                {"thermal_skip", static_cast<uint64_t>(s.frames_skipped)}};
  }
  saving_.FillStatus(&st);
  st.clock_synced = ClockSynchronised();
  const SurveyView survey = parts_.control->Survey();
  st.state = std::string(SurveyStateName(survey.state));
  if (report.state == TrackingState::kLost) st.state = "lost";
  if (report.state == TrackingState::kRelocalized) st.state = "relocalising";
  st.survey = survey.name;
  // Live sources stamp the trigger on CLOCK_MONOTONIC (steady_clock here): its age gives the
  // trigger in Unix ms, which a phone on this clock can subtract from its receipt time.
  // Replays stamp dataset time: unknown (0).
  const double trigger_age_ms =
      std::chrono::duration<double, std::milli>(Clock::now().time_since_epoch()).count() -
      frame.trigger_time_ns * 1e-6;
  st.t_trigger_ms =
      trigger_age_ms >= 0 && trigger_age_ms < 10000 ? web::UnixMs() - trigger_age_ms : 0;
  return st;
}

// The phone's view: status at its rate.
void TrackingLoop::Publish(const web::Status& st, Clock::time_point now) {
  bool due = false;
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    parts_.stats->last_status = st;
    if (Seconds(now - parts_.stats->last_status_time) >= status_period_s_ * 0.9) {
      parts_.stats->last_status_time = now;
      due = true;
    }
  }
  if (due && parts_.web) parts_.web->PublishStatus(st);
}

// A thumbnail at its rate (≤ 2 Hz), with the stereo points in their GSD colours.
void TrackingLoop::PublishThumbnail(const StereoFrame& frame, Clock::time_point now) {
  if (!parts_.web || Seconds(now - last_thumb_) < thumb_period_s_) return;
  last_thumb_ = now;
  const cv::Mat& left_rect = parts_.pipeline->rectified(0);
  const double scale = 320.0 / std::max(1, left_rect.cols);
  cv::resize(left_rect, thumb_, cv::Size(), scale, scale, cv::INTER_AREA);
  cv::cvtColor(thumb_, thumb_bgr_, cv::COLOR_GRAY2BGR);
  for (size_t i = 0; i < points_.size(); ++i) {
    const cv::Scalar colour = classes_[i] == GsdClass::kTooClose  ? cv::Scalar(255, 80, 0)
                              : classes_[i] == GsdClass::kInRange ? cv::Scalar(0, 200, 0)
                                                                  : cv::Scalar(0, 0, 255);
    cv::circle(thumb_bgr_, cv::Point2f(points_[i].u * scale, points_[i].v * scale), 2, colour,
               cv::FILLED);
  }
  static const std::vector<int> kJpegParams = {cv::IMWRITE_JPEG_QUALITY, 70};
  if (cv::imencode(".jpg", thumb_bgr_, jpeg_, kJpegParams)) {
    parts_.web->PublishThumbnail(jpeg_, frame.trigger_time_ns * 1e-9);
  }
}

// Lost while no survey is open, in a map of our own: finding it again is worth nothing (the
// rig may have been carried anywhere), so a new map starts from the next good pair. A
// survey's map, or one loaded to continue a survey, is only ever relocalised against.
void TrackingLoop::WatchLoss(const FrameReport& report, Clock::time_point now) {
  if (report.state != TrackingState::kLost) {
    lost_since_ = Clock::time_point{};
  } else if (lost_since_ == Clock::time_point{}) {
    lost_since_ = now;
  } else if (Seconds(now - lost_since_) >= kIdleLostNewMapS && IdleInOwnMap()) {
    StartNewMap(Seconds(now - lost_since_));
    lost_since_ = Clock::time_point{};
  }
}

// The checked map replaces the live one; the viewers get it afresh.
void TrackingLoop::ApplyLoadedMap(const TrackingAction& a) {
  const Rigid3d hint = parts_.mirror->LatestPose();
  // Local mapping is idle once LoadMap returns: no update of the old map can follow.
  parts_.pipeline->slam().LoadMap(*a.map, hint);
  saving_.MapReplaced();
  parts_.mirror->Clear();
  if (parts_.web) parts_.web->ClearMap();
  MapUpdate update;
  {
    Map& map = parts_.pipeline->slam().map();
    std::lock_guard lock(map.mutex());
    for (const auto& [id, p] : map.points()) {
      update.point_positions.emplace_back(id, p->position_world.cast<float>());
    }
    for (const auto& [id, k] : map.keyframes()) {
      update.keyframe_poses.emplace_back(id, k->cam_from_world);
    }
  }
  parts_.publish_map(update);
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    ++parts_.stats->maps_loaded;
    parts_.stats->loaded_map = a.name;
  }
  spdlog::info("fathomd: map loaded: {} ({} keyframes, {} points); relocalising", a.name,
               a.map->keyframes.size(), a.map->points.size());
}

// No survey open and the map is not a loaded one.
bool TrackingLoop::IdleInOwnMap() const {
  if (parts_.control->Survey().open) return false;
  std::lock_guard<std::mutex> lock(parts_.stats->mutex);
  return parts_.stats->loaded_map.empty();
}

// The map is dropped and the next pair with enough stereo matches starts a new one; the
// viewers get an empty map (the new points follow as usual).
void TrackingLoop::StartNewMap(double lost_s) {
  parts_.pipeline->slam().Reset();  // local mapping is idle once it returns
  parts_.mirror->Clear();
  if (parts_.web) parts_.web->ClearMap();
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    ++parts_.stats->new_maps;
  }
  spdlog::warn("fathomd: lost for {:.1f} s with no survey open: starting a new map", lost_s);
}

}  // namespace fathom
