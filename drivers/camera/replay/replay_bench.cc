// Replay throughput: EuRoC-sized (752x480 grey) and reference-rig-sized (1280x1024) PNG pairs
// decoded into the source's buffer pools, as fast as possible.
#include "drivers/camera/replay/replay_source.h"

#include <benchmark/benchmark.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include <filesystem>
#include <fstream>
#include <string>

namespace fathom {
namespace {

namespace fs = std::filesystem;

constexpr int kPairs = 16;

// A KITTI-layout folder of textured grey pairs (smoothed noise compresses like real scenes,
// not like flat test images).
std::string MakeDataset(int width, int height) {
  const fs::path dir = fs::temp_directory_path() / ("fathom_replay_bench_" + std::to_string(width) +
                                                    "x" + std::to_string(height));
  if (fs::exists(dir / "times.txt")) return dir.string();
  fs::create_directories(dir / "image_0");
  fs::create_directories(dir / "image_1");
  std::ofstream times(dir / "times.txt");
  cv::RNG rng(7);
  for (int i = 0; i < kPairs; ++i) {
    for (const char* side : {"image_0", "image_1"}) {
      cv::Mat image(height, width, CV_8UC1);
      rng.fill(image, cv::RNG::UNIFORM, 0, 255);
      cv::GaussianBlur(image, image, cv::Size(0, 0), 1.5);
      char name[16];
      std::snprintf(name, sizeof(name), "%06d.png", i);
      cv::imwrite((dir / side / name).string(), image);
    }
    times << i * 0.05 << "\n";
  }
  return dir.string();
}

void BM_ReplayPairs(benchmark::State& state) {
  spdlog::set_level(spdlog::level::err);  // no log lines at every rewind
  const std::string path =
      MakeDataset(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  ReplayStereoSource source;
  StereoSourceOptions options;
  options.replay_path = path;
  if (!source.Open(options).ok()) {
    state.SkipWithError("cannot open the benchmark dataset");
    return;
  }
  source.Start();
  StereoFrame frame;
  for (auto _ : state) {
    CaptureStatus status = source.NextPair(std::chrono::milliseconds(1000), &frame);
    if (status.code == CaptureErrorCode::kEndOfStream) {
      state.PauseTiming();
      source.Open(options);  // rewind
      source.Start();
      state.ResumeTiming();
      status = source.NextPair(std::chrono::milliseconds(1000), &frame);
    }
    benchmark::DoNotOptimize(frame.left.data());
  }
  state.counters["pairs_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ReplayPairs)->Args({752, 480})->Args({1280, 1024})->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace fathom

BENCHMARK_MAIN();
