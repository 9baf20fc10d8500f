// TrackingPipeline: grey images → rectification → ORB stereo front end → SLAM, for one rig.
#pragma once

#include "firmware/survey/survey_format.h"
#include "slam/base/rigid3.h"
#include "slam/camera/rectification.h"
#include "slam/camera/rig.h"
#include "slam/feature/stereo_front_end.h"
#include "slam/track/stereo_slam.h"

#include <opencv2/core/mat.hpp>

#include <memory>
#include <string>
#include <vector>

namespace fathom {

struct GuidanceOutput;  // firmware/guidance/guidance.h

struct TrackingPipelineOptions {
  int tracking_width = 0;  // 0 = track at full resolution
  int features = 1000;
  int pyramid_levels = 8;
  double scale_factor = 1.2;
  double fisheye_hfov_deg = 90.0;      // fisheye input: the rectified pinhole's field of view
  bool parallel_front_end = true;      // right image's ORB on a second thread
  bool threaded_mapping = true;        // local mapping on its own thread
  bool loop_closing = false;           // StereoSlamOptions::loop_closing
  double revisit_defer_s = 10.0;       // StereoSlamOptions::revisit_defer_s
  bool reject_moving_points = true;    // TrackerOptions::reject_moving_points
  double near_point_ratio = 0.0;       // TrackerOptions::near_point_ratio (0: off)
  int max_mapping_lag_keyframes = -1;  // StereoSlamOptions' (replays: ≥ 0)
};

// Per-stage times of the last frame, milliseconds. Process rectifies each image inside the front
// end (the right one on its worker thread): rectify_ms is both images' rectification time, and
// features_ms the front end's time on the tracking thread less the left image's rectification.
struct TrackingTimings {
  float rectify_ms = 0.0f;
  float features_ms = 0.0f;
  float track_ms = 0.0f;
};

// The estimator with everything it needs in front of it, shared by fathomd and `fathom replay`
// so both run the same code. The world frame is cam0's own (unrectified) frame at the first
// tracked pair. Process is called from one thread (the tracking thread); the SLAM's local
// mapping thread is owned inside.
class TrackingPipeline {
 public:
  // Fails with one sentence in `error` for a rig that cannot be rectified.
  static std::unique_ptr<TrackingPipeline> Create(const RigCalibration& rig,
                                                  const TrackingPipelineOptions& options,
                                                  SlamPublisher* publisher, std::string* error);
  ~TrackingPipeline();

  // One pair of raw-size 8-bit grey images. The returned report's points live until the next
  // call. Returns a kLost report without touching the SLAM when an image has the wrong size.
  const FrameReport& Process(const cv::Mat& grey_left, const cv::Mat& grey_right, int64_t t_ns);
  // The same for a pair already rectified with rectifier() at the tracking resolution (a
  // caller that rectifies on its own thread, as `fathom replay`'s loader does).
  const FrameReport& ProcessRectified(const cv::Mat& left, const cv::Mat& right, int64_t t_ns);

  // cam0 (unrectified left) in the world for a report's pose.
  Rigid3d WorldFromCam0(const FrameReport& report) const {
    return WorldFromCam0Pose(report.cam_from_world);
  }
  // The same for a SLAM pose (a keyframe's rect0_from_world).
  Rigid3d WorldFromCam0Pose(const Rigid3d& rect0_from_world) const {
    return (cam0_from_rect0_ * rect0_from_world).Inverse();
  }
  // A tracked point of the last frame in cam0's own frame (metres); false without depth.
  bool PointInCam0(const TrackedPoint& point, Eigen::Vector3d* p_cam0) const;
  // Appends the measured image positions of the last frame's tracked points with a map id, in
  // the two raw (unrectified, distorted) cameras' pixels of the pair taken at `t_ns`: the left
  // keypoint, and the right keypoint it was stereo-matched to when it was (the survey's
  // observations of a saved pair; what COLMAP triangulates from). `points` must be the last
  // Process call's report's points.
  void AppendObservations(const std::vector<TrackedPoint>& points, int64_t t_ns,
                          std::vector<Observation>* out) const;

  // The focal length (pixels) of the saved photographs: the raw full-resolution left camera's
  // fx. GSD, blur and the target depth range are about those pixels, not the tracking images'.
  double PhotoFocalPx() const { return rig().cameras[0].fx; }

  const StereoRectifier& rectifier() const { return rectifier_; }
  const RectifiedStereo& tracking_camera() const {
    return rectifier_.Rectified(RectifiedResolution::kTracking);
  }
  // The rectified tracking image of camera i (0 left, 1 right) of the last frame: its
  // pyramid's level 0, valid until the next Process call; empty before the first image.
  const cv::Mat& rectified(int i) const;
  const StereoFeatures& features() const { return features_; }
  const TrackingTimings& timings() const { return timings_; }
  StereoSlam& slam() { return *slam_; }
  const RigCalibration& rig() const { return rectifier_.rig(); }
  // Lets local mapping finish and stops its thread.
  void Finish() { slam_->Finish(); }
  // A tracking-resolution rectified pixel of camera `cam` in that camera's raw image; false
  // when it falls outside it.
  bool RawPixel(int cam, double u_rect, double v_rect, Eigen::Vector2d* raw) const;

 private:
  TrackingPipeline() = default;

  StereoRectifier rectifier_;
  Rigid3d cam0_from_rect0_;
  std::unique_ptr<StereoFrontEnd> front_end_;
  std::unique_ptr<StereoSlam> slam_;
  StereoFeatures features_;
  FrameReport report_;
  TrackingTimings timings_;
};

// The trajectory.csv row of a trusted frame: its pose, the tracker's state and confidence, the
// guidance figures and the exposure the pair was taken with; fathomd and `fathom replay` write
// the same rows.
TrajectoryRow MakeTrajectoryRow(int64_t t_ns, const Rigid3d& world_from_cam0,
                                const FrameReport& report, const GuidanceOutput& g,
                                double exposure_us, double gain_db, bool saved);

}  // namespace fathom
