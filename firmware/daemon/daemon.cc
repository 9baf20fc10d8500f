// Daemon: wires fathomd's parts together and owns its threads. The roles live in their own
// files: control_path (the control thread: commands, survey state machine, folders, map
// files), tracking_loop (the tracking thread), survey_saving (the survey as the tracking
// thread sees it), map_mirror (the mapping thread's updates for viewers and sparse.ply),
// housekeeping (the house thread: monitor, GPIO, watchdog, stats.json). The capture thread's
// loop is here.
#include "firmware/daemon/daemon.h"

#include "drivers/camera/stereo_source.h"
#include "drivers/camera/stereo_source_factory.h"
#include "drivers/gpio/gpio_panel.h"
#include "firmware/app/thread_policy.h"
#include "firmware/daemon/control_path.h"
#include "firmware/daemon/daemon_stats.h"
#include "firmware/daemon/housekeeping.h"
#include "firmware/daemon/map_mirror.h"
#include "firmware/daemon/tracking_actions.h"
#include "firmware/daemon/tracking_loop.h"
#include "firmware/daemon/tracking_pipeline.h"
#include "firmware/survey/survey_report.h"
#include "firmware/web/control_token.h"
#include "firmware/web/web_server.h"
#include "slam/base/bounded_queue.h"
#include "slam/camera/rig_io.h"

#include <pthread.h>
#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <systemd/sd-daemon.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <thread>

namespace fathom {
namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;

constexpr size_t kCaptureQueueCapacity = 2;  // pairs waiting for tracking; oldest dropped
constexpr size_t kMaxWebConnections = 64;    // every kind; a flood beyond is closed at once
constexpr rlim_t kFdsKeptForSaving = 256;    // descriptors the web server may never take

// The names a phone may reach the device by besides its IP address: <device.name>.local and
// the host's own name (mDNS announces it as <hostname>.local).
std::vector<std::string> DeviceHostNames(const std::string& device_name) {
  std::vector<std::string> names = {device_name, device_name + ".local"};
  char host[256] = {};
  if (::gethostname(host, sizeof(host) - 1) == 0 && host[0] != '\0') {
    names.push_back(host);
    names.push_back(std::string(host) + ".local");
  }
  return names;
}

// Raises the descriptor limit to its hard maximum and keeps the web server's connections well
// below it, so the survey writer always finds descriptors.
size_t MaxWebConnections() {
  rlimit limit{};
  if (::getrlimit(RLIMIT_NOFILE, &limit) != 0) return kMaxWebConnections;
  if (limit.rlim_cur < limit.rlim_max) {
    limit.rlim_cur = limit.rlim_max;
    ::setrlimit(RLIMIT_NOFILE, &limit);
    ::getrlimit(RLIMIT_NOFILE, &limit);
  }
  if (limit.rlim_cur <= kFdsKeptForSaving + 16) return 8;
  const size_t n = std::min<size_t>(kMaxWebConnections, limit.rlim_cur - kFdsKeptForSaving);
  if (n < kMaxWebConnections) {
    spdlog::warn("fathomd: {} file descriptors allowed; at most {} web connections", limit.rlim_cur,
                 n);
  }
  return n;
}

// /api/surveys/<name>/report.html: the report of a closed survey (web I/O thread).
bool ServeSurveyReport(const std::string& dir, const std::string& ui_dir, std::string* html,
                       int* status, std::string* error) {
  std::string text;
  if (!ReadTextFile(dir + "/" + kSurveyJson, &text)) {
    *status = 404;
    *error = "no such survey";
    return false;
  }
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object() || !j.value("closed", false)) {
    *status = 409;
    *error =
        "the survey is still open (or was interrupted: run fathom survey check); its report "
        "comes once it is closed";
    return false;
  }
  *status = 500;
  return MakeSurveyReport(dir, ui_dir, html, error);
}

}  // namespace

struct DaemonImpl : public SlamPublisher {
  DaemonOptions options;
  RigCalibration rig;
  std::unique_ptr<StereoSource> source;
  std::unique_ptr<TrackingPipeline> pipeline;
  std::unique_ptr<web::WebServer> web;
  std::unique_ptr<GpioPanel> gpio;
  std::unique_ptr<ControlPath> control;
  std::unique_ptr<TrackingLoop> tracking;
  std::unique_ptr<Housekeeping> house;
  std::string surveys_dir;
  std::string token;
  std::vector<CaptureTarget> targets;

  BoundedQueue<StereoFrame> capture_queue{kCaptureQueueCapacity};
  TrackingActions actions;
  DaemonStats stats;
  MapMirror mirror;
  std::atomic<bool> stopping{false};
  std::atomic<bool> source_ended{false};
  std::atomic<bool> camera_fault{false};
  std::atomic<int64_t> tracking_heartbeat{0};  // increments every tracking-loop turn
  std::atomic<int> decimation{1};
  // What capture [0] and tracking [1] got of realtime.* (stats.json "threads").
  void ApplyPolicy(int index, const std::string& name, const ThreadPolicy& policy) {
    const ThreadPolicyResult r = ApplyThreadPolicy(name, policy);
    spdlog::info("fathomd: {} thread: {} {}, cpu {}{}{}", name, r.policy, r.rt_priority, r.cpu,
                 r.note.empty() ? "" : ": ", r.note);
    std::lock_guard<std::mutex> lock(stats.mutex);
    stats.threads[index] = {{"thread", r.thread},
                            {"policy", r.policy},
                            {"rt_priority", r.rt_priority},
                            {"rt_priority_limit", r.rt_priority_limit},
                            {"cpu", r.cpu},
                            {"note", r.note}};
  }
  std::thread capture_thread, tracking_thread, house_thread;
  bool started = false;

  // SlamPublisher (mapping thread).
  void OnFrame(const FrameReport&) override {}
  void OnMapUpdate(const MapUpdate& update) override {
    if (!web || !pipeline || !control) return;
    web::MapDiff diff;
    const TrackingPipeline& p = *pipeline;
    mirror.Apply(
        update, p.PhotoFocalPx(), control->Settings().guidance,
        [&p](const Rigid3d& rect0_from_world) { return p.WorldFromCam0Pose(rect0_from_world); },
        &diff);
    web->PublishMapDiff(diff);
  }

  // Capture thread: pairs into the capture queue (oldest dropped); camera faults flagged.
  void CaptureLoop() {
    StereoFrame frame;
    while (!stopping.load()) {
      if (ReplayWaits()) {
        std::this_thread::sleep_for(milliseconds(5));
        continue;
      }
      const CaptureStatus s = source->NextPair(milliseconds(200), &frame);
      if (s.ok()) {
        camera_fault = false;
        capture_queue.Push(std::move(frame));
        frame = StereoFrame();
        continue;
      }
      if (s.code == CaptureErrorCode::kEndOfStream) {
        source_ended = true;
        break;
      }
      if (s.code == CaptureErrorCode::kDisconnected) {
        if (!camera_fault.exchange(true)) spdlog::warn("fathomd: camera lost: {}", s.message);
      } else if (s.code == CaptureErrorCode::kError) {
        spdlog::error("fathomd: capture failed: {}", s.message);
        camera_fault = true;
        std::this_thread::sleep_for(milliseconds(200));
      }
    }
    capture_queue.Close();
  }

  // cameras.replay.survey_only: no pair until the tracking thread holds the survey's writer
  // (the name is set once it does), and none while the capture queue is full.
  bool ReplayWaits() const {
    const CamerasConfig& cameras = options.config.cameras;
    if (!cameras.replay.survey_only || cameras.backend != "replay") return false;
    return !control || control->Survey().name.empty() ||
           capture_queue.stats().depth >= capture_queue.capacity();
  }

  bool OpenCameras(std::string* error);
  bool OpenWeb(std::string* error);
  void OpenGpio();
  void MakeRoles();
  HousekeepingParts HouseParts() {
    HousekeepingParts h;
    h.config = &options.config;
    h.source = source.get();
    h.pipeline = pipeline.get();
    h.web = web.get();
    h.gpio = gpio.get();
    h.control = control.get();
    h.stats = &stats;
    h.capture_queue = &capture_queue;
    h.capture_queue_capacity = kCaptureQueueCapacity;
    h.stopping = &stopping;
    h.camera_fault = &camera_fault;
    h.heartbeat = &tracking_heartbeat;
    h.decimation = &decimation;
    h.notify_systemd = options.notify_systemd;
    h.token_path = ControlTokenFile(options.config);
    return h;
  }
};

bool DaemonImpl::OpenCameras(std::string* error) {
  const FathomConfig& config = options.config;
  source = CreateStereoSource(config.cameras.backend, error);
  if (!source) return false;
  const CaptureStatus opened = source->Open(ToStereoSourceOptions(config.cameras));
  if (!opened.ok()) {
    *error = opened.message.empty() ? std::string(CaptureErrorName(opened.code)) : opened.message;
    return false;
  }
  const auto cams = source->cameras();
  if (cams[0].width != rig.cameras[0].width || cams[0].height != rig.cameras[0].height) {
    *error = config.cameras.calibration + ": calibrated for " +
             std::to_string(rig.cameras[0].width) + "x" + std::to_string(rig.cameras[0].height) +
             " but the left camera delivers " + std::to_string(cams[0].width) + "x" +
             std::to_string(cams[0].height) + ".";
    return false;
  }
  return true;
}

bool DaemonImpl::OpenWeb(std::string* error) {
  const FathomConfig& config = options.config;
  const fs::path token_path = ControlTokenFile(config);
  std::string warning;
  if (!web::LoadOrCreateControlToken(token_path, &token, error, &warning)) return false;
  if (!warning.empty()) spdlog::warn("fathomd: {}", warning);
  web::WebServerOptions w;
  w.bind_address = config.web.bind;
  w.port = static_cast<uint16_t>(config.web.port);
  w.static_dir = options.ui_dir;
  w.surveys_dir = surveys_dir;
  w.control_token = token;
  w.max_clients = static_cast<size_t>(config.web.max_clients);
  w.allowed_hosts = DeviceHostNames(config.device.name);
  w.max_connections = MaxWebConnections();
  w.survey_report = [dir = surveys_dir, ui = options.ui_dir](const std::string& name,
                                                             std::string* html, int* status,
                                                             std::string* error) {
    return ServeSurveyReport(dir + "/" + name, ui, html, status, error);
  };
  web = std::make_unique<web::WebServer>(w);
  web->SetAsyncCommandHandler([this](const web::Command& c, web::CommandDone done) {
    control->Submit(c, std::move(done));
  });
  if (!web->Start(error)) {
    web.reset();
    return false;
  }
  return true;
}

void DaemonImpl::OpenGpio() {
  const FathomConfig& config = options.config;
  if (!config.gpio.enabled) return;
  GpioPanelConfig g;
  g.backend = config.gpio.backend;
  g.fake_dir = config.gpio.fake_dir;
  g.chip = config.gpio.chip;
  g.debounce_ms = config.gpio.debounce_ms;
  g.long_press_ms = config.gpio.long_press_ms;
  for (const auto& [name, line] :
       {std::pair<const char*, int>{"start_stop", config.gpio.start_stop_line},
        {"pause", config.gpio.pause_line},
        {"mark", config.gpio.mark_line}}) {
    GpioButtonConfig b;
    b.name = name;
    b.line = line;
    b.active_low = config.gpio.active_low;
    b.bias = config.gpio.active_low ? "pull-up" : "pull-down";
    g.buttons.push_back(b);
  }
  g.led.line = config.gpio.led_line;
  std::string gpio_error;
  gpio = GpioPanel::Open(g, &gpio_error);
  if (gpio) {
    gpio->Start();
  } else {
    // The phone still works; the status shows the fault.
    spdlog::error("fathomd: GPIO buttons unavailable: {}", gpio_error);
  }
}

// The control path exists before the web server takes commands; the web server is lent to it
// afterwards (for the phone's clock).
void DaemonImpl::MakeRoles() {
  TrackingLoop::Parts t;
  t.config = &options.config;
  t.rig = rig;
  t.source = source.get();
  t.pipeline = pipeline.get();
  t.web = web.get();
  t.capture_queue = &capture_queue;
  t.control = control.get();
  t.actions = &actions;
  t.stats = &stats;
  t.mirror = &mirror;
  t.targets = targets;
  t.heartbeat = &tracking_heartbeat;
  t.decimation = &decimation;
  t.publish_map = [this](const MapUpdate& update) { OnMapUpdate(update); };
  tracking = std::make_unique<TrackingLoop>(std::move(t));
  house = std::make_unique<Housekeeping>(HouseParts());
}

Daemon::Daemon(DaemonOptions options) : impl_(std::make_unique<DaemonImpl>()) {
  impl_->options = std::move(options);
}

Daemon::~Daemon() { Stop(); }

bool Daemon::Start(std::string* error) {
  DaemonImpl& d = *impl_;
  const FathomConfig& config = d.options.config;
  std::error_code ec;
  d.surveys_dir = (fs::path(config.device.data_dir) / "surveys").string();
  fs::create_directories(d.surveys_dir, ec);
  if (ec) {
    *error = config.device.data_dir + ": cannot create the surveys folder (" + ec.message() + ").";
    return false;
  }
  if (config.cameras.calibration.empty()) {
    *error = d.options.config_path +
             ": cameras.calibration: fathomd needs the rig calibration (a fathom rig YAML).";
    return false;
  }
  if (!ReadRigYaml(config.cameras.calibration, &d.rig, error)) return false;
  if (!config.survey.targets_file.empty() &&
      !ReadCaptureTargets(config.survey.targets_file, &d.targets, error)) {
    return false;
  }
  LiveSettings settings = LiveSettingsFromConfig(config);
  if (!d.OpenCameras(error)) return false;
  const auto cams = d.source->cameras();
  ExposureLimits& limits = settings.exposure.limits;
  if (cams[0].exposure_max_us > 0) {
    limits.exposure_min_us = std::max(cams[0].exposure_min_us, cams[1].exposure_min_us);
    limits.exposure_max_us = std::min(cams[0].exposure_max_us, cams[1].exposure_max_us);
  }
  if (cams[0].gain_max_db > 0) {
    limits.gain_min_db = std::max(cams[0].gain_min_db, cams[1].gain_min_db);
    limits.gain_max_db = std::min(cams[0].gain_max_db, cams[1].gain_max_db);
  }

  TrackingPipelineOptions tp;
  tp.tracking_width = config.tracking.width;
  tp.features = config.tracking.features;
  tp.pyramid_levels = config.tracking.pyramid_levels;
  tp.scale_factor = config.tracking.scale_factor;
  tp.fisheye_hfov_deg = config.tracking.fisheye_hfov_deg;
  tp.threaded_mapping = config.tracking.threaded_mapping;
  tp.loop_closing = config.tracking.loop_closing;
  tp.revisit_defer_s = config.tracking.revisit_defer_s;
  tp.reject_moving_points = config.tracking.reject_moving_points;
  tp.near_point_ratio = config.tracking.near_point_ratio;
  d.pipeline = TrackingPipeline::Create(d.rig, tp, &d, error);
  if (!d.pipeline) return false;

  ControlPath::Parts c;
  c.config = &config;
  c.surveys_dir = d.surveys_dir;
  c.maps_dir = (fs::path(config.device.data_dir) / "maps").string();
  c.rig = d.rig;
  c.pipeline = d.pipeline.get();
  c.actions = &d.actions;
  c.stats = &d.stats;
  // The web server's clock is read through this pointer only once both exist.
  d.control = std::make_unique<ControlPath>(std::move(c), settings);
  if (!d.OpenWeb(error)) return false;
  d.control->set_web(d.web.get());
  d.OpenGpio();
  d.MakeRoles();

  const CaptureStatus started = d.source->Start();
  if (!started.ok()) {
    *error = started.message;
    d.web->Stop();
    return false;
  }
  d.control->Start();
  // Named for top -H, ps -L and the watchdog test (tests/e2e/fathomd_watchdog_test).
  const RealtimeConfig& rt = config.realtime;
  d.capture_thread = std::thread([&d, rt] {
    d.ApplyPolicy(0, "capture", {rt.capture_priority, rt.capture_cpu});
    d.CaptureLoop();
  });
  d.tracking_thread = std::thread([&d, rt] {
    d.ApplyPolicy(1, "tracking", {rt.tracking_priority, rt.tracking_cpu});
    d.tracking->Run();
  });
  d.house_thread = std::thread([&d] {
    pthread_setname_np(pthread_self(), "fathom-house");
    d.house->Run();
  });
  d.started = true;
  if (d.options.notify_systemd) sd_notify(0, "READY=1\nSTATUS=tracking");
  spdlog::info("fathomd: viewer at http://localhost:{}/ ({} cameras {} / {})", d.web->port(),
               config.cameras.backend, cams[0].serial, cams[1].serial);
  return true;
}

void Daemon::Stop() {
  DaemonImpl& d = *impl_;
  if (!d.started) return;
  d.started = false;
  if (d.options.notify_systemd) sd_notify(0, "STOPPING=1");
  // The command in hand finishes (a survey being closed is closed); the rest is refused. Then
  // capture: the pair in flight finishes tracking, then an open survey closes.
  d.stopping = true;
  d.control->Stop();
  if (d.capture_thread.joinable()) d.capture_thread.join();
  d.capture_queue.Close();
  if (d.tracking_thread.joinable()) d.tracking_thread.join();
  if (d.house_thread.joinable()) d.house_thread.join();
  d.source->Stop();
  if (d.pipeline) d.pipeline->Finish();
  if (d.gpio) d.gpio->Stop();
  if (d.web) d.web->Stop();
  const std::string stats_path =
      (fs::path(d.options.config.device.data_dir) / "stats.json").string();
  std::string error;
  if (!WriteFileDurably(stats_path, fathom::StatsJson(d.HouseParts()).dump(2) + "\n", &error)) {
    spdlog::warn("fathomd: stats.json not written: {}", error);
  }
}

bool Daemon::SourceEnded() const { return impl_->source_ended.load(); }

int Daemon::web_port() const { return impl_->web ? impl_->web->port() : 0; }

nlohmann::json Daemon::StatsJson() const { return fathom::StatsJson(impl_->HouseParts()); }

}  // namespace fathom
