// Benchmarks of the free-running pairing path: TimestampPairer alone, and a whole
// FreeRunningAssembler pair at 1280×1024 (copy into the pool; YUYV → BGR for UVC cameras).
#include "drivers/camera/pairing/free_running_assembler.h"
#include "drivers/camera/pairing/timestamp_pairer.h"

#include <benchmark/benchmark.h>

#include <vector>

namespace fathom {
namespace {

void BM_TimestampPairerPair(benchmark::State& state) {
  TimestampPairer pairer(16'000'000);
  int64_t t = 0;
  uint32_t id = 0;
  for (auto _ : state) {
    t += 33'333'333;
    benchmark::DoNotOptimize(pairer.Push({StereoSide::kLeft, t, id}));
    benchmark::DoNotOptimize(pairer.Push({StereoSide::kRight, t + 200'000, id}));
    id = (id + 1) % 8;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_TimestampPairerPair);

void BM_AssemblerPair(benchmark::State& state) {
  const bool yuyv = state.range(0) != 0;
  constexpr int kW = 1280, kH = 1024;
  FreeRunningAssembler::Options o;
  o.width = kW;
  o.height = kH;
  o.format = yuyv ? PixelFormat::kBgr8 : PixelFormat::kMono8;
  o.layout = yuyv ? SourceLayout::kYuyvToBgr : SourceLayout::kCopy;
  o.tolerance_ns = 16'000'000;
  CaptureStats stats;
  FreeRunningAssembler assembler(o, &stats);
  const int src_stride = yuyv ? kW * 2 : kW;
  std::vector<uint8_t> left(static_cast<size_t>(src_stride) * kH, 90);
  std::vector<uint8_t> right(static_cast<size_t>(src_stride) * kH, 140);
  FreeRunningAssembler::Released released;
  StereoFrame frame;
  int64_t t = 0;
  for (auto _ : state) {
    t += 33'333'333;
    CameraBufferView l{StereoSide::kLeft, 0, t, left.data(), src_stride, 5000, 0, true};
    CameraBufferView r{StereoSide::kRight, 0, t + 100'000, right.data(), src_stride, 5000, 0, true};
    assembler.OnBuffer(l, t, &released);
    assembler.OnBuffer(r, t, &released);
    benchmark::DoNotOptimize(assembler.NextPair(std::chrono::milliseconds(0), &frame));
    frame = StereoFrame();
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["pairs"] = static_cast<double>(stats.Snapshot().pairs);
}
BENCHMARK(BM_AssemblerPair)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace fathom

BENCHMARK_MAIN();
