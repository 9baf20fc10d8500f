// Device test of the libcamera backend: two real cameras (FATHOM_LIBCAMERA_LEFT/RIGHT, else
// libcamera's first two); exits 77 (skipped) when libcamera finds fewer than two.
#include "drivers/camera/libcamera/libcamera_source.h"
#include "drivers/camera/stereo_source.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace fathom {
namespace {

std::string Env(const char* name, const char* fallback) {
  const char* value = std::getenv(name);
  return value != nullptr ? value : fallback;
}

TEST(LibcameraDeviceTest, CapturesPairsWithManualExposure) {
  std::unique_ptr<StereoSource> source = NewLibcameraStereoSource();
  StereoSourceOptions options;
  options.backend = "libcamera";
  options.left_id = Env("FATHOM_LIBCAMERA_LEFT", "0");
  options.right_id = Env("FATHOM_LIBCAMERA_RIGHT", "1");
  options.pixel_format = PixelFormat::kMono8;
  options.rate_hz = 30;
  options.exposure_us = 4000;
  options.gain_db = 6;
  const CaptureStatus open = source->Open(options);
  ASSERT_TRUE(open.ok()) << open.message;
  ASSERT_TRUE(source->Start().ok());
  int pairs = 0, after_change = 0;
  for (int i = 0; i < 300 && pairs < 60; ++i) {
    StereoFrame frame;
    const CaptureStatus status = source->NextPair(std::chrono::milliseconds(1000), &frame);
    if (!status.ok()) {
      ASSERT_TRUE(status.transient()) << status.message;
      continue;
    }
    ++pairs;
    EXPECT_FALSE(frame.empty());
    if (pairs == 20) source->SetExposure(8000);
    if (pairs > 40 && std::abs(frame.exposure_us - 8000) < 100) ++after_change;
  }
  source->Stop();
  EXPECT_EQ(pairs, 60);
  EXPECT_GT(after_change, 10);  // metadata shows the new exposure
  const CaptureCounters c = source->Counters();
  std::printf("pairs %llu dropped %llu skew p50 %.0f us p99 %.0f us\n",
              static_cast<unsigned long long>(c.pairs), static_cast<unsigned long long>(c.dropped),
              c.skew_p50_us, c.skew_p99_us);
}

}  // namespace
}  // namespace fathom

int main(int argc, char** argv) {
  std::string error;
  const size_t n = fathom::LibcameraCameraIds(&error).size();
  if (n < 2) {
    std::printf("libcamera finds %zu camera(s)%s%s: skipped\n", n, error.empty() ? "" : ", ",
                error.c_str());
    return 77;
  }
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
