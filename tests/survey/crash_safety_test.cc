// kill -9 a process writing a survey at random moments: every file must parse, every listed
// image must exist, at most the pair in flight may be lost, and `survey check` must repair it.
#include "firmware/survey/survey_check.h"
#include "firmware/survey/survey_format.h"
#include "firmware/survey/survey_writer.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <random>
#include <string>

namespace fathom {
namespace {

namespace fs = std::filesystem;

// The child: writes a survey as fast as a rig would (a frame every 2 ms, a pair every third
// frame), reporting on `fd` "O" once open and "W <n>" each time n pairs are durable.
[[noreturn]] void WriteUntilKilled(const std::string& dir, int fd, uint32_t seed) {
  SurveyWriterOptions options;
  options.sparse_checkpoint_period_s = 0.05;
  SurveyWriter writer(options);
  SurveyInfo info;
  for (int i = 0; i < 2; ++i)
    info.rig.cameras[i] = CameraModel::Pinhole(320, 240, 250, 250, 160, 120);
  info.rig.cam1_from_cam0 = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.25, 0, 0));
  std::string error;
  if (!writer.Open(dir, info, &error)) _exit(2);
  if (write(fd, "O\n", 2) != 2) _exit(3);
  cv::Mat noise(240, 320, CV_8UC1);
  cv::theRNG().state = seed;
  cv::randu(noise, 0, 255);
  const Image image = Image::FromMat(noise, PixelFormat::kMono8);
  uint64_t submitted = 0;
  std::vector<SparsePoint> points;
  std::vector<Observation> observations(50);
  for (int i = 0; i < 100000; ++i) {
    TrajectoryRow frame;
    frame.t_ns = 1'000'000'000LL + i * 50'000'000LL;
    frame.world_from_cam0 =
        Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.01 * i, 0, 0));
    frame.saved = i % 3 == 0;
    if (frame.saved) {
      ImageRow row;
      row.t_ns = frame.t_ns;
      row.world_from_cam0 = frame.world_from_cam0;
      row.world_from_cam1 = frame.world_from_cam0 * info.rig.cam1_from_cam0.Inverse();
      for (size_t k = 0; k < observations.size(); ++k) {
        observations[k] = {0, i * 100 + k, static_cast<uint8_t>(k % 2), 10.0f + k, 20.0f};
      }
      if (writer.SavePair(image, image, row, observations)) ++submitted;
      // Wait until it is durable, so "in flight" is exactly one pair.
      while (writer.status().pairs_written < submitted) usleep(200);
      const std::string line = "W " + std::to_string(submitted) + "\n";
      if (write(fd, line.data(), line.size()) < 0) _exit(4);
      SparsePoint p;
      p.id = static_cast<uint64_t>(i);
      p.position = Eigen::Vector3d(0.01 * i, 0, 2);
      points.push_back(p);
      writer.SetMapPoints(points);
    }
    writer.AddFrame(frame);
    usleep(2000);
  }
  _exit(0);
}

TEST(CrashSafetyTest, KillNineAtRandomMoments) {
  std::mt19937 rng(12345);
  std::uniform_int_distribution<int> delay_ms(20, 1500);
  for (int round = 0; round < 6; ++round) {
    const std::string dir = testing::TempDir() + "/fathom_crash_" + std::to_string(round);
    fs::remove_all(dir);
    int fds[2];
    ASSERT_EQ(pipe(fds), 0);
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      close(fds[0]);
      WriteUntilKilled(dir, fds[1], round + 1);
    }
    close(fds[1]);
    std::string reports;
    char buffer[4096];
    auto drain = [&](int timeout_ms) {
      pollfd p{fds[0], POLLIN, 0};
      while (poll(&p, 1, timeout_ms) > 0) {
        const ssize_t n = read(fds[0], buffer, sizeof(buffer));
        if (n <= 0) break;
        reports.append(buffer, n);
        timeout_ms = 0;
      }
    };
    // Wait for the survey to be open, then let it run for a random while.
    for (int i = 0; i < 1000 && reports.find("O\n") == std::string::npos; ++i) drain(10);
    ASSERT_NE(reports.find("O\n"), std::string::npos) << "the child never opened the survey";
    const int delay = delay_ms(rng);
    const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(delay);
    while (std::chrono::steady_clock::now() < until) drain(1);
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    drain(0);
    close(fds[0]);
    ASSERT_TRUE(WIFSIGNALED(status)) << "round " << round << ": the child ended by itself";

    uint64_t durable = 0;
    const size_t last = reports.rfind("W ");
    if (last != std::string::npos) durable = std::stoull(reports.substr(last + 2));

    // Every file parses; every listed image exists and decodes.
    Survey survey;
    SurveyReadReport read_report;
    std::string error;
    ASSERT_TRUE(ReadSurvey(dir, &survey, &read_report, &error))
        << "round " << round << ": " << error;
    EXPECT_EQ(read_report.bad_lines, 0) << "round " << round;
    std::string json;
    ASSERT_TRUE(ReadTextFile(dir + "/survey.json", &json));
    EXPECT_TRUE(nlohmann::json::accept(json)) << "round " << round;
    EXPECT_GE(survey.images.size(), durable) << "round " << round << ": a durable pair was lost";
    EXPECT_LE(survey.images.size(), durable + 1) << "round " << round;
    for (const ImageRow& row : survey.images) {
      EXPECT_FALSE(cv::imread(dir + "/" + row.left_image, cv::IMREAD_UNCHANGED).empty())
          << "round " << round << ": " << row.left_image;
      EXPECT_FALSE(cv::imread(dir + "/" + row.right_image, cv::IMREAD_UNCHANGED).empty())
          << "round " << round << ": " << row.right_image;
    }

    // survey check repairs it (not closed, maybe torn lines or a pair on disk without its row),
    // and a second check finds nothing.
    SurveyCheckReport check;
    ASSERT_TRUE(CheckSurvey(dir, true, &check, &error)) << error;
    EXPECT_TRUE(check.ok()) << "round " << round << ": " << check.problems.front();
    EXPECT_FALSE(check.repairs.empty());  // at least "not closed"
    const size_t repairs = check.repairs.size();
    ASSERT_TRUE(CheckSurvey(dir, false, &check, &error)) << error;
    EXPECT_TRUE(check.ok()) << "round " << round << ": "
                            << (check.problems.empty() ? "" : check.problems.front());
    EXPECT_TRUE(check.repairs.empty());
    Survey repaired;
    ASSERT_TRUE(ReadSurvey(dir, &repaired, &read_report, &error)) << error;
    EXPECT_EQ(read_report.torn_lines, 0);
    EXPECT_GE(repaired.images.size(), survey.images.size());
    std::printf(
        "round %d: killed after %d ms, %zu pairs listed (%llu durable), %zu frames, %zu "
        "repairs\n",
        round, delay, repaired.images.size(), static_cast<unsigned long long>(durable),
        repaired.trajectory.size(), repairs);
  }
}

}  // namespace
}  // namespace fathom
