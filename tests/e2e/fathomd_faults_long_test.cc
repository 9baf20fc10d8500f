// fathomd on the virtual rig under the field faults too long for `make test` (`make
// test-faults`, ctest label "faults"); each test prints a "figure:" line saying what the phone
// showed, what was lost and how long recovery took:
//   both cameras unplugged mid-survey and back (the rig's process killed and started again);
//   the SD card slowed to a crawl (fault_shim.c: every write to the survey folder sleeps);
//   SIGTERM and SIGKILL at random moments during map save and map load;
//   power loss: fault_shim.c journals every fsync and rename, fathomd is killed at a random
//   moment, everything not fsynced is dropped (files rolled back to their last synced size,
//   never-synced files removed), then `fathom survey check` must pass, every pair the phone saw
//   as durable must be there, and only the writer's pairs in flight may be missing.
#include "e2e_support.h"
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <stdlib.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <vector>

namespace {

using namespace fathom::e2e;  // NOLINT(google-build-using-namespace): test helpers

constexpr int kPort = 18545;

std::string Trimmed(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1,
                    static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5))];
}

class FathomdFaultsLongTest : public RigAndDaemonTest {
 protected:
  FathomdFaultsLongTest()
      : RigAndDaemonTest("e2e_fathomd_faults_long", kPort, "127.0.0.81", "127.0.0.82",
                         "FATHOM-FAULT") {}
  void TearDown() override {
    RigAndDaemonTest::TearDown();
    StopOneCamera(&right_rig_);
    for (const char* v :
         {"LD_PRELOAD", "FATHOM_SHIM_DIR", "FATHOM_SHIM_WRITE_DELAY_MS", "FATHOM_SHIM_JOURNAL"}) {
      unsetenv(v);
    }
  }
  // fathomd started (again up to 3 times: a GVCP write can time out on this shared machine while
  // the cameras open) and `phone` connected with the control token.
  bool StartAndConnect(Phone* phone) {
    for (int attempt = 0; attempt < 3; ++attempt) {
      StartDaemon();
      const auto end = Clock::now() + std::chrono::seconds(40);
      while (Clock::now() < end) {
        if (phone->Connect(std::chrono::seconds(1))) {
          phone->Send({{"type", "hello"},
                       {"v", 1},
                       {"id", 0},
                       {"token", Trimmed(ReadFile(dir_ / "data" / "control_token"))}});
          auto answer = phone->NextOfType("hello", std::chrono::seconds(5));
          return answer && answer->value("role", "") == "control";
        }
        if (WaitExit(daemon_, std::chrono::seconds(0))) break;
      }
      daemon_ = -1;
    }
    return false;
  }
  json Command(Phone* phone, const std::string& cmd, const json& args = json::object()) {
    const int id = next_id_++;
    phone->Send({{"type", "cmd"}, {"id", id}, {"cmd", cmd}, {"args", args}});
    auto answer = phone->Answer(id, std::chrono::seconds(30));
    return answer ? *answer : json{{"type", "none"}};
  }
  // Reads statuses until `done(status)` or the safety net; the last status, or nothing.
  template <typename Done>
  std::optional<json> WatchUntil(Phone* phone, Done done, std::chrono::seconds net) {
    const auto end = Clock::now() + net;
    while (Clock::now() < end) {
      auto s = phone->NextOfType("status", std::chrono::seconds(5));
      if (!s) return std::nullopt;
      states_seen_.insert(s->value("state", ""));
      if (done(*s)) return s;
    }
    return std::nullopt;
  }
  int SurveyCheck(const fs::path& folder, std::string* log) {
    const std::string check_log = (dir_ / "check.log").string();
    const pid_t check = Spawn({kBin + "fathom", "survey", "check", folder.string()}, check_log);
    const auto code = WaitExit(check, std::chrono::seconds(120));
    *log = Trimmed(ReadFile(check_log));
    return code ? *code : -1;
  }
  std::string StatesSeen() const {
    std::string s;
    for (const auto& x : states_seen_) s += (s.empty() ? "" : ",") + x;
    return s;
  }

  // A rig process serving only the `side` camera (0 left, 1 right) of the fixture's rig, its
  // realtime path counted from `origin_ns` (CLOCK_MONOTONIC) so that two such processes show the
  // same moment; its pid once it serves, or -1.
  pid_t StartOneCamera(int side, int64_t origin_ns) {
    const char* name = side == 0 ? "left" : "right";
    const fs::path calib = dir_ / (std::string("rig-") + name + ".yaml");
    fs::remove(calib);
    const pid_t pid = Spawn({kBin + "fathom-virtual-rig",
                             "--scene",
                             "facade",
                             "--time",
                             "realtime",
                             "--rate",
                             "8",
                             "--width",
                             "320",
                             "--height",
                             "256",
                             "--camera",
                             name,
                             "--clock-origin-ns",
                             std::to_string(origin_ns),
                             "--address0",
                             address0_,
                             "--address1",
                             address1_,
                             "--serial0",
                             serial_ + "0",
                             "--serial1",
                             serial_ + "1",
                             "--calibration-out",
                             calib.string()},
                            (dir_ / (std::string("virtual-rig-") + name + ".log")).string());
    for (int i = 0; i < 100 && !fs::exists(calib); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    if (fs::exists(calib)) return pid;
    kill(pid, SIGKILL);
    WaitExit(pid, std::chrono::seconds(5));
    return -1;
  }
  void StopOneCamera(pid_t* pid) {
    if (*pid <= 0) return;
    kill(*pid, SIGTERM);
    if (!WaitExit(*pid, std::chrono::seconds(5))) {
      kill(*pid, SIGKILL);
      WaitExit(*pid, std::chrono::seconds(5));
    }
    *pid = -1;
  }

  int next_id_ = 1;
  pid_t right_rig_ = -1;  // the right camera's own process (OneCameraUnplugged...)
  std::set<std::string> states_seen_;
};

// Both cameras go away mid-survey (the rig's process is killed, as a cable pulled from the
// hub) and come back: the phone shows camera_disconnected within seconds, the survey stays
// open, saving resumes once they are back, and nothing saved before is lost.
TEST_F(FathomdFaultsLongTest, BothCamerasUnpluggedMidSurveyAndBack) {
  Phone phone(kPort);
  ASSERT_TRUE(StartAndConnect(&phone)) << DaemonLog();
  const json r = Command(&phone, "start");
  ASSERT_EQ(r.value("type", ""), "reply") << r.dump();
  const fs::path folder = dir_ / "data" / "surveys" / r.value("survey", "");
  auto before = WatchUntil(
      &phone, [](const json& s) { return s.value("pairs_saved", 0) >= 4; },
      std::chrono::seconds(120));
  ASSERT_TRUE(before) << DaemonLog();
  const int pairs_before = before->value("pairs_saved", 0);

  kill(rig_, SIGKILL);
  WaitExit(rig_, std::chrono::seconds(10));
  rig_ = -1;
  const auto unplugged = Clock::now();
  auto shown = WatchUntil(
      &phone, [](const json& s) { return s.value("state", "") == "camera_disconnected"; },
      std::chrono::seconds(60));
  ASSERT_TRUE(shown) << "the phone never showed the cameras gone: " << DaemonLog();
  const double shown_s = SecondsSince(unplugged);
  EXPECT_NE(shown->value("survey", ""), "") << "the survey must stay open";
  std::this_thread::sleep_for(std::chrono::seconds(3));

  ASSERT_TRUE(StartRig("facade"));
  const auto replugged = Clock::now();
  auto back = WatchUntil(
      &phone,
      [&](const json& s) {
        return s.value("state", "") != "camera_disconnected" && s.value("fps", 0.0) > 0 &&
               s.value("pairs_saved", 0) > shown->value("pairs_saved", 0);
      },
      std::chrono::seconds(120));
  ASSERT_TRUE(back) << "saving never resumed: " << DaemonLog();
  const double recovered_s = SecondsSince(replugged);
  const json closed = Command(&phone, "stop");
  ASSERT_EQ(closed.value("type", ""), "reply") << closed.dump();
  std::string check;
  EXPECT_EQ(SurveyCheck(folder, &check), 0) << check;
  const int listed = CountLines(folder / "images.csv") - 1;
  EXPECT_GE(listed, pairs_before);
  std::fprintf(stderr,
               "figure: both cameras unplugged: the phone showed camera_disconnected %.1f s after "
               "the unplug (states seen: %s), the survey stayed open; saving resumed %.1f s after "
               "the rig was back; %d pairs before, %d listed at the end (lost 0 of those saved); "
               "check: %s\n",
               shown_s, StatesSeen().c_str(), recovered_s, pairs_before, listed, check.c_str());
}

int64_t MonotonicNowNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

// One camera alone goes away mid-survey: each camera is served by its own rig process (as two
// cameras on their own cables), and only the right one's is killed, then started again. The
// phone shows the fault, no pair is kept while one camera is missing (pairing never makes a
// half pair), nothing saved before is lost, and saving resumes once the camera is back.
TEST_F(FathomdFaultsLongTest, OneCameraUnpluggedMidSurveyAndBack) {
  StopRig();  // the fixture's two-camera rig: one process per camera instead
  const int64_t origin_ns = MonotonicNowNs();
  rig_ = StartOneCamera(0, origin_ns);
  ASSERT_GT(rig_, 0) << ReadFile(dir_ / "virtual-rig-left.log");
  right_rig_ = StartOneCamera(1, origin_ns);
  ASSERT_GT(right_rig_, 0) << ReadFile(dir_ / "virtual-rig-right.log");
  Phone phone(kPort);
  ASSERT_TRUE(StartAndConnect(&phone)) << DaemonLog();
  const json r = Command(&phone, "start");
  ASSERT_EQ(r.value("type", ""), "reply") << r.dump();
  const fs::path folder = dir_ / "data" / "surveys" / r.value("survey", "");
  auto before = WatchUntil(
      &phone, [](const json& s) { return s.value("pairs_durable", 0) >= 4; },
      std::chrono::seconds(120));
  ASSERT_TRUE(before) << DaemonLog();
  const int durable_before = before->value("pairs_durable", 0);

  kill(right_rig_, SIGKILL);
  WaitExit(right_rig_, std::chrono::seconds(10));
  right_rig_ = -1;
  const auto unplugged = Clock::now();
  auto shown = WatchUntil(
      &phone, [](const json& s) { return s.value("state", "") == "camera_disconnected"; },
      std::chrono::seconds(60));
  ASSERT_TRUE(shown) << "the phone never showed the right camera gone: " << DaemonLog();
  const double shown_s = SecondsSince(unplugged);
  EXPECT_NE(shown->value("survey", ""), "") << "the survey must stay open";
  // While the right camera is away, nothing is kept: the left camera's frames alone make no
  // pair.
  const int kept_at_fault = shown->value("pairs_saved", 0);
  int statuses_during = 0;
  WatchUntil(
      &phone,
      [&](const json& s) {
        EXPECT_EQ(s.value("state", ""), "camera_disconnected");
        EXPECT_EQ(s.value("pairs_saved", 0), kept_at_fault) << "a pair kept with one camera away";
        return ++statuses_during >= 10;
      },
      std::chrono::seconds(30));

  right_rig_ = StartOneCamera(1, origin_ns);
  ASSERT_GT(right_rig_, 0) << ReadFile(dir_ / "virtual-rig-right.log");
  const auto replugged = Clock::now();
  // Frames come again at once; tracking may need to relocalise first (the rig moved on while
  // the camera was away), and only a tracked pair is saved.
  std::optional<double> frames_back_s, tracking_back_s;
  auto back = WatchUntil(
      &phone,
      [&](const json& s) {
        const bool frames =
            s.value("state", "") != "camera_disconnected" && s.value("fps", 0.0) > 0;
        if (frames && !frames_back_s) frames_back_s = SecondsSince(replugged);
        if (frames && s["pose"].is_array() && !tracking_back_s) {
          tracking_back_s = SecondsSince(replugged);
        }
        return frames && s.value("pairs_durable", 0) > shown->value("pairs_durable", 0) &&
               s.value("pairs_saved", 0) > kept_at_fault;
      },
      std::chrono::seconds(120));
  ASSERT_TRUE(back) << "saving never resumed: " << DaemonLog();
  const double recovered_s = SecondsSince(replugged);
  const json closed = Command(&phone, "stop");
  ASSERT_EQ(closed.value("type", ""), "reply") << closed.dump();
  std::string check;
  EXPECT_EQ(SurveyCheck(folder, &check), 0) << check;
  const int listed = CountLines(folder / "images.csv") - 1;
  EXPECT_GE(listed, durable_before);
  // Every listed pair has both images (the check reads them); none is left over unlisted.
  EXPECT_FALSE(fs::exists(folder / "images" / "unlisted")) << "a half pair was written";
  std::fprintf(stderr,
               "figure: right camera unplugged alone: the phone showed camera_disconnected %.1f s "
               "after the unplug (states seen: %s), the survey stayed open, %d statuses during "
               "the outage kept no pair; after the camera was back: frames %.1f s, tracked %.1f s, "
               "saving resumed (a new durable pair) %.1f s; %d pairs durable before, %d listed at "
               "the end (lost 0 of those); check: %s\n",
               shown_s, StatesSeen().c_str(), statuses_during, frames_back_s.value_or(-1.0),
               tracking_back_s.value_or(-1.0), recovered_s, durable_before, listed, check.c_str());
}

// The card slows to a crawl (every write to the survey folder sleeps 150 ms): tracking keeps its
// pace, the writer's queue overflows and its drops are counted in the status, and what is saved
// is whole.
TEST_F(FathomdFaultsLongTest, SlowCardLeavesTrackingAloneAndCountsDrops) {
  Phone phone(kPort);
  setenv("LD_PRELOAD", FATHOM_FAULT_SHIM, 1);
  setenv("FATHOM_SHIM_DIR", (dir_ / "data" / "surveys").c_str(), 1);
  setenv("FATHOM_SHIM_WRITE_DELAY_MS", "150", 1);
  const bool started = StartAndConnect(&phone);
  unsetenv("LD_PRELOAD");
  ASSERT_TRUE(started) << DaemonLog();
  std::vector<double> idle_frame_ms, slow_frame_ms;
  int idle_tracked = 0, idle_n = 0, slow_tracked = 0, slow_n = 0;
  ASSERT_TRUE(WatchUntil(
      &phone, [](const json& s) { return s["pose"].is_array(); }, std::chrono::seconds(60)))
      << DaemonLog();
  WatchUntil(
      &phone,
      [&](const json& s) {
        idle_frame_ms.push_back(s.value("stage_ms", json::object()).value("frame", 0.0));
        idle_tracked += s["pose"].is_array();
        return ++idle_n >= 40;
      },
      std::chrono::seconds(60));
  const json r = Command(&phone, "start");
  ASSERT_EQ(r.value("type", ""), "reply") << r.dump();
  const fs::path folder = dir_ / "data" / "surveys" / r.value("survey", "");
  auto last = WatchUntil(
      &phone,
      [&](const json& s) {
        slow_frame_ms.push_back(s.value("stage_ms", json::object()).value("frame", 0.0));
        slow_tracked += s["pose"].is_array();
        return ++slow_n >= 120;
      },
      std::chrono::seconds(120));
  ASSERT_TRUE(last) << DaemonLog();
  const uint64_t writer_drops = last->value("drops", json::object()).value("writer", uint64_t{0});
  const int pairs = last->value("pairs_saved", 0);
  const json closed = Command(&phone, "stop");
  ASSERT_EQ(closed.value("type", ""), "reply") << closed.dump();
  std::string check;
  EXPECT_EQ(SurveyCheck(folder, &check), 0) << check;
  EXPECT_GE(slow_tracked, slow_n / 2) << "tracking stalled behind the slow card";
  EXPECT_GT(writer_drops + static_cast<uint64_t>(last->value("saving_stopped", false)), 0u)
      << "a card this slow cannot keep up: the drops must be counted: " << last->dump();
  std::fprintf(stderr,
               "figure: slow card (150 ms per write): tracked %d of %d statuses before, %d of %d "
               "during; frame p50 %.1f -> %.1f ms, p99 %.1f -> %.1f ms; %d pairs saved, writer "
               "drops %llu, saving_stopped %d; check: %s\n",
               idle_tracked, idle_n, slow_tracked, slow_n, Percentile(idle_frame_ms, 0.5),
               Percentile(slow_frame_ms, 0.5), Percentile(idle_frame_ms, 0.99),
               Percentile(slow_frame_ms, 0.99), pairs,
               static_cast<unsigned long long>(writer_drops),
               static_cast<int>(last->value("saving_stopped", false)), check.c_str());
}

// SIGTERM and SIGKILL at random moments (0-60 ms) after save_map and after load_map: the maps
// folder always holds a whole map under the name (the old or the new one: no torn file, no
// leftover that a later save trips on), fathomd exits 0 on SIGTERM, and a new fathomd loads the
// map. Four rounds of each signal.
TEST_F(FathomdFaultsLongTest, SignalsDuringMapSaveAndLoadNeverLeaveATornMap) {
  std::mt19937 random(18);
  std::uniform_int_distribution<int> delay_ms(0, 60);
  int rounds = 0, term_clean = 0, loads_ok = 0;
  std::vector<double> restart_s;
  Phone first(kPort);
  ASSERT_TRUE(StartAndConnect(&first)) << DaemonLog();
  WatchUntil(
      &first, [](const json& s) { return s["pose"].is_array(); }, std::chrono::seconds(60));
  ASSERT_EQ(Command(&first, "save_map", {{"name", "fault"}}).value("type", ""), "reply")
      << DaemonLog();
  for (int round = 0; round < 8; ++round) {
    const bool sigterm = round % 2 == 0;
    const bool during_load = (round / 2) % 2 == 1;
    Phone phone(kPort);
    if (round > 0) {
      ASSERT_TRUE(StartAndConnect(&phone)) << DaemonLog();
    }
    Phone* p = round > 0 ? &phone : &first;
    if (!during_load) {
      WatchUntil(
          p, [](const json& s) { return s["pose"].is_array(); }, std::chrono::seconds(30));
    }
    p->Send({{"type", "cmd"},
             {"id", next_id_++},
             {"cmd", during_load ? "load_map" : "save_map"},
             {"args", {{"name", "fault"}}}});
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms(random)));
    const auto signalled = Clock::now();
    kill(daemon_, sigterm ? SIGTERM : SIGKILL);
    const auto code = WaitExit(daemon_, std::chrono::seconds(30));
    ASSERT_TRUE(code) << "fathomd did not exit: " << DaemonLog();
    daemon_ = -1;
    if (sigterm) {
      term_clean += *code == 0;
      EXPECT_EQ(*code, 0) << DaemonLog();
    }
    ++rounds;
    // A new fathomd finds a whole map under the name.
    Phone after(kPort);
    ASSERT_TRUE(StartAndConnect(&after)) << DaemonLog();
    restart_s.push_back(SecondsSince(signalled));
    const json loaded = Command(&after, "load_map", {{"name", "fault"}});
    loads_ok += loaded.value("type", "") == "reply";
    EXPECT_EQ(loaded.value("type", ""), "reply") << "round " << round << ": " << loaded.dump();
    kill(daemon_, SIGTERM);
    WaitExit(daemon_, std::chrono::seconds(30));
    daemon_ = -1;
  }
  int leftovers = 0;
  for (const auto& e : fs::directory_iterator(dir_ / "data" / "maps")) {
    leftovers += e.path().filename() != "fault.fmap";
  }
  std::fprintf(stderr,
               "figure: signals during map save/load: %d rounds (SIGTERM and SIGKILL, 0-60 ms "
               "after save_map or load_map), SIGTERM exited 0 in %d of %d, the map loaded after "
               "every round: %d of %d; %d other files left in maps/; a new fathomd served the "
               "phone %.1f s (median) after the signal\n",
               rounds, term_clean, rounds / 2, loads_ok, rounds, leftovers,
               Percentile(restart_s, 0.5));
}

// Rolls every file under `folder` back to what a power cut would have left, from the shim's
// journal: its last fsynced size (followed through renames), or nothing if never synced.
// Returns how many files were cut and removed.
std::pair<int, int> DropUnsynced(const fs::path& journal, const fs::path& folder) {
  std::map<std::string, uintmax_t> synced;
  std::ifstream in(journal);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("sync ", 0) == 0) {
      const size_t sp = line.find(' ', 5);
      synced[line.substr(sp + 1)] = std::stoull(line.substr(5, sp - 5));
    } else if (line.rfind("rename ", 0) == 0) {
      const size_t tab = line.find('\t');
      const std::string from = line.substr(7, tab - 7), to = line.substr(tab + 1);
      const auto it = synced.find(from);
      if (it != synced.end()) {
        synced[to] = it->second;
        synced.erase(from);
      } else {
        synced.erase(to);
      }
    }
  }
  int cut = 0, removed = 0;
  std::vector<fs::path> files;
  for (const auto& e : fs::recursive_directory_iterator(folder)) {
    if (e.is_regular_file()) files.push_back(e.path());
  }
  for (const auto& f : files) {
    const auto it = synced.find(fs::canonical(f).string());
    if (it == synced.end()) {
      fs::remove(f);
      ++removed;
    } else if (fs::file_size(f) > it->second) {
      fs::resize_file(f, it->second);
      ++cut;
    }
  }
  return {cut, removed};
}

// Power lost at random moments mid-survey, five times, on a card slow enough (50 ms per write)
// that a pair is usually being written at the cut: after each cut the survey folder, reduced to
// what had been fsynced, checks out; every pair the phone was told is durable (`pairs_durable`,
// counted only once fsynced) is there, and of the pairs kept (`pairs_saved`) only those the
// writer still held are missing: the pair in flight and the ones queued behind it.
TEST_F(FathomdFaultsLongTest, PowerLossMidSurveyLosesNothingThePhoneSawAsDurable) {
  std::mt19937 random(77);
  std::uniform_int_distribution<int> survey_ms(500, 8000);
  // SurveyWriterOptions::pair_slots: the pairs the writer holds (queued or being written).
  constexpr int kWriterSlots = 4;
  constexpr int kRounds = 5;
  std::string figures;
  int max_lost_kept = 0, max_lost_durable = 0, rounds_in_flight = 0;
  for (int round = 0; round < kRounds; ++round) {
    const fs::path journal = dir_ / ("journal-" + std::to_string(round) + ".txt");
    setenv("LD_PRELOAD", FATHOM_FAULT_SHIM, 1);
    setenv("FATHOM_SHIM_DIR", (fs::canonical(dir_) / "data" / "surveys").c_str(), 1);
    setenv("FATHOM_SHIM_JOURNAL", journal.c_str(), 1);
    setenv("FATHOM_SHIM_WRITE_DELAY_MS", "50", 1);
    fs::create_directories(dir_ / "data" / "surveys");
    Phone phone(kPort);
    const bool started = StartAndConnect(&phone);
    unsetenv("LD_PRELOAD");
    ASSERT_TRUE(started) << DaemonLog();
    const json r = Command(&phone, "start");
    ASSERT_EQ(r.value("type", ""), "reply") << r.dump();
    const fs::path folder = dir_ / "data" / "surveys" / r.value("survey", "");
    // Saving first (the cameras may take seconds to deliver on a loaded machine), then the cut
    // a random 0.5-8 s later.
    auto saving = WatchUntil(
        &phone, [](const json& s) { return s.value("pairs_durable", 0) >= 2; },
        std::chrono::seconds(120));
    ASSERT_TRUE(saving) << DaemonLog();
    const auto cut_at = Clock::now() + std::chrono::milliseconds(survey_ms(random));
    int kept = saving->value("pairs_saved", 0), durable = saving->value("pairs_durable", 0);
    while (Clock::now() < cut_at) {
      auto s = phone.NextOfType("status", std::chrono::seconds(5));
      ASSERT_TRUE(s) << DaemonLog();
      kept = s->value("pairs_saved", 0);
      durable = s->value("pairs_durable", 0);
      EXPECT_LE(durable, kept) << s->dump();
    }
    kill(daemon_, SIGKILL);
    WaitExit(daemon_, std::chrono::seconds(10));
    daemon_ = -1;
    const auto [cut, removed] = DropUnsynced(journal, folder);
    std::string check;
    const int code = SurveyCheck(folder, &check);
    EXPECT_EQ(code, 0) << "round " << round << ": " << check;
    const int listed =
        fs::exists(folder / "images.csv") ? CountLines(folder / "images.csv") - 1 : 0;
    EXPECT_GE(listed, durable) << "round " << round
                               << ": a pair the phone was told is durable was lost";
    EXPECT_GE(listed, kept - kWriterSlots)
        << "round " << round << ": more than the writer's pairs in flight lost";
    max_lost_durable = std::max(max_lost_durable, durable - listed);
    max_lost_kept = std::max(max_lost_kept, kept - listed);
    rounds_in_flight += kept > durable;
    // Every listed pair's images are there and whole (the check reads them).
    figures += " round " + std::to_string(round) + ": phone showed " + std::to_string(durable) +
               " durable of " + std::to_string(kept) + " kept, " + std::to_string(listed) +
               " listed after the cut (" + std::to_string(cut) + " files cut, " +
               std::to_string(removed) + " never-synced removed), check exit " +
               std::to_string(code) + ";";
  }
  std::fprintf(stderr,
               "figure: power loss (50 ms per write), %d rounds:%s lost of the durable pairs the "
               "phone saw: at most %d; lost of the kept pairs (pairs_saved - listed): at most %d; "
               "%d of %d rounds had pairs in flight at the last status\n",
               kRounds, figures.c_str(), max_lost_durable, max_lost_kept, rounds_in_flight,
               kRounds);
}

}  // namespace
