// Capture benchmark: sustained pair rate from two loopback GigE fake cameras at 1280x1024
// BayerRG8, trigger dispatch skew p50/p99 and CPU per pair on the capture thread.
#include "drivers/camera/aravis/aravis_source.h"
#include "drivers/camera/aravis/fake_gige_rig.h"
#include "drivers/camera/stereo_source.h"

#include <benchmark/benchmark.h>

#include <chrono>
#include <memory>
#include <string>

namespace fathom {
namespace {

// range(0): trigger rate in Hz (0 = as fast as the pairs come back, one trigger at a time).
void BM_AravisCapture1280x1024(benchmark::State& state) {
  FakeGigeRig rig;
  std::string why;
  if (!rig.Start(&why)) {
    state.SkipWithError(why.c_str());
    return;
  }
  auto source = NewAravisStereoSource();
  StereoSourceOptions options;
  options.left_id = rig.serial(0);
  options.right_id = rig.serial(1);
  options.pixel_format = PixelFormat::kBayerRG8;
  options.width = 1280;
  options.height = 1024;
  options.rate_hz = static_cast<double>(state.range(0));
  options.exposure_us = 2000.0;
  options.timeout_ms = 2000;
  CaptureStatus status = source->Open(options);
  if (!status.ok() || !(status = source->Start()).ok()) {
    state.SkipWithError(status.message.c_str());
    return;
  }
  StereoFrame frame;
  for (int i = 0; i < 5; ++i) source->NextPair(std::chrono::milliseconds(2000), &frame);
  const CaptureCounters before = source->Counters();
  int64_t pairs = 0;
  for (auto _ : state) {
    status = source->NextPair(std::chrono::milliseconds(2000), &frame);
    if (status.ok()) ++pairs;
    benchmark::DoNotOptimize(frame.left.data());
  }
  const CaptureCounters after = source->Counters();
  source->Stop();
  const double triggers = static_cast<double>(after.triggers - before.triggers);
  state.counters["pairs_per_s"] =
      benchmark::Counter(static_cast<double>(pairs), benchmark::Counter::kIsRate);
  state.counters["skew_p50_us"] = after.skew_p50_us;
  state.counters["skew_p99_us"] = after.skew_p99_us;
  state.counters["capture_cpu_us_per_pair"] =
      pairs > 0 ? (after.capture_cpu_s - before.capture_cpu_s) * 1e6 / pairs : 0.0;
  state.counters["dropped_ratio"] =
      triggers > 0 ? (after.dropped - before.dropped) / triggers : 0.0;
}
BENCHMARK(BM_AravisCapture1280x1024)
    ->Arg(0)
    ->Arg(30)
    ->Iterations(200)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace fathom

BENCHMARK_MAIN();
