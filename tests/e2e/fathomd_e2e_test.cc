// End to end: fathom-virtual-rig serves two GigE Vision cameras on loopback, fathomd tracks
// them, and a WebSocket client (the phone's protocol) watches, starts and stops a survey.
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
#include <chrono>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

using namespace fathom::e2e;  // NOLINT(google-build-using-namespace): test helpers

constexpr int kPort = 18490;

class FathomdE2eTest : public RigAndDaemonTest {
 protected:
  FathomdE2eTest() : RigAndDaemonTest("e2e_fathomd", kPort) {}
  std::string Token() { return ReadFile(dir_ / "data" / "control_token"); }
  int SurveyCheck(const fs::path& survey) {
    const std::string cmd = kBin + "fathom survey check " + survey.string() + " > " +
                            (dir_ / "check.log").string() + " 2>&1";
    const int rc = std::system(cmd.c_str());
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  }
};

TEST_F(FathomdE2eTest, TracksTheVirtualRigAndRunsASurveyFromThePhone) {
  StartDaemon();
  Phone phone(kPort);
  ASSERT_TRUE(phone.Connect(std::chrono::seconds(20))) << DaemonLog();
  std::string token = Token();
  while (!token.empty() && (token.back() == '\n' || token.back() == ' ')) token.pop_back();
  ASSERT_EQ(token.size(), 32u);
  phone.Send({{"type", "hello"}, {"v", 1}, {"id", 0}, {"token", token}});
  auto hello = phone.NextOfType("hello", std::chrono::seconds(5));
  ASSERT_TRUE(hello) << DaemonLog();
  EXPECT_EQ(hello->value("role", ""), "control");

  // Statuses flow (≥ 2 Hz even before the first frame) and the rig gets tracked. The rig renders
  // on this shared machine's cores, so the bound is on what happens, not on how fast.
  int statuses = 0, tracked = 0;
  double best_fps = 0;
  const auto watch_start = Clock::now();
  while (Clock::now() < watch_start + std::chrono::seconds(60) && tracked < 10) {
    auto s = phone.NextOfType("status", std::chrono::seconds(3));
    ASSERT_TRUE(s) << "no status: " << DaemonLog();
    ++statuses;
    if (s->contains("pose") && (*s)["pose"].is_array()) ++tracked;
    best_fps = std::max(best_fps, s->value("fps", 0.0));
    EXPECT_TRUE(s->contains("gsd_mm") && s->contains("v_max_mps") && s->contains("exposure_us"));
  }
  EXPECT_GE(tracked, 10) << "tracked statuses: " << tracked << " of " << statuses << "\n"
                         << DaemonLog();
  EXPECT_GT(best_fps, 0.5);

  // Start a survey from the phone; timed capture at 2 Hz saves pairs.
  phone.Send({{"type", "cmd"}, {"id", 1}, {"cmd", "start"}, {"args", json::object()}});
  auto started = phone.Answer(1, std::chrono::seconds(5));
  ASSERT_TRUE(started);
  ASSERT_EQ(started->value("type", ""), "reply") << started->dump();
  const std::string survey = started->value("survey", "");
  ASSERT_FALSE(survey.empty()) << started->dump();
  const fs::path folder = dir_ / "data" / "surveys" / survey;
  for (int i = 0; i < 150 && CountLines(folder / "images.csv") < 1 + 3; ++i) {
    phone.NextOfType("status", std::chrono::seconds(1));  // keep reading, as a phone does
  }
  // Once the survey has saved for a while the status tells how long the storage lasts.
  double storage_left_s = 0;
  for (int i = 0; i < 100 && !(storage_left_s > 0); ++i) {
    auto status = phone.NextOfType("status", std::chrono::seconds(1));
    if (status) storage_left_s = status->value("storage_left_s", 0.0);
  }
  EXPECT_GT(storage_left_s, 0.0) << "storage_left_s never filled in during a survey";
  phone.Send({{"type", "cmd"}, {"id", 2}, {"cmd", "stop"}, {"args", json::object()}});
  auto stopped = phone.Answer(2, std::chrono::seconds(5));
  ASSERT_TRUE(stopped);
  EXPECT_EQ(stopped->value("type", ""), "reply") << stopped->dump();
  for (int i = 0; i < 100 && !fs::exists(folder / "sparse.ply"); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(fs::exists(folder / "survey.json"));
  EXPECT_TRUE(fs::exists(folder / "calibration.yaml"));
  EXPECT_GE(CountLines(folder / "images.csv"), 1 + 3) << "header + at least 3 saved pairs";
  EXPECT_GE(CountLines(folder / "trajectory.csv"), 4);
  EXPECT_EQ(SurveyCheck(folder), 0) << ReadFile(dir_ / "check.log");

  // SIGTERM mid-survey: the survey is closed cleanly and fathomd exits 0.
  phone.Send({{"type", "cmd"}, {"id", 3}, {"cmd", "start"}, {"args", json::object()}});
  auto second = phone.Answer(3, std::chrono::seconds(5));
  ASSERT_TRUE(second);
  const std::string survey2 = second->value("survey", "");
  ASSERT_FALSE(survey2.empty()) << second->dump();
  std::this_thread::sleep_for(std::chrono::seconds(3));
  kill(daemon_, SIGTERM);
  const auto rc = WaitExit(daemon_, std::chrono::seconds(20));
  ASSERT_TRUE(rc) << "fathomd did not exit after SIGTERM: " << DaemonLog();
  EXPECT_EQ(*rc, 0) << DaemonLog();
  daemon_ = -1;
  EXPECT_EQ(SurveyCheck(dir_ / "data" / "surveys" / survey2), 0) << ReadFile(dir_ / "check.log");
  EXPECT_TRUE(fs::exists(dir_ / "data" / "stats.json"));
  const json stats = json::parse(ReadFile(dir_ / "data" / "stats.json"));
  EXPECT_GT(stats.value("frames_tracked", 0), 0);
}

TEST_F(FathomdE2eTest, AViewerWithoutTheTokenCannotStartASurvey) {
  StartDaemon();
  Phone phone(kPort);
  ASSERT_TRUE(phone.Connect(std::chrono::seconds(20))) << DaemonLog();
  phone.Send({{"type", "hello"}, {"v", 1}, {"id", 0}});
  auto hello = phone.NextOfType("hello", std::chrono::seconds(5));
  ASSERT_TRUE(hello);
  EXPECT_EQ(hello->value("role", ""), "view");
  phone.Send({{"type", "cmd"}, {"id", 1}, {"cmd", "start"}, {"args", json::object()}});
  auto answer = phone.Answer(1, std::chrono::seconds(5));
  ASSERT_TRUE(answer);
  EXPECT_EQ(answer->value("type", ""), "error");
  EXPECT_EQ(answer->value("code", ""), "unauthorized");
  EXPECT_FALSE(fs::exists(dir_ / "data" / "surveys") && !fs::is_empty(dir_ / "data" / "surveys"));
}

}  // namespace
