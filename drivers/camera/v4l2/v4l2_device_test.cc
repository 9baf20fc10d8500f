// Device test of the V4L2 backend: two real /dev/video capture nodes (FATHOM_V4L2_LEFT and
// FATHOM_V4L2_RIGHT, else /dev/video0 and /dev/video2 as two UVC webcams usually enumerate);
// exits 77 (skipped) when they are absent.
#include "drivers/camera/stereo_source.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

namespace fathom {
namespace {

std::string Env(const char* name, const char* fallback) {
  const char* value = std::getenv(name);
  return value != nullptr ? value : fallback;
}

TEST(V4l2DeviceTest, CapturesPairsAndAppliesExposure) {
  std::unique_ptr<StereoSource> source = NewV4l2StereoSource();
  StereoSourceOptions options;
  options.backend = "v4l2";
  options.left_id = Env("FATHOM_V4L2_LEFT", "/dev/video0");
  options.right_id = Env("FATHOM_V4L2_RIGHT", "/dev/video2");
  options.pixel_format = PixelFormat::kMono8;
  options.rate_hz = 30;
  options.buffers_per_camera = 6;
  const CaptureStatus open = source->Open(options);
  ASSERT_TRUE(open.ok()) << open.message;
  ASSERT_TRUE(source->Start().ok());
  int pairs = 0;
  for (int i = 0; i < 200 && pairs < 30; ++i) {
    StereoFrame frame;
    const CaptureStatus status = source->NextPair(std::chrono::milliseconds(1000), &frame);
    if (!status.ok()) {
      ASSERT_TRUE(status.transient()) << status.message;
      continue;
    }
    ++pairs;
    EXPECT_FALSE(frame.empty());
    EXPECT_EQ(frame.left.width(), frame.right.width());
    if (pairs == 10) source->SetExposure(frame.exposure_us * 0.5 + 100);
  }
  source->Stop();
  EXPECT_EQ(pairs, 30);
  const CaptureCounters counters = source->Counters();
  EXPECT_GE(counters.pairs, 30u);
  std::printf("pairs %llu dropped %llu skew p50 %.0f us p99 %.0f us\n",
              static_cast<unsigned long long>(counters.pairs),
              static_cast<unsigned long long>(counters.dropped), counters.skew_p50_us,
              counters.skew_p99_us);
}

}  // namespace
}  // namespace fathom

int main(int argc, char** argv) {
  const std::string left = fathom::Env("FATHOM_V4L2_LEFT", "/dev/video0");
  const std::string right = fathom::Env("FATHOM_V4L2_RIGHT", "/dev/video2");
  if (access(left.c_str(), R_OK | W_OK) != 0 || access(right.c_str(), R_OK | W_OK) != 0) {
    std::printf("no V4L2 devices %s and %s: skipped\n", left.c_str(), right.c_str());
    return 77;
  }
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
