// The COLMAP export checked by the real consumer: Debian's colmap reads the exported model
// (model_analyzer) and re-triangulates it from the exported poses (point_triangulator).
#include "drivers/camera/replay/ground_truth.h"
#include "firmware/survey/exports.h"
#include "firmware/survey/survey_format.h"
#include "firmware/survey/synthetic_survey.h"

#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>

namespace fathom {
namespace {

namespace fs = std::filesystem;
constexpr const char* kColmap = "/usr/bin/colmap";

// Runs a shell command, returns its exit status and its stdout+stderr.
int RunCommand(const std::string& command, std::string* output) {
  output->clear();
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buffer;
  size_t n;
  while ((n = fread(buffer.data(), 1, buffer.size(), pipe)) > 0) output->append(buffer.data(), n);
  return pclose(pipe);
}

struct Analysis {
  int cameras = -1, images = -1, registered = -1, points = -1, observations = -1;
  double mean_error_px = -1.0;
};

Analysis Analyze(const std::string& model_dir, std::string* output) {
  Analysis a;
  RunCommand(
      std::string("QT_QPA_PLATFORM=offscreen ") + kColmap + " model_analyzer --path " + model_dir,
      output);
  auto grab = [&](const char* label) {
    std::smatch m;
    if (std::regex_search(*output, m, std::regex(std::string(label) + R"(:\s*([0-9.]+))"))) {
      return std::stod(m[1]);
    }
    return -1.0;
  };
  a.cameras = int(grab("Cameras"));
  a.images = int(grab("Images"));
  a.registered = int(grab("Registered images"));
  a.points = int(grab("Points"));
  a.observations = int(grab("Observations"));
  a.mean_error_px = grab("Mean reprojection error");
  return a;
}

TEST(ColmapExportTest, RealColmapReadsAndRetriangulates) {
  if (!fs::exists(kColmap)) {
    GTEST_SKIP() << "colmap is not installed";
  }
  const std::string root = testing::TempDir() + "/fathom_colmap_export";
  fs::remove_all(root);
  SyntheticSurveyOptions options;
  options.pairs = 8;
  options.points = 400;
  options.pixel_noise = 0.3;  // a realistic tie-point noise
  SyntheticSurveyTruth truth;
  std::string error;
  ASSERT_TRUE(WriteSyntheticSurvey(root + "/survey", options, &truth, &error)) << error;
  Survey survey;
  ASSERT_TRUE(ReadSurvey(root + "/survey", &survey, nullptr, &error)) << error;
  ColmapExportStats stats;
  ASSERT_TRUE(ExportColmap(survey, root + "/colmap", {}, &stats, &error)) << error;
  EXPECT_EQ(stats.images, 16);
  EXPECT_GT(stats.points, 200);
  EXPECT_GT(stats.image_pairs, 10);
  EXPECT_LT(stats.mean_reprojection_error_px, 1.0);
  for (int k = 0; k < options.pairs; ++k) {
    EXPECT_TRUE(fs::exists(root + "/colmap/images/" + survey.images[k].left_image.substr(7)));
  }

  std::string output;
  const Analysis exported = Analyze(root + "/colmap/sparse/0", &output);
  std::printf("colmap model_analyzer on the export:\n%s\n", output.c_str());
  EXPECT_EQ(exported.cameras, 2) << output;
  EXPECT_EQ(exported.images, 16) << output;
  EXPECT_EQ(exported.registered, 16) << output;
  EXPECT_EQ(exported.points, stats.points) << output;
  EXPECT_GE(exported.mean_error_px, 0.0) << output;
  EXPECT_LT(exported.mean_error_px, 1.0) << output;

  // Triangulate afresh from the exported poses and the database's matches.
  fs::create_directories(root + "/colmap/triangulated");
  const int status = RunCommand(
      std::string("QT_QPA_PLATFORM=offscreen ") + kColmap + " point_triangulator --database_path " +
          root + "/colmap/database.db --image_path " + root + "/colmap/images --input_path " +
          root + "/colmap/sparse/0 --output_path " + root + "/colmap/triangulated --clear_points 1",
      &output);
  ASSERT_EQ(status, 0) << output;
  const Analysis triangulated = Analyze(root + "/colmap/triangulated", &output);
  std::printf("colmap model_analyzer after point_triangulator:\n%s\n", output.c_str());
  EXPECT_EQ(triangulated.registered, 16) << output;
  EXPECT_GT(triangulated.points, stats.points * 8 / 10) << output;
  EXPECT_GT(triangulated.mean_error_px, 0.0) << output;
  EXPECT_LT(triangulated.mean_error_px, 1.0) << output;
}

// images.txt's cam_from_world by image name.
std::map<std::string, Rigid3d> ReadColmapPoses(const std::string& images_txt) {
  std::map<std::string, Rigid3d> poses;
  std::ifstream in(images_txt);
  std::string line;
  bool header_line = true;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (header_line) {
      std::istringstream f(line);
      int id, camera;
      double qw, qx, qy, qz, tx, ty, tz;
      std::string name;
      f >> id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> camera >> name;
      poses[name] =
          Rigid3d(Eigen::Quaterniond(qw, qx, qy, qz).normalized(), Eigen::Vector3d(tx, ty, tz));
    }
    header_line = !header_line;
  }
  return poses;
}

// The rig configuration is the one COLMAP's rig_bundle_adjuster reads: after point_triangulator
// it adjusts the exported survey with the stereo baseline held (refine_relative_poses 0), and
// every snapshot's right camera stays at cam1_from_cam0 from its left one.
TEST(ColmapExportTest, RigBundleAdjusterKeepsTheStereoBaseline) {
  if (!fs::exists(kColmap)) GTEST_SKIP() << "colmap is not installed";
  const std::string root = testing::TempDir() + "/fathom_colmap_rig";
  fs::remove_all(root);
  SyntheticSurveyOptions options;
  options.pairs = 8;
  options.points = 400;
  options.pixel_noise = 0.3;
  SyntheticSurveyTruth truth;
  std::string error, output;
  ASSERT_TRUE(WriteSyntheticSurvey(root + "/survey", options, &truth, &error)) << error;
  Survey survey;
  ASSERT_TRUE(ReadSurvey(root + "/survey", &survey, nullptr, &error)) << error;
  ASSERT_TRUE(ExportColmap(survey, root + "/colmap", {}, nullptr, &error)) << error;
  std::string rig_json;
  ASSERT_TRUE(ReadTextFile(root + "/colmap/rig_config.json", &rig_json));
  for (const char* key : {"\"ref_camera_id\": 1", "\"camera_id\": 2", "\"image_prefix\": \"left/\"",
                          "\"image_prefix\": \"right/\"", "\"rel_tvec\"", "\"rel_qvec\""}) {
    EXPECT_NE(rig_json.find(key), std::string::npos) << key << "\n" << rig_json;
  }
  const std::string colmap = std::string("QT_QPA_PLATFORM=offscreen ") + kColmap;
  fs::create_directories(root + "/colmap/triangulated");
  fs::create_directories(root + "/colmap/rig_ba");
  ASSERT_EQ(
      RunCommand(colmap + " point_triangulator --database_path " + root +
                     "/colmap/database.db --image_path " + root + "/colmap/images --input_path " +
                     root + "/colmap/sparse/0 --output_path " + root + "/colmap/triangulated",
                 &output),
      0)
      << output;
  ASSERT_EQ(RunCommand(colmap + " rig_bundle_adjuster --input_path " + root +
                           "/colmap/triangulated --output_path " + root +
                           "/colmap/rig_ba --rig_config_path " + root +
                           "/colmap/rig_config.json --estimate_rig_relative_poses 0"
                           " --RigBundleAdjustment.refine_relative_poses 0",
                       &output),
            0)
      << output;
  EXPECT_NE(output.find("Snapshots: 8"), std::string::npos) << output;
  ASSERT_EQ(
      RunCommand(colmap + " model_converter --input_path " + root +
                     "/colmap/rig_ba --output_path " + root + "/colmap/rig_ba --output_type TXT",
                 &output),
      0)
      << output;
  const auto poses = ReadColmapPoses(root + "/colmap/rig_ba/images.txt");
  ASSERT_EQ(poses.size(), 16u);
  for (const ImageRow& row : survey.images) {
    const std::string t = std::to_string(row.t_ns) + ".png";
    const Rigid3d cam1_from_cam0 = poses.at("right/" + t) * poses.at("left/" + t).Inverse();
    const Rigid3d d = cam1_from_cam0 * survey.rig.cam1_from_cam0.Inverse();
    EXPECT_LT(d.translation().norm(), 1e-6) << t;
    EXPECT_LT(d.AngleRad(), 1e-6) << t;
  }
}

TEST(ColmapExportTest, MetashapeAnglesRoundTrip) {
  const Rigid3d pose(ExpSo3(Eigen::Vector3d(0.3, -0.7, 1.1)), Eigen::Vector3d(1, 2, 3));
  const Eigen::Matrix3d r = PhotogrammetricRotation(pose);
  const auto opk = OmegaPhiKappaFromRotation(r);
  EXPECT_LT((RotationFromOmegaPhiKappa(opk[0], opk[1], opk[2]) - r).norm(), 1e-12);
  // A camera looking straight down (−z world) with image top towards +y: ω = φ = κ = 0.
  const Rigid3d nadir(Eigen::Matrix3d(Eigen::Vector3d(1, -1, -1).asDiagonal()),
                      Eigen::Vector3d::Zero());
  const auto zero = OmegaPhiKappaFromRotation(PhotogrammetricRotation(nadir));
  EXPECT_NEAR(zero[0], 0.0, 1e-12);
  EXPECT_NEAR(zero[1], 0.0, 1e-12);
  EXPECT_NEAR(zero[2], 0.0, 1e-12);

  const std::string root = testing::TempDir() + "/fathom_metashape_export";
  fs::remove_all(root);
  SyntheticSurveyOptions options;
  options.pairs = 3;
  SyntheticSurveyTruth truth;
  std::string error;
  ASSERT_TRUE(WriteSyntheticSurvey(root + "/survey", options, &truth, &error)) << error;
  Survey survey;
  ASSERT_TRUE(ReadSurvey(root + "/survey", &survey, nullptr, &error)) << error;
  int lines = 0;
  ASSERT_TRUE(ExportMetashape(survey, root + "/reference.csv", &lines, &error)) << error;
  EXPECT_EQ(lines, 6);
  std::string text;
  ASSERT_TRUE(ReadTextFile(root + "/reference.csv", &text));
  EXPECT_NE(text.find("label,x,y,z,omega,phi,kappa\n"), std::string::npos);
  EXPECT_TRUE(
      fs::exists(root + "/reference_images/" + std::to_string(survey.images[0].t_ns) + "_R.png"));
}

// The survey folder's SHA256SUMS, checked by coreutils' sha256sum; a changed file fails it.
TEST(SurveyExportsTest, SurveyFolderCarriesSha256Sums) {
  const std::string root = testing::TempDir() + "/fathom_sha256sums";
  fs::remove_all(root);
  SyntheticSurveyOptions options;
  options.pairs = 3;
  SyntheticSurveyTruth truth;
  std::string error, output;
  ASSERT_TRUE(WriteSyntheticSurvey(root, options, &truth, &error)) << error;
  EXPECT_EQ(RunCommand("cd " + root + " && sha256sum --quiet -c SHA256SUMS", &output), 0) << output;
  std::string sums;
  ASSERT_TRUE(ReadTextFile(root + "/SHA256SUMS", &sums));
  for (const char* name : {"  survey.json\n", "  images.csv\n", "  sparse.ply\n",
                           "  sparse_map.ply\n", "  images/left/"}) {
    EXPECT_NE(sums.find(name), std::string::npos) << name;
  }
  std::ofstream(root + "/images.csv", std::ios::app) << "\n";
  EXPECT_NE(RunCommand("cd " + root + " && sha256sum --quiet -c SHA256SUMS", &output), 0);
}

// KITTI odometry poses, read back by the replay's own KITTI reader.
TEST(SurveyExportsTest, KittiTrajectoryReadsBack) {
  const std::string root = testing::TempDir() + "/fathom_kitti_export";
  fs::remove_all(root);
  SyntheticSurveyOptions options;
  options.pairs = 4;
  SyntheticSurveyTruth truth;
  std::string error;
  ASSERT_TRUE(WriteSyntheticSurvey(root + "/survey", options, &truth, &error)) << error;
  Survey survey;
  ASSERT_TRUE(ReadSurvey(root + "/survey", &survey, nullptr, &error)) << error;
  int rows = 0;
  ASSERT_TRUE(ExportKitti(survey, root + "/kitti", &rows, &error)) << error;
  EXPECT_EQ(rows, static_cast<int>(survey.trajectory.size()));
  std::vector<int64_t> times;
  for (const TrajectoryRow& r : survey.trajectory) times.push_back(r.t_ns);
  GroundTruth poses;
  ASSERT_TRUE(ReadKittiPoses(root + "/kitti/poses.txt", times, &poses, &error)) << error;
  ASSERT_EQ(poses.world_from_cam0.size(), survey.trajectory.size());
  const Rigid3d first_from_world = survey.trajectory.front().world_from_cam0.Inverse();
  for (size_t i = 0; i < poses.world_from_cam0.size(); ++i) {
    const Rigid3d expected = first_from_world * survey.trajectory[i].world_from_cam0;
    const Rigid3d d = expected.Inverse() * poses.world_from_cam0[i];
    EXPECT_LT(d.translation().norm(), 1e-6) << i;
    EXPECT_LT(d.AngleRad(), 1e-6) << i;
  }
}

// Binary PLY as the PLY text spells it: the header, then packed little-endian records.
TEST(SurveyExportsTest, BinaryPlyHoldsGsdMultiplicityAndColour) {
  const std::string root = testing::TempDir() + "/fathom_ply_export";
  fs::remove_all(root);
  SyntheticSurveyOptions options;
  options.pairs = 8;
  SyntheticSurveyTruth truth;
  std::string error;
  ASSERT_TRUE(WriteSyntheticSurvey(root + "/survey", options, &truth, &error)) << error;
  Survey survey;
  ASSERT_TRUE(ReadSurvey(root + "/survey", &survey, nullptr, &error)) << error;
  ASSERT_GT(survey.points.size(), 50u);
  ASSERT_TRUE(ExportBinaryPly(survey, survey.points, root + "/points.ply", &error)) << error;
  std::string ply;
  ASSERT_TRUE(ReadTextFile(root + "/points.ply", &ply));
  const std::string header = "ply\nformat binary_little_endian 1.0\n";
  ASSERT_EQ(ply.substr(0, header.size()), header);
  const size_t end = ply.find("end_header\n");
  ASSERT_NE(end, std::string::npos);
  const std::string head = ply.substr(0, end);
  EXPECT_NE(head.find("element vertex " + std::to_string(survey.points.size()) + "\n"),
            std::string::npos);
  EXPECT_NE(head.find("property double x\nproperty double y\nproperty double z\n"
                      "property float mean_gsd\nproperty uint multiplicity\n"
                      "property uchar red\nproperty uchar green\nproperty uchar blue\n"),
            std::string::npos);
  constexpr size_t kRecord = 3 * 8 + 4 + 4 + 3;
  ASSERT_EQ(ply.size() - end - 11, survey.points.size() * kRecord);
  int bright = 0;
  for (size_t i = 0; i < survey.points.size(); ++i) {
    const char* r = ply.data() + end + 11 + i * kRecord;
    double x;
    float gsd;
    uint32_t m;
    std::memcpy(&x, r, 8);
    std::memcpy(&gsd, r + 24, 4);
    std::memcpy(&m, r + 28, 4);
    EXPECT_EQ(x, survey.points[i].position.x());
    EXPECT_EQ(gsd, survey.points[i].mean_gsd_m);
    EXPECT_EQ(m, survey.points[i].multiplicity);
    bright += static_cast<uint8_t>(r[32]) > 150;  // the synthetic points are drawn at 220
  }
  EXPECT_GT(bright, static_cast<int>(survey.points.size()) / 2);
}

// Metashape cameras XML: well-formed (Python's XML parser), the documented elements, the right
// sensor a slave of the left with the rig's fixed offset, the right cameras naming their masters.
TEST(SurveyExportsTest, MetashapeXmlCarriesTheRig) {
  const std::string root = testing::TempDir() + "/fathom_metashape_xml";
  fs::remove_all(root);
  SyntheticSurveyOptions options;
  options.pairs = 3;
  SyntheticSurveyTruth truth;
  std::string error, output;
  ASSERT_TRUE(WriteSyntheticSurvey(root + "/survey", options, &truth, &error)) << error;
  Survey survey;
  ASSERT_TRUE(ReadSurvey(root + "/survey", &survey, nullptr, &error)) << error;
  int cameras = 0;
  ASSERT_TRUE(ExportMetashapeXml(survey, root + "/cameras.xml", &cameras, &error)) << error;
  EXPECT_EQ(cameras, 6);
  const std::string script =
      "import sys, xml.etree.ElementTree as E\n"
      "d = E.parse(sys.argv[1]).getroot(); c = d.find('chunk')\n"
      "s = c.find('sensors').findall('sensor'); assert len(s) == 2\n"
      "assert s[1].get('master_id') == '0' and s[0].get('master_id') is None\n"
      "loc = s[1].find('location'); print('loc', loc.get('x'), loc.get('y'), loc.get('z'))\n"
      "assert len(s[1].find('rotation').text.split()) == 9\n"
      "for k in ('f', 'cx', 'cy', 'k1', 'k2', 'k3', 'p1', 'p2'): assert s[0].find('calibration/' + "
      "k) is not None\n"
      "cams = c.find('cameras').findall('camera'); assert len(cams) == 6\n"
      "assert all(len(x.find('transform').text.split()) == 16 for x in cams)\n"
      "assert cams[1].get('master_id') == cams[0].get('id') and cams[1].get('sensor_id') == '1'\n"
      "print('ok')\n";
  std::ofstream(root + "/check.py") << script;
  ASSERT_EQ(RunCommand("python3 " + root + "/check.py " + root + "/cameras.xml", &output), 0)
      << output;
  const Eigen::Vector3d t = survey.rig.cam1_from_cam0.Inverse().translation();
  double x = 0, y = 0, z = 0;
  ASSERT_EQ(std::sscanf(output.c_str(), "loc %lf %lf %lf", &x, &y, &z), 3) << output;
  EXPECT_NEAR(x, t.x(), 1e-9);
  EXPECT_NEAR(y, t.y(), 1e-9);
  EXPECT_NEAR(z, t.z(), 1e-9);
  EXPECT_TRUE(
      fs::exists(root + "/cameras_images/" + std::to_string(survey.images[0].t_ns) + "_R.png"));
}

}  // namespace
}  // namespace fathom
