// Runs the built `fathom calib import|show|check` on the fixtures in tests/fixtures/calib.
#include "slam/camera/rig_io.h"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

namespace fathom {
namespace {

const std::string kFixtures = std::string(FATHOM_SOURCE_DIR) + "/tests/fixtures/calib/";

struct RunResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr
};

RunResult Fathom(const std::string& args) {
  RunResult run;
  const std::string command = std::string(FATHOM_BIN) + " " + args + " 2>&1";
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return run;
  char buffer[4096];
  size_t n = 0;
  while ((n = fread(buffer, 1, sizeof(buffer), pipe)) > 0) run.output.append(buffer, n);
  const int status = pclose(pipe);
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return run;
}

std::string OutDir() {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  const auto dir = std::filesystem::path(testing::TempDir()) / "calib_command_test" / info->name();
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(CalibCommand, ImportEurocThenShowAndCheck) {
  const std::string out = OutDir() + "/rig.yaml";
  RunResult run = Fathom("calib import --from euroc " + kFixtures + "euroc/cam0/sensor.yaml " +
                         kFixtures + "euroc/cam1/sensor.yaml --out " + out + " --pixel-pitch-um 6");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_TRUE(Contains(run.output, "wrote " + out)) << run.output;
  RigCalibration rig;
  std::string error;
  ASSERT_TRUE(ReadRigYaml(out, &rig, &error)) << error;
  EXPECT_NEAR(rig.BaselineM(), 0.1100778, 1e-6);
  EXPECT_EQ(rig.cameras[1].pixel_pitch_um, 6.0);

  run = Fathom("calib show " + out);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_TRUE(Contains(run.output, "cam0 (left):  pinhole-radtan 752x480, fx 458.654"))
      << run.output;
  EXPECT_TRUE(Contains(run.output, "cam1_from_cam0:")) << run.output;

  run = Fathom("calib check " + out);
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_TRUE(Contains(run.output, "baseline 0.1101 m")) << run.output;
  EXPECT_TRUE(Contains(run.output, "convergence angle")) << run.output;
  // Through the distortion (k1 = −0.28, strong barrel): wider than the 78.7 deg that
  // 2·atan(376 / 458.654) gives without it.
  EXPECT_TRUE(Contains(run.output, "cam0 field of view: 93.1 x 59.7 deg")) << run.output;
  EXPECT_TRUE(Contains(run.output, "= 2.75 mm")) << run.output;  // 458 px · 6 um
  EXPECT_TRUE(Contains(run.output, "ok: the calibration looks plausible")) << run.output;
}

TEST(CalibCommand, ImportKalibrAndOpenCv) {
  const std::string dir = OutDir();
  RunResult run = Fathom("calib import --from kalibr " + kFixtures + "kalibr/camchain.yaml --out " +
                         dir + "/kalibr.yaml");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_TRUE(Contains(run.output, "baseline 0.1101 m")) << run.output;

  run = Fathom("calib import --from opencv " + kFixtures + "opencv/intrinsics.yml " + kFixtures +
               "opencv/extrinsics.yml --size 640x480 --out " + dir + "/opencv.yaml");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  RigCalibration rig;
  std::string error;
  ASSERT_TRUE(ReadRigYaml(dir + "/opencv.yaml", &rig, &error)) << error;
  EXPECT_EQ(rig.cameras[0].width, 640);
  EXPECT_NEAR(rig.BaselineM(), 0.0833, 1e-3);
  EXPECT_EQ(Fathom("calib check " + dir + "/opencv.yaml").exit_code, 0);
}

TEST(CalibCommand, ImportErrorsExitNonZeroWithTheMessage) {
  const std::string dir = OutDir();
  RunResult run = Fathom("calib import --from opencv " + kFixtures + "opencv/intrinsics.yml " +
                         kFixtures + "opencv/extrinsics.yml --out " + dir + "/x.yaml");
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_TRUE(Contains(run.output, "--size")) << run.output;
  EXPECT_FALSE(std::filesystem::exists(dir + "/x.yaml"));

  run = Fathom("calib import --from opencv " + kFixtures +
               "opencv/intrinsics.yml --size 640 --out " + dir + "/x.yaml");
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_TRUE(Contains(run.output, "--size: expected WIDTHxHEIGHT")) << run.output;

  run = Fathom("calib import --from euroc " + kFixtures + "euroc/cam0/sensor.yaml --out " + dir +
               "/x.yaml");
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_TRUE(Contains(run.output, "expects two files")) << run.output;

  run = Fathom("calib import --from colmap a --out " + dir + "/x.yaml");
  EXPECT_NE(run.exit_code, 0);
  EXPECT_TRUE(Contains(run.output, "--from")) << run.output;
}

TEST(CalibCommand, CheckWarnsOnImplausibleRigs) {
  const std::string dir = OutDir();
  RigCalibration rig;
  rig.cameras[0] = CameraModel::Pinhole(1280, 1024, 800.0, 800.0, 639.5, 511.5);
  rig.cameras[1] = CameraModel::Pinhole(1280, 1024, 1100.0, 1100.0, 1000.0, 511.5);
  rig.cam1_from_cam0 = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(3.0, 0.0, 0.0));
  std::string error;
  ASSERT_TRUE(WriteRigYaml(rig, dir + "/odd.yaml", &error)) << error;
  RunResult run = Fathom("calib check " + dir + "/odd.yaml");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_TRUE(Contains(run.output, "warning: baseline is 3.000 m, more than 2 m")) << run.output;
  EXPECT_TRUE(Contains(run.output, "are the cameras swapped?")) << run.output;
  EXPECT_TRUE(Contains(run.output, "focal lengths differ by 38%")) << run.output;
  EXPECT_TRUE(Contains(run.output, "cam1: principal point (1000.0, 511.5) is far")) << run.output;

  rig.cam1_from_cam0 = Rigid3d::Identity();
  rig.cameras[1] = rig.cameras[0];
  ASSERT_TRUE(WriteRigYaml(rig, dir + "/same.yaml", &error)) << error;
  run = Fathom("calib check " + dir + "/same.yaml");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_TRUE(Contains(run.output, "baseline is 0.000 mm")) << run.output;
}

TEST(CalibCommand, UnreadableFilesExitOneWithTheReadersMessage) {
  const std::string dir = OutDir();
  std::ofstream(dir + "/bad.yaml") << "version: 1\ncam0: {model: pinhole-radtan}\n";
  RunResult run = Fathom("calib check " + dir + "/bad.yaml");
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_TRUE(Contains(run.output, "error: " + dir + "/bad.yaml: cam0.width: missing key"))
      << run.output;

  // A matrix whose rotation part is not a rotation.
  std::ofstream(dir + "/skew.yaml")
      << "version: 1\n"
         "cam0: {model: pinhole-radtan, width: 640, height: 480, fx: 500, fy: 500, cx: 320,"
         " cy: 240, distortion: [0, 0, 0, 0]}\n"
         "cam1: {model: pinhole-radtan, width: 640, height: 480, fx: 500, fy: 500, cx: 320,"
         " cy: 240, distortion: [0, 0, 0, 0]}\n"
         "cam1_from_cam0: [[1, 0.2, 0, -0.1], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n";
  run = Fathom("calib show " + dir + "/skew.yaml");
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_TRUE(Contains(run.output, "cam1_from_cam0: the rotation part is not a rotation matrix"))
      << run.output;

  run = Fathom("calib show " + dir + "/none.yaml");
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_TRUE(Contains(run.output, "none.yaml: cannot open")) << run.output;
}

}  // namespace
}  // namespace fathom
