// Under water the buttons are the whole interface: fathomd on the virtual rig with its GPIO panel
// on fake lines (gpio.backend: fake, drivers/gpio/file_gpio_lines.h), no phone connected. The
// test presses the buttons by writing the fake's inputs file and reads the status LED's rhythm
// from its outputs file: start, mark, pause, resume and stop by button, the survey folder checked
// afterwards; then the LED for too far, too close, too fast, storage low, saving stopped (disk
// full) and tracking lost.
#include "e2e_support.h"
#include <gtest/gtest.h>
#include <sys/mount.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

namespace {

using namespace fathom::e2e;  // NOLINT(google-build-using-namespace): test helpers

constexpr int kPort = 18560;
constexpr int kStartStopLine = 17, kPauseLine = 27, kMarkLine = 22, kLedLine = 23;

int64_t MonotonicNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

// One level change of the LED as the fake lines logged it.
struct LedChange {
  int64_t t_ns;
  bool on;
};

// The LED pattern (drivers/gpio/led_pattern.h's names) the changes show in [t0, t1], read from
// the rhythm alone as a diver reads it: flashes grouped by gaps over 700 ms, each flash short
// (< 300 ms) or long. "?" when the window holds no whole group.
std::string DecodeLed(const std::vector<LedChange>& changes, int64_t t0, int64_t t1) {
  bool level = false;
  std::vector<LedChange> in;
  for (const LedChange& c : changes) {
    if (c.t_ns <= t0) level = c.on;
    if (c.t_ns > t0 && c.t_ns <= t1) in.push_back(c);
  }
  if (in.empty()) return level ? "solid" : "off";
  // Whole flashes (on and off inside the window).
  struct Flash {
    int64_t on_ns, off_ns;
  };
  std::vector<Flash> flashes;
  int64_t on_at = -1;
  for (const LedChange& c : in) {
    if (c.on) on_at = c.t_ns;
    if (!c.on && on_at >= 0) flashes.push_back({on_at, c.t_ns});
    if (!c.on) on_at = -1;
  }
  const int64_t kGapNs = 700'000'000, kLongNs = 300'000'000;
  // Steady blinking over the last 4.5 s: every flash and every gap alike, short or long.
  size_t recent = flashes.size();
  while (recent > 0 && flashes[recent - 1].on_ns >= t1 - 4'500'000'000) --recent;
  if (flashes.size() - recent >= 4) {
    bool all_short = true, all_long = true;
    for (size_t i = recent; i < flashes.size(); ++i) {
      const int64_t on = flashes[i].off_ns - flashes[i].on_ns;
      const int64_t gap = i > recent ? flashes[i].on_ns - flashes[i - 1].off_ns : on;
      all_short &= on < kLongNs && gap < kLongNs;
      all_long &= on >= kLongNs && on < kGapNs && gap >= kLongNs && gap < kGapNs;
    }
    if (all_short) return "fast-blink";
    if (all_long) return "slow-blink";
  }
  // The last group with a long gap before it and after it.
  for (size_t end = flashes.size(); end-- > 0;) {
    const bool closed = end + 1 < flashes.size()
                            ? flashes[end + 1].on_ns - flashes[end].off_ns >= kGapNs
                            : t1 - flashes[end].off_ns >= kGapNs && !in.back().on;
    if (!closed) continue;
    size_t begin = end;
    while (begin > 0 && flashes[begin].on_ns - flashes[begin - 1].off_ns < kGapNs) --begin;
    if (begin == 0) continue;  // its start may be before the window
    std::string rhythm;
    for (size_t i = begin; i <= end; ++i) {
      rhythm += flashes[i].off_ns - flashes[i].on_ns < kLongNs ? 'S' : 'L';
    }
    if (rhythm == "S") return "heartbeat";
    if (rhythm == "SS") return "double-flash";
    if (rhythm == "SSS") return "triple-flash";
    if (rhythm == "SSSS") return "quad-flash";
    if (rhythm == "L") return "long-flash";
    if (rhythm == "LS") return "long-short";
    if (rhythm == "SSSLLLSSS") return "sos";
    return "?" + rhythm;
  }
  return "?";
}

class FathomdGpioTest : public RigAndDaemonTest {
 protected:
  FathomdGpioTest() : RigAndDaemonTest("e2e_fathomd_gpio", kPort) {}

  void TearDown() override {
    RigAndDaemonTest::TearDown();
    if (!mounted_.empty()) ::umount2(mounted_.c_str(), MNT_DETACH);
  }

  // fathom.yaml with the fake GPIO panel and `survey` as the survey section (the capture is
  // timed at 2 Hz), then fathomd started on it with a fresh inputs file.
  // With `exposure_us` > 0 the cameras' exposure is fixed there (survey.exposure_mode fixed).
  void StartWith(const std::string& survey, int storage_low_min = 0, int exposure_us = 0) {
    std::string yaml = ReadFile(dir_ / "fathom.yaml");
    if (exposure_us > 0) {
      const size_t e = yaml.find("exposure_us: 3000");
      ASSERT_NE(e, std::string::npos) << yaml;
      yaml.replace(e, 17, "exposure_us: " + std::to_string(exposure_us));
    }
    const size_t s = yaml.find("survey:\n");
    const size_t w = yaml.find("web:\n");
    ASSERT_TRUE(s != std::string::npos && w != std::string::npos) << yaml;
    yaml = yaml.substr(0, s) + "survey:\n" + survey + "  capture_mode: timed\n" +
           "  timed_rate_hz: 2\n" + yaml.substr(w);
    yaml += "gpio:\n  enabled: true\n  backend: fake\n  fake_dir: " + (dir_ / "gpio").string() +
            "\n  debounce_ms: 20\n  long_press_ms: 800\n  storage_low_min: " +
            std::to_string(storage_low_min) + "\n";
    std::ofstream(dir_ / "fathom-gpio.yaml") << yaml;
    fs::create_directories(dir_ / "gpio");
    std::ofstream(dir_ / "gpio" / "inputs", std::ios::trunc);
    daemon_ = Spawn({kBin + "fathomd", "--config", (dir_ / "fathom-gpio.yaml").string()},
                    (dir_ / "fathomd.log").string());
    last_press_ns_ = MonotonicNs();
  }
  void StopDaemon() {
    kill(daemon_, SIGTERM);
    const auto rc = WaitExit(daemon_, std::chrono::seconds(20));
    EXPECT_TRUE(rc && *rc == 0) << "fathomd did not exit 0 after SIGTERM: " << DaemonLog();
    daemon_ = -1;
  }

  // A button held for `hold_ms`, written to the fake's inputs as a diver's reed switch closes.
  void Press(int line, int hold_ms = 150) {
    std::ofstream(dir_ / "gpio" / "inputs", std::ios::app) << line << " 1\n" << std::flush;
    std::this_thread::sleep_for(std::chrono::milliseconds(hold_ms));
    std::ofstream(dir_ / "gpio" / "inputs", std::ios::app) << line << " 0\n" << std::flush;
    last_press_ns_ = MonotonicNs();
  }

  std::vector<LedChange> LedChanges() {
    std::vector<LedChange> changes;
    std::ifstream in(dir_ / "gpio" / "outputs");
    int64_t t = 0;
    int line = 0, level = 0;
    while (in >> t >> line >> level) {
      if (line == kLedLine) changes.push_back({t, level == 1});
    }
    return changes;
  }
  // Waits until the LED shows `pattern` over the last 9 s (not counting the acknowledgement of
  // the last press, 1.2 s); the last pattern read otherwise.
  std::string WaitLed(const std::string& pattern, std::chrono::seconds timeout) {
    const auto end = Clock::now() + timeout;
    std::string seen;
    while (Clock::now() < end) {
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
      const int64_t now = MonotonicNs();
      const int64_t t0 = std::max(now - 9'000'000'000, last_press_ns_ + 1'200'000'000);
      if (now - t0 < 3'000'000'000) continue;
      seen = DecodeLed(LedChanges(), t0, now);
      if (seen == pattern) return seen;
    }
    return seen;
  }

  // The survey folders fathomd has opened so far.
  std::vector<fs::path> Surveys() {
    std::vector<fs::path> out;
    const fs::path root = dir_ / "data" / "surveys";
    if (!fs::exists(root)) return out;
    for (const auto& e : fs::directory_iterator(root)) {
      if (e.is_directory()) out.push_back(e.path());
    }
    std::sort(out.begin(), out.end());
    return out;
  }
  int SurveyCheck(const fs::path& survey) {
    const std::string cmd = kBin + "fathom survey check " + survey.string() + " > " +
                            (dir_ / "check.log").string() + " 2>&1";
    const int rc = std::system(cmd.c_str());
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  }
  // Starts a survey by button once fathomd tracks (the LED's idle slow blink); the new folder.
  fs::path StartSurveyByButton() {
    EXPECT_EQ(WaitLed("slow-blink", std::chrono::seconds(90)), "slow-blink")
        << "never tracking and idle: " << DaemonLog();
    const size_t before = Surveys().size();
    Press(kStartStopLine);
    for (int i = 0; i < 100 && Surveys().size() == before; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    EXPECT_EQ(Surveys().size(), before + 1) << "no survey started by the button: " << DaemonLog();
    return Surveys().empty() ? fs::path() : Surveys().back();
  }

  std::string mounted_;
  int64_t last_press_ns_ = 0;
};

constexpr char kInRange[] = "  gsd_min_mm: 0.5\n  gsd_max_mm: 100\n";

TEST_F(FathomdGpioTest, ADiveByButtonsAloneWithTheLedTellingEveryState) {
  // Start, mark, pause, resume, stop by button; the LED says each state.
  StartWith(kInRange);
  const fs::path survey = StartSurveyByButton();
  ASSERT_FALSE(survey.empty());
  EXPECT_EQ(WaitLed("double-flash", std::chrono::seconds(30)), "double-flash") << DaemonLog();
  for (int i = 0; i < 200 && CountLines(survey / "images.csv") < 1 + 2; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  Press(kMarkLine);
  bool marked = false;
  for (int i = 0; i < 100 && !marked; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    marked = ReadFile(survey / "images.csv").find(",requested,mark-1") != std::string::npos;
  }
  EXPECT_TRUE(marked) << "the mark button saved no pair labelled mark-1:\n"
                      << ReadFile(survey / "images.csv") << DaemonLog();
  Press(kPauseLine);
  EXPECT_EQ(WaitLed("solid", std::chrono::seconds(20)), "solid") << "paused: " << DaemonLog();
  const int rows_paused = CountLines(survey / "images.csv");
  std::this_thread::sleep_for(std::chrono::seconds(2));
  EXPECT_EQ(CountLines(survey / "images.csv"), rows_paused) << "pairs saved while paused";
  Press(kPauseLine);
  EXPECT_EQ(WaitLed("double-flash", std::chrono::seconds(20)), "double-flash") << "resumed";
  Press(kStartStopLine);  // a short press does not stop a survey (a brushed switch)
  EXPECT_EQ(WaitLed("double-flash", std::chrono::seconds(20)), "double-flash") << DaemonLog();
  Press(kStartStopLine, 1200);  // a long press does
  EXPECT_EQ(WaitLed("slow-blink", std::chrono::seconds(30)), "slow-blink") << DaemonLog();
  for (int i = 0; i < 100 && !fs::exists(survey / "sparse.ply"); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(fs::exists(survey / "sparse.ply")) << "the survey was not closed";
  EXPECT_GE(CountLines(survey / "images.csv"), 1 + 3);
  EXPECT_EQ(SurveyCheck(survey), 0) << ReadFile(dir_ / "check.log");
  const std::string log = DaemonLog();
  for (const char* command : {"button start_stop: start (ok)", "button mark: mark (ok)",
                              "button pause: toggle_pause (ok)", "button start_stop: stop (ok)"}) {
    EXPECT_NE(log.find(command), std::string::npos) << command << "\n" << log;
  }
  StopDaemon();

  // Guidance on the LED while surveying: each condition made by the targets fathom.yaml sets.
  struct Case {
    const char* what;
    std::string survey;
    std::string pattern;
    int storage_low_min = 0;
    int exposure_us = 0;
  };
  const Case cases[] = {
      {"too far", "  gsd_min_mm: 0.05\n  gsd_max_mm: 0.1\n", "long-flash"},
      {"too close", "  gsd_min_mm: 500\n  gsd_max_mm: 1000\n", "quad-flash"},
      // Auto exposure keeps the blur within the tolerance (it caps the exposure by the speed):
      // a long fixed exposure and a small tolerance do not.
      {"too fast", std::string(kInRange) + "  blur_tolerance_px: 0.1\n  exposure_mode: fixed\n",
       "fast-blink", 0, 8000},
      {"storage low", kInRange, "long-short", 100000},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    StartWith(c.survey, c.storage_low_min, c.exposure_us);
    ASSERT_FALSE(StartSurveyByButton().empty());
    EXPECT_EQ(WaitLed(c.pattern, std::chrono::seconds(40)), c.pattern) << c.what << DaemonLog();
    StopDaemon();
  }

  // Saving stopped: the surveys folder on a 2 MB tmpfs (root only), the LED's SOS.
  const fs::path surveys = dir_ / "data" / "surveys";
  fs::remove_all(surveys);
  fs::create_directories(surveys);
  if (::mount("tmpfs", surveys.c_str(), "tmpfs", 0, "size=2m") == 0) {
    mounted_ = surveys.string();
    StartWith(kInRange);
    ASSERT_FALSE(StartSurveyByButton().empty());
    EXPECT_EQ(WaitLed("sos", std::chrono::seconds(90)), "sos") << "disk full: " << DaemonLog();
    EXPECT_NE(DaemonLog().find("SAVING STOPPED"), std::string::npos);
    StopDaemon();
    ::umount2(mounted_.c_str(), MNT_DETACH);
    mounted_.clear();
  } else {
    std::printf("saving stopped not checked: cannot mount a tmpfs (%s): needs root\n",
                std::strerror(errno));
  }

  // Tracking lost mid-survey: the rig switches to another scene.
  StartWith(kInRange);
  ASSERT_FALSE(StartSurveyByButton().empty());
  EXPECT_EQ(WaitLed("double-flash", std::chrono::seconds(30)), "double-flash") << DaemonLog();
  StopRig();
  ASSERT_TRUE(StartRig("tunnel")) << ReadFile(dir_ / "virtual-rig.log");
  EXPECT_EQ(WaitLed("triple-flash", std::chrono::seconds(90)), "triple-flash") << DaemonLog();
  StopDaemon();
}

}  // namespace
