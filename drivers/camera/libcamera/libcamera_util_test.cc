// Tests of the libcamera backend's pure helpers and of its errors when cameras are absent.
#include "drivers/camera/libcamera/libcamera_util.h"

#include "drivers/camera/libcamera/libcamera_source.h"
#include "drivers/camera/stereo_source.h"

#include <gtest/gtest.h>

#include <vector>

namespace fathom {
namespace {

const std::vector<std::string> kPi5 = {
    "/base/axi/pcie@120000/rp1/i2c@88000/imx296@1a",
    "/base/axi/pcie@120000/rp1/i2c@80000/imx296@1a",
};

TEST(LibcameraUtilTest, FindsCamerasByIdIndexOrUniqueSubstring) {
  std::string why;
  EXPECT_EQ(FindCameraId(kPi5, kPi5[1], &why), 1);
  EXPECT_EQ(FindCameraId(kPi5, "0", &why), 0);
  EXPECT_EQ(FindCameraId(kPi5, "1", &why), 1);
  EXPECT_EQ(FindCameraId(kPi5, "i2c@88000", &why), 0);
  EXPECT_EQ(FindCameraId(kPi5, "i2c@80000", &why), 1);
  EXPECT_EQ(FindCameraId(kPi5, "imx296", &why), -1);
  EXPECT_NE(why.find("matches both"), std::string::npos) << why;
  EXPECT_EQ(FindCameraId(kPi5, "2", &why), -1);
  EXPECT_NE(why.find("no camera number 2 (2 found)"), std::string::npos) << why;
  EXPECT_EQ(FindCameraId(kPi5, "imx477", &why), -1);
  EXPECT_NE(why.find("no camera id matches 'imx477' (found: /base"), std::string::npos) << why;
  EXPECT_EQ(FindCameraId(std::vector<std::string>{}, "x", &why), -1);
  EXPECT_NE(why.find("found: none"), std::string::npos) << why;
  EXPECT_EQ(FindCameraId(kPi5, "", &why), -1);
}

TEST(LibcameraUtilTest, ChoosesFormatsThePiIspOffers) {
  const std::vector<std::string> pisp = {"YUV420", "YVU420", "NV12",
                                         "RGB888", "BGR888", "XRGB8888"};
  LibcameraFormatChoice c;
  ASSERT_TRUE(ChooseLibcameraFormat(PixelFormat::kMono8, pisp, &c));
  EXPECT_EQ(c.name, "YUV420");  // the Y plane is Mono8
  EXPECT_EQ(c.delivered, PixelFormat::kMono8);
  EXPECT_EQ(c.layout, SourceLayout::kCopy);
  ASSERT_TRUE(ChooseLibcameraFormat(PixelFormat::kBgr8, pisp, &c));
  EXPECT_EQ(c.name, "RGB888");
  EXPECT_EQ(c.delivered, PixelFormat::kBgr8);
  ASSERT_TRUE(ChooseLibcameraFormat(PixelFormat::kRgb8, pisp, &c));
  EXPECT_EQ(c.name, "BGR888");
  EXPECT_EQ(c.delivered, PixelFormat::kRgb8);
  // The ISP gives no 8-bit raw: a Bayer request gets processed colour.
  ASSERT_TRUE(ChooseLibcameraFormat(PixelFormat::kBayerRG8, pisp, &c));
  EXPECT_EQ(c.name, "RGB888");
  EXPECT_EQ(c.delivered, PixelFormat::kBgr8);
  const std::vector<std::string> mono_raw = {"R8", "R10"};
  ASSERT_TRUE(ChooseLibcameraFormat(PixelFormat::kMono8, mono_raw, &c));
  EXPECT_EQ(c.name, "R8");
  EXPECT_FALSE(ChooseLibcameraFormat(PixelFormat::kBgr8, mono_raw, &c));
  const std::vector<std::string> uvc = {"YUYV", "MJPEG"};
  ASSERT_TRUE(ChooseLibcameraFormat(PixelFormat::kBgr8, uvc, &c));
  EXPECT_EQ(c.layout, SourceLayout::kYuyvToBgr);
  ASSERT_TRUE(ChooseLibcameraFormat(PixelFormat::kMono8, uvc, &c));
  EXPECT_EQ(c.layout, SourceLayout::kYuyvToMono);
  const std::vector<std::string> raw = {"SRGGB8", "SRGGB10"};
  ASSERT_TRUE(ChooseLibcameraFormat(PixelFormat::kBayerRG8, raw, &c));
  EXPECT_EQ(c.name, "SRGGB8");
  EXPECT_EQ(c.delivered, PixelFormat::kBayerRG8);
  EXPECT_FALSE(ChooseLibcameraFormat(PixelFormat::kBayerGB8, raw, &c));
}

TEST(LibcameraUtilTest, GainAndFrameDuration) {
  EXPECT_FLOAT_EQ(AnalogueGainOfDb(0), 1.0f);
  EXPECT_NEAR(AnalogueGainOfDb(6.0206), 2.0f, 1e-4);
  EXPECT_NEAR(AnalogueGainOfDb(20), 10.0f, 1e-4);
  EXPECT_FLOAT_EQ(AnalogueGainOfDb(-5), 1.0f);  // no attenuation
  for (double db : {0.0, 3.0, 12.5, 24.0}) {
    EXPECT_NEAR(DbOfAnalogueGain(AnalogueGainOfDb(db)), db, 1e-4);
  }
  EXPECT_EQ(DbOfAnalogueGain(0), 0.0);
  EXPECT_EQ(FrameDurationLimitsUs(30), (std::array<int64_t, 2>{33333, 33333}));
  EXPECT_EQ(FrameDurationLimitsUs(60.0), (std::array<int64_t, 2>{16667, 16667}));
  EXPECT_EQ(FrameDurationLimitsUs(0), (std::array<int64_t, 2>{0, 0}));
}

TEST(LibcameraSourceTest, UnknownCameraGivesOneClearError) {
  std::string error;
  const std::vector<std::string> ids = LibcameraCameraIds(&error);
  std::unique_ptr<StereoSource> source = NewLibcameraStereoSource();
  EXPECT_EQ(source->backend(), "libcamera");
  StereoSourceOptions options;
  options.backend = "libcamera";
  options.left_id = "no-such-camera";
  options.right_id = "1";
  const CaptureStatus status = source->Open(options);
  EXPECT_EQ(status.code, CaptureErrorCode::kError);
  if (error.empty()) {
    EXPECT_NE(status.message.find("left camera 'no-such-camera': no camera id matches"),
              std::string::npos)
        << status.message;
  }
  EXPECT_FALSE(source->Start().ok());
  EXPECT_FALSE(LibcameraVersion().empty());
}

}  // namespace
}  // namespace fathom
