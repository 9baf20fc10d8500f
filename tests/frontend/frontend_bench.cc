// Benchmarks of the stereo front end (one core): rectification, pyramid, FAST + selection,
// descriptors, stereo matching, the whole front end per pair (without and with rectification),
// and cv::ORB as the baseline.
#include "slam/camera/rectification.h"
#include "slam/feature/orb.h"
#include "slam/feature/stereo_front_end.h"
#include "slam/feature/stereo_matcher.h"

#include <benchmark/benchmark.h>
#include <opencv2/core/utility.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <cstdlib>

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

// aloe: baseline-like geometry; only the disparity range matters here.
StereoGeometry Geometry(int size_index) {
  return StereoGeometry{kSizes[size_index].width * 0.8, 0.25, 0.0};
}

void SetLabel(benchmark::State& state, int size_index) {
  state.SetLabel(std::to_string(kSizes[size_index].width) + "x" +
                 std::to_string(kSizes[size_index].height));
}

// A pinhole-radtan rig with a small rotation between the cameras, so that both images need a
// real remap.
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

void BM_Rectify(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  StereoRectifier rectifier;
  std::string error;
  if (!MakeRectifier(s, &rectifier, &error)) {
    state.SkipWithError(error.c_str());
    return;
  }
  const Pair& p = Images(s);
  cv::Mat out_l, out_r;
  for (auto _ : state) {
    rectifier.Rectify(0, p.left, &out_l);
    rectifier.Rectify(1, p.right, &out_r);
    benchmark::DoNotOptimize(out_l.data);
  }
  SetLabel(state, s);
}

void BM_Pyramid(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  const Pair& p = Images(s);
  ImagePyramid pyramid;
  for (auto _ : state) {
    pyramid.Build(p.left, 8, 1.2f);
    benchmark::DoNotOptimize(pyramid.level(7).data);
  }
  SetLabel(state, s);
}

void BM_FastAndSelection(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  const Pair& p = Images(s);
  ImagePyramid pyramid;
  pyramid.Build(p.left, 8, 1.2f);
  OrbExtractor extractor(Options(s));
  std::vector<Keypoint> keypoints;
  for (auto _ : state) {
    extractor.Detect(pyramid, &keypoints);
    benchmark::DoNotOptimize(keypoints.data());
  }
  state.counters["features"] = static_cast<double>(keypoints.size());
  SetLabel(state, s);
}

void BM_Descriptors(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  const Pair& p = Images(s);
  ImagePyramid pyramid;
  pyramid.Build(p.left, 8, 1.2f);
  OrbExtractor extractor(Options(s));
  std::vector<Keypoint> keypoints;
  std::vector<OrbDescriptor> descriptors;
  extractor.Detect(pyramid, &keypoints);
  for (auto _ : state) {
    extractor.Describe(pyramid, &keypoints, &descriptors);
    benchmark::DoNotOptimize(descriptors.data());
  }
  SetLabel(state, s);
}

void BM_StereoMatching(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  const Pair& p = Images(s);
  StereoFeatures frame;
  OrbExtractor extractor(Options(s));
  extractor.Extract(p.left, &frame.left);
  extractor.Extract(p.right, &frame.right);
  StereoMatcher matcher(Geometry(s));
  for (auto _ : state) {
    matcher.Match(&frame);
    benchmark::DoNotOptimize(frame.right_x.data());
  }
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
  for (auto _ : state) {
    front_end.Process(p.left, p.right, &frame);
    benchmark::DoNotOptimize(frame.right_x.data());
  }
  state.counters["features"] = frame.left.size();
  state.counters["matched"] = frame.num_matched;
  SetLabel(state, s);
  if (parallel) state.SetLabel(std::to_string(kSizes[s].width) + " two threads");
}

// Rectification of both raw images and the whole front end, one core: what the tracking
// thread spends per pair before tracking.
void BM_RectifyAndFrontEndPair(benchmark::State& state) {
  const int s = static_cast<int>(state.range(0));
  StereoRectifier rectifier;
  std::string error;
  if (!MakeRectifier(s, &rectifier, &error)) {
    state.SkipWithError(error.c_str());
    return;
  }
  const Pair& p = Images(s);
  StereoFrontEnd front_end(Options(s), Geometry(s), {}, false);
  StereoFeatures frame;
  cv::Mat rect_l, rect_r;
  for (auto _ : state) {
    rectifier.Rectify(0, p.left, &rect_l);
    rectifier.Rectify(1, p.right, &rect_r);
    front_end.Process(rect_l, rect_r, &frame);
    benchmark::DoNotOptimize(frame.right_x.data());
  }
  state.counters["features"] = frame.left.size();
  SetLabel(state, s);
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
BENCHMARK(BM_RectifyAndFrontEndPair)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CvOrbPair)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace fathom

int main(int argc, char** argv) {
  cv::setNumThreads(0);  // one core: OpenCV's own thread pool off
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
