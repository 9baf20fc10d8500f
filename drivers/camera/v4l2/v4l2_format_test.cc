// Tests of the V4L2 backend's pure helpers and of its error messages for absent devices.
#include "drivers/camera/v4l2/v4l2_format.h"

#include "drivers/camera/stereo_source.h"

#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include <vector>

namespace fathom {
namespace {

TEST(V4l2FormatTest, FourccsMatchTheLayouts) {
  EXPECT_EQ(V4l2FourccOf(PixelFormat::kMono8), V4L2_PIX_FMT_GREY);
  EXPECT_EQ(V4l2FourccOf(PixelFormat::kBayerRG8), V4L2_PIX_FMT_SRGGB8);
  EXPECT_EQ(V4l2FourccOf(PixelFormat::kBayerGR8), V4L2_PIX_FMT_SGRBG8);
  EXPECT_EQ(V4l2FourccOf(PixelFormat::kBayerGB8), V4L2_PIX_FMT_SGBRG8);
  EXPECT_EQ(V4l2FourccOf(PixelFormat::kBayerBG8), V4L2_PIX_FMT_SBGGR8);
  EXPECT_EQ(V4l2FourccOf(PixelFormat::kRgb8), V4L2_PIX_FMT_RGB24);
  EXPECT_EQ(V4l2FourccOf(PixelFormat::kBgr8), V4L2_PIX_FMT_BGR24);
  EXPECT_EQ(FourccName(V4L2_PIX_FMT_YUYV), "YUYV");
  EXPECT_EQ(FourccName(V4L2_PIX_FMT_SRGGB8), "RGGB");
  EXPECT_EQ(FourccName(0x01020304), "????");
}

TEST(V4l2FormatTest, ChoosesExactThenYuyvElseFails) {
  V4l2FormatChoice c;
  const std::vector<uint32_t> sensor = {V4L2_PIX_FMT_SRGGB10, V4L2_PIX_FMT_SRGGB8};
  ASSERT_TRUE(ChooseV4l2Format(PixelFormat::kBayerRG8, sensor, &c));
  EXPECT_EQ(c.fourcc, V4L2_PIX_FMT_SRGGB8);
  EXPECT_EQ(c.layout, SourceLayout::kCopy);
  EXPECT_EQ(c.delivered, PixelFormat::kBayerRG8);
  EXPECT_FALSE(ChooseV4l2Format(PixelFormat::kMono8, sensor, &c));

  const std::vector<uint32_t> webcam = {V4L2_PIX_FMT_MJPEG, V4L2_PIX_FMT_YUYV};
  ASSERT_TRUE(ChooseV4l2Format(PixelFormat::kBayerRG8, webcam, &c));
  EXPECT_EQ(c.fourcc, V4L2_PIX_FMT_YUYV);
  EXPECT_EQ(c.layout, SourceLayout::kYuyvToBgr);
  EXPECT_EQ(c.delivered, PixelFormat::kBgr8);
  ASSERT_TRUE(ChooseV4l2Format(PixelFormat::kMono8, webcam, &c));
  EXPECT_EQ(c.layout, SourceLayout::kYuyvToMono);
  EXPECT_EQ(c.delivered, PixelFormat::kMono8);
  EXPECT_FALSE(ChooseV4l2Format(PixelFormat::kMono8, std::vector<uint32_t>{}, &c));
}

TEST(V4l2FormatTest, ExposureInHundredMicrosecondsClampedAndStepped) {
  const V4l2ControlRange uvc{3, 2047, 1};
  EXPECT_EQ(ExposureAbsoluteValue(5000, uvc), 50);
  EXPECT_EQ(ExposureAbsoluteValue(5049, uvc), 50);
  EXPECT_EQ(ExposureAbsoluteValue(5050, uvc), 51);
  EXPECT_EQ(ExposureAbsoluteValue(10, uvc), 3);
  EXPECT_EQ(ExposureAbsoluteValue(1e9, uvc), 2047);
  const V4l2ControlRange stepped{0, 100, 10};
  EXPECT_EQ(ExposureAbsoluteValue(3400, stepped), 30);
  EXPECT_EQ(ExposureAbsoluteValue(3600, stepped), 40);
  EXPECT_EQ(ExposureLinesValue(1000, 14.26, {4, 1000, 1}), 70);
}

TEST(V4l2FormatTest, GainMapsAmplitudeOntoTheRangeAndBack) {
  const V4l2ControlRange range{0, 255, 1};
  EXPECT_EQ(GainValue(0, 24, range), 0);
  EXPECT_EQ(GainValue(24, 24, range), 255);
  EXPECT_EQ(GainValue(100, 24, range), 255);
  EXPECT_EQ(GainValue(-3, 24, range), 0);
  // 6 dB = 2× amplitude: (2 - 1) / (15.85 - 1) of the range.
  EXPECT_NEAR(GainValue(6, 24, range), 255.0 * (1.995 - 1) / (15.85 - 1), 1.0);
  for (double db : {0.0, 3.0, 12.0, 20.0, 24.0}) {
    EXPECT_NEAR(GainDbOfValue(GainValue(db, 24, range), 24, range), db, 0.4) << db;
  }
  EXPECT_EQ(GainValue(10, 24, {5, 5, 1}), 5);  // degenerate range
}

TEST(V4l2SourceTest, MissingDeviceGivesOneClearError) {
  std::unique_ptr<StereoSource> source = NewV4l2StereoSource();
  EXPECT_EQ(source->backend(), "v4l2");
  StereoSourceOptions options;
  options.backend = "v4l2";
  options.left_id = "/dev/no-such-video0";
  options.right_id = "/dev/no-such-video1";
  const CaptureStatus status = source->Open(options);
  EXPECT_EQ(status.code, CaptureErrorCode::kError);
  EXPECT_NE(status.message.find("left camera '/dev/no-such-video0': cannot open"),
            std::string::npos)
      << status.message;
  StereoFrame frame;
  EXPECT_FALSE(source->Start().ok());
  EXPECT_FALSE(source->NextPair(std::chrono::milliseconds(0), &frame).ok());
  source->Stop();  // harmless when never started
}

TEST(V4l2SourceTest, NonV4l2FileIsRefusedByName) {
  std::unique_ptr<StereoSource> source = NewV4l2StereoSource();
  StereoSourceOptions options;
  options.left_id = "/dev/null";
  options.right_id = "/dev/null";
  const CaptureStatus status = source->Open(options);
  EXPECT_NE(status.message.find("left camera '/dev/null': is not a V4L2 device"), std::string::npos)
      << status.message;
}

}  // namespace
}  // namespace fathom
