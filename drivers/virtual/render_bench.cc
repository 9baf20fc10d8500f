// Render time of the virtual rig: one stereo pair at 752×480 and 1280×1024, and the fixtures.
#include "drivers/virtual/euroc_writer.h"
#include "drivers/virtual/renderer.h"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <filesystem>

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

BENCHMARK_CAPTURE(BM_RenderStereoPair, tunnel_752x480, std::string("tunnel"), 752, 480,
                  PixelFormat::kMono8)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_RenderStereoPair, tunnel_1280x1024, std::string("tunnel"), 1280, 1024,
                  PixelFormat::kMono8)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_RenderStereoPair, tunnel_1280x1024_bayer, std::string("tunnel"), 1280, 1024,
                  PixelFormat::kBayerRG8)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_RenderStereoPair, facade_1280x1024, std::string("facade"), 1280, 1024,
                  PixelFormat::kMono8)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_RenderStereoPair, seabed_1280x1024, std::string("seabed"), 1280, 1024,
                  PixelFormat::kMono8)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// The test fixtures (tests/fixtures/CMakeLists.txt): the same sizes and frame counts.
void BM_RenderFixture(benchmark::State& state, const std::string& name, int frames) {
  const std::string dir = std::filesystem::temp_directory_path() / ("fathom_bench_" + name);
  for (auto _ : state) {
    RenderDatasetOptions options;
    options.out_dir = dir;
    options.frames = frames;
    options.width = 752;
    options.height = 480;
    std::string error;
    if (!RenderEurocDataset(name, options, &error)) state.SkipWithError(error.c_str());
  }
  std::filesystem::remove_all(dir);
}
BENCHMARK_CAPTURE(BM_RenderFixture, tunnel_60, std::string("tunnel"), 60)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);
BENCHMARK_CAPTURE(BM_RenderFixture, seabed_60, std::string("seabed"), 60)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);

}  // namespace
}  // namespace fathom

BENCHMARK_MAIN();
