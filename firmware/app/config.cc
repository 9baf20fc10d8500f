// FathomConfig: the settings in fathom.yaml (device, cameras, gpio, tracking, survey, web).
#include "firmware/app/config.h"

#include <arpa/inet.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <utility>

namespace fathom {
namespace {

std::string FormatNumber(double value) {
  char buffer[32];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, result.ptr);
}

std::string Quote(const std::string& text) {
  std::string out = "\"";
  for (char c : text) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

std::string Describe(const YAML::Node& node) {
  if (!node.IsDefined() || node.IsNull()) return "nothing";
  if (node.IsSequence()) return "a list";
  if (node.IsMap()) return "a map";
  return "\"" + node.Scalar() + "\"";
}

bool SetError(std::string* error, std::string message) {
  if (error != nullptr) *error = std::move(message);
  return false;
}

// One key of fathom.yaml: its path, what it accepts, and how to read and print it.
struct Key {
  std::string path;
  std::string expected;                          // "a number in [0.01, 1000]"
  std::function<bool(const YAML::Node&)> parse;  // false when the value is not `expected`
  std::function<std::string()> print;            // the value as YAML
};

Key IntKey(std::string path, int* value, int lo, int hi) {
  return {std::move(path),
          "a whole number in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]",
          [=](const YAML::Node& node) {
            int v = 0;
            if (!node.IsScalar() || !YAML::convert<int>::decode(node, v) || v < lo || v > hi) {
              return false;
            }
            *value = v;
            return true;
          },
          [=] { return std::to_string(*value); }};
}

Key DoubleKey(std::string path, double* value, double lo, double hi) {
  return {std::move(path), "a number in [" + FormatNumber(lo) + ", " + FormatNumber(hi) + "]",
          [=](const YAML::Node& node) {
            double v = 0.0;
            if (!node.IsScalar() || !YAML::convert<double>::decode(node, v) || !(v >= lo) ||
                !(v <= hi)) {
              return false;
            }
            *value = v;
            return true;
          },
          [=] { return FormatNumber(*value); }};
}

Key BoolKey(std::string path, bool* value) {
  return {std::move(path), "true or false",
          [=](const YAML::Node& node) {
            bool v = false;
            if (!node.IsScalar() || !YAML::convert<bool>::decode(node, v)) return false;
            *value = v;
            return true;
          },
          [=] { return std::string(*value ? "true" : "false"); }};
}

// A string; `key:` with no value is the empty string.
Key StringKey(std::string path, std::string* value, bool allow_empty) {
  return {std::move(path), allow_empty ? "a string" : "a non-empty string",
          [=](const YAML::Node& node) {
            if (node.IsNull() && allow_empty) {
              value->clear();
              return true;
            }
            if (!node.IsScalar() || (!allow_empty && node.Scalar().empty())) return false;
            *value = node.Scalar();
            return true;
          },
          [=] { return Quote(*value); }};
}

template <typename T>
Key ChoiceKey(std::string path, T* value, std::vector<std::pair<std::string, T>> choices) {
  std::string expected;
  for (size_t i = 0; i < choices.size(); ++i) {
    expected += (i == 0 ? "" : i + 1 == choices.size() ? " or " : ", ") + choices[i].first;
  }
  return {std::move(path), expected,
          [=](const YAML::Node& node) {
            if (!node.IsScalar()) return false;
            for (const auto& [name, v] : choices) {
              if (node.Scalar() == name) {
                *value = v;
                return true;
              }
            }
            return false;
          },
          [=] {
            for (const auto& [name, v] : choices) {
              if (*value == v) return name;
            }
            return std::string("?");
          }};
}

// The schema of fathom.yaml, bound to the fields of `c`, in file order.
std::vector<Key> Schema(FathomConfig* c) {
  std::vector<std::pair<std::string, PixelFormat>> formats;
  for (PixelFormat f :
       {PixelFormat::kMono8, PixelFormat::kBayerRG8, PixelFormat::kBayerGR8, PixelFormat::kBayerGB8,
        PixelFormat::kBayerBG8, PixelFormat::kRgb8, PixelFormat::kBgr8}) {
    formats.emplace_back(std::string(PixelFormatName(f)), f);
  }
  std::vector<std::pair<std::string, std::string>> backends;
  for (const char* b : {"aravis", "libcamera", "v4l2", "replay"}) backends.emplace_back(b, b);
  std::vector<std::pair<std::string, std::string>> gpio_backends;
  for (const char* b : {"gpiod", "fake"}) gpio_backends.emplace_back(b, b);
  std::vector<std::pair<std::string, CaptureMode>> capture_modes;
  for (CaptureMode m : {CaptureMode::kOverlap, CaptureMode::kNewPoints, CaptureMode::kTargets,
                        CaptureMode::kTimed}) {
    capture_modes.emplace_back(std::string(CaptureModeName(m)), m);
  }
  std::vector<std::pair<std::string, ExposureMode>> exposure_modes;
  for (ExposureMode m : {ExposureMode::kAuto, ExposureMode::kManual, ExposureMode::kFixed}) {
    exposure_modes.emplace_back(std::string(ExposureModeName(m)), m);
  }
  constexpr int kMaxSize = 16384;
  return {
      StringKey("device.name", &c->device.name, false),
      StringKey("device.data_dir", &c->device.data_dir, false),
      StringKey("device.token_file", &c->device.token_file, true),

      ChoiceKey("cameras.backend", &c->cameras.backend, backends),
      StringKey("cameras.left.id", &c->cameras.left_id, true),
      StringKey("cameras.right.id", &c->cameras.right_id, true),
      ChoiceKey("cameras.pixel_format", &c->cameras.pixel_format, formats),
      IntKey("cameras.width", &c->cameras.width, 0, kMaxSize),
      IntKey("cameras.height", &c->cameras.height, 0, kMaxSize),
      IntKey("cameras.offset_x", &c->cameras.offset_x, 0, kMaxSize),
      IntKey("cameras.offset_y", &c->cameras.offset_y, 0, kMaxSize),
      DoubleKey("cameras.rate_hz", &c->cameras.rate_hz, 0.0, 200.0),
      DoubleKey("cameras.exposure_us", &c->cameras.exposure_us, 1.0, 1e6),
      DoubleKey("cameras.gain_db", &c->cameras.gain_db, 0.0, 48.0),
      IntKey("cameras.packet_size", &c->cameras.packet_size, 0, 9216),
      IntKey("cameras.timeout_ms", &c->cameras.timeout_ms, 10, 60000),
      StringKey("cameras.calibration", &c->cameras.calibration, true),
      StringKey("cameras.replay.path", &c->cameras.replay.path, true),
      BoolKey("cameras.replay.realtime", &c->cameras.replay.realtime),
      BoolKey("cameras.replay.survey_only", &c->cameras.replay.survey_only),

      BoolKey("gpio.enabled", &c->gpio.enabled),
      ChoiceKey("gpio.backend", &c->gpio.backend, gpio_backends),
      StringKey("gpio.fake_dir", &c->gpio.fake_dir, true),
      StringKey("gpio.chip", &c->gpio.chip, false),
      IntKey("gpio.start_stop_line", &c->gpio.start_stop_line, 0, 511),
      IntKey("gpio.pause_line", &c->gpio.pause_line, 0, 511),
      IntKey("gpio.mark_line", &c->gpio.mark_line, 0, 511),
      IntKey("gpio.led_line", &c->gpio.led_line, 0, 511),
      BoolKey("gpio.active_low", &c->gpio.active_low),
      IntKey("gpio.debounce_ms", &c->gpio.debounce_ms, 0, 1000),
      IntKey("gpio.long_press_ms", &c->gpio.long_press_ms, 100, 10000),
      IntKey("gpio.storage_low_min", &c->gpio.storage_low_min, 0, 100000),

      IntKey("tracking.width", &c->tracking.width, 0, kMaxSize),
      IntKey("tracking.features", &c->tracking.features, 100, 20000),
      IntKey("tracking.pyramid_levels", &c->tracking.pyramid_levels, 1, 16),
      DoubleKey("tracking.scale_factor", &c->tracking.scale_factor, 1.05, 2.0),
      DoubleKey("tracking.fisheye_hfov_deg", &c->tracking.fisheye_hfov_deg, 30.0, 150.0),
      BoolKey("tracking.threaded_mapping", &c->tracking.threaded_mapping),
      BoolKey("tracking.loop_closing", &c->tracking.loop_closing),
      DoubleKey("tracking.revisit_defer_s", &c->tracking.revisit_defer_s, 0.0, 120.0),
      BoolKey("tracking.reject_moving_points", &c->tracking.reject_moving_points),
      DoubleKey("tracking.near_point_ratio", &c->tracking.near_point_ratio, 0.0, 0.95),
      IntKey("tracking.replay_mapping_lag_keyframes", &c->tracking.replay_mapping_lag_keyframes, -1,
             8),

      DoubleKey("survey.gsd_min_mm", &c->survey.gsd_min_mm, 0.01, 1000.0),
      DoubleKey("survey.gsd_max_mm", &c->survey.gsd_max_mm, 0.01, 1000.0),
      DoubleKey("survey.overlap", &c->survey.overlap, 0.0, 0.95),
      DoubleKey("survey.blur_tolerance_px", &c->survey.blur_tolerance_px, 0.1, 10.0),
      ChoiceKey("survey.capture_mode", &c->survey.capture_mode, capture_modes),
      DoubleKey("survey.timed_rate_hz", &c->survey.timed_rate_hz, 0.01, 200.0),
      StringKey("survey.targets_file", &c->survey.targets_file, true),
      ChoiceKey("survey.exposure_mode", &c->survey.exposure_mode, exposure_modes),
      DoubleKey("survey.exposure_target", &c->survey.exposure_target, 0.05, 0.95),
      BoolKey("survey.sparse.filter", &c->survey.sparse.filter),
      IntKey("survey.sparse.min_pairs", &c->survey.sparse.min_pairs, 1, 1000),
      DoubleKey("survey.sparse.min_parallax_deg", &c->survey.sparse.min_parallax_deg, 0.0, 90.0),
      DoubleKey("survey.sparse.max_error_px", &c->survey.sparse.max_error_px, 0.05, 100.0),

      IntKey("web.port", &c->web.port, 0, 65535),
      StringKey("web.bind", &c->web.bind, false),
      IntKey("web.max_clients", &c->web.max_clients, 1, 64),
      DoubleKey("web.status_rate_hz", &c->web.status_rate_hz, 0.5, 60.0),
      DoubleKey("web.thumbnail_rate_hz", &c->web.thumbnail_rate_hz, 0.0, 30.0),

      IntKey("realtime.capture_priority", &c->realtime.capture_priority, 0, 99),
      IntKey("realtime.tracking_priority", &c->realtime.tracking_priority, 0, 99),
      IntKey("realtime.capture_cpu", &c->realtime.capture_cpu, -1, 1023),
      IntKey("realtime.tracking_cpu", &c->realtime.tracking_cpu, -1, 1023),
  };
}

bool StartsWith(std::string_view text, std::string_view prefix) {
  return text.substr(0, prefix.size()) == prefix;
}

class Parser {
 public:
  Parser(std::string_view source, std::vector<Key>* keys, std::string* error)
      : source_(source), keys_(keys), error_(error) {}

  bool Fail(std::string_view path, const std::string& message) {
    return SetError(error_, source_ + ": " + std::string(path) + ": " + message + ".");
  }

  // Reads every entry of the map `node` found at `prefix` ("" for the top level).
  bool Walk(const YAML::Node& node, const std::string& prefix) {
    std::set<std::string> seen;
    for (const auto& entry : node) {
      const std::string name = entry.first.Scalar();
      const std::string path = prefix.empty() ? name : prefix + "." + name;
      if (!seen.insert(name).second) return Fail(path, "duplicate key");
      const YAML::Node& value = entry.second;
      if (const Key* key = Find(path)) {
        if (!key->parse(value)) {
          return Fail(path, "expected " + key->expected + ", got " + Describe(value));
        }
      } else if (IsSection(path)) {
        if (value.IsNull()) continue;  // "web:" with nothing under it
        if (!value.IsMap()) {
          return Fail(path, "expected a section (a map of keys: " + Children(path) + "), got " +
                                Describe(value));
        }
        if (!Walk(value, path)) return false;
      } else {
        return Fail(path, "unknown key, expected one of: " + Children(prefix));
      }
    }
    return true;
  }

 private:
  const Key* Find(const std::string& path) const {
    for (const Key& key : *keys_) {
      if (key.path == path) return &key;
    }
    return nullptr;
  }
  bool IsSection(const std::string& path) const {
    for (const Key& key : *keys_) {
      if (StartsWith(key.path, path + ".")) return true;
    }
    return false;
  }
  // The names directly under `prefix`, comma separated.
  std::string Children(const std::string& prefix) const {
    std::vector<std::string> names;
    for (const Key& key : *keys_) {
      if (!prefix.empty() && !StartsWith(key.path, prefix + ".")) continue;
      std::string rest = prefix.empty() ? key.path : key.path.substr(prefix.size() + 1);
      rest = rest.substr(0, rest.find('.'));
      if (names.empty() || names.back() != rest) names.push_back(rest);
    }
    std::string list;
    for (const std::string& n : names) list += (list.empty() ? "" : ", ") + n;
    return list;
  }

  std::string source_;
  std::vector<Key>* keys_;
  std::string* error_;
};

void Resolve(const std::string& base_dir, std::string* path) {
  if (base_dir.empty() || path->empty()) return;
  const std::filesystem::path p(*path);
  if (p.is_absolute()) return;
  *path = (std::filesystem::path(base_dir) / p).lexically_normal().string();
}

}  // namespace

bool ValidateConfig(const FathomConfig& c, std::string_view source_name, std::string* error) {
  const std::string source(source_name);
  auto fail = [&](const std::string& path, const std::string& message) {
    return SetError(error, source + ": " + path + ": " + message + ".");
  };
  // The name starts every survey folder's name: one path segment, nothing a shell or a
  // download link would misread (a '/' would put surveys outside surveys/).
  const std::string& name = c.device.name;
  const bool name_ok = !name.empty() && name.size() <= 64 && name[0] != '.' && name[0] != '-' &&
                       std::all_of(name.begin(), name.end(), [](char ch) {
                         return (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') ||
                                (ch >= '0' && ch <= '9') || ch == '.' || ch == '_' || ch == '-';
                       });
  if (!name_ok) {
    return fail("device.name",
                "expected 1 to 64 of [A-Za-z0-9._-], not starting with '.' or '-', "
                "got \"" +
                    name + "\"");
  }
  const CamerasConfig& cam = c.cameras;
  if (!cam.left_id.empty() && cam.left_id == cam.right_id) {
    return fail("cameras.right.id", "the same camera as cameras.left.id (\"" + cam.left_id +
                                        "\"), expected two different cameras");
  }
  if (cam.backend == "replay" && cam.replay.path.empty()) {
    return fail("cameras.replay.path", "missing, expected a dataset folder for the replay backend");
  }
  if (cam.width == 0 && cam.offset_x != 0) {
    return fail("cameras.offset_x", "expected 0 when cameras.width is 0 (full sensor width)");
  }
  if (cam.height == 0 && cam.offset_y != 0) {
    return fail("cameras.offset_y", "expected 0 when cameras.height is 0 (full sensor height)");
  }
  if (cam.packet_size != 0 && cam.packet_size < 576) {
    return fail("cameras.packet_size",
                "expected 0 (negotiate) or a packet size in [576, 9216] bytes, got " +
                    std::to_string(cam.packet_size));
  }
  if (cam.rate_hz > 0.0 && cam.exposure_us >= 1e6 / cam.rate_hz) {
    return fail("cameras.exposure_us", FormatNumber(cam.exposure_us) +
                                           " us does not fit in the frame period of "
                                           "cameras.rate_hz " +
                                           FormatNumber(cam.rate_hz) + " Hz, expected less than " +
                                           FormatNumber(std::floor(1e6 / cam.rate_hz)) + " us");
  }
  const GpioConfig& g = c.gpio;
  const std::pair<const char*, int> lines[] = {{"gpio.start_stop_line", g.start_stop_line},
                                               {"gpio.pause_line", g.pause_line},
                                               {"gpio.mark_line", g.mark_line},
                                               {"gpio.led_line", g.led_line}};
  for (size_t i = 0; i < 4; ++i) {
    for (size_t j = 0; j < i; ++j) {
      if (lines[i].second == lines[j].second) {
        return fail(lines[i].first, "line " + std::to_string(lines[i].second) + " is already " +
                                        lines[j].first +
                                        ", expected a different line for each button and the LED");
      }
    }
  }
  if (g.enabled && g.backend == "fake" && g.fake_dir.empty()) {
    return fail("gpio.fake_dir",
                "expected the folder of the fake lines' files with gpio.backend "
                "fake");
  }
  if (g.long_press_ms <= g.debounce_ms) {
    return fail("gpio.long_press_ms", "expected more than gpio.debounce_ms (" +
                                          std::to_string(g.debounce_ms) + " ms), got " +
                                          std::to_string(g.long_press_ms) + " ms");
  }
  if (c.tracking.width != 0 && c.tracking.width < 160) {
    return fail("tracking.width", "expected 0 (full resolution) or at least 160 pixels, got " +
                                      std::to_string(c.tracking.width));
  }
  if (c.tracking.width != 0 && cam.width != 0 && c.tracking.width > cam.width) {
    return fail("tracking.width", "expected at most cameras.width (" + std::to_string(cam.width) +
                                      "), got " + std::to_string(c.tracking.width));
  }
  const SurveyConfig& s = c.survey;
  if (s.gsd_min_mm >= s.gsd_max_mm) {
    return fail("survey.gsd_min_mm", "expected less than survey.gsd_max_mm (" +
                                         FormatNumber(s.gsd_max_mm) + "), got " +
                                         FormatNumber(s.gsd_min_mm));
  }
  if (s.capture_mode == CaptureMode::kTargets && s.targets_file.empty()) {
    return fail("survey.targets_file",
                "missing, expected a targets file when survey.capture_mode is targets");
  }
  if (s.capture_mode == CaptureMode::kTimed && cam.rate_hz > 0.0 && s.timed_rate_hz > cam.rate_hz) {
    return fail("survey.timed_rate_hz", "expected at most cameras.rate_hz (" +
                                            FormatNumber(cam.rate_hz) + " Hz), got " +
                                            FormatNumber(s.timed_rate_hz) + " Hz");
  }
  unsigned char address[16];
  if (inet_pton(AF_INET, c.web.bind.c_str(), address) != 1 &&
      inet_pton(AF_INET6, c.web.bind.c_str(), address) != 1) {
    return fail("web.bind",
                "expected an IPv4 or IPv6 address such as 0.0.0.0 or 127.0.0.1, got \"" +
                    c.web.bind + "\"");
  }
  return true;
}

bool ParseConfig(std::string_view text, std::string_view source_name, const std::string& base_dir,
                 FathomConfig* config, std::string* error) {
  const std::string source(source_name);
  FathomConfig out;
  out.source_path = source;
  std::vector<Key> keys = Schema(&out);
  try {
    const YAML::Node root = YAML::Load(std::string(text));
    if (!root.IsNull()) {
      if (!root.IsMap()) {
        return SetError(error, source +
                                   ": expected a YAML map of sections (device, cameras, "
                                   "gpio, tracking, survey, web) at the top level.");
      }
      Parser parser(source, &keys, error);
      if (!parser.Walk(root, "")) return false;
    }
  } catch (const YAML::Exception& e) {
    return SetError(error, source + ": line " + std::to_string(e.mark.line + 1) +
                               ": not valid YAML (" + e.msg + ").");
  }
  Resolve(base_dir, &out.device.data_dir);
  Resolve(base_dir, &out.device.token_file);
  Resolve(base_dir, &out.cameras.calibration);
  Resolve(base_dir, &out.cameras.replay.path);
  Resolve(base_dir, &out.survey.targets_file);
  if (!ValidateConfig(out, source, error)) return false;
  *config = std::move(out);
  return true;
}

bool LoadConfig(const std::string& path, FathomConfig* config, std::string* error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return SetError(error, path + ": cannot open the configuration file for reading.");
  std::ostringstream text;
  text << in.rdbuf();
  const std::string base_dir = std::filesystem::path(path).parent_path().string();
  return ParseConfig(text.str(), path, base_dir.empty() ? "." : base_dir, config, error);
}

std::string ConfigYamlString(const FathomConfig& config) {
  FathomConfig copy = config;
  const std::vector<Key> keys = Schema(&copy);
  std::ostringstream out;
  out << "# fathom.yaml (effective configuration; every key is documented in docs/formats.md)\n";
  std::vector<std::string> open;  // the sections currently open, outermost first
  for (const Key& key : keys) {
    std::vector<std::string> parts;
    std::stringstream split(key.path);
    for (std::string part; std::getline(split, part, '.');) parts.push_back(part);
    size_t common = 0;
    while (common < open.size() && common + 1 < parts.size() && open[common] == parts[common]) {
      ++common;
    }
    open.resize(common);
    for (size_t i = common; i + 1 < parts.size(); ++i) {
      out << std::string(2 * i, ' ') << parts[i] << ":\n";
      open.push_back(parts[i]);
    }
    out << std::string(2 * (parts.size() - 1), ' ') << parts.back() << ": " << key.print() << "\n";
  }
  return out.str();
}

std::vector<std::string> ConfigKeyPaths() {
  FathomConfig dummy;
  std::vector<std::string> paths;
  for (const Key& key : Schema(&dummy)) paths.push_back(key.path);
  return paths;
}

std::string ControlTokenFile(const FathomConfig& config) {
  if (!config.device.token_file.empty()) return config.device.token_file;
  return (std::filesystem::path(config.device.data_dir) / "control_token").string();
}

StereoSourceOptions ToStereoSourceOptions(const CamerasConfig& c) {
  StereoSourceOptions o;
  o.backend = c.backend;
  o.left_id = c.left_id;
  o.right_id = c.right_id;
  o.pixel_format = c.pixel_format;
  o.width = c.width;
  o.height = c.height;
  o.offset_x = c.offset_x;
  o.offset_y = c.offset_y;
  o.rate_hz = c.rate_hz;
  o.exposure_us = c.exposure_us;
  o.gain_db = c.gain_db;
  o.packet_size = c.packet_size;
  o.timeout_ms = c.timeout_ms;
  o.replay_path = c.replay.path;
  o.replay_realtime = c.replay.realtime;
  return o;
}

}  // namespace fathom
