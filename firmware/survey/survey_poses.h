// Survey poses corrected at close: the rows of trajectory.csv, trajectory.tum and images.csv
// moved by the map's final estimate (local BA, loop corrections) of the frames they record.
// Pure text transforms, called by SurveyWriter::Close on the closing thread.
#pragma once

#include "slam/base/rigid3.h"

#include <cstdint>
#include <string>
#include <string_view>
#include <unordered_map>

namespace fathom {

// Per frame (t_ns), the world-side correction D: world_from_cam_now = D · world_from_cam_as_saved,
// for both cameras of the rig (AnchoredPoses::Corrections).
using PoseCorrections = std::unordered_map<int64_t, Rigid3d>;

struct PoseCorrectionCount {
  int64_t rows = 0;          // rows moved in trajectory.csv and images.csv
  double max_shift_m = 0.0;  // largest camera-centre shift
};

// The file's text with every row whose t_ns has a correction moved by it; the header, rows
// without a correction and lines that do not parse (a torn last line) are kept as they are.
std::string CorrectTrajectoryCsv(std::string_view text, const PoseCorrections& corrections,
                                 PoseCorrectionCount* count);
std::string CorrectImagesCsv(std::string_view text, const PoseCorrections& corrections,
                             PoseCorrectionCount* count);
std::string CorrectTrajectoryTum(std::string_view text, const PoseCorrections& corrections,
                                 PoseCorrectionCount* count);

}  // namespace fathom
