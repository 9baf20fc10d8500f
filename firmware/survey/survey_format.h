// The survey folder's files: names, CSV rows (format and tolerant parsing), sparse.ply, and a
// reader for a whole folder (docs/formats.md, "Survey folder").
#pragma once

#include "firmware/guidance/guidance.h"
#include "slam/base/rigid3.h"
#include "slam/camera/rig.h"

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace fathom {

inline constexpr int kSurveyFormatVersion = 1;
inline constexpr const char* kSurveyJson = "survey.json";
inline constexpr const char* kCalibrationYaml = "calibration.yaml";
inline constexpr const char* kTrajectoryCsv = "trajectory.csv";
inline constexpr const char* kTrajectoryTum = "trajectory.tum";
inline constexpr const char* kImagesCsv = "images.csv";
inline constexpr const char* kObservationsCsv = "observations.csv";
inline constexpr const char* kSparsePly = "sparse.ply";         // the filtered cloud
inline constexpr const char* kSparseMapPly = "sparse_map.ply";  // the whole map
inline constexpr const char* kLeftDir = "images/left";
inline constexpr const char* kRightDir = "images/right";

// One tracked frame (trajectory.csv; cam0 in the world).
struct TrajectoryRow {
  int64_t t_ns = 0;
  Rigid3d world_from_cam0;
  TrackingState state = TrackingState::kTracking;
  double confidence = 0.0;
  double median_distance_m = 0.0;
  double median_gsd_m = 0.0;
  double speed_mps = 0.0;
  double v_max_mps = 0.0;
  double exposure_us = 0.0;
  double gain_db = 0.0;
  bool saved = false;
  double blur_px = 0.0;             // predicted motion blur (translation + rotation), pixels
  double angular_rate_radps = 0.0;  // rotation rate from the last two poses
};

// One saved pair (images.csv): both cameras' poses in the world.
struct ImageRow {
  int64_t t_ns = 0;
  std::string left_image;   // relative to the survey folder: images/left/<t_ns>.png
  std::string right_image;  // images/right/<t_ns>.png
  Rigid3d world_from_cam0;
  Rigid3d world_from_cam1;
  double median_distance_m = 0.0;
  double median_gsd_m = 0.0;
  double exposure_us = 0.0;
  double gain_db = 0.0;
  std::string reason;  // why the policy saved it: CaptureReasonName ("overlap", "requested"...)
  std::string label;   // the mark's ("mark-3") or the targets' labels ('+'-joined); may be empty
};

// One observation of a map point in a saved image (observations.csv), for the exports' tracks.
struct Observation {
  int64_t t_ns = 0;       // the saved pair
  uint64_t point_id = 0;  // the map point (sparse.ply's id)
  uint8_t camera = 0;     // 0 left, 1 right
  float u = 0.0f;         // pixel in that camera's (unrectified) image
  float v = 0.0f;
};

// One map point (sparse.ply).
struct SparsePoint {
  uint64_t id = 0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  float mean_gsd_m = 0.0f;
  uint32_t multiplicity = 0;  // stereo pairs observing the point
  GsdClass gsd_class = GsdClass::kUnknown;
};

// The viewer's colours: blue, green, red (grey when unknown).
void GsdClassColour(GsdClass gsd_class, uint8_t rgb[3]);

std::string_view TrajectoryCsvHeader();
std::string_view ImagesCsvHeader();
std::string_view ObservationsCsvHeader();
// The headers before blur_px/angular_rate_radps and reason/label were added: still read.
std::string_view LegacyTrajectoryCsvHeader();
std::string_view LegacyImagesCsvHeader();

// Appends one line (with '\n') to `out`. Poses use 9 significant decimals, times integers.
void FormatTrajectoryRow(const TrajectoryRow& row, std::string* out);
void FormatTumRow(int64_t t_ns, const Rigid3d& world_from_cam0, std::string* out);
void FormatImageRow(const ImageRow& row, std::string* out);
void FormatObservation(const Observation& obs, std::string* out);

// Parses one line (no '\n'); false with a sentence naming the field on malformed input.
bool ParseTrajectoryRow(std::string_view line, TrajectoryRow* row, std::string* error);
bool ParseImageRow(std::string_view line, ImageRow* row, std::string* error);
bool ParseObservation(std::string_view line, Observation* obs, std::string* error);

// sparse.ply: ASCII PLY, vertex properties x y z (double), id (uint: map point ids are below
// 2³²), mean_gsd (float, metres), multiplicity (uint), red green blue (uchar, the class).
std::string SparsePlyString(const std::vector<SparsePoint>& points);
bool ParseSparsePly(std::string_view text, std::string_view source_name,
                    std::vector<SparsePoint>* points, std::string* error);

// A whole survey folder as read back.
struct Survey {
  std::string dir;
  RigCalibration rig;
  std::string survey_json;  // raw text
  std::vector<TrajectoryRow> trajectory;
  std::vector<ImageRow> images;
  std::vector<Observation> observations;
  std::vector<SparsePoint> points;
};

// What ReadSurvey found besides the data: torn last lines (tolerated), lines that do not
// parse (skipped), and files that are missing.
struct SurveyReadReport {
  std::vector<std::string> warnings;
  int torn_lines = 0;
  int bad_lines = 0;
};

// Reads a survey folder. Required: calibration.yaml and images.csv; trajectory.csv,
// observations.csv and sparse.ply are read when present. A torn last line (a crash while
// appending) is skipped and counted. False with one sentence naming the file on fatal errors.
bool ReadSurvey(const std::string& dir, Survey* survey, SurveyReadReport* report,
                std::string* error);

// Reads a text file whole; false when it cannot be opened.
bool ReadTextFile(const std::string& path, std::string* text);

}  // namespace fathom
