// Replay throughput: EuRoC-sized (752x480 grey) and reference-rig-sized (1280x1024) PNG pairs
// decoded into the source's buffer pools, as fast as possible; and one PNG decoded by
// cv::imdecode against PngDecoder, at OpenCV's default and other compression settings.
// FATHOM_BENCH_PNG=file.png adds that file (e.g. a rendered or a real EuRoC frame).
#include "drivers/camera/replay/png_decoder.h"
#include "drivers/camera/replay/replay_source.h"

#include <benchmark/benchmark.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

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

// A PNG in memory: the file FATHOM_BENCH_PNG (size 0), else smoothed noise of the given size
// encoded with the given zlib level (-1: OpenCV's default).
std::vector<uint8_t> BenchPng(int width, int height, int level) {
  std::vector<uint8_t> png;
  if (width == 0) {
    const char* file = std::getenv("FATHOM_BENCH_PNG");
    if (file == nullptr) return png;
    std::ifstream in(file, std::ios::binary);
    png.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    return png;
  }
  cv::Mat image(height, width, CV_8UC1);
  cv::RNG rng(7);
  rng.fill(image, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(image, image, cv::Size(0, 0), 1.5);
  std::vector<int> params;
  if (level >= 0) params = {cv::IMWRITE_PNG_COMPRESSION, level};
  cv::imencode(".png", image, png, params);
  return png;
}

// Args: width (0 = FATHOM_BENCH_PNG), height, zlib level.
void BM_DecodeOpenCv(benchmark::State& state) {
  const std::vector<uint8_t> png =
      BenchPng(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)),
               static_cast<int>(state.range(2)));
  if (png.empty()) return state.SkipWithError("FATHOM_BENCH_PNG not set");
  cv::Mat image = cv::imdecode(png, cv::IMREAD_UNCHANGED);
  for (auto _ : state) {
    cv::imdecode(png, cv::IMREAD_UNCHANGED, &image);
    benchmark::DoNotOptimize(image.data);
  }
  state.counters["png_kB"] = png.size() / 1e3;
}
void BM_DecodePngDecoder(benchmark::State& state) {
  const std::vector<uint8_t> png =
      BenchPng(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)),
               static_cast<int>(state.range(2)));
  if (png.empty()) return state.SkipWithError("FATHOM_BENCH_PNG not set");
  PngDecoder decoder;
  cv::Mat image;
  std::string error;
  if (decoder.Decode(png.data(), png.size(), &image, &error) != PngDecoder::Result::kOk) {
    return state.SkipWithError(error.c_str());
  }
  for (auto _ : state) {
    decoder.Decode(png.data(), png.size(), &image, nullptr);
    benchmark::DoNotOptimize(image.data);
  }
  state.counters["png_kB"] = png.size() / 1e3;
}
#define FATHOM_DECODE_ARGS     \
  Args({0, 0, -1})             \
      ->Args({752, 480, -1})   \
      ->Args({752, 480, 0})    \
      ->Args({752, 480, 6})    \
      ->Args({1280, 1024, -1}) \
      ->Args({1280, 1024, 0})  \
      ->Args({1280, 1024, 6})  \
      ->Unit(benchmark::kMillisecond)
BENCHMARK(BM_DecodeOpenCv)->FATHOM_DECODE_ARGS;
BENCHMARK(BM_DecodePngDecoder)->FATHOM_DECODE_ARGS;

}  // namespace
}  // namespace fathom

BENCHMARK_MAIN();
