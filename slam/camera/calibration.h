// Stereo calibration from chessboard image pairs: intrinsics of both cameras, the rig transform,
// and a report (RMS, per-image errors, baseline, rectified epipolar error).
#pragma once

#include "slam/camera/camera_model.h"
#include "slam/camera/rig.h"

#include <string>
#include <vector>

namespace fathom {

struct CalibrationOptions {
  int board_columns = 9;  // inner corners per row
  int board_rows = 6;     // inner corners per column
  double square_m = 0.025;
  CameraModelType model = CameraModelType::kPinholeRadtan;
  double pixel_pitch_um = 0.0;  // recorded in the rig file; 0 if unknown
};

// One image pair's part in the calibration.
struct CalibrationPairReport {
  std::string left_path;
  std::string right_path;
  bool used = false;             // the board was found in both images
  double left_rms_px = 0.0;      // reprojection RMS of this pair's corners, left camera
  double right_rms_px = 0.0;     // the same, right camera (pose from left pose and the rig)
  double epipolar_rms_px = 0.0;  // RMS row difference of the rectified corners
};

struct CalibrationReport {
  RigCalibration rig;
  int pairs_used = 0;
  double rms_px = 0.0;       // stereo calibration RMS over both cameras' corners
  double left_rms_px = 0.0;  // single-camera calibration RMS
  double right_rms_px = 0.0;
  double epipolar_rms_px = 0.0;  // rectified row difference over all corners
  double epipolar_max_px = 0.0;
  std::vector<CalibrationPairReport> pairs;

  // A human-readable multi-line summary.
  std::string ToString() const;
};

// Calibrates a stereo rig from `left_paths[i]` / `right_paths[i]` pairs (same count, same image
// size, 8-bit images). Pairs where the board is not found in both images are reported and
// skipped; at least 3 usable pairs are needed. On bad input returns false with one sentence in
// `error` naming the file or option (unreadable image, mismatched pair, no board found, ...).
bool CalibrateStereo(const std::vector<std::string>& left_paths,
                     const std::vector<std::string>& right_paths, const CalibrationOptions& options,
                     CalibrationReport* report, std::string* error);

}  // namespace fathom
