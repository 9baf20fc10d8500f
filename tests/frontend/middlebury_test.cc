// Stereo matching accuracy on real Middlebury pairs with ground-truth disparity that Debian
// ships: aloe (opencv-doc) and motorcycle (python3-skimage). Also runs cv::ORB's features through
// the same matcher, so the two detectors/descriptors are compared on equal terms.
#include "slam/feature/orb.h"
#include "slam/feature/stereo_front_end.h"
#include "slam/feature/stereo_matcher.h"
#include "tests/frontend/npz.h"

#include <gtest/gtest.h>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <string>

namespace fathom {
namespace {

const std::string kOpenCvData = "/usr/share/doc/opencv-doc/examples/data/";
const std::string kSkimageData = "/usr/lib/python3/dist-packages/skimage/data/";

struct Scene {
  std::string name;
  cv::Mat left, right;  // rectified, grey
  cv::Mat disparity;    // CV_32F, ≤ 0 or non-finite where unknown
  double max_disparity = 0.0;
};

struct Quality {
  int features = 0;
  int matched = 0;  // matches with a known ground truth
  int within_1px = 0;
  double mean_error_within = 0.0;  // mean |d − d_gt| over the matches within 1 px
  double ShareWithin() const { return matched > 0 ? static_cast<double>(within_1px) / matched : 0; }
};

bool LoadAloe(Scene* scene) {
  scene->name = "aloe";
  scene->left = cv::imread(kOpenCvData + "aloeL.jpg", cv::IMREAD_GRAYSCALE);
  scene->right = cv::imread(kOpenCvData + "aloeR.jpg", cv::IMREAD_GRAYSCALE);
  const cv::Mat gt = cv::imread(kOpenCvData + "aloeGT.png", cv::IMREAD_UNCHANGED);
  if (scene->left.empty() || scene->right.empty() || gt.empty()) return false;
  // aloeGT.png stores the disparity of the full-size pair directly (0 = unknown).
  gt.convertTo(scene->disparity, CV_32F, 1.0);
  scene->max_disparity = 255.0;
  return true;
}

bool LoadMotorcycle(Scene* scene, std::string* error) {
  scene->name = "motorcycle";
  scene->left = cv::imread(kSkimageData + "motorcycle_left.png", cv::IMREAD_GRAYSCALE);
  scene->right = cv::imread(kSkimageData + "motorcycle_right.png", cv::IMREAD_GRAYSCALE);
  if (scene->left.empty() || scene->right.empty()) {
    *error = kSkimageData + "motorcycle_left/right.png: cannot read";
    return false;
  }
  NpyArray array;
  if (!ReadNpz(kSkimageData + "motorcycle_disp.npz", "arr_0", &array, error)) return false;
  if (array.shape.size() != 2 || array.shape[0] != scene->left.rows ||
      array.shape[1] != scene->left.cols) {
    *error = "motorcycle_disp.npz: the disparity map does not have the images' size";
    return false;
  }
  scene->disparity = cv::Mat(array.shape[0], array.shape[1], CV_32F, array.data.data()).clone();
  scene->max_disparity = 100.0;
  return true;
}

// Scores matches against the ground truth: d = x_left − x_right, sampled at the nearest pixel.
Quality Score(const Scene& scene, const StereoFeatures& frame) {
  Quality q;
  q.features = frame.left.size();
  double sum = 0.0;
  for (int i = 0; i < frame.left.size(); ++i) {
    if (!frame.HasDepth(i)) continue;
    const Keypoint& kp = frame.left.keypoints[i];
    const int x = static_cast<int>(std::lround(kp.x)), y = static_cast<int>(std::lround(kp.y));
    const float gt = scene.disparity.at<float>(y, x);
    if (!std::isfinite(gt) || gt <= 0.0f) continue;
    ++q.matched;
    const double error = std::abs(kp.x - frame.right_x[i] - gt);
    if (error <= 1.0) {
      ++q.within_1px;
      sum += error;
    }
  }
  q.mean_error_within = q.within_1px > 0 ? sum / q.within_1px : 0.0;
  return q;
}

StereoMatcher MakeMatcher(const Scene& scene) {
  // Depth is irrelevant here: fx·b = 1 makes the depth 1/disparity.
  StereoMatcherOptions options;
  options.min_depth_m = 1.0 / scene.max_disparity;
  return StereoMatcher(StereoGeometry{1.0, 1.0, 0.0}, options);
}

Quality RunOurs(const Scene& scene, int num_features) {
  OrbOptions options;
  options.num_features = num_features;
  StereoMatcher matcher = MakeMatcher(scene);
  // What the tracker gets: StereoFrontEnd on one thread (sub-pixel left keypoints).
  StereoFrontEnd front_end(options, matcher.geometry(), matcher.options(), false);
  StereoFeatures frame;
  front_end.Process(scene.left, scene.right, &frame);
  return Score(scene, frame);
}

// cv::ORB's keypoints and descriptors in our types, with our pyramid (same 8 × 1.2).
void CvOrbFeatures(const cv::Mat& image, int num_features, OrbFeatures* features) {
  cv::Ptr<cv::ORB> orb = cv::ORB::create(num_features);
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  orb->detectAndCompute(image, cv::noArray(), keypoints, descriptors);
  features->pyramid.Build(image, 8, 1.2f);
  features->keypoints.clear();
  features->descriptors.resize(keypoints.size());
  for (size_t i = 0; i < keypoints.size(); ++i) {
    Keypoint kp;
    kp.x = keypoints[i].pt.x;
    kp.y = keypoints[i].pt.y;
    kp.level = keypoints[i].octave;
    kp.angle_rad = keypoints[i].angle * static_cast<float>(CV_PI / 180.0);
    kp.response = keypoints[i].response;
    features->keypoints.push_back(kp);
    std::memcpy(features->descriptors[i].data(), descriptors.ptr(static_cast<int>(i)), 32);
  }
}

Quality RunCvOrb(const Scene& scene, int num_features) {
  StereoFeatures frame;
  CvOrbFeatures(scene.left, num_features, &frame.left);
  CvOrbFeatures(scene.right, num_features, &frame.right);
  StereoMatcher matcher = MakeMatcher(scene);
  matcher.Match(&frame);
  return Score(scene, frame);
}

void Report(const Scene& scene, const char* who, const Quality& q) {
  std::printf(
      "%-10s %-6s features %4d  matched(with GT) %4d  within 1 px %5.1f%%  "
      "mean error of those %.3f px\n",
      scene.name.c_str(), who, q.features, q.matched, 100.0 * q.ShareWithin(), q.mean_error_within);
}

// Runs both on `scene`, prints the figures and checks ours against sensible bounds.
void CheckScene(const Scene& scene, double min_share, Quality* ours_out, Quality* cv_out) {
  const int num_features = 1500;
  const Quality ours = RunOurs(scene, num_features);
  const Quality cv_orb = RunCvOrb(scene, num_features);
  Report(scene, "fathom", ours);
  Report(scene, "cv::ORB", cv_orb);
  ::testing::Test::RecordProperty(scene.name + "_share_within_1px",
                                  std::to_string(ours.ShareWithin()));
  ::testing::Test::RecordProperty(scene.name + "_mean_subpixel_error",
                                  std::to_string(ours.mean_error_within));
  EXPECT_GT(ours.matched, 0.25 * num_features);
  EXPECT_GE(ours.ShareWithin(), min_share);
  EXPECT_LT(ours.mean_error_within, 0.35);
  *ours_out = ours;
  *cv_out = cv_orb;
}

// Measured (1500 features, x86-64, halves_check_px 0.75): aloe 98.3% within 1 px (mean error
// 0.31 px), cv::ORB's features through the same matcher 98.8%; motorcycle 95.6% (0.17 px),
// cv::ORB 91.9%. The target is 95% on both.
TEST(MiddleburyTest, AloeAndMotorcycle) {
  Scene aloe, motorcycle;
  ASSERT_TRUE(LoadAloe(&aloe)) << kOpenCvData << "aloeL/R.jpg, aloeGT.png: cannot read "
                               << "(install opencv-doc)";
  std::string error;
  ASSERT_TRUE(LoadMotorcycle(&motorcycle, &error)) << error;
  Quality ours[2], cv_orb[2];
  CheckScene(aloe, 0.95, &ours[0], &cv_orb[0]);
  CheckScene(motorcycle, 0.95, &ours[1], &cv_orb[1]);
  // Equal or better than cv::ORB's features through the same matcher, over both scenes.
  EXPECT_GE(ours[0].ShareWithin() + ours[1].ShareWithin(),
            cv_orb[0].ShareWithin() + cv_orb[1].ShareWithin());
}

TEST(NpzTest, ReportsBadFiles) {
  NpyArray array;
  std::string error;
  EXPECT_FALSE(ReadNpz("/nonexistent.npz", "arr_0", &array, &error));
  EXPECT_NE(error.find("cannot open"), std::string::npos) << error;
  EXPECT_FALSE(ReadNpz(kOpenCvData + "aloeGT.png", "arr_0", &array, &error));
  EXPECT_NE(error.find("not a zip"), std::string::npos) << error;
  const std::string header("\x93NUMPY\x01\x00\x1a\x00{'descr': '<i4', 'shape': ()}", 36);
  EXPECT_FALSE(ParseNpy(header, "x.npy", &array, &error));
  EXPECT_NE(error.find("dtype"), std::string::npos) << error;
}

}  // namespace
}  // namespace fathom
