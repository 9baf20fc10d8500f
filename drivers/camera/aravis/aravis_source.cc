// AravisStereoSource: one capture thread triggers both cameras back to back, pairs the buffers
// by trigger (validated by device timestamps) and hands complete pairs to the consumer without
// copying: each Image lends the Aravis buffer it came in, which goes back to the stream once the
// consumer drops it. A lost camera is reported and reopened with back-off.
#include "drivers/camera/aravis/aravis_source.h"

#include "drivers/camera/capture_stats.h"

#include <arv.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace fathom {
namespace {

constexpr const char* kSideName[2] = {"left", "right"};
constexpr int kAravisBuffersPerStream = 8;

// Frame id step from `last` to `id`. GigE Vision 1.x ids are 16 bits and skip 0 on wrap
// (65535 -> 1); 64-bit ids (GEV 2 extended ids, USB3 Vision) just count.
int64_t FrameIdDelta(uint64_t id, uint64_t last) {
  if (id > 0xffff || last > 0xffff) return static_cast<int64_t>(id - last);
  int64_t a = static_cast<int64_t>(id);
  const int64_t b = static_cast<int64_t>(last);
  if (a == 0 && b > 0x8000) a = 0x10000;  // a camera that does not skip 0
  int64_t d = a - b;
  if (d < -0x7fff) d += 0xffff;
  if (d > 0x7fff) d -= 0xffff;
  return d;
}

std::string TakeError(GError** error) {
  std::string message = (*error != nullptr) ? (*error)->message : "unknown error";
  g_clear_error(error);
  return message;
}

std::string JoinStrings(const char** strings, guint n) {
  std::string joined;
  for (guint i = 0; i < n; ++i) joined += (i ? ", " : "") + std::string(strings[i]);
  return joined;
}

// The name a user gave the camera: the SFNC DeviceUserID feature, or for a GigE Vision camera
// whose description lacks it, the bootstrap register "User-defined Name" (16 bytes at 0x00E8,
// GigE Vision 2.x section 8.2). Empty when there is none.
std::string ReadUserId(ArvCamera* camera) {
  if (arv_camera_is_feature_available(camera, "DeviceUserID", nullptr)) {
    const char* user_id = arv_camera_get_string(camera, "DeviceUserID", nullptr);
    return user_id != nullptr ? user_id : "";
  }
  if (!arv_camera_is_gv_device(camera)) return "";
  constexpr guint64 kUserDefinedNameOffset = 0x00e8;
  char name[17] = {};
  GError* error = nullptr;
  if (!arv_device_read_memory(arv_camera_get_device(camera), kUserDefinedNameOffset, 16, name,
                              &error)) {
    g_clear_error(&error);
    return "";
  }
  return std::string(name, strnlen(name, 16));
}

// Every Aravis device this host sees, for error messages.
std::string ListDevices() {
  arv_update_device_list();
  std::string list;
  for (unsigned i = 0; i < arv_get_n_devices(); ++i) {
    const char* serial = arv_get_device_serial_nbr(i);
    const char* address = arv_get_device_address(i);
    list += (i ? "; " : "") + std::string(arv_get_device_id(i)) + " (serial " +
            (serial ? serial : "?") + ", address " + (address ? address : "?") + ")";
  }
  return list.empty() ? "none" : list;
}

class AravisStereoSource final : public StereoSource {
 public:
  explicit AravisStereoSource(const AravisTuning& tuning) : tuning_(tuning) {}
  ~AravisStereoSource() override {
    Stop();
    for (Camera& cam : cams_) CloseCamera(&cam, /*dead=*/!cam.connected);
  }

  CaptureStatus Open(const StereoSourceOptions& options) override;
  CaptureStatus Start() override;
  void Stop() override;
  CaptureStatus NextPair(std::chrono::milliseconds timeout, StereoFrame* frame) override;
  void SetExposure(double exposure_us) override {
    requested_exposure_us_.store(exposure_us);
    settings_dirty_.store(true);
  }
  void SetGain(double gain_db) override {
    requested_gain_db_.store(gain_db);
    settings_dirty_.store(true);
  }
  std::array<CameraInfo, 2> cameras() const override {
    std::lock_guard<std::mutex> lock(info_mutex_);
    return {cams_[0].info, cams_[1].info};
  }
  CaptureCounters Counters() const override { return stats_.Snapshot(); }
  std::string_view backend() const override { return "aravis"; }

 private:
  struct Camera {
    int side = 0;
    std::string id;           // as configured
    std::string reopen_name;  // address (GigE) or device id, to reopen after a loss
    ArvCamera* camera = nullptr;
    ArvStream* stream = nullptr;
    CameraInfo info;
    // The stream's buffers, made with the stream: one reference each is ours (the Images
    // lent from a buffer copy it, so the memory outlives a reconnect); `lent[i]` marks a buffer
    // popped from the stream and not yet given back (we hold the stream's reference then).
    std::vector<std::shared_ptr<ArvBuffer>> buffers;
    std::vector<uint8_t> lent;
    int lend_budget = 0;  // at most this many lent at once, so the stream always keeps some
    bool connected = false;
    bool have_id = false;        // last_id/last_sequence are valid
    uint64_t last_id = 0;        // frame id of the last matched frame
    uint64_t last_sequence = 0;  // ... and the trigger it belonged to
    bool have_offset = false;
    int64_t offset_ns = 0;  // host trigger time − device timestamp, smoothed
    int consecutive_missing = 0;
    int consecutive_late = 0;  // frames in a row whose trigger was already given up
    int64_t last_buffer_ns = 0;
    int64_t next_reopen_ns = 0;
    int backoff_ms = 0;
    std::string Label() const { return std::string(kSideName[side]) + " camera '" + id + "'"; }
  };
  enum class SideState : uint8_t { kPending, kOk, kIncomplete, kMissing, kNoBuffer };
  struct Pending {
    uint64_t sequence = 0;
    int64_t trigger_ns = 0;
    int64_t interval_ns = 0;  // since the previous trigger (tolerance for pairing)
    int64_t skew_ns = 0;      // between the left and the right trigger command
    double exposure_us = 0.0;
    double gain_db = 0.0;
    std::array<SideState, 2> state{};
    std::array<Image, 2> image;
    std::array<int64_t, 2> device_ns{};
    // When each side's trigger command was sent, on the clock Aravis stamps a frame's arrival
    // with (arv_buffer_get_system_timestamp: real time): a frame whose leader came in earlier
    // cannot be this trigger's.
    std::array<int64_t, 2> command_real_ns{};
  };
  static constexpr int kMaxPending = 16;
  static constexpr int64_t kReopenFlushNs = 300'000'000;
  // Triggered, frames arriving, yet none of one side's pairs with its trigger for this long
  // (each frame refused as stale, repeated or late): a state only a reopen clears.
  static constexpr int64_t kNoPairLossNs = 3'000'000'000;
  static constexpr int kQueueCapacity = 3;

  static void OnStreamEvent(void* user_data, ArvStreamCallbackType type, ArvBuffer*) {
    if (type == ARV_STREAM_CALLBACK_TYPE_BUFFER_DONE) {
      static_cast<AravisStereoSource*>(user_data)->Wake();
    }
  }
  void Wake() {
    {
      std::lock_guard<std::mutex> lock(wake_mutex_);
      wake_ = true;
    }
    wake_cv_.notify_one();
  }

  CaptureStatus OpenCamera(Camera* cam, const std::string& name, bool reopen);
  CaptureStatus Configure(Camera* cam);
  void CloseCamera(Camera* cam, bool dead);
  void CaptureLoop();
  void Trigger(int64_t now);
  void ApplySettings();
  void DrainStreams();
  // True when the buffer was lent to an Image (the stream gets it back in ReclaimBuffers).
  bool HandleBuffer(Camera* cam, ArvBuffer* buffer);
  void ReclaimBuffers(Camera* cam);
  void ExpirePending(int64_t now);
  void ResolvePending();
  void Deliver(Pending* p);
  void HandleLoss(int side, const std::string& why);
  void ServiceReconnects(int64_t now);
  // Gives up the triggers in flight: counted as missing frames, or only as dropped (Stop).
  void DropAllPending(bool missing = true);
  void Resync(Camera* cam, const char* why);
  void ReportEvent(CaptureErrorCode code, std::string message);

  const AravisTuning tuning_;
  StereoSourceOptions options_;
  std::array<Camera, 2> cams_;
  mutable std::mutex info_mutex_;
  CaptureStats stats_;

  // Capture-thread state.
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::array<Pending, kMaxPending> pending_;
  int pending_head_ = 0;
  int pending_count_ = 0;
  uint64_t next_sequence_ = 0;
  int64_t next_trigger_ns_ = 0;
  int64_t last_trigger_ns_ = 0;
  int64_t resume_after_ns_ = 0;   // after a (re)start, buffers before this are flushed
  int64_t last_pair_ns_ = 0;      // last pair delivered, or the last (re)start or resync
  int timestamp_mismatches_ = 0;  // consecutive pairs whose timestamps disagree
  bool pipelined_ = false;        // more than one trigger in flight allowed
  double exposure_us_ = 0.0;
  double gain_db_ = 0.0;

  std::atomic<double> requested_exposure_us_{0.0};
  std::atomic<double> requested_gain_db_{0.0};
  std::atomic<bool> settings_dirty_{false};
  std::atomic<int64_t> trigger_call_start_ns_{0};
  std::atomic<int> trigger_call_side_{0};
  std::atomic<bool> disconnected_{false};

  std::mutex wake_mutex_;
  std::condition_variable wake_cv_;
  bool wake_ = false;

  // Consumer hand-over: delivered pairs and one pending event (loss report).
  std::mutex out_mutex_;
  std::condition_variable out_cv_;
  std::array<StereoFrame, kQueueCapacity> queue_;
  int queue_head_ = 0;
  int queue_count_ = 0;
  CaptureErrorCode event_code_ = CaptureErrorCode::kOk;
  std::string event_message_;
  int64_t reported_stall_start_ns_ = 0;
};

CaptureStatus AravisStereoSource::Open(const StereoSourceOptions& options) {
  Stop();
  for (Camera& cam : cams_) CloseCamera(&cam, !cam.connected);
  options_ = options;
  if (options.left_id.empty() || options.right_id.empty()) {
    return CaptureStatus::Error(CaptureErrorCode::kError,
                                "cameras.left.id and cameras.right.id must name the two cameras "
                                "(serial number, user id or address)");
  }
  if (options.left_id == options.right_id) {
    return CaptureStatus::Error(CaptureErrorCode::kError,
                                "cameras.left.id and cameras.right.id are both '" +
                                    options.left_id + "'; they must name two different cameras");
  }
  exposure_us_ = options.exposure_us;
  gain_db_ = options.gain_db;
  requested_exposure_us_ = exposure_us_;
  requested_gain_db_ = gain_db_;
  settings_dirty_ = false;
  stats_.Reset();
  for (int side = 0; side < 2; ++side) {
    Camera& cam = cams_[side];
    cam = Camera();
    cam.side = side;
    cam.id = side == 0 ? options.left_id : options.right_id;
    CaptureStatus status = OpenCamera(&cam, cam.id, /*reopen=*/false);
    if (!status.ok()) {
      for (Camera& c : cams_) CloseCamera(&c, false);
      return status;
    }
  }
  if (cams_[0].info.serial == cams_[1].info.serial && !cams_[0].info.serial.empty()) {
    std::string serial = cams_[0].info.serial;
    for (Camera& c : cams_) CloseCamera(&c, false);
    return CaptureStatus::Error(CaptureErrorCode::kError,
                                "cameras.left.id and cameras.right.id both found camera serial '" +
                                    serial + "'; they must name two different cameras");
  }
  // A settings change between Open and Start applies to both from the first trigger.
  double lo = std::max(cams_[0].info.exposure_min_us, cams_[1].info.exposure_min_us);
  double hi = std::min(cams_[0].info.exposure_max_us, cams_[1].info.exposure_max_us);
  if (hi > lo) exposure_us_ = std::clamp(exposure_us_, lo, hi);
  return CaptureStatus::Ok();
}

CaptureStatus AravisStereoSource::OpenCamera(Camera* cam, const std::string& name, bool reopen) {
  GError* error = nullptr;
  ArvCamera* camera = nullptr;
  if (!reopen) {
    // Serial number, address or device id from the device list first; else let Aravis try the
    // name (an address not answering broadcast discovery); else compare DeviceUserID.
    arv_update_device_list();
    std::string device_id;
    for (unsigned i = 0; i < arv_get_n_devices() && device_id.empty(); ++i) {
      const char* serial = arv_get_device_serial_nbr(i);
      const char* address = arv_get_device_address(i);
      const char* id = arv_get_device_id(i);
      const char* physical = arv_get_device_physical_id(i);
      for (const char* candidate : {serial, address, id, physical}) {
        if (candidate != nullptr && name == candidate) device_id = id;
      }
    }
    if (!device_id.empty()) camera = arv_camera_new(device_id.c_str(), &error);
    g_clear_error(&error);
    if (camera == nullptr && name.find('.') != std::string::npos) {
      camera = arv_camera_new(name.c_str(), &error);
      g_clear_error(&error);
    }
    for (unsigned i = 0; camera == nullptr && i < arv_get_n_devices(); ++i) {
      ArvCamera* probe = arv_camera_new(arv_get_device_id(i), &error);
      g_clear_error(&error);
      if (probe == nullptr) continue;
      if (ReadUserId(probe) == name) {
        camera = probe;
        break;
      }
      g_object_unref(probe);
    }
    if (camera == nullptr) {
      return CaptureStatus::Error(
          CaptureErrorCode::kError,
          cam->Label() +
              ": no camera with that serial number, user id or address was found "
              "(cameras seen: " +
              ListDevices() + ")");
    }
  } else {
    camera = arv_camera_new(name.c_str(), &error);
    if (camera == nullptr) {
      return CaptureStatus::Error(CaptureErrorCode::kDisconnected,
                                  cam->Label() + ": " + TakeError(&error));
    }
    const char* serial = arv_camera_get_device_serial_number(camera, nullptr);
    if (serial == nullptr || cam->info.serial != serial) {
      g_object_unref(camera);
      return CaptureStatus::Error(CaptureErrorCode::kDisconnected,
                                  cam->Label() + ": a different camera answers at " + name);
    }
  }
  cam->camera = camera;
  CaptureStatus status = Configure(cam);
  if (!status.ok()) {
    CloseCamera(cam, false);
    if (reopen) status.code = CaptureErrorCode::kDisconnected;
    return status;
  }
  cam->connected = true;
  return CaptureStatus::Ok();
}

CaptureStatus AravisStereoSource::Configure(Camera* cam) {
  ArvCamera* c = cam->camera;
  GError* error = nullptr;
  const std::string label = cam->Label();
  auto fail = [&](const std::string& what) {
    return CaptureStatus::Error(CaptureErrorCode::kError, label + ": " + what);
  };

  CameraInfo info;
  auto str = [](const char* s) { return std::string(s != nullptr ? s : ""); };
  info.vendor = str(arv_camera_get_vendor_name(c, nullptr));
  info.model = str(arv_camera_get_model_name(c, nullptr));
  info.serial = str(arv_camera_get_device_serial_number(c, nullptr));
  info.user_id = ReadUserId(c);
  ArvDevice* device = arv_camera_get_device(c);
  if (arv_camera_is_gv_device(c)) {
    info.transport = "GigE Vision";
    GSocketAddress* address = arv_gv_device_get_device_address(ARV_GV_DEVICE(device));
    if (address != nullptr) {
      char* text = g_inet_address_to_string(
          g_inet_socket_address_get_address(G_INET_SOCKET_ADDRESS(address)));
      info.address = text;
      g_free(text);
    }
    cam->reopen_name = info.address;
  } else {
    info.transport = arv_camera_is_uv_device(c) ? "USB3 Vision" : "Aravis";
    info.address = str(arv_camera_get_device_id(c, nullptr));
    cam->reopen_name = info.address;
  }
  g_clear_error(&error);

  // Pixel format: only what the pipeline understands, and only if the camera offers it.
  const std::string format_name(PixelFormatName(options_.pixel_format));
  guint n_formats = 0;
  const char** formats = arv_camera_dup_available_pixel_formats_as_strings(c, &n_formats, &error);
  bool offered = false;
  for (guint i = 0; i < n_formats; ++i) offered = offered || format_name == formats[i];
  const std::string offered_list = JoinStrings(formats, n_formats);
  g_free(formats);
  g_clear_error(&error);
  if (!offered) {
    return fail("PixelFormat " + format_name + " is not supported (the camera offers " +
                offered_list + ")");
  }
  arv_camera_set_pixel_format_from_string(c, format_name.c_str(), &error);
  if (error != nullptr) return fail("PixelFormat " + format_name + ": " + TakeError(&error));

  // Region of interest.
  gint sensor_w = 0, sensor_h = 0;
  arv_camera_get_sensor_size(c, &sensor_w, &sensor_h, &error);
  g_clear_error(&error);
  const int width = options_.width > 0 ? options_.width : sensor_w;
  const int height = options_.height > 0 ? options_.height : sensor_h;
  if (options_.offset_x + width > sensor_w || options_.offset_y + height > sensor_h ||
      options_.offset_x < 0 || options_.offset_y < 0) {
    return fail("ROI " + std::to_string(width) + "x" + std::to_string(height) + "+" +
                std::to_string(options_.offset_x) + "+" + std::to_string(options_.offset_y) +
                " does not fit the " + std::to_string(sensor_w) + "x" + std::to_string(sensor_h) +
                " sensor");
  }
  arv_camera_set_region(c, options_.offset_x, options_.offset_y, width, height, &error);
  g_clear_error(&error);
  gint x = 0, y = 0, w = 0, h = 0;
  arv_camera_get_region(c, &x, &y, &w, &h, &error);
  g_clear_error(&error);
  if (w != width || h != height || x != options_.offset_x || y != options_.offset_y) {
    return fail("ROI " + std::to_string(width) + "x" + std::to_string(height) + "+" +
                std::to_string(options_.offset_x) + "+" + std::to_string(options_.offset_y) +
                " was not accepted (the camera set " + std::to_string(w) + "x" + std::to_string(h) +
                "+" + std::to_string(x) + "+" + std::to_string(y) +
                "; check the width/offset increments)");
  }
  info.width = w;
  info.height = h;
  info.offset_x = x;
  info.offset_y = y;
  info.pixel_format = options_.pixel_format;

  // Trigger: FrameStart, On, Software (arv_camera_set_trigger also switches off the others).
  arv_camera_set_acquisition_mode(c, ARV_ACQUISITION_MODE_CONTINUOUS, &error);
  g_clear_error(&error);
  if (!arv_camera_is_software_trigger_supported(c, nullptr)) {
    return fail("TriggerSource Software is not supported, so the pair cannot be triggered");
  }
  arv_camera_set_trigger(c, "Software", &error);
  if (error != nullptr) {
    g_clear_error(&error);
    arv_camera_set_string(c, "TriggerSelector", "FrameStart", &error);
    g_clear_error(&error);
    arv_camera_set_string(c, "TriggerMode", "On", &error);
    g_clear_error(&error);
    arv_camera_set_string(c, "TriggerSource", "Software", &error);
    if (error != nullptr) return fail("TriggerSource Software: " + TakeError(&error));
  }

  // Exposure and gain, manual.
  if (arv_camera_is_exposure_auto_available(c, nullptr)) {
    arv_camera_set_exposure_time_auto(c, ARV_AUTO_OFF, nullptr);
  }
  if (arv_camera_is_gain_auto_available(c, nullptr)) {
    arv_camera_set_gain_auto(c, ARV_AUTO_OFF, nullptr);
  }
  arv_camera_get_exposure_time_bounds(c, &info.exposure_min_us, &info.exposure_max_us, &error);
  g_clear_error(&error);
  arv_camera_get_gain_bounds(c, &info.gain_min_db, &info.gain_max_db, &error);
  g_clear_error(&error);
  arv_camera_set_exposure_time(c, exposure_us_, &error);
  if (error != nullptr) {
    return fail("ExposureTime " + std::to_string(exposure_us_) + " us: " + TakeError(&error));
  }
  if (arv_camera_is_gain_available(c, nullptr)) {
    arv_camera_set_gain(c, std::clamp(gain_db_, info.gain_min_db, info.gain_max_db), &error);
    if (error != nullptr)
      return fail("Gain " + std::to_string(gain_db_) + ": " + TakeError(&error));
  }

  // GigE: the packet size the path allows (or the configured one), resend on.
  if (arv_camera_is_gv_device(c)) {
    if (options_.packet_size > 0) {
      arv_camera_gv_set_packet_size(c, options_.packet_size, &error);
      if (error != nullptr) {
        return fail("packet_size " + std::to_string(options_.packet_size) + ": " +
                    TakeError(&error));
      }
    } else {
      arv_camera_gv_auto_packet_size(c, &error);
      g_clear_error(&error);
    }
    info.packet_size = static_cast<int>(arv_camera_gv_get_packet_size(c, nullptr));
  }

  // Stream with its own few Aravis buffers (allocated here, not per frame).
  ArvStream* stream = arv_camera_create_stream(c, &AravisStereoSource::OnStreamEvent, this, &error);
  if (stream == nullptr) return fail("cannot create the stream: " + TakeError(&error));
  if (ARV_IS_GV_STREAM(stream)) {
    g_object_set(stream, "packet-resend", ARV_GV_STREAM_PACKET_RESEND_ALWAYS, "socket-buffer",
                 ARV_GV_STREAM_SOCKET_BUFFER_AUTO, "frame-retention",
                 static_cast<guint>(tuning_.frame_retention_ms * 1000), nullptr);
  }
  // The consumer may hold up to `lend_budget` frames (queue, pairs in flight, the frame it
  // works on); the stream keeps kAravisBuffersPerStream more to receive into meanwhile.
  const guint payload = arv_camera_get_payload(c, nullptr);
  cam->lend_budget =
      std::max(options_.buffers_per_camera, kQueueCapacity + tuning_.max_in_flight + 2);
  const int total = kAravisBuffersPerStream + cam->lend_budget;
  cam->buffers.clear();  // Images still alive keep their buffers' memory
  cam->lent.assign(total, 0);
  for (int i = 0; i < total; ++i) {
    ArvBuffer* buffer = arv_buffer_new_allocate(payload);
    cam->buffers.emplace_back(buffer, [](ArvBuffer* b) { g_object_unref(b); });
    arv_stream_push_buffer(stream, ARV_BUFFER(g_object_ref(buffer)));  // the stream's reference
  }
  cam->stream = stream;
  {
    std::lock_guard<std::mutex> lock(info_mutex_);
    cam->info = info;
  }
  if (running_) {
    arv_camera_start_acquisition(c, &error);
    if (error != nullptr) return fail("AcquisitionStart: " + TakeError(&error));
  }
  return CaptureStatus::Ok();
}

void AravisStereoSource::CloseCamera(Camera* cam, bool dead) {
  if (cam->camera == nullptr) return;
  if (!dead) arv_camera_stop_acquisition(cam->camera, nullptr);
  if (cam->stream != nullptr) {
    g_object_unref(cam->stream);
    cam->stream = nullptr;
  }
  // Buffers lent out: drop the stream's reference we held; Images still alive keep theirs.
  for (size_t i = 0; i < cam->buffers.size(); ++i) {
    if (cam->lent[i]) g_object_unref(cam->buffers[i].get());
  }
  cam->buffers.clear();
  cam->lent.clear();
  g_object_unref(cam->camera);
  cam->camera = nullptr;
  cam->connected = false;
}

CaptureStatus AravisStereoSource::Start() {
  if (running_) return CaptureStatus::Ok();
  if (cams_[0].camera == nullptr || cams_[1].camera == nullptr) {
    return CaptureStatus::Error(CaptureErrorCode::kError, "Start before a successful Open");
  }
  GError* error = nullptr;
  for (Camera& cam : cams_) {
    arv_camera_start_acquisition(cam.camera, &error);
    if (error != nullptr) {
      return CaptureStatus::Error(CaptureErrorCode::kError,
                                  cam.Label() + ": AcquisitionStart: " + TakeError(&error));
    }
    cam.have_offset = false;
    cam.have_id = false;
  }
  pending_head_ = pending_count_ = 0;
  {
    std::lock_guard<std::mutex> lock(out_mutex_);
    queue_head_ = queue_count_ = 0;
    event_code_ = CaptureErrorCode::kOk;
  }
  const int64_t now = MonotonicNowNs();
  resume_after_ns_ = now + 20'000'000;  // flush anything sent before the first trigger
  last_pair_ns_ = now;
  next_trigger_ns_ = resume_after_ns_;
  disconnected_ = false;
  running_ = true;
  thread_ = std::thread([this] { CaptureLoop(); });
  return CaptureStatus::Ok();
}

void AravisStereoSource::Stop() {
  if (!running_) return;
  running_ = false;
  Wake();
  if (thread_.joinable()) thread_.join();
  for (Camera& cam : cams_) {
    if (cam.connected) arv_camera_stop_acquisition(cam.camera, nullptr);
  }
  DropAllPending(/*missing=*/false);
  std::lock_guard<std::mutex> lock(out_mutex_);
  for (StereoFrame& f : queue_) f = StereoFrame();
  for (int i = 0; i < queue_count_; ++i) stats_.AddDropped();  // never delivered
  queue_count_ = 0;
  out_cv_.notify_all();
}

void AravisStereoSource::CaptureLoop() {
  const int64_t period_ns =
      options_.rate_hz > 0.0 ? static_cast<int64_t>(1e9 / options_.rate_hz) : 0;
  // Free-running (rate 0) triggers one pair at a time: cameras ignore (or merge) a trigger
  // that arrives while they are still busy, and that would shift the pairing.
  const int max_in_flight = std::clamp(period_ns > 0 ? tuning_.max_in_flight : 1, 1, kMaxPending);
  pipelined_ = max_in_flight > 1;
  const int64_t cpu_start_ns = ThreadCpuNowNs();
  while (running_) {
    int64_t now = MonotonicNowNs();
    ServiceReconnects(now);
    DrainStreams();
    ExpirePending(MonotonicNowNs());
    ResolvePending();
    now = MonotonicNowNs();
    const bool both = cams_[0].connected && cams_[1].connected;
    if (both && now >= next_trigger_ns_ && now >= resume_after_ns_ &&
        pending_count_ < max_in_flight && pending_count_ < kMaxPending) {
      if (settings_dirty_ && pending_count_ == 0) ApplySettings();
      if (!settings_dirty_) {
        Trigger(now);
        // Behind schedule (a stalled thread), catch up gradually, never back to back: a camera
        // ignores or merges a trigger that comes while it is still busy with the last one, which
        // shifts the pairing, and the timestamp check has next to no tolerance between the two.
        next_trigger_ns_ =
            period_ns > 0 ? std::max(next_trigger_ns_ + period_ns, now + period_ns / 2) : now;
        continue;
      }
    }
    // Sleep until a buffer arrives, the next trigger is due, or 5 ms (timeouts, reconnects).
    int64_t wait_ns = 5'000'000;
    if (both && pending_count_ < max_in_flight) {
      wait_ns = std::clamp<int64_t>(next_trigger_ns_ - now, 0, wait_ns);
    }
    std::unique_lock<std::mutex> lock(wake_mutex_);
    stats_.SetCaptureCpuNs(ThreadCpuNowNs() - cpu_start_ns);
    wake_cv_.wait_for(lock, std::chrono::nanoseconds(wait_ns),
                      [this] { return wake_ || !running_; });
    wake_ = false;
  }
}

void AravisStereoSource::ApplySettings() {
  settings_dirty_ = false;
  const double lo = std::max(cams_[0].info.exposure_min_us, cams_[1].info.exposure_min_us);
  const double hi = std::min(cams_[0].info.exposure_max_us, cams_[1].info.exposure_max_us);
  double exposure = requested_exposure_us_.load();
  if (hi > lo) exposure = std::clamp(exposure, lo, hi);
  const double glo = std::max(cams_[0].info.gain_min_db, cams_[1].info.gain_min_db);
  const double ghi = std::min(cams_[0].info.gain_max_db, cams_[1].info.gain_max_db);
  double gain = requested_gain_db_.load();
  if (ghi >= glo) gain = std::clamp(gain, glo, ghi);
  for (Camera& cam : cams_) {
    GError* error = nullptr;
    if (exposure != exposure_us_) arv_camera_set_exposure_time(cam.camera, exposure, &error);
    if (error != nullptr) {
      spdlog::warn("{}: ExposureTime {} us: {}", cam.Label(), exposure, TakeError(&error));
    }
    if (gain != gain_db_ && arv_camera_is_gain_available(cam.camera, nullptr)) {
      arv_camera_set_gain(cam.camera, gain, &error);
    }
    if (error != nullptr) spdlog::warn("{}: Gain {} dB: {}", cam.Label(), gain, TakeError(&error));
  }
  exposure_us_ = exposure;
  gain_db_ = gain;
}

void AravisStereoSource::Trigger(int64_t now) {
  Pending& p = pending_[(pending_head_ + pending_count_) % kMaxPending];
  p.sequence = next_sequence_++;
  p.interval_ns = last_trigger_ns_ > 0 ? now - last_trigger_ns_ : INT64_MAX / 4;
  p.exposure_us = exposure_us_;
  p.gain_db = gain_db_;
  p.state = {SideState::kPending, SideState::kPending};
  p.device_ns = {0, 0};
  int64_t call_ns[2] = {0, 0};
  for (int side = 0; side < 2; ++side) {
    GError* error = nullptr;
    p.command_real_ns[side] = g_get_real_time() * 1000;
    call_ns[side] = MonotonicNowNs();
    trigger_call_side_ = side;
    trigger_call_start_ns_ = call_ns[side];
    arv_camera_software_trigger(cams_[side].camera, &error);
    trigger_call_start_ns_ = 0;
    if (error != nullptr) {
      const std::string why = "TriggerSoftware failed: " + TakeError(&error);
      // The pair of this trigger cannot complete; the surviving camera's frame is flushed.
      stats_.AddTrigger(0.0);
      stats_.AddMissing();
      HandleLoss(side, why);
      return;
    }
  }
  p.trigger_ns = (call_ns[0] + call_ns[1]) / 2;
  p.skew_ns = call_ns[1] - call_ns[0];
  last_trigger_ns_ = p.trigger_ns;
  ++pending_count_;
  stats_.AddTrigger((call_ns[1] - call_ns[0]) * 1e-3);
}

void AravisStereoSource::DrainStreams() {
  for (Camera& cam : cams_) {
    if (!cam.connected || cam.stream == nullptr) continue;
    ReclaimBuffers(&cam);
    while (ArvBuffer* buffer = arv_stream_try_pop_buffer(cam.stream)) {
      if (!HandleBuffer(&cam, buffer)) arv_stream_push_buffer(cam.stream, buffer);
    }
  }
}

void AravisStereoSource::ReclaimBuffers(Camera* cam) {
  for (size_t i = 0; i < cam->buffers.size(); ++i) {
    if (!cam->lent[i]) continue;
    // Only this thread copies the buffer's reference, so use_count()==1 is stable once seen;
    // the fence pairs with the consumer's release of its last copy, so its reads of the pixels
    // happen before the stream writes the buffer again.
    if (cam->buffers[i].use_count() != 1) continue;
    std::atomic_thread_fence(std::memory_order_acquire);
    cam->lent[i] = 0;
    arv_stream_push_buffer(cam->stream, cam->buffers[i].get());  // gives the reference back
  }
}

bool AravisStereoSource::HandleBuffer(Camera* cam, ArvBuffer* buffer) {
  const int side = cam->side;
  const int64_t now = MonotonicNowNs();
  cam->last_buffer_ns = now;
  if (now < resume_after_ns_) return false;  // flushed: from before the (re)start
  int64_t device_ns = static_cast<int64_t>(arv_buffer_get_timestamp(buffer));
  if (device_ns == 0) device_ns = static_cast<int64_t>(arv_buffer_get_system_timestamp(buffer));

  // Which trigger is this? Each trigger makes one frame per camera, so the frame id counts
  // triggers: after the first frame (matched to the oldest waiting trigger) the id step gives
  // the trigger. Device timestamps then check the match.
  const uint64_t frame_id = arv_buffer_get_frame_id(buffer);
  int match = -1;
  if (!cam->have_id) {
    for (int k = 0; k < pending_count_ && match < 0; ++k) {
      if (pending_[(pending_head_ + k) % kMaxPending].state[side] == SideState::kPending) match = k;
    }
    // The first frame after a (re)start is matched to the oldest waiting trigger, unless it
    // arrived before that trigger was even sent: then it is a late frame of a trigger given up
    // (or, from a reopened camera, of a trigger latched before the loss). Only a complete frame
    // has a received leader, hence a meaningful arrival time.
    if (match >= 0 && arv_buffer_get_status(buffer) == ARV_BUFFER_STATUS_SUCCESS &&
        static_cast<int64_t>(arv_buffer_get_system_timestamp(buffer)) <
            pending_[(pending_head_ + match) % kMaxPending].command_real_ns[side]) {
      return false;
    }
  } else {
    const int64_t step = FrameIdDelta(frame_id, cam->last_id);
    if (step <= 0) return false;  // repeated or older frame
    const uint64_t sequence = cam->last_sequence + static_cast<uint64_t>(step);
    cam->last_id = frame_id;
    cam->last_sequence = sequence;
    for (int k = 0; k < pending_count_ && match < 0; ++k) {
      if (pending_[(pending_head_ + k) % kMaxPending].sequence == sequence) match = k;
    }
    if (match < 0 && sequence >= next_sequence_) {
      // More frames than triggers: the count is off; relearn from the next trigger on.
      Resync(cam, "frame id ahead of the triggers");
      return false;
    }
    if (match < 0) {
      // Its trigger was already given up: now and then a late frame. Every frame, though,
      // means the camera missed a trigger (a trigger command that stalled) and its ids now
      // name the trigger before their own, always given up by then: relearn.
      if (++cam->consecutive_late >= 3) Resync(cam, "frame ids behind the triggers");
      return false;
    }
    cam->consecutive_late = 0;
  }
  if (match < 0) return false;  // its trigger was already given up (late frame)
  Pending& matched = pending_[(pending_head_ + match) % kMaxPending];
  if (matched.state[side] != SideState::kPending) return false;
  cam->have_id = true;
  cam->last_id = frame_id;
  cam->last_sequence = matched.sequence;
  // Frames come in order: older triggers still waiting on this side lost theirs.
  for (int k = 0; k < match; ++k) {
    Pending& older = pending_[(pending_head_ + k) % kMaxPending];
    if (older.state[side] == SideState::kPending) older.state[side] = SideState::kMissing;
  }
  Pending& p = pending_[(pending_head_ + match) % kMaxPending];
  p.device_ns[side] = device_ns;
  if (arv_buffer_get_status(buffer) != ARV_BUFFER_STATUS_SUCCESS) {
    p.state[side] = SideState::kIncomplete;
    return false;
  }
  size_t size = 0;
  const void* data = arv_buffer_get_image_data(buffer, &size);
  const int w = arv_buffer_get_image_width(buffer);
  const int h = arv_buffer_get_image_height(buffer);
  const size_t needed = static_cast<size_t>(cam->info.width) * cam->info.height *
                        BytesPerPixel(cam->info.pixel_format);
  if (data == nullptr || size < needed || w != cam->info.width || h != cam->info.height) {
    p.state[side] = SideState::kIncomplete;
    return false;
  }
  int slot = -1;
  int lent = 0;
  for (size_t i = 0; i < cam->buffers.size(); ++i) {
    if (cam->buffers[i].get() == buffer) slot = static_cast<int>(i);
    lent += cam->lent[i];
  }
  if (slot < 0 || lent >= cam->lend_budget) {  // the consumer holds too many frames
    p.state[side] = SideState::kNoBuffer;
    return false;
  }
  // Zero copy: the Image lends the Aravis buffer through its pre-made reference (copying a
  // shared_ptr does not allocate); ReclaimBuffers() pushes it back once every copy is gone.
  cam->lent[slot] = 1;
  p.image[side] = Image::Wrap(static_cast<uint8_t*>(const_cast<void*>(data)), w, h,
                              w * BytesPerPixel(cam->info.pixel_format), cam->info.pixel_format,
                              std::shared_ptr<const void>(cam->buffers[slot]));
  p.state[side] = SideState::kOk;
  return true;
}

void AravisStereoSource::ExpirePending(int64_t now) {
  const int64_t timeout_ns = static_cast<int64_t>(std::max(options_.timeout_ms, 1)) * 1'000'000;
  for (int k = 0; k < pending_count_; ++k) {
    Pending& p = pending_[(pending_head_ + k) % kMaxPending];
    if (now - p.trigger_ns < timeout_ns) break;
    for (SideState& s : p.state) {
      if (s == SideState::kPending) s = SideState::kMissing;
    }
  }
  // A camera that answers triggers but sends nothing for a second is treated as lost.
  for (Camera& cam : cams_) {
    if (cam.connected && cam.consecutive_missing >= 5 && now - cam.last_buffer_ns > 1'000'000'000) {
      HandleLoss(cam.side, "no frames for 1 s although triggered");
      return;
    }
    if (cam.connected && cam.consecutive_missing >= 5 && now - last_pair_ns_ > kNoPairLossNs) {
      HandleLoss(cam.side, "frames come, but none paired with its trigger for 3 s");
      return;
    }
  }
}

void AravisStereoSource::ResolvePending() {
  while (pending_count_ > 0) {
    Pending& p = pending_[pending_head_];
    if (p.state[0] == SideState::kPending || p.state[1] == SideState::kPending) break;
    for (int side = 0; side < 2; ++side) {
      cams_[side].consecutive_missing =
          p.state[side] == SideState::kMissing ? cams_[side].consecutive_missing + 1 : 0;
    }
    auto any = [&](SideState s) { return p.state[0] == s || p.state[1] == s; };
    if (p.state[0] == SideState::kOk && p.state[1] == SideState::kOk) {
      // Both cameras' timestamps, mapped to the host clock, must tell the same trigger time; a
      // camera that skipped a trigger shows up as a shift of one trigger interval.
      // Only pipelined triggering can shift; one trigger at a time is paired by construction.
      if (pipelined_ && cams_[0].have_offset && cams_[1].have_offset) {
        const int64_t error_ns[2] = {p.trigger_ns - p.device_ns[0] - cams_[0].offset_ns,
                                     p.trigger_ns - p.device_ns[1] - cams_[1].offset_ns};
        // The host's own dispatch skew separates the two exposures legitimately.
        const int64_t tolerance_ns = std::max<int64_t>(p.interval_ns / 2, 2'000'000) + p.skew_ns;
        if (std::llabs(error_ns[0] - error_ns[1]) > tolerance_ns) {
          stats_.AddDropped();
          p.image = {Image(), Image()};
          pending_head_ = (pending_head_ + 1) % kMaxPending;
          --pending_count_;
          if (++timestamp_mismatches_ >= 3) {
            timestamp_mismatches_ = 0;
            Resync(&cams_[0], "the two cameras' timestamps disagree");
            return;
          }
          continue;
        }
      }
      timestamp_mismatches_ = 0;
      Deliver(&p);
    } else if (any(SideState::kIncomplete)) {
      stats_.AddIncomplete();
    } else if (any(SideState::kNoBuffer)) {
      stats_.AddQueueFull();
    } else {
      stats_.AddMissing();
    }
    p.image = {Image(), Image()};
    pending_head_ = (pending_head_ + 1) % kMaxPending;
    --pending_count_;
  }
}

void AravisStereoSource::Deliver(Pending* p) {
  // Learn each camera's clock offset from accepted pairs (slowly, to ride out jitter).
  for (int side = 0; side < 2; ++side) {
    Camera& cam = cams_[side];
    const int64_t offset = p->trigger_ns - p->device_ns[side];
    if (!cam.have_offset) {
      cam.offset_ns = offset;
      cam.have_offset = true;
    } else {
      cam.offset_ns += (offset - cam.offset_ns) / 8;
    }
  }
  last_pair_ns_ = MonotonicNowNs();
  std::lock_guard<std::mutex> lock(out_mutex_);
  if (queue_count_ == kQueueCapacity) {  // consumer too slow: drop the oldest
    queue_[queue_head_] = StereoFrame();
    queue_head_ = (queue_head_ + 1) % kQueueCapacity;
    --queue_count_;
    stats_.AddQueueFull();
  }
  StereoFrame& f = queue_[(queue_head_ + queue_count_) % kQueueCapacity];
  f.sequence = p->sequence;
  f.trigger_time_ns = p->trigger_ns;
  for (int side = 0; side < 2; ++side) {
    f.exposure_start_ns[side] = p->device_ns[side] + cams_[side].offset_ns;
  }
  f.exposure_us = p->exposure_us;
  f.gain_db = p->gain_db;
  f.left = std::move(p->image[0]);
  f.right = std::move(p->image[1]);
  ++queue_count_;
  out_cv_.notify_one();
}

void AravisStereoSource::DropAllPending(bool missing) {
  while (pending_count_ > 0) {
    if (missing) {
      stats_.AddMissing();
    } else {
      stats_.AddDropped();
    }
    pending_[pending_head_].image = {Image(), Image()};
    pending_head_ = (pending_head_ + 1) % kMaxPending;
    --pending_count_;
  }
}

void AravisStereoSource::Resync(Camera* cam, const char* why) {
  spdlog::warn("{}: {}; dropping the pairs in flight and resynchronising", cam->Label(), why);
  stats_.AddResync();
  DropAllPending();
  for (Camera& c : cams_) {
    c.have_id = false;
    c.have_offset = false;
    c.consecutive_late = 0;
  }
  resume_after_ns_ = MonotonicNowNs() + 100'000'000;
  next_trigger_ns_ = resume_after_ns_;
  last_pair_ns_ = resume_after_ns_;
}

void AravisStereoSource::ReportEvent(CaptureErrorCode code, std::string message) {
  std::lock_guard<std::mutex> lock(out_mutex_);
  event_code_ = code;
  event_message_ = std::move(message);
  out_cv_.notify_all();
}

void AravisStereoSource::HandleLoss(int side, const std::string& why) {
  Camera& cam = cams_[side];
  spdlog::warn("{} lost: {}; reopening", cam.Label(), why);
  stats_.AddDisconnect();
  disconnected_ = true;
  ReportEvent(CaptureErrorCode::kDisconnected, cam.Label() + " lost (" + why + "); reopening");
  DropAllPending();
  CloseCamera(&cam, /*dead=*/true);
  for (Camera& c : cams_) {
    c.have_offset = false;
    c.have_id = false;
    c.consecutive_late = 0;
  }
  cam.consecutive_missing = 0;
  cam.backoff_ms = tuning_.reopen_first_ms;
  cam.next_reopen_ns = MonotonicNowNs() + cam.backoff_ms * 1'000'000LL;
}

void AravisStereoSource::ServiceReconnects(int64_t now) {
  for (Camera& cam : cams_) {
    if (cam.connected || now < cam.next_reopen_ns || !running_) continue;
    CaptureStatus status = OpenCamera(&cam, cam.reopen_name, /*reopen=*/true);
    if (!status.ok()) {
      cam.backoff_ms = std::min(cam.backoff_ms * 2, tuning_.reopen_max_ms);
      cam.next_reopen_ns = MonotonicNowNs() + cam.backoff_ms * 1'000'000LL;
      continue;
    }
    spdlog::info("{} reopened", cam.Label());
    stats_.AddReconnect();
    // Settings the consumer asked for while it was away apply to both before the next pair.
    exposure_us_ = -1.0;
    gain_db_ = -1e9;
    settings_dirty_ = true;
    // Flush what the survivor still sends, and whatever the reopened camera still answers from
    // before the loss (a trigger command retried into it may be latched until it streams).
    resume_after_ns_ = MonotonicNowNs() + kReopenFlushNs;
    next_trigger_ns_ = resume_after_ns_;
    last_pair_ns_ = resume_after_ns_;
    last_trigger_ns_ = 0;
    disconnected_ = !(cams_[0].connected && cams_[1].connected);
  }
}

CaptureStatus AravisStereoSource::NextPair(std::chrono::milliseconds timeout, StereoFrame* frame) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  std::unique_lock<std::mutex> lock(out_mutex_);
  while (true) {
    if (event_code_ != CaptureErrorCode::kOk) {
      CaptureStatus status{event_code_, std::move(event_message_)};
      event_code_ = CaptureErrorCode::kOk;
      event_message_.clear();
      return status;
    }
    if (queue_count_ > 0) {
      *frame = std::move(queue_[queue_head_]);
      queue_[queue_head_] = StereoFrame();
      queue_head_ = (queue_head_ + 1) % kQueueCapacity;
      --queue_count_;
      lock.unlock();
      stats_.AddPair(MonotonicNowNs());
      return CaptureStatus::Ok();
    }
    if (!running_) return CaptureStatus::Error(CaptureErrorCode::kEndOfStream, "");
    // A trigger call that does not come back means that camera is gone: say so now, before
    // Aravis' retries give up.
    const int64_t stall_start = trigger_call_start_ns_.load();
    if (stall_start != 0 && stall_start != reported_stall_start_ns_ &&
        MonotonicNowNs() - stall_start > tuning_.trigger_stall_ms * 1'000'000LL) {
      reported_stall_start_ns_ = stall_start;
      return CaptureStatus::Error(
          CaptureErrorCode::kDisconnected,
          cams_[trigger_call_side_.load()].Label() + " does not answer the trigger command");
    }
    const auto now = std::chrono::steady_clock::now();
    if (now >= deadline) break;
    out_cv_.wait_for(lock, std::min<std::chrono::steady_clock::duration>(
                               deadline - now, std::chrono::milliseconds(50)));
  }
  if (disconnected_) {
    return CaptureStatus::Error(CaptureErrorCode::kDisconnected, "a camera is still reconnecting");
  }
  stats_.AddTimeout();
  return CaptureStatus::Error(CaptureErrorCode::kTimeout, "");
}

}  // namespace

std::unique_ptr<StereoSource> NewAravisStereoSource(const AravisTuning& tuning) {
  return std::make_unique<AravisStereoSource>(tuning);
}

std::unique_ptr<StereoSource> NewAravisStereoSource() {
  return NewAravisStereoSource(AravisTuning());
}

}  // namespace fathom
