// A synthetic survey for tests: a rig moving past a textured wall of known points, written
// through SurveyWriter, with exact observations (COLMAP's scene/synthetic idea).
#pragma once

#include "firmware/survey/survey_format.h"
#include "firmware/survey/survey_writer.h"

#include <string>
#include <vector>

namespace fathom {

struct SyntheticSurveyOptions {
  int width = 320;
  int height = 240;
  double focal_px = 250.0;
  double baseline_m = 0.25;
  double distance_m = 2.0;  // wall distance
  int pairs = 6;            // saved pairs, 0.2 m apart along x
  double step_m = 0.2;
  int frames_per_pair = 3;  // tracked frames per saved pair
  int points = 300;
  double pixel_noise = 0.0;  // Gaussian noise on observations, pixels
  bool distortion = true;    // mild radtan on both cameras
  PixelFormat format = PixelFormat::kMono8;
  uint32_t seed = 7;
};

struct SyntheticSurveyTruth {
  RigCalibration rig;
  std::vector<Rigid3d> world_from_cam0;  // per saved pair
  std::vector<SparsePoint> points;
};

// Writes the survey into `dir` (must not exist). False with a sentence in `error`.
bool WriteSyntheticSurvey(const std::string& dir, const SyntheticSurveyOptions& options,
                          SyntheticSurveyTruth* truth, std::string* error);

}  // namespace fathom
