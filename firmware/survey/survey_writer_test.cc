// Tests of the survey writer: round trip, colour images, bounded queue, disk full (injected and
// through RLIMIT_FSIZE), and the tolerant reader.
#include "firmware/survey/survey_writer.h"

#include "firmware/survey/survey_check.h"
#include "firmware/survey/synthetic_survey.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

namespace fathom {
namespace {

namespace fs = std::filesystem;

std::string FreshDir(const std::string& name) {
  const std::string dir = testing::TempDir() + "/fathom_survey_writer_" + name;
  fs::remove_all(dir);
  return dir;
}

RigCalibration TestRig(int w = 64, int h = 48) {
  RigCalibration rig;
  for (int i = 0; i < 2; ++i) rig.cameras[i] = CameraModel::Pinhole(w, h, 60, 60, w / 2.0, h / 2.0);
  rig.cam1_from_cam0 = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.2, 0, 0));
  return rig;
}

TEST(SurveyWriterTest, SyntheticSurveyRoundTrips) {
  const std::string dir = FreshDir("roundtrip");
  SyntheticSurveyOptions options;
  options.format = PixelFormat::kBgr8;
  SyntheticSurveyTruth truth;
  std::string error;
  ASSERT_TRUE(WriteSyntheticSurvey(dir, options, &truth, &error)) << error;

  Survey survey;
  SurveyReadReport report;
  ASSERT_TRUE(ReadSurvey(dir, &survey, &report, &error)) << error;
  EXPECT_EQ(report.torn_lines, 0);
  EXPECT_EQ(report.bad_lines, 0);
  ASSERT_EQ(survey.images.size(), truth.world_from_cam0.size());
  EXPECT_EQ(survey.trajectory.size(), truth.world_from_cam0.size() * options.frames_per_pair);
  // sparse_map.ply is the whole map; sparse.ply the points three or more saved pairs hold well,
  // re-intersected from the observations in the saved poses.
  std::string map_text;
  std::vector<SparsePoint> map;
  ASSERT_TRUE(ReadTextFile(dir + "/" + kSparseMapPly, &map_text));
  ASSERT_TRUE(ParseSparsePly(map_text, kSparseMapPly, &map, &error)) << error;
  EXPECT_EQ(map.size(), truth.points.size());
  EXPECT_GT(survey.points.size(), truth.points.size() / 2);
  EXPECT_LT(survey.points.size(), truth.points.size());
  for (const SparsePoint& p : survey.points) {
    const auto it = std::find_if(truth.points.begin(), truth.points.end(),
                                 [&](const SparsePoint& t) { return t.id == p.id; });
    ASSERT_NE(it, truth.points.end());
    EXPECT_LT((it->position - p.position).norm(), 0.01) << p.id;
    EXPECT_GE(p.multiplicity, 2u) << p.id;
  }
  EXPECT_FALSE(survey.observations.empty());
  for (size_t i = 0; i < survey.images.size(); ++i) {
    const ImageRow& row = survey.images[i];
    EXPECT_LT((row.world_from_cam0.translation() - truth.world_from_cam0[i].translation()).norm(),
              1e-8);
    // The right camera's pose is the left's composed with the calibration.
    const Rigid3d cam1_from_cam0 = row.world_from_cam1.Inverse() * row.world_from_cam0;
    EXPECT_LT((cam1_from_cam0.translation() - Eigen::Vector3d(-0.25, 0, 0)).norm(), 1e-8);
    const cv::Mat left = cv::imread(dir + "/" + row.left_image, cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(left.empty()) << row.left_image;
    EXPECT_EQ(left.cols, options.width);
    EXPECT_EQ(left.channels(), 3);  // colour stays colour
    EXPECT_TRUE(fs::exists(dir + "/" + row.right_image));
  }
  EXPECT_LT(std::abs(survey.rig.BaselineM() - 0.25), 1e-12);
  std::string json;
  ASSERT_TRUE(ReadTextFile(dir + "/survey.json", &json));
  EXPECT_NE(json.find("\"closed\": true"), std::string::npos);
  EXPECT_NE(json.find("\"pairs_saved\": 6"), std::string::npos);
  // No temporary files are left behind.
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    EXPECT_NE(entry.path().extension(), ".tmp") << entry.path();
  }
}

// Close with the map's final estimate rewrites trajectory.csv, trajectory.tum and images.csv:
// the corrected frames move (both cameras, rigidly), the others stay, the folder still checks
// out, and survey.json says how many rows moved.
TEST(SurveyWriterTest, CloseWritesThePosesTheMapEndedWith) {
  const std::string dir = FreshDir("corrected");
  SurveyWriter writer;
  SurveyInfo info;
  info.rig = TestRig();
  std::string error;
  ASSERT_TRUE(writer.Open(dir, info, &error)) << error;
  cv::Mat grey(48, 64, CV_8UC1, cv::Scalar(90));
  const Image image = Image::FromMat(grey, PixelFormat::kMono8);
  constexpr int kFrames = 6;
  auto tracked = [](int i) {
    return Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.1 * i, 0.0, 0.0));
  };
  for (int i = 0; i < kFrames; ++i) {
    TrajectoryRow t;
    t.t_ns = 1'000'000'000LL + 100'000'000LL * i;
    t.world_from_cam0 = tracked(i);
    t.saved = i % 2 == 0;
    ASSERT_TRUE(writer.AddFrame(t));
    if (!t.saved) continue;
    ImageRow row;
    row.t_ns = t.t_ns;
    row.world_from_cam0 = tracked(i);
    row.world_from_cam1 = tracked(i) * info.rig.cam1_from_cam0.Inverse();
    ASSERT_TRUE(writer.WaitForPairSlot());
    ASSERT_TRUE(writer.SavePair(image, image, row));
  }
  // A loop correction moved frames 2.. by 5 cm up and turned them by 0.1 rad.
  const Rigid3d d(Eigen::Quaterniond(Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitY())),
                  Eigen::Vector3d(0.0, -0.05, 0.0));
  PoseCorrections corrections;
  for (int i = 2; i < kFrames; ++i) corrections[1'000'000'000LL + 100'000'000LL * i] = d;
  writer.Close(nlohmann::json::object(), &corrections);

  Survey survey;
  SurveyReadReport report;
  ASSERT_TRUE(ReadSurvey(dir, &survey, &report, &error)) << error;
  EXPECT_EQ(report.bad_lines, 0);
  ASSERT_EQ(survey.trajectory.size(), static_cast<size_t>(kFrames));
  ASSERT_EQ(survey.images.size(), 3u);
  for (int i = 0; i < kFrames; ++i) {
    const Rigid3d expected = i >= 2 ? d * tracked(i) : tracked(i);
    const Rigid3d& got = survey.trajectory[i].world_from_cam0;
    EXPECT_LT((got.translation() - expected.translation()).norm(), 1e-8) << i;
    EXPECT_LT((got.Inverse() * expected).AngleRad(), 1e-8) << i;
  }
  for (const ImageRow& row : survey.images) {
    const int i = static_cast<int>((row.t_ns - 1'000'000'000LL) / 100'000'000LL);
    const Rigid3d expected = i >= 2 ? d * tracked(i) : tracked(i);
    EXPECT_LT((row.world_from_cam0.translation() - expected.translation()).norm(), 1e-8) << i;
    // The rig stays rigid: cam1 from cam0 is still the calibration's.
    const Rigid3d cam1_from_cam0 = row.world_from_cam1.Inverse() * row.world_from_cam0;
    EXPECT_LT((cam1_from_cam0.translation() - info.rig.cam1_from_cam0.translation()).norm(), 1e-8);
  }
  std::ifstream tum(dir + "/trajectory.tum");
  std::string line;
  int tum_rows = 0, tum_moved = 0;
  while (std::getline(tum, line)) {
    double t, x, y, z;
    if (std::sscanf(line.c_str(), "%lf %lf %lf %lf", &t, &x, &y, &z) != 4) continue;
    ++tum_rows;
    tum_moved += std::abs(y + 0.05) < 1e-6;
  }
  EXPECT_EQ(tum_rows, kFrames);
  EXPECT_EQ(tum_moved, kFrames - 2);
  std::ifstream json_file(dir + "/survey.json");
  const nlohmann::json json = nlohmann::json::parse(json_file);
  EXPECT_EQ(json["summary"]["poses_corrected"]["rows"], (kFrames - 2) + 2);  // 4 frames, 2 pairs
  EXPECT_EQ(json["summary"]["poses_corrected"]["complete"], true);
  SurveyCheckReport check;
  ASSERT_TRUE(CheckSurvey(dir, false, &check, &error)) << error;
  EXPECT_TRUE(check.ok()) << (check.problems.empty() ? "" : check.problems.front());
}

TEST(SurveyWriterTest, FullQueueDropsInsteadOfBlocking) {
  const std::string dir = FreshDir("queue");
  SurveyWriterOptions options;
  options.pair_slots = 1;
  options.png_compression = 9;  // slow on purpose
  SurveyWriter writer(options);
  SurveyInfo info;
  info.rig = TestRig(1280, 1024);
  std::string error;
  ASSERT_TRUE(writer.Open(dir, info, &error)) << error;
  cv::Mat noise(1024, 1280, CV_8UC1);
  cv::randu(noise, 0, 255);
  const Image image = Image::FromMat(noise, PixelFormat::kMono8);
  int accepted = 0;
  constexpr int kPairs = 40;
  for (int i = 0; i < kPairs; ++i) {
    ImageRow row;
    row.t_ns = i;
    accepted += writer.SavePair(image, image, row);
  }
  writer.Close();
  const SurveyWriterStatus status = writer.status();
  EXPECT_LT(accepted, kPairs);
  EXPECT_EQ(status.pairs_written + status.pairs_dropped, static_cast<uint64_t>(kPairs));
  EXPECT_EQ(status.pairs_written, static_cast<uint64_t>(accepted));
}

TEST(SurveyWriterTest, InjectedDiskFullStopsSavingWithAWarning) {
  const std::string dir = FreshDir("diskfull");
  SurveyWriterOptions options;
  options.fail_after_bytes = 60'000;
  SurveyWriter writer(options);
  SurveyInfo info;
  info.rig = TestRig(320, 240);
  std::string error;
  ASSERT_TRUE(writer.Open(dir, info, &error)) << error;
  cv::Mat noise(240, 320, CV_8UC1);
  cv::randu(noise, 0, 255);  // ≈ 77 kB a PNG: the first pair already overflows
  const Image image = Image::FromMat(noise, PixelFormat::kMono8);
  for (int i = 0; i < 200 && !writer.status().saving_stopped; ++i) {
    TrajectoryRow frame;
    frame.t_ns = i;
    writer.AddFrame(frame);
    ImageRow row;
    row.t_ns = i;
    writer.SavePair(image, image, row);
    usleep(2000);
  }
  SurveyWriterStatus status = writer.status();
  ASSERT_TRUE(status.saving_stopped);
  EXPECT_NE(status.warning.find("No space left on device"), std::string::npos) << status.warning;
  EXPECT_NE(status.warning.find("saving stopped, tracking continues"), std::string::npos);
  // Calls still return at once.
  TrajectoryRow frame;
  EXPECT_FALSE(writer.AddFrame(frame));
  EXPECT_FALSE(writer.SavePair(image, image, ImageRow{}));
  writer.Close();
  Survey survey;
  ASSERT_TRUE(ReadSurvey(dir, &survey, nullptr, &error)) << error;
  for (const ImageRow& row : survey.images) EXPECT_TRUE(fs::exists(dir + "/" + row.left_image));
  // The disk stays full, so the final survey.json could not replace the first one; the first
  // one is still whole.
  std::string json;
  ASSERT_TRUE(ReadTextFile(dir + "/survey.json", &json));
  EXPECT_TRUE(nlohmann::json::accept(json));
}

// A real write failure: RLIMIT_FSIZE (with SIGXFSZ ignored) makes write() fail with EFBIG.
TEST(SurveyWriterTest, FileSizeLimitStopsSaving) {
  const std::string dir = FreshDir("rlimit");
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    signal(SIGXFSZ, SIG_IGN);
    rlimit limit{30'000, 30'000};
    setrlimit(RLIMIT_FSIZE, &limit);
    SurveyWriter writer;
    SurveyInfo info;
    info.rig = TestRig(320, 240);
    std::string error;
    if (!writer.Open(dir, info, &error)) _exit(2);
    cv::Mat noise(240, 320, CV_8UC1);
    cv::randu(noise, 0, 255);
    const Image image = Image::FromMat(noise, PixelFormat::kMono8);
    for (int i = 0; i < 100 && !writer.status().saving_stopped; ++i) {
      ImageRow row;
      row.t_ns = i;
      writer.SavePair(image, image, row);
      usleep(5000);
    }
    const SurveyWriterStatus status = writer.status();
    // survey.json says so while the survey is still open (a small file still fits).
    bool recorded = false;
    for (int i = 0; i < 200 && !recorded; ++i) {
      std::string json;
      ReadTextFile(dir + "/survey.json", &json);
      recorded =
          nlohmann::json::accept(json) &&
          nlohmann::json::parse(json)["summary"].value("saving_stopped", false) &&
          nlohmann::json::parse(json)["summary"].value("warning", "").find("File too large") !=
              std::string::npos;
      if (!recorded) usleep(10000);
    }
    writer.Close();
    if (!recorded) _exit(4);
    _exit(status.saving_stopped && status.warning.find("File too large") != std::string::npos ? 0
                                                                                              : 3);
  }
  int wstatus = 0;
  ASSERT_EQ(waitpid(pid, &wstatus, 0), pid);
  ASSERT_TRUE(WIFEXITED(wstatus));
  EXPECT_EQ(WEXITSTATUS(wstatus), 0);
  Survey survey;
  std::string error;
  EXPECT_TRUE(ReadSurvey(dir, &survey, nullptr, &error)) << error;
}

// Out of file descriptors for a moment (a flood of viewers): the writer waits for one and
// saves the pair; saving does not stop for good.
TEST(SurveyWriterTest, RunningOutOfFileDescriptorsForAMomentLosesNothing) {
  const std::string dir = FreshDir("emfile");
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    SurveyWriter writer;
    SurveyInfo info;
    info.rig = TestRig(320, 240);
    std::string error;
    if (!writer.Open(dir, info, &error)) _exit(2);
    rlimit limit{};
    getrlimit(RLIMIT_NOFILE, &limit);
    limit.rlim_cur = 64;
    setrlimit(RLIMIT_NOFILE, &limit);
    std::vector<int> hogs;
    for (int fd; (fd = ::open("/dev/null", O_RDONLY)) >= 0;) hogs.push_back(fd);
    cv::Mat noise(240, 320, CV_8UC1);
    cv::randu(noise, 0, 255);
    const Image image = Image::FromMat(noise, PixelFormat::kMono8);
    ImageRow row;
    row.t_ns = 1;
    if (!writer.SavePair(image, image, row)) _exit(3);
    usleep(300000);  // the writer thread finds no descriptor meanwhile
    for (int fd : hogs) ::close(fd);
    for (int i = 0; i < 500 && writer.status().pairs_written == 0; ++i) usleep(10000);
    const SurveyWriterStatus status = writer.status();
    writer.Close();
    _exit(status.pairs_written == 1 && !status.saving_stopped ? 0 : 4);
  }
  int wstatus = 0;
  ASSERT_EQ(waitpid(pid, &wstatus, 0), pid);
  ASSERT_TRUE(WIFEXITED(wstatus));
  EXPECT_EQ(WEXITSTATUS(wstatus), 0);
  Survey survey;
  std::string error;
  ASSERT_TRUE(ReadSurvey(dir, &survey, nullptr, &error)) << error;
  EXPECT_EQ(survey.images.size(), 1u);
}

// `fathom survey check` on a survey being written reads it and changes nothing (it used to
// delete the writer's temporary files and mark the survey closed under it).
TEST(SurveyWriterTest, CheckingALiveSurveyLeavesItAlone) {
  const std::string dir = FreshDir("live");
  SurveyWriter writer;
  SurveyInfo info;
  info.rig = TestRig(320, 240);
  std::string error;
  ASSERT_TRUE(writer.Open(dir, info, &error)) << error;
  std::ofstream(dir + "/images/left/000000000000000042.png.tmp") << "being written";
  const std::string json_before = [&] {
    std::string j;
    ReadTextFile(dir + "/survey.json", &j);
    return j;
  }();
  SurveyCheckReport report;
  ASSERT_TRUE(CheckSurvey(dir, /*repair=*/true, &report, &error)) << error;
  EXPECT_TRUE(report.live);
  EXPECT_TRUE(report.repairs.empty());
  EXPECT_TRUE(report.ok()) << (report.problems.empty() ? "" : report.problems[0]);
  EXPECT_TRUE(fs::exists(dir + "/images/left/000000000000000042.png.tmp"));
  std::string json_after;
  ReadTextFile(dir + "/survey.json", &json_after);
  EXPECT_EQ(json_after, json_before);
  // A second writer cannot open it either.
  SurveyWriter second;
  EXPECT_FALSE(second.Open(dir, info, &error));
  writer.Close();
  fs::remove(dir + "/images/left/000000000000000042.png.tmp");
  ASSERT_TRUE(CheckSurvey(dir, true, &report, &error)) << error;
  EXPECT_FALSE(report.live);
}

// A PLY header's vertex count is not trusted further than the file's size.
TEST(SurveyFormatTest, PlyVertexCountIsBoundedByTheFileSize) {
  std::vector<SparsePoint> points;
  std::string error;
  const std::string huge =
      "ply\nformat ascii 1.0\nelement vertex 18446744073709551615\nend_header\n"
      "1 2 3 4 0.001 1 0 255 0\n";
  EXPECT_FALSE(ParseSparsePly(huge, "sparse.ply", &points, &error));
  EXPECT_EQ(error,
            "sparse.ply: element vertex 18446744073709551615: more vertices than the "
            "file's 24 bytes after the header can hold");
  const std::string one =
      "ply\nformat ascii 1.0\nelement vertex 1\nend_header\n"
      "1 2 3 4 0.001 1 0 255 0\n";
  ASSERT_TRUE(ParseSparsePly(one, "sparse.ply", &points, &error)) << error;
  EXPECT_EQ(points.size(), 1u);
}

TEST(SurveyFormatTest, ReaderSkipsATornLastLineAndNamesBadFields) {
  const std::string dir = FreshDir("torn");
  SyntheticSurveyTruth truth;
  std::string error;
  SyntheticSurveyOptions options;
  options.pairs = 3;
  ASSERT_TRUE(WriteSyntheticSurvey(dir, options, &truth, &error)) << error;
  {
    std::ofstream out(dir + "/images.csv", std::ios::app);
    out << "999,images/left/999.png,images/ri";  // torn
  }
  Survey survey;
  SurveyReadReport report;
  ASSERT_TRUE(ReadSurvey(dir, &survey, &report, &error)) << error;
  EXPECT_EQ(survey.images.size(), 3u);
  EXPECT_EQ(report.torn_lines, 1);

  TrajectoryRow row;
  EXPECT_FALSE(ParseTrajectoryRow("1,0,0,0,0,0,0,1,flying,1,1,1,1,1,1,1,0", &row, &error));
  EXPECT_NE(error.find("state"), std::string::npos) << error;
  EXPECT_FALSE(ParseTrajectoryRow("1,0,0,0,0,0,0,2,tracking,1,1,1,1,1,1,1,0", &row, &error));
  EXPECT_NE(error.find("unit quaternion"), std::string::npos) << error;
  std::string line;
  TrajectoryRow in;
  in.t_ns = 123456789012;
  in.world_from_cam0 = Rigid3d(ExpSo3(Eigen::Vector3d(0.1, 0.2, 0.3)), Eigen::Vector3d(1, 2, 3));
  in.saved = true;
  in.median_gsd_m = 0.0015;
  FormatTrajectoryRow(in, &line);
  line.pop_back();
  ASSERT_TRUE(ParseTrajectoryRow(line, &row, &error)) << error;
  EXPECT_EQ(row.t_ns, in.t_ns);
  EXPECT_TRUE(row.saved);
  EXPECT_NEAR(row.median_gsd_m, 0.0015, 1e-12);
  EXPECT_LT((row.world_from_cam0.translation() - in.world_from_cam0.translation()).norm(), 1e-8);
}

}  // namespace
}  // namespace fathom
