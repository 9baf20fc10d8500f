// End to end: `fathom replay` in the form issue 6 gives (`fathom replay DATASET --out DIR
// [--calib rig.yaml] [--config fathom.yaml] [--realtime]`), on a wall rendered for a 22°
// convergent rig (convergent_wall.yaml): what trajectory.tum holds (cam0's own, unrectified
// frame, not the rectified one, not the EuRoC body; TUM order; the dataset's timestamps; only
// trusted frames), stats.json's fields, the progress line, --calib, --realtime, and the same
// sequence as a KITTI folder.
#include "slam/camera/rectification.h"
#include "slam/camera/rig_io.h"
#include "tests/eval/trajectory_eval.h"
#include "tests/support/run_command.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

namespace fathom {
namespace {

namespace fs = std::filesystem;

const fs::path kDataset = FATHOM_CONVERGENT_DIR;
constexpr int kFrames = 60;  // the fixture's pairs (tests/slam/CMakeLists.txt)

fs::path Root() { return fs::path(FATHOM_BINARY_DIR) / "tests/slam/replay_command"; }

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// `fathom replay ARGS`; the exit code, everything printed in `output`.
int Replay(const std::string& args, std::string* output) {
  return RunCommand(std::string(FATHOM_BIN) + " replay " + args, output);
}

// Local mapping on the tracking thread: a replay repeats exactly, so two runs can be compared.
fs::path UnthreadedConfig() {
  const fs::path path = Root() / "unthreaded.yaml";
  if (!fs::exists(path)) {
    fs::create_directories(Root());
    std::ofstream(path) << "tracking:\n  threaded_mapping: false\n";
  }
  return path;
}

std::vector<StampedPose> ReadTum(const fs::path& path) {
  std::vector<StampedPose> poses;
  std::string error;
  EXPECT_TRUE(ReadTumTrajectory(path.string(), &poses, &error)) << error;
  return poses;
}

nlohmann::json ReadStats(const fs::path& out) {
  const std::string text = ReadFile(out / "stats.json");
  const nlohmann::json stats = nlohmann::json::parse(text, nullptr, false);
  EXPECT_FALSE(stats.is_discarded()) << text;
  return stats;
}

// Tracking only, unthreaded: `fathom replay DATASET --out ROOT/NAME --config unthreaded.yaml
// --no-survey --quiet EXTRA`. Its trajectory.tum, or false (a test failure with what it
// printed) when it fails.
bool TrackOnly(const fs::path& dataset, const std::string& name, const std::string& extra,
               std::vector<StampedPose>* trajectory) {
  std::string output;
  const fs::path out = Root() / name;
  const int code = Replay(dataset.string() + " --out " + out.string() + " --config " +
                              UnthreadedConfig().string() + " --no-survey --quiet " + extra,
                          &output);
  EXPECT_EQ(code, 0) << output;
  *trajectory = ReadTum(out / "trajectory.tum");
  return code == 0;
}

// The dataset's cam0 timestamps (mav0/cam0/data.csv), nanoseconds.
std::vector<int64_t> DatasetTimes(const fs::path& dataset) {
  std::ifstream in(dataset / "mav0/cam0/data.csv");
  std::string line;
  std::vector<int64_t> times;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] != '#') times.push_back(std::stoll(line));
  }
  return times;
}

// Largest position (m) and rotation (deg) difference of `est` against the ground truth
// re-expressed in the replay's world (cam0 at the first pair): est_k ≈ gt_0⁻¹ · gt_k. The
// ground truth is cam0 in the scene's world, so a trajectory of another frame shows as the
// constant rotation (or lever arm) between the two.
struct PoseError {
  double position_m = 0.0;
  double rotation_deg = 0.0;
  int compared = 0;
};
// The ground-truth pose at `t_s` (within 1 µs), or null.
const StampedPose* TruthAt(const std::vector<StampedPose>& gt, double t_s) {
  for (const StampedPose& g : gt) {
    if (std::abs(g.t_s - t_s) < 1e-6) return &g;
  }
  return nullptr;
}

PoseError CompareToTruth(const std::vector<StampedPose>& est, const std::vector<StampedPose>& gt,
                         const Rigid3d& cam0_from_frame = Rigid3d()) {
  PoseError e;
  const StampedPose* first = est.empty() ? nullptr : TruthAt(gt, est.front().t_s);
  if (first == nullptr) return e;
  const Rigid3d world0_from_scene = (first->world_from_cam * cam0_from_frame).Inverse();
  for (const StampedPose& p : est) {
    const StampedPose* truth = TruthAt(gt, p.t_s);
    if (truth == nullptr) continue;
    const Rigid3d expected = world0_from_scene * truth->world_from_cam * cam0_from_frame;
    e.position_m =
        std::max(e.position_m, (p.world_from_cam.translation() - expected.translation()).norm());
    e.rotation_deg =
        std::max(e.rotation_deg,
                 p.world_from_cam.rotation().angularDistance(expected.rotation()) * 180.0 / M_PI);
    ++e.compared;
  }
  return e;
}

PoseError CompareTrajectories(const std::vector<StampedPose>& a,
                              const std::vector<StampedPose>& b) {
  PoseError e;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    e.position_m =
        std::max(e.position_m,
                 (a[i].world_from_cam.translation() - b[i].world_from_cam.translation()).norm());
    e.rotation_deg =
        std::max(e.rotation_deg,
                 a[i].world_from_cam.rotation().angularDistance(b[i].world_from_cam.rotation()) *
                     180.0 / M_PI);
    ++e.compared;
  }
  return e;
}

double PathLength(const std::vector<StampedPose>& poses) {
  double length = 0.0;
  for (size_t i = 1; i < poses.size(); ++i) {
    length +=
        (poses[i].world_from_cam.translation() - poses[i - 1].world_from_cam.translation()).norm();
  }
  return length;
}

// A copy of the dataset: its images linked, not copied; `edit` may then change the copy.
fs::path CopyDataset(const std::string& name) {
  const fs::path copy = Root() / name;
  fs::remove_all(copy);
  for (const char* cam : {"cam0", "cam1"}) {
    fs::create_directories(copy / "mav0" / cam / "data");
    for (const char* file : {"data.csv", "sensor.yaml"}) {
      fs::copy_file(kDataset / "mav0" / cam / file, copy / "mav0" / cam / file);
    }
    for (const auto& entry : fs::directory_iterator(kDataset / "mav0" / cam / "data")) {
      fs::create_symlink(fs::absolute(entry.path()),
                         copy / "mav0" / cam / "data" / entry.path().filename());
    }
  }
  return copy;
}

// The default form, once for the suite: `fathom replay DATASET --out DIR --config fathom.yaml`
// (the survey folder, whose writer writes trajectory.tum).
class ReplayCommandTest : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    out_ = new fs::path(Root() / "default");
    output_ = new std::string;
    fs::remove_all(*out_);
    code_ = Replay(
        kDataset.string() + " --out " + out_->string() + " --config " + UnthreadedConfig().string(),
        output_);
  }
  static void TearDownTestSuite() {
    delete out_;
    delete output_;
  }
  void SetUp() override {
    ASSERT_TRUE(fs::exists(kDataset / "groundtruth.tum"))
        << kDataset << " is missing: the render fixture test must run first";
    ASSERT_EQ(code_, 0) << *output_;
  }
  static fs::path* out_;
  static std::string* output_;
  static int code_;
};
fs::path* ReplayCommandTest::out_ = nullptr;
std::string* ReplayCommandTest::output_ = nullptr;
int ReplayCommandTest::code_ = -1;

// The fixture really is convergent: cam0 is turned 11° from the rectified frame, so a
// trajectory of the rectified camera fails the next test (11° off from the first pose on, or,
// in its own world, 15 cm off: KittiFolderReplaysToTheSameTrajectory measures it).
TEST_F(ReplayCommandTest, FixtureRigIsConvergent) {
  RigCalibration rig;
  std::string error;
  ASSERT_TRUE(ReadRigYaml((kDataset / "rig.yaml").string(), &rig, &error)) << error;
  EXPECT_GT(rig.cam1_from_cam0.AngleRad() * 180.0 / M_PI, 20.0);
  StereoRectifier rectifier;
  ASSERT_TRUE(StereoRectifier::Create(rig, RectificationOptions(), &rectifier, &error)) << error;
  const double cam0_to_rect_deg =
      Eigen::AngleAxisd(rectifier.RectFromCam(0)).angle() * 180.0 / M_PI;
  std::printf("cam0 is %.2f deg from the rectified frame\n", cam0_to_rect_deg);
  EXPECT_GT(cam0_to_rect_deg, 9.0);
}

TEST_F(ReplayCommandTest, TrajectoryIsCam0InItsOwnFrameInTumOrderAtTheDatasetsTimes) {
  const std::string text = ReadFile(*out_ / "trajectory.tum");
  const std::vector<StampedPose> est = ReadTum(*out_ / "trajectory.tum");
  const std::vector<StampedPose> gt = ReadTum(kDataset / "groundtruth.tum");
  const std::vector<int64_t> times = DatasetTimes(kDataset);
  ASSERT_EQ(times.size(), static_cast<size_t>(kFrames));
  ASSERT_EQ(est.size(), times.size()) << "every pair is tracked on this sequence";
  // One line per frame: "t tx ty tz qx qy qz qw", t in seconds, the dataset's time.
  std::istringstream lines(text);
  std::string line;
  int data_lines = 0;
  while (std::getline(lines, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    double v;
    int n = 0;
    while (fields >> v) ++n;
    EXPECT_EQ(n, 8) << line;
    ++data_lines;
  }
  EXPECT_EQ(data_lines, kFrames);
  for (size_t i = 0; i < est.size(); ++i) {
    EXPECT_NEAR(est[i].t_s, times[i] * 1e-9, 1e-9) << "line " << i;
    // A unit quaternion whatever the order; with qw first the rotation check below fails.
    EXPECT_NEAR(est[i].world_from_cam.rotation().norm(), 1.0, 1e-6);
  }
  // The world is cam0 at the first pair: the first pose is the identity.
  EXPECT_LT(est.front().world_from_cam.translation().norm(), 1e-6);
  EXPECT_LT(est.front().world_from_cam.AngleRad(), 1e-6);
  const PoseError e = CompareToTruth(est, gt);
  std::printf("cam0 against the truth: %d poses, worst %.4f m, %.3f deg\n", e.compared,
              e.position_m, e.rotation_deg);
  EXPECT_EQ(e.compared, kFrames);
  EXPECT_LT(e.position_m, 0.02);
  EXPECT_LT(e.rotation_deg, 0.3);
}

TEST_F(ReplayCommandTest, StatsJsonHasEveryFigureTheIssueNames) {
  const nlohmann::json s = ReadStats(*out_);
  EXPECT_EQ(s["frames_in"], kFrames);
  EXPECT_EQ(s["frames_tracked"], kFrames);
  EXPECT_EQ(s["times_lost"], 0);
  EXPECT_GT(s["keyframes"].get<int>(), 1);
  EXPECT_LE(s["keyframes"].get<int>(), s["keyframes_created"].get<int>());
  EXPECT_GT(s["map_points"].get<int>(), 500);
  EXPECT_GT(s["pairs_per_second"].get<double>(), 0.0);
  EXPECT_GT(s["wall_s"].get<double>(), 0.0);
  EXPECT_GT(s["peak_rss_mb"].get<double>(), 10.0);
  EXPECT_LT(s["peak_rss_mb"].get<double>(), 1024.0);
  EXPECT_EQ(s["realtime"], false);
  for (const char* stage : {"decode", "rectify", "features", "track", "frame_total",
                            "mapping_per_keyframe", "local_ba"}) {
    ASSERT_TRUE(s["timings_ms"].contains(stage)) << stage;
    const double median = s["timings_ms"][stage]["median"];
    const double p90 = s["timings_ms"][stage]["p90"];
    EXPECT_GT(median, 0.0) << stage;
    EXPECT_GE(p90, median) << stage;
  }
  // The global map's counters are there whether it is on or not (off by default here).
  ASSERT_TRUE(s.contains("loops"));
  for (const char* key :
       {"enabled", "detected", "verified", "rejected_drift", "rejected_consistency", "applied",
        "corrections", "last_join_error_before_m", "last_join_error_after_m", "per_keyframe_ms"}) {
    EXPECT_TRUE(s["loops"].contains(key)) << key;
  }
  // The run's summary on stdout carries the same counts.
  EXPECT_NE(output_->find(std::to_string(kFrames) + "/" + std::to_string(kFrames) +
                          " pairs tracked, lost 0 times"),
            std::string::npos)
      << *output_;
}

// The built-in trajectory writer (--no-survey) and the survey writer's write the same poses.
TEST_F(ReplayCommandTest, TrackingOnlyReplayWritesTheSameTrajectory) {
  std::vector<StampedPose> b;
  ASSERT_TRUE(TrackOnly(kDataset, "no_survey", "", &b));
  const std::vector<StampedPose> a = ReadTum(*out_ / "trajectory.tum");
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i].t_s, b[i].t_s, 1e-9);
  const PoseError e = CompareTrajectories(a, b);
  EXPECT_LT(e.position_m, 1e-6);
  EXPECT_LT(e.rotation_deg, 1e-4);
}

// A dataset whose sensor.yaml files mount the rig in a body frame far from cam0 (EuRoC's T_BS:
// here 0.3 m and 40° away) gives the same trajectory: cam0's, never the body's.
TEST_F(ReplayCommandTest, EurocBodyFrameDoesNotChangeTheTrajectory) {
  const fs::path copy = CopyDataset("body_frame");
  const Rigid3d body_from_cam0(Eigen::Quaterniond(Eigen::AngleAxisd(
                                   40.0 * M_PI / 180.0, Eigen::Vector3d(1, 2, 3).normalized())),
                               Eigen::Vector3d(0.1, -0.2, 0.2));
  for (int c = 0; c < 2; ++c) {
    const fs::path yaml = copy / "mav0" / ("cam" + std::to_string(c)) / "sensor.yaml";
    EurocCamera camera;
    std::string error;
    ASSERT_TRUE(ReadEurocSensorYaml(yaml.string(), &camera, &error)) << error;
    fs::remove(yaml);
    // The rendered files mount cam0 at the body origin, so T_BS1 is cam0_from_cam1.
    ASSERT_TRUE(WriteEurocSensorYaml(camera.camera, body_from_cam0 * camera.body_from_cam,
                                     yaml.string(), &error, camera.rate_hz))
        << error;
  }
  std::vector<StampedPose> est;
  ASSERT_TRUE(TrackOnly(copy, "body_frame_out", "", &est));
  ASSERT_EQ(est.size(), static_cast<size_t>(kFrames));
  const PoseError e = CompareTrajectories(est, ReadTum(*out_ / "trajectory.tum"));
  EXPECT_LT(e.position_m, 0.002);
  EXPECT_LT(e.rotation_deg, 0.05);
}

// Untrusted frames have no line. The first three pairs are black (lens cap on): the map starts
// at the first pair with enough stereo matches, the world is cam0 there, and the pairs before
// are not "lost" (not initialised yet). Six black pairs in the middle (lens covered) are lost,
// the pairs around them are written, and the replay counts one loss.
TEST_F(ReplayCommandTest, FramesWithoutATrustedPoseHaveNoLine) {
  const fs::path copy = CopyDataset("blackout");
  const std::vector<int64_t> times = DatasetTimes(kDataset);
  const cv::Mat black = cv::Mat::zeros(
      cv::imread((kDataset / "mav0/cam0/data" / (std::to_string(times[0]) + ".png")).string(),
                 cv::IMREAD_GRAYSCALE)
          .size(),
      CV_8UC1);
  constexpr int kStart = 3, kFirst = 30, kLast = 35;
  for (int i = 0; i <= kLast; ++i) {
    if (i >= kStart && i < kFirst) continue;
    for (const char* cam : {"cam0", "cam1"}) {
      const fs::path png = copy / "mav0" / cam / "data" / (std::to_string(times[i]) + ".png");
      fs::remove(png);
      ASSERT_TRUE(cv::imwrite(png.string(), black));
    }
  }
  std::vector<StampedPose> est;
  ASSERT_TRUE(TrackOnly(copy, "blackout_out", "", &est));
  const nlohmann::json s = ReadStats(Root() / "blackout_out");
  EXPECT_EQ(s["frames_in"], kFrames);
  EXPECT_EQ(s["times_lost"], 1);
  EXPECT_EQ(s["frames_tracked"].get<size_t>(), est.size());
  std::vector<bool> written(kFrames, false);
  for (const StampedPose& p : est) {
    for (int i = 0; i < kFrames; ++i)
      written[i] = written[i] || std::abs(p.t_s - times[i] * 1e-9) < 1e-6;
  }
  for (int i = 0; i < kFrames; ++i) {
    if (i < kStart || (i >= kFirst && i <= kLast)) {
      EXPECT_FALSE(written[i]) << "pair " << i << " is black";
    } else if (i < kFirst) {
      EXPECT_TRUE(written[i]) << "pair " << i;
    }
  }
  ASSERT_FALSE(est.empty());
  EXPECT_LT(est.front().world_from_cam.translation().norm(), 1e-6);
  EXPECT_LT(est.front().world_from_cam.AngleRad(), 1e-6);
  // Relocalised after the blackout, and every written pose is right.
  EXPECT_GE(static_cast<int>(est.size()), kFrames - kStart - (kLast - kFirst + 1) - 5);
  const PoseError e = CompareToTruth(est, ReadTum(kDataset / "groundtruth.tum"));
  EXPECT_LT(e.position_m, 0.03);
  EXPECT_LT(e.rotation_deg, 0.5);
}

// A rig standing still (100 pairs 10 µs apart: the true motion is under a micrometre) adds no
// keyframe after the first and drifts less than 5 mm (issue 6's target), on rendered images
// whose noise flickers the features from pair to pair.
TEST_F(ReplayCommandTest, StandingStillRigAddsNoKeyframesAndDoesNotDrift) {
  const fs::path still = FATHOM_STILL_DIR;
  ASSERT_TRUE(fs::exists(still / "groundtruth.tum")) << still << " is missing";
  std::vector<StampedPose> est;
  ASSERT_TRUE(TrackOnly(still, "still_out", "", &est));
  const nlohmann::json s = ReadStats(Root() / "still_out");
  EXPECT_EQ(s["frames_in"], 100);
  EXPECT_EQ(s["frames_tracked"], 100);
  EXPECT_EQ(s["keyframes_created"], 1);
  double drift_m = 0.0;
  for (const StampedPose& p : est)
    drift_m = std::max(drift_m, p.world_from_cam.translation().norm());
  std::printf("standing still: %zu poses, max drift %.2f mm\n", est.size(), drift_m * 1e3);
  EXPECT_LT(drift_m, 0.005);
}

// --calib replaces the dataset's calibration: the same rig gives the same trajectory, a rig
// with twice the baseline a trajectory twice as long, and a rig for other images a clear error.
TEST_F(ReplayCommandTest, CalibOptionReplacesTheDatasetsCalibration) {
  RigCalibration rig;
  std::string error;
  ASSERT_TRUE(ReadRigYaml((kDataset / "rig.yaml").string(), &rig, &error)) << error;
  const fs::path same = Root() / "same_rig.yaml", wide = Root() / "wide_rig.yaml",
                 small = Root() / "small_rig.yaml";
  ASSERT_TRUE(WriteRigYaml(rig, same.string(), &error)) << error;
  RigCalibration wide_rig = rig;
  wide_rig.cam1_from_cam0 =
      Rigid3d(rig.cam1_from_cam0.rotation(), 2.0 * rig.cam1_from_cam0.translation());
  ASSERT_TRUE(WriteRigYaml(wide_rig, wide.string(), &error)) << error;
  RigCalibration small_rig = rig;
  for (CameraModel& c : small_rig.cameras) {
    c.width /= 2;
    c.height /= 2;
    c.fx /= 2.0;
    c.fy /= 2.0;
    c.cx /= 2.0;
    c.cy /= 2.0;
  }
  ASSERT_TRUE(WriteRigYaml(small_rig, small.string(), &error)) << error;

  const std::vector<StampedPose> reference = ReadTum(*out_ / "trajectory.tum");
  std::vector<StampedPose> runs[2];
  ASSERT_TRUE(TrackOnly(kDataset, "calib_same", "--calib " + same.string(), &runs[0]));
  ASSERT_TRUE(TrackOnly(kDataset, "calib_wide", "--calib " + wide.string(), &runs[1]));
  ASSERT_EQ(runs[0].size(), reference.size());
  const PoseError e = CompareTrajectories(runs[0], reference);
  EXPECT_LT(e.position_m, 0.002);
  EXPECT_LT(e.rotation_deg, 0.05);
  ASSERT_GT(runs[1].size(), reference.size() / 2);
  const double ratio = PathLength(runs[1]) / PathLength(reference);
  EXPECT_NEAR(ratio, 2.0, 0.1) << "the wide rig's baseline scales the trajectory";

  std::string output;
  EXPECT_NE(Replay(kDataset.string() + " --out " + (Root() / "calib_small").string() + " --calib " +
                       small.string(),
                   &output),
            0);
  EXPECT_NE(output.find("fathom replay:"), std::string::npos) << output;
  EXPECT_NE(output.find("calibration is for"), std::string::npos) << output;
}

// --realtime paces pairs at the recorded rate (so the 30 pairs take at least their 1.45 s: a
// lower bound, whatever the machine's speed), and a replay that long prints a progress line.
TEST_F(ReplayCommandTest, RealtimeReplayIsPacedAndPrintsProgress) {
  const fs::path out = Root() / "realtime";
  std::string output;
  ASSERT_EQ(Replay(kDataset.string() + " --out " + out.string() +
                       " --realtime --no-survey --max-frames 30",
                   &output),
            0)
      << output;
  const nlohmann::json s = ReadStats(out);
  EXPECT_EQ(s["realtime"], true);
  EXPECT_EQ(s["frames_in"], 30);
  const std::vector<int64_t> times = DatasetTimes(kDataset);
  EXPECT_GE(s["wall_s"].get<double>(), (times[29] - times[0]) * 1e-9);
  EXPECT_TRUE(std::regex_search(
      output, std::regex(R"(fathom replay: [0-9]+/30 pairs, [0-9.]+ pairs/s, [a-z_]+, lost [0-9]+ )"
                         R"(times, [0-9]+ MB)")))
      << output;
}

// The same sequence as a KITTI odometry folder: image_0/image_1 (the pairs rectified here),
// calib.txt (P0, P1 of the rectified cameras), times.txt. KITTI's cam0 is the rectified left
// camera, so the trajectory is the truth turned into that frame.
TEST_F(ReplayCommandTest, KittiFolderReplaysToTheSameTrajectory) {
  RigCalibration rig;
  std::string error;
  ASSERT_TRUE(ReadRigYaml((kDataset / "rig.yaml").string(), &rig, &error)) << error;
  StereoRectifier rectifier;
  ASSERT_TRUE(StereoRectifier::Create(rig, RectificationOptions(), &rectifier, &error)) << error;
  const RectifiedStereo& r = rectifier.Rectified(RectifiedResolution::kFull);
  const fs::path kitti = Root() / "kitti";
  fs::remove_all(kitti);
  fs::create_directories(kitti / "image_0");
  fs::create_directories(kitti / "image_1");
  const std::vector<int64_t> times = DatasetTimes(kDataset);
  std::ofstream times_txt(kitti / "times.txt");
  for (size_t i = 0; i < times.size(); ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06zu.png", i);
    for (int c = 0; c < 2; ++c) {
      const fs::path raw = kDataset / "mav0" / ("cam" + std::to_string(c)) / "data" /
                           (std::to_string(times[i]) + ".png");
      cv::Mat rectified;
      ASSERT_TRUE(rectifier.Rectify(c, cv::imread(raw.string(), cv::IMREAD_GRAYSCALE), &rectified,
                                    RectifiedResolution::kFull));
      ASSERT_TRUE(cv::imwrite((kitti / ("image_" + std::to_string(c)) / name).string(), rectified));
    }
    char t[32];
    std::snprintf(t, sizeof(t), "%.6e\n", times[i] * 1e-9);
    times_txt << t;
  }
  times_txt.close();
  {
    std::ofstream calib(kitti / "calib.txt");
    calib.precision(12);
    for (int c = 0; c < 4; ++c) {
      const int cam = c % 2;
      calib << "P" << c << ": " << r.focal_px << " 0 " << r.cx[cam] << " "
            << (cam == 0 ? 0.0 : -r.focal_px * r.baseline_m) << " 0 " << r.focal_px << " " << r.cy
            << " 0 0 0 1 0\n";
    }
  }
  std::vector<StampedPose> est;
  ASSERT_TRUE(TrackOnly(kitti, "kitti_out", "", &est));
  ASSERT_EQ(est.size(), times.size());
  for (size_t i = 0; i < est.size(); ++i) EXPECT_NEAR(est[i].t_s, times[i] * 1e-9, 1e-6);
  const Rigid3d cam0_from_rect0(Eigen::Quaterniond(rectifier.RectFromCam(0).transpose()),
                                Eigen::Vector3d::Zero());
  const PoseError e = CompareToTruth(est, ReadTum(kDataset / "groundtruth.tum"), cam0_from_rect0);
  std::printf("KITTI (rectified cam0) against the truth: %d poses, worst %.4f m, %.3f deg\n",
              e.compared, e.position_m, e.rotation_deg);
  EXPECT_EQ(e.compared, kFrames);
  EXPECT_LT(e.position_m, 0.02);
  EXPECT_LT(e.rotation_deg, 0.3);
  // The rectified camera's trajectory (in its own world, the rectified camera at the first
  // pair), compared as if it were cam0's, is far outside the bounds of the cam0 test above:
  // its world is turned 11°, which moves the far end of the 0.8 m path (and its shake) by 15 cm.
  // (Written in cam0's world instead, it would be 11° off from the first pose on.)
  const PoseError as_cam0 = CompareToTruth(est, ReadTum(kDataset / "groundtruth.tum"));
  std::printf("the same compared as cam0's: worst %.4f m, %.3f deg\n", as_cam0.position_m,
              as_cam0.rotation_deg);
  EXPECT_GT(as_cam0.position_m, 0.05);
}

}  // namespace
}  // namespace fathom
