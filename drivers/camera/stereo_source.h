// StereoSource: the interface every stereo capture backend (aravis, libcamera, v4l2, replay)
// implements, with its options, typed errors, camera info and counters.
#pragma once

#include "slam/base/image.h"
#include "slam/base/stereo_frame.h"

#include <array>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

namespace fathom {

// What the cameras.* section of fathom.yaml asks of a source. Backends ignore the fields that
// do not apply to them (packet_size outside GigE, ROI for replay, ...).
struct StereoSourceOptions {
  std::string backend = "aravis";  // "aravis", "libcamera", "v4l2", "replay"
  // Which camera is left (cam0) and right (cam1). Aravis: serial number, user id
  // (DeviceUserID), address ("127.0.0.2") or full Aravis device id, tried in that order.
  // libcamera: camera id; v4l2: "/dev/videoN". Unused by replay.
  std::string left_id;
  std::string right_id;
  PixelFormat pixel_format = PixelFormat::kBayerRG8;
  // Region of interest; width/height 0 = the sensor's full size.
  int width = 0;
  int height = 0;
  int offset_x = 0;
  int offset_y = 0;
  double rate_hz = 10.0;        // trigger rate; 0 = as fast as the cameras go
  double exposure_us = 5000.0;  // initial exposure of both cameras
  double gain_db = 0.0;         // initial analogue gain of both cameras
  int packet_size = 0;          // GigE Vision packet size in bytes; 0 = negotiate the largest
  int timeout_ms = 1000;        // a buffer not back this long after its trigger is lost
  int buffers_per_camera = 8;   // size of each camera's buffer pool
  // Replay only: a dataset folder (EuRoC/ASL, KITTI odometry, or a fathom survey folder), and
  // whether to pace frames at their recorded rate (else as fast as the consumer takes them).
  std::string replay_path;
  bool replay_realtime = false;
};

// Why NextPair (or Open/Start) did not give a pair.
enum class CaptureErrorCode : uint8_t {
  kOk,
  kTimeout,       // no pair within the caller's timeout (source still running; call again)
  kIncomplete,    // a pair was dropped because a buffer arrived incomplete (counted; call again)
  kDisconnected,  // a camera is gone; the source keeps trying to reopen it (call again)
  kEndOfStream,   // a replay reached its end, or the source was stopped
  kError,         // bad configuration or an unrecoverable failure; see message
};

// The SFNC-like name of `code` ("timeout", "incomplete", ...), for logs.
std::string_view CaptureErrorName(CaptureErrorCode code);

// A typed result: kOk, or an error code with one sentence naming the camera and the setting
// or condition at fault (e.g. "right camera 'FTM-0002': PixelFormat BayerGB8 is not supported
// (the camera offers Mono8, BayerRG8)"). The message is empty for kOk and usually empty for
// kTimeout, so the hot path does not allocate.
struct CaptureStatus {
  CaptureErrorCode code = CaptureErrorCode::kOk;
  std::string message;

  bool ok() const { return code == CaptureErrorCode::kOk; }
  // Whether the source can still deliver pairs after this (timeout, incomplete, disconnected).
  bool transient() const {
    return code == CaptureErrorCode::kTimeout || code == CaptureErrorCode::kIncomplete ||
           code == CaptureErrorCode::kDisconnected;
  }
  static CaptureStatus Ok() { return {}; }
  static CaptureStatus Error(CaptureErrorCode code, std::string message) {
    return {code, std::move(message)};
  }
};

// What a person debugging cables wants to know about one camera; filled by Open.
struct CameraInfo {
  std::string vendor;
  std::string model;
  std::string serial;
  std::string user_id;
  std::string address;    // IP address, USB bus id, /dev/videoN, or the dataset folder
  std::string transport;  // "GigE Vision", "USB3 Vision", "libcamera", "V4L2", "replay"
  int width = 0;
  int height = 0;
  int offset_x = 0;
  int offset_y = 0;
  PixelFormat pixel_format = PixelFormat::kMono8;
  int packet_size = 0;  // GigE Vision only
  double exposure_min_us = 0.0;
  double exposure_max_us = 0.0;
  double gain_min_db = 0.0;
  double gain_max_db = 0.0;
};

// Running totals since Open, as one consistent snapshot. "dropped" counts every trigger that
// gave no pair for any reason; incomplete and missing are the two main reasons, queue_full the
// third (the consumer did not take pairs fast enough and the oldest was discarded).
struct CaptureCounters {
  uint64_t triggers = 0;     // triggers issued (pairs attempted)
  uint64_t pairs = 0;        // complete, correctly paired pairs delivered by NextPair
  uint64_t dropped = 0;      // triggers that did not become a delivered pair
  uint64_t incomplete = 0;   // ... because a buffer arrived incomplete (lost packets)
  uint64_t missing = 0;      // ... because a buffer never arrived within timeout_ms
  uint64_t queue_full = 0;   // ... because the consumer was too slow (oldest pair dropped)
  uint64_t timeouts = 0;     // NextPair calls that returned kTimeout
  uint64_t disconnects = 0;  // camera losses detected
  uint64_t reconnects = 0;   // successful reopenings after a loss
  uint64_t resyncs = 0;      // pairings relearnt (a camera missed a trigger, ids ran off)
  // Host-side trigger dispatch skew: time between issuing the left and the right trigger.
  double skew_p50_us = 0.0;
  double skew_p99_us = 0.0;
  double skew_max_us = 0.0;
  // Wall-clock time between the first and the latest delivered pair; pairs_per_s over it.
  double elapsed_s = 0.0;
  double pairs_per_s = 0.0;
  // CPU time the backend's own capture thread has used since Start (0 if it has none).
  double capture_cpu_s = 0.0;
};

// Two cameras triggered together. Lifecycle: Open → Start → NextPair... → Stop (→ Start ...).
// Threads: Open/Start/Stop and NextPair from the one owning (consumer) thread; SetExposure,
// SetGain, Counters and cameras() from any thread. Implementations run their own capture
// thread where they need one and never throw across it.
//
// Buffers: images in a delivered StereoFrame are lent from the source's buffer pool (see
// buffer_pool.h); holding on to a frame holds its buffers, so a consumer that keeps more than
// buffers_per_camera − 2 frames starves the source (pairs are then dropped and counted).
class StereoSource {
 public:
  virtual ~StereoSource() = default;

  // Finds and configures both cameras (ROI, pixel format, trigger, exposure, gain, packet size)
  // and allocates the buffer pools. An error names the camera and the setting.
  virtual CaptureStatus Open(const StereoSourceOptions& options) = 0;
  // Starts acquisition and triggering at options.rate_hz.
  virtual CaptureStatus Start() = 0;
  // Stops triggering and acquisition; pending pairs are discarded. Idempotent.
  virtual void Stop() = 0;

  // Waits up to `timeout` for the next complete pair (in trigger order; sequence numbers skip
  // the dropped ones). On kOk `*frame` is overwritten; otherwise it is left untouched.
  virtual CaptureStatus NextPair(std::chrono::milliseconds timeout, StereoFrame* frame) = 0;

  // New exposure/gain for both cameras, applied between two triggers: every pair is taken with
  // one setting, recorded in StereoFrame::exposure_us / gain_db. Values are clamped to what
  // both cameras support. Any thread.
  virtual void SetExposure(double exposure_us) = 0;
  virtual void SetGain(double gain_db) = 0;

  // Left (0) and right (1) camera; valid after a successful Open. Any thread.
  virtual std::array<CameraInfo, 2> cameras() const = 0;
  // A snapshot of the counters. Any thread.
  virtual CaptureCounters Counters() const = 0;
  // The backend's name as used in fathom.yaml ("aravis", ...).
  virtual std::string_view backend() const = 0;
};

// Backends. Each backend target defines its one constructor function; the factory
// (stereo_source_factory.h) calls those that are built. A backend is usable without the
// factory by calling its function directly (tests do).
std::unique_ptr<StereoSource> NewAravisStereoSource();     // fathom_drivers_aravis
std::unique_ptr<StereoSource> NewReplayStereoSource();     // fathom_drivers_replay
std::unique_ptr<StereoSource> NewLibcameraStereoSource();  // fathom_drivers_libcamera
std::unique_ptr<StereoSource> NewV4l2StereoSource();       // fathom_drivers_v4l2

// Grey image for tracking from a camera image: Bayer → grey by demosaicing (OpenCV), Rgb8/Bgr8
// → grey, Mono8 shared without copying. `*grey` is reused, so after the first call of a given
// size this does not allocate. Saved images keep the raw (colour Bayer) StereoFrame images.
void ToGrey(const Image& image, cv::Mat* grey);
// Colour (BGR, OpenCV's order) from a Bayer/RGB image, for saving; Mono8 becomes 3 grey planes.
void ToBgr(const Image& image, cv::Mat* bgr);

}  // namespace fathom
