// StereoSource over two libcamera cameras (e.g. two Raspberry Pi Global Shutter IMX296 on a
// Pi 5): manual exposure and gain per request, pairing by SensorTimestamp metadata.
//
// Built against Debian 12's libcamera 0.0.3 and Raspberry Pi OS's newer releases; the API
// differences are handled with LIBCAMERA_VERSION checks below (see docs/hardware.md).
#include "drivers/camera/libcamera/libcamera_source.h"

#include "drivers/camera/capture_stats.h"
#include "drivers/camera/libcamera/libcamera_util.h"
#include "drivers/camera/pairing/free_running_assembler.h"
#include "drivers/camera/stereo_source.h"

#include <libcamera/libcamera.h>
#include <libcamera/version.h>
#include <sys/mman.h>

#include <atomic>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#define FATHOM_LIBCAMERA_AT_LEAST(major, minor) \
  (LIBCAMERA_VERSION_MAJOR > (major) ||         \
   (LIBCAMERA_VERSION_MAJOR == (major) && LIBCAMERA_VERSION_MINOR >= (minor)))

namespace fathom {
namespace {

namespace lc = libcamera;

// libcamera's CameraManager must be unique in a process: sources (and LibcameraCameraIds)
// share one, stopped when the last user lets go.
struct ManagerHolder {
  lc::CameraManager manager;
  ~ManagerHolder() { manager.stop(); }
};

std::shared_ptr<lc::CameraManager> SharedCameraManager(std::string* error) {
  static std::mutex mutex;
  static std::weak_ptr<ManagerHolder> weak;
  std::lock_guard lock(mutex);
  std::shared_ptr<ManagerHolder> holder = weak.lock();
  if (!holder) {
    holder = std::make_shared<ManagerHolder>();
    if (holder->manager.start() != 0) {
      *error = "libcamera: the camera manager did not start";
      return nullptr;
    }
    weak = holder;
  }
  return std::shared_ptr<lc::CameraManager>(holder, &holder->manager);
}

// Sets manual exposure/gain controls on `controls`.
void SetManualControls(lc::ControlList* controls, int32_t exposure_us, float gain) {
#if FATHOM_LIBCAMERA_AT_LEAST(0, 5)
  // libcamera 0.5 replaced AeEnable by separate modes for exposure time and gain.
  controls->set(lc::controls::ExposureTimeMode, lc::controls::ExposureTimeModeManual);
  controls->set(lc::controls::AnalogueGainMode, lc::controls::AnalogueGainModeManual);
#else
  controls->set(lc::controls::AeEnable, false);
#endif
  controls->set(lc::controls::ExposureTime, exposure_us);
  controls->set(lc::controls::AnalogueGain, gain);
}

struct MappedBuffer {
  const uint8_t* data = nullptr;
  void* map = nullptr;
  size_t map_length = 0;
};

// One camera: acquired, configured with one stream, its buffers mapped and its requests made.
struct Camera {
  std::shared_ptr<lc::Camera> camera;
  std::unique_ptr<lc::CameraConfiguration> config;
  std::unique_ptr<lc::FrameBufferAllocator> allocator;
  std::vector<std::unique_ptr<lc::Request>> requests;
  std::vector<MappedBuffer> maps;
  lc::Stream* stream = nullptr;
  bool acquired = false;
  bool started = false;

  void Release() {
    if (started) camera->stop();
    started = false;
    requests.clear();
    for (MappedBuffer& m : maps) {
      if (m.map != nullptr) munmap(m.map, m.map_length);
    }
    maps.clear();
    allocator.reset();
    config.reset();
    if (acquired) camera->release();
    acquired = false;
    camera.reset();
  }
};

class LibcameraStereoSource : public StereoSource {
 public:
  ~LibcameraStereoSource() override {
    Stop();
    for (Camera& c : cams_) {
      if (c.camera) c.camera->requestCompleted.disconnect(this);
      c.Release();
    }
  }

  CaptureStatus Open(const StereoSourceOptions& options) override {
    Stop();
    for (Camera& c : cams_) c.Release();
    options_ = options;
    stats_.Reset();
    std::string error;
    manager_ = SharedCameraManager(&error);
    if (!manager_) return CaptureStatus::Error(CaptureErrorCode::kError, error);
    std::vector<std::string> ids;
    for (const auto& camera : manager_->cameras()) ids.push_back(camera->id());
    const std::string* wanted[2] = {&options.left_id, &options.right_id};
    const char* role[2] = {"left", "right"};
    std::array<CameraInfo, 2> infos;
    LibcameraFormatChoice formats[2];
    for (int i = 0; i < 2; ++i) {
      std::string why;
      const int index = FindCameraId(ids, *wanted[i], &why);
      auto fail = [&](const std::string& what) {
        for (Camera& c : cams_) c.Release();
        return CaptureStatus::Error(CaptureErrorCode::kError,
                                    std::string(role[i]) + " camera '" + *wanted[i] + "': " + what);
      };
      if (index < 0) return fail(why);
      if (i == 1 && ids[index] == cams_[0].camera->id()) {
        return fail("is the same camera as the left one");
      }
      Camera& cam = cams_[i];
      cam.camera = manager_->get(ids[index]);
      if (!cam.camera || cam.camera->acquire() != 0) {
        return fail("cannot be acquired (in use by another process, e.g. rpicam-hello?)");
      }
      cam.acquired = true;
      cam.config = cam.camera->generateConfiguration({lc::StreamRole::VideoRecording});
      if (!cam.config || cam.config->size() != 1) return fail("offers no video stream");
      lc::StreamConfiguration& sc = cam.config->at(0);
      std::vector<std::string> offered;
      for (const lc::PixelFormat& f : sc.formats().pixelformats()) offered.push_back(f.toString());
      if (!ChooseLibcameraFormat(options.pixel_format, offered, &formats[i])) {
        std::string list;
        for (const std::string& f : offered) list += (list.empty() ? "" : ", ") + f;
        return fail("PixelFormat " + std::string(PixelFormatName(options.pixel_format)) +
                    " is not supported (the stream offers " + list + ")");
      }
      sc.pixelFormat = lc::PixelFormat::fromString(formats[i].name);
      if (options.width > 0 && options.height > 0) {
        sc.size = lc::Size(options.width, options.height);
      }
      sc.bufferCount = static_cast<unsigned>(
          std::clamp(options.buffers_per_camera, 2, FreeRunningAssembler::kMaxBufferIds));
      if (cam.config->validate() == lc::CameraConfiguration::Invalid) {
        return fail("the configuration was rejected by libcamera");
      }
      if (sc.pixelFormat.toString() != formats[i].name) {
        return fail("libcamera replaced " + formats[i].name + " by " + sc.pixelFormat.toString());
      }
      if (options.width > 0 && (static_cast<int>(sc.size.width) != options.width ||
                                static_cast<int>(sc.size.height) != options.height)) {
        return fail("size " + std::to_string(options.width) + "x" + std::to_string(options.height) +
                    " is not supported (nearest " + sc.size.toString() + ")");
      }
      if (cam.camera->configure(cam.config.get()) != 0) return fail("configure failed");
      cam.stream = sc.stream();
      cam.allocator = std::make_unique<lc::FrameBufferAllocator>(cam.camera);
      if (cam.allocator->allocate(cam.stream) < 0) return fail("cannot allocate buffers");
      const auto& buffers = cam.allocator->buffers(cam.stream);
      for (size_t b = 0; b < buffers.size(); ++b) {
        const lc::FrameBuffer::Plane& plane = buffers[b]->planes()[0];
        MappedBuffer m;
        m.map_length = plane.offset + plane.length;
        m.map = mmap(nullptr, m.map_length, PROT_READ, MAP_SHARED, plane.fd.get(), 0);
        if (m.map == MAP_FAILED) return fail("cannot map buffer " + std::to_string(b));
        m.data = static_cast<const uint8_t*>(m.map) + plane.offset;
        cam.maps.push_back(m);
        std::unique_ptr<lc::Request> request = cam.camera->createRequest(b);
        if (!request || request->addBuffer(cam.stream, buffers[b].get()) != 0) {
          return fail("cannot create request " + std::to_string(b));
        }
        cam.requests.push_back(std::move(request));
      }
      CameraInfo& info = infos[i];
      info.vendor = "libcamera";
      const lc::ControlList& props = cam.camera->properties();
      if (auto model = props.get(lc::properties::Model)) info.model = *model;
      info.serial = ids[index];
      info.address = ids[index];
      info.transport = "libcamera";
      info.width = static_cast<int>(sc.size.width);
      info.height = static_cast<int>(sc.size.height);
      info.pixel_format = formats[i].delivered;
      const lc::ControlInfoMap& controls = cam.camera->controls();
      if (auto it = controls.find(&lc::controls::ExposureTime); it != controls.end()) {
        info.exposure_min_us = it->second.min().get<int32_t>();
        info.exposure_max_us = it->second.max().get<int32_t>();
      }
      if (auto it = controls.find(&lc::controls::AnalogueGain); it != controls.end()) {
        info.gain_min_db = DbOfAnalogueGain(it->second.min().get<float>());
        info.gain_max_db = DbOfAnalogueGain(it->second.max().get<float>());
      }
      strides_[i] = static_cast<int>(sc.stride);
      cam.camera->requestCompleted.connect(this, &LibcameraStereoSource::OnRequestCompleted);
    }
    if (infos[0].width != infos[1].width || infos[0].height != infos[1].height ||
        formats[0].name != formats[1].name) {
      const std::string message = "right camera '" + options.right_id + "': streams " +
                                  std::to_string(infos[1].width) + "x" +
                                  std::to_string(infos[1].height) + " " + formats[1].name +
                                  " but the left streams " + std::to_string(infos[0].width) + "x" +
                                  std::to_string(infos[0].height) + " " + formats[0].name;
      for (Camera& c : cams_) c.Release();
      return CaptureStatus::Error(CaptureErrorCode::kError, message);
    }
    {
      std::lock_guard lock(info_mutex_);
      infos_ = infos;
    }
    FreeRunningAssembler::Options a;
    a.width = infos[0].width;
    a.height = infos[0].height;
    a.format = formats[0].delivered;
    a.layout = formats[0].layout;
    a.tolerance_ns =
        options.rate_hz > 0 ? static_cast<int64_t>(0.5e9 / options.rate_hz) - 1 : 5'000'000;
    a.max_pending = std::max(1, std::min(options.buffers_per_camera - 2, 4));
    a.pool_buffers = options.buffers_per_camera;
    assembler_ = std::make_unique<FreeRunningAssembler>(a, &stats_);
    requested_exposure_us_ = options.exposure_us;
    requested_gain_db_ = options.gain_db;
    return CaptureStatus::Ok();
  }

  CaptureStatus Start() override {
    if (!assembler_) return CaptureStatus::Error(CaptureErrorCode::kError, "libcamera: not open");
    if (running_) return CaptureStatus::Ok();
    const int32_t exposure = static_cast<int32_t>(std::lround(requested_exposure_us_.load()));
    const float gain = AnalogueGainOfDb(requested_gain_db_.load());
    for (int i = 0; i < 2; ++i) {
      lc::ControlList controls(lc::controls::controls);
      SetManualControls(&controls, exposure, gain);
      const std::array<int64_t, 2> limits = FrameDurationLimitsUs(options_.rate_hz);
      if (limits[0] > 0) {
        controls.set(lc::controls::FrameDurationLimits,
                     lc::Span<const int64_t, 2>(limits.data(), 2));
      }
      if (cams_[i].camera->start(&controls) != 0) {
        Stop();
        return CaptureStatus::Error(CaptureErrorCode::kError,
                                    std::string(i == 0 ? "left" : "right") + " camera '" +
                                        cams_[i].camera->id() + "': start failed");
      }
      cams_[i].started = true;
    }
    assembler_->Reopen();
    assembler_->SettingsApplied(exposure, DbOfAnalogueGain(gain));
    running_ = true;
    for (Camera& cam : cams_) {
      for (auto& request : cam.requests) {
        request->reuse(lc::Request::ReuseBuffers);  // after a Stop they came back cancelled
        cam.camera->queueRequest(request.get());
      }
    }
    return CaptureStatus::Ok();
  }

  void Stop() override {
    if (!running_.exchange(false)) return;
    for (Camera& cam : cams_) {
      if (cam.started) cam.camera->stop();  // completes the queued requests as cancelled
      cam.started = false;
    }
    std::lock_guard lock(capture_mutex_);
    FreeRunningAssembler::Released released;
    assembler_->Flush(&released);
    assembler_->Close();
  }

  CaptureStatus NextPair(std::chrono::milliseconds timeout, StereoFrame* frame) override {
    if (!assembler_) return CaptureStatus::Error(CaptureErrorCode::kError, "libcamera: not open");
    if (assembler_->NextPair(timeout, frame)) return CaptureStatus::Ok();
    if (!running_) return CaptureStatus::Error(CaptureErrorCode::kEndOfStream, "");
    stats_.AddTimeout();
    return CaptureStatus::Error(CaptureErrorCode::kTimeout, "");
  }

  void SetExposure(double exposure_us) override { requested_exposure_us_ = exposure_us; }
  void SetGain(double gain_db) override { requested_gain_db_ = gain_db; }

  std::array<CameraInfo, 2> cameras() const override {
    std::lock_guard lock(info_mutex_);
    return infos_;
  }
  CaptureCounters Counters() const override { return stats_.Snapshot(); }
  std::string_view backend() const override { return "libcamera"; }

 private:
  // libcamera's pipeline thread (one for both cameras of the manager). Pairs and requeues.
  void OnRequestCompleted(lc::Request* request) {
    if (request->status() == lc::Request::RequestCancelled || !running_) return;
    const int side = request->buffers().begin()->first == cams_[0].stream ? 0 : 1;
    std::lock_guard lock(capture_mutex_);
    const lc::ControlList& metadata = request->metadata();
    CameraBufferView view;
    view.side = side == 0 ? StereoSide::kLeft : StereoSide::kRight;
    view.id = static_cast<uint32_t>(request->cookie());
    view.t_ns = metadata.get(lc::controls::SensorTimestamp).value_or(0);
    view.data = cams_[side].maps[view.id].data;
    view.stride = strides_[side];
    if (auto exposure = metadata.get(lc::controls::ExposureTime)) view.exposure_us = *exposure;
    if (auto gain = metadata.get(lc::controls::AnalogueGain)) {
      view.gain_db = DbOfAnalogueGain(*gain);
    }
    const lc::FrameMetadata& fm = request->buffers().begin()->second->metadata();
    view.complete = fm.status == lc::FrameMetadata::FrameSuccess;
    FreeRunningAssembler::Released released;
    assembler_->OnBuffer(view, MonotonicNowNs(), &released);
    Requeue(released);
    assembler_->ReleaseOlderThan(MonotonicNowNs() - 300'000'000, &released);
    Requeue(released);
  }

  void Requeue(const FreeRunningAssembler::Released& released) {
    const int32_t exposure = static_cast<int32_t>(std::lround(requested_exposure_us_.load()));
    const float gain = AnalogueGainOfDb(requested_gain_db_.load());
    for (int k = 0; k < released.count; ++k) {
      Camera& cam = cams_[static_cast<int>(released.buffers[k].side)];
      lc::Request* request = cam.requests[released.buffers[k].id].get();
      request->reuse(lc::Request::ReuseBuffers);
      // Every request carries the wanted settings; the metadata of each frame says which it
      // was exposed with, and the assembler drops a pair whose two frames disagree.
      SetManualControls(&request->controls(), exposure, gain);
      if (running_) cam.camera->queueRequest(request);
    }
  }

  StereoSourceOptions options_;
  std::shared_ptr<lc::CameraManager> manager_;
  Camera cams_[2];
  int strides_[2] = {0, 0};
  CaptureStats stats_;
  std::unique_ptr<FreeRunningAssembler> assembler_;
  std::mutex capture_mutex_;
  mutable std::mutex info_mutex_;
  std::array<CameraInfo, 2> infos_;
  std::atomic<double> requested_exposure_us_{5000.0};
  std::atomic<double> requested_gain_db_{0.0};
  std::atomic<bool> running_{false};
};

}  // namespace

std::vector<std::string> LibcameraCameraIds(std::string* error) {
  std::vector<std::string> ids;
  std::shared_ptr<lc::CameraManager> manager = SharedCameraManager(error);
  if (!manager) return ids;
  for (const auto& camera : manager->cameras()) ids.push_back(camera->id());
  return ids;
}

std::string LibcameraVersion() { return lc::CameraManager::version(); }

std::unique_ptr<StereoSource> NewLibcameraStereoSource() {
  return std::make_unique<LibcameraStereoSource>();
}

}  // namespace fathom
