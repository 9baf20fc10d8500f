#include "firmware/daemon/control_path.h"

#include "firmware/daemon/survey_recorder.h"
#include "firmware/daemon/system_monitor.h"
#include "firmware/daemon/tracking_pipeline.h"
#include "slam/camera/rig_io.h"
#include "slam/map/map_io.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>

namespace fathom {
namespace {

namespace fs = std::filesystem;

web::CommandReply Refused(std::string message, std::string code = "failed") {
  web::CommandReply r;
  r.ok = false;
  r.message = std::move(message);
  r.error_code = std::move(code);
  return r;
}

std::string SurveyNameAt(const std::string& device, double unix_s) {
  const std::time_t t = static_cast<std::time_t>(unix_s);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::strftime(buf, sizeof(buf), "%Y%m%d-%H%M%S", &tm);
  return device + "-" + buf;
}

MapFileCamera TrackingMapCamera(const TrackingPipeline& pipeline) {
  const RectifiedStereo& r = pipeline.tracking_camera();
  MapFileCamera c;
  c.width = r.width;
  c.height = r.height;
  c.fx = c.fy = r.focal_px;
  c.cx = r.cx[0];
  c.cy = r.cy;
  c.baseline_m = r.baseline_m;
  return c;
}

// One sentence when a map was made with another camera than the one this rig tracks with.
bool SameMapCamera(const MapFileCamera& got, const MapFileCamera& want, const std::string& path,
                   std::string* error) {
  auto near = [](double a, double b) {
    return std::abs(a - b) <= 1e-3 * std::max(1.0, std::abs(b));
  };
  if (got.width == want.width && got.height == want.height && near(got.fx, want.fx) &&
      near(got.cx, want.cx) && near(got.cy, want.cy) && near(got.baseline_m, want.baseline_m)) {
    return true;
  }
  char buf[320];
  std::snprintf(buf, sizeof(buf),
                "%s: made with a %dx%d camera (f %.1f px, baseline %.3f m); this rig tracks at "
                "%dx%d (f %.1f px, baseline %.3f m).",
                path.c_str(), got.width, got.height, got.fx, got.baseline_m, want.width,
                want.height, want.fx, want.baseline_m);
  *error = buf;
  return false;
}

}  // namespace

// The settings a status reports: what the surveyor set, as the daemon took it.
void SetStatusSettings(const GuidanceConfig& guidance, const CaptureConfig& capture,
                       const ExposureControlConfig& exposure, web::Status* st) {
  st->target_gsd_min_m = guidance.gsd_min_m;
  st->target_gsd_max_m = guidance.gsd_max_m;
  st->exposure_mode = exposure.mode == ExposureMode::kAuto     ? "auto"
                      : exposure.mode == ExposureMode::kManual ? "manual"
                                                               : "fixed";
  // The viewer's three names: the geometric rules are "smart".
  st->capture_mode = capture.mode == CaptureMode::kTimed ? "timed"
                     : capture.mode == CaptureMode::kOff ? "manual"
                                                         : "smart";
  st->overlap = capture.overlap;
}

LiveSettings LiveSettingsFromConfig(const FathomConfig& config) {
  LiveSettings s;
  s.guidance.gsd_min_m = config.survey.gsd_min_mm * 1e-3;
  s.guidance.gsd_max_m = config.survey.gsd_max_mm * 1e-3;
  s.guidance.blur_tolerance_px = config.survey.blur_tolerance_px;
  s.capture.mode = config.survey.capture_mode;
  s.capture.overlap = config.survey.overlap;
  s.capture.new_points_min_gsd_m = config.survey.gsd_min_mm * 1e-3;
  s.capture.timed_period_ns =
      static_cast<int64_t>(1e9 / std::max(0.01, config.survey.timed_rate_hz));
  s.exposure.mode = config.survey.exposure_mode;
  s.exposure.target_level = 255.0 * config.survey.exposure_target;
  s.exposure.blur_tolerance_px = config.survey.blur_tolerance_px;
  s.exposure.manual_exposure_us = config.cameras.exposure_us;
  s.exposure.manual_gain_db = config.cameras.gain_db;
  return s;
}

ControlPath::ControlPath(Parts parts, LiveSettings settings)
    : parts_(std::move(parts)), settings_(std::move(settings)) {}

ControlPath::~ControlPath() { Stop(); }

void ControlPath::Start() {
  if (thread_.joinable()) return;
  stopping_ = false;
  thread_ = std::thread([this] { Run(); });
}

void ControlPath::Stop() {
  stopping_ = true;
  queue_.Close();
  if (thread_.joinable()) thread_.join();
}

void ControlPath::Push(Queued q) {
  if (queue_.TryPush(q)) return;
  if (queue_.closed())
    return q.done(Refused("fathomd is stopping; the command was not carried out."));
  q.done(Refused("busy: " + std::to_string(queue_.capacity()) +
                     " commands are waiting; this one was not queued, send it again.",
                 "busy"));
}

void ControlPath::Submit(const web::Command& command, web::CommandDone done) {
  Queued q;
  q.command = command;
  q.done = std::move(done);
  Push(std::move(q));
}

void ControlPath::SubmitSurvey(SurveyCommand command, const std::string& label,
                               web::CommandDone done) {
  Queued q;
  q.survey_command = true;
  q.survey = command;
  q.label = label;
  q.done = std::move(done);
  Push(std::move(q));
}

SurveyView ControlPath::Survey() const {
  std::lock_guard<std::mutex> lock(mutex_);
  SurveyView v;
  v.state = state_machine_.state();
  v.open = state_machine_.survey_open();
  v.saving = state_machine_.saving();
  v.name = v.open ? current_survey_ : "";
  return v;
}

LiveSettings ControlPath::Settings() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return settings_;
}

bool ControlPath::TakeSettings(uint64_t* seen_version, LiveSettings* out) const {
  if (settings_version_.load() == *seen_version) return false;
  std::lock_guard<std::mutex> lock(mutex_);
  *seen_version = settings_version_.load();
  *out = settings_;
  return true;
}

void ControlPath::Run() {
  while (true) {
    auto q = queue_.Pop(std::chrono::milliseconds(200));
    if (!q) {
      if (queue_.closed()) break;
      continue;
    }
    if (stopping_) {
      q->done(Refused("fathomd is stopping; the command was not carried out."));
      continue;
    }
    q->done(Execute(*q));
  }
}

web::CommandReply ControlPath::Execute(const Queued& q) {
  if (q.survey_command) return SurveyControl(q.survey, q.label);
  const web::Command& c = q.command;
  switch (c.kind) {
    case web::CommandKind::kStart:
      return SurveyControl(SurveyCommand::kStart, "");
    case web::CommandKind::kStop:
      return SurveyControl(SurveyCommand::kStop, "");
    case web::CommandKind::kPause:
      return SurveyControl(SurveyCommand::kPause, "");
    case web::CommandKind::kResume:
      return SurveyControl(SurveyCommand::kResume, "");
    case web::CommandKind::kMark:
      return SurveyControl(SurveyCommand::kMark, c.text);
    case web::CommandKind::kLoadMap:
      return LoadMap(c.text);
    case web::CommandKind::kSaveMap:
      return SaveMap(c.text);
    case web::CommandKind::kSetGsdRange:
    case web::CommandKind::kSetOverlap:
    case web::CommandKind::kSetCaptureMode:
    case web::CommandKind::kSetExposureMode:
      return ApplySetting(c);
  }
  return Refused("unknown command");
}

web::CommandReply ControlPath::SurveyControl(SurveyCommand command, const std::string& label) {
  SurveyTransition t;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    t = state_machine_.Apply(command);
  }
  if (!t.accepted) return Refused(t.reason);
  web::CommandReply reply;
  if (t.close_survey) reply = CloseSurvey();
  if (t.open_survey) reply = OpenSurvey(t);
  if (!reply.ok) return reply;
  if (t.mark) {
    TrackingAction a;
    a.kind = TrackingAction::Kind::kMark;
    a.label = label;
    ActionResult r;
    if (!Hand(std::move(a), &r)) return Refused("mark: fathomd is stopping.");
  }
  reply.message = std::string(SurveyStateName(t.to));
  return reply;
}

std::string ControlPath::NewSurveyName(bool* clock_from_phone) const {
  double unix_s =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  *clock_from_phone = false;
  if (!ClockSynchronised() && parts_.web != nullptr) {
    if (auto clock = parts_.web->LastClientClock()) {
      unix_s += (clock->client_time_ms - clock->received_unix_ms) / 1000.0;
      *clock_from_phone = true;
    }
  }
  const std::string device = parts_.config->device.name;
  std::string name = SurveyNameAt(device, unix_s);
  for (int n = 2; fs::exists(fs::path(parts_.surveys_dir) / name); ++n) {
    name = SurveyNameAt(device, unix_s) + "-" + std::to_string(n);
  }
  return name;
}

// The folder is opened here, so the reply to `start` is the truth: "surveying" with the
// folder's name once it is open and saving can begin; otherwise an error and the state back
// where it was.
web::CommandReply ControlPath::OpenSurvey(const SurveyTransition& t) {
  bool clock_from_phone = false;
  const std::string name = NewSurveyName(&clock_from_phone);
  const std::string dir = (fs::path(parts_.surveys_dir) / name).string();
  SurveyWriterOptions options;
  options.sparse_filter = SparseFilterFromConfig(parts_.config->survey);
  auto writer = std::make_unique<SurveyWriter>(options);
  SurveyInfo info;
  info.rig = parts_.rig;
  info.name = name;
  info.clock_from_phone = clock_from_phone;
  info.config = nlohmann::json::object();
  info.config["fathom_yaml"] = ConfigYamlString(*parts_.config);
  std::string error;
  bool opened = writer->Open(dir, info, &error);
  if (opened) {
    TrackingAction a;
    a.kind = TrackingAction::Kind::kAttachSurvey;
    a.writer = std::move(writer);
    ActionResult r;
    if (!Hand(std::move(a), &r)) {
      error = "fathomd is stopping";
      opened = false;
    }
  }
  if (!opened) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      state_machine_.Revert(t);
    }
    spdlog::error("fathomd: cannot open survey {}: {}", dir, error);
    return Refused("start: the survey folder could not be opened, nothing is being saved: " +
                   error);
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    current_survey_ = name;
  }
  spdlog::info("fathomd: survey opened: {}", dir);
  web::CommandReply reply;
  reply.data["survey"] = name;
  reply.data["folder_open"] = true;
  if (clock_from_phone) reply.data["clock"] = "from phone";
  return reply;
}

// The tracking thread lets the writer go; it is drained and closed here, off that thread.
web::CommandReply ControlPath::CloseSurvey() {
  std::string name;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    name = current_survey_;
  }
  TrackingAction a;
  a.kind = TrackingAction::Kind::kDetachSurvey;
  ActionResult r;
  web::CommandReply reply;
  reply.data["survey"] = name;
  if (!Hand(std::move(a), &r)) return reply;  // the tracking thread closes it as it stops
  if (r.writer != nullptr) {
    const std::string dir = r.writer->dir();
    r.writer->Close(r.summary, &r.corrections);
    const SurveyWriterStatus ws = r.writer->status();
    reply.data["pairs_saved"] = ws.pairs_written;
    if (parts_.stats != nullptr) {  // closed: every pair written is on the card
      std::lock_guard<std::mutex> lock(parts_.stats->mutex);
      parts_.stats->pairs_durable = static_cast<int>(ws.pairs_written);
    }
    reply.data["saving_stopped"] = ws.saving_stopped;
    spdlog::info("fathomd: survey closed: {}", dir);
  }
  return reply;
}

bool ControlPath::Hand(TrackingAction action, ActionResult* result) {
  std::future<ActionResult> answer = action.done.get_future();
  if (parts_.actions == nullptr || !parts_.actions->Push(action)) return false;
  *result = answer.get();
  return true;
}

web::CommandReply ControlPath::ApplySetting(const web::Command& c) {
  LiveSettings s = Settings();
  switch (c.kind) {
    case web::CommandKind::kSetGsdRange:
      if (!(c.gsd_min_m > 0.0) || !(c.gsd_max_m > c.gsd_min_m)) {
        return Refused("gsd range: expected 0 < min < max (metres per pixel)");
      }
      s.guidance.gsd_min_m = c.gsd_min_m;
      s.guidance.gsd_max_m = c.gsd_max_m;
      break;
    case web::CommandKind::kSetOverlap:
      if (!(c.overlap >= 0.3 && c.overlap <= 0.95)) {
        return Refused("overlap: expected a fraction in [0.3, 0.95]");
      }
      s.capture.overlap = c.overlap;
      break;
    case web::CommandKind::kSetCaptureMode: {
      CaptureMode mode;
      if (c.mode == "smart") {
        mode = CaptureMode::kOverlap;
      } else if (c.mode == "timed") {
        mode = CaptureMode::kTimed;
      } else if (c.mode == "manual") {
        mode = CaptureMode::kOff;
      } else if (!ParseCaptureMode(c.mode, &mode)) {
        return Refused(
            "capture mode: expected smart, timed, manual, overlap, new_points or targets");
      }
      s.capture.mode = mode;
      break;
    }
    case web::CommandKind::kSetExposureMode:
      if (c.mode == "auto") {
        s.exposure.mode = ExposureMode::kAuto;
      } else if (c.mode == "manual") {
        s.exposure.mode = ExposureMode::kManual;
        if (c.exposure_us) s.exposure.manual_exposure_us = *c.exposure_us;
        if (c.gain_db) s.exposure.manual_gain_db = *c.gain_db;
      } else if (c.mode == "fixed") {
        s.exposure.mode = ExposureMode::kFixed;
      } else {
        return Refused("exposure mode: expected auto, manual or fixed");
      }
      break;
    default:
      return Refused("not a setting");
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    settings_ = s;  // only this thread changes the settings: nothing is lost between
  }
  settings_version_.fetch_add(1);
  return {};
}

web::CommandReply ControlPath::SaveMap(const std::string& name) {
  std::string error;
  if (!ValidMapName(name, &error)) return Refused("save_map: " + error);
  std::error_code ec;
  fs::create_directories(parts_.maps_dir, ec);
  if (ec) {
    return Refused("save_map: " + parts_.maps_dir + ": cannot create the maps folder (" +
                   ec.message() + ").");
  }
  MapSnapshot snapshot;
  parts_.pipeline->slam().SaveSnapshot(TrackingMapCamera(*parts_.pipeline), &snapshot);
  if (snapshot.keyframes.empty()) {
    return Refused("save_map: there is no map yet (nothing tracked since the start).");
  }
  const std::string path = (fs::path(parts_.maps_dir) / (name + ".fmap")).string();
  if (!WriteMapFile(snapshot, path, &error)) return Refused("save_map: " + error);
  web::CommandReply reply;
  reply.message = "saved";
  reply.data["map"] = name;
  reply.data["keyframes"] = snapshot.keyframes.size();
  reply.data["points"] = snapshot.points.size();
  reply.data["bytes"] = fs::file_size(path, ec);
  spdlog::info("fathomd: map saved: {} ({} keyframes, {} points)", path, snapshot.keyframes.size(),
               snapshot.points.size());
  return reply;
}

web::CommandReply ControlPath::LoadMap(const std::string& name) {
  std::string error;
  if (!ValidMapName(name, &error)) return Refused("load_map: " + error);
  // Commands run one at a time on this thread: no start can slip in before the swap.
  if (Survey().open) {
    return Refused("load_map: a survey is open; stop it first (a survey keeps one world frame).");
  }
  const std::string path = (fs::path(parts_.maps_dir) / (name + ".fmap")).string();
  std::error_code ec;
  const uintmax_t bytes = fs::file_size(path, ec);
  if (ec) return Refused("load_map: there is no map named \"" + name + "\" (" + path + ").");
  if (bytes > kMaxMapFileBytes) {
    return Refused("load_map: " + path + ": " + std::to_string(bytes >> 20) +
                   " MiB, more than the " + std::to_string(kMaxMapFileBytes >> 20) +
                   " MiB a map may have on this device.");
  }
  auto snapshot = std::make_shared<MapSnapshot>();
  if (!ReadMapFile(path, snapshot.get(), &error)) return Refused("load_map: " + error);
  if (!SameMapCamera(snapshot->camera, TrackingMapCamera(*parts_.pipeline), path, &error)) {
    return Refused("load_map: " + error);
  }
  TrackingAction a;
  a.kind = TrackingAction::Kind::kLoadMap;
  a.name = name;
  a.map = snapshot;
  ActionResult r;
  if (!Hand(std::move(a), &r)) return Refused("load_map: fathomd is stopping.");
  web::CommandReply reply;
  reply.message = "loaded; relocalising";
  reply.data["map"] = name;
  reply.data["keyframes"] = snapshot->keyframes.size();
  reply.data["points"] = snapshot->points.size();
  return reply;
}

}  // namespace fathom
