// The Aravis StereoSource against two Aravis GigE Vision fake cameras over loopback: lossless
// pairs with settings changes, packet loss, a camera killed and restarted, bad configuration,
// cameras found by user id, and frames lent without copying.
#include "drivers/camera/aravis/aravis_source.h"
#include "drivers/camera/aravis/fake_gige_rig.h"
#include "drivers/camera/stereo_source.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

namespace fathom {
namespace {

using std::chrono::milliseconds;

// Pairing by causality rather than by counts or timing: a fake fills the frame of a trigger
// only once that trigger's command reached it, and the source commands left then right,
// trigger after trigger. So the right frame of a pair is never older than the pair's trigger
// time (the midpoint of the two commands), and the left frame never older than the previous
// pair's trigger. A stale frame matched to a new trigger breaks that.
void ExpectPairedByCausality(const StereoFrame& frame, const FakeFrameStamp& left,
                             const FakeFrameStamp& right, int64_t previous_trigger_ns) {
  EXPECT_GE(right.fill_ns, frame.trigger_time_ns)
      << "mis-paired: right frame " << right.count << " was filled before the trigger of pair "
      << frame.sequence;
  EXPECT_GT(left.fill_ns, previous_trigger_ns)
      << "mis-paired: left frame " << left.count
      << " was filled before the previous pair's trigger (pair " << frame.sequence << ")";
}

class AravisCaptureTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    std::string why;
    for (const char* address : {"127.0.0.1", "127.0.0.2"}) {
      if (!FakeGigeRig::EnsureLoopbackAddress(address, &why)) {
        std::fprintf(stderr, "skipped: %s\n", why.c_str());
        std::exit(77);
      }
    }
  }

  void SetUp() override {
    std::string why;
    ASSERT_TRUE(rig_.Start(&why)) << why;
  }

  StereoSourceOptions Options() const {
    StereoSourceOptions o;
    o.left_id = rig_.serial(0);    // by serial
    o.right_id = rig_.address(1);  // by address
    o.pixel_format = PixelFormat::kBayerRG8;
    o.width = 320;
    o.height = 240;
    o.rate_hz = 0.0;  // as fast as the fakes go
    o.exposure_us = 2000.0;
    o.gain_db = 0.0;
    o.timeout_ms = 2000;
    return o;
  }

  // Opens and starts a source on the fakes and takes `n` pairs (each within 2 s); the last one
  // stays in `frame`.
  static void StartAndTakePairs(const StereoSourceOptions& options, int n,
                                std::unique_ptr<StereoSource>* source, StereoFrame* frame) {
    *source = NewAravisStereoSource();
    const CaptureStatus opened = (*source)->Open(options);
    ASSERT_TRUE(opened.ok()) << opened.message;
    ASSERT_TRUE((*source)->Start().ok());
    for (int i = 0; i < n; ++i) {
      CaptureStatus status = (*source)->NextPair(milliseconds(2000), frame);
      ASSERT_TRUE(status.ok()) << status.message << " at pair " << i;
    }
  }

  // Reads pairs for up to 10 s until the loss of the right camera is reported, with `why` in
  // the message ("": any reason). Pairs that still come meanwhile update `previous_trigger_ns`.
  static bool WaitForRightCameraLoss(StereoSource* source, const char* why,
                                     int64_t* previous_trigger_ns) {
    StereoFrame frame;
    for (int i = 0; i < 100; ++i) {
      CaptureStatus status = source->NextPair(milliseconds(100), &frame);
      if (status.ok()) *previous_trigger_ns = frame.trigger_time_ns;
      if (status.code != CaptureErrorCode::kDisconnected) continue;
      EXPECT_NE(status.message.find("right camera"), std::string::npos) << status.message;
      EXPECT_NE(status.message.find(why), std::string::npos) << status.message;
      return true;
    }
    return false;
  }

  // After a recovery: reads up to `n` pairs within `tries` × 100 ms, each paired by causality
  // and in sequence order. Returns how many came.
  static int TakePairsAfterRecovery(StereoSource* source, int n, int tries,
                                    int64_t* previous_trigger_ns) {
    int pairs = 0;
    uint64_t last_sequence = 0;
    StereoFrame frame;
    for (int i = 0; i < tries && pairs < n; ++i) {
      CaptureStatus status = source->NextPair(milliseconds(100), &frame);
      if (!status.ok()) continue;
      FakeFrameStamp left, right;
      EXPECT_TRUE(ReadFakeFrameStamp(frame.left, &left));
      EXPECT_TRUE(ReadFakeFrameStamp(frame.right, &right));
      ExpectPairedByCausality(frame, left, right, *previous_trigger_ns);
      if (pairs > 0) {
        EXPECT_GT(frame.sequence, last_sequence);
      }
      last_sequence = frame.sequence;
      *previous_trigger_ns = frame.trigger_time_ns;
      ++pairs;
    }
    return pairs;
  }

  FakeGigeRig rig_;
};

TEST_F(AravisCaptureTest, FiveHundredPairsCompleteCorrectlyPairedWithSettingsFromTheNextPair) {
  auto source = NewAravisStereoSource();
  CaptureStatus status = source->Open(Options());
  ASSERT_TRUE(status.ok()) << status.message;
  const auto cameras = source->cameras();
  EXPECT_EQ(cameras[0].serial, "FTM-L0");
  EXPECT_EQ(cameras[1].serial, "FTM-R1");
  EXPECT_EQ(cameras[1].address, "127.0.0.2");
  EXPECT_EQ(cameras[0].transport, "GigE Vision");
  EXPECT_EQ(cameras[0].width, 320);
  EXPECT_EQ(cameras[0].pixel_format, PixelFormat::kBayerRG8);
  EXPECT_GT(cameras[0].packet_size, 0);
  ASSERT_TRUE(source->Start().ok());

  constexpr int kPairs = 500;
  // Pairs between a request and the first pair with the new setting: the queue (3) and the
  // trigger already in flight were taken before it.
  constexpr int kMaxLag = 5;
  int exposure_requested_at = -1, exposure_seen_at = -1;
  int gain_requested_at = -1, gain_seen_at = -1;
  uint64_t last_sequence = 0;
  uint64_t last_count = 0;
  uint64_t skipped = 0;  // frames between consecutive delivered pairs
  int got = 0;
  while (got < kPairs) {
    StereoFrame frame;
    status = source->NextPair(milliseconds(2000), &frame);
    ASSERT_TRUE(status.ok()) << CaptureErrorName(status.code) << " " << status.message << " after "
                             << got << " pairs";
    FakeFrameStamp left, right;
    ASSERT_TRUE(ReadFakeFrameStamp(frame.left, &left));
    ASSERT_TRUE(ReadFakeFrameStamp(frame.right, &right));
    EXPECT_EQ(left.camera, 0u);
    EXPECT_EQ(right.camera, 1u);
    // Correct pairing: both fakes fill once per trigger, so the nth frames belong together.
    ASSERT_EQ(left.count, right.count) << "mis-paired at pair " << got;
    if (got > 0) {
      // A gap is only allowed where this (shared, loaded) consumer fell behind and the source
      // discarded the oldest pair: every such gap must show in the queue_full counter below.
      EXPECT_GE(left.count, last_count + 1) << "frames out of order at pair " << got;
      skipped += left.count - last_count - 1;
      EXPECT_GT(frame.sequence, last_sequence);
    }
    last_count = left.count;
    last_sequence = frame.sequence;
    // A pair never mixes settings, and records what it was taken with.
    EXPECT_EQ(left.exposure_us, right.exposure_us);
    EXPECT_EQ(left.gain_raw, right.gain_raw);
    EXPECT_EQ(left.exposure_us, static_cast<uint32_t>(std::lround(frame.exposure_us)))
        << "pair " << got;
    EXPECT_EQ(frame.left.width(), 320);
    EXPECT_EQ(frame.format(), PixelFormat::kBayerRG8);

    if (got == 100) {
      source->SetExposure(4000.0);
      exposure_requested_at = got;
    }
    if (exposure_seen_at < 0 && left.exposure_us == 4000) exposure_seen_at = got;
    if (got == 300) {
      source->SetGain(5.0);
      gain_requested_at = got;
    }
    if (gain_seen_at < 0 && frame.gain_db == 5.0) {
      gain_seen_at = got;
      EXPECT_NE(left.gain_raw, 0u) << "GainRaw should follow the gain";
    }
    if (gain_seen_at >= 0) {
      EXPECT_DOUBLE_EQ(frame.gain_db, 5.0);
    }
    ++got;
  }
  source->Stop();
  EXPECT_GT(exposure_seen_at, exposure_requested_at);
  EXPECT_LE(exposure_seen_at, exposure_requested_at + kMaxLag);
  EXPECT_GT(gain_seen_at, gain_requested_at);
  EXPECT_LE(gain_seen_at, gain_requested_at + kMaxLag);
  const CaptureCounters c = source->Counters();
  EXPECT_EQ(c.pairs, static_cast<uint64_t>(kPairs));
  EXPECT_EQ(c.incomplete, 0u);
  EXPECT_EQ(c.missing, 0u);
  EXPECT_LE(skipped, c.queue_full) << "a frame went missing without being counted";
  EXPECT_LE(c.queue_full, static_cast<uint64_t>(kPairs / 10)) << "the consumer kept up badly";
  EXPECT_GT(c.skew_p50_us, 0.0);
  EXPECT_GE(c.skew_p99_us, c.skew_p50_us);
  std::printf("pairs/s %.1f, skew p50 %.1f us p99 %.1f us, dropped %llu\n", c.pairs_per_s,
              c.skew_p50_us, c.skew_p99_us, static_cast<unsigned long long>(c.dropped));
}

TEST_F(AravisCaptureTest, PacketLossDropsIncompletePairsAndNeverMisPairs) {
  rig_.SetLostPacketRatio(0.02);
  AravisTuning tuning;
  tuning.frame_retention_ms = 20;  // Aravis gives up on a frame with holes sooner
  auto source = NewAravisStereoSource(tuning);
  StereoSourceOptions options = Options();
  options.width = 256;  // 26 packets a frame, so some frames survive 2% loss intact
  options.height = 128;
  ASSERT_TRUE(source->Open(options).ok());
  ASSERT_TRUE(source->Start().ok());
  int pairs = 0;
  for (int attempts = 0; attempts < 2000 && pairs < 40; ++attempts) {
    StereoFrame frame;
    CaptureStatus status = source->NextPair(milliseconds(2000), &frame);
    // Loss also hits GVCP: a trigger command may go unanswered and be reported as a transient
    // loss. The stream must carry on either way.
    ASSERT_TRUE(status.ok() || status.transient())
        << CaptureErrorName(status.code) << " " << status.message;
    if (!status.ok()) continue;
    FakeFrameStamp left, right;
    ASSERT_TRUE(ReadFakeFrameStamp(frame.left, &left));
    ASSERT_TRUE(ReadFakeFrameStamp(frame.right, &right));
    ASSERT_EQ(left.count, right.count) << "mis-paired under packet loss";
    ++pairs;
  }
  source->Stop();
  const CaptureCounters c = source->Counters();
  EXPECT_EQ(pairs, 40);
  EXPECT_GT(c.incomplete, 0u);
  EXPECT_GE(c.dropped, c.incomplete);
  EXPECT_EQ(c.pairs + c.dropped, c.triggers) << "every trigger is a pair or a counted drop";
  std::printf("triggers %llu pairs %llu incomplete %llu missing %llu\n",
              static_cast<unsigned long long>(c.triggers), static_cast<unsigned long long>(c.pairs),
              static_cast<unsigned long long>(c.incomplete),
              static_cast<unsigned long long>(c.missing));
}

TEST_F(AravisCaptureTest, KilledCameraIsReportedReopenedAndPairsFlowAgain) {
  StereoSourceOptions options = Options();
  options.rate_hz = 50.0;
  std::unique_ptr<StereoSource> source;
  StereoFrame frame;
  ASSERT_NO_FATAL_FAILURE(StartAndTakePairs(options, 20, &source, &frame));
  // A pair triggered before the kill can still come out after the restart (its frames were on
  // the way), so the left frame's bound below starts from the last pair seen.
  int64_t previous_trigger_ns = frame.trigger_time_ns;
  frame = StereoFrame();
  rig_.Kill(1);
  const auto killed_at = std::chrono::steady_clock::now();
  ASSERT_TRUE(WaitForRightCameraLoss(source.get(), "", &previous_trigger_ns))
      << "the loss of the right camera was never reported";
  const double report_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - killed_at).count();
  std::printf("loss reported after %.3f s\n", report_s);

  // Pairing after the reconnect by causality (ExpectPairedByCausality): a stale frame left over
  // from before the loss or from a trigger given up breaks it. Fill counts cannot tell: they
  // diverge legitimately when one camera misses a trigger and the source resyncs.
  std::string why;
  ASSERT_TRUE(rig_.Restart(1, &why)) << why;
  const int pairs_after = TakePairsAfterRecovery(source.get(), 20, 600, &previous_trigger_ns);
  EXPECT_EQ(pairs_after, 20) << "pairs did not flow again after the camera came back";
  source->Stop();
  const CaptureCounters c = source->Counters();
  EXPECT_GE(c.disconnects, 1u);
  EXPECT_GE(c.reconnects, 1u);
}

// A camera that misses a trigger command (the fake ignores it, as a camera still busy with
// the last one does: no frame, no frame id step) shifts its frame ids one trigger behind; the
// source sees its frames as late ones, relearns the pairing after three of them (Resync) and
// pairs flow again, each still one trigger's: the right camera's fill count then lags the
// left's by the one trigger it missed. One trigger at a time (rate 0), so the ids, not the
// timestamps, find the shift.
TEST_F(AravisCaptureTest, CameraThatMissesATriggerIsResynchronisedAndPairsFlowAgain) {
  StereoSourceOptions options = Options();
  options.timeout_ms = 400;  // a frame later than this is given up (here: the missed one)
  std::unique_ptr<StereoSource> source;
  StereoFrame frame;
  ASSERT_NO_FATAL_FAILURE(StartAndTakePairs(options, 0, &source, &frame));
  FakeFrameStamp left, right;
  for (int i = 0; i < 20; ++i) {
    CaptureStatus status = source->NextPair(milliseconds(2000), &frame);
    ASSERT_TRUE(status.ok()) << status.message;
    ASSERT_TRUE(ReadFakeFrameStamp(frame.left, &left));
    ASSERT_TRUE(ReadFakeFrameStamp(frame.right, &right));
    ASSERT_EQ(left.count, right.count) << "pair " << i;
  }
  const uint64_t triggers_before = source->Counters().triggers;
  rig_.IgnoreNextTriggers(1, 1);
  // Pairs resume within a bounded number of triggers: the missed one, three refused as late,
  // one after the resync (and the few in flight when it was armed).
  int shifted = 0;
  uint64_t triggers_to_resume = 0;
  int64_t previous_trigger_ns = frame.trigger_time_ns;
  for (int i = 0; i < 40 && shifted < 20; ++i) {
    CaptureStatus status = source->NextPair(milliseconds(2000), &frame);
    if (status.code == CaptureErrorCode::kTimeout) continue;
    ASSERT_TRUE(status.ok()) << CaptureErrorName(status.code) << " " << status.message;
    ASSERT_TRUE(ReadFakeFrameStamp(frame.left, &left));
    ASSERT_TRUE(ReadFakeFrameStamp(frame.right, &right));
    ExpectPairedByCausality(frame, left, right, previous_trigger_ns);
    previous_trigger_ns = frame.trigger_time_ns;
    const int64_t lag = static_cast<int64_t>(left.count) - static_cast<int64_t>(right.count);
    ASSERT_TRUE(lag == 0 || lag == 1) << "mis-paired: left frame " << left.count << ", right "
                                      << right.count << " (pair " << frame.sequence << ")";
    ASSERT_FALSE(lag == 0 && shifted > 0) << "an unshifted pair after the shifted ones";
    if (lag == 1 && shifted++ == 0) {
      triggers_to_resume = source->Counters().triggers - triggers_before;
    }
  }
  source->Stop();
  const CaptureCounters c = source->Counters();
  std::printf(
      "missed 1 trigger: pairs resumed %lu triggers later; resyncs %lu, missing %lu, "
      "disconnects %lu\n",
      static_cast<unsigned long>(triggers_to_resume), static_cast<unsigned long>(c.resyncs),
      static_cast<unsigned long>(c.missing), static_cast<unsigned long>(c.disconnects));
  EXPECT_EQ(rig_.triggers_ignored(1), 1u) << "the fault was not injected";
  EXPECT_EQ(shifted, 20) << "pairs did not flow again after the missed trigger";
  EXPECT_GE(c.resyncs, 1u);
  EXPECT_EQ(c.disconnects, 0u) << "recovered by reopening the camera, not by resynchronising";
  EXPECT_GE(c.missing, 1u);
  EXPECT_LE(triggers_to_resume, 10u);
}

// The backstop: a camera that answers the trigger commands but takes no frame for them (it
// ignores every one) is reported lost after a second without frames and reopened; once it
// takes frames again, pairs flow, each one trigger's.
TEST_F(AravisCaptureTest, CameraThatIgnoresEveryTriggerIsReportedLostAndReopened) {
  StereoSourceOptions options = Options();
  options.timeout_ms = 400;
  std::unique_ptr<StereoSource> source;
  StereoFrame frame;
  ASSERT_NO_FATAL_FAILURE(StartAndTakePairs(options, 10, &source, &frame));
  rig_.IgnoreNextTriggers(1, 1 << 30);
  int64_t previous_trigger_ns = frame.trigger_time_ns;
  ASSERT_TRUE(WaitForRightCameraLoss(source.get(), "no frames", &previous_trigger_ns))
      << "a camera that takes no frames was never reported lost";
  EXPECT_GE(rig_.triggers_ignored(1), 5u);
  rig_.IgnoreNextTriggers(1, 0);
  const int pairs_after = TakePairsAfterRecovery(source.get(), 10, 100, &previous_trigger_ns);
  source->Stop();
  const CaptureCounters c = source->Counters();
  EXPECT_EQ(pairs_after, 10) << "pairs did not flow again after the camera took frames again";
  EXPECT_GE(c.disconnects, 1u);
  EXPECT_GE(c.reconnects, 1u);
}

// Cameras named by the user (GigE "User-defined Name"), and frames lent straight from Aravis'
// buffers: a frame the consumer still holds is never written over, and buffers it drops go
// back to the stream so pairs keep flowing.
TEST_F(AravisCaptureTest, CamerasFoundByUserIdAndHeldFramesAreNeverOverwritten) {
  ASSERT_TRUE(rig_.SetUserName(0, "port-cam"));
  ASSERT_TRUE(rig_.SetUserName(1, "starboard-cam"));
  auto source = NewAravisStereoSource();
  StereoSourceOptions options = Options();
  options.left_id = "port-cam";
  options.right_id = "starboard-cam";
  CaptureStatus status = source->Open(options);
  ASSERT_TRUE(status.ok()) << status.message;
  const auto cameras = source->cameras();
  EXPECT_EQ(cameras[0].serial, "FTM-L0");
  EXPECT_EQ(cameras[0].user_id, "port-cam");
  EXPECT_EQ(cameras[1].serial, "FTM-R1");
  EXPECT_EQ(cameras[1].user_id, "starboard-cam");
  ASSERT_TRUE(source->Start().ok());

  // Hold a few pairs (as the tracker and the survey writer do) while many more flow past.
  constexpr int kHeld = 3;
  constexpr int kPairs = 200;
  std::vector<StereoFrame> held;
  std::vector<FakeFrameStamp> held_stamps;
  std::vector<std::vector<uint8_t>> held_pixels;
  int got = 0;
  while (got < kPairs) {
    StereoFrame frame;
    status = source->NextPair(milliseconds(2000), &frame);
    ASSERT_TRUE(status.ok()) << CaptureErrorName(status.code) << " " << status.message << " after "
                             << got << " pairs";
    FakeFrameStamp left, right;
    ASSERT_TRUE(ReadFakeFrameStamp(frame.left, &left));
    ASSERT_TRUE(ReadFakeFrameStamp(frame.right, &right));
    ASSERT_EQ(left.count, right.count) << "mis-paired at pair " << got;
    if (got % 50 == 10 && static_cast<int>(held.size()) < kHeld) {
      held_stamps.push_back(left);
      const uint8_t* p = frame.left.data();
      held_pixels.emplace_back(p, p + frame.left.size_bytes());
      held.push_back(frame);
    }
    ++got;
  }
  source->Stop();
  ASSERT_EQ(static_cast<int>(held.size()), kHeld);
  for (int k = 0; k < kHeld; ++k) {
    FakeFrameStamp now;
    ASSERT_TRUE(ReadFakeFrameStamp(held[k].left, &now));
    EXPECT_EQ(now.count, held_stamps[k].count) << "held frame " << k << " was overwritten";
    const uint8_t* p = held[k].left.data();
    EXPECT_TRUE(std::equal(held_pixels[k].begin(), held_pixels[k].end(), p))
        << "held frame " << k << "'s pixels changed";
  }
  const CaptureCounters c = source->Counters();
  EXPECT_EQ(c.pairs, static_cast<uint64_t>(kPairs));
  EXPECT_EQ(c.incomplete, 0u);
}

TEST_F(AravisCaptureTest, BadConfigurationNamesTheCameraAndTheSetting) {
  auto source = NewAravisStereoSource();
  StereoSourceOptions options = Options();
  options.left_id = "NO-SUCH-SERIAL";
  CaptureStatus status = source->Open(options);
  EXPECT_EQ(status.code, CaptureErrorCode::kError);
  EXPECT_NE(status.message.find("left camera 'NO-SUCH-SERIAL'"), std::string::npos)
      << status.message;
  EXPECT_NE(status.message.find("serial number"), std::string::npos) << status.message;

  options = Options();
  options.pixel_format = PixelFormat::kBgr8;  // the fakes offer RGB8, not BGR8
  status = source->Open(options);
  EXPECT_EQ(status.code, CaptureErrorCode::kError);
  EXPECT_NE(status.message.find("left camera 'FTM-L0'"), std::string::npos) << status.message;
  EXPECT_NE(status.message.find("PixelFormat BGR8"), std::string::npos) << status.message;
  EXPECT_NE(status.message.find("BayerRG8"), std::string::npos) << "lists what is offered";

  options = Options();
  options.width = 4096;
  status = source->Open(options);
  EXPECT_NE(status.message.find("ROI 4096x240"), std::string::npos) << status.message;
}

}  // namespace
}  // namespace fathom
