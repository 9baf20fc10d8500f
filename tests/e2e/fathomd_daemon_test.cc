// fathomd on the virtual rig, daemon behaviour the phone cannot see directly: a viewer that
// stops reading must not slow tracking or grow memory; a saved map loads back and relocalises;
// a rig lost while idle starts a new map, never during a survey.
#include "e2e_support.h"
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

using namespace fathom::e2e;  // NOLINT(google-build-using-namespace): test helpers

constexpr int kPort = 18520;

double NowUnixMs() {
  return std::chrono::duration<double, std::milli>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5))];
}

std::string Trimmed(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

class FathomdDaemonTest : public RigAndDaemonTest {
 protected:
  FathomdDaemonTest() : RigAndDaemonTest("e2e_fathomd_daemon", kPort) {}
  fs::path StatsPath() { return dir_ / "data" / "stats.json"; }
  // The next stats.json the daemon writes (every 5 s) after the current one.
  std::optional<json> NextStats(Phone* keep_reading) {
    const std::string before = ReadFile(StatsPath());
    const auto end = Clock::now() + std::chrono::seconds(30);
    while (Clock::now() < end) {
      if (keep_reading != nullptr) {
        keep_reading->NextOfType("status", std::chrono::seconds(2));
      } else {
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
      }
      const std::string now = ReadFile(StatsPath());
      if (!now.empty() && now != before) {
        try {
          return json::parse(now);
        } catch (const std::exception&) {
        }
      }
    }
    return std::nullopt;
  }
  // Starts fathomd and connects `phone` as a control phone (hello with the token sent and
  // answered). On this shared machine a GVCP register write can time out while the cameras are
  // opened and fathomd then exits with that error; it is started again (up to 3 times).
  bool StartAndConnect(Phone* phone, std::optional<int64_t> client_time_ms = std::nullopt) {
    for (int attempt = 0; attempt < 3; ++attempt) {
      StartDaemon();
      const auto end = Clock::now() + std::chrono::seconds(40);
      bool exited = false;
      while (Clock::now() < end && !exited) {
        if (phone->Connect(std::chrono::seconds(1))) return ConnectControl(phone, client_time_ms);
        exited = WaitExit(daemon_, std::chrono::seconds(0)).has_value();
      }
      if (!exited) return false;
      std::fprintf(stderr, "fathomd exited at start (attempt %d): %s\n", attempt + 1,
                   DaemonLog().c_str());
      daemon_ = -1;
    }
    return false;
  }
  bool ConnectControl(Phone* phone, std::optional<int64_t> client_time_ms = std::nullopt,
                      bool connected = true) {
    if (!connected && !phone->Connect(std::chrono::seconds(20))) return false;
    json hello = {{"type", "hello"},
                  {"v", 1},
                  {"id", 0},
                  {"token", Trimmed(ReadFile(dir_ / "data" / "control_token"))}};
    if (client_time_ms) hello["client_time_ms"] = *client_time_ms;
    phone->Send(hello);
    auto answer = phone->NextOfType("hello", std::chrono::seconds(5));
    return answer && answer->value("role", "") == "control";
  }
};

// Tracking latency as the healthy phone sees it: the daemon's last frame time (stage_ms.frame)
// and trigger-to-arrival of each status.
struct LatencySample {
  std::vector<double> frame_ms, trigger_to_status_ms;
  int statuses = 0;
  int64_t last_seq = 0;
  bool seq_increasing = true;
  void Add(const json& s) {
    ++statuses;
    const int64_t seq = s.value("seq", int64_t{0});
    if (seq <= last_seq) seq_increasing = false;
    last_seq = seq;
    if (s.contains("stage_ms") && s["stage_ms"].contains("frame")) {
      frame_ms.push_back(s["stage_ms"]["frame"].get<double>());
    }
    const double t_trigger = s.value("t_trigger_ms", 0.0);
    if (t_trigger > 0 && s.value("pose", json()).is_array()) {
      trigger_to_status_ms.push_back(NowUnixMs() - t_trigger);
    }
  }
  std::string Summary() const {
    char buf[256];
    std::snprintf(buf, sizeof(buf),
                  "statuses %d, frame_ms p50 %.2f p90 %.2f, trigger->status p50 %.1f p95 %.1f ms",
                  statuses, Percentile(frame_ms, 0.5), Percentile(frame_ms, 0.9),
                  Percentile(trigger_to_status_ms, 0.5), Percentile(trigger_to_status_ms, 0.95));
    return buf;
  }
};

// Collects `frames` frames' worth of statuses (by the daemon's frame time t_s at 8 Hz) into
// `sample`; false if the status stream stops.
bool Watch(Phone* phone, int frames, LatencySample* sample) {
  double first_t = -1;
  const auto end = Clock::now() + std::chrono::seconds(120);  // safety net only
  while (Clock::now() < end) {
    auto s = phone->NextOfType("status", std::chrono::seconds(5));
    if (!s) return false;
    sample->Add(*s);
    const double t = s->value("t_s", 0.0);
    if (first_t < 0 && t > 0) first_t = t;
    if (first_t > 0 && (t - first_t) * 8.0 >= frames) return true;
  }
  return false;
}

const json* FindLink(const json& stats, int port) {
  if (!stats.contains("web") || !stats["web"].contains("links")) return nullptr;
  const std::string suffix = ":" + std::to_string(port);
  for (const json& l : stats["web"]["links"]) {
    const std::string peer = l.value("peer", "");
    if (peer.size() >= suffix.size() &&
        peer.compare(peer.size() - suffix.size(), suffix.size(), suffix) == 0) {
      return &l;
    }
  }
  return nullptr;
}

TEST_F(FathomdDaemonTest, AViewerThatStopsReadingCostsDropsNotTrackingOrMemory) {
  Phone healthy(kPort);
  ASSERT_TRUE(StartAndConnect(&healthy)) << DaemonLog();

  // Baseline: tracking runs, one healthy phone.
  LatencySample before;
  ASSERT_TRUE(Watch(&healthy, 40, &before)) << DaemonLog();
  auto stats0 = NextStats(&healthy);
  ASSERT_TRUE(stats0) << DaemonLog();
  const int64_t frames0 = stats0->value("frames_in", int64_t{0});
  const double rss0 = (*stats0)["system"].value("rss_bytes", 0.0);
  ASSERT_GT(frames0, 0) << stats0->dump();
  ASSERT_GT(rss0, 0.0) << stats0->dump();

  // A phone that connects, says hello, asks for 30 pongs and never reads its socket again.
  Phone stalled(kPort);
  ASSERT_TRUE(stalled.Connect(std::chrono::seconds(10), 4096));
  const int stalled_port = stalled.local_port();
  stalled.Send({{"type", "hello"}, {"v", 1}, {"id", 0}});

  // Replies to it can only wait in its bounded reply queue once its socket is full.
  for (int i = 0; i < 30; ++i) stalled.Send({{"type", "ping"}, {"id", 100 + i}, {"t_ms", i}});
  uint64_t status_sent_at_stall = 0;
  bool seen_stalled = false;
  if (auto st = NextStats(&healthy)) {
    if (const json* link = FindLink(*st, stalled_port)) {
      seen_stalled = true;
      status_sent_at_stall = link->value("status_sent", uint64_t{0});
    }
  }

  // While it stays stalled: tracking keeps going and the healthy phone keeps its status.
  LatencySample during;
  ASSERT_TRUE(Watch(&healthy, 60, &during)) << DaemonLog();
  auto stats1 = NextStats(&healthy);
  ASSERT_TRUE(stats1) << DaemonLog();
  const int64_t frames1 = stats1->value("frames_in", int64_t{0});
  const double rss1 = (*stats1)["system"].value("rss_bytes", 0.0);
  EXPECT_GE(frames1 - frames0, 40) << "tracking fell behind while a viewer stalled";
  EXPECT_GE(during.statuses, 20) << during.Summary();
  EXPECT_TRUE(during.seq_increasing);
  // Memory: bounded relative to before the stall (the map grows a little meanwhile).
  EXPECT_LT(rss1, rss0 * 1.25 + 64e6) << "rss before " << rss0 << ", after " << rss1;

  // The stalled viewer's queue: bounded, its overflow counted; or it was dropped (15 s rule).
  const json* later = FindLink(*stats1, stalled_port);
  const uint64_t stalled_dropped = (*stats1)["web"].value("stalled_dropped", uint64_t{0});
  // Still connected: its reply queue is bounded. (On loopback the kernel's socket buffers take
  // tens of seconds of this feed before the server's own queue is reached; the server closes
  // the viewer once its keep-alive ping goes unanswered for 20 s, or its write waited 15 s.)
  if (later != nullptr) {
    EXPECT_LE(later->value("queued_replies", 999), 16) << stats1->dump();
    std::printf("[figures] stalled viewer: status_sent %llu at stall, %llu after; coalesced %llu\n",
                static_cast<unsigned long long>(status_sent_at_stall),
                static_cast<unsigned long long>(later->value("status_sent", uint64_t{0})),
                static_cast<unsigned long long>(later->value("status_coalesced", uint64_t{0})));
  }
  std::printf("[figures] stalled viewer listed at stall %d, after %d\n", seen_stalled ? 1 : 0,
              later != nullptr ? 1 : 0);
  for (const json& l : (*stats1)["web"]["links"]) {
    EXPECT_LE(l.value("queued_replies", 999), 16) << l.dump();
  }
  // Figures, not assertions: the lead copies them into the issue note.
  std::printf("[figures] rss before %.1f MB, after stall %.1f MB\n", rss0 / 1e6, rss1 / 1e6);
  std::printf("[figures] without a stalled viewer: %s\n", before.Summary().c_str());
  std::printf("[figures] with a stalled viewer:    %s\n", during.Summary().c_str());
  std::printf("[figures] frames %lld -> %lld, stalled_dropped %llu\n",
              static_cast<long long>(frames0), static_cast<long long>(frames1),
              static_cast<unsigned long long>(stalled_dropped));
  RecordProperty("latency_without_stall", before.Summary());
  RecordProperty("latency_with_stall", during.Summary());
}

std::optional<std::array<double, 3>> Position(const json& status) {
  if (!status.contains("pose") || !status["pose"].is_array()) return std::nullopt;
  const json& p = status["pose"];
  return std::array<double, 3>{p[0].get<double>(), p[1].get<double>(), p[2].get<double>()};
}

double Distance(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                   (a[2] - b[2]) * (a[2] - b[2]));
}

TEST_F(FathomdDaemonTest, SavedMapLoadsBackAndTheRigRelocalisesInIt) {
  Phone phone(kPort);
  // The phone's clock says 2023-11-14 22:13:20 UTC; the device takes it if its own clock is
  // not synchronised (a Pi in the field has no real-time clock).
  constexpr int64_t kPhoneTimeMs = 1700000000000;
  ASSERT_TRUE(StartAndConnect(&phone, kPhoneTimeMs)) << DaemonLog();
  int id = 1;
  auto command = [&](const std::string& cmd, const json& args) {
    const int this_id = id++;
    phone.Send({{"type", "cmd"}, {"id", this_id}, {"cmd", cmd}, {"args", args}});
    auto answer = phone.Answer(this_id, std::chrono::seconds(20));
    return answer ? *answer : json{{"type", "none"}};
  };
  const fs::path maps = dir_ / "data" / "maps";

  // Nothing to load yet; a name that is not there is an error naming it.
  json r = command("load_map", {{"name", "absent"}});
  EXPECT_EQ(r.value("type", ""), "error") << r.dump();
  EXPECT_EQ(r.value("message", ""), "load_map: there is no map named \"absent\" (" +
                                        (maps / "absent.fmap").string() + ").");

  // Let the rig build a map: a few seconds of tracked statuses.
  int tracked = 0;
  std::optional<std::array<double, 3>> first;
  double t_first = 0;
  for (int i = 0; i < 400 && tracked < 24; ++i) {
    auto s = phone.NextOfType("status", std::chrono::seconds(5));
    ASSERT_TRUE(s) << DaemonLog();
    auto p = Position(*s);
    tracked += p.has_value();
    if (p && !first) {
      first = p;
      t_first = s->value("t_s", 0.0);
    }
  }
  ASSERT_GE(tracked, 24) << DaemonLog();

  // A corrupt file is refused with the reason and nothing changes.
  fs::create_directories(maps);
  std::ofstream(maps / "bad.fmap") << "FATHOMAP\x01\x00\x00\x00 cut short";
  r = command("load_map", {{"name", "bad"}});
  EXPECT_EQ(r.value("type", ""), "error") << r.dump();
  EXPECT_EQ(r.value("message", ""), "load_map: " + (maps / "bad.fmap").string() +
                                        ": truncated (the end marker is missing).");

  // While a survey is open a map cannot be loaded.
  auto status = phone.NextOfType("status", std::chrono::seconds(5));
  ASSERT_TRUE(status);
  const bool clock_synced = status->value("clock_synced", true);
  r = command("start", json::object());
  ASSERT_EQ(r.value("type", ""), "reply") << r.dump();
  const std::string survey = r.value("survey", "");
  const fs::path survey_file = dir_ / "data" / "surveys" / survey / "survey.json";
  for (int i = 0; i < 50 && !fs::exists(survey_file); ++i) {
    phone.NextOfType("status", std::chrono::seconds(1));  // the tracking thread opens it
  }
  const json survey_json = json::parse(ReadFile(survey_file), nullptr, false);
  if (!clock_synced) {
    // Named by the phone's time (a few seconds after its hello), and it says so.
    EXPECT_EQ(survey.rfind("e2e-20231114-221", 0), 0u) << survey;
    EXPECT_EQ(r.value("clock", ""), "from phone") << r.dump();
    EXPECT_EQ(survey_json.value("clock_from_phone", false), true) << survey_json.dump();
  } else {
    EXPECT_EQ(survey.rfind("e2e-2023", 0), std::string::npos) << survey;
    EXPECT_FALSE(r.contains("clock")) << r.dump();
    EXPECT_EQ(survey_json.value("clock_from_phone", true), false) << survey_json.dump();
  }
  r = command("load_map", {{"name", "bad"}});
  EXPECT_EQ(r.value("type", ""), "error") << r.dump();
  EXPECT_EQ(r.value("message", ""),
            "load_map: a survey is open; stop it first (a survey keeps one world frame).");
  r = command("stop", json::object());
  ASSERT_EQ(r.value("type", ""), "reply") << r.dump();

  // Save, then load straight back.
  r = command("save_map", {{"name", "e2e-map"}});
  ASSERT_EQ(r.value("type", ""), "reply") << r.dump();
  const int saved_keyframes = r.value("keyframes", 0);
  const int saved_points = r.value("points", 0);
  EXPECT_GE(saved_keyframes, 1) << r.dump();
  EXPECT_GE(saved_points, 100) << r.dump();
  EXPECT_TRUE(fs::exists(maps / "e2e-map.fmap"));
  EXPECT_FALSE(fs::exists(maps / "e2e-map.fmap.tmp"));

  // The pose and speed just before the load.
  std::optional<std::array<double, 3>> before;
  double t_before = 0;
  for (int i = 0; i < 100 && !before; ++i) {
    auto s = phone.NextOfType("status", std::chrono::seconds(5));
    ASSERT_TRUE(s);
    if ((before = Position(*s))) t_before = s->value("t_s", 0.0);
  }
  ASSERT_TRUE(before && first);
  const double speed = Distance(*before, *first) / std::max(1e-3, t_before - t_first);

  const int resets_before = phone.map_resets();
  // Relocalisations before the load (stats.json as last written; it may lag, never lead).
  const json stats_before = json::parse(ReadFile(StatsPath()), nullptr, false);
  const int relocalizations_before =
      stats_before.is_object() ? stats_before.value("relocalizations", 0) : 0;
  r = command("load_map", {{"name", "e2e-map"}});
  ASSERT_EQ(r.value("type", ""), "reply") << r.dump();
  EXPECT_EQ(r.value("keyframes", 0), saved_keyframes);
  EXPECT_EQ(r.value("points", 0), saved_points);

  // The daemon swaps the map in, says so, and the rig relocalises in it: a trusted pose again,
  // continuous with the pose before the load (same world frame), and stats.json counts it.
  std::optional<json> stats;
  bool relocalised = false;
  std::optional<std::array<double, 3>> after;
  double t_after = 0;
  std::vector<std::string> states;
  const auto end = Clock::now() + std::chrono::seconds(90);  // safety net only
  while (Clock::now() < end && !relocalised) {
    stats = NextStats(&phone);
    ASSERT_TRUE(stats) << DaemonLog();
    relocalised = (*stats)["map"].value("loads", 0) == 1 &&
                  stats->value("relocalizations", 0) > relocalizations_before;
  }
  ASSERT_TRUE(relocalised) << "no relocalisation in the loaded map: " << stats->dump() << "\n"
                           << DaemonLog();
  EXPECT_EQ((*stats)["map"].value("loaded", ""), "e2e-map");
  // The global map's counters are in stats.json (the loop closer runs with tracking.loop_closing).
  ASSERT_TRUE(stats->contains("loops")) << stats->dump();
  EXPECT_TRUE((*stats)["loops"].contains("applied")) << stats->dump();
  for (int i = 0; i < 100 && !after; ++i) {
    auto s = phone.NextOfType("status", std::chrono::seconds(5));
    ASSERT_TRUE(s);
    states.push_back(s->value("state", ""));
    if ((after = Position(*s))) t_after = s->value("t_s", 0.0);
  }
  ASSERT_TRUE(after) << DaemonLog();
  const double moved = Distance(*after, *before);
  const double expected = speed * (t_after - t_before);
  std::printf(
      "[figures] map %d keyframes %d points; rig speed %.2f m/s; moved %.2f m in %.1f s "
      "(expected %.2f m)\n",
      saved_keyframes, saved_points, speed, moved, t_after - t_before, expected);
  EXPECT_LT(std::abs(moved - expected), 0.5 + 0.2 * expected)
      << "the pose after relocalisation is not where the rig went";
  EXPECT_GE(phone.map_resets(), resets_before + 1) << "the viewer got no full map resync";
}

}  // namespace

// The rig carried somewhere it has never been (the virtual rig restarted on another scene, the
// same cameras and calibration): while a survey is open the daemon stays lost and keeps its map
// (a survey keeps one world frame); once the survey is stopped it drops the map, the viewer gets
// a map reset, and tracking starts afresh in a new map.
TEST_F(FathomdDaemonTest, LostWhileIdleStartsANewMapButNeverDuringASurvey) {
  Phone phone(kPort);
  ASSERT_TRUE(StartAndConnect(&phone)) << DaemonLog();
  int id = 1;
  auto command = [&](const std::string& cmd) {
    const int this_id = id++;
    phone.Send({{"type", "cmd"}, {"id", this_id}, {"cmd", cmd}, {"args", json::object()}});
    auto answer = phone.Answer(this_id, std::chrono::seconds(20));
    return answer ? *answer : json{{"type", "none"}};
  };
  int tracked = 0;
  for (int i = 0; i < 400 && tracked < 10; ++i) {
    auto s = phone.NextOfType("status", std::chrono::seconds(5));
    ASSERT_TRUE(s) << DaemonLog();
    tracked += Position(*s).has_value();
  }
  ASSERT_GE(tracked, 10) << DaemonLog();
  json r = command("start");
  ASSERT_EQ(r.value("type", ""), "reply") << r.dump();

  StopRig();
  ASSERT_TRUE(StartRig("tunnel")) << ReadFile(dir_ / "virtual-rig.log");
  // Frames of the tunnel come in (the cameras reconnect) and are lost. Twice the daemon's idle
  // limit of lost frames, by their own trigger times: with the survey open the map stays.
  double first_lost_t = -1, last_lost_t = -1;
  const auto lost_end = Clock::now() + std::chrono::seconds(180);  // safety net only
  while (Clock::now() < lost_end && last_lost_t - first_lost_t < 6.0) {
    auto s = phone.NextOfType("status", std::chrono::seconds(5));
    ASSERT_TRUE(s) << DaemonLog();
    if (s->value("state", "") != "lost" || !(s->value("fps", 0.0) > 0)) continue;
    const double t = s->value("t_s", 0.0);
    if (first_lost_t < 0) first_lost_t = t;
    last_lost_t = t;
  }
  ASSERT_GE(last_lost_t - first_lost_t, 6.0) << "never lost on the other scene: " << DaemonLog();
  EXPECT_EQ(DaemonLog().find("starting a new map"), std::string::npos) << DaemonLog();
  const int resets_before = phone.map_resets();

  // Stopped: the next lost frame drops the map, and the tunnel is tracked in a new one.
  r = command("stop");
  ASSERT_EQ(r.value("type", ""), "reply") << r.dump();
  tracked = 0;
  const auto end = Clock::now() + std::chrono::seconds(180);  // safety net only
  while (Clock::now() < end && tracked < 5) {
    auto s = phone.NextOfType("status", std::chrono::seconds(5));
    ASSERT_TRUE(s) << DaemonLog();
    tracked += Position(*s).has_value();
  }
  ASSERT_GE(tracked, 5) << "not tracking again after the survey stopped: " << DaemonLog();
  EXPECT_NE(DaemonLog().find("with no survey open: starting a new map"), std::string::npos)
      << DaemonLog();
  EXPECT_GE(phone.map_resets(), resets_before + 1) << "the viewer got no map reset";
  std::optional<json> stats = NextStats(&phone);
  ASSERT_TRUE(stats) << DaemonLog();
  EXPECT_GE((*stats)["map"].value("new_maps", 0), 1) << stats->dump();
}

namespace {

// `start` answers once the survey folder is open (survey.json is there when the reply comes);
// a folder that cannot be opened is an error and the state goes back to idle, with nothing
// left half-started; a burst of commands gets one answer each (done or "busy"), none lost.
TEST_F(FathomdDaemonTest, StartRepliesOnceTheFolderIsOpenAndAFailedOpenIsAnError) {
  Phone phone(kPort);
  ASSERT_TRUE(StartAndConnect(&phone)) << DaemonLog();
  int id = 1;
  auto command = [&](const std::string& cmd, const json& args = json::object()) {
    const int this_id = id++;
    phone.Send({{"type", "cmd"}, {"id", this_id}, {"cmd", cmd}, {"args", args}});
    auto answer = phone.Answer(this_id, std::chrono::seconds(20));
    return answer ? *answer : json{{"type", "none"}};
  };
  const fs::path surveys = dir_ / "data" / "surveys";
  json r = command("start");
  ASSERT_EQ(r.value("type", ""), "reply") << r.dump();
  EXPECT_EQ(r.value("folder_open", false), true) << r.dump();
  const std::string survey = r.value("survey", "");
  ASSERT_FALSE(survey.empty()) << r.dump();
  EXPECT_TRUE(fs::exists(surveys / survey / "survey.json")) << "the reply came before the folder";
  r = command("stop");
  ASSERT_EQ(r.value("type", ""), "reply") << r.dump();
  EXPECT_EQ(r.value("survey", ""), survey) << r.dump();
  // Closed when the reply comes: survey.json says so.
  const json closed = json::parse(ReadFile(surveys / survey / "survey.json"), nullptr, false);
  EXPECT_EQ(closed.value("closed", false), true) << closed.dump();

  // The surveys folder replaced by a file: no folder can be made in it.
  fs::rename(surveys, dir_ / "data" / "surveys.away");
  std::ofstream(surveys) << "not a folder";
  r = command("start");
  EXPECT_EQ(r.value("type", ""), "error") << r.dump();
  EXPECT_NE(r.value("message", "").find("start: the survey folder could not be opened"),
            std::string::npos)
      << r.dump();
  bool idle = false;
  for (int i = 0; i < 20 && !idle; ++i) {
    auto s = phone.NextOfType("status", std::chrono::seconds(5));
    ASSERT_TRUE(s) << DaemonLog();
    idle = s->value("state", "") == "idle" || s->value("state", "") == "stopped";
    EXPECT_NE(s->value("state", ""), "surveying") << s->dump();
  }
  EXPECT_TRUE(idle);
  fs::remove(surveys);
  fs::rename(dir_ / "data" / "surveys.away", surveys);
  r = command("start");
  ASSERT_EQ(r.value("type", ""), "reply") << "a start after a failed one: " << r.dump();
  ASSERT_EQ(command("stop").value("type", ""), "reply");

  // A burst: every command is answered, by its id.
  constexpr int kBurst = 30;
  const int first = id;
  for (int i = 0; i < kBurst; ++i) {
    phone.Send({{"type", "cmd"},
                {"id", id++},
                {"cmd", "set_overlap"},
                {"args", {{"overlap", 0.5 + 0.01 * (i % 10)}}}});
  }
  int answered = 0, busy = 0;
  for (int i = first; i < first + kBurst; ++i) {
    auto a = phone.Answer(i, std::chrono::seconds(20));
    if (!a) continue;
    ++answered;
    if (a->value("code", "") == "busy") ++busy;
  }
  EXPECT_EQ(answered, kBurst);
  std::fprintf(stderr, "burst of %d commands: %d answered, %d busy\n", kBurst, answered, busy);
}

}  // namespace
