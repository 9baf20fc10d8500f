// Tests of the capture interface's shared pieces: buffer pool, skew statistics, conversions,
// factory.
#include "drivers/camera/stereo_source.h"

#include "drivers/camera/buffer_pool.h"
#include "drivers/camera/capture_stats.h"
#include "drivers/camera/stereo_source_factory.h"

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include <thread>
#include <vector>

namespace fathom {
namespace {

TEST(BufferPoolTest, LendsEachBufferOnceAndTakesItBackWhenTheLastImageDies) {
  BufferPool pool(3, 64 * 48);
  ASSERT_EQ(pool.count(), 3);
  EXPECT_EQ(pool.FreeCount(), 3);
  std::vector<Image> lent;
  for (int i = 0; i < 3; ++i) {
    const int index = pool.FindFree();
    ASSERT_GE(index, 0);
    lent.push_back(pool.Wrap(index, 64, 48, PixelFormat::kBayerRG8));
    EXPECT_EQ(lent.back().data(), pool.data(index));
    EXPECT_EQ(lent.back().stride(), 64);
  }
  EXPECT_EQ(pool.FindFree(), -1) << "all buffers are lent";
  EXPECT_EQ(pool.FreeCount(), 0);

  const uint8_t* first = lent[0].data();
  Image copy = lent[0];  // a second reference keeps the buffer busy
  lent[0] = Image();
  EXPECT_EQ(pool.FindFree(), -1);
  copy = Image();
  const int again = pool.FindFree();
  ASSERT_GE(again, 0);
  EXPECT_EQ(pool.data(again), first);
}

TEST(BufferPoolTest, ImagesDroppedOnAnotherThreadFreeTheirBuffers) {
  BufferPool pool(2, 16);
  Image a = pool.Wrap(0, 4, 4, PixelFormat::kMono8);
  Image b = pool.Wrap(1, 4, 4, PixelFormat::kMono8);
  EXPECT_EQ(pool.FreeCount(), 0);
  std::thread consumer([a = std::move(a), b = std::move(b)]() mutable {
    a = Image();
    b = Image();
  });
  consumer.join();
  EXPECT_EQ(pool.FreeCount(), 2);
}

TEST(BufferPoolTest, MemoryOutlivesThePool) {
  Image kept;
  {
    BufferPool pool(1, 16);
    pool.data(0)[5] = 42;
    kept = pool.Wrap(0, 4, 4, PixelFormat::kMono8);
  }
  EXPECT_EQ(kept.data()[5], 42);
}

TEST(MicrosecondHistogramTest, QuantilesFollowTheSamples) {
  MicrosecondHistogram h;
  EXPECT_EQ(h.Quantile(0.5), 0.0);
  for (int i = 1; i <= 100; ++i) h.Add(i * 10.0);  // 10 µs .. 1000 µs
  EXPECT_EQ(h.count(), 100u);
  EXPECT_NEAR(h.Quantile(0.5), 500.0, 1.0);
  EXPECT_NEAR(h.Quantile(0.99), 990.0, 1.0);
  EXPECT_DOUBLE_EQ(h.max_us(), 1000.0);
  h.Add(5000.0);  // coarse bins
  EXPECT_NEAR(h.Quantile(1.0), 5000.0, 50.0);
  h.Add(1e9);  // overflow bin reports the max, not garbage
  EXPECT_GE(h.Quantile(1.0), 100000.0);
}

TEST(CaptureStatsTest, DropsAreCountedWithTheirReason) {
  CaptureStats stats;
  stats.AddTrigger(100.0);
  stats.AddTrigger(300.0);
  stats.AddTrigger(200.0);
  stats.AddIncomplete();
  stats.AddMissing();
  stats.AddPair(1'000'000'000);
  stats.AddPair(1'500'000'000);
  stats.AddTimeout();
  const CaptureCounters c = stats.Snapshot();
  EXPECT_EQ(c.triggers, 3u);
  EXPECT_EQ(c.pairs, 2u);
  EXPECT_EQ(c.dropped, 2u);
  EXPECT_EQ(c.incomplete, 1u);
  EXPECT_EQ(c.missing, 1u);
  EXPECT_EQ(c.timeouts, 1u);
  EXPECT_NEAR(c.skew_p50_us, 200.0, 1.0);
  EXPECT_DOUBLE_EQ(c.skew_max_us, 300.0);
  EXPECT_NEAR(c.pairs_per_s, 2.0, 1e-9);
  stats.Reset();
  EXPECT_EQ(stats.Snapshot().triggers, 0u);
}

// A mosaic of a uniform colour (r, g, b) in SFNC layout `format`.
Image Mosaic(PixelFormat format, uint8_t r, uint8_t g, uint8_t b) {
  Image image = Image::Allocate(8, 8, format);
  // Colour at (row parity, column parity) for each SFNC pattern.
  uint8_t at[2][2];
  switch (format) {
    case PixelFormat::kBayerRG8:
      at[0][0] = r, at[0][1] = g, at[1][0] = g, at[1][1] = b;
      break;
    case PixelFormat::kBayerBG8:
      at[0][0] = b, at[0][1] = g, at[1][0] = g, at[1][1] = r;
      break;
    case PixelFormat::kBayerGR8:
      at[0][0] = g, at[0][1] = r, at[1][0] = b, at[1][1] = g;
      break;
    default:  // kBayerGB8
      at[0][0] = g, at[0][1] = b, at[1][0] = r, at[1][1] = g;
      break;
  }
  for (int y = 0; y < 8; ++y) {
    for (int x = 0; x < 8; ++x) image.row(y)[x] = at[y % 2][x % 2];
  }
  return image;
}

TEST(ConversionTest, BayerPatternsDemosaicToTheRightColour) {
  for (PixelFormat format : {PixelFormat::kBayerRG8, PixelFormat::kBayerGR8, PixelFormat::kBayerGB8,
                             PixelFormat::kBayerBG8}) {
    SCOPED_TRACE(std::string(PixelFormatName(format)));
    cv::Mat bgr;
    ToBgr(Mosaic(format, 200, 100, 20), &bgr);
    ASSERT_EQ(bgr.type(), CV_8UC3);
    const cv::Vec3b centre = bgr.at<cv::Vec3b>(4, 4);
    EXPECT_NEAR(centre[0], 20, 2);   // B
    EXPECT_NEAR(centre[1], 100, 2);  // G
    EXPECT_NEAR(centre[2], 200, 2);  // R
    cv::Mat grey;
    ToGrey(Mosaic(format, 200, 100, 20), &grey);
    ASSERT_EQ(grey.type(), CV_8UC1);
    EXPECT_NEAR(grey.at<uint8_t>(4, 4), 0.299 * 200 + 0.587 * 100 + 0.114 * 20, 3);
  }
}

TEST(ConversionTest, MonoIsSharedNotCopied) {
  Image mono = Image::Allocate(8, 4, PixelFormat::kMono8);
  cv::Mat grey;
  ToGrey(mono, &grey);
  EXPECT_EQ(grey.data, mono.data());
}

TEST(CaptureStatusTest, TransientCodesAreTheOnesToRetry) {
  EXPECT_TRUE(CaptureStatus::Ok().ok());
  EXPECT_TRUE(CaptureStatus::Error(CaptureErrorCode::kTimeout, "").transient());
  EXPECT_TRUE(CaptureStatus::Error(CaptureErrorCode::kDisconnected, "x").transient());
  EXPECT_FALSE(CaptureStatus::Error(CaptureErrorCode::kError, "x").transient());
  EXPECT_FALSE(CaptureStatus::Error(CaptureErrorCode::kEndOfStream, "").transient());
  EXPECT_EQ(CaptureErrorName(CaptureErrorCode::kIncomplete), "incomplete");
}

class NullSource : public StereoSource {
 public:
  CaptureStatus Open(const StereoSourceOptions&) override { return {}; }
  CaptureStatus Start() override { return {}; }
  void Stop() override {}
  CaptureStatus NextPair(std::chrono::milliseconds, StereoFrame*) override {
    return CaptureStatus::Error(CaptureErrorCode::kEndOfStream, "");
  }
  void SetExposure(double) override {}
  void SetGain(double) override {}
  std::array<CameraInfo, 2> cameras() const override { return {}; }
  CaptureCounters Counters() const override { return {}; }
  std::string_view backend() const override { return "null"; }
};

TEST(StereoSourceFactoryTest, UnknownBackendIsNamedInTheError) {
  std::string error;
  EXPECT_EQ(CreateStereoSource("nosuch", &error), nullptr);
  EXPECT_NE(error.find("cameras.backend"), std::string::npos) << error;
  EXPECT_NE(error.find("'nosuch'"), std::string::npos) << error;
}

TEST(StereoSourceFactoryTest, RegisteredBackendsAreCreated) {
  RegisterStereoSourceBackend("null", [] { return std::make_unique<NullSource>(); });
  std::string error;
  auto source = CreateStereoSource("null", &error);
  ASSERT_NE(source, nullptr) << error;
  EXPECT_EQ(source->backend(), "null");
  StereoFrame frame;
  EXPECT_EQ(source->NextPair(std::chrono::milliseconds(1), &frame).code,
            CaptureErrorCode::kEndOfStream);
  const auto names = StereoSourceBackends();
  EXPECT_NE(std::find(names.begin(), names.end(), "null"), names.end());
}

}  // namespace
}  // namespace fathom
