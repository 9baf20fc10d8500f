#include "slam/feature/stereo_matcher.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>

namespace fathom {
namespace {

const char kAloe[] = "/usr/share/doc/opencv-doc/examples/data/aloeL.jpg";

// A textured image and a copy shifted by (dx, dy) pixels (sub-pixel, bilinear).
void MakePair(double dx, double dy, cv::Mat* left, cv::Mat* right) {
  cv::Mat image = cv::imread(kAloe, cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(image.empty()) << kAloe << ": cannot read (install opencv-doc)";
  cv::resize(image, *left, cv::Size(752, 480), 0, 0, cv::INTER_AREA);
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, dx, 0, 1, dy);
  cv::warpAffine(*left, *right, shift, left->size(), cv::INTER_CUBIC, cv::BORDER_REFLECT);
}

TEST(StereoMatcherTest, RecoversAConstantSubPixelDisparity) {
  cv::Mat left, right;
  MakePair(-12.4, 0.0, &left, &right);  // right image content 12.4 px to the left
  StereoFeatures frame;
  OrbOptions options;
  options.num_features = 1000;
  OrbExtractor extractor(options);
  extractor.Extract(left, &frame.left);
  extractor.Extract(right, &frame.right);
  const StereoGeometry geometry{400.0, 0.25, 0.0};  // d = 12.4 ⇒ depth 100/12.4 m
  StereoMatcher matcher(geometry);
  matcher.Match(&frame);
  ASSERT_EQ(frame.right_x.size(), frame.left.keypoints.size());
  EXPECT_GT(frame.num_matched, 0.6 * frame.left.size());
  int good = 0, matched = 0;
  double sum_error = 0.0;
  for (int i = 0; i < frame.left.size(); ++i) {
    if (!frame.HasDepth(i)) {
      EXPECT_EQ(frame.right_x[i], -1.0f);
      continue;
    }
    ++matched;
    const double disparity = frame.left.keypoints[i].x - frame.right_x[i];
    EXPECT_NEAR(frame.depth[i], 100.0 / disparity, 1e-3);
    if (std::abs(disparity - 12.4) < 1.0) {
      ++good;
      sum_error += std::abs(disparity - 12.4);
    }
  }
  EXPECT_EQ(matched, frame.num_matched);
  EXPECT_GT(good, 0.97 * matched);
  EXPECT_LT(sum_error / good, 0.15) << "mean sub-pixel error";
}

TEST(StereoMatcherTest, RespectsTheCxOffsetAndDepthRange) {
  cv::Mat left, right;
  MakePair(-30.0, 0.0, &left, &right);
  StereoFeatures frame;
  OrbExtractor extractor;
  extractor.Extract(left, &frame.left);
  extractor.Extract(right, &frame.right);
  // cx_left − cx_right = 20: a raw shift of 30 px is a disparity of 10 px.
  StereoMatcherOptions options;
  StereoMatcher matcher(StereoGeometry{400.0, 0.25, 20.0}, options);
  matcher.Match(&frame);
  ASSERT_GT(frame.num_matched, 100);
  int near_ten = 0;
  for (int i = 0; i < frame.left.size(); ++i) {
    if (frame.HasDepth(i) && std::abs(frame.depth[i] - 10.0f) < 0.5f) ++near_ten;
  }
  EXPECT_GT(near_ten, 0.95 * frame.num_matched);
  // Limiting the depth to 5 m (disparity ≥ 20 px) excludes every true match: what remains are
  // fewer, all inside the range.
  const int unlimited_matches = frame.num_matched;
  options.max_depth_m = 5.0;
  StereoMatcher limited(StereoGeometry{400.0, 0.25, 20.0}, options);
  limited.Match(&frame);
  EXPECT_LT(frame.num_matched, unlimited_matches / 2);
  for (int i = 0; i < frame.left.size(); ++i) {
    if (frame.HasDepth(i)) {
      EXPECT_LE(frame.depth[i], 5.0f);
    }
  }
}

TEST(MeasureRowDisparityTest, ReportsAVerticalMisalignment) {
  cv::Mat left, right;
  MakePair(-10.0, -3.0, &left, &right);
  OrbFeatures a, b;
  OrbExtractor extractor;
  extractor.Extract(left, &a);
  extractor.Extract(right, &b);
  const RowDisparityReport report = MeasureRowDisparity(a, b);
  EXPECT_GT(report.num_matches, 200);
  EXPECT_NEAR(report.median_px, 3.0, 0.5);
  EXPECT_LT(report.mad_px, 1.0);
  // A rectified pair reports ~0.
  MakePair(-10.0, 0.0, &left, &right);
  extractor.Extract(right, &b);
  extractor.Extract(left, &a);
  EXPECT_NEAR(MeasureRowDisparity(a, b).median_px, 0.0, 0.5);
}

}  // namespace
}  // namespace fathom
