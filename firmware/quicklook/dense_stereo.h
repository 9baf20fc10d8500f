// Dense stereo for the quick-look: OpenCV's StereoSGBM on one rectified pair at reduced size,
// turned into 3D points (with the left image's colour) in the left camera's own frame.
// Any thread; one DenseStereo per thread (it keeps the matcher and its buffers).
#pragma once

#include "slam/camera/rectification.h"

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include <array>
#include <cstdint>
#include <vector>

namespace fathom {

struct DenseStereoOptions {
  int block_size = 5;              // SGBM matching block (odd)
  int uniqueness_ratio = 10;       // percent margin of the best cost over the second best
  int speckle_window = 100;        // connected disparity blobs smaller than this are removed
  int speckle_range_px = 2;        // disparity variation allowed inside one blob
  int left_right_max_diff_px = 1;  // left-right consistency check
  // Depths searched around the pair's median distance: [near·Z, far·Z].
  double near_ratio = 0.5;
  double far_ratio = 2.0;
};

// One dense point: cam0 coordinates (metres) and the left image's colour (B, G, R; grey images
// repeat the value).
struct DensePoint {
  Eigen::Vector3f cam0;
  std::array<uint8_t, 3> bgr;
};

class DenseStereo {
 public:
  DenseStereo(const StereoRectifier& rectifier, const DenseStereoOptions& options);

  // Matches one pair (rectified at the rectifier's tracking resolution, 8-bit grey `left` /
  // `right`, `left_colour` 8-bit 1 or 3 channels of the same size) searching the depths around
  // `median_distance_m`, and appends every matched pixel's point to `points`. Returns the
  // number of matched pixels.
  int Compute(const cv::Mat& left, const cv::Mat& right, const cv::Mat& left_colour,
              double median_distance_m, std::vector<DensePoint>* points);

  // The disparity search of the last Compute (pixels, rectified): [min, min + count).
  int min_disparity() const { return min_disparity_; }
  int num_disparities() const { return num_disparities_; }

 private:
  const StereoRectifier& rectifier_;
  DenseStereoOptions options_;
  cv::Mat disparity_;  // CV_16S, disparity × 16
  int min_disparity_ = 0;
  int num_disparities_ = 16;
};

}  // namespace fathom
