// Tests of fathom.yaml parsing: defaults, the shipped examples, every error class, paths.
#include "firmware/app/config.h"

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>

namespace fathom {
namespace {

const std::string kSource = FATHOM_SOURCE_DIR;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The leaf key paths of a YAML map.
void Leaves(const YAML::Node& node, const std::string& prefix, std::set<std::string>* out) {
  for (const auto& entry : node) {
    const std::string path =
        prefix.empty() ? entry.first.Scalar() : prefix + "." + entry.first.Scalar();
    if (entry.second.IsMap()) {
      Leaves(entry.second, path, out);
    } else {
      out->insert(path);
    }
  }
}

TEST(Config, EmptyFileGivesTheDefaults) {
  FathomConfig config;
  std::string error;
  ASSERT_TRUE(ParseConfig("", "empty.yaml", "", &config, &error)) << error;
  EXPECT_EQ(config.device.name, "fathom");
  EXPECT_EQ(config.cameras.backend, "aravis");
  EXPECT_EQ(config.cameras.pixel_format, PixelFormat::kBayerRG8);
  EXPECT_EQ(config.cameras.rate_hz, 15.0);
  EXPECT_EQ(config.gpio.led_line, 23);
  EXPECT_EQ(config.tracking.features, 1000);
  EXPECT_EQ(config.survey.capture_mode, CaptureMode::kOverlap);
  EXPECT_EQ(config.web.port, 8080);
  // A comment-only file is empty too.
  EXPECT_TRUE(ParseConfig("# nothing\n", "c.yaml", "", &config, &error)) << error;
}

TEST(Config, ShippedExampleDocumentsEveryKeyWithItsDefault) {
  const std::string path = kSource + "/firmware/config/fathom.yaml";
  FathomConfig config;
  std::string error;
  ASSERT_TRUE(LoadConfig(path, &config, &error)) << error;
  // The example shows the defaults: it prints like a default configuration.
  FathomConfig defaults;
  defaults.source_path = config.source_path;
  EXPECT_EQ(ConfigYamlString(config), ConfigYamlString(defaults));
  std::set<std::string> leaves;
  Leaves(YAML::LoadFile(path), "", &leaves);
  const std::vector<std::string> keys = ConfigKeyPaths();
  EXPECT_EQ(leaves, std::set<std::string>(keys.begin(), keys.end()));
}

TEST(Config, FormatsDocMentionsEveryKey) {
  const std::string doc = ReadAll(kSource + "/docs/formats.md");
  if (doc.empty()) GTEST_SKIP() << "docs/formats.md not written yet";
  for (const std::string& key : ConfigKeyPaths()) {
    EXPECT_NE(doc.find("`" + key + "`"), std::string::npos) << key;
  }
}

TEST(Config, VirtualRigConfigParses) {
  const std::string path = kSource + "/firmware/config/virtual-rig.yaml";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "virtual-rig.yaml not shipped yet";
  FathomConfig config;
  std::string error;
  EXPECT_TRUE(LoadConfig(path, &config, &error)) << error;
  EXPECT_EQ(config.cameras.backend, "aravis");
}

TEST(Config, ValuesAreRead) {
  const std::string text = R"(
device: {name: rig7, data_dir: /data}
cameras:
  backend: replay
  left: {id: "A1"}
  right: {id: "B2"}
  pixel_format: Mono8
  width: 1024
  offset_x: 128
  rate_hz: 20
  exposure_us: 2500.5
  gain_db: 6
  packet_size: 8192
  replay: {path: /datasets/MH_01, realtime: yes}
gpio: {enabled: true, chip: gpiochip4, active_low: false}
tracking: {width: 640, features: 1500, pyramid_levels: 4, scale_factor: 1.4}
survey: {gsd_min_mm: 0.5, gsd_max_mm: 0.8, capture_mode: timed, timed_rate_hz: 2,
         exposure_mode: fixed}
web: {port: 0, bind: "::1", max_clients: 2, thumbnail_rate_hz: 0}
)";
  FathomConfig c;
  std::string error;
  ASSERT_TRUE(ParseConfig(text, "f.yaml", "", &c, &error)) << error;
  EXPECT_EQ(c.device.name, "rig7");
  EXPECT_EQ(c.cameras.backend, "replay");
  EXPECT_EQ(c.cameras.left_id, "A1");
  EXPECT_EQ(c.cameras.right_id, "B2");
  EXPECT_EQ(c.cameras.pixel_format, PixelFormat::kMono8);
  EXPECT_EQ(c.cameras.width, 1024);
  EXPECT_EQ(c.cameras.offset_x, 128);
  EXPECT_EQ(c.cameras.exposure_us, 2500.5);
  EXPECT_EQ(c.cameras.packet_size, 8192);
  EXPECT_TRUE(c.cameras.replay.realtime);
  EXPECT_TRUE(c.gpio.enabled);
  EXPECT_FALSE(c.gpio.active_low);
  EXPECT_EQ(c.tracking.scale_factor, 1.4);
  EXPECT_EQ(c.survey.capture_mode, CaptureMode::kTimed);
  EXPECT_EQ(c.survey.exposure_mode, ExposureMode::kFixed);
  EXPECT_EQ(c.web.port, 0);
  EXPECT_EQ(c.web.bind, "::1");

  // What fathomd prints reads back as the same configuration.
  FathomConfig back;
  ASSERT_TRUE(ParseConfig(ConfigYamlString(c), "f.yaml", "", &back, &error)) << error;
  EXPECT_EQ(ConfigYamlString(back), ConfigYamlString(c));

  const StereoSourceOptions o = ToStereoSourceOptions(c.cameras);
  EXPECT_EQ(o.backend, "replay");
  EXPECT_EQ(o.right_id, "B2");
  EXPECT_EQ(o.pixel_format, PixelFormat::kMono8);
  EXPECT_EQ(o.exposure_us, 2500.5);
  EXPECT_EQ(o.replay_path, "/datasets/MH_01");
  EXPECT_TRUE(o.replay_realtime);
}

TEST(Config, RelativePathsAreTakenFromTheFilesFolder) {
  const std::filesystem::path dir = std::filesystem::path(testing::TempDir()) / "config_test";
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "fathom.yaml").string();
  std::ofstream(path) << "device: {data_dir: data, token_file: /etc/fathom/token}\n"
                         "cameras: {calibration: calib/rig.yaml, replay: {path: ../MH_01}}\n"
                         "survey: {targets_file: t.yaml}\n";
  FathomConfig c;
  std::string error;
  ASSERT_TRUE(LoadConfig(path, &c, &error)) << error;
  EXPECT_EQ(c.cameras.calibration, (dir / "calib/rig.yaml").string());
  EXPECT_EQ(c.cameras.replay.path, (dir.parent_path() / "MH_01").string());
  EXPECT_EQ(c.device.data_dir, (dir / "data").string());
  EXPECT_EQ(c.device.token_file, "/etc/fathom/token");
  EXPECT_EQ(c.survey.targets_file, (dir / "t.yaml").string());
  EXPECT_EQ(c.source_path, path);
}

TEST(Config, MissingFileNamesIt) {
  FathomConfig c;
  std::string error;
  EXPECT_FALSE(LoadConfig("/nonexistent/fathom.yaml", &c, &error));
  EXPECT_EQ(error, "/nonexistent/fathom.yaml: cannot open the configuration file for reading.");
}

struct BadConfig {
  const char* name;
  const char* text;
  const char* message;  // the whole expected message
};

class ConfigErrors : public testing::TestWithParam<BadConfig> {};

TEST_P(ConfigErrors, NameTheFileTheKeyAndTheExpectation) {
  FathomConfig c;
  std::string error;
  EXPECT_FALSE(ParseConfig(GetParam().text, "fathom.yaml", "", &c, &error));
  EXPECT_EQ(error, GetParam().message);
}

INSTANTIATE_TEST_SUITE_P(
    Cases, ConfigErrors,
    testing::Values(
        // Unknown keys, at every depth.
        BadConfig{"UnknownSection", "camera: {rate_hz: 10}\n",
                  "fathom.yaml: camera: unknown key, expected one of: device, cameras, gpio, "
                  "tracking, survey, web, realtime."},
        BadConfig{"UnknownKey", "survey: {gsd_mim_mm: 1}\n",
                  "fathom.yaml: survey.gsd_mim_mm: unknown key, expected one of: gsd_min_mm, "
                  "gsd_max_mm, overlap, blur_tolerance_px, capture_mode, timed_rate_hz, "
                  "targets_file, exposure_mode, exposure_target, sparse."},
        BadConfig{"UnknownNestedKey", "cameras: {left: {serial: X}}\n",
                  "fathom.yaml: cameras.left.serial: unknown key, expected one of: id."},
        BadConfig{"DuplicateKey", "web: {port: 1, port: 2}\n",
                  "fathom.yaml: web.port: duplicate key."},
        // Wrong types.
        BadConfig{"SectionNotAMap", "web: 8080\n",
                  "fathom.yaml: web: expected a section (a map of keys: port, bind, max_clients, "
                  "status_rate_hz, thumbnail_rate_hz), got \"8080\"."},
        BadConfig{"NumberNotANumber", "web: {port: http}\n",
                  "fathom.yaml: web.port: expected a whole number in [0, 65535], got \"http\"."},
        BadConfig{"FractionForInt", "tracking: {features: 10.5}\n",
                  "fathom.yaml: tracking.features: expected a whole number in [100, 20000], got "
                  "\"10.5\"."},
        BadConfig{"ListForNumber", "survey: {overlap: [1]}\n",
                  "fathom.yaml: survey.overlap: expected a number in [0, 0.95], got a list."},
        BadConfig{"NotABool", "gpio: {enabled: sometimes}\n",
                  "fathom.yaml: gpio.enabled: expected true or false, got \"sometimes\"."},
        BadConfig{"EmptyRequiredString", "device: {name: \"\"}\n",
                  "fathom.yaml: device.name: expected a non-empty string, got \"\"."},
        BadConfig{"NameEscapesSurveys", "device: {name: \"../../etc\"}\n",
                  "fathom.yaml: device.name: expected 1 to 64 of [A-Za-z0-9._-], not starting "
                  "with '.' or '-', got \"../../etc\"."},
        BadConfig{"NameWithSlash", "device: {name: \"rig/7\"}\n",
                  "fathom.yaml: device.name: expected 1 to 64 of [A-Za-z0-9._-], not starting "
                  "with '.' or '-', got \"rig/7\"."},
        BadConfig{"MapForString", "device: {data_dir: {a: 1}}\n",
                  "fathom.yaml: device.data_dir: expected a non-empty string, got a map."},
        BadConfig{"UnknownBackend", "cameras: {backend: gige}\n",
                  "fathom.yaml: cameras.backend: expected aravis, libcamera, v4l2 or replay, got "
                  "\"gige\"."},
        BadConfig{"UnknownPixelFormat", "cameras: {pixel_format: YUV422}\n",
                  "fathom.yaml: cameras.pixel_format: expected Mono8, BayerRG8, BayerGR8, "
                  "BayerGB8, BayerBG8, RGB8 or BGR8, got \"YUV422\"."},
        BadConfig{"UnknownCaptureMode", "survey: {capture_mode: always}\n",
                  "fathom.yaml: survey.capture_mode: expected overlap, new_points, targets or "
                  "timed, got \"always\"."},
        // Out of range.
        BadConfig{"NegativeGsd", "survey: {gsd_min_mm: -1}\n",
                  "fathom.yaml: survey.gsd_min_mm: expected a number in [0.01, 1000], got "
                  "\"-1\"."},
        BadConfig{"RateTooHigh", "cameras: {rate_hz: 500}\n",
                  "fathom.yaml: cameras.rate_hz: expected a number in [0, 200], got \"500\"."},
        BadConfig{"NotANumberValue", "cameras: {gain_db: .nan}\n",
                  "fathom.yaml: cameras.gain_db: expected a number in [0, 48], got \".nan\"."},
        BadConfig{"LineTooHigh", "gpio: {led_line: 600}\n",
                  "fathom.yaml: gpio.led_line: expected a whole number in [0, 511], got "
                  "\"600\"."},
        BadConfig{"RealtimePriorityTooHigh", "realtime: {capture_priority: 100}\n",
                  "fathom.yaml: realtime.capture_priority: expected a whole number in [0, 99], "
                  "got \"100\"."},
        BadConfig{"RealtimeCpuBelowAny", "realtime: {tracking_cpu: -2}\n",
                  "fathom.yaml: realtime.tracking_cpu: expected a whole number in [-1, 1023], "
                  "got \"-2\"."},
        // Relations.
        BadConfig{"GsdRangeInverted", "survey: {gsd_min_mm: 3, gsd_max_mm: 2}\n",
                  "fathom.yaml: survey.gsd_min_mm: expected less than survey.gsd_max_mm (2), got "
                  "3."},
        BadConfig{"SameCamera", "cameras: {left: {id: X}, right: {id: X}}\n",
                  "fathom.yaml: cameras.right.id: the same camera as cameras.left.id (\"X\"), "
                  "expected two different cameras."},
        BadConfig{"ReplayWithoutPath", "cameras: {backend: replay}\n",
                  "fathom.yaml: cameras.replay.path: missing, expected a dataset folder for the "
                  "replay backend."},
        BadConfig{"OffsetWithoutWidth", "cameras: {offset_x: 16}\n",
                  "fathom.yaml: cameras.offset_x: expected 0 when cameras.width is 0 (full "
                  "sensor width)."},
        BadConfig{"TinyPacket", "cameras: {packet_size: 100}\n",
                  "fathom.yaml: cameras.packet_size: expected 0 (negotiate) or a packet size in "
                  "[576, 9216] bytes, got 100."},
        BadConfig{"ExposureLongerThanFrame", "cameras: {rate_hz: 20, exposure_us: 60000}\n",
                  "fathom.yaml: cameras.exposure_us: 60000 us does not fit in the frame period "
                  "of cameras.rate_hz 20 Hz, expected less than 50000 us."},
        BadConfig{"SharedGpioLine", "gpio: {pause_line: 17}\n",
                  "fathom.yaml: gpio.pause_line: line 17 is already gpio.start_stop_line, "
                  "expected a different line for each button and the LED."},
        BadConfig{"FakeGpioWithoutFolder", "gpio: {enabled: true, backend: fake}\n",
                  "fathom.yaml: gpio.fake_dir: expected the folder of the fake lines' files "
                  "with gpio.backend fake."},
        BadConfig{"UnknownGpioBackend", "gpio: {backend: sysfs}\n",
                  "fathom.yaml: gpio.backend: expected gpiod or fake, got \"sysfs\"."},
        BadConfig{"LongPressShorterThanDebounce", "gpio: {debounce_ms: 500, long_press_ms: 400}\n",
                  "fathom.yaml: gpio.long_press_ms: expected more than gpio.debounce_ms (500 "
                  "ms), got 400 ms."},
        BadConfig{"TrackingWiderThanCamera", "cameras: {width: 640}\ntracking: {width: 800}\n",
                  "fathom.yaml: tracking.width: expected at most cameras.width (640), got 800."},
        BadConfig{"TrackingTooNarrow", "tracking: {width: 100}\n",
                  "fathom.yaml: tracking.width: expected 0 (full resolution) or at least 160 "
                  "pixels, got 100."},
        BadConfig{"TargetsWithoutFile", "survey: {capture_mode: targets}\n",
                  "fathom.yaml: survey.targets_file: missing, expected a targets file when "
                  "survey.capture_mode is targets."},
        BadConfig{"TimedFasterThanCameras", "survey: {capture_mode: timed, timed_rate_hz: 30}\n",
                  "fathom.yaml: survey.timed_rate_hz: expected at most cameras.rate_hz (15 Hz), "
                  "got 30 Hz."},
        BadConfig{"BadBind", "web: {bind: localhost}\n",
                  "fathom.yaml: web.bind: expected an IPv4 or IPv6 address such as 0.0.0.0 or "
                  "127.0.0.1, got \"localhost\"."},
        // Not a configuration at all.
        BadConfig{"TopLevelList", "- a\n- b\n",
                  "fathom.yaml: expected a YAML map of sections (device, cameras, gpio, "
                  "tracking, survey, web) at the top level."}),
    [](const testing::TestParamInfo<BadConfig>& info) { return std::string(info.param.name); });

TEST(Config, SyntaxErrorNamesTheLine) {
  FathomConfig c;
  std::string error;
  EXPECT_FALSE(ParseConfig("web:\n  port: 1\n  bind: [\n", "fathom.yaml", "", &c, &error));
  EXPECT_EQ(error.rfind("fathom.yaml: line ", 0), 0u) << error;
  EXPECT_NE(error.find("not valid YAML"), std::string::npos) << error;
}

}  // namespace
}  // namespace fathom
