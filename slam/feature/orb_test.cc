#include "slam/feature/orb.h"

#include "slam/feature/fast.h"
#include "slam/feature/stereo_front_end.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

namespace fathom {
namespace {

const char kBrick[] = "/usr/lib/python3/dist-packages/skimage/data/brick.png";
const char kAloe[] = "/usr/share/doc/opencv-doc/examples/data/aloeL.jpg";

cv::Mat LoadGray(const std::string& path, cv::Size size = {}) {
  cv::Mat image = cv::imread(path, cv::IMREAD_GRAYSCALE);
  if (image.empty()) {
    ADD_FAILURE() << path << ": cannot read (install opencv-doc and python3-skimage)";
    return image;
  }
  if (size.area() > 0) cv::resize(image, image, size, 0, 0, cv::INTER_AREA);
  return image;
}

TEST(HammingDistanceTest, CountsDifferingBits) {
  OrbDescriptor a{}, b{};
  EXPECT_EQ(HammingDistance(a, b), 0);
  b[0] = 0x0F;
  b[31] = 0x80;
  EXPECT_EQ(HammingDistance(a, b), 5);
  a.fill(0xFF);
  EXPECT_EQ(HammingDistance(a, b), 251);
}

TEST(ImagePyramidTest, LevelSizesAndScales) {
  cv::Mat image(1024, 1280, CV_8UC1, cv::Scalar(7));
  ImagePyramid pyramid;
  pyramid.Build(image, 8, 1.2f);
  ASSERT_EQ(pyramid.num_levels(), 8);
  EXPECT_EQ(pyramid.level(0).size(), image.size());
  EXPECT_EQ(pyramid.level(1).size(), cv::Size(1067, 853));
  EXPECT_NEAR(pyramid.scale(7), std::pow(1.2, 7), 1e-4);
  EXPECT_EQ(pyramid.level(7).at<uint8_t>(10, 10), 7);
  // All levels share one stride (one buffer), and a rebuild reuses it.
  const uint8_t* data = pyramid.level(3).data;
  EXPECT_EQ(pyramid.level(3).step[0], pyramid.level(0).step[0]);
  pyramid.Build(image, 8, 1.2f);
  EXPECT_EQ(pyramid.level(3).data, data);
}

// The default 1.2 scale has its own resampler: each level must stay within a grey level of
// cv::resize (INTER_LINEAR) of the level above, on a real image and at sizes whose rows and
// columns are not multiples of the vector width.
TEST(ImagePyramidTest, SixFifthsResamplerMatchesCvResize) {
  for (const cv::Size size : {cv::Size(1280, 1024), cv::Size(641, 333)}) {
    const cv::Mat image = LoadGray(kAloe, size);
    ASSERT_FALSE(image.empty());
    ImagePyramid pyramid;
    pyramid.Build(image, 8, 1.2f);
    for (int l = 1; l < 8; ++l) {
      cv::Mat expected;  // the pyramid's level sizes and geometry: fx = 1 / 1.2, not the size ratio
      const double inv_scale = 1.0 / 1.2f;
      cv::resize(pyramid.level(l - 1), expected, cv::Size(), inv_scale, inv_scale,
                 cv::INTER_LINEAR);
      ASSERT_EQ(expected.size(), pyramid.level(l).size()) << size << " level " << l;
      cv::Mat diff;
      cv::absdiff(expected, pyramid.level(l), diff);
      double max_diff = 0.0;
      cv::minMaxLoc(diff, nullptr, &max_diff);
      EXPECT_LE(max_diff, 1.0) << size << " level " << l;
      EXPECT_LT(cv::mean(diff)[0], 0.4) << size << " level " << l;
    }
  }
}

// Every build of the 6/5 resampler (16, 32 and 64 bytes a vector) gives the baseline's bytes,
// on sizes whose rows end at every phase of the vector loops.
TEST(ImagePyramidTest, SixFifthsResamplerIsTheSameOnEveryInstructionSet) {
  using Downscale = void (*)(const cv::Mat&, uint8_t*, cv::Mat*);
  const std::pair<bool, Downscale> builds[2] = {
      {fast::avx2::Available(), fast::avx2::DownscaleSixFifths},
      {fast::avx512::Available(), fast::avx512::DownscaleSixFifths}};
  int builds_run = 0;
  for (const auto& [available, downscale] : builds) {
    if (!available) continue;
    ++builds_run;
    for (const cv::Size size : {cv::Size(1280, 1024), cv::Size(641, 333), cv::Size(97, 61)}) {
      const cv::Mat image = LoadGray(kAloe, size);
      ASSERT_FALSE(image.empty());
      const cv::Size out_size(cvRound(size.width / 1.2), cvRound(size.height / 1.2));
      // Output rows in a wider buffer (as in the pyramid), written up to 4 bytes past.
      cv::Mat buffer_a(out_size.height + 1, out_size.width + 64, CV_8UC1, cv::Scalar(0));
      cv::Mat buffer_b = buffer_a.clone();
      cv::Mat a = buffer_a(cv::Rect({0, 0}, out_size)), b = buffer_b(cv::Rect({0, 0}, out_size));
      std::vector<uint8_t> row(size.width + 64);
      fast::baseline::DownscaleSixFifths(image, row.data(), &a);
      downscale(image, row.data(), &b);
      EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0) << size;
    }
  }
  if (builds_run == 0) GTEST_SKIP() << "no wide build in this binary or on this CPU";
}

// The BRIEF patch smoothing: every build against six rounds of rounding averages per axis
// written out pixel by pixel.
TEST(OrbExtractorTest, PatchSmoothingIsTheSameOnEveryInstructionSet) {
  cv::Mat image(96, 128, CV_8UC1);
  cv::randu(image, cv::Scalar(0), cv::Scalar(256));
  constexpr int kSide = fast::kBriefPatchSide, kStride = fast::kBriefPatchStride;
  constexpr int kRadius = (kSide - 1) / 2;
  auto chain = [](const int* v) {  // six rounds of (a + b + 1) / 2 over 7 values
    int a[7];
    std::copy(v, v + 7, a);
    for (int round = 0; round < 6; ++round) {
      for (int k = 0; k + 1 < 7 - round; ++k) a[k] = (a[k] + a[k + 1] + 1) >> 1;
    }
    return a[0];
  };
  for (const cv::Point c : {cv::Point(40, 30), cv::Point(61, 47), cv::Point(77, 55)}) {
    const uint8_t* center = image.ptr<uint8_t>(c.y) + c.x;
    const int stride = static_cast<int>(image.step[0]);
    int rows[kSide + 6][kStride];
    for (int y = 0; y < kSide + 6; ++y) {
      for (int x = 0; x < kStride; ++x) {
        int v[7];
        for (int k = 0; k < 7; ++k) v[k] = center[(y - kRadius - 3) * stride + x - kRadius - 3 + k];
        rows[y][x] = chain(v);
      }
    }
    uint8_t expected[kSide * kStride];
    for (int y = 0; y < kSide; ++y) {
      for (int x = 0; x < kStride; ++x) {
        int v[7];
        for (int k = 0; k < 7; ++k) v[k] = rows[y + k][x];
        expected[y * kStride + x] = static_cast<uint8_t>(chain(v));
      }
    }
    uint8_t baseline[kSide * kStride], dispatched[kSide * kStride];
    fast::baseline::SmoothPatchBinomial7(center, stride, baseline);
    fast::SmoothPatchBinomial7(center, stride, dispatched);
    EXPECT_TRUE(std::equal(expected, expected + sizeof(expected), baseline)) << "baseline";
    EXPECT_TRUE(std::equal(expected, expected + sizeof(expected), dispatched)) << "dispatched";
    if (fast::avx2::Available()) {
      uint8_t wide[kSide * kStride];
      fast::avx2::SmoothPatchBinomial7(center, stride, wide);
      EXPECT_TRUE(std::equal(expected, expected + sizeof(expected), wide)) << "avx2";
    }
  }
}

TEST(OrbExtractorTest, LevelTargetsSumToTheCount) {
  OrbOptions options;
  options.num_features = 1000;
  OrbExtractor extractor(options);
  int sum = 0;
  for (int t : extractor.LevelTargets()) sum += t;
  EXPECT_EQ(sum, 1000);
  EXPECT_GT(extractor.LevelTargets()[0], extractor.LevelTargets()[7]);
}

TEST(OrbExtractorTest, ReachesTheTargetEvenlyAndDeterministically) {
  const cv::Mat image = LoadGray(kAloe, {1280, 1024});
  ASSERT_FALSE(image.empty());
  OrbOptions options;
  options.num_features = 1500;
  OrbExtractor extractor(options);
  OrbFeatures a, b;
  extractor.Extract(image, &a);
  EXPECT_GE(a.size(), 1400);
  EXPECT_LE(a.size(), 1500);
  ASSERT_EQ(a.descriptors.size(), a.keypoints.size());
  // Every level contributes, and keypoints sit within 0.49 level pixels of a level pixel
  // (sub-pixel refinement), most of them off it.
  std::vector<int> per_level(8, 0);
  int off_grid = 0;
  for (const Keypoint& kp : a.keypoints) {
    ++per_level[kp.level];
    const float s = a.pyramid.scale(kp.level);
    const float lx = (kp.x + 0.5f) / s - 0.5f, ly = (kp.y + 0.5f) / s - 0.5f;
    EXPECT_LE(std::abs(lx - std::round(lx)), 0.491f);
    EXPECT_LE(std::abs(ly - std::round(ly)), 0.491f);
    off_grid += std::abs(lx - std::round(lx)) > 1e-3f || std::abs(ly - std::round(ly)) > 1e-3f;
    EXPECT_GE(kp.angle_rad, 0.0f);
    EXPECT_LT(kp.angle_rad, 2.0f * std::numbers::pi_v<float>);
  }
  for (int l = 0; l < 8; ++l) EXPECT_GT(per_level[l], 0) << "level " << l;
  EXPECT_GT(off_grid, a.size() / 2);
  // Without the refinement, every keypoint is on its level's grid.
  OrbOptions on_grid = options;
  on_grid.subpixel = false;
  OrbExtractor grid_extractor(on_grid);
  OrbFeatures g;
  grid_extractor.Extract(image, &g);
  ASSERT_EQ(g.size(), a.size());
  for (int i = 0; i < g.size(); ++i) {
    const float s = g.pyramid.scale(g.keypoints[i].level);
    const float lx = (g.keypoints[i].x + 0.5f) / s - 0.5f;
    EXPECT_NEAR(lx, std::round(lx), 1e-3);
    EXPECT_NEAR(g.keypoints[i].x, a.keypoints[i].x, 0.5f * s);
  }
  // Spatially even: most blocks of an 8×8 grid hold features.
  int occupied = 0;
  std::vector<int> blocks(64, 0);
  for (const Keypoint& kp : a.keypoints) {
    ++blocks[static_cast<int>(kp.y / 128) * 8 + static_cast<int>(kp.x / 160)];
  }
  for (int c : blocks) occupied += c > 0;
  EXPECT_GE(occupied, 60);
  for (int c : blocks) EXPECT_LT(c, 3 * 1500 / 64) << "a block holds too many features";
  // The same input gives the same output, also from a fresh extractor.
  OrbExtractor other(options);
  other.Extract(image, &b);
  ASSERT_EQ(a.size(), b.size());
  for (int i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a.keypoints[i].x, b.keypoints[i].x);
    EXPECT_EQ(a.keypoints[i].y, b.keypoints[i].y);
    EXPECT_EQ(a.keypoints[i].angle_rad, b.keypoints[i].angle_rad);
    EXPECT_EQ(a.descriptors[i], b.descriptors[i]);
  }
}

// A lone dot on a flat background is a FAST corner whose score is its contrast: the largest
// threshold at which the 16-pixel circle still forms a 9-arc. Dots below the high first-pass
// threshold, below the normal one and of either polarity must all be found, each exactly once.
TEST(OrbExtractorTest, FastScoreIsTheLargestPassingThreshold) {
  cv::Mat image(240, 320, CV_8UC1, cv::Scalar(100));
  const int contrast[6] = {-90, -60, -30, 12, 35, 100};  // centre minus background
  for (int i = 0; i < 6; ++i)
    image.at<uint8_t>(60 + 100 * (i / 3), 60 + 100 * (i % 3)) =
        static_cast<uint8_t>(100 + contrast[i]);
  // 200 features: cells of 17 px, one search at the normal threshold; 20 features: cells of
  // 54 px, the whole image at the high threshold first, then the cells it left empty.
  for (const int num_features : {200, 20}) {
    OrbOptions options;
    options.num_features = num_features;
    options.num_levels = 1;
    ASSERT_GT(options.high_fast_threshold, 35);
    ASSERT_LT(options.min_fast_threshold, 12);
    ASSERT_GT(options.fast_threshold, 12);
    OrbExtractor extractor(options);
    std::vector<Keypoint> keypoints;
    ImagePyramid pyramid;
    pyramid.Build(image, 1, 1.2f);
    extractor.Detect(pyramid, &keypoints);
    ASSERT_EQ(keypoints.size(), 6u) << num_features;
    for (int i = 0; i < 6; ++i) {  // sorted by row, then column, like the dots
      EXPECT_EQ(keypoints[i].x, 60 + 100 * (i % 3)) << i;
      EXPECT_EQ(keypoints[i].y, 60 + 100 * (i / 3)) << i;
      EXPECT_EQ(keypoints[i].response, std::abs(contrast[i])) << i;
    }
  }
}

using DetectFunction = int (*)(const fast::Image&, const fast::Roi&, int, uint8_t*, fast::Corner*,
                               int);
// Every FAST kernel of this build, and whether this CPU runs it.
std::vector<std::pair<bool, DetectFunction>> Kernels() {
  return {{true, fast::baseline::Detect},
          {fast::avx2::Available(), fast::avx2::Detect},
          {fast::avx512::Available(), fast::avx512::Detect}};
}

// Every kernel against FAST-9 written out pixel by pixel (score from its definition, 3×3
// suppression with the kernel's tie rule) on a real image: the cheap pretests (compass, even
// points) may only ever reject pixels that are not corners.
TEST(FastTest, KernelsMatchAPlainReference) {
  const cv::Mat image = LoadGray(kAloe, {640, 512});
  ASSERT_FALSE(image.empty());
  constexpr int kCircle[16][2] = {{0, -3}, {1, -3},  {2, -2},  {3, -1}, {3, 0},  {3, 1},
                                  {2, 2},  {1, 3},   {0, 3},   {-1, 3}, {-2, 2}, {-3, 1},
                                  {-3, 0}, {-3, -1}, {-2, -2}, {-1, -3}};
  const fast::Roi roi{16, 16, 600, 470};
  cv::Mat score(image.size(), CV_32SC1, cv::Scalar(0));
  for (int y = roi.y; y < roi.y + roi.height; ++y) {
    for (int x = roi.x; x < roi.x + roi.width; ++x) {
      const int c = image.at<uint8_t>(y, x);
      int best = 0;
      for (int k = 0; k < 16; ++k) {
        int mn = 255, mx = 0;
        for (int j = 0; j < 9; ++j) {
          const int v =
              image.at<uint8_t>(y + kCircle[(k + j) % 16][1], x + kCircle[(k + j) % 16][0]);
          mn = std::min(mn, v);
          mx = std::max(mx, v);
        }
        best = std::max({best, mn - c, c - mx});
      }
      score.at<int>(y, x) = best;
    }
  }
  const fast::Image view{image.data, static_cast<int>(image.step[0]), image.cols, image.rows};
  // fast::Score (the sub-pixel refinement's) is the same score at every pixel.
  for (int y = roi.y; y < roi.y + roi.height; ++y) {
    for (int x = roi.x; x < roi.x + roi.width; ++x) {
      ASSERT_EQ(fast::Score(view, x, y), score.at<int>(y, x)) << x << ", " << y;
    }
  }
  std::vector<uint8_t> scratch(fast::ScratchBytes(image.cols), 0xa5);  // any contents
  std::vector<fast::Corner> found(image.total() / 4);
  for (int threshold : {7, 20, 40, 60}) {
    std::vector<fast::Corner> expected;
    auto s = [&](int x, int y) {  // candidates only, inside the roi
      const bool inside =
          x >= roi.x && x < roi.x + roi.width && y >= roi.y && y < roi.y + roi.height;
      const int v = inside ? score.at<int>(y, x) : 0;
      return v > threshold ? v : 0;
    };
    for (int y = roi.y; y < roi.y + roi.height; ++y) {
      for (int x = roi.x; x < roi.x + roi.width; ++x) {
        const int v = s(x, y);
        if (v > 0 && v > s(x - 1, y - 1) && v > s(x, y - 1) && v > s(x + 1, y - 1) &&
            v > s(x - 1, y) && v >= s(x + 1, y) && v >= s(x - 1, y + 1) && v >= s(x, y + 1) &&
            v >= s(x + 1, y + 1)) {
          expected.push_back(
              {static_cast<int16_t>(x), static_cast<int16_t>(y), static_cast<uint16_t>(v)});
        }
      }
    }
    EXPECT_GT(expected.size(), 20u) << threshold;
    for (const auto& [available, detect] : Kernels()) {
      if (!available) continue;
      const int n = detect(view, roi, threshold, scratch.data(), found.data(),
                           static_cast<int>(found.size()));
      ASSERT_EQ(n, static_cast<int>(expected.size())) << "threshold " << threshold;
      for (int i = 0; i < n; ++i) {
        ASSERT_EQ(found[i].x, expected[i].x) << i;
        ASSERT_EQ(found[i].y, expected[i].y) << i;
        ASSERT_EQ(found[i].score, expected[i].score) << i;
        // A neighbour's score, where the kernel computed it, is that pixel's score.
        const int x = found[i].x, y = found[i].y;
        const int neighbours[4][3] = {{found[i].left, x - 1, y},
                                      {found[i].right, x + 1, y},
                                      {found[i].up, x, y - 1},
                                      {found[i].down, x, y + 1}};
        for (const auto& [stored, nx, ny] : neighbours) {
          if (stored != 0) {
            ASSERT_EQ(stored, score.at<int>(ny, nx)) << nx << ", " << ny;
          }
        }
      }
    }
  }
}

// The AVX2 and AVX-512 kernels (32 and 64 pixels a vector) find exactly the baseline's corners
// and scores, on a real image, for whole images and for narrow cells that start near the left
// edge or end near the right one.
TEST(FastTest, WideKernelsMatchBaseline) {
  const cv::Mat image = LoadGray(kAloe, {1280, 1024});
  ASSERT_FALSE(image.empty());
  const fast::Image view{image.data, static_cast<int>(image.step[0]), image.cols, image.rows};
  std::vector<uint8_t> scratch(fast::ScratchBytes(image.cols), 0xa5);
  std::vector<fast::Corner> a(image.total() / 4), b(image.total() / 4);
  const fast::Roi rois[4] = {
      {16, 16, 1248, 992}, {16, 40, 17, 60}, {1240, 500, 20, 30}, {100, 300, 70, 40}};
  int kernels_run = 0;
  for (const auto& [available, detect] : Kernels()) {
    if (!available || detect == fast::baseline::Detect) continue;
    ++kernels_run;
    for (const fast::Roi& roi : rois) {
      for (int threshold : {7, 20, 40}) {
        const int na = fast::baseline::Detect(view, roi, threshold, scratch.data(), a.data(),
                                              static_cast<int>(a.size()));
        const int nb =
            detect(view, roi, threshold, scratch.data(), b.data(), static_cast<int>(b.size()));
        ASSERT_EQ(na, nb) << "roi x " << roi.x << " threshold " << threshold;
        if (roi.width > 1000) {
          EXPECT_GT(na, 1000);
        }
        for (int i = 0; i < na; ++i) {
          ASSERT_EQ(a[i].x, b[i].x);
          ASSERT_EQ(a[i].y, b[i].y);
          ASSERT_EQ(a[i].score, b[i].score);
        }
      }
    }
  }
  if (kernels_run == 0) GTEST_SKIP() << "no wide kernel in this build or on this CPU";
}

TEST(OrbExtractorTest, AdaptiveThresholdFindsLowContrastCorners) {
  cv::Mat image = LoadGray(kBrick);
  ASSERT_FALSE(image.empty());
  cv::Mat faint;
  image.convertTo(faint, CV_8U, 0.2, 100);  // contrast / 5
  OrbOptions options;
  options.num_features = 500;
  OrbOptions fixed = options;
  fixed.min_fast_threshold = fixed.fast_threshold;  // no second pass
  OrbFeatures adaptive_features, fixed_features;
  OrbExtractor(options).Extract(faint, &adaptive_features);
  OrbExtractor(fixed).Extract(faint, &fixed_features);
  EXPECT_GT(adaptive_features.size(), fixed_features.size() + 100);
  EXPECT_GE(adaptive_features.size(), 300);
}

// Rotating the image by 90° rotates keypoints and orientations; steered descriptors still match.
TEST(OrbExtractorTest, DescriptorsAreRotationInvariant) {
  const cv::Mat image = LoadGray(kBrick);
  ASSERT_FALSE(image.empty());
  cv::Mat rotated;
  cv::rotate(image, rotated, cv::ROTATE_90_CLOCKWISE);  // (x, y) → (H − 1 − y, x)
  OrbOptions options;
  options.num_features = 500;
  OrbExtractor extractor(options);
  OrbFeatures a, b;
  extractor.Extract(image, &a);
  extractor.Extract(rotated, &b);
  int same_place = 0, matched = 0, angle_ok = 0;
  for (int i = 0; i < a.size(); ++i) {
    const Keypoint& ka = a.keypoints[i];
    if (ka.level != 0) continue;
    const float ex = image.rows - 1 - ka.y, ey = ka.x;
    for (int j = 0; j < b.size(); ++j) {
      const Keypoint& kb = b.keypoints[j];
      if (kb.level != 0 || std::abs(kb.x - ex) > 0.5f || std::abs(kb.y - ey) > 0.5f) continue;
      ++same_place;
      if (HammingDistance(a.descriptors[i], b.descriptors[j]) < 64) ++matched;
      float d = kb.angle_rad - ka.angle_rad - std::numbers::pi_v<float> / 2;
      d = std::remainder(d, 2.0f * std::numbers::pi_v<float>);
      if (std::abs(d) < 0.05f) ++angle_ok;
    }
  }
  ASSERT_GT(same_place, 30);
  EXPECT_GT(matched, 0.8 * same_place);
  EXPECT_GT(angle_ok, 0.95 * same_place);
}

// The orientation is the intensity centroid of the disc of radius 15 (half-width
// floor(sqrt(225 − v² + 0.5)) per row), computed here pixel by pixel: the vector moments must
// give the same angle exactly, at every level.
TEST(OrbExtractorTest, OrientationIsTheDiscCentroid) {
  const cv::Mat image = LoadGray(kAloe, {752, 480});
  ASSERT_FALSE(image.empty());
  OrbExtractor extractor;
  OrbFeatures f;
  extractor.Extract(image, &f);
  ASSERT_GT(f.size(), 500);
  for (const Keypoint& kp : f.keypoints) {
    const float s = f.pyramid.scale(kp.level);
    const int lx = static_cast<int>(std::lround((kp.x + 0.5f) / s - 0.5f));
    const int ly = static_cast<int>(std::lround((kp.y + 0.5f) / s - 0.5f));
    const cv::Mat& level = f.pyramid.level(kp.level);
    int m10 = 0, m01 = 0;
    for (int v = -15; v <= 15; ++v) {
      const int half = static_cast<int>(std::floor(std::sqrt(225 - v * v + 0.5)));
      for (int u = -half; u <= half; ++u) {
        const int value = level.at<uint8_t>(ly + v, lx + u);
        m10 += u * value;
        m01 += v * value;
      }
    }
    float angle = std::atan2(static_cast<float>(m01), static_cast<float>(m10));
    if (angle < 0.0f) angle += 2.0f * std::numbers::pi_v<float>;
    ASSERT_EQ(kp.angle_rad, angle)
        << "keypoint at " << kp.x << ", " << kp.y << " level " << kp.level;
  }
}

// A stereo pair for the front end tests: aloe at 752×480 and a copy shifted 8.25 px left.
void ShiftedPair(cv::Mat* left, cv::Mat* right) {
  *left = LoadGray(kAloe, {752, 480});
  if (left->empty()) return;
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, -8.25, 0, 1, 0);
  cv::warpAffine(*left, *right, shift, left->size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
}

const StereoGeometry kFrontEndGeometry{500.0, 0.1, 0.0};

OrbOptions FrontEndOptions() {
  OrbOptions options;
  options.num_features = 800;
  return options;
}

TEST(StereoFrontEndTest, ParallelAndSerialAgree) {
  cv::Mat image, right;
  ShiftedPair(&image, &right);
  ASSERT_FALSE(image.empty());
  const OrbOptions options = FrontEndOptions();
  StereoFrontEnd parallel(options, kFrontEndGeometry, {}, true);
  StereoFrontEnd serial(options, kFrontEndGeometry, {}, false);
  StereoFeatures a, b;
  for (int repeat = 0; repeat < 3; ++repeat) parallel.Process(image, right, &a);
  serial.Process(image, right, &b);
  ASSERT_EQ(a.left.size(), b.left.size());
  ASSERT_EQ(a.right.size(), b.right.size());
  EXPECT_EQ(a.num_matched, b.num_matched);
  EXPECT_EQ(a.right_x, b.right_x);
  EXPECT_GT(a.num_matched, a.left.size() / 2);
}

// Writing the image straight into the pyramid's level 0 gives the same features as handing
// it over (no copy: level 0 is where it was written), also when the writer reallocates.
TEST(OrbExtractorTest, ExtractIntoLevel0MatchesExtract) {
  const cv::Mat image = LoadGray(kAloe, {752, 480});
  ASSERT_FALSE(image.empty());
  OrbExtractor extractor;
  OrbFeatures expected, direct, reallocated;
  extractor.Extract(image, &expected);
  const uint8_t* written = nullptr;
  extractor.Extract(
      image.size(),
      [&](cv::Mat* level0) {
        ASSERT_EQ(level0->size(), image.size());
        image.copyTo(*level0);
        written = level0->data;
      },
      &direct);
  EXPECT_EQ(written, direct.pyramid.level(0).data);
  extractor.Extract(
      image.size(), [&](cv::Mat* level0) { *level0 = image.clone(); }, &reallocated);
  for (const OrbFeatures* f : {&direct, &reallocated}) {
    ASSERT_EQ(f->size(), expected.size());
    EXPECT_EQ(cv::norm(f->pyramid.level(7), expected.pyramid.level(7), cv::NORM_INF), 0.0);
    for (int i = 0; i < expected.size(); ++i) {
      ASSERT_EQ(f->keypoints[i].x, expected.keypoints[i].x) << i;
      ASSERT_EQ(f->keypoints[i].y, expected.keypoints[i].y) << i;
      ASSERT_EQ(f->descriptors[i], expected.descriptors[i]) << i;
    }
  }
}

// The front end on images written into its pyramids (on the worker thread for the right one
// when parallel) gives what it gives on the images.
TEST(StereoFrontEndTest, ImageWriterAgreesWithImages) {
  cv::Mat image, right;
  ShiftedPair(&image, &right);
  ASSERT_FALSE(image.empty());
  const OrbOptions options = FrontEndOptions();
  StereoFeatures expected;
  StereoFrontEnd(options, kFrontEndGeometry, {}, false).Process(image, right, &expected);
  ASSERT_GT(expected.num_matched, expected.left.size() / 2);
  for (bool parallel : {false, true}) {
    StereoFrontEnd front_end(options, kFrontEndGeometry, {}, parallel);
    StereoFeatures frame;
    for (int repeat = 0; repeat < 2; ++repeat) {
      front_end.Process(
          image.size(),
          [&](int camera, cv::Mat* out) { (camera == 0 ? image : right).copyTo(*out); }, &frame);
    }
    ASSERT_EQ(frame.left.size(), expected.left.size()) << "parallel " << parallel;
    ASSERT_EQ(frame.right.size(), expected.right.size());
    EXPECT_EQ(frame.num_matched, expected.num_matched);
    EXPECT_EQ(frame.right_x, expected.right_x);
    EXPECT_EQ(frame.left.descriptors, expected.left.descriptors);
  }
}

}  // namespace
}  // namespace fathom
