// The viewer protocol: binary record encoding, command parsing, status JSON.
#include "firmware/web/protocol.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>

namespace fathom::web {
namespace {

void PutU16(uint16_t v, uint8_t* p) {
  p[0] = static_cast<uint8_t>(v);
  p[1] = static_cast<uint8_t>(v >> 8);
}
void PutU32(uint32_t v, uint8_t* p) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
void PutU64(uint64_t v, uint8_t* p) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
void AppendU32(uint32_t v, std::vector<uint8_t>* out) {
  uint8_t b[4];
  PutU32(v, b);
  out->insert(out->end(), b, b + 4);
}
void AppendF32(float v, std::vector<uint8_t>* out) {
  uint32_t bits;
  std::memcpy(&bits, &v, 4);
  AppendU32(bits, out);
}
void AppendF64(double v, std::vector<uint8_t>* out) {
  uint64_t bits;
  std::memcpy(&bits, &v, 8);
  uint8_t b[8];
  PutU64(bits, b);
  out->insert(out->end(), b, b + 8);
}
void AppendPose(const Rigid3d& world_from_cam, std::vector<uint8_t>* out) {
  for (double v : world_from_cam.ToTum()) AppendF32(static_cast<float>(v), out);
}

uint8_t GsdCode(float gsd_m) {
  if (!(gsd_m > 0)) return 0;
  const float code = std::round(gsd_m * 1e4f);  // 0.1 mm steps
  return static_cast<uint8_t>(std::clamp(code, 1.0f, 255.0f));
}

// A map name as a file name: letters, digits, '.', '_', '-', not starting with '.'.
bool ValidName(const std::string& s) {
  if (s.empty() || s.size() > 64 || s[0] == '.') return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
           c == '_' || c == '-';
  });
}

bool GetNumber(const nlohmann::json& obj, const char* key, double* v, std::string* error,
               const char* what) {
  auto it = obj.find(key);
  if (it == obj.end() || !it->is_number()) {
    *error = std::string("field \"") + key + "\" must be a number (" + what + ")";
    return false;
  }
  *v = it->get<double>();
  if (!std::isfinite(*v)) {
    *error = std::string("field \"") + key + "\" must be finite";
    return false;
  }
  return true;
}

bool GetString(const nlohmann::json& obj, const char* key, std::string* v, std::string* error,
               const char* what) {
  auto it = obj.find(key);
  if (it == obj.end() || !it->is_string()) {
    *error = std::string("field \"") + key + "\" must be a string (" + what + ")";
    return false;
  }
  *v = it->get<std::string>();
  return true;
}

struct CommandSpec {
  const char* name;
  CommandKind kind;
};
constexpr CommandSpec kCommands[] = {
    {"start", CommandKind::kStart},
    {"stop", CommandKind::kStop},
    {"pause", CommandKind::kPause},
    {"resume", CommandKind::kResume},
    {"mark", CommandKind::kMark},
    {"set_gsd_range", CommandKind::kSetGsdRange},
    {"set_overlap", CommandKind::kSetOverlap},
    {"set_capture_mode", CommandKind::kSetCaptureMode},
    {"set_exposure_mode", CommandKind::kSetExposureMode},
    {"load_map", CommandKind::kLoadMap},
    {"save_map", CommandKind::kSaveMap},
};

bool ParseCommand(const nlohmann::json& msg, Command* cmd, std::string* error) {
  std::string name;
  if (!GetString(msg, "cmd", &name, error, "a command name")) return false;
  const CommandSpec* spec = nullptr;
  for (const auto& s : kCommands) {
    if (name == s.name) spec = &s;
  }
  if (spec == nullptr) {
    *error = "field \"cmd\" names no known command (\"" + name.substr(0, 32) + "\")";
    return false;
  }
  cmd->kind = spec->kind;
  static const nlohmann::json kEmpty = nlohmann::json::object();
  const nlohmann::json* args = &kEmpty;
  if (auto it = msg.find("args"); it != msg.end()) {
    if (!it->is_object()) {
      *error = "field \"args\" must be an object";
      return false;
    }
    args = &*it;
  }
  switch (cmd->kind) {
    case CommandKind::kStart:
    case CommandKind::kStop:
    case CommandKind::kPause:
    case CommandKind::kResume:
      return true;
    case CommandKind::kMark:
      if (auto it = args->find("label"); it != args->end()) {
        if (!it->is_string() || it->get_ref<const std::string&>().size() > 200) {
          *error = "field \"args.label\" must be a string of at most 200 bytes";
          return false;
        }
        cmd->text = it->get<std::string>();
      }
      return true;
    case CommandKind::kSetGsdRange: {
      double min_mm, max_mm;
      if (!GetNumber(*args, "min_mm", &min_mm, error, "target GSD minimum in mm") ||
          !GetNumber(*args, "max_mm", &max_mm, error, "target GSD maximum in mm")) {
        return false;
      }
      if (!(min_mm > 0 && min_mm < max_mm && max_mm <= 100)) {
        *error =
            "fields \"args.min_mm\" and \"args.max_mm\" must satisfy 0 < min_mm < max_mm <= 100";
        return false;
      }
      cmd->gsd_min_m = min_mm * 1e-3;
      cmd->gsd_max_m = max_mm * 1e-3;
      return true;
    }
    case CommandKind::kSetOverlap:
      if (!GetNumber(*args, "overlap", &cmd->overlap, error, "a fraction")) return false;
      if (!(cmd->overlap >= 0.3 && cmd->overlap <= 0.95)) {
        *error = "field \"args.overlap\" must be a fraction in [0.3, 0.95]";
        return false;
      }
      return true;
    case CommandKind::kSetCaptureMode:
      if (!GetString(*args, "mode", &cmd->mode, error, "smart, timed or manual")) return false;
      if (cmd->mode != "smart" && cmd->mode != "timed" && cmd->mode != "manual") {
        *error = "field \"args.mode\" must be \"smart\", \"timed\" or \"manual\"";
        return false;
      }
      return true;
    case CommandKind::kSetExposureMode: {
      if (!GetString(*args, "mode", &cmd->mode, error, "auto or manual")) return false;
      if (cmd->mode != "auto" && cmd->mode != "manual") {
        *error = "field \"args.mode\" must be \"auto\" or \"manual\"";
        return false;
      }
      if (cmd->mode == "manual") {
        double exposure_us, gain_db;
        if (!GetNumber(*args, "exposure_us", &exposure_us, error, "exposure in µs") ||
            !GetNumber(*args, "gain_db", &gain_db, error, "gain in dB")) {
          return false;
        }
        if (!(exposure_us >= 1 && exposure_us <= 1e6 && gain_db >= 0 && gain_db <= 48)) {
          *error =
              "fields \"args.exposure_us\" in [1, 1e6] and \"args.gain_db\" in [0, 48] expected";
          return false;
        }
        cmd->exposure_us = exposure_us;
        cmd->gain_db = gain_db;
      }
      return true;
    }
    case CommandKind::kLoadMap:
    case CommandKind::kSaveMap:
      if (!GetString(*args, "name", &cmd->text, error, "a map name")) return false;
      if (!ValidName(cmd->text)) {
        *error = "field \"args.name\" must be 1-64 of [A-Za-z0-9._-], not starting with '.'";
        return false;
      }
      return true;
  }
  *error = "unhandled command";
  return false;
}

nlohmann::json PoseJson(const Rigid3d& pose) {
  nlohmann::json a = nlohmann::json::array();
  for (double v : pose.ToTum()) a.push_back(v);
  return a;
}

}  // namespace

const char* GsdClassName(GsdClass c) {
  switch (c) {
    case GsdClass::kTooClose:
      return "too_close";
    case GsdClass::kInRange:
      return "in_range";
    case GsdClass::kTooFar:
      return "too_far";
    default:
      return "unknown";
  }
}

const char* SpeedClassName(SpeedClass c) {
  switch (c) {
    case SpeedClass::kOk:
      return "ok";
    case SpeedClass::kMarginal:
      return "marginal";
    case SpeedClass::kTooFast:
      return "too_fast";
    default:
      return "unknown";
  }
}

const char* CommandName(CommandKind kind) {
  for (const auto& s : kCommands) {
    if (s.kind == kind) return s.name;
  }
  return "?";
}

void WriteBinaryHeader(BinaryKind kind, uint16_t flags, uint32_t count, uint64_t extra,
                       uint8_t* out) {
  out[0] = static_cast<uint8_t>(kind);
  out[1] = static_cast<uint8_t>(kProtocolVersion);
  PutU16(flags, out + 2);
  PutU32(count, out + 4);
  PutU64(extra, out + 8);
}

void AppendMapPointRecord(const MapPointUpdate& p, std::vector<uint8_t>* out) {
  AppendU32(p.id, out);
  for (float v : p.xyz) AppendF32(v, out);
  const uint8_t cls = static_cast<uint8_t>(p.gsd_class) & 0x03;
  out->push_back(cls);
  out->push_back(GsdCode(p.gsd_m));
  out->push_back(static_cast<uint8_t>(p.speed_class) & 0x03);
  out->push_back(static_cast<uint8_t>(std::min<uint16_t>(p.multiplicity, 255)));
}

void AppendRemovedMapPointRecord(uint32_t id, std::vector<uint8_t>* out) {
  AppendU32(id, out);
  for (int i = 0; i < 3; ++i) AppendF32(0.0f, out);
  out->push_back(kRemovedClass);
  out->push_back(0);
  out->push_back(0);
  out->push_back(0);
}

void AppendKeyframeRecord(uint32_t id, const Rigid3d* world_from_cam, std::vector<uint8_t>* out) {
  AppendU32(id, out);
  AppendU32(world_from_cam == nullptr ? 1u : 0u, out);  // bit 0: removed
  if (world_from_cam != nullptr) {
    AppendPose(*world_from_cam, out);
  } else {
    for (int i = 0; i < 7; ++i) AppendF32(0.0f, out);
  }
}

void AppendSavedPoseRecord(const SavedPose& pose, std::vector<uint8_t>* out) {
  AppendU32(pose.id, out);
  AppendU32(0, out);
  AppendF64(pose.t_s, out);
  AppendPose(pose.world_from_cam, out);
  AppendF32(pose.gsd_m, out);
}

bool ParseBinaryHeader(std::span<const uint8_t> frame, BinaryHeader* header, std::string* error) {
  if (frame.size() < kBinaryHeaderBytes) {
    *error = "binary frame shorter than its 16-byte header";
    return false;
  }
  const uint8_t* p = frame.data();
  if (p[0] < 1 || p[0] > 4) {
    *error = "binary frame kind " + std::to_string(p[0]) + " is not 1..4";
    return false;
  }
  header->kind = static_cast<BinaryKind>(p[0]);
  header->version = p[1];
  header->flags = static_cast<uint16_t>(p[2] | (p[3] << 8));
  header->count = 0;
  for (int i = 0; i < 4; ++i) header->count |= static_cast<uint32_t>(p[4 + i]) << (8 * i);
  header->extra = 0;
  for (int i = 0; i < 8; ++i) header->extra |= static_cast<uint64_t>(p[8 + i]) << (8 * i);
  std::size_t record = 0;
  switch (header->kind) {
    case BinaryKind::kThumbnail:
      record = 1;
      break;
    case BinaryKind::kMapPoints:
      record = kMapPointRecordBytes;
      break;
    case BinaryKind::kKeyframes:
      record = kKeyframeRecordBytes;
      break;
    case BinaryKind::kSavedPoses:
      record = kSavedPoseRecordBytes;
      break;
  }
  if (frame.size() != kBinaryHeaderBytes + record * header->count) {
    *error = "binary frame size " + std::to_string(frame.size()) + " does not match its count " +
             std::to_string(header->count);
    return false;
  }
  return true;
}

bool ParseClientMessage(std::string_view text, ClientMessage* out, std::string* error) {
  *out = ClientMessage{};
  nlohmann::json msg = nlohmann::json::parse(text.begin(), text.end(), nullptr, false);
  if (msg.is_discarded()) {
    *error = "message is not valid JSON";
    return false;
  }
  if (!msg.is_object()) {
    *error = "message must be a JSON object";
    return false;
  }
  if (auto it = msg.find("id"); it != msg.end()) {
    if (!it->is_number_integer()) {
      *error = "field \"id\" must be an integer";
      return false;
    }
    out->id = it->get<int64_t>();
  }
  std::string type;
  if (!GetString(msg, "type", &type, error, "hello, ping or cmd")) return false;
  if (type == "hello") {
    out->type = ClientMessage::Type::kHello;
    if (auto it = msg.find("v"); it == msg.end() || !it->is_number_integer()) {
      *error = "field \"v\" (protocol version) must be an integer";
      return false;
    } else if (it->get<int64_t>() != kProtocolVersion) {
      *error = "field \"v\" is " + std::to_string(it->get<int64_t>()) + ", this device speaks " +
               std::to_string(kProtocolVersion);
      return false;
    }
    if (auto it = msg.find("token"); it != msg.end()) {
      if (!it->is_string() || it->get_ref<const std::string&>().size() > 128) {
        *error = "field \"token\" must be a string of at most 128 bytes";
        return false;
      }
      out->token = it->get<std::string>();
    }
    if (auto it = msg.find("client_time_ms"); it != msg.end()) {
      if (!it->is_number() || !std::isfinite(it->get<double>()) || it->get<double>() < 0 ||
          it->get<double>() > 1e15) {
        *error = "field \"client_time_ms\" must be Unix time in milliseconds";
        return false;
      }
      out->client_time_ms = static_cast<int64_t>(it->get<double>());
    }
    return true;
  }
  if (type == "ping") {
    out->type = ClientMessage::Type::kPing;
    if (auto it = msg.find("t_ms"); it != msg.end()) {
      if (!it->is_number() || !std::isfinite(it->get<double>())) {
        *error = "field \"t_ms\" must be a number";
        return false;
      }
      out->t_ms = it->get<double>();
    }
    return true;
  }
  if (type == "cmd") {
    out->type = ClientMessage::Type::kCommand;
    out->command.id = out->id;
    return ParseCommand(msg, &out->command, error);
  }
  *error = "field \"type\" must be \"hello\", \"ping\" or \"cmd\"";
  return false;
}

std::string ReplyJson(int64_t id, CommandKind kind, const CommandReply& reply) {
  if (!reply.ok) return ErrorJson(id, reply.error_code, reply.message);
  nlohmann::json j = {{"type", "reply"}, {"id", id}, {"cmd", CommandName(kind)}, {"ok", true}};
  if (!reply.message.empty()) j["message"] = reply.message;
  if (reply.data.is_object()) {
    for (auto it = reply.data.begin(); it != reply.data.end(); ++it) j[it.key()] = it.value();
  }
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

std::string ErrorJson(int64_t id, std::string_view code, std::string_view message) {
  nlohmann::json j = {{"type", "error"},
                      {"id", id},
                      {"ok", false},
                      {"code", std::string(code)},
                      {"message", std::string(message)}};
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

nlohmann::json StatusJson(const Status& s) {
  nlohmann::json stages = nlohmann::json::object();
  for (const auto& [name, ms] : s.stage_ms) stages[name] = ms;
  nlohmann::json drops = nlohmann::json::object();
  for (const auto& [name, n] : s.drops) drops[name] = n;
  return {
      {"state", s.state},
      {"survey", s.survey},
      {"t_s", s.t_s},
      {"t_trigger_ms", s.t_trigger_ms},
      {"pose", s.pose_valid ? PoseJson(s.world_from_cam) : nlohmann::json(nullptr)},
      {"gsd_mm", s.gsd_m * 1e3},
      {"gsd_class", GsdClassName(s.gsd_class)},
      {"target_gsd_mm", {s.target_gsd_min_m * 1e3, s.target_gsd_max_m * 1e3}},
      {"distance_m", s.distance_m},
      {"speed_mps", s.speed_mps},
      {"v_max_mps", s.v_max_mps},
      {"speed_class", SpeedClassName(s.speed_class)},
      {"blur_px", s.blur_px},
      {"angular_rate_radps", s.angular_rate_radps},
      {"exposure_us", s.exposure_us},
      {"gain_db", s.gain_db},
      {"exposure_mode", s.exposure_mode},
      {"capture_mode", s.capture_mode},
      {"overlap", s.overlap},
      {"confidence", s.confidence},
      {"tracked_points", s.tracked_points},
      {"pairs_saved", s.pairs_saved},
      {"pairs_durable", s.pairs_durable},
      {"loops_closed", s.loops_closed},
      {"targets_left", s.targets_left},
      {"storage_free_bytes", s.storage_free_bytes},
      {"storage_left_s", s.storage_left_s},
      {"temperature_c", s.temperature_c},
      {"throttled", s.throttled},
      {"fps", s.fps},
      {"stage_ms", stages},
      {"drops", drops},
      {"clock_synced", s.clock_synced},
      {"saving_stopped", s.saving_stopped},
      {"saving_warning", s.saving_warning},
  };
}

double UnixMs() {
  using namespace std::chrono;
  return duration<double, std::milli>(system_clock::now().time_since_epoch()).count();
}

}  // namespace fathom::web
