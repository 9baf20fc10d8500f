// Benchmarks of the stereo front end (one core): rectification, pyramid, FAST + selection,
// descriptors, stereo matching, the whole front end per pair (without and with rectification),
// and cv::ORB as the baseline; every figure per stereo pair, and a table of them at the end.
// Run pinned to one core with repetitions: taskset -c 1 frontend_bench --benchmark_repetitions=5
#include "slam/camera/rectification.h"
#include "slam/feature/orb.h"
#include "slam/feature/stereo_front_end.h"
#include "slam/feature/stereo_matcher.h"

#include <benchmark/benchmark.h>
#include <opencv2/core/utility.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sys/resource.h>

#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace fathom {
namespace {

// Sizes benchmarked: index 0 = 1280×1024 (the reference cameras), 1 = 752×480 (EuRoC).
const cv::Size kSizes[2] = {{1280, 1024}, {752, 480}};
const int kFeatures[2] = {1500, 1000};

struct Pair {
  cv::Mat left, right;
};

// The Middlebury aloe pair (already rectified), resized.
const Pair& Images(int size_index) {
  static Pair pairs[2];
  Pair& p = pairs[size_index];
  if (p.left.empty()) {
    const char* dir = "/usr/share/doc/opencv-doc/examples/data/";
    cv::Mat l = cv::imread(std::string(dir) + "aloeL.jpg", cv::IMREAD_GRAYSCALE);
    cv::Mat r = cv::imread(std::string(dir) + "aloeR.jpg", cv::IMREAD_GRAYSCALE);
    if (l.empty() || r.empty()) {
      std::fprintf(stderr, "frontend_bench: cannot read %saloeL.jpg / aloeR.jpg (opencv-doc)\n",
                   dir);
      std::exit(1);
    }
    cv::resize(l, p.left, kSizes[size_index], 0, 0, cv::INTER_AREA);
    cv::resize(r, p.right, kSizes[size_index], 0, 0, cv::INTER_AREA);
  }
  return p;
}

OrbOptions Options(int size_index) {
  OrbOptions options;
  options.num_features = kFeatures[size_index];
  return options;
}

// The right image's extractor as StereoFrontEnd builds it (no sub-pixel refinement).
OrbOptions RightOptions(int size_index) {
  OrbOptions options = Options(size_index);
  options.subpixel = false;
  return options;
}

// aloe: baseline-like geometry; only the disparity range matters here.
StereoGeometry Geometry(int size_index) {
  return StereoGeometry{kSizes[size_index].width * 0.8, 0.25, 0.0};
}

// Minor page faults of the process so far: a loop that touches fresh memory every iteration
// (a buffer allocated per call, returned to the kernel and faulted in again) shows here. The
// benchmarks that count them run one pair before, so that first-call allocations do not.
long MinorFaults() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_minflt;
}

void SetFaultsCounter(benchmark::State& state, long faults_before) {
  state.counters["faults"] = benchmark::Counter(static_cast<double>(MinorFaults() - faults_before),
                                                benchmark::Counter::kAvgIterations);
}

void SetLabel(benchmark::State& state, int size_index) {
  state.SetLabel(std::to_string(kSizes[size_index].width) + "x" +
                 std::to_string(kSizes[size_index].height));
}

// A pinhole-radtan rig with strong barrel distortion and a small rotation between the
// cameras, so that both images need a real remap.
bool MakeRectifier(int size_index, StereoRectifier* rectifier, std::string* error) {
  RigCalibration rig;
  const cv::Size size = kSizes[size_index];
  const double f = size.width * 0.8;
  for (CameraModel& c : rig.cameras) {
    c = CameraModel::Pinhole(size.width, size.height, f, f, size.width / 2.0, size.height / 2.0);
    c.distortion = {-0.28, 0.07, 0.0002, -0.0001, 0.0};
  }
  rig.cam1_from_cam0 =
      Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitY())),
              Eigen::Vector3d(-0.25, 0.002, 0.001));
  return StereoRectifier::Create(rig, {}, rectifier, error);
}

// The raw pair such a rig would have taken of the aloe scene: each raw pixel samples the aloe
// image at the pixel's rectified position, so that rectifying it gives back (a slightly
// smoothed) aloe, with its real disparities — the whole front end then sees the same content,
// and finds as many matches, as the stages and cv::ORB do on aloe itself.
const Pair& RawImages(int size_index, const StereoRectifier& rectifier) {
  static Pair pairs[2];
  Pair& raw = pairs[size_index];
  if (raw.left.empty()) {
    const Pair& rectified = Images(size_index);
    for (int i = 0; i < 2; ++i) {
      const cv::Size size = kSizes[size_index];
      cv::Mat map_x(size, CV_32FC1), map_y(size, CV_32FC1);
      for (int v = 0; v < size.height; ++v) {
        for (int u = 0; u < size.width; ++u) {
          Eigen::Vector2d r(-100.0, -100.0);
          rectifier.RectifyPoint(i, Eigen::Vector2d(u, v), &r);
          map_x.at<float>(v, u) = static_cast<float>(r.x());
          map_y.at<float>(v, u) = static_cast<float>(r.y());
        }
      }
      cv::remap(i == 0 ? rectified.left : rectified.right, i == 0 ? raw.left : raw.right, map_x,
                map_y, cv::INTER_LINEAR, cv::BORDER_REFLECT);
    }
  }
  return raw;
}

// The benchmarks on raw images: the rectifier and the raw pair of size index s.
struct RawSetup {
  StereoRectifier rectifier;
  const Pair* raw = nullptr;
};

bool MakeRawSetup(benchmark::State& state, int s, RawSetup* setup) {
  std::string error;
  if (!MakeRectifier(s, &setup->rectifier, &error)) {
    state.SkipWithError(error.c_str());
    return false;
  }
  setup->raw = &RawImages(s, setup->rectifier);
  return true;
}

void BM_Rectify(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  RawSetup r;
  if (!MakeRawSetup(state, s, &r)) return;
  cv::Mat out_l, out_r;
  for (auto _ : state) {
    r.rectifier.Rectify(0, r.raw->left, &out_l);
    r.rectifier.Rectify(1, r.raw->right, &out_r);
    benchmark::DoNotOptimize(out_l.data);
  }
  SetLabel(state, s);
}

// The stages below run on both images of the pair, so that the table adds up to the whole.
void BM_Pyramid(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  const Pair& p = Images(s);
  ImagePyramid pyramid[2];
  for (auto _ : state) {
    pyramid[0].Build(p.left, 8, 1.2f);
    pyramid[1].Build(p.right, 8, 1.2f);
    benchmark::DoNotOptimize(pyramid[1].level(7).data);
  }
  SetLabel(state, s);
}

void BM_FastAndSelection(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  const Pair& p = Images(s);
  ImagePyramid pyramid[2];
  pyramid[0].Build(p.left, 8, 1.2f);
  pyramid[1].Build(p.right, 8, 1.2f);
  OrbExtractor extractor(Options(s)), right_extractor(RightOptions(s));
  std::vector<Keypoint> keypoints[2];
  for (auto _ : state) {
    extractor.Detect(pyramid[0], &keypoints[0]);
    right_extractor.Detect(pyramid[1], &keypoints[1]);
    benchmark::DoNotOptimize(keypoints[1].data());
  }
  state.counters["features"] = static_cast<double>(keypoints[0].size());
  SetLabel(state, s);
}

void BM_Descriptors(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  const Pair& p = Images(s);
  ImagePyramid pyramid[2];
  pyramid[0].Build(p.left, 8, 1.2f);
  pyramid[1].Build(p.right, 8, 1.2f);
  OrbExtractor extractor(Options(s));
  std::vector<Keypoint> keypoints[2];
  std::vector<OrbDescriptor> descriptors[2];
  extractor.Detect(pyramid[0], &keypoints[0]);
  extractor.Detect(pyramid[1], &keypoints[1]);
  for (auto _ : state) {
    extractor.Describe(pyramid[0], &keypoints[0], &descriptors[0]);
    extractor.Describe(pyramid[1], &keypoints[1], &descriptors[1]);
    benchmark::DoNotOptimize(descriptors[1].data());
  }
  SetLabel(state, s);
}

void BM_StereoMatching(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  const Pair& p = Images(s);
  StereoFeatures frame;
  OrbExtractor extractor(Options(s)), right_extractor(RightOptions(s));
  extractor.Extract(p.left, &frame.left);
  right_extractor.Extract(p.right, &frame.right);
  StereoMatcher matcher(Geometry(s));
  for (auto _ : state) {
    matcher.Match(&frame);
    benchmark::DoNotOptimize(frame.right_x.data());
  }
  state.counters["matched"] = frame.num_matched;
  SetLabel(state, s);
}

// Times `process` (one pair through `front_end` into `frame`), after one untimed pair so that
// first-call allocations do not count, with its page faults per pair and the frame's counts.
template <typename Process>
void TimeFrontEnd(benchmark::State& state, int s, const Process& process,
                  const StereoFeatures& frame) {
  process();
  const long faults = MinorFaults();
  for (auto _ : state) {
    process();
    benchmark::DoNotOptimize(frame.right_x.data());
  }
  SetFaultsCounter(state, faults);
  state.counters["features"] = frame.left.size();
  state.counters["matched"] = frame.num_matched;
  SetLabel(state, s);
}

// The whole front end per pair on one core: ORB on both images (serially) and matching.
void BM_FrontEndPair(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  const bool parallel = state.range(1) != 0;
  const Pair& p = Images(s);
  StereoFrontEnd front_end(Options(s), Geometry(s), {}, parallel);
  StereoFeatures frame;
  TimeFrontEnd(
      state, s, [&] { front_end.Process(p.left, p.right, &frame); }, frame);
  if (parallel) state.SetLabel(std::to_string(kSizes[s].width) + " two threads");
}

// Rectification of both raw images and the whole front end, one core, in two steps: both
// images rectified into images of their own, which the front end copies into its pyramids
// (TrackingPipeline::Process rectifies straight into the pyramids: the next benchmark).
void BM_RectifyAndFrontEndPair(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  RawSetup r;
  if (!MakeRawSetup(state, s, &r)) return;
  StereoFrontEnd front_end(Options(s), Geometry(s), {}, false);
  StereoFeatures frame;
  cv::Mat rect_l, rect_r;
  TimeFrontEnd(
      state, s,
      [&] {
        r.rectifier.Rectify(0, r.raw->left, &rect_l);
        r.rectifier.Rectify(1, r.raw->right, &rect_r);
        front_end.Process(rect_l, rect_r, &frame);
      },
      frame);
}

// The same with each raw image rectified straight into its pyramid's level 0
// (StereoFrontEnd::Process with an ImageWriter), which saves copying it there.
void BM_RectifyIntoFrontEndPair(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  RawSetup r;
  if (!MakeRawSetup(state, s, &r)) return;
  StereoFrontEnd front_end(Options(s), Geometry(s), {}, false);
  StereoFeatures frame;
  const StereoFrontEnd::ImageWriter rectify = [&](int camera, cv::Mat* image) {
    r.rectifier.Rectify(camera, camera == 0 ? r.raw->left : r.raw->right, image);
  };
  TimeFrontEnd(
      state, s, [&] { front_end.Process(kSizes[s], rectify, &frame); }, frame);
}

// The front end alone on the rectified raw pair (rectified once): with BM_RectifyAndFrontEndPair
// and BM_Rectify, it tells what the whole front end's content costs (the remapped pair is not
// aloe bit for bit) from what running the stages back to back costs.
void BM_FrontEndOnRectifiedPair(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  RawSetup r;
  if (!MakeRawSetup(state, s, &r)) return;
  cv::Mat rect_l, rect_r;
  r.rectifier.Rectify(0, r.raw->left, &rect_l);
  r.rectifier.Rectify(1, r.raw->right, &rect_r);
  StereoFrontEnd front_end(Options(s), Geometry(s), {}, false);
  StereoFeatures frame;
  TimeFrontEnd(
      state, s, [&] { front_end.Process(rect_l, rect_r, &frame); }, frame);
}

// Baseline: OpenCV's ORB at the same feature count on both images of the pair.
void BM_CvOrbPair(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  const Pair& p = Images(s);
  cv::Ptr<cv::ORB> orb = cv::ORB::create(kFeatures[s]);
  std::vector<cv::KeyPoint> kl, kr;
  cv::Mat dl, dr;
  for (auto _ : state) {
    orb->detectAndCompute(p.left, cv::noArray(), kl, dl);
    orb->detectAndCompute(p.right, cv::noArray(), kr, dr);
    benchmark::DoNotOptimize(dl.data);
  }
  state.counters["features"] = static_cast<double>(kl.size());
  SetLabel(state, s);
}

BENCHMARK(BM_Rectify)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Pyramid)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FastAndSelection)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Descriptors)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StereoMatching)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FrontEndPair)
    ->Args({0, 0})
    ->Args({1, 0})
    ->Args({0, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_FrontEndOnRectifiedPair)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RectifyAndFrontEndPair)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RectifyIntoFrontEndPair)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CvOrbPair)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// The console output, then the per-stage table of the same run (medians when run with
// --benchmark_repetitions, else the single measurement): CPU ms per stereo pair, the
// two-thread row in wall time, and the speed-up over cv::ORB.
class TableReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& run : runs) {
      if (run.error_occurred) continue;
      const bool aggregate = run.run_type == Run::RT_Aggregate;
      if (aggregate && run.aggregate_name != "median") continue;
      if (!aggregate && run.repetitions > 1) continue;
      std::string name = run.run_name.function_name + "/" + run.run_name.args;
      times_[name] = {run.GetAdjustedCPUTime(), run.GetAdjustedRealTime()};
    }
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    struct Row {
      const char* label;
      const char* benchmark;  // "%d" stands for the size index
      bool wall;
    };
    const Row rows[] = {
        {"rectification (both images)", "BM_Rectify/%d", false},
        {"pyramid (both)", "BM_Pyramid/%d", false},
        {"FAST + selection (both)", "BM_FastAndSelection/%d", false},
        {"descriptors (both)", "BM_Descriptors/%d", false},
        {"stereo matching", "BM_StereoMatching/%d", false},
        {"front end without rectification", "BM_FrontEndPair/%d/0", false},
        {"whole front end (rectification + all)", "BM_RectifyAndFrontEndPair/%d", false},
        {"whole, rectified into the pyramids", "BM_RectifyIntoFrontEndPair/%d", false},
        {"cv::ORB on both images", "BM_CvOrbPair/%d", false},
        {"front end w/o rect., two threads (wall)", "BM_FrontEndPair/%d/1", true},
    };
    std::printf("\nper stereo pair, ms (%s)%*s1280x1024   752x480\n", "median CPU time, one core",
                4, "");
    auto lookup = [&](const char* pattern, int size, bool wall) {
      char name[96];
      std::snprintf(name, sizeof(name), pattern, size);
      const auto it = times_.find(name);
      if (it == times_.end()) return -1.0;
      return wall ? it->second.second : it->second.first;
    };
    for (const Row& row : rows) {
      std::printf("  %-42s", row.label);
      for (int size = 0; size < 2; ++size) {
        const double t = lookup(row.benchmark, size, row.wall);
        if (t < 0.0) {
          std::printf("%10s", "-");
        } else {
          std::printf("%10.2f", t);
        }
      }
      std::printf("\n");
    }
    const char* ratios[2][2] = {
        {"cv::ORB / front end without rectification", "BM_FrontEndPair/%d/0"},
        {"cv::ORB / whole front end", "BM_RectifyAndFrontEndPair/%d"}};
    for (const auto& ratio : ratios) {
      std::printf("  %-42s", ratio[0]);
      for (int size = 0; size < 2; ++size) {
        const double ours = lookup(ratio[1], size, false);
        const double orb = lookup("BM_CvOrbPair/%d", size, false);
        if (ours > 0.0 && orb > 0.0) {
          std::printf("%9.2fx", orb / ours);
        } else {
          std::printf("%10s", "-");
        }
      }
      std::printf("\n");
    }
  }

 private:
  std::map<std::string, std::pair<double, double>> times_;  // name → (cpu, real) per iteration
};

}  // namespace
}  // namespace fathom

int main(int argc, char** argv) {
  cv::setNumThreads(0);  // one core: OpenCV's own thread pool off
  benchmark::Initialize(&argc, argv);
  fathom::TableReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  return 0;
}
