// fathom capture: a bench check of a rig. Opens the configured cameras, captures N triggered
// pairs (optionally saving an EuRoC folder) and prints what a person debugging cables wants.
#include "drivers/camera/stereo_source.h"
#include "drivers/camera/stereo_source_factory.h"
#include "firmware/app/commands.h"
#include "firmware/app/config.h"

#include <opencv2/imgcodecs.hpp>

#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

namespace fathom {
namespace {

struct CaptureArgs {
  std::string config_path;
  int pairs = 100;
  std::string out_dir;
  double exposure_us = -1.0;
  double gain_db = -1.0;
  double stall_s = 10.0;
};

void PrintCamera(const char* side, const CameraInfo& c) {
  std::printf("%-5s camera: %s %s, serial %s%s%s, %s %s, %dx%d+%d+%d %s", side, c.vendor.c_str(),
              c.model.c_str(), c.serial.empty() ? "?" : c.serial.c_str(),
              c.user_id.empty() ? "" : ", user id ", c.user_id.c_str(), c.transport.c_str(),
              c.address.c_str(), c.width, c.height, c.offset_x, c.offset_y,
              std::string(PixelFormatName(c.pixel_format)).c_str());
  if (c.packet_size > 0) std::printf(", packet %d B", c.packet_size);
  std::printf("\n");
}

// One camera folder of an EuRoC/ASL dataset: mav0/camN/data/<t_ns>.png and data.csv.
class EurocCameraWriter {
 public:
  bool Open(const std::filesystem::path& root, int index, std::string* error) {
    dir_ = root / "mav0" / ("cam" + std::to_string(index));
    std::error_code ec;
    std::filesystem::create_directories(dir_ / "data", ec);
    if (ec) {
      *error = "--out: cannot create " + (dir_ / "data").string() + ": " + ec.message();
      return false;
    }
    csv_.open(dir_ / "data.csv");
    if (!csv_) {
      *error = "--out: cannot write " + (dir_ / "data.csv").string();
      return false;
    }
    csv_ << "#timestamp [ns],filename\n";
    return true;
  }
  // Colour for Bayer/RGB cameras (saved images keep colour), grey for Mono8.
  bool Write(int64_t t_ns, const Image& image) {
    const std::string name = std::to_string(t_ns) + ".png";
    if (image.format() == PixelFormat::kMono8) {
      if (!cv::imwrite((dir_ / "data" / name).string(), image.Mat(),
                       {cv::IMWRITE_PNG_COMPRESSION, 1}))
        return false;
    } else {
      ToBgr(image, &bgr_);
      if (!cv::imwrite((dir_ / "data" / name).string(), bgr_, {cv::IMWRITE_PNG_COMPRESSION, 1}))
        return false;
    }
    csv_ << t_ns << "," << name << "\n";
    return static_cast<bool>(csv_);
  }

 private:
  std::filesystem::path dir_;
  std::ofstream csv_;
  cv::Mat bgr_;
};

int RunCapture(const CaptureArgs& args) {
  FathomConfig config;
  std::string error;
  if (!LoadConfig(args.config_path, &config, &error)) {
    std::fprintf(stderr, "fathom capture: %s\n", error.c_str());
    return 2;
  }
  StereoSourceOptions options = ToStereoSourceOptions(config.cameras);
  if (args.exposure_us > 0.0) options.exposure_us = args.exposure_us;
  if (args.gain_db >= 0.0) options.gain_db = args.gain_db;
  std::unique_ptr<StereoSource> source = CreateStereoSource(options.backend, &error);
  if (source == nullptr) {
    std::fprintf(stderr, "fathom capture: %s: %s\n", args.config_path.c_str(), error.c_str());
    return 2;
  }
  CaptureStatus status = source->Open(options);
  if (!status.ok()) {
    std::fprintf(stderr, "fathom capture: %s: %s\n", args.config_path.c_str(),
                 status.message.c_str());
    return 2;
  }
  const auto cameras = source->cameras();
  std::printf("backend %s, trigger rate %.1f Hz, exposure %.0f us, gain %.1f dB\n",
              std::string(source->backend()).c_str(), options.rate_hz, options.exposure_us,
              options.gain_db);
  PrintCamera("left", cameras[0]);
  PrintCamera("right", cameras[1]);

  EurocCameraWriter writers[2];
  if (!args.out_dir.empty()) {
    for (int i = 0; i < 2; ++i) {
      if (!writers[i].Open(args.out_dir, i, &error)) {
        std::fprintf(stderr, "fathom capture: %s\n", error.c_str());
        return 2;
      }
    }
  }

  status = source->Start();
  if (!status.ok()) {
    std::fprintf(stderr, "fathom capture: %s\n", status.message.c_str());
    return 1;
  }
  int got = 0;
  auto last_progress = std::chrono::steady_clock::now();
  bool failed = false;
  StereoFrame frame;
  while (got < args.pairs) {
    status = source->NextPair(std::chrono::milliseconds(500), &frame);
    const auto now = std::chrono::steady_clock::now();
    if (status.ok()) {
      ++got;
      last_progress = now;
      if (!args.out_dir.empty()) {
        const int64_t t = frame.trigger_time_ns;
        if (!writers[0].Write(t, frame.left) || !writers[1].Write(t, frame.right)) {
          std::fprintf(stderr, "fathom capture: --out %s: cannot write pair %" PRIu64 "\n",
                       args.out_dir.c_str(), frame.sequence);
          failed = true;
          break;
        }
      }
      frame = StereoFrame();  // hand the buffers back
      continue;
    }
    if (!status.message.empty()) {
      std::fprintf(stderr, "%s: %s\n", std::string(CaptureErrorName(status.code)).c_str(),
                   status.message.c_str());
    }
    if (!status.transient()) {
      failed = status.code != CaptureErrorCode::kEndOfStream;
      break;
    }
    if (now - last_progress > std::chrono::duration<double>(args.stall_s)) {
      std::fprintf(stderr, "fathom capture: no pair for %.0f s; giving up\n", args.stall_s);
      failed = true;
      break;
    }
  }
  source->Stop();
  const CaptureCounters c = source->Counters();
  std::printf("pairs %" PRIu64 " of %" PRIu64 " triggers in %.2f s: %.1f pairs/s\n", c.pairs,
              c.triggers, c.elapsed_s, c.pairs_per_s);
  std::printf(
      "dropped %" PRIu64 " (incomplete %" PRIu64 ", missing %" PRIu64 ", queue full %" PRIu64
      "), timeouts %" PRIu64 ", disconnects %" PRIu64 ", reconnects %" PRIu64 "\n",
      c.dropped, c.incomplete, c.missing, c.queue_full, c.timeouts, c.disconnects, c.reconnects);
  std::printf("trigger skew p50 %.1f us, p99 %.1f us, max %.1f us\n", c.skew_p50_us, c.skew_p99_us,
              c.skew_max_us);
  if (!args.out_dir.empty()) std::printf("saved %d pairs to %s\n", got, args.out_dir.c_str());
  return failed || got < args.pairs ? 1 : 0;
}

}  // namespace

void RegisterCaptureCommands(CLI::App& app) {
  auto args = std::make_shared<CaptureArgs>();
  CLI::App* capture = app.add_subcommand(
      "capture", "Capture check of a rig: camera info, pairs/s, drops, trigger skew");
  capture->add_option("--config", args->config_path, "fathom.yaml naming the cameras")
      ->required()
      ->check(CLI::ExistingFile);
  capture->add_option("--pairs", args->pairs, "Pairs to capture")->check(CLI::Range(1, 1000000));
  capture->add_option("--out", args->out_dir, "Save the pairs as an EuRoC/ASL folder here");
  capture->add_option("--exposure", args->exposure_us, "Exposure in microseconds (both cameras)")
      ->check(CLI::Range(1.0, 1e7));
  capture->add_option("--gain", args->gain_db, "Analogue gain in dB (both cameras)")
      ->check(CLI::Range(0.0, 48.0));
  capture->add_option("--stall", args->stall_s, "Give up after this many seconds without a pair")
      ->check(CLI::Range(0.5, 3600.0));
  capture->callback([args] {
    const int code = RunCapture(*args);
    if (code != 0) throw CLI::RuntimeError(code);
  });
}

}  // namespace fathom
