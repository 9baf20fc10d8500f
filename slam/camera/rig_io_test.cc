// Tests of rig calibration I/O: round trips, the three importers, and every malformed-input case.
#include "slam/camera/rig_io.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>

namespace fathom {
namespace {

const std::string kFixtures = std::string(FATHOM_SOURCE_DIR) + "/tests/fixtures/calib/";

// A fresh folder per test for files the test writes.
std::string TestDir() {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  const std::filesystem::path dir = std::filesystem::path(testing::TempDir()) / "rig_io_test" /
                                    (std::string(info->test_suite_name()) + "." + info->name());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

std::string WriteFile(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
  return path;
}

RigCalibration SampleRig(CameraModelType type) {
  RigCalibration rig;
  for (int i = 0; i < 2; ++i) {
    CameraModel& c = rig.cameras[i];
    c.type = type;
    c.width = 1280;
    c.height = 1024;
    c.fx = 833.3333333333334 + i * 0.1;
    c.fy = 833.1 - i * 0.2;
    c.cx = 639.7 + i;
    c.cy = 511.3 - i;
    c.distortion = {-0.1 + 0.01 * i, 0.02, 1e-4, -2e-5,
                    type == CameraModelType::kFisheyeKb4 ? 0.0 : 0.001};
    if (type == CameraModelType::kFisheyeKb4) c.distortion = {0.01, -0.002, 3e-4, -1e-5, 0.0};
    c.pixel_pitch_um = 4.8;
  }
  rig.cam1_from_cam0 = Rigid3d(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.19, Eigen::Vector3d(0.1, 1.0, 0.05).normalized())),
      Eigen::Vector3d(-0.27, 0.001, 0.02));
  return rig;
}

void ExpectSameCamera(const CameraModel& a, const CameraModel& b) {
  EXPECT_EQ(a.type, b.type);
  EXPECT_EQ(a.width, b.width);
  EXPECT_EQ(a.height, b.height);
  EXPECT_EQ(a.fx, b.fx);
  EXPECT_EQ(a.fy, b.fy);
  EXPECT_EQ(a.cx, b.cx);
  EXPECT_EQ(a.cy, b.cy);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(a.distortion[i], b.distortion[i]) << i;
  EXPECT_EQ(a.pixel_pitch_um, b.pixel_pitch_um);
}

void ExpectSameTransform(const Rigid3d& a, const Rigid3d& b, double tolerance = 1e-12) {
  EXPECT_LT((a.Matrix() - b.Matrix()).cwiseAbs().maxCoeff(), tolerance);
}

// ---- fathom rig YAML -------------------------------------------------------------------------

TEST(RigYaml, RoundTripsPinholeAndFisheye) {
  const std::string dir = TestDir();
  for (CameraModelType type : {CameraModelType::kPinholeRadtan, CameraModelType::kFisheyeKb4}) {
    const RigCalibration rig = SampleRig(type);
    const std::string path = dir + "/rig.yaml";
    std::string error;
    ASSERT_TRUE(WriteRigYaml(rig, path, &error)) << error;
    RigCalibration back;
    ASSERT_TRUE(ReadRigYaml(path, &back, &error)) << error;
    ExpectSameCamera(rig.cameras[0], back.cameras[0]);
    ExpectSameCamera(rig.cameras[1], back.cameras[1]);
    ExpectSameTransform(rig.cam1_from_cam0, back.cam1_from_cam0);
    // A second round trip gives the same text: the writer is stable.
    EXPECT_EQ(RigYamlString(back), RigYamlString(rig));
  }
}

TEST(RigYaml, WriterRefusesAnInvalidRig) {
  RigCalibration rig = SampleRig(CameraModelType::kPinholeRadtan);
  rig.cameras[1].fx = -1.0;
  std::string error;
  EXPECT_FALSE(WriteRigYaml(rig, TestDir() + "/bad.yaml", &error));
  EXPECT_NE(error.find("cam1"), std::string::npos) << error;
}

TEST(RigYaml, MissingFileNamesTheFile) {
  RigCalibration rig;
  std::string error;
  EXPECT_FALSE(ReadRigYaml("/nonexistent/rig.yaml", &rig, &error));
  EXPECT_NE(error.find("/nonexistent/rig.yaml"), std::string::npos) << error;
}

// Each malformed variant of a good file, the field the message must name, and a word from
// what it must say was expected.
struct BadCase {
  const char* name;
  std::string from;  // text replaced in the good file
  std::string to;
  const char* field;
  const char* expected;
};

class RigYamlErrors : public testing::TestWithParam<BadCase> {};

TEST_P(RigYamlErrors, NameTheFileAndTheField) {
  const std::string good = RigYamlString(SampleRig(CameraModelType::kPinholeRadtan));
  std::string text = good;
  const BadCase& c = GetParam();
  const size_t at = text.find(c.from);
  ASSERT_NE(at, std::string::npos) << c.from;
  text.replace(at, c.from.size(), c.to);
  RigCalibration rig;
  std::string error;
  EXPECT_FALSE(ParseRigYaml(text, "my_rig.yaml", &rig, &error));
  EXPECT_EQ(error.rfind("my_rig.yaml: ", 0), 0u) << error;
  EXPECT_NE(error.find(c.field), std::string::npos) << error;
  EXPECT_NE(error.find(c.expected), std::string::npos) << error;
  // The good text parses, so the failure is the edit's.
  EXPECT_TRUE(ParseRigYaml(good, "my_rig.yaml", &rig, &error)) << error;
}

INSTANTIATE_TEST_SUITE_P(
    Cases, RigYamlErrors,
    testing::Values(
        BadCase{"MissingKey", "  fx: 833.4333333333334\n", "", "cam1.fx", "missing key"},
        BadCase{"WrongType", "  width: 1280\n", "  width: wide\n", "cam0.width",
                "positive whole number"},
        BadCase{"ListForNumber", "  fy: 833.1\n", "  fy: [1, 2]\n", "cam0.fy", "finite number"},
        BadCase{"WrongListSize", "distortion: [-0.1, 0.02, 1e-04, -2e-05, 0.001]",
                "distortion: [-0.1, 0.02, 1e-04]", "cam0.distortion", "4 to 5 numbers"},
        BadCase{"UnknownModel", "model: pinhole-radtan", "model: omni", "cam0.model",
                "pinhole-radtan or fisheye-kb4"},
        BadCase{"NegativeFocal", "  fx: 833.3333333333334\n", "  fx: -833\n", "cam0.fx",
                "positive number"},
        BadCase{"ZeroHeight", "  height: 1024\n", "  height: 0\n", "cam0.height",
                "positive whole number"},
        BadCase{"UnknownKey", "  pixel_pitch_um: 4.8\n", "  pixel_pitch_um: 4.8\n  fz: 3\n",
                "cam0.fz", "unknown key"},
        BadCase{"UnknownTopKey", "version: 1\n", "version: 1\nbaseline: 0.3\n", "baseline",
                "unknown key"},
        BadCase{"NewerVersion", "version: 1\n", "version: 7\n", "version", "newer"},
        BadCase{"MissingVersion", "version: 1\n", "", "version", "missing key"},
        BadCase{"MatrixTooFewRows", "  - [0, 0, 0, 1]\n", "", "cam1_from_cam0", "4x4"},
        BadCase{"MatrixShortRow", "  - [0, 0, 0, 1]\n", "  - [0, 0, 1]\n", "cam1_from_cam0[3]",
                "4 numbers"},
        BadCase{"MatrixLastRow", "  - [0, 0, 0, 1]\n", "  - [0, 0, 0.5, 1]\n", "cam1_from_cam0",
                "0 0 0 1"},
        BadCase{"NotARotation", "  - [0.98", "  - [1.98", "cam1_from_cam0", "rotation"},
        BadCase{"NegativePitch", "  pixel_pitch_um: 4.8\n", "  pixel_pitch_um: -4.8\n",
                "cam0.pixel_pitch_um", ">= 0"},
        BadCase{"NotYaml", "version: 1\n", "version: [1\n", "line", "YAML"}),
    [](const testing::TestParamInfo<BadCase>& info) { return std::string(info.param.name); });

TEST(RigYaml, CameraMustBeAMap) {
  RigCalibration rig;
  std::string error;
  EXPECT_FALSE(
      ParseRigYaml("version: 1\ncam0: 3\ncam1: {}\ncam1_from_cam0: []\n", "r.yaml", &rig, &error));
  EXPECT_EQ(error, "r.yaml: cam0: expected a map of keys, got \"3\".");
}

TEST(RigYaml, Kb4RejectsFiveCoefficients) {
  std::string text = RigYamlString(SampleRig(CameraModelType::kFisheyeKb4));
  const std::string from = "distortion: [0.01, -0.002, 3e-04, -1e-05]";
  const size_t at = text.find(from);
  ASSERT_NE(at, std::string::npos) << text;
  text.replace(at, from.size(), "distortion: [0.01, -0.002, 3e-04, -1e-05, 0.1]");
  RigCalibration rig;
  std::string error;
  EXPECT_FALSE(ParseRigYaml(text, "fish.yaml", &rig, &error));
  EXPECT_NE(error.find("fish.yaml: cam0.distortion: expected a list of 4 numbers"),
            std::string::npos)
      << error;
}

// ---- EuRoC ----------------------------------------------------------------------------------

TEST(Euroc, ImportsTheMachineHallRig) {
  RigCalibration rig;
  std::string error;
  ASSERT_TRUE(ImportEurocRig(kFixtures + "euroc/cam0/sensor.yaml",
                             kFixtures + "euroc/cam1/sensor.yaml", &rig, &error))
      << error;
  EXPECT_EQ(rig.cameras[0].width, 752);
  EXPECT_EQ(rig.cameras[0].height, 480);
  EXPECT_DOUBLE_EQ(rig.cameras[0].fx, 458.654);
  EXPECT_DOUBLE_EQ(rig.cameras[1].cy, 255.238);
  EXPECT_DOUBLE_EQ(rig.cameras[1].distortion[3], -3.55590700e-05);
  EXPECT_EQ(rig.cameras[1].distortion[4], 0.0);
  EXPECT_EQ(rig.cameras[0].type, CameraModelType::kPinholeRadtan);
  // EuRoC's stereo baseline is 11.0 cm with cam1 to the right: x_cam1 ≈ x_cam0 − 0.11.
  EXPECT_NEAR(rig.BaselineM(), 0.1100778, 1e-6);
  EXPECT_NEAR(rig.cam1_from_cam0.translation().x(), -0.1100738, 1e-6);
  EXPECT_LT(rig.cam1_from_cam0.AngleRad(), 0.02);
}

// Every spelling EuRoC and Kalibr use for the two models, on the published file.
TEST(Euroc, ReadsEverySpellingOfThePublishedFile) {
  const std::string dir = TestDir();
  std::ifstream in(kFixtures + "euroc/cam0/sensor.yaml");
  const std::string published((std::istreambuf_iterator<char>(in)),
                              std::istreambuf_iterator<char>());
  ASSERT_NE(published.find("distortion_model: radial-tangential\n"), std::string::npos);
  struct Case {
    std::string model;
    bool with_yaml_directive;
    CameraModelType type;
  };
  for (const Case& c : {Case{"radial-tangential", false, CameraModelType::kPinholeRadtan},
                        Case{"radial-tangential", true, CameraModelType::kPinholeRadtan},
                        Case{"radtan", false, CameraModelType::kPinholeRadtan},
                        Case{"equidistant", false, CameraModelType::kFisheyeKb4}}) {
    std::string text = published;
    text.replace(text.find("radial-tangential"), std::string("radial-tangential").size(), c.model);
    if (c.with_yaml_directive) text = "%YAML:1.0\n" + text;  // as some copies carry it
    const std::string path = WriteFile(dir + "/sensor.yaml", text);
    EurocCamera camera;
    std::string error;
    ASSERT_TRUE(ReadEurocSensorYaml(path, &camera, &error)) << c.model << ": " << error;
    EXPECT_EQ(camera.camera.type, c.type) << c.model;
    EXPECT_EQ(camera.rate_hz, 20.0);
    EXPECT_EQ(camera.camera.width, 752);
    EXPECT_DOUBLE_EQ(camera.camera.cy, 248.375);  // before the trailing "#fu, fv, cu, cv"
    EXPECT_DOUBLE_EQ(camera.camera.distortion[3], 1.76187114e-05);
    EXPECT_DOUBLE_EQ(camera.body_from_cam.translation().y(), -0.064676986768);
    EXPECT_NEAR(camera.body_from_cam.Matrix()(2, 0), -0.0257744366974, 1e-12);
  }
}

// leica0/sensor.yaml (sensor_type: position) carries only the prism's T_BS.
TEST(Euroc, ReadsTheLeicaPrismTransform) {
  Rigid3d body_from_prism;
  std::string error;
  ASSERT_TRUE(
      ReadEurocSensorTransform(kFixtures + "euroc/leica0/sensor.yaml", &body_from_prism, &error))
      << error;
  EXPECT_DOUBLE_EQ(body_from_prism.translation().x(), 7.48903e-02);
  EXPECT_DOUBLE_EQ(body_from_prism.translation().z(), -1.20209e-01);
  EXPECT_LT(body_from_prism.AngleRad(), 1e-12);
  // A camera's reader refuses it, naming the field.
  EurocCamera camera;
  EXPECT_FALSE(ReadEurocSensorYaml(kFixtures + "euroc/leica0/sensor.yaml", &camera, &error));
  EXPECT_NE(error.find("leica0/sensor.yaml: sensor_type: expected camera, got \"position\""),
            std::string::npos)
      << error;
}

TEST(Euroc, WriterUsesEurocsSpelling) {
  const std::string dir = TestDir();
  const RigCalibration rig = SampleRig(CameraModelType::kPinholeRadtan);
  std::string error;
  ASSERT_TRUE(WriteEurocSensorYaml(rig.cameras[0], Rigid3d::Identity(), dir + "/s.yaml", &error));
  std::ifstream in(dir + "/s.yaml");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("\ndistortion_model: radial-tangential\n"), std::string::npos) << text;
}

TEST(Euroc, WriteReadRoundTrip) {
  const std::string dir = TestDir();
  for (CameraModelType type : {CameraModelType::kPinholeRadtan, CameraModelType::kFisheyeKb4}) {
    const RigCalibration rig = SampleRig(type);
    const Rigid3d body_from_cam = rig.cam1_from_cam0;
    std::string error;
    ASSERT_TRUE(
        WriteEurocSensorYaml(rig.cameras[0], body_from_cam, dir + "/sensor.yaml", &error, 30.0))
        << error;
    EurocCamera back;
    ASSERT_TRUE(ReadEurocSensorYaml(dir + "/sensor.yaml", &back, &error)) << error;
    ExpectSameCamera(rig.cameras[0], back.camera);
    ExpectSameTransform(body_from_cam, back.body_from_cam);
    EXPECT_EQ(back.rate_hz, 30.0);
  }
}

TEST(Euroc, WrittenRigImportsBack) {
  const std::string dir = TestDir();
  const RigCalibration rig = SampleRig(CameraModelType::kPinholeRadtan);
  // The renderer's way: cam0 at the body origin, cam1 at body_from_cam1.
  const Rigid3d body_from_cam0 = Rigid3d::Identity();
  const Rigid3d body_from_cam1 = rig.cam1_from_cam0.Inverse();
  std::string error;
  ASSERT_TRUE(WriteEurocSensorYaml(rig.cameras[0], body_from_cam0, dir + "/s0.yaml", &error));
  ASSERT_TRUE(WriteEurocSensorYaml(rig.cameras[1], body_from_cam1, dir + "/s1.yaml", &error));
  RigCalibration back;
  ASSERT_TRUE(ImportEurocRig(dir + "/s0.yaml", dir + "/s1.yaml", &back, &error)) << error;
  ExpectSameTransform(rig.cam1_from_cam0, back.cam1_from_cam0, 1e-12);
  ExpectSameCamera(rig.cameras[1], back.cameras[1]);
}

TEST(Euroc, ErrorsNameTheFileAndTheField) {
  const std::string dir = TestDir();
  std::ifstream in(kFixtures + "euroc/cam0/sensor.yaml");
  const std::string good((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  struct Case {
    std::string from, to, field, expected;
  };
  const Case cases[] = {
      {"  rows: 4\n", "  rows: 3\n", "T_BS", "4x4"},
      {"intrinsics: [458.654, 457.296, 367.215, 248.375]", "", "intrinsics", "missing key"},
      {"intrinsics: [458.654,", "intrinsics: [-458.654,", "intrinsics", "positive focal"},
      {"distortion_model: radial-tangential", "distortion_model: fov", "distortion_model",
       "radial-tangential, radtan or equidistant"},
      {"distortion_model: radial-tangential", "distortion_model: radial_tangential",
       "distortion_model", "radial-tangential, radtan or equidistant"},
      {"distortion_model: radial-tangential", "distortion_model: plumb_bob", "distortion_model",
       "radial-tangential, radtan or equidistant"},
      {"distortion_model: radial-tangential", "distortion_model: RadTan", "distortion_model",
       "radial-tangential, radtan or equidistant"},
      {"distortion_model: radial-tangential\n", "", "distortion_model", "missing key"},
      {"sensor_type: camera", "sensor_type: imu", "sensor_type", "expected camera"},
      {"distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]",
       "distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359]", "distortion_coefficients",
       "4 to 5 numbers"},
      {"camera_model: pinhole", "camera_model: omni", "camera_model", "pinhole"},
      {"resolution: [752, 480]", "resolution: [752]", "resolution", "2 numbers"},
      {"0.0148655429818, -0.999880929698", "0.5, -0.999880929698", "T_BS", "rotation"},
      {"rate_hz: 20", "rate_hz: fast", "rate_hz", "finite number"},
  };
  for (const Case& c : cases) {
    std::string text = good;
    const size_t at = text.find(c.from);
    ASSERT_NE(at, std::string::npos) << c.from;
    text.replace(at, c.from.size(), c.to);
    const std::string path = WriteFile(dir + "/sensor.yaml", text);
    EurocCamera camera;
    std::string error;
    EXPECT_FALSE(ReadEurocSensorYaml(path, &camera, &error)) << c.from;
    EXPECT_EQ(error.rfind(path + ": " + c.field, 0), 0u) << error;
    EXPECT_NE(error.find(c.expected), std::string::npos) << error;
  }
}

// ---- OpenCV ---------------------------------------------------------------------------------

TEST(OpenCv, ImportsIntrinsicsAndExtrinsicsFiles) {
  OpenCvImportOptions options;
  options.width = 640;
  options.height = 480;
  RigCalibration rig;
  std::string error;
  ASSERT_TRUE(
      ImportOpenCvStereo({kFixtures + "opencv/intrinsics.yml", kFixtures + "opencv/extrinsics.yml"},
                         options, &rig, &error))
      << error;
  EXPECT_DOUBLE_EQ(rig.cameras[0].fx, 5.3480326845051309e+02);
  EXPECT_DOUBLE_EQ(rig.cameras[1].cx, 3.3455744527912015e+02);
  EXPECT_DOUBLE_EQ(rig.cameras[0].distortion[1], -1.0354662043042675e+00);
  EXPECT_EQ(rig.cameras[1].width, 640);
  EXPECT_NEAR(rig.cam1_from_cam0.translation().x(), -8.3345212287642341e-02, 1e-15);
  EXPECT_NEAR(rig.cam1_from_cam0.AngleRad(), std::sqrt(0.01 * 0.01 + 0.02 * 0.02 + 0.005 * 0.005),
              1e-9);
}

TEST(OpenCv, ImportsOneMergedFileWithTheImageSize) {
  const std::string dir = TestDir();
  std::ifstream a(kFixtures + "opencv/intrinsics.yml"), b(kFixtures + "opencv/extrinsics.yml");
  std::string intrinsics((std::istreambuf_iterator<char>(a)), std::istreambuf_iterator<char>());
  std::string extrinsics((std::istreambuf_iterator<char>(b)), std::istreambuf_iterator<char>());
  extrinsics.erase(0, extrinsics.find('\n') + 1);  // the second "%YAML:1.0"
  const std::string path = WriteFile(
      dir + "/stereo.yml", intrinsics + "image_width: 640\nimage_height: 480\n" + extrinsics);
  RigCalibration rig;
  std::string error;
  ASSERT_TRUE(ImportOpenCvStereo({path}, {}, &rig, &error)) << error;
  EXPECT_EQ(rig.cameras[0].height, 480);
  EXPECT_NEAR(rig.BaselineM(), 0.0833, 1e-3);

  // A given size that disagrees with the file's is an error, not a silent choice.
  OpenCvImportOptions options;
  options.width = 1280;
  options.height = 960;
  EXPECT_FALSE(ImportOpenCvStereo({path}, options, &rig, &error));
  EXPECT_NE(error.find("image_width"), std::string::npos) << error;
}

TEST(OpenCv, ShippedSampleIntrinsicsParse) {
  const std::string shipped = "/usr/share/doc/opencv-doc/examples/data/intrinsics.yml";
  if (!std::filesystem::exists(shipped)) GTEST_SKIP() << "opencv-doc is not installed";
  OpenCvImportOptions options;
  options.width = 640;
  options.height = 480;
  RigCalibration rig;
  std::string error;
  ASSERT_TRUE(
      ImportOpenCvStereo({shipped, kFixtures + "opencv/extrinsics.yml"}, options, &rig, &error))
      << error;
  EXPECT_DOUBLE_EQ(rig.cameras[1].cy, 2.4205324573376600e+02);
}

TEST(OpenCv, ErrorsNameTheFileAndTheField) {
  const std::string dir = TestDir();
  std::ifstream a(kFixtures + "opencv/intrinsics.yml"), b(kFixtures + "opencv/extrinsics.yml");
  const std::string intrinsics((std::istreambuf_iterator<char>(a)),
                               std::istreambuf_iterator<char>());
  const std::string extrinsics((std::istreambuf_iterator<char>(b)),
                               std::istreambuf_iterator<char>());
  OpenCvImportOptions options;
  options.width = 640;
  options.height = 480;
  RigCalibration rig;
  std::string error;

  // No size anywhere.
  EXPECT_FALSE(
      ImportOpenCvStereo({kFixtures + "opencv/intrinsics.yml", kFixtures + "opencv/extrinsics.yml"},
                         {}, &rig, &error));
  EXPECT_NE(error.find("--size"), std::string::npos) << error;

  // Only the intrinsics: R is missing.
  EXPECT_FALSE(ImportOpenCvStereo({kFixtures + "opencv/intrinsics.yml"}, options, &rig, &error));
  EXPECT_NE(error.find("intrinsics.yml: R: missing key"), std::string::npos) << error;

  struct Case {
    bool in_intrinsics;
    std::string from, to, field, expected;
  };
  const Case cases[] = {
      {true, "M1: !!opencv-matrix\n   rows: 3", "M1: !!opencv-matrix\n   rows: 2", "M1", "3x3"},
      {true, "data: [ 5.3480326845051309e+02, 0., 3.3568643204394891e+02",
       "data: [ -5.3480326845051309e+02, 0., 3.3568643204394891e+02", "M1", "positive focal"},
      {true, "data: [ 2.9589439552724328e-01, -1.0354662043042675e+00, 0., 0., 0. ]",
       "data: [ 2.9589439552724328e-01, -1.0354662043042675e+00, 0., 0., 0. , 0.1, 0, 0]", "D1",
       "5 numbers"},  // 8 entries for a 1x5 header: wrong size
      {false, "       9.9993750273432713e-01,", "       1.5,", "R", "rotation"},
      {false, "T: !!opencv-matrix\n   rows: 3", "T: !!opencv-matrix\n   rows: 2", "T", "data"},
      {false,
       "T: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ -8.3345212287642341e-02",
       "T: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ x", "T.data[0]",
       "finite number"},
  };
  for (const Case& c : cases) {
    std::string text = c.in_intrinsics ? intrinsics : extrinsics;
    const size_t at = text.find(c.from);
    ASSERT_NE(at, std::string::npos) << c.from;
    text.replace(at, c.from.size(), c.to);
    const std::string bad =
        WriteFile(dir + (c.in_intrinsics ? "/intrinsics.yml" : "/extrinsics.yml"), text);
    const std::string other =
        kFixtures + (c.in_intrinsics ? "opencv/extrinsics.yml" : "opencv/intrinsics.yml");
    EXPECT_FALSE(ImportOpenCvStereo({bad, other}, options, &rig, &error)) << c.from;
    EXPECT_EQ(error.rfind(bad + ": " + c.field, 0), 0u) << error;
    EXPECT_NE(error.find(c.expected), std::string::npos) << error;
  }
}

TEST(OpenCv, RejectsRationalModelAndXml) {
  const std::string dir = TestDir();
  std::ifstream a(kFixtures + "opencv/intrinsics.yml");
  std::string text((std::istreambuf_iterator<char>(a)), std::istreambuf_iterator<char>());
  const std::string from =
      "   cols: 5\n   dt: d\n   data: [ 2.9589439552724328e-01, -1.0354662043042675e+00, 0., 0., "
      "0. ]";
  const size_t at = text.find(from);
  ASSERT_NE(at, std::string::npos);
  text.replace(at, from.size(),
               "   cols: 8\n   dt: d\n   data: [ 0.29, -1.03, 0., 0., 0., 0.5, 0., 0. ]");
  const std::string path = WriteFile(dir + "/intrinsics.yml", text);
  OpenCvImportOptions options;
  options.width = 640;
  options.height = 480;
  RigCalibration rig;
  std::string error;
  EXPECT_FALSE(
      ImportOpenCvStereo({path, kFixtures + "opencv/extrinsics.yml"}, options, &rig, &error));
  EXPECT_NE(error.find(path + ": D1: coefficient 5 is not 0"), std::string::npos) << error;

  const std::string xml = WriteFile(
      dir + "/intrinsics.xml", "<?xml version=\"1.0\"?>\n<opencv_storage>\n</opencv_storage>\n");
  EXPECT_FALSE(ImportOpenCvStereo({xml}, options, &rig, &error));
  EXPECT_NE(error.find(xml + ": OpenCV XML"), std::string::npos) << error;
}

// ---- Kalibr ---------------------------------------------------------------------------------

TEST(Kalibr, ImportsCamchainLikeEuroc) {
  RigCalibration kalibr, euroc;
  std::string error;
  ASSERT_TRUE(ImportKalibrCamchain(kFixtures + "kalibr/camchain.yaml", &kalibr, &error)) << error;
  ASSERT_TRUE(ImportEurocRig(kFixtures + "euroc/cam0/sensor.yaml",
                             kFixtures + "euroc/cam1/sensor.yaml", &euroc, &error))
      << error;
  ExpectSameCamera(kalibr.cameras[0], euroc.cameras[0]);
  ExpectSameCamera(kalibr.cameras[1], euroc.cameras[1]);
  // The fixture's T_cn_cnm1 was computed from the EuRoC T_BS pair.
  ExpectSameTransform(kalibr.cam1_from_cam0, euroc.cam1_from_cam0, 1e-9);
}

// TUM-VI's dso/camchain.yaml: two 512x512 Kannala-Brandt cameras, 10.1 cm apart, and cam0's
// T_cam_imu (the IMU is the body frame of its mocap ground truth).
TEST(Kalibr, ImportsTheTumViCamchain) {
  RigCalibration rig;
  std::optional<Rigid3d> cam0_from_imu;
  std::string error;
  ASSERT_TRUE(ImportKalibrCamchain(kFixtures + "tumvi/camchain.yaml", &rig, &error, &cam0_from_imu))
      << error;
  for (const CameraModel& c : rig.cameras) {
    EXPECT_EQ(c.type, CameraModelType::kFisheyeKb4);
    EXPECT_EQ(c.width, 512);
    EXPECT_EQ(c.height, 512);
  }
  EXPECT_DOUBLE_EQ(rig.cameras[0].fx, 190.97847715128717);
  EXPECT_DOUBLE_EQ(rig.cameras[0].distortion[3], 0.00020293673591811182);  // the wrapped line
  EXPECT_DOUBLE_EQ(rig.cameras[1].cy, 254.91723064636983);
  EXPECT_NEAR(rig.BaselineM(), 0.10108, 1e-4);
  ASSERT_TRUE(cam0_from_imu.has_value());
  EXPECT_DOUBLE_EQ(cam0_from_imu->translation().x(), 0.04727988224914392);
  // cam1_from_cam0 agrees with the two T_cam_imu: cam1_from_imu · imu_from_cam0.
  Eigen::Matrix4d cam1_from_imu;
  cam1_from_imu << -0.9995110484978581, 0.030299116376600627, -0.0077218830287333565,
      -0.053697434688869734, 0.008104079263822521, 0.012511643720192351, -0.9998888851620987,
      -0.046131737923635924, -0.030199136245891378, -0.9994625667418545, -0.012751072573940885,
      -0.07149261284195751, 0, 0, 0, 1;
  const Eigen::Matrix4d implied = cam1_from_imu * cam0_from_imu->Inverse().Matrix();
  EXPECT_LT((implied - rig.cam1_from_cam0.Matrix()).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(Kalibr, ErrorsNameTheFileAndTheField) {
  const std::string dir = TestDir();
  std::ifstream in(kFixtures + "kalibr/camchain.yaml");
  const std::string good((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  struct Case {
    std::string from, to, field, expected;
  };
  const Case cases[] = {
      {"  camera_model: pinhole\n  distortion_coeffs: [-0.28340811",
       "  camera_model: omni\n  distortion_coeffs: [-0.28340811", "cam0.camera_model", "pinhole"},
      {"  T_cn_cnm1:\n", "  T_cn_cnm0:\n", "cam1.T_cn_cnm1", "missing key"},
      {"  - [0.0, 0.0, 0.0, 1.0]\n  cam_overlaps: [0]", "  cam_overlaps: [0]", "cam1.T_cn_cnm1",
       "4x4"},
      {"[0.9999972564774497,", "[0.5,", "cam1.T_cn_cnm1", "rotation"},
      {"  distortion_model: radtan\n  intrinsics: [457.587",
       "  distortion_model: fov\n  intrinsics: [457.587", "cam1.distortion_model",
       "radtan, equidistant or none"},
      {"intrinsics: [458.654, 457.296, 367.215, 248.375]", "intrinsics: [458.654, 457.296]",
       "cam0.intrinsics", "4 numbers"},
      {"resolution: [752, 480]\n  rostopic: /cam1", "resolution: 752\n  rostopic: /cam1",
       "cam1.resolution", "2 numbers"},
      // Found by fuzzing (tests/fuzz/corpus/calibration/crash-9d8a5dcc...): a size beyond int
      // was cast to int (undefined) before any check.
      {"resolution: [752, 480]\n  rostopic: /cam1",
       "resolution: [5123060000000, 480]\n  rostopic: /cam1", "cam1.resolution",
       "expected two positive whole numbers"},
      {"cam1:\n", "camB:\n", "cam1", "missing key"},
  };
  for (const Case& c : cases) {
    std::string text = good;
    const size_t at = text.find(c.from);
    ASSERT_NE(at, std::string::npos) << c.from;
    text.replace(at, c.from.size(), c.to);
    const std::string path = WriteFile(dir + "/camchain.yaml", text);
    RigCalibration rig;
    std::string error;
    EXPECT_FALSE(ImportKalibrCamchain(path, &rig, &error)) << c.from;
    EXPECT_EQ(error.rfind(path + ": " + c.field, 0), 0u) << error;
    EXPECT_NE(error.find(c.expected), std::string::npos) << error;
  }
}

}  // namespace
}  // namespace fathom
