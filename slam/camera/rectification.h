// Stereo rectification of parallel and convergent rigs (pinhole-radtan or fisheye-kb4 input) to a
// common pinhole pair, with fixed-point remap tables computed once per rig.
#pragma once

#include "slam/base/rigid3.h"
#include "slam/camera/camera_model.h"
#include "slam/camera/rig.h"

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include <string>
#include <vector>

namespace fathom {

struct RectificationOptions {
  // Size of the full-resolution rectified images; 0 = the input size.
  int output_width = 0;
  int output_height = 0;
  // Rectified focal length in full-resolution output pixels; 0 = automatic: the mean input
  // focal length scaled to the output size for pinhole input, and for fisheye input the focal
  // length that shows `fisheye_hfov_deg` across the output width.
  double focal_px = 0.0;
  double fisheye_hfov_deg = 90.0;
  // The tracking images are the full-resolution rectified images scaled by this (≤ 1), remapped
  // straight from the raw images (e.g. 0.5: track at 640×512 while saving 1280×1024).
  double tracking_scale = 1.0;
};

enum class RectifiedResolution { kFull, kTracking };

// The rectified pair at one resolution: two pinhole cameras without distortion sharing fx = fy
// and cy, with parallel axes, the right camera `baseline_m` along the left's +x. The principal
// points differ in x when the rig converges: each image is centred on its camera's own axis.
struct RectifiedStereo {
  int width = 0;
  int height = 0;
  double focal_px = 0.0;
  double cx[2] = {0.0, 0.0};
  double cy = 0.0;
  double baseline_m = 0.0;

  // The rectified camera `i` (0 left, 1 right) as a CameraModel.
  CameraModel Camera(int i) const;
  // cx_left − cx_right, what StereoGeometry::cx_offset_px wants.
  double CxOffsetPx() const { return cx[0] - cx[1]; }
  // Rectified-right from rectified-left: translation (−baseline, 0, 0), no rotation.
  Rigid3d RectCam1FromRectCam0() const;
};

// Rectifies both cameras of a rig. Creation computes the rectifying rotations and the remap
// tables (CV_16SC2 + interpolation table, for both resolutions); afterwards the object is
// immutable and Rectify may be called from any number of threads at once.
class StereoRectifier {
 public:
  // Fails with one sentence in `error` for a rig it cannot rectify (zero baseline, cameras
  // whose fields do not overlap, a tracking scale outside (0, 1], ...).
  static bool Create(const RigCalibration& rig, const RectificationOptions& options,
                     StereoRectifier* rectifier, std::string* error);

  const RectifiedStereo& Rectified(RectifiedResolution resolution) const {
    return resolution == RectifiedResolution::kFull ? full_ : tracking_;
  }
  // Rotation taking camera `i`'s frame to its rectified frame (both rectified frames share the
  // same orientation): rect_from_cam[i] · x_cam.
  const Eigen::Matrix3d& RectFromCam(int i) const { return rect_from_cam_[i]; }

  // Remaps camera `i`'s raw image (8-bit, 1 or 3 channels, the calibrated size) into
  // `rectified`, bilinear; pixels that see nothing are 0. Reuses `rectified`'s buffer when it
  // already has the right size and type. False (and `rectified` untouched) when `raw` is not
  // 8-bit or not the calibrated size. Grey images go through a fixed-point kernel of our own
  // (RemapGrey, bit-identical to cv::remap with these tables, ~3x faster); colour through
  // cv::remap. The grey kernel keeps a scratch copy of the raw image per calling thread.
  bool Rectify(int i, const cv::Mat& raw, cv::Mat* rectified,
               RectifiedResolution resolution = RectifiedResolution::kTracking) const;
  // A raw pixel of camera `i` in rectified coordinates; false when it cannot be undistorted.
  bool RectifyPoint(int i, const Eigen::Vector2d& raw_pixel, Eigen::Vector2d* rectified_pixel,
                    RectifiedResolution resolution = RectifiedResolution::kFull) const;

  const RigCalibration& rig() const { return rig_; }

 private:
  RigCalibration rig_;
  RectifiedStereo full_;
  RectifiedStereo tracking_;
  Eigen::Matrix3d rect_from_cam_[2];
  // One camera's remap at one resolution.
  struct InteriorRun {
    int row, begin, end;
  };
  struct RemapTable {
    cv::Mat xy;        // cv::convertMaps' CV_16SC2 integer taps
    cv::Mat fraction;  // and CV_16UC1 fractions fy·32 + fx
    // The runs of rectified pixels whose four bilinear taps are all inside the raw image (the
    // vector kernel's work); every other pixel takes the bounds-checked path.
    std::vector<InteriorRun> runs;
    // Per rectified row v: how many rows of the interleaved raw copy (see RemapGrey) the
    // interior pixels of rows 0..v read (a running maximum), so the copy is made just ahead of
    // its use, while its rows are still in cache.
    std::vector<int> pair_rows;
  };
  RemapTable tables_full_[2];
  RemapTable tables_tracking_[2];
  static RemapTable MakeTable(const cv::Mat& map_x, const cv::Mat& map_y, int raw_width,
                              int raw_height);
  static void RemapGrey(const cv::Mat& raw, const RemapTable& table, cv::Mat* out);
};

}  // namespace fathom
