// The COLMAP export checked by the real consumer: Debian's colmap reads the exported model
// (model_analyzer) and re-triangulates it from the exported poses (point_triangulator).
#include "firmware/survey/exports.h"
#include "firmware/survey/survey_format.h"
#include "firmware/survey/synthetic_survey.h"

#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <regex>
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

}  // namespace
}  // namespace fathom
