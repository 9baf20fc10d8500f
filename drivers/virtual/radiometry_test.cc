// Radiometry of the renderer: a linear sensor that clips, gains, and blurs along the motion.
#include "drivers/virtual/renderer.h"

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <utility>
#include <vector>

namespace fathom {
namespace {

constexpr int kWidth = 752;
constexpr int kHeight = 480;
constexpr double kPlaneDistanceM = 2.0;
constexpr double kSpeedMps = 0.5;

// A wall 2 m in front of the rig (world x = 2), painted with `texture`; the rig slides to its
// right (world −y) at 0.5 m/s after a 1 s ramp, without shake.
std::shared_ptr<Scene> WallScene(const cv::Mat& texture, float tint) {
  auto scene = std::make_shared<Scene>();
  scene->textures = {std::make_shared<Texture>(Texture::FromMat(texture, 512))};
  ScenePiece wall;
  wall.origin = Eigen::Vector3d(kPlaneDistanceM, -20.0, -3.0);
  wall.edge_u = Eigen::Vector3d(0, 30.0, 0);
  wall.edge_v = Eigen::Vector3d(0, 0, 6.0);
  wall.texel_m = 0.001;
  wall.tint = Eigen::Vector3f::Constant(tint);
  scene->pieces = {wall};
  scene->light.background = Eigen::Vector3f::Zero();
  scene->path.waypoints = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, -10.0, 0)};
  scene->path.orientation = PathSpec::Orientation::kWaypoints;
  scene->path.yaw_pitch_roll_deg.assign(2, Eigen::Vector3d::Zero());  // looking along +x
  scene->path.speed_mps = kSpeedMps;
  scene->path.ramp_s = 1.0;
  scene->path.shake_translation_m = 0.0;
  scene->path.shake_rotation_deg = 0.0;
  scene->rig.width = kWidth;
  scene->rig.height = kHeight;
  return scene;
}

double CentreMean(const Image& image) {
  return cv::mean(image.Mat()(cv::Rect(kWidth / 2 - 60, kHeight / 2 - 60, 120, 120)))[0];
}

class RadiometryTest : public ::testing::Test {
 protected:
  RadiometryTest() : renderer_(WallScene(cv::Mat(64, 64, CV_8UC1, cv::Scalar(200)), 0.5f)) {}
  Image Render(double exposure_us, double gain_db, uint64_t seed = 1) {
    ExposureSettings settings;
    settings.exposure_us = exposure_us;
    settings.gain_db = gain_db;
    return renderer_.Render(0, 0.0, settings, seed);  // at rest at t = 0
  }
  RigRenderer renderer_;
};

TEST_F(RadiometryTest, DoublingExposureDoublesTheUnsaturatedSignal) {
  // Radiance 200/255 · 0.5 ≈ 0.39: at 2 ms about 2000 e⁻ (51 DN) in the centre.
  const double single = CentreMean(Render(2000, 0, 1));
  const double twice = CentreMean(Render(4000, 0, 2));
  EXPECT_GT(single, 30.0);
  EXPECT_LT(twice, 200.0);
  // 14 400 pixels with σ ≈ 1.2 DN: the mean is good to 0.01 DN; quantisation adds ±0.5.
  EXPECT_NEAR(twice / single, 2.0, 0.03);
}

TEST_F(RadiometryTest, GainScalesAndNoiseFollowsShotNoise) {
  const double base = CentreMean(Render(2000, 0));
  const double gained = CentreMean(Render(2000, 6.0206));
  EXPECT_NEAR(gained / base, 2.0, 0.03);
  // Shot noise: σ_e = sqrt(e), so σ_DN = sqrt(DN · 255/full_well) at 0 dB.
  const Image image = Render(2000, 0);
  cv::Scalar mean, stddev;
  cv::meanStdDev(image.Mat()(cv::Rect(kWidth / 2 - 60, kHeight / 2 - 60, 120, 120)), mean, stddev);
  const double expected = std::sqrt(mean[0] * 255.0 / 10000.0 + std::pow(5.0 * 255 / 10000, 2));
  EXPECT_NEAR(stddev[0], std::sqrt(expected * expected + 1.0 / 12.0), 0.25 * expected);
}

TEST_F(RadiometryTest, SaturationClipsAtFullWell) {
  const Image image = Render(40000, 0);  // 20× the exposure above: far beyond the full well
  double min_value, max_value;
  cv::minMaxLoc(image.Mat()(cv::Rect(kWidth / 2 - 60, kHeight / 2 - 60, 120, 120)), &min_value,
                &max_value);
  EXPECT_EQ(min_value, 255.0);
  EXPECT_EQ(max_value, 255.0);
  // And gain cannot push a clipped sensor further, nor wrap around.
  EXPECT_EQ(CentreMean(Render(40000, 12)), 255.0);
}

TEST_F(RadiometryTest, VignettingDarkensTheCorners) {
  const Image image = Render(3000, 0);
  const double corner = cv::mean(image.Mat()(cv::Rect(0, 0, 40, 40)))[0];
  EXPECT_LT(corner, 0.97 * CentreMean(image));
  EXPECT_GT(corner, 0.6 * CentreMean(image));
}

// Spread (in pixels) of the strongest rising edge of the mean row profile, as the standard
// deviation of the edge's derivative.
double EdgeSpread(const Image& image) {
  std::vector<double> profile(kWidth, 0.0);
  for (int y = kHeight / 2 - 40; y < kHeight / 2 + 40; ++y) {
    for (int x = 0; x < kWidth; ++x) profile[x] += image.row(y)[x];
  }
  int best = 0;
  double best_step = 0.0;
  for (int x = 100; x < kWidth - 100; ++x) {
    if (profile[x + 1] - profile[x] > best_step) {
      best_step = profile[x + 1] - profile[x];
      best = x;
    }
  }
  double sum = 0, sum_x = 0, sum_xx = 0;
  for (int x = best - 15; x <= best + 15; ++x) {
    const double d = std::max(0.0, profile[x + 1] - profile[x]);
    sum += d;
    sum_x += d * x;
    sum_xx += d * x * x;
  }
  const double mean = sum_x / sum;
  return std::sqrt(sum_xx / sum - mean * mean);
}

TEST(RadiometryBlurTest, BlurLengthIsSpeedTimesExposureOverGsd) {
  cv::Mat stripes(512, 512, CV_8UC1, cv::Scalar(0));
  for (int x = 0; x < 512; ++x) {
    if ((x / 64) % 2 == 0) stripes.col(x).setTo(255);  // 128 mm period on the wall
  }
  SensorModel sensor;
  sensor.noise = false;
  sensor.vignetting = 0.0;
  RigRenderer renderer(WallScene(stripes, 0.1f), sensor);
  ExposureSettings settings;
  settings.exposure_us = 30000;
  const double f = renderer.Calibration().cameras[0].fx;
  const double gsd = kPlaneDistanceM / f;
  const double expected_px = kSpeedMps * settings.exposure_us * 1e-6 / gsd;  // v·t/GSD ≈ 3.7
  EXPECT_NEAR(renderer.BlurPixels(0, 8.0, settings.exposure_us), expected_px, 0.05 * expected_px);
  const double sharp = EdgeSpread(renderer.Render(0, 0.0, settings, 1));   // at rest
  const double moving = EdgeSpread(renderer.Render(0, 8.0, settings, 1));  // cruising
  // A box of length B adds B²/12 to the edge's variance.
  const double measured_px = std::sqrt(12.0 * (moving * moving - sharp * sharp));
  EXPECT_NEAR(measured_px, expected_px, 0.2 * expected_px)
      << "sharp spread " << sharp << " px, moving " << moving << " px";
}

// Blur along each pixel's motion (one render) matches blur by whole sub-frames along the path
// (K renders): the same edge spread, and nearly the same pixels.
TEST(RadiometryBlurTest, PixelMotionBlurMatchesSubframeBlur) {
  cv::Mat stripes(512, 512, CV_8UC1, cv::Scalar(0));
  for (int x = 0; x < 512; ++x) {
    if ((x / 64) % 2 == 0) stripes.col(x).setTo(255);
  }
  SensorModel sensor;
  sensor.noise = false;
  sensor.vignetting = 0.0;
  SensorModel subframes = sensor;
  subframes.motion_blur = SensorModel::MotionBlur::kSubframes;
  RigRenderer fast(WallScene(stripes, 0.1f), sensor);
  RigRenderer exact(WallScene(stripes, 0.1f), subframes);
  ExposureSettings settings;
  settings.exposure_us = 30000;
  const Image a = fast.Render(0, 8.0, settings, 1);
  const Image b = exact.Render(0, 8.0, settings, 1);
  const double spread_a = EdgeSpread(a), spread_b = EdgeSpread(b);
  EXPECT_NEAR(spread_a, spread_b, 0.1 * spread_b);
  // Within the blur length of the image border the pixel-motion samples stop at the border
  // (the sharp frame has nothing beyond it): compare the interior.
  const cv::Rect interior(8, 8, kWidth - 16, kHeight - 16);
  cv::Mat difference;
  cv::absdiff(a.Mat()(interior), b.Mat()(interior), difference);
  EXPECT_LT(cv::mean(difference)[0], 1.0);
  // At the stripes' edges the two sample the motion differently (K samples ≤ 1 px apart vs
  // 0.5 px apart): a tenth of the edge's step at most.
  double worst = 0.0, dark = 0.0, bright = 0.0;
  cv::minMaxLoc(difference, nullptr, &worst);
  cv::minMaxLoc(b.Mat()(interior), &dark, &bright);
  EXPECT_GT(bright - dark, 100.0);
  EXPECT_LE(worst, 0.1 * (bright - dark));
  // And the motion really blurs: the sharp frame at rest has a much narrower edge.
  EXPECT_GT(spread_a, 1.5 * EdgeSpread(fast.Render(0, 0.0, settings, 1)));
}

// A Bayer frame is rendered as the mosaic itself (one channel a pixel): each photosite holds
// its colour of the RGB frame of the same pose, for all four Bayer orders.
TEST(RadiometryBayerTest, MosaicPhotositesHoldTheirChannelOfTheColourFrame) {
  cv::Mat colour(256, 256, CV_8UC3);
  cv::randu(colour, cv::Scalar::all(0), cv::Scalar::all(255));
  SensorModel sensor;
  sensor.noise = false;
  RigRenderer renderer(WallScene(colour, 0.9f), sensor);
  ExposureSettings settings;
  settings.exposure_us = 3000;
  settings.format = PixelFormat::kRgb8;
  const Image rgb = renderer.Render(0, 0.0, settings, 1);  // at rest: no blur
  const cv::Mat rgb_mat = rgb.Mat();
  // RGGB, GRBG, GBRG, BGGR: the channel (R 0, G 1, B 2) of (even, even), (odd, even) ...
  const std::pair<PixelFormat, std::array<int, 4>> orders[] = {
      {PixelFormat::kBayerRG8, {0, 1, 1, 2}},
      {PixelFormat::kBayerGR8, {1, 0, 2, 1}},
      {PixelFormat::kBayerGB8, {1, 2, 0, 1}},
      {PixelFormat::kBayerBG8, {2, 1, 1, 0}}};
  for (const auto& [format, channels] : orders) {
    settings.format = format;
    const Image mosaic_image = renderer.Render(0, 0.0, settings, 1);
    const cv::Mat mosaic = mosaic_image.Mat();
    int worst = 0;
    double spread = 0.0;  // the colour frame's channels differ, so a wrong channel shows
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x) {
        const cv::Vec3b pixel = rgb_mat.at<cv::Vec3b>(y, x);
        const int ch = channels[((y & 1) << 1) | (x & 1)];
        worst = std::max(worst, std::abs(mosaic.at<uint8_t>(y, x) - pixel[ch]));
        spread += std::abs(pixel[0] - pixel[1]) + std::abs(pixel[1] - pixel[2]);
      }
    }
    EXPECT_LE(worst, 1) << "format " << static_cast<int>(format);
    EXPECT_GT(spread / (kWidth * kHeight), 10.0);
  }
}

}  // namespace
}  // namespace fathom
