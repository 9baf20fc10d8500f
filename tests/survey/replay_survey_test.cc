// End to end: `fathom replay` on a rendered dataset writes the survey folder fathomd writes;
// `fathom survey check` passes on it, the COLMAP export of it is read by Debian's colmap, the
// folder replays again as a dataset, and a folder that is not a replay's is never overwritten.
#include "firmware/survey/survey_format.h"
#include "slam/camera/rig_io.h"
#include "tests/support/run_command.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>

namespace fathom {
namespace {

namespace fs = std::filesystem;
constexpr const char* kColmap = "/usr/bin/colmap";

std::string Fathom() { return FATHOM_BIN; }

nlohmann::json ReadJson(const fs::path& path) {
  std::string text;
  EXPECT_TRUE(ReadTextFile(path.string(), &text)) << path;
  return nlohmann::json::parse(text, nullptr, false);
}

int CountLines(const fs::path& path, bool skip_comments) {
  std::ifstream in(path);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) n += !line.empty() && !(skip_comments && line[0] == '#');
  return n;
}

double Grab(const std::string& text, const char* label) {
  std::smatch m;
  if (std::regex_search(text, m, std::regex(std::string(label) + R"(:\s*([0-9.]+))"))) {
    return std::stod(m[1]);
  }
  return -1.0;
}

class ReplaySurveyTest : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new fs::path(fs::path(FATHOM_BINARY_DIR) / "tests/survey/replay_survey");
    fs::remove_all(*root_);
    fs::create_directories(*root_);
    code_ = RunCommand(Fathom() + " replay " + std::string(FATHOM_FIXTURE_DIR) + " --out " +
                           (*root_ / "survey").string(),
                       output_ = new std::string);
  }
  static void TearDownTestSuite() {
    delete root_;
    delete output_;
  }
  static fs::path* root_;
  static std::string* output_;
  static int code_;
};
fs::path* ReplaySurveyTest::root_ = nullptr;
std::string* ReplaySurveyTest::output_ = nullptr;
int ReplaySurveyTest::code_ = -1;

TEST_F(ReplaySurveyTest, WritesTheSurveyFolderFathomdWrites) {
  ASSERT_EQ(code_, 0) << *output_;
  const fs::path dir = *root_ / "survey";
  EXPECT_NE(output_->find("pairs saved; wrote the survey folder"), std::string::npos) << *output_;
  for (const char* name : {kSurveyJson, kCalibrationYaml, kTrajectoryCsv, kTrajectoryTum,
                           kImagesCsv, kObservationsCsv, kSparsePly, "stats.json"}) {
    EXPECT_TRUE(fs::is_regular_file(dir / name)) << name;
  }
  Survey survey;
  SurveyReadReport report;
  std::string error;
  ASSERT_TRUE(ReadSurvey(dir.string(), &survey, &report, &error)) << error;
  EXPECT_EQ(report.torn_lines, 0);
  EXPECT_EQ(report.bad_lines, 0);

  // Every trusted frame in trajectory.csv and .tum (issue 6's file, which scripts read).
  const nlohmann::json stats = ReadJson(dir / "stats.json");
  const int tracked = stats["frames_tracked"];
  EXPECT_GE(tracked, 140);
  EXPECT_EQ(static_cast<int>(survey.trajectory.size()), tracked);
  EXPECT_EQ(CountLines(dir / kTrajectoryTum, true), tracked);

  // The overlap rule over a 3 m path: a handful of pairs, each with both cameras' poses.
  const int pairs = static_cast<int>(survey.images.size());
  EXPECT_GE(pairs, 3);
  EXPECT_LT(pairs, tracked / 4);
  int saved_flags = 0;
  for (const TrajectoryRow& row : survey.trajectory) saved_flags += row.saved;
  EXPECT_EQ(saved_flags, pairs);
  const Rigid3d cam0_from_cam1 = survey.rig.cam1_from_cam0.Inverse();
  for (const ImageRow& row : survey.images) {
    const Rigid3d expected = row.world_from_cam0 * cam0_from_cam1;
    EXPECT_LT((row.world_from_cam1.translation() - expected.translation()).norm(), 1e-6);
    EXPECT_LT(row.world_from_cam1.rotation().angularDistance(expected.rotation()), 1e-6);
    // Full resolution, lossless: the dataset's own image size.
    const cv::Mat left = cv::imread((dir / row.left_image).string(), cv::IMREAD_UNCHANGED);
    const cv::Mat right = cv::imread((dir / row.right_image).string(), cv::IMREAD_UNCHANGED);
    EXPECT_EQ(left.cols, survey.rig.cameras[0].width);
    EXPECT_EQ(left.rows, survey.rig.cameras[0].height);
    EXPECT_EQ(right.cols, survey.rig.cameras[1].width);
  }
  EXPECT_GT(survey.observations.size(), static_cast<size_t>(pairs) * 100);
  // sparse_map.ply: the whole map; sparse.ply: the tie points, each in >= 3 saved pairs.
  std::string map_text;
  std::vector<SparsePoint> map;
  ASSERT_TRUE(ReadTextFile((dir / kSparseMapPly).string(), &map_text));
  ASSERT_TRUE(ParseSparsePly(map_text, kSparseMapPly, &map, &error)) << error;
  EXPECT_GT(map.size(), 500u);
  int observed = 0;
  for (const SparsePoint& p : map) observed += p.multiplicity > 0;
  EXPECT_GT(observed, 100);
  EXPECT_GT(survey.points.size(), 50u);
  EXPECT_LT(survey.points.size(), map.size());
  for (const SparsePoint& p : survey.points) EXPECT_GE(p.multiplicity, 3u) << p.id;

  const nlohmann::json j = ReadJson(dir / kSurveyJson);
  EXPECT_EQ(j["closed"], true);
  EXPECT_TRUE(j["config"].contains("replay"));
  EXPECT_EQ(j["summary"]["pairs_saved"], pairs);
  EXPECT_EQ(j["summary"]["pairs_dropped"], 0);
  EXPECT_EQ(j["summary"]["rows_dropped"], 0);
}

TEST_F(ReplaySurveyTest, SurveyCheckPassesAndColmapReadsTheExport) {
  ASSERT_EQ(code_, 0) << *output_;
  const fs::path dir = *root_ / "survey";
  std::string output;
  EXPECT_EQ(RunCommand(Fathom() + " survey check " + dir.string() + " --dry-run", &output), 0)
      << output;
  const fs::path colmap = *root_ / "colmap";
  ASSERT_EQ(RunCommand(Fathom() + " export colmap " + dir.string() + " --out " + colmap.string(),
                       &output),
            0)
      << output;
  EXPECT_TRUE(fs::is_regular_file(colmap / "sparse/0/images.txt")) << output;
  if (!fs::exists(kColmap)) GTEST_SKIP() << "colmap is not installed";
  Survey survey;
  std::string error;
  ASSERT_TRUE(ReadSurvey(dir.string(), &survey, nullptr, &error)) << error;
  RunCommand(std::string("QT_QPA_PLATFORM=offscreen ") + kColmap + " model_analyzer --path " +
                 (colmap / "sparse/0").string(),
             &output);
  std::printf("colmap model_analyzer on the replayed survey's export:\n%s\n", output.c_str());
  const int images = 2 * static_cast<int>(survey.images.size());
  EXPECT_EQ(static_cast<int>(Grab(output, "Images")), images) << output;
  EXPECT_EQ(static_cast<int>(Grab(output, "Registered images")), images) << output;
  EXPECT_GT(Grab(output, "Points"), 100) << output;
  // The observations are the measured keypoints (left and its stereo match in the right) in
  // the raw images, the points re-intersected in the exported poses: 0.45 px here (752x480
  // tunnel, 7 pairs; 1.2 px when the observations were the points' per-frame projections).
  EXPECT_GT(Grab(output, "Mean reprojection error"), 0.0) << output;
  EXPECT_LT(Grab(output, "Mean reprojection error"), 1.0) << output;

  // COLMAP's own triangulation from the exported poses and the database's matches (0.70 px).
  const fs::path triangulated = *root_ / "colmap_triangulated";
  fs::create_directories(triangulated);
  ASSERT_EQ(
      RunCommand(std::string("QT_QPA_PLATFORM=offscreen ") + kColmap +
                     " point_triangulator --database_path " + (colmap / "database.db").string() +
                     " --image_path " + (colmap / "images").string() + " --input_path " +
                     (colmap / "sparse/0").string() + " --output_path " + triangulated.string() +
                     " --clear_points 1",
                 &output),
      0)
      << output;
  RunCommand(std::string("QT_QPA_PLATFORM=offscreen ") + kColmap + " model_analyzer --path " +
                 triangulated.string(),
             &output);
  std::printf("colmap model_analyzer after point_triangulator:\n%s\n", output.c_str());
  EXPECT_EQ(static_cast<int>(Grab(output, "Registered images")), images) << output;
  EXPECT_GT(Grab(output, "Points"), 100) << output;
  EXPECT_GT(Grab(output, "Mean reprojection error"), 0.0) << output;
  EXPECT_LT(Grab(output, "Mean reprojection error"), 1.0) << output;
}

// GSD is about the saved photographs: tracking at half the width must not double it.
TEST_F(ReplaySurveyTest, GsdIsInTheSavedImagesPixelsWhateverTheTrackingWidth) {
  ASSERT_EQ(code_, 0) << *output_;
  const fs::path half = *root_ / "half_width";
  fs::create_directories(*root_);
  const fs::path config = *root_ / "half_width.yaml";
  std::ofstream(config) << "tracking:\n  width: 376\n";
  std::string output;
  ASSERT_EQ(
      RunCommand(Fathom() + " replay " + std::string(FATHOM_FIXTURE_DIR) + " --out " +
                     half.string() + " --config " + config.string() + " --max-frames 40 --quiet",
                 &output),
      0)
      << output;
  EXPECT_EQ(ReadJson(half / "stats.json")["tracking_size"][0], 376);
  Survey survey;
  std::string error;
  ASSERT_TRUE(ReadSurvey(half.string(), &survey, nullptr, &error)) << error;
  const double fx = survey.rig.cameras[0].fx;  // the 752-pixel photographs' focal length
  int checked = 0;
  for (const TrajectoryRow& row : survey.trajectory) {
    if (row.median_distance_m <= 0.0) continue;
    EXPECT_NEAR(row.median_gsd_m * fx / row.median_distance_m, 1.0, 1e-3) << row.t_ns;
    ++checked;
  }
  EXPECT_GT(checked, 20);
  ASSERT_FALSE(survey.images.empty());
  EXPECT_NEAR(survey.images[0].median_gsd_m * fx / survey.images[0].median_distance_m, 1.0, 1e-3);
}

// A colour camera's dataset (`fathom render --format BayerRG8`: grey mosaics, render.yaml says
// BayerRG8) gives a survey of colour photographs, demosaiced from the mosaics, as fathomd saves
// a Bayer camera's pairs; tracking runs on the demosaiced grey.
TEST_F(ReplaySurveyTest, ABayerDatasetGivesColourPhotographs) {
  const fs::path rendered = *root_ / "bayer_dataset";
  const fs::path out = *root_ / "bayer_survey";
  std::string output;
  ASSERT_EQ(RunCommand(Fathom() + " render tunnel --out " + rendered.string() +
                           " --frames 30 --width 752 --height 480 --format BayerRG8 --quiet",
                       &output),
            0)
      << output;
  const cv::Mat mosaic = cv::imread(
      (rendered / "mav0/cam0/data").string() + "/" +
          fs::directory_iterator(rendered / "mav0/cam0/data")->path().filename().string(),
      cv::IMREAD_UNCHANGED);
  ASSERT_EQ(mosaic.channels(), 1);  // what a Bayer camera delivers
  ASSERT_EQ(
      RunCommand(Fathom() + " replay " + rendered.string() + " --out " + out.string() + " --quiet",
                 &output),
      0)
      << output;
  Survey survey;
  std::string error;
  ASSERT_TRUE(ReadSurvey(out.string(), &survey, nullptr, &error)) << error;
  EXPECT_GE(static_cast<int>(survey.trajectory.size()), 25) << "tracking on the demosaiced grey";
  ASSERT_FALSE(survey.images.empty());
  for (const ImageRow& row : survey.images) {
    for (const std::string* name : {&row.left_image, &row.right_image}) {
      const cv::Mat photo = cv::imread((out / *name).string(), cv::IMREAD_UNCHANGED);
      ASSERT_EQ(photo.type(), CV_8UC3) << *name;
      EXPECT_EQ(photo.cols, 752);
      // The tunnel's walls are tinted photographs: the channels differ (a grey image saved as
      // three planes, or a mosaic read as grey, would give equal channels).
      cv::Mat planes[3];
      cv::split(photo, planes);
      EXPECT_GT(cv::norm(planes[0], planes[2], cv::NORM_L1) / photo.total(), 2.0) << *name;
    }
  }
}

// The new-points rule (survey.capture_mode new_points) saves on new surface, not on a revisit:
// the dataset replayed twice over (--loop-to: the second lap is the same images again, after a
// 3 m jump back to the start) saves its pairs in the first lap and none or one in the second,
// though the SLAM triangulates fresh duplicates of the old points there (before the rule
// looked at where the new points are, the second lap saved 9 pairs to the first's 26). The
// replay maps on the tracking thread (tracking.threaded_mapping: false) so it repeats
// exactly (it loses the rig for two frames at the jump, then relocalises in the first lap's map).
TEST_F(ReplaySurveyTest, NewPointsRuleSavesOnNewSurfaceNotOnARevisit) {
  ASSERT_EQ(code_, 0) << *output_;
  Survey first;
  std::string error;
  ASSERT_TRUE(ReadSurvey((*root_ / "survey").string(), &first, nullptr, &error)) << error;
  ASSERT_FALSE(first.trajectory.empty());
  const int64_t lap_end_ns = first.trajectory.back().t_ns;
  const fs::path config = *root_ / "new_points.yaml";
  std::ofstream(config) << "survey:\n  capture_mode: new_points\n"
                        << "tracking:\n  threaded_mapping: false\n";
  const fs::path dir = *root_ / "new_points";
  std::string output;
  ASSERT_EQ(RunCommand(Fathom() + " replay " + std::string(FATHOM_FIXTURE_DIR) + " --out " +
                           dir.string() + " --config " + config.string() + " --loop-to 300 --quiet",
                       &output),
            0)
      << output;
  // The jump back is recovered within a few frames, in the first lap's map (a replay never
  // starts a new one), so the second lap is a revisit for the rule.
  const nlohmann::json stats = ReadJson(dir / "stats.json");
  ASSERT_GE(stats["frames_tracked"].get<int>(), stats["frames_in"].get<int>() - 5)
      << "not relocalised after the jump back: " << stats.dump();
  Survey survey;
  ASSERT_TRUE(ReadSurvey(dir.string(), &survey, nullptr, &error)) << error;
  int first_lap = 0, second_lap = 0;
  for (const ImageRow& row : survey.images) (row.t_ns <= lap_end_ns ? first_lap : second_lap)++;
  std::printf("new_points rule: %d pairs in the first lap, %d on the revisit\n", first_lap,
              second_lap);
  EXPECT_GE(first_lap, 3);
  EXPECT_LE(second_lap, 1);
  EXPECT_EQ(ReadJson(dir / kSurveyJson)["summary"]["capture_mode"], "new_points");
}

TEST_F(ReplaySurveyTest, TheSurveyFolderReplaysAsADataset) {
  ASSERT_EQ(code_, 0) << *output_;
  const fs::path dir = *root_ / "survey";
  Survey survey;
  std::string error;
  ASSERT_TRUE(ReadSurvey(dir.string(), &survey, nullptr, &error)) << error;
  const fs::path again = *root_ / "again";
  std::string output;
  ASSERT_EQ(RunCommand(Fathom() + " replay " + dir.string() + " --out " + again.string() +
                           " --no-survey --quiet",
                       &output),
            0)
      << output;
  const nlohmann::json stats = ReadJson(again / "stats.json");
  EXPECT_EQ(stats["frames_in"], survey.images.size());
  EXPECT_TRUE(fs::is_regular_file(again / kTrajectoryTum));
  EXPECT_FALSE(fs::exists(again / kSurveyJson));  // --no-survey: tracking only
}

TEST_F(ReplaySurveyTest, ReplacesOnlyAReplaysOwnOutput) {
  ASSERT_EQ(code_, 0) << *output_;
  const std::string dataset = FATHOM_FIXTURE_DIR;
  // A previous replay's folder is replaced.
  const fs::path redo = *root_ / "redo";
  std::string output;
  ASSERT_EQ(RunCommand(Fathom() + " replay " + dataset + " --out " + redo.string() +
                           " --max-frames 30 --quiet",
                       &output),
            0)
      << output;
  ASSERT_EQ(RunCommand(Fathom() + " replay " + dataset + " --out " + redo.string() +
                           " --max-frames 20 --quiet",
                       &output),
            0)
      << output;
  EXPECT_EQ(ReadJson(redo / "stats.json")["frames_in"], 20);
  EXPECT_EQ(ReadJson(redo / kSurveyJson)["closed"], true);

  // Anything else is left alone, with one sentence naming the folder and the file.
  const fs::path other = *root_ / "other";
  fs::create_directories(other);
  std::ofstream(other / "notes.txt") << "mine\n";
  EXPECT_EQ(RunCommand(Fathom() + " replay " + dataset + " --out " + other.string() + " --quiet",
                       &output),
            1);
  EXPECT_NE(output.find("fathom replay: " + other.string() +
                        ": holds notes.txt, which is not a fathom replay's output; choose an "
                        "empty or new folder."),
            std::string::npos)
      << output;
  EXPECT_TRUE(fs::exists(other / "notes.txt"));

  // A live survey (survey.json without config.replay) is not a replay's either.
  const fs::path live = *root_ / "live";
  fs::create_directories(live / "images/left");
  std::ofstream(live / kSurveyJson) << R"({"format": "fathom-survey", "config": {}})"
                                    << "\n";
  EXPECT_EQ(
      RunCommand(Fathom() + " replay " + dataset + " --out " + live.string() + " --quiet", &output),
      1);
  EXPECT_NE(output.find(live.string() + ": holds a survey that fathom replay did not write"),
            std::string::npos)
      << output;
  EXPECT_TRUE(fs::exists(live / kSurveyJson));
}

}  // namespace
}  // namespace fathom
