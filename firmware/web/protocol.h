// The viewer protocol (docs/protocol.md): status JSON, binary frame layout, client commands.
#pragma once

#include "slam/base/rigid3.h"

#include <nlohmann/json.hpp>

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace fathom::web {

// Bumped on any incompatible change of a message; the viewer refuses other versions.
inline constexpr int kProtocolVersion = 1;

// Every binary WebSocket frame starts with this 16-byte little-endian header:
//   u8 kind, u8 version, u16 flags, u32 count, then 8 kind-specific bytes.
inline constexpr std::size_t kBinaryHeaderBytes = 16;
enum class BinaryKind : uint8_t {
  kThumbnail = 1,   // count = JPEG bytes; extra = f64 capture time (s); then the JPEG.
  kMapPoints = 2,   // count = records; extra = u32 points on the server, u32 0.
  kKeyframes = 3,   // count = records; extra = u32 keyframes on the server, u32 0.
  kSavedPoses = 4,  // count = records; extra = u32 saved pairs on the server, u32 0.
};
// Clear everything of this kind before applying the records (start of a snapshot).
inline constexpr uint16_t kFlagReset = 1u << 0;
// After this frame the client holds everything of this kind the server held when it was sent.
inline constexpr uint16_t kFlagInSync = 1u << 1;

// Record sizes in bytes (see docs/protocol.md for the field layout).
inline constexpr std::size_t kMapPointRecordBytes = 20;
inline constexpr std::size_t kKeyframeRecordBytes = 36;
inline constexpr std::size_t kSavedPoseRecordBytes = 48;
// A map point record whose class byte is this value deletes the point.
inline constexpr uint8_t kRemovedClass = 0xFF;

enum class GsdClass : uint8_t { kUnknown = 0, kTooClose = 1, kInRange = 2, kTooFar = 3 };
enum class SpeedClass : uint8_t { kUnknown = 0, kOk = 1, kMarginal = 2, kTooFast = 3 };
const char* GsdClassName(GsdClass c);      // "unknown", "too_close", "in_range", "too_far"
const char* SpeedClassName(SpeedClass c);  // "unknown", "ok", "marginal", "too_fast"

// One map point as the viewer draws it.
struct MapPointUpdate {
  uint32_t id = 0;
  std::array<float, 3> xyz{};  // world frame, metres
  GsdClass gsd_class = GsdClass::kUnknown;
  float gsd_m = 0;  // GSD when the point was best seen (sent in 0.1 mm steps, 0 = unknown)
  SpeedClass speed_class = SpeedClass::kUnknown;  // speed class at capture
  uint16_t multiplicity = 0;                      // observations (sent clamped to 255)
};

struct KeyframeUpdate {
  uint32_t id = 0;
  Rigid3d world_from_cam;
};

// What changed in the map since the last diff; the server merges diffs per client.
struct MapDiff {
  std::vector<MapPointUpdate> points;
  std::vector<uint32_t> removed_points;
  std::vector<KeyframeUpdate> keyframes;
  std::vector<uint32_t> removed_keyframes;
};

// The pose of one saved stereo pair (drawn as a small frustum).
struct SavedPose {
  uint32_t id = 0;
  double t_s = 0;
  Rigid3d world_from_cam;
  float gsd_m = 0;
};

// Fills the 16-byte header at out[0..16).
void WriteBinaryHeader(BinaryKind kind, uint16_t flags, uint32_t count, uint64_t extra,
                       uint8_t* out);
// Appends one record of each kind to `out` (little-endian).
void AppendMapPointRecord(const MapPointUpdate& p, std::vector<uint8_t>* out);
void AppendRemovedMapPointRecord(uint32_t id, std::vector<uint8_t>* out);
void AppendKeyframeRecord(uint32_t id, const Rigid3d* world_from_cam, std::vector<uint8_t>* out);
void AppendSavedPoseRecord(const SavedPose& pose, std::vector<uint8_t>* out);

// A decoded binary header (tests and tools; the viewer decodes in JavaScript).
struct BinaryHeader {
  BinaryKind kind;
  int version;
  uint16_t flags;
  uint32_t count;
  uint64_t extra;
};
bool ParseBinaryHeader(std::span<const uint8_t> frame, BinaryHeader* header, std::string* error);

// The commands a viewer may send; all but kHello and kPing need the control role.
enum class CommandKind {
  kStart,
  kStop,
  kPause,
  kResume,
  kMark,
  kSetGsdRange,
  kSetOverlap,
  kSetCaptureMode,
  kSetExposureMode,
  kLoadMap,
  kSaveMap,
};
const char* CommandName(CommandKind kind);

struct Command {
  CommandKind kind = CommandKind::kStart;
  int64_t id = 0;  // echoed in the reply
  // kSetGsdRange
  double gsd_min_m = 0, gsd_max_m = 0;
  // kSetOverlap, fraction in [0.3, 0.95]
  double overlap = 0;
  // kSetCaptureMode ("smart", "timed", "manual"); kSetExposureMode ("auto", "manual")
  std::string mode;
  // kSetExposureMode with mode "manual"
  std::optional<double> exposure_us, gain_db;
  // kMark: a label; kLoadMap / kSaveMap: a map name ([A-Za-z0-9._-], 1..64 characters)
  std::string text;
};

struct ClientMessage {
  enum class Type { kHello, kPing, kCommand } type = Type::kPing;
  int64_t id = 0;
  // kHello
  std::string token;
  std::optional<int64_t> client_time_ms;  // the phone's clock, Unix ms
  // kPing
  double t_ms = 0;
  // kCommand
  Command command;
};

// Parses one text frame from a viewer. Never throws; on failure `error` is one sentence
// naming the field and what was expected, and `id` (if it could be read) is in out->id.
bool ParseClientMessage(std::string_view text, ClientMessage* out, std::string* error);

// What a command handler answers; sent back as a "reply" (ok) or "error" (not ok) message.
struct CommandReply {
  bool ok = true;
  std::string message;
  nlohmann::json data;  // optional extra fields (e.g. the new survey's name)
  // The error's code when !ok: "failed" (the command was refused or did not succeed) or "busy"
  // (the daemon's command queue is full: nothing was done, send it again).
  std::string error_code = "failed";
};
std::string ReplyJson(int64_t id, CommandKind kind, const CommandReply& reply);
// An error message: code is one of "bad_request", "unauthorized", "rate_limited", "busy".
std::string ErrorJson(int64_t id, std::string_view code, std::string_view message);

// Everything the daemon reports at ≥ 5 Hz; StatusJson() gives the documented JSON.
struct Status {
  std::string state = "idle";  // idle, surveying, paused, stopped, lost, relocalising
  std::string survey;          // current survey folder name, empty when none
  double t_s = 0;              // device time of the frame this status describes
  double t_trigger_ms = 0;     // Unix ms of that frame's trigger (0 = unknown)
  bool pose_valid = false;
  Rigid3d world_from_cam;
  double gsd_m = 0;
  GsdClass gsd_class = GsdClass::kUnknown;
  double target_gsd_min_m = 0, target_gsd_max_m = 0;
  double distance_m = 0;
  double speed_mps = 0;
  double v_max_mps = 0;
  SpeedClass speed_class = SpeedClass::kUnknown;
  double blur_px = 0;             // predicted motion blur (translation + rotation), pixels
  double angular_rate_radps = 0;  // rotation rate from the last two poses
  double exposure_us = 0;
  double gain_db = 0;
  std::string exposure_mode = "auto";
  std::string capture_mode = "smart";
  double overlap = 0;
  double confidence = 0;  // tracking confidence in [0, 1]
  int tracked_points = 0;
  int pairs_saved = 0;    // kept for the survey (queued for the writer)
  int pairs_durable = 0;  // of those, on the card: images fsynced and listed in images.csv
  int loops_closed = 0;   // loops the global map accepted and applied (tracking.loop_closing)
  int targets_left = 0;
  double storage_free_bytes = 0;
  double storage_left_s = 0;  // at the current saving rate
  double temperature_c = 0;
  bool throttled = false;
  double fps = 0;
  std::vector<std::pair<std::string, double>> stage_ms;  // per-stage timings
  std::vector<std::pair<std::string, uint64_t>> drops;   // per-queue drop counters
  bool clock_synced = true;
  // The open survey's writer stopped saving (disk full, a write error): nothing more reaches
  // the survey folder until a new survey is started. `saving_warning` says why.
  bool saving_stopped = false;
  std::string saving_warning;
};
nlohmann::json StatusJson(const Status& status);

// Unix time in milliseconds (system clock), with sub-millisecond resolution.
double UnixMs();

}  // namespace fathom::web
