// RunReplay: the whole pipeline offline on a recorded dataset (decode, rectify, ORB, SLAM).
#pragma once

#include "slam/base/image.h"
#include "slam/base/rigid3.h"
#include "slam/camera/rectification.h"
#include "slam/camera/rig.h"
#include "slam/track/publisher.h"

#include <opencv2/core/mat.hpp>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace fathom {

class TrackingPipeline;
struct FathomConfig;

struct ReplayOptions {
  std::string dataset;      // EuRoC/ASL or KITTI odometry folder
  std::string out_dir;      // trajectory.tum and stats.json go here
  std::string calib_path;   // fathom rig YAML; "" = the dataset's own calibration
  std::string config_path;  // fathom.yaml (tracking settings); "" = defaults
  bool realtime = false;    // pace pairs at the recorded rate
  int max_frames = 0;       // 0 = all
  // > 0: replay the dataset over and over until this many pairs (a rendered closed path
  // looped for the memory benchmark); each lap's timestamps are shifted by the lap's duration
  // (last − first + one frame interval), so they stay increasing.
  int64_t loop_to_frames = 0;
  int memory_sample_interval = 500;  // pairs between two points of stats.json's memory curve
  bool quiet = false;                // no progress line
};

// What a sink learns before the first frame.
struct ReplayContext {
  std::string out_dir;
  RigCalibration rig;
  const StereoRectifier* rectifier = nullptr;
  int width = 0;  // raw image size
  int height = 0;
  // The pipeline (features, point positions, the SLAM's map) and fathom.yaml's settings, for
  // sinks that run guidance and the survey writer; valid until RunReplay returns.
  TrackingPipeline* pipeline = nullptr;
  const FathomConfig* config = nullptr;
};

// One processed pair. Images are the rectified tracking images (valid during the call).
struct ReplayFrame {
  int64_t index = 0;
  int64_t t_ns = 0;
  const FrameReport* report = nullptr;
  Rigid3d world_from_cam0;  // cam0's own (unrectified) frame; valid when report->Trusted()
  const cv::Mat* left = nullptr;
  const cv::Mat* right = nullptr;
  // The decoded dataset images at full resolution, unrectified, in `raw_format`: Bgr8 when
  // colour, Mono8 when grey, a Bayer format for a rendered colour camera's raw mosaics.
  const cv::Mat* raw_left = nullptr;
  const cv::Mat* raw_right = nullptr;
  PixelFormat raw_format = PixelFormat::kMono8;
};

// A consumer of the replay's results, called on the pipeline's thread in frame order: the
// built-in trajectory writer is one; the survey writer (issue 7) plugs in the same way.
class ReplaySink {
 public:
  virtual ~ReplaySink() = default;
  virtual bool Begin(const ReplayContext& context, std::string* error) = 0;
  virtual void OnFrame(const ReplayFrame& frame) = 0;
  virtual bool End(std::string* error) = 0;
  // True when this sink writes OUT/trajectory.tum itself (the survey writer does: every trusted
  // frame, cam0 in world), so the built-in trajectory writer stays out of its way.
  virtual bool WritesTrajectoryTum() const { return false; }
};

struct StageTiming {
  double median_ms = 0.0;
  double p90_ms = 0.0;
};

// One point of the memory curve: resident memory and map size after `frame` pairs.
struct MemorySample {
  int64_t frame = 0;
  double rss_mb = 0.0;
  int64_t keyframes = 0;
  int64_t map_points = 0;
  int64_t keyframes_created = 0;  // so far, by the tracker
  int64_t keyframes_culled = 0;   // so far, by the mapper as redundant
};

// CPU time per tracked pair by stage or thread (milliseconds of one core).
struct CpuPerPair {
  double decode_ms = 0.0;           // both images, on the two loader threads
  double rectify_ms = 0.0;          // both images, on the two loader threads
  double tracking_thread_ms = 0.0;  // left ORB, stereo matching and tracking
  double process_ms = 0.0;          // every thread, local mapping until it finished
  // Every other thread by name, in creation order (the front end's right-image ORB worker,
  // local mapping, ...), CPU until the last pair was tracked.
  std::vector<std::pair<std::string, double>> other_threads;
};

struct ReplayStats {
  int64_t frames_in = 0;
  int64_t frames_tracked = 0;
  int64_t times_lost = 0;
  int64_t keyframes = 0;  // in the map at the end
  int64_t keyframes_created = 0;
  int64_t map_points = 0;
  double wall_s = 0.0;
  double pairs_per_second = 0.0;
  double peak_rss_mb = 0.0;
  std::vector<MemorySample> memory;  // every memory_sample_interval pairs, and at the end
  int width = 0, height = 0, tracking_width = 0, tracking_height = 0;
  // Per-pair wall times (median, p90; decode and rectify summed over both images, frame_total
  // from the start of the pair's slower load to the end of tracking) and per-keyframe ones.
  StageTiming decode, rectify, features, track, frame_total, mapping_keyframe, local_ba;
  CpuPerPair cpu;
  // The global map (tracking.loop_closing): loops through the loop closer's stages, and the
  // last correction's error at the join before and after, in metres. All 0 when it is off.
  bool loop_closing = false;
  int64_t loops_detected = 0, loops_verified = 0, loops_rejected = 0, loops_applied = 0;
  int64_t loops_rejected_drift = 0;
  int64_t loop_corrections = 0;
  // Revisits the tracker left to the loop closer first, and of those, joined after a
  // correction rather than after the delay (TrackerOptions::revisit_defer_s).
  int64_t revisits_deferred = 0, revisits_joined_after_loop = 0;
  double loop_join_before_m = 0.0, loop_join_after_m = 0.0;
  StageTiming loop_keyframe;  // loop-closing time per keyframe
  // One line scoring the trajectory against the dataset's ground truth (OUT/ate.json), empty
  // when the dataset carries none.
  std::string ate_summary;
};

// Runs the replay; writes OUT/trajectory.tum and OUT/stats.json (and OUT/ate.json when the
// dataset carries ground truth) and calls every sink. False
// with one sentence in `error` (a folder that is not a dataset, an unreadable calibration...).
bool RunReplay(const ReplayOptions& options, const std::vector<ReplaySink*>& sinks,
               ReplayStats* stats, std::string* error);

// stats.json's content.
std::string ReplayStatsJson(const ReplayStats& stats, const ReplayOptions& options);

}  // namespace fathom
