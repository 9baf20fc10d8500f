// VirtualRig: serves a rendered scene as two GigE Vision cameras (Aravis fake cameras) on loopback.
#pragma once

#include "drivers/virtual/renderer.h"

#include <array>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <future>
#include <memory>
#include <mutex>
#include <string>

namespace fathom {

struct VirtualRigOptions {
  std::string scene = "tunnel";  // built-in name or scene YAML
  std::string path_file;         // optional YAML with a `path:` section replacing the scene's
  std::array<std::string, 2> addresses = {"127.0.0.1", "127.0.0.2"};  // cam0 (left), cam1
  std::array<std::string, 2> serials = {"FATHOM-VR0", "FATHOM-VR1"};
  enum class Time {
    kTriggered,  // each frame a camera sends advances its path time by one frame period
    kRealtime,   // the wall clock since start drives the path
  };
  Time time = Time::kTriggered;
  double rate_hz = 0.0;            // frame period for kTriggered and free-running; 0: scene's
  double lost_packet_ratio = 0.0;  // GVSP packets dropped on purpose, [0, 1)
  int width = 0;                   // initial Width/Height registers; 0: the scene's
  int height = 0;
  PixelFormat format = PixelFormat::kMono8;  // initial PixelFormat register
  std::string ground_truth_path;             // side file: one line per served frame (see README)
  std::string calibration_path;  // written at start (once frames come without delay): rig YAML
  bool add_addresses = true;     // add missing 127.0.0.x to `lo` (needs root); removed at stop
  bool noise = true;
  // Which cameras this process serves: both (-1), only cam0 (0) or only cam1 (1). One camera
  // per process lets a test unplug one camera alone (kill its process); give both processes
  // the same `clock_origin_ns` so that their realtime frames show the same moment.
  int only_camera = -1;
  // kRealtime: the CLOCK_MONOTONIC time (ns) of path time 0; 0 = when Start() is called.
  int64_t clock_origin_ns = 0;
};

// Two ArvGvFakeCamera objects whose fill callbacks render the scene. Each camera renders the
// pose at its own frame's time with its current ExposureTimeAbs, GainRaw (dB), Width, Height and
// PixelFormat registers, so exposure control and motion blur are closed-loop. In triggered
// mode camera c's n-th frame is path time n / rate, and its noise seed is
// FrameSeed(c, n), so RigRenderer::Render(c, n / rate, settings, FrameSeed(c, n)) reproduces it
// exactly. The buffer's timestamp is set to the path time in ns (triggered mode) so that both
// cameras' n-th frames carry the same time. The callbacks run on Aravis' camera threads.
class VirtualRig {
 public:
  // Starts both cameras; nullptr with one sentence in `error` when it cannot (unknown scene,
  // cannot add an address to lo, address in use, ...).
  static std::unique_ptr<VirtualRig> Start(const VirtualRigOptions& options, std::string* error);
  ~VirtualRig();  // stops the cameras and removes the loopback addresses it added
  VirtualRig(const VirtualRig&) = delete;
  VirtualRig& operator=(const VirtualRig&) = delete;

  const VirtualRigOptions& options() const { return options_; }
  double rate_hz() const { return rate_hz_; }
  // The calibration of the served rig at the cameras' initial size.
  RigCalibration Calibration() const { return calibration_; }
  // The scene as served (with --path applied), e.g. to build a RigRenderer that reproduces
  // frames.
  std::shared_ptr<const Scene> scene() const { return scene_; }
  // Blocks until the renderer (built on a thread by Start, while the cameras already answer)
  // is ready, so the next frame is served without waiting for it.
  void WaitUntilRendering() const { renderer_ready_.wait(); }

  // Whether this process serves `camera` (VirtualRigOptions::only_camera).
  bool serves(int camera) const {
    return options_.only_camera < 0 || options_.only_camera == camera;
  }
  // Frames each camera has rendered (0 for a camera not served).
  uint64_t frames_served(int camera) const { return cameras_[camera].served.load(); }

  static uint64_t FrameSeed(int camera, uint64_t index) { return index * 2 + camera + 1; }

  // Aravis' fill-pattern callback (internal; `buffer` is an ArvBuffer*).
  static void Fill(void* buffer, void* data, uint32_t exposure_us, uint32_t gain,
                   uint32_t pixel_format);

 private:
  struct Camera {
    VirtualRig* rig = nullptr;
    int index = 0;
    void* gv_camera = nullptr;  // ArvGvFakeCamera*
    void* fake = nullptr;       // ArvFakeCamera*
    std::atomic<uint64_t> served{0};
    std::shared_future<void> renderer_ready;
  };
  VirtualRig() = default;
  void FillFrame(Camera& camera, void* buffer, uint32_t exposure_us, uint32_t gain,
                 uint32_t pixel_format);
  double TimeNow() const;

  VirtualRigOptions options_;
  std::shared_ptr<const Scene> scene_;
  std::unique_ptr<RigRenderer> renderer_;  // set by the thread Start launches
  std::shared_future<void> renderer_ready_;
  RigCalibration calibration_;
  double rate_hz_ = 20.0;
  int64_t start_ns_ = 0;
  std::array<Camera, 2> cameras_;
  std::vector<std::string> added_addresses_;
  std::mutex ground_truth_mutex_;
  FILE* ground_truth_ = nullptr;
};

}  // namespace fathom
