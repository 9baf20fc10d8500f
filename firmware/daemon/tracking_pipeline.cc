#include "firmware/daemon/tracking_pipeline.h"

#include <chrono>

namespace fathom {
namespace {

using Clock = std::chrono::steady_clock;

float Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<float, std::milli>(b - a).count();
}

}  // namespace

std::unique_ptr<TrackingPipeline> TrackingPipeline::Create(const RigCalibration& rig,
                                                           const TrackingPipelineOptions& options,
                                                           SlamPublisher* publisher,
                                                           std::string* error) {
  std::unique_ptr<TrackingPipeline> p(new TrackingPipeline());
  RectificationOptions rect_options;
  const int width = rig.cameras[0].width;
  if (options.tracking_width > 0 && options.tracking_width < width) {
    rect_options.tracking_scale = static_cast<double>(options.tracking_width) / width;
  }
  if (!StereoRectifier::Create(rig, rect_options, &p->rectifier_, error)) return nullptr;
  const RectifiedStereo& rect = p->rectifier_.Rectified(RectifiedResolution::kTracking);

  OrbOptions orb;
  orb.num_features = options.features;
  orb.num_levels = options.pyramid_levels;
  orb.scale_factor = static_cast<float>(options.scale_factor);
  StereoGeometry geometry;
  geometry.fx = rect.focal_px;
  geometry.baseline_m = rect.baseline_m;
  geometry.cx_offset_px = rect.CxOffsetPx();
  p->front_end_ = std::make_unique<StereoFrontEnd>(orb, geometry, StereoMatcherOptions(),
                                                   options.parallel_front_end);

  StereoIntrinsics camera;
  camera.fx = camera.fy = rect.focal_px;
  camera.cx = rect.cx[0];
  camera.cy = rect.cy;
  camera.baseline_m = rect.baseline_m;
  camera.width = rect.width;
  camera.height = rect.height;
  StereoSlamOptions slam_options;
  slam_options.map.num_levels = orb.num_levels;
  slam_options.map.scale_factor = orb.scale_factor;
  // ORB-SLAM's rule for stereo: depth is trusted out to 40 baselines.
  slam_options.tracker.close_depth_m = 40.0 * rect.baseline_m;
  slam_options.mapper.close_depth_m = 40.0 * rect.baseline_m;
  slam_options.threaded_mapping = options.threaded_mapping;
  p->slam_ = std::make_unique<StereoSlam>(camera, rect.CxOffsetPx(), slam_options, publisher);
  // World = cam0's frame at the first pair: rect0_from_world = rect0_from_cam0.
  const Rigid3d rect0_from_cam0(Eigen::Matrix3d(p->rectifier_.RectFromCam(0)),
                                Eigen::Vector3d::Zero());
  p->cam0_from_rect0_ = rect0_from_cam0.Inverse();
  p->slam_->SetInitialPose(rect0_from_cam0);
  return p;
}

TrackingPipeline::~TrackingPipeline() {
  if (slam_) slam_->Finish();
}

const FrameReport& TrackingPipeline::Process(const cv::Mat& grey_left, const cv::Mat& grey_right,
                                             int64_t t_ns) {
  const auto a = Clock::now();
  const bool ok =
      rectifier_.Rectify(0, grey_left, &rectified_[0], RectifiedResolution::kTracking) &&
      rectifier_.Rectify(1, grey_right, &rectified_[1], RectifiedResolution::kTracking);
  const auto b = Clock::now();
  if (!ok) {
    report_ = FrameReport();
    report_.t_ns = t_ns;
    report_.state = TrackingState::kLost;
    return report_;
  }
  timings_.rectify_ms = Ms(a, b);
  return ProcessRectified(rectified_[0], rectified_[1], t_ns);
}

const FrameReport& TrackingPipeline::ProcessRectified(const cv::Mat& left, const cv::Mat& right,
                                                      int64_t t_ns) {
  const auto b = Clock::now();
  front_end_->Process(left, right, &features_);
  const auto c = Clock::now();
  report_ = slam_->Process(features_, t_ns);
  const auto d = Clock::now();
  timings_.features_ms = Ms(b, c);
  timings_.track_ms = Ms(c, d);
  return report_;
}

bool TrackingPipeline::PointInCam0(const TrackedPoint& point, Eigen::Vector3d* p_cam0) const {
  if (point.depth_m <= 0.0f) return false;
  const RectifiedStereo& rect = tracking_camera();
  const Eigen::Vector3d p_rect0((point.u - rect.cx[0]) / rect.focal_px * point.depth_m,
                                (point.v - rect.cy) / rect.focal_px * point.depth_m, point.depth_m);
  *p_cam0 = rectifier_.RectFromCam(0).transpose() * p_rect0;
  return true;
}

void TrackingPipeline::AppendObservations(const std::vector<TrackedPoint>& points, int64_t t_ns,
                                          std::vector<Observation>* out) const {
  const RigCalibration& calibration = rig();
  for (const TrackedPoint& tp : points) {
    Eigen::Vector3d p0;
    if (tp.id == kNoId || !PointInCam0(tp, &p0)) continue;
    for (int cam = 0; cam < 2; ++cam) {
      const Eigen::Vector3d p = cam == 0 ? p0 : calibration.cam1_from_cam0 * p0;
      Eigen::Vector2d uv;
      if (!calibration.cameras[cam].Project(p, &uv) || !calibration.cameras[cam].InImage(uv)) {
        continue;
      }
      out->push_back({t_ns, static_cast<uint64_t>(tp.id), static_cast<uint8_t>(cam),
                      static_cast<float>(uv.x()), static_cast<float>(uv.y())});
    }
  }
}

}  // namespace fathom
