// Tests of the viewer protocol: record layout, command parsing, and a bounded randomised fuzz.
#include "firmware/web/protocol.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

namespace fathom::web {
namespace {

float F32At(const std::vector<uint8_t>& b, std::size_t at) {
  uint32_t bits = 0;
  for (int i = 0; i < 4; ++i) bits |= static_cast<uint32_t>(b[at + i]) << (8 * i);
  float v;
  std::memcpy(&v, &bits, 4);
  return v;
}
uint32_t U32At(const std::vector<uint8_t>& b, std::size_t at) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(b[at + i]) << (8 * i);
  return v;
}

TEST(ProtocolTest, MapPointRecordLayout) {
  MapPointUpdate p;
  p.id = 0xA1B2C3D4;
  p.xyz = {1.5f, -2.25f, 3.0f};
  p.gsd_class = GsdClass::kTooFar;
  p.gsd_m = 0.00123f;
  p.speed_class = SpeedClass::kMarginal;
  p.multiplicity = 300;
  std::vector<uint8_t> b;
  AppendMapPointRecord(p, &b);
  ASSERT_EQ(b.size(), kMapPointRecordBytes);
  EXPECT_EQ(U32At(b, 0), 0xA1B2C3D4u);
  EXPECT_EQ(F32At(b, 4), 1.5f);
  EXPECT_EQ(F32At(b, 8), -2.25f);
  EXPECT_EQ(F32At(b, 12), 3.0f);
  EXPECT_EQ(b[16], 3);    // too far
  EXPECT_EQ(b[17], 12);   // 1.23 mm in 0.1 mm steps
  EXPECT_EQ(b[18], 2);    // marginal
  EXPECT_EQ(b[19], 255);  // clamped multiplicity
  AppendRemovedMapPointRecord(7, &b);
  ASSERT_EQ(b.size(), 2 * kMapPointRecordBytes);
  EXPECT_EQ(U32At(b, 20), 7u);
  EXPECT_EQ(b[36], kRemovedClass);
}

TEST(ProtocolTest, PoseRecordsCarryTumOrder) {
  SavedPose pose;
  pose.id = 9;
  pose.t_s = 12.5;
  pose.world_from_cam =
      Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitY())),
              Eigen::Vector3d(1, 2, 3));
  pose.gsd_m = 0.002f;
  std::vector<uint8_t> b;
  AppendSavedPoseRecord(pose, &b);
  ASSERT_EQ(b.size(), kSavedPoseRecordBytes);
  double t;
  std::memcpy(&t, b.data() + 8, 8);
  EXPECT_EQ(t, 12.5);
  EXPECT_EQ(F32At(b, 16), 1.0f);
  EXPECT_EQ(F32At(b, 20), 2.0f);
  EXPECT_EQ(F32At(b, 24), 3.0f);
  EXPECT_NEAR(F32At(b, 32), std::sin(0.25), 1e-6);  // qy
  EXPECT_NEAR(F32At(b, 40), std::cos(0.25), 1e-6);  // qw
  EXPECT_NEAR(F32At(b, 44), 0.002f, 1e-9);

  std::vector<uint8_t> k;
  AppendKeyframeRecord(4, nullptr, &k);
  ASSERT_EQ(k.size(), kKeyframeRecordBytes);
  EXPECT_EQ(U32At(k, 4), 1u);  // removed
}

TEST(ProtocolTest, HeaderRoundTripAndSizeCheck) {
  std::vector<uint8_t> frame(kBinaryHeaderBytes);
  WriteBinaryHeader(BinaryKind::kMapPoints, kFlagReset | kFlagInSync, 2, 1234, frame.data());
  MapPointUpdate p;
  AppendMapPointRecord(p, &frame);
  AppendMapPointRecord(p, &frame);
  BinaryHeader h;
  std::string error;
  ASSERT_TRUE(ParseBinaryHeader(frame, &h, &error)) << error;
  EXPECT_EQ(h.kind, BinaryKind::kMapPoints);
  EXPECT_EQ(h.version, kProtocolVersion);
  EXPECT_EQ(h.flags, kFlagReset | kFlagInSync);
  EXPECT_EQ(h.count, 2u);
  EXPECT_EQ(h.extra, 1234u);
  frame.pop_back();
  EXPECT_FALSE(ParseBinaryHeader(frame, &h, &error));
  EXPECT_NE(error.find("size"), std::string::npos);
}

TEST(ProtocolTest, ParsesEveryCommand) {
  struct Case {
    const char* text;
    CommandKind kind;
  };
  const Case cases[] = {
      {R"({"type":"cmd","id":1,"cmd":"start"})", CommandKind::kStart},
      {R"({"type":"cmd","id":2,"cmd":"stop"})", CommandKind::kStop},
      {R"({"type":"cmd","id":3,"cmd":"pause"})", CommandKind::kPause},
      {R"({"type":"cmd","id":4,"cmd":"resume"})", CommandKind::kResume},
      {R"({"type":"cmd","id":5,"cmd":"mark","args":{"label":"crack"}})", CommandKind::kMark},
      {R"({"type":"cmd","id":6,"cmd":"set_gsd_range","args":{"min_mm":0.5,"max_mm":1.5}})",
       CommandKind::kSetGsdRange},
      {R"({"type":"cmd","id":7,"cmd":"set_overlap","args":{"overlap":0.8}})",
       CommandKind::kSetOverlap},
      {R"({"type":"cmd","id":8,"cmd":"set_capture_mode","args":{"mode":"timed"}})",
       CommandKind::kSetCaptureMode},
      {R"({"type":"cmd","id":9,"cmd":"set_exposure_mode","args":{"mode":"manual","exposure_us":2000,"gain_db":6}})",
       CommandKind::kSetExposureMode},
      {R"({"type":"cmd","id":10,"cmd":"load_map","args":{"name":"fort-2024"}})",
       CommandKind::kLoadMap},
      {R"({"type":"cmd","id":11,"cmd":"save_map","args":{"name":"fort.v2"}})",
       CommandKind::kSaveMap},
  };
  int64_t id = 1;
  for (const auto& c : cases) {
    ClientMessage m;
    std::string error;
    ASSERT_TRUE(ParseClientMessage(c.text, &m, &error)) << c.text << ": " << error;
    EXPECT_EQ(m.type, ClientMessage::Type::kCommand);
    EXPECT_EQ(m.command.kind, c.kind);
    EXPECT_EQ(m.command.id, id++);
  }
  ClientMessage m;
  std::string error;
  ASSERT_TRUE(ParseClientMessage(
      R"({"type":"cmd","id":6,"cmd":"set_gsd_range","args":{"min_mm":0.5,"max_mm":1.5}})", &m,
      &error));
  EXPECT_DOUBLE_EQ(m.command.gsd_min_m, 0.0005);
  EXPECT_DOUBLE_EQ(m.command.gsd_max_m, 0.0015);
  ASSERT_TRUE(ParseClientMessage(
      R"({"type":"cmd","cmd":"set_exposure_mode","args":{"mode":"manual","exposure_us":2000,"gain_db":6}})",
      &m, &error));
  EXPECT_EQ(m.command.exposure_us.value_or(0), 2000);
  EXPECT_EQ(m.command.gain_db.value_or(0), 6);
}

TEST(ProtocolTest, HelloAndPing) {
  ClientMessage m;
  std::string error;
  ASSERT_TRUE(ParseClientMessage(
      R"({"type":"hello","v":1,"token":"abc","client_time_ms":1700000000000})", &m, &error))
      << error;
  EXPECT_EQ(m.type, ClientMessage::Type::kHello);
  EXPECT_EQ(m.token, "abc");
  EXPECT_EQ(m.client_time_ms.value_or(0), 1700000000000);
  ASSERT_TRUE(ParseClientMessage(R"({"type":"ping","id":3,"t_ms":12.5})", &m, &error));
  EXPECT_EQ(m.type, ClientMessage::Type::kPing);
  EXPECT_EQ(m.t_ms, 12.5);
  EXPECT_FALSE(ParseClientMessage(R"({"type":"hello","v":2})", &m, &error));
  EXPECT_NE(error.find("\"v\""), std::string::npos);
}

TEST(ProtocolTest, RejectsBadInputWithOneSentenceNamingTheField) {
  struct Case {
    const char* text;
    const char* mentions;
  };
  const Case cases[] = {
      {"", "JSON"},
      {"[1,2]", "object"},
      {R"({"id":1})", "\"type\""},
      {R"({"type":"cmd","id":"x","cmd":"start"})", "\"id\""},
      {R"({"type":"cmd","cmd":"launch"})", "\"cmd\""},
      {R"({"type":"cmd","cmd":"start","args":3})", "\"args\""},
      {R"({"type":"cmd","cmd":"set_gsd_range","args":{"min_mm":2,"max_mm":1}})", "min_mm"},
      {R"({"type":"cmd","cmd":"set_gsd_range","args":{"min_mm":"1","max_mm":2}})", "min_mm"},
      {R"({"type":"cmd","cmd":"set_overlap","args":{"overlap":1.5}})", "overlap"},
      {R"({"type":"cmd","cmd":"set_capture_mode","args":{"mode":"fast"}})", "mode"},
      {R"({"type":"cmd","cmd":"set_exposure_mode","args":{"mode":"manual"}})", "exposure_us"},
      {R"({"type":"cmd","cmd":"load_map","args":{"name":"../etc/passwd"}})", "name"},
      {R"({"type":"cmd","cmd":"save_map","args":{"name":".hidden"}})", "name"},
      {R"({"type":"hello","v":1,"token":5})", "token"},
      {R"({"type":"warp"})", "\"type\""},
  };
  for (const auto& c : cases) {
    ClientMessage m;
    std::string error;
    EXPECT_FALSE(ParseClientMessage(c.text, &m, &error)) << c.text;
    EXPECT_NE(error.find(c.mentions), std::string::npos) << c.text << " -> " << error;
    EXPECT_EQ(std::count(error.begin(), error.end(), '\n'), 0);
  }
}

TEST(ProtocolTest, StatusJsonHasTheDocumentedFields) {
  Status s;
  s.state = "surveying";
  s.gsd_m = 0.0011;
  s.gsd_class = GsdClass::kInRange;
  s.pose_valid = true;
  s.stage_ms = {{"track", 12.5}};
  s.drops = {{"capture", 3}};
  const nlohmann::json j = StatusJson(s);
  for (const char* key : {"state",         "pose",
                          "gsd_mm",        "gsd_class",
                          "distance_m",    "speed_mps",
                          "v_max_mps",     "speed_class",
                          "blur_px",       "angular_rate_radps",
                          "exposure_us",   "gain_db",
                          "confidence",    "pairs_saved",
                          "pairs_durable", "loops_closed",
                          "targets_left",  "storage_free_bytes",
                          "temperature_c", "fps",
                          "stage_ms",      "drops"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j["gsd_class"], "in_range");
  EXPECT_NEAR(j["gsd_mm"].get<double>(), 1.1, 1e-9);
  EXPECT_EQ(j["pose"].size(), 7u);
  EXPECT_EQ(j["stage_ms"]["track"], 12.5);
  EXPECT_EQ(j["drops"]["capture"], 3);
}

// A bounded randomised fuzz of the parser: mutated valid messages, random bytes and deep
// nesting must never crash or throw, and every rejection must explain itself.
TEST(ProtocolFuzzTest, ParserSurvivesRandomInput) {
  const std::vector<std::string> seeds = {
      R"({"type":"cmd","id":6,"cmd":"set_gsd_range","args":{"min_mm":0.5,"max_mm":1.5}})",
      R"({"type":"hello","v":1,"token":"0123456789abcdef","client_time_ms":1700000000000})",
      R"({"type":"cmd","id":9,"cmd":"set_exposure_mode","args":{"mode":"manual","exposure_us":2000,"gain_db":6}})",
      R"({"type":"ping","id":3,"t_ms":12.5})",
      R"({"type":"cmd","cmd":"load_map","args":{"name":"fort"}})",
  };
  const std::string alphabet = "{}[]\":,0123456789.eE+-truefalsnl \\u\x01\xff\xc3\xa9";
  std::mt19937 rng(1234);
  int accepted = 0, rejected = 0;
  for (int iter = 0; iter < 20000; ++iter) {
    std::string text;
    const int mode = iter % 4;
    if (mode == 0) {  // random bytes
      const int n = static_cast<int>(rng() % 64);
      for (int i = 0; i < n; ++i) text.push_back(static_cast<char>(rng() & 0xFF));
    } else if (mode == 3 && iter % 400 == 3) {  // deep nesting
      const int depth = 1 + static_cast<int>(rng() % 2000);
      text = R"({"type":"cmd","cmd":"start","args":)" + std::string(depth, '[') +
             std::string(depth, ']') + "}";
    } else {  // mutate a valid message
      text = seeds[rng() % seeds.size()];
      const int edits = 1 + static_cast<int>(rng() % 4);
      for (int e = 0; e < edits && !text.empty(); ++e) {
        const std::size_t at = rng() % text.size();
        switch (rng() % 3) {
          case 0:
            text[at] = alphabet[rng() % alphabet.size()];
            break;
          case 1:
            text.erase(at, 1 + rng() % 3);
            break;
          default:
            text.insert(at, 1, alphabet[rng() % alphabet.size()]);
        }
      }
    }
    ClientMessage m;
    std::string error;
    bool ok = false;
    ASSERT_NO_THROW(ok = ParseClientMessage(text, &m, &error)) << text;
    if (ok) {
      ++accepted;
      if (m.type == ClientMessage::Type::kCommand && m.command.kind == CommandKind::kSetGsdRange) {
        EXPECT_LT(m.command.gsd_min_m, m.command.gsd_max_m);
      }
      if (m.type == ClientMessage::Type::kCommand &&
          (m.command.kind == CommandKind::kLoadMap || m.command.kind == CommandKind::kSaveMap)) {
        EXPECT_EQ(m.command.text.find('/'), std::string::npos);
        EXPECT_NE(m.command.text[0], '.');
      }
    } else {
      ++rejected;
      EXPECT_FALSE(error.empty()) << text;
    }
  }
  EXPECT_GT(accepted, 100);  // the mutations keep some messages valid
  EXPECT_GT(rejected, 1000);
}

}  // namespace
}  // namespace fathom::web
