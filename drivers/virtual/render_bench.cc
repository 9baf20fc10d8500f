// Render time of the virtual rig: one stereo pair of every built-in scene at 752×480 and
// 1280×1024 (Mono8, BayerRG8), and the rendered test fixtures.
#include "drivers/virtual/euroc_writer.h"
#include "drivers/virtual/renderer.h"
#include "drivers/virtual/scene.h"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <filesystem>
#include <string>
#include <utility>

namespace fathom {
namespace {

std::shared_ptr<const Scene> LoadOrSkip(const std::string& name, benchmark::State& state) {
  auto scene = std::make_shared<Scene>();
  std::string error;
  if (!BuiltinScene(name, scene.get(), &error)) {
    state.SkipWithError(error.c_str());
    return nullptr;
  }
  return scene;
}

// A stereo pair (both cameras, one after the other on this thread) along the scene's path.
void BM_RenderStereoPair(benchmark::State& state, const std::string& name, int width, int height,
                         PixelFormat format) {
  auto scene = LoadOrSkip(name, state);
  if (scene == nullptr) return;
  RigRenderer renderer(scene, SensorModel(), width, height);
  ExposureSettings settings;
  settings.exposure_us = scene->rig.exposure_us;
  settings.format = format;
  std::vector<uint8_t> out(static_cast<size_t>(width) * height);
  int frame = 0;
  double subframes = 0.0;
  for (auto _ : state) {
    const double t = 2.0 + 0.05 * (frame++ % 100);
    subframes += RigRenderer::SubframesForBlur(renderer.BlurPixels(0, t, settings.exposure_us));
    renderer.Render(0, t, settings, 1, out.data(), width);
    renderer.Render(1, t, settings, 2, out.data(), width);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["pairs_per_s"] =
      benchmark::Counter(state.iterations(), benchmark::Counter::kIsRate);
  state.counters["subframes"] = subframes / std::max<double>(1.0, state.iterations());
}

// Every built-in scene at 752×480 and 1280×1024, Mono8 and BayerRG8, with the default sensor
// (noise, vignetting, motion blur) and the scene's own exposure.
const bool kRegistered = [] {
  for (const std::string& name : BuiltinSceneNames()) {
    for (const auto& [width, height] : {std::pair{752, 480}, std::pair{1280, 1024}}) {
      for (PixelFormat format : {PixelFormat::kMono8, PixelFormat::kBayerRG8}) {
        const std::string label = "BM_RenderStereoPair/" + name + "_" + std::to_string(width) +
                                  "x" + std::to_string(height) +
                                  (format == PixelFormat::kMono8 ? "_mono8" : "_bayer");
        benchmark::RegisterBenchmark(label.c_str(),
                                     [=](benchmark::State& state) {
                                       BM_RenderStereoPair(state, name, width, height, format);
                                     })
            ->Unit(benchmark::kMillisecond)
            ->UseRealTime();
      }
    }
  }
  return true;
}();

// The rendered test fixtures (tests/slam/CMakeLists.txt: `fathom render tunnel --frames 150
// --width 752 --height 480`; tests/fixtures/rendered_datasets.cmake for others): whole
// datasets, PNG writing included.
void BM_RenderFixture(benchmark::State& state, const std::string& name, int frames, int width,
                      int height) {
  const std::string dir = std::filesystem::temp_directory_path() / ("fathom_bench_" + name);
  for (auto _ : state) {
    RenderDatasetOptions options;
    options.out_dir = dir;
    options.frames = frames;
    options.width = width;
    options.height = height;
    std::string error;
    if (!RenderEurocDataset(name, options, &error)) state.SkipWithError(error.c_str());
  }
  std::filesystem::remove_all(dir);
}
BENCHMARK_CAPTURE(BM_RenderFixture, slam_tunnel_752x480_150, std::string("tunnel"), 150, 752, 480)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);

}  // namespace
}  // namespace fathom

BENCHMARK_MAIN();
