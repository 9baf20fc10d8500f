// ORB features: image pyramid, FAST with adaptive threshold and even spatial selection,
// intensity-centroid orientation and steered 256-bit rBRIEF descriptors.
#pragma once

#include <opencv2/core/mat.hpp>

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

namespace fathom {

// Everything that shapes the extracted features. The defaults suit 752×480 to 1280×1024 images.
struct OrbOptions {
  int num_features = 1500;    // target count over all levels; level l aims for a share
                              // ∝ 1/scale_factor^l (OrbExtractor::LevelTargets)
  int num_levels = 8;         // pyramid levels, level 0 the input
  float scale_factor = 1.2f;  // size ratio between consecutive levels
  int fast_threshold = 20;    // the normal FAST threshold
  // The strong tier: a cell whose best corner scores above this keeps only its corners above
  // it (all come from the one search at fast_threshold: see DetectLevel).
  // ≤ fast_threshold = off.
  int high_fast_threshold = 40;
  int min_fast_threshold = 7;  // cells left empty at fast_threshold are searched again with this
  int cell_size_px = 32;       // grid cell (in level pixels) for the even selection
  // Sub-pixel keypoints: a parabola through the FAST scores of the corner and of its 4
  // neighbours, per axis, moves x and y by up to ±0.49 level pixels (the rounded position is
  // still the detection pixel). Off: keypoints on their level's pixel grid.
  bool subpixel = true;
  // Smoothing before the BRIEF tests: taps of a binomial kernel (odd; 0 = none; 7 = 1 6 15 20
  // 15 6 1 / 64, by rounding averages; 3 and 5 by fixed-point multiply-adds).
  int blur_kernel = 7;
};

// One keypoint. Coordinates are level-0 pixels with (0, 0) at the centre of the top-left pixel;
// the position at its own level is (x + 0.5) / scale(level) − 0.5, scale as in
// ImagePyramid::scale; rounded, that is the level pixel it was detected at (an integer
// without OrbOptions::subpixel).
struct Keypoint {
  float x = 0.0f;
  float y = 0.0f;
  float angle_rad = 0.0f;  // orientation in [0, 2π), image axes (x right, y down)
  float response = 0.0f;   // FAST corner strength; larger is stronger
  int level = 0;           // pyramid level it was detected at
};

// A 256-bit rBRIEF descriptor, bit i of byte j being test 8j + i.
using OrbDescriptor = std::array<uint8_t, 32>;

// Number of differing bits (0..256).
int HammingDistance(const OrbDescriptor& a, const OrbDescriptor& b);

// The scale pyramid of one image. Levels are views into one buffer allocated once per image
// size, so rebuilding for every frame of the same size does not allocate.
class ImagePyramid {
 public:
  // Builds `num_levels` levels from an 8-bit single-channel `image` (level 0 is a copy).
  void Build(const cv::Mat& image, int num_levels, float scale_factor);
  // The same in two steps, for an image written straight into level 0 (by rectification: one
  // pass less over the full-size image than writing it elsewhere and copying it in): Level0
  // sizes the buffer for an image of `size` and returns level 0, a view into it, to be filled
  // in place; BuildFromLevel0 then resamples the other levels from it.
  cv::Mat Level0(cv::Size size, int num_levels, float scale_factor);
  void BuildFromLevel0();

  int num_levels() const { return static_cast<int>(levels_.size()); }
  const cv::Mat& level(int l) const { return levels_[l]; }
  // Level-0 pixels per pixel of level `l` (scale_factor^l).
  float scale(int l) const { return scales_[l]; }

 private:
  cv::Mat buffer_;
  std::vector<uint8_t> row_scratch_;  // one resampled row (the 1.2 resampler)
  std::vector<cv::Mat> levels_;
  std::vector<float> scales_;
  float scale_factor_ = 0.0f;
};

// The features of one image; the pyramid stays with them for stereo SAD refinement and for
// patch checks in tracking.
struct OrbFeatures {
  ImagePyramid pyramid;
  std::vector<Keypoint> keypoints;
  std::vector<OrbDescriptor> descriptors;  // descriptors[i] belongs to keypoints[i]

  int size() const { return static_cast<int>(keypoints.size()); }
};

// Extracts ORB features. Deterministic: the same image and options give the same features,
// bit for bit, on every run (no state is carried between calls). Not thread-safe: use one
// extractor per thread (StereoFrontEnd keeps one per camera). After the first image of a given
// size, Extract does not allocate.
class OrbExtractor {
 public:
  explicit OrbExtractor(const OrbOptions& options = {});
  ~OrbExtractor();
  OrbExtractor(OrbExtractor&&) noexcept;
  OrbExtractor& operator=(OrbExtractor&&) noexcept;

  const OrbOptions& options() const { return options_; }

  // The whole extraction: pyramid, detection, orientation, descriptors.
  void Extract(const cv::Mat& gray, OrbFeatures* features);
  // The same for an image that `write` puts straight into the pyramid's level 0: it gets an
  // 8-bit grey view of `size` to fill in place (e.g. StereoRectifier::Rectify into it), which
  // saves copying the image there. Should `write` reallocate the view, its image is copied in.
  void Extract(cv::Size size, const std::function<void(cv::Mat* level0)>& write,
               OrbFeatures* features);

  // The stages, public for benchmarks and for callers that already hold a pyramid.
  // Detect: FAST on every level, even selection to the target count; fills x, y, response,
  // level (angle 0).
  void Detect(const ImagePyramid& pyramid, std::vector<Keypoint>* keypoints);
  // Orientation (intensity centroid) and steered BRIEF for each keypoint.
  void Describe(const ImagePyramid& pyramid, std::vector<Keypoint>* keypoints,
                std::vector<OrbDescriptor>* descriptors);

  // How many features each level aims for (sums to num_features).
  const std::vector<int>& LevelTargets() const { return level_targets_; }

 private:
  struct Scratch;  // per-extractor buffers reused from image to image
  void DetectLevel(const cv::Mat& image, int level, float scale, std::vector<Keypoint>* out);

  OrbOptions options_;
  std::vector<int> level_targets_;
  std::unique_ptr<Scratch> scratch_;
};

}  // namespace fathom
