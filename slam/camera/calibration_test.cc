#include "slam/camera/calibration.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <vector>

namespace fathom {
namespace {

const std::string kData = "/usr/share/doc/opencv-doc/examples/data/";

// OpenCV's stereo chessboard set: left01..14 / right01..14 without 10 (9×6 inner corners).
void BoardPairs(std::vector<std::string>* left, std::vector<std::string>* right) {
  for (int i = 1; i <= 14; ++i) {
    if (i == 10) continue;
    char name[32];
    std::snprintf(name, sizeof(name), "%02d.jpg", i);
    left->push_back(kData + "left" + name);
    right->push_back(kData + "right" + name);
  }
}

TEST(CalibrateStereoTest, OpenCvChessboards) {
  std::vector<std::string> left, right;
  BoardPairs(&left, &right);
  CalibrationOptions options;  // 9×6, 25 mm (the set's true square size is unknown)
  CalibrationReport report;
  std::string error;
  ASSERT_TRUE(CalibrateStereo(left, right, options, &report, &error)) << error;
  std::printf("%s", report.ToString().c_str());
  EXPECT_GE(report.pairs_used, 10);
  EXPECT_LE(report.rms_px, 0.5);
  EXPECT_LE(report.epipolar_rms_px, 0.5);
  EXPECT_GT(report.rms_px, 0.0);
  // A side-by-side rig: cam1 to the right (negative x in cam1_from_cam0), nearly parallel.
  EXPECT_LT(report.rig.cam1_from_cam0.translation().x(), 0.0);
  EXPECT_GT(report.rig.BaselineM(), 0.0);
  EXPECT_LT(report.rig.ConvergenceRad(), 0.2);
  ASSERT_EQ(report.pairs.size(), left.size());
  for (const CalibrationPairReport& p : report.pairs) {
    if (!p.used) continue;
    EXPECT_LT(p.left_rms_px, 1.0) << p.left_path;
    EXPECT_LT(p.right_rms_px, 1.0) << p.right_path;
    EXPECT_LT(p.epipolar_rms_px, 0.6) << p.left_path;
    EXPECT_GT(p.left_rms_px, 0.0) << p.left_path;
  }
}

TEST(CalibrateStereoTest, ClearErrorsForBadInput) {
  std::vector<std::string> left, right;
  BoardPairs(&left, &right);
  CalibrationReport report;
  std::string error;
  // Mismatched pairs.
  std::vector<std::string> fewer(right.begin(), right.end() - 1);
  EXPECT_FALSE(CalibrateStereo(left, fewer, {}, &report, &error));
  EXPECT_NE(error.find("13 left images but 12 right images"), std::string::npos) << error;
  // An unreadable file.
  std::vector<std::string> broken = right;
  broken[2] = "/nonexistent/right03.jpg";
  EXPECT_FALSE(CalibrateStereo(left, broken, {}, &report, &error));
  EXPECT_NE(error.find("/nonexistent/right03.jpg: cannot read"), std::string::npos) << error;
  // No board in any pair: pictures without a chessboard.
  const std::string brick = "/usr/lib/python3/dist-packages/skimage/data/brick.png";
  const std::vector<std::string> no_board_l = {brick}, no_board_r = {brick};
  EXPECT_FALSE(CalibrateStereo(no_board_l, no_board_r, {}, &report, &error));
  EXPECT_NE(error.find("no 9x6 chessboard found"), std::string::npos) << error;
  // A pair of different sizes.
  std::vector<std::string> odd = right;
  odd[0] = brick;
  EXPECT_FALSE(CalibrateStereo(left, odd, {}, &report, &error));
  EXPECT_NE(error.find("but its pair"), std::string::npos) << error;
  // The wrong board size finds nothing.
  CalibrationOptions wrong;
  wrong.board_columns = 7;
  wrong.board_rows = 5;
  const std::vector<std::string> one_l = {left[0]}, one_r = {right[0]};
  EXPECT_FALSE(CalibrateStereo(one_l, one_r, wrong, &report, &error));
  EXPECT_NE(error.find("7x5"), std::string::npos) << error;
}

}  // namespace
}  // namespace fathom
