#include "slam/camera/calibration.h"

#include "slam/camera/rectification.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <sstream>

namespace fathom {
namespace {

bool Fail(std::string* error, const std::string& message) {
  if (error != nullptr) *error = message;
  return false;
}

bool FindBoard(const cv::Mat& image, const cv::Size& board, std::vector<cv::Point2f>* corners) {
  // The classic detector with its fast check rejects images without the board quickly; the
  // sector-based detector then gives the more accurate corners (RMS 0.27 px instead of 0.45 px
  // on OpenCV's sample set). Where it fails, the classic corners refined by cornerSubPix serve.
  const int flags =
      cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK;
  if (!cv::findChessboardCorners(image, board, *corners, flags)) return false;
  std::vector<cv::Point2f> accurate;
  if (cv::findChessboardCornersSB(image, board, accurate,
                                  cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_ACCURACY)) {
    *corners = accurate;
    return true;
  }
  cv::cornerSubPix(image, *corners, cv::Size(11, 11), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-4));
  return true;
}

CameraModel ModelFromOpenCv(CameraModelType type, const cv::Size& size, const cv::Mat& k,
                            const cv::Mat& d, double pixel_pitch_um) {
  CameraModel c = CameraModel::Pinhole(size.width, size.height, k.at<double>(0, 0),
                                       k.at<double>(1, 1), k.at<double>(0, 2), k.at<double>(1, 2));
  c.type = type;
  c.pixel_pitch_um = pixel_pitch_um;
  const int n = type == CameraModelType::kFisheyeKb4 ? 4 : 5;
  for (int i = 0; i < n && i < static_cast<int>(d.total()); ++i) c.distortion[i] = d.at<double>(i);
  return c;
}

double Rms(const std::vector<cv::Point2f>& a, const std::vector<cv::Point2f>& b) {
  double sum = 0.0;
  for (size_t i = 0; i < a.size(); ++i) {
    const cv::Point2f d = a[i] - b[i];
    sum += d.x * d.x + d.y * d.y;
  }
  return a.empty() ? 0.0 : std::sqrt(sum / a.size());
}

}  // namespace

std::string CalibrationReport::ToString() const {
  std::ostringstream out;
  char line[256];
  std::snprintf(line, sizeof(line), "pairs used: %d of %zu\n", pairs_used, pairs.size());
  out << line;
  std::snprintf(
      line, sizeof(line),
      "RMS reprojection error: stereo %.3f px (left alone %.3f px, right alone %.3f px)\n", rms_px,
      left_rms_px, right_rms_px);
  out << line;
  std::snprintf(line, sizeof(line), "baseline: %.4f m, convergence %.2f deg\n", rig.BaselineM(),
                rig.ConvergenceRad() * 180.0 / M_PI);
  out << line;
  std::snprintf(line, sizeof(line), "rectified epipolar error: RMS %.3f px, max %.3f px\n",
                epipolar_rms_px, epipolar_max_px);
  out << line;
  for (int i = 0; i < 2; ++i) {
    const CameraModel& c = rig.cameras[i];
    std::snprintf(line, sizeof(line),
                  "cam%d %s %dx%d fx %.2f fy %.2f cx %.2f cy %.2f d [%.5f %.5f %.5f %.5f %.5f]\n",
                  i, std::string(CameraModelName(c.type)).c_str(), c.width, c.height, c.fx, c.fy,
                  c.cx, c.cy, c.distortion[0], c.distortion[1], c.distortion[2], c.distortion[3],
                  c.distortion[4]);
    out << line;
  }
  out << "per pair (left RMS, right RMS, rectified row RMS, px):\n";
  for (const CalibrationPairReport& p : pairs) {
    if (p.used) {
      std::snprintf(line, sizeof(line), "  %s | %s: %.3f %.3f %.3f\n", p.left_path.c_str(),
                    p.right_path.c_str(), p.left_rms_px, p.right_rms_px, p.epipolar_rms_px);
    } else {
      std::snprintf(line, sizeof(line), "  %s | %s: board not found in both, skipped\n",
                    p.left_path.c_str(), p.right_path.c_str());
    }
    out << line;
  }
  return out.str();
}

bool CalibrateStereo(const std::vector<std::string>& left_paths,
                     const std::vector<std::string>& right_paths, const CalibrationOptions& options,
                     CalibrationReport* report, std::string* error) {
  if (left_paths.empty()) return Fail(error, "calibration: no left images given");
  if (left_paths.size() != right_paths.size()) {
    return Fail(error, "calibration: " + std::to_string(left_paths.size()) + " left images but " +
                           std::to_string(right_paths.size()) +
                           " right images; expected one right image per left image");
  }
  if (options.board_columns < 2 || options.board_rows < 2 || !(options.square_m > 0.0)) {
    return Fail(error,
                "calibration: the board needs at least 2×2 inner corners and a positive "
                "square size");
  }
  const cv::Size board(options.board_columns, options.board_rows);
  std::vector<cv::Point3f> object;
  for (int r = 0; r < board.height; ++r) {
    for (int c = 0; c < board.width; ++c) {
      object.emplace_back(static_cast<float>(c * options.square_m),
                          static_cast<float>(r * options.square_m), 0.0f);
    }
  }

  *report = CalibrationReport();
  cv::Size size;
  std::vector<std::vector<cv::Point3f>> objects;
  std::vector<std::vector<cv::Point2f>> left_corners, right_corners;
  std::vector<int> used_pairs;
  for (size_t i = 0; i < left_paths.size(); ++i) {
    CalibrationPairReport pair;
    pair.left_path = left_paths[i];
    pair.right_path = right_paths[i];
    const cv::Mat left = cv::imread(left_paths[i], cv::IMREAD_GRAYSCALE);
    if (left.empty()) return Fail(error, left_paths[i] + ": cannot read the image");
    const cv::Mat right = cv::imread(right_paths[i], cv::IMREAD_GRAYSCALE);
    if (right.empty()) return Fail(error, right_paths[i] + ": cannot read the image");
    if (left.size() != right.size()) {
      return Fail(error, right_paths[i] + ": is " + std::to_string(right.cols) + "x" +
                             std::to_string(right.rows) + " but its pair " + left_paths[i] +
                             " is " + std::to_string(left.cols) + "x" + std::to_string(left.rows));
    }
    std::vector<cv::Point2f> lc, rc;
    pair.used = FindBoard(left, board, &lc) && FindBoard(right, board, &rc);
    // Images without the board may have any size ('left*.jpg' can catch other pictures); the
    // pairs that calibrate must all have one size.
    if (pair.used && size.area() == 0) size = left.size();
    if (pair.used && left.size() != size) {
      return Fail(error, left_paths[i] + ": is " + std::to_string(left.cols) + "x" +
                             std::to_string(left.rows) + ", expected " +
                             std::to_string(size.width) + "x" + std::to_string(size.height) +
                             " like the earlier board images");
    }
    if (pair.used) {
      objects.push_back(object);
      left_corners.push_back(lc);
      right_corners.push_back(rc);
      used_pairs.push_back(static_cast<int>(i));
    }
    report->pairs.push_back(pair);
  }
  report->pairs_used = static_cast<int>(used_pairs.size());
  if (used_pairs.empty()) {
    return Fail(error, "calibration: no " + std::to_string(board.width) + "x" +
                           std::to_string(board.height) +
                           " chessboard found in both images of any pair (check --board)");
  }
  if (used_pairs.size() < 3) {
    return Fail(error, "calibration: the board was found in only " +
                           std::to_string(used_pairs.size()) + " pairs; at least 3 are needed");
  }

  cv::Mat k[2], d[2], r, t;
  std::vector<cv::Mat> rvecs, tvecs, unused_r, unused_t;
  const cv::TermCriteria criteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-7);
  if (options.model == CameraModelType::kFisheyeKb4) {
    const int flags = cv::fisheye::CALIB_RECOMPUTE_EXTRINSIC | cv::fisheye::CALIB_FIX_SKEW;
    std::vector<std::vector<cv::Point3d>> objects_d;
    std::vector<std::vector<cv::Point2d>> corners_d[2];
    for (size_t v = 0; v < objects.size(); ++v) {
      objects_d.emplace_back(objects[v].begin(), objects[v].end());
      corners_d[0].emplace_back(left_corners[v].begin(), left_corners[v].end());
      corners_d[1].emplace_back(right_corners[v].begin(), right_corners[v].end());
    }
    try {
      report->left_rms_px = cv::fisheye::calibrate(objects_d, corners_d[0], size, k[0], d[0], rvecs,
                                                   tvecs, flags, criteria);
      report->right_rms_px = cv::fisheye::calibrate(objects_d, corners_d[1], size, k[1], d[1],
                                                    unused_r, unused_t, flags, criteria);
      report->rms_px = cv::fisheye::stereoCalibrate(objects_d, corners_d[0], corners_d[1], k[0],
                                                    d[0], k[1], d[1], size, r, t,
                                                    cv::fisheye::CALIB_FIX_INTRINSIC, criteria);
    } catch (const cv::Exception& e) {
      return Fail(error, std::string("calibration: the fisheye calibration failed: ") + e.what());
    }
  } else {
    const int flags = cv::CALIB_FIX_K3;
    try {
      report->left_rms_px = cv::calibrateCamera(objects, left_corners, size, k[0], d[0], rvecs,
                                                tvecs, flags, criteria);
      report->right_rms_px = cv::calibrateCamera(objects, right_corners, size, k[1], d[1], unused_r,
                                                 unused_t, flags, criteria);
      cv::Mat e, f;
      report->rms_px =
          cv::stereoCalibrate(objects, left_corners, right_corners, k[0], d[0], k[1], d[1], size, r,
                              t, e, f, cv::CALIB_USE_INTRINSIC_GUESS | cv::CALIB_FIX_K3, criteria);
    } catch (const cv::Exception& e) {
      return Fail(error, std::string("calibration: the calibration failed: ") + e.what());
    }
  }
  RigCalibration& rig = report->rig;
  for (int i = 0; i < 2; ++i) {
    rig.cameras[i] = ModelFromOpenCv(options.model, size, k[i], d[i], options.pixel_pitch_um);
  }
  // OpenCV's R, T map camera 1 (our cam0, left) into camera 2 (cam1): cam1_from_cam0.
  Eigen::Matrix3d rotation;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) rotation(a, b) = r.at<double>(a, b);
  }
  rig.cam1_from_cam0 =
      Rigid3d(rotation, Eigen::Vector3d(t.at<double>(0), t.at<double>(1), t.at<double>(2)));

  // Per-pair reprojection errors and the rectified epipolar error.
  StereoRectifier rectifier;
  if (!StereoRectifier::Create(rig, {}, &rectifier, error)) return false;
  double epipolar_sum = 0.0;
  int epipolar_count = 0;
  for (size_t v = 0; v < used_pairs.size(); ++v) {
    CalibrationPairReport& pair = report->pairs[used_pairs[v]];
    // The left pose of this view under the final intrinsics, the right pose through the rig.
    cv::Mat rvec_left, tvec_left;
    if (options.model == CameraModelType::kFisheyeKb4) {
      std::vector<cv::Point2f> undistorted;
      cv::fisheye::undistortPoints(left_corners[v], undistorted, k[0], d[0]);
      cv::solvePnP(objects[v], undistorted, cv::Mat::eye(3, 3, CV_64F), cv::Mat(), rvec_left,
                   tvec_left);
    } else {
      cv::solvePnP(objects[v], left_corners[v], k[0], d[0], rvec_left, tvec_left);
    }
    cv::Mat rmat;
    cv::Rodrigues(rvec_left, rmat);
    cv::Mat r_right = r * rmat, t_right = r * tvec_left + t;
    cv::Mat rvec_right;
    cv::Rodrigues(r_right, rvec_right);
    std::vector<cv::Point2f> projected[2];
    if (options.model == CameraModelType::kFisheyeKb4) {
      cv::fisheye::projectPoints(objects[v], projected[0], rvec_left, tvec_left, k[0], d[0]);
      cv::fisheye::projectPoints(objects[v], projected[1], rvec_right, t_right, k[1], d[1]);
    } else {
      cv::projectPoints(objects[v], rvec_left, tvec_left, k[0], d[0], projected[0]);
      cv::projectPoints(objects[v], rvec_right, t_right, k[1], d[1], projected[1]);
    }
    pair.left_rms_px = Rms(projected[0], left_corners[v]);
    pair.right_rms_px = Rms(projected[1], right_corners[v]);
    double pair_sum = 0.0;
    int pair_count = 0;
    for (size_t c = 0; c < left_corners[v].size(); ++c) {
      Eigen::Vector2d rect_l, rect_r;
      if (!rectifier.RectifyPoint(0, {left_corners[v][c].x, left_corners[v][c].y}, &rect_l) ||
          !rectifier.RectifyPoint(1, {right_corners[v][c].x, right_corners[v][c].y}, &rect_r)) {
        continue;
      }
      const double dy = rect_l.y() - rect_r.y();
      pair_sum += dy * dy;
      ++pair_count;
      report->epipolar_max_px = std::max(report->epipolar_max_px, std::abs(dy));
    }
    pair.epipolar_rms_px = pair_count > 0 ? std::sqrt(pair_sum / pair_count) : 0.0;
    epipolar_sum += pair_sum;
    epipolar_count += pair_count;
  }
  report->epipolar_rms_px = epipolar_count > 0 ? std::sqrt(epipolar_sum / epipolar_count) : 0.0;
  return true;
}

}  // namespace fathom
