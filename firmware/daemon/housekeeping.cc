#include "firmware/daemon/housekeeping.h"

#include "firmware/daemon/system_monitor.h"
#include "firmware/daemon/tracking_pipeline.h"
#include "firmware/daemon/wire.h"
#include "firmware/web/control_token.h"
#include "firmware/web/web_server.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <thread>

namespace fathom {
namespace {

namespace fs = std::filesystem;
constexpr double kHealthLogPeriodS = 10.0;  // the health line in the log
constexpr double kStatsPeriodS = 5.0;       // stats.json
constexpr double kWatchdogStallS = 5.0;     // the watchdog is fed while tracking turned lately

double Seconds(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

nlohmann::json WebStatsJson(const web::WebServer& web) {
  nlohmann::json j;
  j["clients"] = web.ClientCount();
  const web::WebServerStats ws = web.Stats();
  j["stalled_dropped"] = ws.stalled_dropped;
  j["statuses_published"] = ws.statuses_published;
  j["rate_limited"] = ws.rate_limited;
  j["connections_refused"] = ws.connections_refused;
  j["accept_errors"] = ws.accept_errors;
  j["host_rejected"] = ws.host_rejected;
  j["unauthorized"] = ws.unauthorized;
  // Per viewer: what it got, what coalesced or was dropped for it, and what waits for it (a
  // viewer holds at most one write in flight, one status, one thumbnail and max_replies).
  nlohmann::json links = nlohmann::json::array();
  for (const auto& l : web.LinkStats()) {
    links.push_back({{"peer", l.peer},
                     {"control", l.control},
                     {"bytes_sent", l.bytes_sent},
                     {"messages_sent", l.messages_sent},
                     {"status_sent", l.status_sent},
                     {"thumbnails_sent", l.thumbnails_sent},
                     {"map_frames_sent", l.map_frames_sent},
                     {"status_coalesced", l.status_coalesced},
                     {"thumbnails_coalesced", l.thumbnails_coalesced},
                     {"replies_dropped", l.replies_dropped},
                     {"queued_replies", l.queued_replies},
                     {"write_in_flight_s", l.write_in_flight_s},
                     {"in_sync", l.in_sync},
                     {"resyncs", l.resyncs}});
  }
  j["links"] = links;
  return j;
}

}  // namespace

nlohmann::json StatsJson(const HousekeepingParts& p) {
  nlohmann::json j = p.stats->CountersJson(p.decimation->load());
  if (p.pipeline) {
    Map& map = p.pipeline->slam().map();
    std::lock_guard map_lock(map.mutex());
    j["map"]["keyframes"] = map.NumKeyframes();
    j["map"]["points"] = map.NumPoints();
  }
  const auto q = p.capture_queue->stats();
  j["queues"] = {{"capture",
                  {{"depth", q.depth},
                   {"high_water", q.high_water},
                   {"dropped", q.dropped},
                   {"capacity", p.capture_queue_capacity}}}};
  if (p.control) j["queues"]["commands_refused"] = p.control->commands_refused();
  if (p.source) {
    const CaptureCounters c = p.source->Counters();
    j["camera"] = {{"triggers", c.triggers},       {"pairs", c.pairs},
                   {"dropped", c.dropped},         {"incomplete", c.incomplete},
                   {"missing", c.missing},         {"timeouts", c.timeouts},
                   {"disconnects", c.disconnects}, {"reconnects", c.reconnects},
                   {"skew_p50_us", c.skew_p50_us}, {"skew_p99_us", c.skew_p99_us},
                   {"pairs_per_s", c.pairs_per_s}};
  }
  if (p.web) j["web"] = WebStatsJson(*p.web);
  return j;
}

bool WriteFileDurably(const std::string& path, const std::string& text, std::string* error) {
  const std::string tmp = path + ".tmp";
  auto fail = [&](const std::string& what) {
    if (error) *error = path + ": " + what + " (" + std::strerror(errno) + ")";
    ::unlink(tmp.c_str());
    return false;
  };
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return fail("cannot create the temporary file");
  size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      ::close(fd);
      return fail("cannot write");
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0) {
    ::close(fd);
    return fail("cannot fsync");
  }
  ::close(fd);
  if (::rename(tmp.c_str(), path.c_str()) != 0) return fail("cannot rename into place");
  const int dir = ::open(fs::path(path).parent_path().c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
  return true;
}

Housekeeping::Housekeeping(HousekeepingParts parts) : parts_(std::move(parts)) {
  stats_path_ = (fs::path(parts_.config->device.data_dir) / "stats.json").string();
  last_beat_change_ = last_stats_ = last_health_ = Clock::now();
}

void Housekeeping::Run() {
  SystemMonitor monitor(parts_.config->device.data_dir);
  while (!parts_.stopping->load()) {
    const SystemStatus s = monitor.Read();
    *parts_.decimation = TrackingDecimation(s);
    {
      std::lock_guard<std::mutex> lock(parts_.stats->mutex);
      parts_.stats->system = s;
    }
    if (parts_.gpio) {
      HandleButtons();
      ShowLed(s);
    }
    FeedWatchdog();
    WatchTokenFile();
    const web::Status st = PublishWhileNoFrames(s);
    if (Seconds(Clock::now() - last_health_) >= kHealthLogPeriodS) {
      last_health_ = Clock::now();
      LogHealth(st);
    }
    if (Seconds(Clock::now() - last_stats_) >= kStatsPeriodS) {
      last_stats_ = Clock::now();
      WriteStats();
    }
    for (int i = 0; i < 10 && !parts_.stopping->load(); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
}

// GPIO: buttons drive the survey through the same command queue as the phone.
void Housekeeping::HandleButtons() {
  ButtonEvent e;
  while (parts_.gpio->NextEvent(&e)) {
    if (e.type != ButtonEventType::kClick && e.type != ButtonEventType::kLongPress) continue;
    const std::string name = parts_.gpio->button_name(e.button);
    const SurveyButton button = name == "pause"  ? SurveyButton::kPause
                                : name == "mark" ? SurveyButton::kMark
                                                 : SurveyButton::kStartStop;
    const ButtonGesture gesture =
        e.type == ButtonEventType::kLongPress ? ButtonGesture::kLongPress : ButtonGesture::kPress;
    SurveyCommand command;
    if (!CommandForButton(parts_.control->Survey().state, button, gesture, &command)) continue;
    parts_.control->SubmitSurvey(command, "button", [name, command](web::CommandReply r) {
      spdlog::info("fathomd: button {}: {} ({})", name, SurveyCommandName(command),
                   r.ok ? "ok" : r.message);
    });
  }
}

// The LED shows the survey's state; a camera fault, under-voltage or a survey that stopped
// saving is the fault pattern; while surveying, guidance's too fast / too close / too far and
// storage running low (the last status's classes) have patterns of their own.
void Housekeeping::ShowLed(const SystemStatus& s) {
  bool tracking, saving_stopped;
  LedGuidance guidance;
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    tracking = parts_.stats->tracking_ok;
    saving_stopped = parts_.stats->saving_stopped;
    const web::Status& st = parts_.stats->last_status;
    if (Seconds(Clock::now() - parts_.stats->last_status_time) <= 1.0) {
      guidance.too_close = st.gsd_class == web::GsdClass::kTooClose;
      guidance.too_far = st.gsd_class == web::GsdClass::kTooFar;
      guidance.too_fast = st.speed_class == web::SpeedClass::kTooFast;
      guidance.storage_low =
          st.storage_left_s > 0 && st.storage_left_s < 60.0 * parts_.config->gpio.storage_low_min;
    }
  }
  const SurveyView survey = parts_.control->Survey();
  const bool fault = parts_.camera_fault->load() ||
                     (s.has_throttle_flags && s.under_voltage_now()) ||
                     (survey.open && saving_stopped);
  const LedPattern pattern = PatternFor(IndicationFor(survey.state, tracking, fault, guidance));
  if (pattern != parts_.gpio->led_pattern()) {
    // A dive's log tells afterwards what the diver was shown.
    spdlog::info(
        "fathomd: status LED {} (survey {}, tracking {}, fault {}, too close {}, too far "
        "{}, too fast {}, storage low {})",
        LedPatternName(pattern), SurveyStateName(survey.state), tracking, fault, guidance.too_close,
        guidance.too_far, guidance.too_fast, guidance.storage_low);
  }
  parts_.gpio->SetLedPattern(pattern);
}

// The watchdog is fed only while the tracking loop turns.
void Housekeeping::FeedWatchdog() {
  const int64_t beat = parts_.heartbeat->load();
  if (beat != last_heartbeat_) {
    last_heartbeat_ = beat;
    last_beat_change_ = Clock::now();
  }
  if (parts_.notify_systemd && Seconds(Clock::now() - last_beat_change_) < kWatchdogStallS) {
    sd_notify(0, "WATCHDOG=1");
  }
}

// While no frame arrives, the phone still hears why. Returns the last status either way.
web::Status Housekeeping::PublishWhileNoFrames(const SystemStatus& s) {
  bool stale;
  web::Status st;
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    stale = Seconds(Clock::now() - parts_.stats->last_status_time) > 1.0;
    st = parts_.stats->last_status;
  }
  if (!stale) return st;
  // Settings changed while no frame comes are taken all the same: the status says so.
  const LiveSettings settings = parts_.control->Settings();
  SetStatusSettings(settings.guidance, settings.capture, settings.exposure, &st);
  st.state = parts_.camera_fault->load() ? "camera_disconnected" : "waiting_for_camera";
  st.pose_valid = false;
  st.fps = 0;
  st.storage_free_bytes = static_cast<double>(s.storage_free_bytes);
  st.temperature_c = s.has_temperature ? s.cpu_temp_c : 0.0;
  if (parts_.web) parts_.web->PublishStatus(st);
  return st;
}

// One line in the log every kHealthLogPeriodS: what the device did since the start, so a log
// read after the fact (a field report, a CI failure) shows when frames stopped and why.
void Housekeeping::LogHealth(const web::Status& st) {
  const CaptureCounters c = parts_.source->Counters();
  int64_t in, tracked, lost;
  {
    std::lock_guard<std::mutex> lock(parts_.stats->mutex);
    in = parts_.stats->frames_in;
    tracked = parts_.stats->frames_tracked;
    lost = parts_.stats->times_lost;
  }
  spdlog::info(
      "fathomd: {}, {:.1f} fps; frames {} tracked of {}, lost {}x; exposure {:.0f} us, gain {:.1f} "
      "dB ({}); camera: {} triggers, {} pairs, {} missing, {} incomplete, {} dropped, {} "
      "disconnects{}",
      st.state, st.fps, tracked, in, lost, st.exposure_us, st.gain_db, st.exposure_mode, c.triggers,
      c.pairs, c.missing, c.incomplete, c.dropped, c.disconnects,
      st.saving_stopped ? "; SAVING STOPPED: " + st.saving_warning : std::string());
}

// `fathom token --regenerate` (or a hand edit) replaces the file: the running daemon takes the
// new token within a second; viewers holding the old one can then only view.
void Housekeeping::WatchTokenFile() {
  if (parts_.web == nullptr || parts_.token_path.empty()) return;
  struct stat st {};
  if (::stat(parts_.token_path.c_str(), &st) != 0) return;
  const bool first = token_inode_ == 0;
  if (!first && st.st_ino == token_inode_ && st.st_mtim.tv_sec == token_mtime_.tv_sec &&
      st.st_mtim.tv_nsec == token_mtime_.tv_nsec) {
    return;
  }
  token_inode_ = st.st_ino;
  token_mtime_ = st.st_mtim;
  if (first) return;  // the token the web server started with
  std::string token, error, warning;
  if (!web::LoadOrCreateControlToken(parts_.token_path, &token, &error, &warning)) {
    spdlog::error("fathomd: {}", error);
    return;
  }
  if (!warning.empty()) spdlog::warn("fathomd: {}", warning);
  parts_.web->SetControlToken(token);
  spdlog::info("fathomd: the control token changed ({}); phones need the new one",
               parts_.token_path);
  if (::stat(parts_.token_path.c_str(), &st) == 0) {  // a repaired file is not a new change
    token_inode_ = st.st_ino;
    token_mtime_ = st.st_mtim;
  }
}

void Housekeeping::WriteStats() {
  std::string error;
  if (!WriteFileDurably(stats_path_, StatsJson(parts_).dump(2) + "\n", &error)) {
    spdlog::warn("fathomd: stats.json not written: {}", error);
  }
}

}  // namespace fathom
