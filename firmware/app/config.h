// FathomConfig: the settings in fathom.yaml (device, cameras, gpio, tracking, survey, web).
#pragma once

#include "drivers/camera/stereo_source.h"
#include "firmware/guidance/capture_policy.h"
#include "firmware/guidance/exposure.h"
#include "slam/base/image.h"

#include <string>
#include <string_view>
#include <vector>

namespace fathom {

// Every field below has the default fathomd uses when fathom.yaml leaves the key out; the
// example firmware/config/fathom.yaml and docs/formats.md document each key and its range.
// Paths are stored resolved: relative paths in the file are taken from the file's folder.

struct DeviceConfig {
  std::string name = "fathom";               // shown in the viewer and written into surveys
  std::string data_dir = "/var/lib/fathom";  // surveys and the map database go here
  std::string token_file;                    // "" = <data_dir>/token
};

struct ReplayConfig {
  std::string path;       // dataset folder (EuRoC/ASL, KITTI odometry, fathom survey)
  bool realtime = false;  // pace frames at the recorded rate instead of as fast as possible
  // fathomd: pairs are played only while a survey is open, and capture waits for room in its
  // queue instead of dropping the oldest, so a survey holds every pair of the dataset from the
  // first, as `fathom replay` sees them (the live-versus-replay survey test).
  bool survey_only = false;
};

struct CamerasConfig {
  std::string backend = "aravis";  // aravis | libcamera | v4l2 | replay
  std::string left_id;             // cameras.left.id
  std::string right_id;            // cameras.right.id
  PixelFormat pixel_format = PixelFormat::kBayerRG8;
  int width = 0;  // 0 = the sensor's full width
  int height = 0;
  int offset_x = 0;
  int offset_y = 0;
  double rate_hz = 15.0;
  double exposure_us = 5000.0;
  double gain_db = 0.0;
  int packet_size = 0;  // GigE Vision; 0 = negotiate
  int timeout_ms = 1000;
  std::string calibration;  // rig calibration YAML; "" = none (replay uses the dataset's)
  ReplayConfig replay;
};

struct GpioConfig {
  bool enabled = false;
  // "gpiod" (the chip) or "fake": lines simulated through the files of fake_dir, for tests
  // without a GPIO chip (drivers/gpio/file_gpio_lines.h).
  std::string backend = "gpiod";
  std::string fake_dir;
  std::string chip = "gpiochip0";
  int start_stop_line = 17;
  int pause_line = 27;
  int mark_line = 22;
  int led_line = 23;
  bool active_low = true;  // buttons pull the line to ground (reed switches to GND)
  int debounce_ms = 30;
  int long_press_ms = 1000;
  // While surveying, the LED says "storage low" when the storage lasts less than this at the
  // current saving rate.
  int storage_low_min = 10;
};

struct TrackingConfig {
  int width = 0;  // image width tracking works at; 0 = full resolution
  int features = 1000;
  int pyramid_levels = 8;
  double scale_factor = 1.2;
  // Fisheye (Kannala-Brandt) cameras are rectified to pinholes showing this field of view
  // across the width (tests/slam/README.md "Fisheye": the choice was measured).
  double fisheye_hfov_deg = 90.0;
  // Local mapping on its own thread (the device). false runs it after each keyframe on the
  // tracking thread: slower, but a replay then gives the same trajectory every run.
  bool threaded_mapping = true;
  // The global map: place index, loop detection and pose-graph correction (slam/loop). false
  // keeps the map local: revisits are joined only by the tracker's nearby-keyframe search.
  bool loop_closing = false;
  // With loop closing: how long a revisit is left to the loop closer before the tracker joins
  // the earlier pass by itself (StereoSlamOptions::revisit_defer_s); 0 joins it at once.
  double revisit_defer_s = 10.0;
  // Under water: map points the pose keeps rejecting (fish, drifting snow) or no longer finds
  // where they are are erased, and rejected features make no new points (TrackerOptions).
  bool reject_moving_points = true;
  // Under water: map points nearer than this × the frame's far depth (the 90th percentile of
  // its stereo depths) are in the water column (marine snow, backscatter), not on the surveyed
  // surface: none is made and those in view are erased. 0 = off (on land a near wall beside a
  // far view is surface).
  double near_point_ratio = 0.0;
  // `fathom replay` only (fathomd never waits): with threaded mapping, the tracker waits while
  // local mapping holds more than this many keyframes, and local BA always runs; −1 lets
  // mapping fall behind and skip BA as on the device (figures then vary with the load).
  int replay_mapping_lag_keyframes = 2;
};

struct SurveyConfig {
  double gsd_min_mm = 1.0;
  double gsd_max_mm = 2.0;
  double overlap = 0.8;
  double blur_tolerance_px = 1.0;
  CaptureMode capture_mode = CaptureMode::kOverlap;
  double timed_rate_hz = 1.0;
  std::string targets_file;
  ExposureMode exposure_mode = ExposureMode::kAuto;
  double exposure_target = 0.45;  // wanted mean brightness of in-range patches, 0..1
  // sparse.ply: the map points saved pairs observe well (firmware/survey/sparse_filter.h);
  // sparse_map.ply keeps the whole map.
  struct Sparse {
    bool filter = true;
    int min_pairs = 3;
    double min_parallax_deg = 3.0;
    double max_error_px = 0.5;
  } sparse;
};

struct WebConfig {
  int port = 8080;  // 0 = any free port (tests)
  std::string bind = "0.0.0.0";
  int max_clients = 8;
  double status_rate_hz = 10.0;
  double thumbnail_rate_hz = 2.0;  // 0 = no thumbnails
};

// fathomd's capture and tracking threads: SCHED_FIFO priority (clamped to RLIMIT_RTPRIO, which
// fathomd.service sets with LimitRTPRIO=20) and CPU affinity (firmware/app/thread_policy.h).
struct RealtimeConfig {
  int capture_priority = 10;  // [0, 99]; 0 = normal scheduling. Capture sleeps between triggers.
  int tracking_priority = 0;  // [0, 99]; tracking is CPU-bound, so real-time only on request
  int capture_cpu = -1;       // the CPU capture runs on, [-1, 1023]; -1 = any
  int tracking_cpu = -1;      // the CPU tracking runs on; -1 = any
};

struct FathomConfig {
  std::string source_path;  // the file it was read from ("" for defaults)
  DeviceConfig device;
  CamerasConfig cameras;
  GpioConfig gpio;
  TrackingConfig tracking;
  SurveyConfig survey;
  WebConfig web;
  RealtimeConfig realtime;
};

// Reads fathom.yaml. Keys left out keep their defaults; unknown keys, wrong types, out-of-range
// values and contradictions (gsd_min_mm >= gsd_max_mm, two GPIO buttons on one line, ...) fail
// with one sentence naming the file, the key path and what was expected, e.g.
// "fathom.yaml: survey.gsd_min_mm: expected a number in [0.01, 1000], got -1.".
bool LoadConfig(const std::string& path, FathomConfig* config, std::string* error);
// The same from text; relative paths are resolved against `base_dir` ("" leaves them as they are).
bool ParseConfig(std::string_view text, std::string_view source_name, const std::string& base_dir,
                 FathomConfig* config, std::string* error);
// Checks the relations between keys (ParseConfig calls it; useful after editing a config).
bool ValidateConfig(const FathomConfig& config, std::string_view source_name, std::string* error);

// The effective configuration as fathom.yaml text (every key, defaults included).
std::string ConfigYamlString(const FathomConfig& config);
// Every key path the file may contain ("device.name", "cameras.left.id", ...), in file order.
std::vector<std::string> ConfigKeyPaths();

// The control token's file: device.token_file, else <data_dir>/control_token (the data folder
// is writable by the service; the config folder need not be).
std::string ControlTokenFile(const FathomConfig& config);

// The capture backend's options from the cameras section.
StereoSourceOptions ToStereoSourceOptions(const CamerasConfig& cameras);

}  // namespace fathom
