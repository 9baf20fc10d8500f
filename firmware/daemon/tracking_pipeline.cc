#include "firmware/daemon/tracking_pipeline.h"

#include "firmware/guidance/guidance.h"

#include <bit>
#include <chrono>
#include <unordered_map>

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
  rect_options.fisheye_hfov_deg = options.fisheye_hfov_deg;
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
  slam_options.loop_closing = options.loop_closing;
  slam_options.revisit_defer_s = options.revisit_defer_s;
  slam_options.tracker.reject_moving_points = options.reject_moving_points;
  slam_options.tracker.near_point_ratio = static_cast<float>(options.near_point_ratio);
  slam_options.max_mapping_lag_keyframes = options.max_mapping_lag_keyframes;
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
  const cv::Mat* raw[2] = {&grey_left, &grey_right};
  for (int i = 0; i < 2; ++i) {
    const CameraModel& camera = rig().cameras[i];
    if (raw[i]->type() != CV_8UC1 || raw[i]->cols != camera.width ||
        raw[i]->rows != camera.height) {
      report_ = FrameReport();
      report_.t_ns = t_ns;
      report_.state = TrackingState::kLost;
      return report_;
    }
  }
  // Each image is rectified straight into its pyramid's level 0 (the right one on the front
  // end's worker thread), which saves a copy of both full-size images.
  const RectifiedStereo& rect = tracking_camera();
  double rectify_ms[2] = {0.0, 0.0};  // each written by the thread that rectifies that camera
  const auto a = Clock::now();
  front_end_->Process(
      cv::Size(rect.width, rect.height),
      [&](int camera, cv::Mat* image) {
        const auto start = Clock::now();
        rectifier_.Rectify(camera, *raw[camera], image, RectifiedResolution::kTracking);
        rectify_ms[camera] = Ms(start, Clock::now());
      },
      &features_);
  const auto b = Clock::now();
  report_ = slam_->Process(features_, t_ns);
  const auto c = Clock::now();
  timings_.rectify_ms = static_cast<float>(rectify_ms[0] + rectify_ms[1]);
  timings_.features_ms = static_cast<float>(Ms(a, b) - rectify_ms[0]);
  timings_.track_ms = Ms(b, c);
  return report_;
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

const cv::Mat& TrackingPipeline::rectified(int i) const {
  static const cv::Mat kEmpty;
  const ImagePyramid& pyramid = (i == 0 ? features_.left : features_.right).pyramid;
  return pyramid.num_levels() > 0 ? pyramid.level(0) : kEmpty;
}

bool TrackingPipeline::PointInCam0(const TrackedPoint& point, Eigen::Vector3d* p_cam0) const {
  if (point.depth_m <= 0.0f) return false;
  const RectifiedStereo& rect = tracking_camera();
  const Eigen::Vector3d p_rect0((point.u - rect.cx[0]) / rect.focal_px * point.depth_m,
                                (point.v - rect.cy) / rect.focal_px * point.depth_m, point.depth_m);
  *p_cam0 = rectifier_.RectFromCam(0).transpose() * p_rect0;
  return true;
}

bool TrackingPipeline::RawPixel(int cam, double u_rect, double v_rect, Eigen::Vector2d* raw) const {
  const RectifiedStereo& rect = tracking_camera();
  const Eigen::Vector3d ray_rect((u_rect - rect.cx[cam]) / rect.focal_px,
                                 (v_rect - rect.cy) / rect.focal_px, 1.0);
  const CameraModel& camera = rig().cameras[cam];
  return camera.Project(rectifier_.RectFromCam(cam).transpose() * ray_rect, raw) &&
         camera.InImage(*raw);
}

void TrackingPipeline::AppendObservations(const std::vector<TrackedPoint>& points, int64_t t_ns,
                                          std::vector<Observation>* out) const {
  // The tracked points are the last frame's left keypoints that matched a map point; find each
  // one's keypoint (same position) for its stereo match in the right image.
  const std::vector<Keypoint>& keypoints = features_.left.keypoints;
  auto key = [](float x, float y) {
    return (static_cast<uint64_t>(std::bit_cast<uint32_t>(x)) << 32) | std::bit_cast<uint32_t>(y);
  };
  std::unordered_map<uint64_t, int> index;
  index.reserve(keypoints.size());
  for (int i = 0; i < static_cast<int>(keypoints.size()); ++i) {
    index.emplace(key(keypoints[i].x, keypoints[i].y), i);
  }
  for (const TrackedPoint& tp : points) {
    if (tp.id == kNoId) continue;
    const auto it = index.find(key(tp.u, tp.v));
    if (it == index.end()) continue;
    const int i = it->second;
    Eigen::Vector2d uv;
    if (RawPixel(0, tp.u, tp.v, &uv)) {
      out->push_back({t_ns, static_cast<uint64_t>(tp.id), 0, static_cast<float>(uv.x()),
                      static_cast<float>(uv.y())});
    }
    // The right keypoint: its sub-pixel x on the same rectified row.
    if (i < static_cast<int>(features_.right_x.size()) && features_.right_x[i] >= 0.0f &&
        RawPixel(1, features_.right_x[i], tp.v, &uv)) {
      out->push_back({t_ns, static_cast<uint64_t>(tp.id), 1, static_cast<float>(uv.x()),
                      static_cast<float>(uv.y())});
    }
  }
}

TrajectoryRow MakeTrajectoryRow(int64_t t_ns, const Rigid3d& world_from_cam0,
                                const FrameReport& report, const GuidanceOutput& g,
                                double exposure_us, double gain_db, bool saved) {
  TrajectoryRow row;
  row.t_ns = t_ns;
  row.world_from_cam0 = world_from_cam0;
  row.state = report.state;
  row.confidence = report.confidence;
  row.median_distance_m = g.median_distance_m;
  row.median_gsd_m = g.median_gsd_m;
  row.speed_mps = g.speed_mps;
  row.v_max_mps = g.v_max_mps;
  row.exposure_us = exposure_us;
  row.gain_db = gain_db;
  row.saved = saved;
  row.blur_px = g.blur_px;
  row.angular_rate_radps = g.angular_rate_radps;
  return row;
}

}  // namespace fathom
