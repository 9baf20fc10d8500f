#include "slam/camera/rectification.h"

#include "slam/camera/remap_kernel.h"

#include <gtest/gtest.h>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <numbers>
#include <random>

namespace fathom {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

RigCalibration MakeRig(CameraModelType type, double convergence_deg) {
  RigCalibration rig;
  for (int i = 0; i < 2; ++i) {
    CameraModel& c = rig.cameras[i];
    if (type == CameraModelType::kPinholeRadtan) {
      c = CameraModel::Pinhole(1280, 1024, 1060.0 + 8 * i, 1058.0 + 8 * i, 645.0 - 6 * i,
                               515.0 + 4 * i);
      c.distortion = {-0.21 + 0.01 * i, 0.09, 0.0004, -0.0003, -0.01};
    } else {
      c = CameraModel::Pinhole(1280, 1024, 392.0 + 3 * i, 391.0 + 3 * i, 640.0 + 3 * i,
                               510.0 - 2 * i);
      c.type = CameraModelType::kFisheyeKb4;
      c.distortion = {0.03, -0.01, 0.002, -0.0005, 0.0};
    }
  }
  // Right camera 0.28 m to the right, yawed inwards by the convergence angle, slightly
  // pitched and rolled (a real rig is never exact).
  const Eigen::Matrix3d cam0_from_cam1_rotation =
      (Eigen::AngleAxisd(-convergence_deg * kDeg, Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(0.4 * kDeg, Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(0.3 * kDeg, Eigen::Vector3d::UnitZ()))
          .toRotationMatrix();
  const Rigid3d cam0_from_cam1(cam0_from_cam1_rotation, Eigen::Vector3d(0.28, 0.003, -0.002));
  rig.cam1_from_cam0 = cam0_from_cam1.Inverse();
  return rig;
}

// Points seen by both cameras, projected into the raw images, land on the same rectified row,
// with the disparity the rectified geometry predicts for their depth.
void CheckEpipolarGeometry(const RigCalibration& rig, double min_depth, double max_depth) {
  StereoRectifier rectifier;
  std::string error;
  ASSERT_TRUE(StereoRectifier::Create(rig, {}, &rectifier, &error)) << error;
  const RectifiedStereo& g = rectifier.Rectified(RectifiedResolution::kFull);
  EXPECT_NEAR(g.baseline_m, rig.BaselineM(), 1e-9);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> unit(-1.0, 1.0), depth(min_depth, max_depth);
  const Rigid3d rect1_from_rect0 = g.RectCam1FromRectCam0();
  int checked = 0;
  for (int k = 0; k < 4000 && checked < 300; ++k) {
    // A point in the rectified-left frame, inside the rectified left image.
    const double z = depth(rng);
    const Eigen::Vector3d p_rect0((unit(rng) * 0.5 * g.width) * z / g.focal_px,
                                  (unit(rng) * 0.5 * g.height) * z / g.focal_px, z);
    const Eigen::Vector3d p_cam0 = rectifier.RectFromCam(0).transpose() * p_rect0;
    const Eigen::Vector3d p_cam1 = rig.cam1_from_cam0 * p_cam0;
    Eigen::Vector2d raw0, raw1, rect0, rect1;
    if (!rig.cameras[0].Project(p_cam0, &raw0) || !rig.cameras[1].Project(p_cam1, &raw1)) continue;
    if (!rig.cameras[0].InImage(raw0) || !rig.cameras[1].InImage(raw1)) continue;
    ASSERT_TRUE(rectifier.RectifyPoint(0, raw0, &rect0));
    ASSERT_TRUE(rectifier.RectifyPoint(1, raw1, &rect1));
    EXPECT_NEAR(rect0.y(), rect1.y(), 1e-4);
    const double disparity = (rect0.x() - g.cx[0]) - (rect1.x() - g.cx[1]);
    EXPECT_NEAR(disparity, g.focal_px * g.baseline_m / z, 1e-4);
    // The right camera in the rectified frame agrees.
    const Eigen::Vector3d p_rect1 = rect1_from_rect0 * p_rect0;
    EXPECT_NEAR(rect1.x(), g.focal_px * p_rect1.x() / p_rect1.z() + g.cx[1], 1e-4);
    ++checked;
  }
  EXPECT_GE(checked, 100) << "too few points in both images";
}

TEST(StereoRectifierTest, ParallelPinholeRig) {
  const RigCalibration rig = MakeRig(CameraModelType::kPinholeRadtan, 0.0);
  CheckEpipolarGeometry(rig, 1.0, 6.0);
  StereoRectifier rectifier;
  ASSERT_TRUE(StereoRectifier::Create(rig, {}, &rectifier, nullptr));
  EXPECT_NEAR(rectifier.Rectified(RectifiedResolution::kFull).CxOffsetPx(), 0.0, 20.0);
}

TEST(StereoRectifierTest, ConvergentPinholeRig) {
  const RigCalibration rig = MakeRig(CameraModelType::kPinholeRadtan, 22.0);
  EXPECT_NEAR(rig.ConvergenceRad(), 22.0 * kDeg, 0.01);
  CheckEpipolarGeometry(rig, 0.5, 3.0);
  StereoRectifier rectifier;
  ASSERT_TRUE(StereoRectifier::Create(rig, {}, &rectifier, nullptr));
  // Each rectified image is centred on its own axis: ±11° apart, f·tan(11°) each side.
  const RectifiedStereo& g = rectifier.Rectified(RectifiedResolution::kFull);
  // (Not exactly: the baseline is not perpendicular to the axes, which tilts both by ~0.4°.)
  EXPECT_NEAR(g.CxOffsetPx(), -2.0 * g.focal_px * std::tan(11.0 * kDeg), 25.0);
}

TEST(StereoRectifierTest, ConvergentFisheyeRig) {
  const RigCalibration rig = MakeRig(CameraModelType::kFisheyeKb4, 22.0);
  CheckEpipolarGeometry(rig, 0.5, 3.0);
}

TEST(StereoRectifierTest, RemapTablesAgreeWithRectifyPoint) {
  for (double convergence : {0.0, 22.0}) {
    for (CameraModelType type : {CameraModelType::kPinholeRadtan, CameraModelType::kFisheyeKb4}) {
      const RigCalibration rig = MakeRig(type, convergence);
      StereoRectifier rectifier;
      RectificationOptions options;
      options.tracking_scale = 0.5;
      ASSERT_TRUE(StereoRectifier::Create(rig, options, &rectifier, nullptr));
      for (int cam = 0; cam < 2; ++cam) {
        for (RectifiedResolution res :
             {RectifiedResolution::kFull, RectifiedResolution::kTracking}) {
          // A small bright blob in the raw image shows up where RectifyPoint puts its centre.
          cv::Mat raw(1024, 1280, CV_8UC1, cv::Scalar(0));
          const Eigen::Vector2d blob(600.0 + 40 * cam, 480.0);
          cv::circle(raw, cv::Point(600 + 40 * cam, 480), 4, cv::Scalar(255), cv::FILLED);
          cv::GaussianBlur(raw, raw, cv::Size(9, 9), 2.0);
          cv::Mat rectified;
          ASSERT_TRUE(rectifier.Rectify(cam, raw, &rectified, res));
          const RectifiedStereo& g = rectifier.Rectified(res);
          ASSERT_EQ(rectified.cols, g.width);
          ASSERT_EQ(rectified.rows, g.height);
          const cv::Moments m = cv::moments(rectified);
          ASSERT_GT(m.m00, 0.0);
          Eigen::Vector2d expected;
          ASSERT_TRUE(rectifier.RectifyPoint(cam, blob, &expected, res));
          EXPECT_NEAR(m.m10 / m.m00, expected.x(), 0.25) << "cam " << cam;
          EXPECT_NEAR(m.m01 / m.m00, expected.y(), 0.25) << "cam " << cam;
        }
      }
      const RectifiedStereo& t = rectifier.Rectified(RectifiedResolution::kTracking);
      EXPECT_EQ(t.width, 640);
      EXPECT_EQ(t.height, 512);
    }
  }
}

// The grey kernel (RemapGrey) against cv::remap on the same tables, which the colour path
// still uses: bit-identical on noise (where any tap or weight mistake shows), with a raw image
// whose rows are padded (stride ≠ width), on rigs whose rectified images have black regions.
void ExpectGreyRemapMatchesCvRemap(const RigCalibration& rig) {
  const cv::Size size(rig.cameras[0].width, rig.cameras[0].height);
  cv::Mat padded(size.height, size.width + 24, CV_8UC1);
  cv::randu(padded, cv::Scalar(0), cv::Scalar(256));
  const cv::Mat raw = padded(cv::Rect(8, 0, size.width, size.height));
  ASSERT_NE(raw.step[0], static_cast<size_t>(raw.cols));
  cv::Mat colour;
  cv::merge(std::vector<cv::Mat>{raw, raw, raw}, colour);
  StereoRectifier rectifier;
  RectificationOptions options;
  options.tracking_scale = 0.6;
  options.fisheye_hfov_deg = 120.0;
  ASSERT_TRUE(StereoRectifier::Create(rig, options, &rectifier, nullptr));
  for (int cam = 0; cam < 2; ++cam) {
    for (RectifiedResolution res : {RectifiedResolution::kFull, RectifiedResolution::kTracking}) {
      cv::Mat grey_out, colour_out, channels[3];
      ASSERT_TRUE(rectifier.Rectify(cam, raw, &grey_out, res));
      ASSERT_TRUE(rectifier.Rectify(cam, colour, &colour_out, res));
      cv::split(colour_out, channels);
      ASSERT_EQ(grey_out.size(), channels[0].size());
      EXPECT_EQ(cv::norm(grey_out, channels[0], cv::NORM_INF), 0.0) << "cam " << cam;
      EXPECT_GT(cv::countNonZero(grey_out), grey_out.total() / 2);
    }
  }
}

TEST(StereoRectifierTest, GreyRemapMatchesCvRemapBitForBit) {
  for (double convergence : {0.0, 22.0}) {
    for (CameraModelType type : {CameraModelType::kPinholeRadtan, CameraModelType::kFisheyeKb4}) {
      SCOPED_TRACE(testing::Message() << "convergence " << convergence << " fisheye "
                                      << (type == CameraModelType::kFisheyeKb4));
      ExpectGreyRemapMatchesCvRemap(MakeRig(type, convergence));
    }
  }
}

TEST(StereoRectifierTest, OutputSizeAndWrongInput) {
  const RigCalibration rig = MakeRig(CameraModelType::kPinholeRadtan, 0.0);
  RectificationOptions options;
  options.output_width = 960;
  options.output_height = 768;
  StereoRectifier rectifier;
  ASSERT_TRUE(StereoRectifier::Create(rig, options, &rectifier, nullptr));
  const RectifiedStereo& g = rectifier.Rectified(RectifiedResolution::kFull);
  EXPECT_EQ(g.width, 960);
  EXPECT_NEAR(g.focal_px, 0.75 * 1064.0, 5.0);
  cv::Mat wrong(480, 640, CV_8UC1), out;
  EXPECT_FALSE(rectifier.Rectify(0, wrong, &out));
  EXPECT_TRUE(out.empty());
}

// The remap's interior loop, baseline and AVX2 builds (Rectify runs the widest the CPU has),
// against the bilinear formula on random taps and fractions.
TEST(StereoRectifierTest, RemapLoopIsTheSameOnEveryInstructionSet) {
  const int w = 300, h = 200, n = 1000;
  cv::Mat raw(h, w, CV_8UC1);
  cv::randu(raw, cv::Scalar(0), cv::Scalar(256));
  std::vector<uint8_t> pairs(static_cast<size_t>(2 * w) * (h - 1) + 16);
  for (int y = 0; y + 1 < h; ++y) {
    for (int x = 0; x < w; ++x) {
      pairs[static_cast<size_t>(y) * 2 * w + 2 * x] = raw.at<uint8_t>(y, x);
      pairs[static_cast<size_t>(y) * 2 * w + 2 * x + 1] = raw.at<uint8_t>(y + 1, x);
    }
  }
  std::mt19937 rng(3);
  std::vector<int16_t> m(2 * n);
  std::vector<uint16_t> f(n);
  std::vector<uint8_t> expected(n);
  for (int u = 0; u < n; ++u) {
    const int x = static_cast<int>(rng() % (w - 1)), y = static_cast<int>(rng() % (h - 1));
    const int fx = static_cast<int>(rng() % 32), fy = static_cast<int>(rng() % 32);
    m[2 * u] = static_cast<int16_t>(x);
    m[2 * u + 1] = static_cast<int16_t>(y);
    f[u] = static_cast<uint16_t>(fy * 32 + fx);
    const int top = raw.at<uint8_t>(y, x) * (32 - fx) + raw.at<uint8_t>(y, x + 1) * fx;
    const int bottom = raw.at<uint8_t>(y + 1, x) * (32 - fx) + raw.at<uint8_t>(y + 1, x + 1) * fx;
    expected[u] = static_cast<uint8_t>((top * (32 - fy) + bottom * fy + 512) >> 10);
  }
  int checked = 0;
  auto check = [&](auto loop, const char* name) {
    std::vector<uint8_t> out(n + 16, 0);
    const int done = loop(pairs.data(), 2 * w, m.data(), f.data(), 0, n, out.data());
    EXPECT_GT(done, n - 16) << name;
    EXPECT_LE(done, n) << name;
    for (int u = 0; u < done; ++u) ASSERT_EQ(out[u], expected[u]) << name << " pixel " << u;
    ++checked;
  };
#if CV_SIMD128
  check(remap::baseline::RemapInteriorRun, "baseline");
#endif
  if (remap::avx2::Available()) check(remap::avx2::RemapInteriorRun, "avx2");
#if CV_SIMD128
  EXPECT_GE(checked, 1);
#endif
}

// Rectify writes into a view of the right size in place (how StereoFrontEnd has it rectify
// straight into a pyramid's level 0), with the same pixels as into an image of its own.
TEST(StereoRectifierTest, RectifiesIntoAViewInPlace) {
  StereoRectifier rectifier;
  ASSERT_TRUE(StereoRectifier::Create(MakeRig(CameraModelType::kPinholeRadtan, 0.0), {}, &rectifier,
                                      nullptr));
  cv::Mat raw(1024, 1280, CV_8UC1);
  cv::randu(raw, cv::Scalar(0), cv::Scalar(256));
  cv::Mat own, buffer(1100, 1280, CV_8UC1, cv::Scalar(0));
  ASSERT_TRUE(rectifier.Rectify(0, raw, &own));
  cv::Mat view = buffer(cv::Rect(0, 0, 1280, 1024));
  const uint8_t* data = view.data;
  ASSERT_TRUE(rectifier.Rectify(0, raw, &view));
  EXPECT_EQ(view.data, data);
  EXPECT_EQ(cv::norm(buffer(cv::Rect(0, 0, 1280, 1024)), own, cv::NORM_INF), 0.0);
}

TEST(StereoRectifierTest, RejectsRigsItCannotRectify) {
  RigCalibration rig = MakeRig(CameraModelType::kPinholeRadtan, 0.0);
  rig.cam1_from_cam0 = Rigid3d::Identity();
  StereoRectifier rectifier;
  std::string error;
  EXPECT_FALSE(StereoRectifier::Create(rig, {}, &rectifier, &error));
  EXPECT_NE(error.find("baseline"), std::string::npos) << error;
  rig = MakeRig(CameraModelType::kPinholeRadtan, 0.0);
  RectificationOptions options;
  options.tracking_scale = 1.5;
  EXPECT_FALSE(StereoRectifier::Create(rig, options, &rectifier, &error));
  EXPECT_NE(error.find("tracking_scale"), std::string::npos) << error;
}

}  // namespace
}  // namespace fathom
