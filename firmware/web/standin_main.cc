// fathom-web-standin: a TEST TOOL, not the product. Runs the real WebServer with a synthetic
// rig (status at 10 Hz, a growing cloud, thumbnails, fake survey folders) so the viewer and
// the browser tests have something to talk to until fathomd exists.
#include "firmware/web/control_token.h"
#include "firmware/web/web_server.h"

#include <CLI/CLI.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <ctime>
#include <fstream>
#include <iostream>
#include <mutex>
#include <random>
#include <thread>

namespace fathom::web {
namespace {

namespace fs = std::filesystem;
std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

double CpuSeconds() {
  rusage u{};
  ::getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

std::string NowName() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  ::localtime_r(&t, &tm);
  char buf[64];
  std::strftime(buf, sizeof buf, "survey-%Y%m%d-%H%M%S", &tm);
  return buf;
}

// The synthetic rig: walks along a tunnel wall at a varying distance and speed.
class StandIn {
 public:
  struct Options {
    double points_per_s = 300;
    fs::path surveys_dir;
    unsigned seed = 1;
  };
  StandIn(WebServer* server, Options options)
      : server_(server), options_(options), rng_(options.seed) {}

  CommandReply Handle(const Command& cmd) {
    std::lock_guard lock(mutex_);
    CommandReply reply;
    switch (cmd.kind) {
      case CommandKind::kStart: {
        if (state_ == "surveying" || state_ == "paused")
          return {false, "a survey is already running", {}};
        std::string name = NowName();
        for (int n = 2; fs::exists(options_.surveys_dir / name); ++n)
          name = NowName() + "-" + std::to_string(n);
        survey_dir_ = options_.surveys_dir / name;
        std::error_code ec;
        fs::create_directories(survey_dir_ / "images", ec);
        if (ec) return {false, "cannot create " + survey_dir_.string() + ": " + ec.message(), {}};
        std::ofstream(survey_dir_ / "survey.json") << nlohmann::json{
            {"name", name},
            {"state", "open"},
            {"tool", "fathom-web-standin"}}.dump(2);
        survey_ = name;
        state_ = "surveying";
        pairs_saved_ = 0;
        trajectory_.clear();
        server_->ClearSavedPoses();
        reply.message = "survey " + name + " started";
        reply.data = {{"survey", name}};
        return reply;
      }
      case CommandKind::kStop: {
        if (state_ != "surveying" && state_ != "paused") return {false, "no survey is running", {}};
        std::ofstream(survey_dir_ / "trajectory.tum") << trajectory_;
        std::ofstream(survey_dir_ / "survey.json") << nlohmann::json{
            {"name", survey_},
            {"state", "closed"},
            {"pairs", pairs_saved_},
            {"tool", "fathom-web-standin"}}.dump(2);
        reply.message =
            "survey " + survey_ + " closed with " + std::to_string(pairs_saved_) + " pairs";
        reply.data = {{"survey", survey_}, {"pairs", pairs_saved_}};
        state_ = "stopped";
        return reply;
      }
      case CommandKind::kPause:
        if (state_ != "surveying") return {false, "not surveying", {}};
        state_ = "paused";
        return reply;
      case CommandKind::kResume:
        if (state_ != "paused") return {false, "not paused", {}};
        state_ = "surveying";
        return reply;
      case CommandKind::kMark:
        if (!survey_dir_.empty())
          std::ofstream(survey_dir_ / "marks.txt", std::ios::app)
              << t_s_ << " " << cmd.text << "\n";
        reply.message = "marked";
        return reply;
      case CommandKind::kSetGsdRange:
        gsd_min_m_ = cmd.gsd_min_m;
        gsd_max_m_ = cmd.gsd_max_m;
        return reply;
      case CommandKind::kSetOverlap:
        overlap_ = cmd.overlap;
        return reply;
      case CommandKind::kSetCaptureMode:
        capture_mode_ = cmd.mode;
        return reply;
      case CommandKind::kSetExposureMode:
        exposure_mode_ = cmd.mode;
        if (cmd.exposure_us) exposure_us_ = *cmd.exposure_us;
        if (cmd.gain_db) gain_db_ = *cmd.gain_db;
        return reply;
      case CommandKind::kLoadMap:
        server_->ClearMap();
        live_ids_.clear();
        reply.message = "stand-in: map " + cmd.text + " loaded (an empty map)";
        return reply;
      case CommandKind::kSaveMap:
        reply.message = "stand-in: map " + cmd.text + " saved (nothing written)";
        return reply;
    }
    return {false, "unknown command", {}};
  }

  // One 10 Hz tick of the synthetic pipeline.
  void Tick(double dt, bool publish_thumbnail, std::vector<double>* publish_us) {
    std::lock_guard lock(mutex_);
    const double t_trigger_ms = UnixMs();
    t_s_ += dt;
    const double speed = 0.3 + 0.2 * std::sin(t_s_ / 5.0);
    x_ += speed * dt;
    const double distance = 1.6 + 0.9 * std::sin(t_s_ / 7.0);
    const double f = 833.0;
    const double gsd = distance / f;
    if (exposure_mode_ == "auto") {
      exposure_us_ = 1500 + 500 * std::sin(t_s_ / 3.0);
      gain_db_ = 6 + 3 * std::sin(t_s_ / 4.0);
    }
    const double v_max = 1.0 * gsd / (exposure_us_ * 1e-6);
    const Rigid3d world_from_cam = Pose();

    MapDiff diff;
    const int n_new = static_cast<int>(options_.points_per_s * dt + Uniform(0, 1));
    std::normal_distribution<double> jitter(0, 0.01);
    for (int i = 0; i < n_new; ++i) {
      MapPointUpdate p;
      p.id = next_point_++;
      const double depth = distance + jitter(rng_) * 20;
      p.xyz = {static_cast<float>(x_ + Uniform(-0.8, 0.8) * distance),
               static_cast<float>(Uniform(-0.6, 0.6) * distance), static_cast<float>(depth)};
      p.gsd_m = static_cast<float>(depth / f);
      p.gsd_class = Classify(p.gsd_m);
      p.speed_class = SpeedOf(speed, v_max);
      p.multiplicity = static_cast<uint16_t>(2 + rng_() % 6);
      diff.points.push_back(p);
      live_ids_.push_back(p.id);
    }
    // Some points are seen again (multiplicity grows) and a few are culled.
    for (int i = 0; i < n_new / 4 && !live_ids_.empty(); ++i) {
      MapPointUpdate p;
      p.id = live_ids_[rng_() % live_ids_.size()];
      p.xyz = {static_cast<float>(x_), 0, static_cast<float>(distance)};
      p.gsd_m = static_cast<float>(gsd);
      p.gsd_class = Classify(p.gsd_m);
      p.multiplicity = static_cast<uint16_t>(8 + rng_() % 20);
      p.speed_class = SpeedOf(speed, v_max);
      diff.points.push_back(p);
    }
    if (live_ids_.size() > 100 && rng_() % 10 == 0) {
      const std::size_t k = rng_() % live_ids_.size();
      diff.removed_points.push_back(live_ids_[k]);
      live_ids_[k] = live_ids_.back();
      live_ids_.pop_back();
    }
    if (x_ - last_keyframe_x_ > 0.4) {
      diff.keyframes.push_back({next_keyframe_++, world_from_cam});
      last_keyframe_x_ = x_;
    }

    Status s;
    s.state = state_;
    s.survey = survey_;
    s.t_s = t_s_;
    s.t_trigger_ms = t_trigger_ms;
    s.pose_valid = true;
    s.world_from_cam = world_from_cam;
    s.gsd_m = gsd;
    s.gsd_class = Classify(gsd);
    s.target_gsd_min_m = gsd_min_m_;
    s.target_gsd_max_m = gsd_max_m_;
    s.distance_m = distance;
    s.speed_mps = speed;
    s.v_max_mps = v_max;
    s.speed_class = SpeedOf(speed, v_max);
    s.exposure_us = exposure_us_;
    s.gain_db = gain_db_;
    s.exposure_mode = exposure_mode_;
    s.capture_mode = capture_mode_;
    s.overlap = overlap_;
    s.confidence = 0.75 + 0.2 * std::sin(t_s_ / 2.0);
    s.tracked_points = 400 + static_cast<int>(100 * std::sin(t_s_));
    s.pairs_saved = pairs_saved_;
    s.pairs_durable = pairs_saved_;  // no writer here: saved at once
    s.targets_left = std::max(0, 120 - pairs_saved_);
    std::error_code ec;
    const auto space = fs::space(options_.surveys_dir, ec);
    s.storage_free_bytes = ec ? 0 : static_cast<double>(space.available);
    s.storage_left_s = s.storage_free_bytes / 2.5e6;
    s.temperature_c = 52 + 4 * std::sin(t_s_ / 30.0);
    s.fps = 15.0;
    s.stage_ms = {
        {"capture", 1.2}, {"track", 18.5 + Uniform(-2, 2)}, {"mapping", 9.0}, {"web", 0.3}};
    s.drops = {{"capture", 0}, {"writer", 0}, {"web", 0}};

    const bool surveying = state_ == "surveying";
    if (surveying) {
      const auto tum = world_from_cam.ToTum();
      char line[200];
      std::snprintf(line, sizeof line, "%.3f %.4f %.4f %.4f %.6f %.6f %.6f %.6f\n", t_s_, tum[0],
                    tum[1], tum[2], tum[3], tum[4], tum[5], tum[6]);
      trajectory_ += line;
    }
    std::vector<uchar> jpeg;
    if (publish_thumbnail || (surveying && t_s_ - last_pair_t_ >= 1.0)) jpeg = Thumbnail(distance);
    if (surveying && t_s_ - last_pair_t_ >= 1.0) {
      last_pair_t_ = t_s_;
      ++pairs_saved_;
      char name[64];
      std::snprintf(name, sizeof name, "%06d", pairs_saved_);
      std::ofstream(survey_dir_ / "images" / (std::string(name) + "_left.jpg"), std::ios::binary)
          .write(reinterpret_cast<const char*>(jpeg.data()),
                 static_cast<std::streamsize>(jpeg.size()));
      std::ofstream(survey_dir_ / "images" / (std::string(name) + "_right.jpg"), std::ios::binary)
          .write(reinterpret_cast<const char*>(jpeg.data()),
                 static_cast<std::streamsize>(jpeg.size()));
      SavedPose pose{static_cast<uint32_t>(pairs_saved_), t_s_, world_from_cam,
                     static_cast<float>(gsd)};
      Timed(publish_us, [&] { server_->PublishSavedPose(pose); });
    }
    Timed(publish_us, [&] { server_->PublishStatus(s); });
    Timed(publish_us, [&] { server_->PublishMapDiff(diff); });
    if (publish_thumbnail) Timed(publish_us, [&] { server_->PublishThumbnail(jpeg, t_s_); });
  }

 private:
  template <typename Fn>
  static void Timed(std::vector<double>* us, Fn fn) {
    const auto t0 = std::chrono::steady_clock::now();
    fn();
    us->push_back(
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
  }
  double Uniform(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng_); }
  GsdClass Classify(double gsd) const {
    return gsd < gsd_min_m_   ? GsdClass::kTooClose
           : gsd > gsd_max_m_ ? GsdClass::kTooFar
                              : GsdClass::kInRange;
  }
  static SpeedClass SpeedOf(double v, double v_max) {
    return v < 0.8 * v_max ? SpeedClass::kOk
           : v < v_max     ? SpeedClass::kMarginal
                           : SpeedClass::kTooFast;
  }
  // The world is the first camera's frame (x right, y down, z forward), as in the SLAM; the
  // rig slides along x, looking at a wall at z = distance.
  Rigid3d Pose() const {
    const Eigen::Quaterniond yaw(
        Eigen::AngleAxisd(0.1 * std::sin(t_s_ / 3.0), Eigen::Vector3d::UnitY()));
    return Rigid3d(yaw, Eigen::Vector3d(x_, 0.05 * std::sin(t_s_), 0));
  }
  // A textured grey image with feature dots coloured by GSD class.
  std::vector<uchar> Thumbnail(double distance) {
    cv::Mat img(240, 320, CV_8UC3);
    for (int y = 0; y < img.rows; ++y) {
      for (int x = 0; x < img.cols; ++x) {
        const int v =
            90 + static_cast<int>(40 * std::sin((x + x_ * 400) * 0.05) * std::cos(y * 0.07));
        img.at<cv::Vec3b>(y, x) = cv::Vec3b(v, v, v);
      }
    }
    for (int i = 0; i < 120; ++i) {
      const double depth = distance * (1 + Uniform(-0.25, 0.25));
      const GsdClass c = Classify(depth / 833.0);
      const cv::Scalar colour = c == GsdClass::kTooClose ? cv::Scalar(255, 120, 0)
                                : c == GsdClass::kTooFar ? cv::Scalar(0, 0, 255)
                                                         : cv::Scalar(0, 200, 0);
      cv::circle(img,
                 cv::Point(static_cast<int>(Uniform(4, 316)), static_cast<int>(Uniform(4, 236))), 3,
                 colour, cv::FILLED);
    }
    cv::putText(img, "STAND-IN", cv::Point(8, 20), cv::FONT_HERSHEY_SIMPLEX, 0.5,
                cv::Scalar(255, 255, 255), 1);
    std::vector<uchar> jpeg;
    cv::imencode(".jpg", img, jpeg, {cv::IMWRITE_JPEG_QUALITY, 70});
    return jpeg;
  }

  WebServer* server_;
  Options options_;
  std::mutex mutex_;
  std::mt19937 rng_;
  std::string state_ = "idle";
  std::string survey_;
  fs::path survey_dir_;
  std::string trajectory_;
  int pairs_saved_ = 0;
  double last_pair_t_ = -10;
  double t_s_ = 0, x_ = 0, last_keyframe_x_ = -1;
  double gsd_min_m_ = 0.0015, gsd_max_m_ = 0.0025;
  double overlap_ = 0.8;
  double exposure_us_ = 1500, gain_db_ = 6;
  std::string exposure_mode_ = "auto", capture_mode_ = "smart";
  uint32_t next_point_ = 1, next_keyframe_ = 1;
  std::vector<uint32_t> live_ids_;
};

}  // namespace
}  // namespace fathom::web

int main(int argc, char** argv) {
  using namespace fathom;
  using namespace fathom::web;
  CLI::App app{
      "fathom-web-standin: TEST TOOL. The web server fed by a synthetic rig (not fathomd)."};
  WebServerOptions web;
  web.port = 8080;
  std::string static_dir, surveys_dir = "standin-surveys", token, token_file, stats_file;
  double status_hz = 10, thumb_hz = 2, duration_s = 0;
  StandIn::Options sim;
  app.add_option("--port", web.port, "TCP port (0 = any free port)");
  app.add_option("--bind", web.bind_address, "Address to listen on");
  app.add_option("--static-dir", static_dir, "The built viewer (default: <bin>/../ui_web)");
  app.add_option("--surveys-dir", surveys_dir, "Where fake survey folders are created");
  app.add_option("--token", token, "Control token (default: read or create --token-file)");
  app.add_option("--token-file", token_file, "Token file (default: <surveys-dir>/control_token)");
  app.add_option("--status-hz", status_hz, "Status rate")->check(CLI::Range(1.0, 100.0));
  app.add_option("--thumb-hz", thumb_hz, "Thumbnail rate")->check(CLI::Range(0.0, 10.0));
  app.add_option("--points-per-s", sim.points_per_s, "New map points per second");
  app.add_option("--seed", sim.seed, "Random seed");
  app.add_option("--duration", duration_s,
                 "Exit after this many seconds (0 = run until signalled)");
  app.add_option("--stats-file", stats_file, "Write link and publisher statistics (JSON) at exit");
  app.add_option("--stall-timeout", web.write_stall_timeout_s,
                 "Drop clients whose write waited this long");
  CLI11_PARSE(app, argc, argv);

  namespace fs = std::filesystem;
  if (static_dir.empty()) {
    std::error_code ec;
    const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
    static_dir = (exe.parent_path().parent_path() / "ui_web").string();
  }
  web.static_dir = static_dir;
  web.surveys_dir = surveys_dir;
  std::error_code ec;
  fs::create_directories(surveys_dir, ec);
  if (token.empty()) {
    if (token_file.empty()) token_file = (fs::path(surveys_dir) / "control_token").string();
    std::string error;
    if (!LoadOrCreateControlToken(token_file, &token, &error)) {
      std::cerr << "fathom-web-standin: " << error << "\n";
      return 1;
    }
  }
  web.control_token = token;
  sim.surveys_dir = surveys_dir;

  WebServer server(web);
  std::string error;
  if (!server.Start(&error)) {
    std::cerr << "fathom-web-standin: " << error << "\n";
    return 1;
  }
  StandIn standin(&server, sim);
  server.SetCommandHandler([&standin](const Command& cmd) { return standin.Handle(cmd); });
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  std::cout << "fathom-web-standin (test tool): http://127.0.0.1:" << server.port() << "/ token "
            << token << std::endl;

  const auto start = std::chrono::steady_clock::now();
  const double cpu_start = CpuSeconds();
  const auto period = std::chrono::duration<double>(1.0 / status_hz);
  auto next = start;
  double next_thumb_s = 0;
  std::vector<double> publish_us;
  publish_us.reserve(1 << 16);
  while (!g_stop.load()) {
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (duration_s > 0 && elapsed >= duration_s) break;
    const bool thumb = thumb_hz > 0 && elapsed >= next_thumb_s;
    if (thumb) next_thumb_s += 1.0 / thumb_hz;
    if (publish_us.size() > (1u << 16) - 8) publish_us.clear();
    standin.Tick(1.0 / status_hz, thumb, &publish_us);
    next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
    std::this_thread::sleep_until(next);
  }
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double cpu_s = CpuSeconds() - cpu_start;
  if (!stats_file.empty()) {
    nlohmann::json j;
    std::sort(publish_us.begin(), publish_us.end());
    double sum = 0;
    for (double v : publish_us) sum += v;
    j["wall_s"] = wall_s;
    j["cpu_s"] = cpu_s;
    j["cpu_percent"] = 100 * cpu_s / std::max(wall_s, 1e-9);
    j["publish_calls"] = publish_us.size();
    j["publish_us_mean"] = publish_us.empty() ? 0 : sum / publish_us.size();
    j["publish_us_p95"] = publish_us.empty() ? 0 : publish_us[publish_us.size() * 95 / 100];
    nlohmann::json clients = nlohmann::json::array();
    for (const auto& c : server.LinkStats()) {
      clients.push_back({{"peer", c.peer},
                         {"bytes_sent", c.bytes_sent},
                         {"status_sent", c.status_sent},
                         {"thumbnails_sent", c.thumbnails_sent},
                         {"map_frames_sent", c.map_frames_sent},
                         {"status_coalesced", c.status_coalesced}});
    }
    j["clients"] = clients;
    const auto st = server.Stats();
    j["statuses_published"] = st.statuses_published;
    std::ofstream(stats_file) << j.dump(2) << "\n";
  }
  server.Stop();
  return 0;
}
