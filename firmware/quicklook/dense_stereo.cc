#include "firmware/quicklook/dense_stereo.h"

#include <opencv2/calib3d.hpp>

#include <algorithm>
#include <cmath>

namespace fathom {

DenseStereo::DenseStereo(const StereoRectifier& rectifier, const DenseStereoOptions& options)
    : rectifier_(rectifier), options_(options) {}

int DenseStereo::Compute(const cv::Mat& left, const cv::Mat& right, const cv::Mat& left_colour,
                         double median_distance_m, std::vector<DensePoint>* points) {
  const RectifiedStereo& rect = rectifier_.Rectified(RectifiedResolution::kTracking);
  const double fb = rect.focal_px * rect.baseline_m;
  const double offset = rect.CxOffsetPx();  // raw disparity = fB/Z + offset
  const double z = std::max(median_distance_m, 0.05);
  const double d_near = fb / (options_.near_ratio * z) + offset;
  const double d_far = fb / (options_.far_ratio * z) + offset;
  min_disparity_ = static_cast<int>(std::floor(std::max(0.0, d_far)));
  num_disparities_ =
      std::max(16, (static_cast<int>(std::ceil(d_near - min_disparity_)) + 15) / 16 * 16);
  const int b = options_.block_size;
  cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(
      min_disparity_, num_disparities_, b, 8 * b * b, 32 * b * b, options_.left_right_max_diff_px,
      0, options_.uniqueness_ratio, options_.speckle_window, options_.speckle_range_px,
      cv::StereoSGBM::MODE_SGBM);
  sgbm->compute(left, right, disparity_);

  const Eigen::Matrix3f cam0_from_rect = rectifier_.RectFromCam(0).transpose().cast<float>();
  const float f = static_cast<float>(rect.focal_px), cx = static_cast<float>(rect.cx[0]),
              cy = static_cast<float>(rect.cy);
  const int16_t invalid_below = static_cast<int16_t>(min_disparity_ * 16);
  const bool colour = left_colour.channels() == 3;
  int matched = 0;
  for (int y = 0; y < disparity_.rows; ++y) {
    const int16_t* d = disparity_.ptr<int16_t>(y);
    const uint8_t* c = left_colour.ptr<uint8_t>(y);
    for (int x = 0; x < disparity_.cols; ++x) {
      if (d[x] < invalid_below) continue;  // SGBM marks unmatched pixels below the range
      const double disparity = d[x] / 16.0 - offset;
      if (disparity <= 0.0) continue;
      const float depth = static_cast<float>(fb / disparity);
      const Eigen::Vector3f rect_point((x - cx) * depth / f, (y - cy) * depth / f, depth);
      DensePoint p;
      p.cam0 = cam0_from_rect * rect_point;
      if (colour) {
        p.bgr = {c[3 * x], c[3 * x + 1], c[3 * x + 2]};
      } else {
        p.bgr = {c[x], c[x], c[x]};
      }
      points->push_back(p);
      ++matched;
    }
  }
  return matched;
}

}  // namespace fathom
