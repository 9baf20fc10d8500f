#include "slam/base/image.h"

#include "slam/base/stereo_frame.h"

#include <gtest/gtest.h>

#include <vector>

namespace fathom {
namespace {

TEST(ImageTest, WrapLendsTheBufferWithoutCopying) {
  auto buffer = std::make_shared<std::vector<uint8_t>>(64 * 10, 7);
  std::weak_ptr<std::vector<uint8_t>> watch = buffer;
  Image image = Image::Wrap(buffer->data(), 60, 10, 64, PixelFormat::kBayerRG8, buffer);
  uint8_t* pixels = buffer->data();
  buffer.reset();
  EXPECT_FALSE(watch.expired());  // the image keeps the producer's buffer alive
  EXPECT_EQ(image.data(), pixels);
  cv::Mat mat = image.Mat();
  EXPECT_EQ(mat.data, pixels);
  EXPECT_EQ(mat.step[0], 64u);
  EXPECT_EQ(mat.cols, 60);
  Image copy = image;
  image = Image();
  EXPECT_FALSE(watch.expired());
  copy = Image();
  EXPECT_TRUE(watch.expired());  // released with the last copy
}

TEST(ImageTest, CloneOwnsItsPixels) {
  Image a = Image::Allocate(5, 4, PixelFormat::kRgb8);
  EXPECT_EQ(a.stride(), 15);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 15; ++x) a.row(y)[x] = static_cast<uint8_t>(y * 15 + x);
  Image b = a.Clone();
  EXPECT_NE(a.data(), b.data());
  a.row(2)[3] = 0;
  EXPECT_EQ(b.row(2)[3], 33);
  EXPECT_EQ(b.Mat().type(), CV_8UC3);
}

TEST(ImageTest, PixelFormatNamesRoundTrip) {
  for (PixelFormat f : {PixelFormat::kMono8, PixelFormat::kBayerRG8, PixelFormat::kBayerBG8,
                        PixelFormat::kRgb8, PixelFormat::kBgr8}) {
    PixelFormat parsed;
    ASSERT_TRUE(ParsePixelFormat(PixelFormatName(f), &parsed));
    EXPECT_EQ(parsed, f);
  }
  PixelFormat parsed;
  EXPECT_FALSE(ParsePixelFormat("Mono12", &parsed));
  EXPECT_TRUE(IsBayer(PixelFormat::kBayerRG8));
  EXPECT_FALSE(IsBayer(PixelFormat::kMono8));
}

TEST(StereoFrameTest, EmptyUntilBothImagesPresent) {
  StereoFrame frame;
  EXPECT_TRUE(frame.empty());
  frame.left = Image::Allocate(4, 4, PixelFormat::kMono8);
  EXPECT_TRUE(frame.empty());
  frame.right = Image::Allocate(4, 4, PixelFormat::kMono8);
  EXPECT_FALSE(frame.empty());
  EXPECT_EQ(frame.format(), PixelFormat::kMono8);
}

}  // namespace
}  // namespace fathom
