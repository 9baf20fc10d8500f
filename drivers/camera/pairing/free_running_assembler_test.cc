// Tests of FreeRunningAssembler on synthetic camera buffers.
#include "drivers/camera/pairing/free_running_assembler.h"

#include <gtest/gtest.h>

#include <map>
#include <set>
#include <vector>

namespace fathom {
namespace {

constexpr int64_t kMs = 1'000'000;
constexpr int kW = 8, kH = 4;

// A fake camera: a few buffers whose pixels encode (side, frame) so pairs can be checked.
struct FakeCamera {
  StereoSide side;
  std::vector<std::vector<uint8_t>> buffers;
  std::set<uint32_t> lent;
  explicit FakeCamera(StereoSide s, int count = 4, int stride = kW + 8)
      : side(s), buffers(count, std::vector<uint8_t>(stride * kH, 0)) {}
  CameraBufferView Frame(uint32_t id, int64_t t_ns, uint8_t value, double exposure = -1.0,
                         double gain = -1.0) {
    EXPECT_FALSE(lent.count(id)) << "buffer " << id << " lent twice";
    lent.insert(id);
    std::fill(buffers[id].begin(), buffers[id].end(), value);
    CameraBufferView v;
    v.side = side;
    v.id = id;
    v.t_ns = t_ns;
    v.data = buffers[id].data();
    v.stride = static_cast<int>(buffers[id].size()) / kH;
    v.exposure_us = exposure;
    v.gain_db = gain;
    return v;
  }
};

struct Harness {
  CaptureStats stats;
  FreeRunningAssembler assembler;
  FakeCamera cams[2] = {FakeCamera(StereoSide::kLeft), FakeCamera(StereoSide::kRight)};
  explicit Harness(FreeRunningAssembler::Options options = Defaults())
      : assembler(options, &stats) {}
  static FreeRunningAssembler::Options Defaults() {
    FreeRunningAssembler::Options o;
    o.width = kW;
    o.height = kH;
    o.format = PixelFormat::kMono8;
    o.tolerance_ns = 2 * kMs;
    o.pool_buffers = 3;
    o.settle_pairs = 2;
    return o;
  }
  void Feed(const CameraBufferView& view) {
    FreeRunningAssembler::Released released;
    assembler.OnBuffer(view, view.t_ns, &released);
    GiveBack(released);
  }
  void GiveBack(const FreeRunningAssembler::Released& released) {
    for (int i = 0; i < released.count; ++i) {
      FakeCamera& cam = cams[static_cast<int>(released.buffers[i].side)];
      ASSERT_EQ(cam.lent.erase(released.buffers[i].id), 1u) << "returned a buffer not lent";
    }
  }
  // One synchronised pair at frame k on buffers k % 4 with pixel value k.
  void Pair(int k, double exposure = -1.0, double gain = -1.0, int64_t skew = 0) {
    Feed(cams[0].Frame(k % 4, k * 33 * kMs, static_cast<uint8_t>(k), exposure, gain));
    Feed(cams[1].Frame(k % 4, k * 33 * kMs + skew, static_cast<uint8_t>(100 + k), exposure, gain));
  }
};

TEST(FreeRunningAssemblerTest, DeliversPairsWithPixelsTimesAndSequence) {
  Harness h;
  h.Pair(1, 5000, 3, 500'000);
  StereoFrame frame;
  ASSERT_TRUE(h.assembler.NextPair(std::chrono::milliseconds(0), &frame));
  EXPECT_EQ(frame.sequence, 1u);
  EXPECT_EQ(frame.left.width(), kW);
  EXPECT_EQ(frame.left.height(), kH);
  EXPECT_EQ(frame.left.format(), PixelFormat::kMono8);
  EXPECT_EQ(frame.left.row(kH - 1)[kW - 1], 1);
  EXPECT_EQ(frame.right.row(0)[0], 101);
  EXPECT_EQ(frame.exposure_start_ns[0], 33 * kMs);
  EXPECT_EQ(frame.exposure_start_ns[1], 33 * kMs + 500'000);
  EXPECT_EQ(frame.trigger_time_ns, 33 * kMs);
  EXPECT_DOUBLE_EQ(frame.exposure_us, 5000);
  EXPECT_DOUBLE_EQ(frame.gain_db, 3);
  EXPECT_TRUE(h.cams[0].lent.empty());  // both buffers went back to the cameras at once
  EXPECT_TRUE(h.cams[1].lent.empty());
  EXPECT_FALSE(h.assembler.NextPair(std::chrono::milliseconds(0), &frame));
  const CaptureCounters c = h.stats.Snapshot();
  EXPECT_EQ(c.pairs, 1u);
  EXPECT_EQ(c.triggers, 1u);
  EXPECT_NEAR(c.skew_p50_us, 500, 1);
}

TEST(FreeRunningAssemblerTest, PairStraddlingAnExposureChangeIsDropped) {
  Harness h;
  h.Feed(h.cams[0].Frame(0, 33 * kMs, 1, 5000, 0));
  h.Feed(h.cams[1].Frame(0, 33 * kMs, 2, 8000, 0));  // right already took the new exposure
  h.Pair(2, 8000, 0);
  h.Feed(h.cams[0].Frame(3, 99 * kMs, 1, 8000, 0));
  h.Feed(h.cams[1].Frame(3, 99 * kMs, 2, 8000, 6));  // gain differs
  StereoFrame frame;
  ASSERT_TRUE(h.assembler.NextPair(std::chrono::milliseconds(0), &frame));
  EXPECT_DOUBLE_EQ(frame.exposure_us, 8000);
  EXPECT_FALSE(h.assembler.NextPair(std::chrono::milliseconds(0), &frame));
  EXPECT_EQ(h.assembler.settings_mismatch(), 2u);
  EXPECT_EQ(h.stats.Snapshot().dropped, 2u);
}

TEST(FreeRunningAssemblerTest, WithoutMetadataSettlePairsAreDroppedAfterAChange) {
  Harness h;
  h.assembler.SettingsApplied(2000, 1);
  for (int k = 1; k <= 4; ++k) h.Pair(k);
  StereoFrame frame;
  std::vector<uint64_t> sequences;
  while (h.assembler.NextPair(std::chrono::milliseconds(0), &frame)) {
    EXPECT_DOUBLE_EQ(frame.exposure_us, 2000);
    EXPECT_DOUBLE_EQ(frame.gain_db, 1);
    sequences.push_back(frame.sequence);
    EXPECT_EQ(frame.left.row(0)[0], 2 + sequences.size());  // frames 3 and 4
  }
  EXPECT_EQ(sequences, std::vector<uint64_t>({1, 2}));
  EXPECT_EQ(h.stats.Snapshot().dropped, 2u);
}

TEST(FreeRunningAssemblerTest, IncompleteBufferDropsThePair) {
  Harness h;
  CameraBufferView bad = h.cams[1].Frame(0, 0, 9);
  bad.complete = false;
  h.Feed(h.cams[0].Frame(0, 0, 9));
  h.Feed(bad);
  StereoFrame frame;
  EXPECT_FALSE(h.assembler.NextPair(std::chrono::milliseconds(0), &frame));
  EXPECT_EQ(h.stats.Snapshot().incomplete, 1u);
  EXPECT_TRUE(h.cams[1].lent.empty());
}

TEST(FreeRunningAssemblerTest, QueueDropsOldestAndPoolExhaustionIsCounted) {
  FreeRunningAssembler::Options o = Harness::Defaults();
  o.pool_buffers = 8;
  Harness h(o);
  for (int k = 1; k <= FreeRunningAssembler::kQueueCapacity + 2; ++k) h.Pair(k);
  EXPECT_EQ(h.stats.Snapshot().queue_full, 2u);
  StereoFrame frame;
  ASSERT_TRUE(h.assembler.NextPair(std::chrono::milliseconds(0), &frame));
  EXPECT_EQ(frame.sequence, 3u);  // 1 and 2 were evicted
  // A consumer that keeps every frame it gets starves the small pool.
  Harness tight;  // pool of 3
  std::vector<StereoFrame> kept;
  for (int k = 1; k <= 5; ++k) {
    tight.Pair(k);
    StereoFrame f;
    if (tight.assembler.NextPair(std::chrono::milliseconds(0), &f)) kept.push_back(f);
  }
  EXPECT_EQ(kept.size(), 3u);
  EXPECT_EQ(tight.stats.Snapshot().queue_full, 2u);
  kept.clear();  // buffers come back
  tight.Pair(6);
  EXPECT_TRUE(tight.assembler.NextPair(std::chrono::milliseconds(0), &frame));
  EXPECT_EQ(frame.left.row(0)[0], 6);
}

TEST(FreeRunningAssemblerTest, UnmatchedFramesAreReturnedAndCounted) {
  Harness h;
  h.Feed(h.cams[0].Frame(0, 0, 1));
  h.Feed(h.cams[0].Frame(1, 33 * kMs, 1));  // right camera lost frame 0
  h.Feed(h.cams[1].Frame(0, 33 * kMs, 2));
  EXPECT_TRUE(h.cams[0].lent.empty());
  EXPECT_EQ(h.stats.Snapshot().missing, 1u);
  EXPECT_EQ(h.stats.Snapshot().pairs, 1u);
  // Stalled right camera: the left buffer waits until released as stale, then flush.
  h.Feed(h.cams[0].Frame(2, 66 * kMs, 1));
  EXPECT_EQ(h.cams[0].lent.size(), 1u);
  FreeRunningAssembler::Released released;
  h.assembler.ReleaseOlderThan(70 * kMs, &released);
  h.GiveBack(released);
  EXPECT_TRUE(h.cams[0].lent.empty());
  h.Feed(h.cams[1].Frame(1, 99 * kMs, 2));
  h.assembler.Flush(&released);
  h.GiveBack(released);
  EXPECT_TRUE(h.cams[1].lent.empty());
  StereoFrame frame;
  EXPECT_FALSE(h.assembler.NextPair(std::chrono::milliseconds(0), &frame));  // flushed
}

TEST(FreeRunningAssemblerTest, YuyvBecomesBgrOrGrey) {
  for (SourceLayout layout : {SourceLayout::kYuyvToBgr, SourceLayout::kYuyvToMono}) {
    FreeRunningAssembler::Options o = Harness::Defaults();
    o.layout = layout;
    o.format = layout == SourceLayout::kYuyvToBgr ? PixelFormat::kBgr8 : PixelFormat::kMono8;
    CaptureStats stats;
    FreeRunningAssembler assembler(o, &stats);
    // Y = 200, U = V = 128 (neutral grey).
    std::vector<uint8_t> yuyv(kW * 2 * kH);
    for (size_t i = 0; i < yuyv.size(); i += 2) {
      yuyv[i] = 200;
      yuyv[i + 1] = 128;
    }
    FreeRunningAssembler::Released released;
    for (StereoSide side : {StereoSide::kLeft, StereoSide::kRight}) {
      CameraBufferView v;
      v.side = side;
      v.data = yuyv.data();
      v.stride = kW * 2;
      assembler.OnBuffer(v, 0, &released);
    }
    StereoFrame frame;
    ASSERT_TRUE(assembler.NextPair(std::chrono::milliseconds(0), &frame));
    EXPECT_EQ(frame.left.format(), o.format);
    const int channels = BytesPerPixel(o.format);
    // Grey is Y itself; colour expands BT.601's video range: (200 - 16) × 255 / 219 = 214.
    const int expected = layout == SourceLayout::kYuyvToBgr ? 214 : 200;
    for (int c = 0; c < channels; ++c) EXPECT_NEAR(frame.right.row(kH - 1)[c], expected, 1);
  }
}

TEST(FreeRunningAssemblerTest, CloseWakesAWaitingConsumer) {
  Harness h;
  h.assembler.Close();
  StereoFrame frame;
  EXPECT_FALSE(h.assembler.NextPair(std::chrono::milliseconds(10'000), &frame));
  h.assembler.Reopen();
  h.Pair(1);
  EXPECT_TRUE(h.assembler.NextPair(std::chrono::milliseconds(0), &frame));
}

}  // namespace
}  // namespace fathom
