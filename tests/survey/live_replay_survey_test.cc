// Live against replayed: fathomd on the replay backend (cameras.replay.survey_only, local
// mapping on the tracking thread) surveys a rendered dataset from a phone's `start`, and
// `fathom replay` writes a survey of the same dataset with the same fathom.yaml; the two
// folders must hold the same rows, poses, observations and sparse points within float
// tolerance (sparse.ply's mean_gsd, multiplicity and class; images.csv's reason and label).
#include "firmware/survey/survey_format.h"
#include "tests/e2e/e2e_support.h"
#include "tests/support/run_command.h"

#include <gtest/gtest.h>

#include <map>
#include <tuple>

namespace fathom {
namespace {

using namespace fathom::e2e;  // NOLINT(google-build-using-namespace): test helpers

constexpr int kPort = 18540;

void ExpectSamePose(const Rigid3d& a, const Rigid3d& b, const std::string& what) {
  EXPECT_LT((a.translation() - b.translation()).norm(), 1e-6) << what;
  EXPECT_LT((a.Inverse() * b).AngleRad(), 1e-6) << what;
}

class LiveReplaySurveyTest : public testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(FATHOM_BINARY_DIR) / "tests/survey/live_replay";
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "data");
    std::ofstream(dir_ / "fathom.yaml")
        << "device:\n  name: live\n  data_dir: " << (dir_ / "data").string() << "\n"
        << "cameras:\n  backend: replay\n  exposure_us: 2000\n"
        << "  calibration: " << FATHOM_FIXTURE_DIR << "/rig.yaml\n"
        << "  replay:\n    path: " << FATHOM_FIXTURE_DIR << "\n    survey_only: true\n"
        << "tracking:\n  threaded_mapping: false\n"
        << "survey:\n  exposure_mode: fixed\n  gsd_min_mm: 0.5\n  gsd_max_mm: 3\n"
        << "web:\n  port: " << kPort << "\n  bind: 127.0.0.1\n  thumbnail_rate_hz: 0\n";
  }
  void TearDown() override {
    if (daemon_ > 0 && !WaitExit(daemon_, std::chrono::seconds(0))) {
      kill(daemon_, SIGKILL);
      WaitExit(daemon_, std::chrono::seconds(5));
    }
  }
  // fathomd surveys the dataset from a phone's start until the source ends; the folder.
  fs::path LiveSurvey() {
    daemon_ = Spawn({kBin + "fathomd", "--config", (dir_ / "fathom.yaml").string()},
                    (dir_ / "fathomd.log").string());
    Phone phone(kPort);
    if (!phone.Connect(std::chrono::seconds(30))) return {};
    std::string token = ReadFile(dir_ / "data" / "control_token");
    while (!token.empty() && (token.back() == '\n' || token.back() == ' ')) token.pop_back();
    phone.Send({{"type", "hello"}, {"v", 1}, {"id", 0}, {"token", token}});
    if (!phone.NextOfType("hello", std::chrono::seconds(10))) return {};
    phone.Send({{"type", "cmd"}, {"id", 1}, {"cmd", "start"}, {"args", json::object()}});
    const auto started = phone.Answer(1, std::chrono::seconds(10));
    if (!started || started->value("type", "") != "reply") return {};
    const std::string name = started->value("survey", "");
    // The dataset plays, then fathomd closes the survey and exits (the source ended).
    const auto code = WaitExit(daemon_, std::chrono::seconds(200));
    daemon_ = -1;
    if (!code || *code != 0 || name.empty()) return {};
    return dir_ / "data" / "surveys" / name;
  }

  fs::path dir_;
  pid_t daemon_ = -1;
};

TEST_F(LiveReplaySurveyTest, FathomdAndReplayWriteTheSameSurvey) {
  std::string output;
  const fs::path replayed = dir_ / "replayed";
  ASSERT_EQ(RunCommand(kBin + "fathom replay " + std::string(FATHOM_FIXTURE_DIR) + " --config " +
                           (dir_ / "fathom.yaml").string() + " --out " + replayed.string(),
                       &output),
            0)
      << output;
  const fs::path live = LiveSurvey();
  ASSERT_FALSE(live.empty()) << ReadFile(dir_ / "fathomd.log");

  Survey a, b;
  std::string error;
  ASSERT_TRUE(ReadSurvey(replayed.string(), &a, nullptr, &error)) << error;
  ASSERT_TRUE(ReadSurvey(live.string(), &b, nullptr, &error)) << error;
  ASSERT_GE(a.images.size(), 5u);

  // trajectory.csv: every trusted frame, the same figures.
  ASSERT_EQ(a.trajectory.size(), b.trajectory.size());
  for (size_t i = 0; i < a.trajectory.size(); ++i) {
    const TrajectoryRow &x = a.trajectory[i], &y = b.trajectory[i];
    const std::string what = "trajectory row " + std::to_string(i);
    ASSERT_EQ(x.t_ns, y.t_ns) << what;
    ExpectSamePose(x.world_from_cam0, y.world_from_cam0, what);
    EXPECT_EQ(x.saved, y.saved) << what;
    EXPECT_NEAR(x.median_gsd_m, y.median_gsd_m, 1e-9) << what;
    EXPECT_NEAR(x.speed_mps, y.speed_mps, 1e-6) << what;
    EXPECT_NEAR(x.blur_px, y.blur_px, 1e-3) << what;
    EXPECT_NEAR(x.angular_rate_radps, y.angular_rate_radps, 1e-5) << what;
    EXPECT_EQ(x.exposure_us, y.exposure_us) << what;
  }
  // images.csv: the same pairs, for the same reasons.
  ASSERT_EQ(a.images.size(), b.images.size());
  for (size_t i = 0; i < a.images.size(); ++i) {
    const ImageRow &x = a.images[i], &y = b.images[i];
    const std::string what = "images row " + std::to_string(i);
    ASSERT_EQ(x.t_ns, y.t_ns) << what;
    ExpectSamePose(x.world_from_cam1, y.world_from_cam1, what);
    EXPECT_EQ(x.reason, y.reason) << what;
    EXPECT_EQ(x.label, y.label) << what;
    EXPECT_FALSE(x.reason.empty()) << what;
  }
  EXPECT_EQ(a.images.front().reason, "first");
  // observations.csv: the same measurements.
  ASSERT_EQ(a.observations.size(), b.observations.size());
  for (size_t i = 0; i < a.observations.size(); ++i) {
    const Observation &x = a.observations[i], &y = b.observations[i];
    ASSERT_EQ(std::tie(x.t_ns, x.point_id, x.camera), std::tie(y.t_ns, y.point_id, y.camera));
    EXPECT_NEAR(x.u, y.u, 1e-3);
    EXPECT_NEAR(x.v, y.v, 1e-3);
  }
  // sparse.ply: the same points with the same statistics.
  ASSERT_EQ(a.points.size(), b.points.size());
  int observed = 0;
  for (size_t i = 0; i < a.points.size(); ++i) {
    const SparsePoint &x = a.points[i], &y = b.points[i];
    const std::string what = "point " + std::to_string(x.id);
    ASSERT_EQ(x.id, y.id) << what;
    EXPECT_LT((x.position - y.position).norm(), 1e-5) << what;
    EXPECT_NEAR(x.mean_gsd_m, y.mean_gsd_m, 1e-7) << what;
    EXPECT_EQ(x.multiplicity, y.multiplicity) << what;
    EXPECT_EQ(x.gsd_class, y.gsd_class) << what;
    observed += x.multiplicity > 0;
  }
  EXPECT_GT(observed, 50);
}

}  // namespace
}  // namespace fathom
