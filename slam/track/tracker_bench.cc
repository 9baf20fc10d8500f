// Tracking cost per frame against map size: synthetic corridor features, the same frames tracked
// after a short and a long walk (the local map bounds the work, so the times should match).
#include "slam/track/stereo_slam.h"

#include <benchmark/benchmark.h>

#include <random>

namespace fathom {
namespace {

StereoIntrinsics Camera() {
  StereoIntrinsics c;
  c.fx = c.fy = 460.0;
  c.cx = 376.0;
  c.cy = 240.0;
  c.baseline_m = 0.25;
  c.width = 752;
  c.height = 480;
  return c;
}

struct Corridor {
  std::vector<Eigen::Vector3d> points;
  std::vector<OrbDescriptor> descriptors;
};

// Walls of a 4 × 3 m corridor along +z, `length_m` long, 250 textured points per metre.
Corridor MakeCorridor(double length_m) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::uniform_int_distribution<int> byte(0, 255);
  Corridor c;
  const int n = static_cast<int>(250 * length_m);
  for (int i = 0; i < n; ++i) {
    const double z = u(rng) * length_m - 2.0;
    const double s = u(rng);
    Eigen::Vector3d p;
    switch (i % 4) {
      case 0:
        p = {-2.0, 3.0 * s - 1.5, z};
        break;
      case 1:
        p = {2.0, 3.0 * s - 1.5, z};
        break;
      case 2:
        p = {4.0 * s - 2.0, -1.5, z};
        break;
      default:
        p = {4.0 * s - 2.0, 1.5, z};
        break;
    }
    c.points.push_back(p);
    OrbDescriptor d;
    for (auto& b : d) b = static_cast<uint8_t>(byte(rng));
    c.descriptors.push_back(d);
  }
  return c;
}

Rigid3d WalkPose(int k) {  // world_from_cam, 2 cm per frame down the corridor
  const double z = 0.02 * k;
  return Rigid3d(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * std::sin(0.5 * z), Eigen::Vector3d::UnitY())),
      Eigen::Vector3d(0.3 * std::sin(0.3 * z), 0.0, z));
}

void Render(const Corridor& c, const StereoIntrinsics& camera, const Rigid3d& world_from_cam,
            std::mt19937* rng, StereoFeatures* f) {
  std::normal_distribution<float> noise(0.0f, 0.3f);
  f->left.keypoints.clear();
  f->left.descriptors.clear();
  f->right_x.clear();
  f->depth.clear();
  f->right_index.clear();
  const Rigid3d cam_from_world = world_from_cam.Inverse();
  for (size_t i = 0; i < c.points.size(); ++i) {
    const Eigen::Vector3d p = cam_from_world * c.points[i];
    Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
    if (p.z() > 12.0 || !camera.Project(p, &uvr, 0.3) || !camera.InImage(uvr.x(), uvr.y(), 5.0)) {
      continue;
    }
    Keypoint k;
    k.x = static_cast<float>(uvr.x()) + noise(*rng);
    k.y = static_cast<float>(uvr.y()) + noise(*rng);
    f->left.keypoints.push_back(k);
    f->left.descriptors.push_back(c.descriptors[i]);
    f->right_x.push_back(static_cast<float>(uvr.z()) + noise(*rng));
    f->depth.push_back(static_cast<float>(camera.Bf() / (k.x - f->right_x.back())));
    f->right_index.push_back(0);
  }
}

// Walks `state.range(0)` frames (building the map), then times Track on the next frames.
void BM_TrackFrame(benchmark::State& state) {
  const int warmup = static_cast<int>(state.range(0));
  const StereoIntrinsics camera = Camera();
  const Corridor corridor = MakeCorridor(0.02 * (warmup + 400) + 15.0);
  StereoSlamOptions options;
  options.threaded_mapping = false;
  StereoSlam slam(camera, 0.0, options);
  slam.SetInitialPose(WalkPose(0).Inverse());
  std::mt19937 rng(5);
  StereoFeatures f;
  for (int k = 0; k < warmup; ++k) {
    Render(corridor, camera, WalkPose(k), &rng, &f);
    slam.Process(f, k);
  }
  int k = warmup;
  int64_t lost = 0;
  for (auto _ : state) {
    state.PauseTiming();
    Render(corridor, camera, WalkPose(k), &rng, &f);
    state.ResumeTiming();
    const FrameReport r =
        slam.tracker().state() == TrackingState::kLost ? FrameReport() : slam.tracker().Track(f, k);
    benchmark::DoNotOptimize(r);
    state.PauseTiming();
    lost += !r.Trusted();
    slam.mapper().ProcessPending();
    state.ResumeTiming();
    ++k;
  }
  std::lock_guard lock(slam.map().mutex());
  state.counters["map_keyframes"] = static_cast<double>(slam.map().NumKeyframes());
  state.counters["map_points"] = static_cast<double>(slam.map().NumPoints());
  state.counters["untrusted_frames"] = static_cast<double>(lost);
}
BENCHMARK(BM_TrackFrame)->Arg(50)->Arg(1500)->Iterations(300)->Unit(benchmark::kMillisecond);

// Memory on revisits: laps of a circle in a walled room; the map after the first lap and after
// the last should be about the same size (revisits re-use the map).
void BM_LoopMapGrowth(benchmark::State& state) {
  const int laps = static_cast<int>(state.range(0));
  const StereoIntrinsics camera = Camera();
  std::mt19937 world_rng(6);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> byte(0, 255);
  Corridor room;  // walls of a 12 × 4 × 12 m room
  for (int i = 0; i < 8000; ++i) {
    Eigen::Vector3d p(6.0 * u(world_rng), 2.0 * u(world_rng), 6.0 * u(world_rng));
    (i % 2 == 0 ? p.x() : p.z()) = (i % 4 < 2 ? 6.0 : -6.0);
    room.points.push_back(p);
    OrbDescriptor d;
    for (auto& b : d) b = static_cast<uint8_t>(byte(world_rng));
    room.descriptors.push_back(d);
  }
  const int per_lap = 471;  // 2 cm steps round a 1.5 m radius
  auto pose = [&](int k) {
    const double a = 2.0 * M_PI * k / per_lap;
    return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(-a, Eigen::Vector3d::UnitY())),
                   Eigen::Vector3d(1.5 * std::sin(a), 0.0, 1.5 * std::cos(a)));
  };
  for (auto _ : state) {
    StereoSlamOptions options;
    options.threaded_mapping = false;
    StereoSlam slam(camera, 0.0, options);
    slam.SetInitialPose(pose(0).Inverse());
    std::mt19937 rng(7);
    StereoFeatures f;
    int64_t untrusted = 0;
    for (int k = 0; k < laps * per_lap; ++k) {
      Render(room, camera, pose(k), &rng, &f);
      untrusted += !slam.Process(f, k).Trusted();
      if (k + 1 == per_lap) {
        std::lock_guard lock(slam.map().mutex());
        state.counters["points_lap1"] = static_cast<double>(slam.map().NumPoints());
        state.counters["keyframes_lap1"] = static_cast<double>(slam.map().NumKeyframes());
      }
    }
    std::lock_guard lock(slam.map().mutex());
    state.counters["points_last"] = static_cast<double>(slam.map().NumPoints());
    state.counters["keyframes_last"] = static_cast<double>(slam.map().NumKeyframes());
    state.counters["untrusted_frames"] = static_cast<double>(untrusted);
  }
}
BENCHMARK(BM_LoopMapGrowth)->Arg(5)->Iterations(1)->Unit(benchmark::kSecond);

}  // namespace
}  // namespace fathom

BENCHMARK_MAIN();
