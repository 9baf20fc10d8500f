#include "drivers/virtual/water.h"

#include "drivers/virtual/camera_path.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <random>

namespace fathom {
namespace {

constexpr double kPi = 3.14159265358979;
constexpr float kSnowCellM = 0.15f;
constexpr float kSnowNearM = 0.15f;
constexpr float kSnowFarM = 2.5f;

inline uint32_t Hash3(int32_t x, int32_t y, int32_t z, uint32_t seed) {
  uint32_t h = seed * 0x9e3779b9u;
  for (uint32_t v :
       {static_cast<uint32_t>(x), static_cast<uint32_t>(y), static_cast<uint32_t>(z)}) {
    h ^= v + 0x7feb352du + (h << 6) + (h >> 2);
    h ^= h >> 16;
    h *= 0x846ca68bu;
    h ^= h >> 15;
  }
  return h;
}

inline float Unit(uint32_t h) { return static_cast<float>(h & 0xffffffu) * (1.0f / 16777216.0f); }

}  // namespace

Rigid3d WorldFromMover(const SceneMover& mover, double t_s) {
  const double dt = t_s - mover.time_s;
  const Eigen::Vector3d p = mover.position_m + mover.velocity_mps * dt;
  const double heading = std::atan2(mover.velocity_mps.y(), mover.velocity_mps.x());
  const double yaw = heading + mover.sway_rad * std::sin(2.0 * kPi * mover.sway_hz * t_s);
  return Rigid3d(Eigen::Matrix3d(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())), p);
}

void AddFish(const SceneWater& water, int texture, Scene* scene) {
  CameraPath path;
  std::string error;
  if (water.fish <= 0 || !path.Build(scene->path, &error)) return;
  std::mt19937 rng(water.seed * 7919u + 3u);
  std::uniform_real_distribution<double> heading(0.0, 2.0 * kPi), phase(0.0, 1.0);
  for (int i = 0; i < water.fish; ++i) {
    const bool large = i % 3 == 1;
    const double length = large ? water.fish_large_m : water.fish_length_m;
    const double depth = large ? 1.0 : water.fish_depth_m;
    SceneMover mover;
    mover.time_s = water.fish_every_s * (i + 0.5);
    const Rigid3d rig = path.WorldFromRig(mover.time_s);
    // The point `depth` ahead along the rig's viewing direction.
    const Eigen::Vector3d ahead = rig.rotation() * Eigen::Vector3d::UnitZ();
    mover.position_m = rig.translation() + depth * ahead;
    const double h = heading(rng);
    const double speed = water.fish_speed_mps * (large ? 0.6 : 1.0);
    mover.velocity_mps = speed * Eigen::Vector3d(std::cos(h), std::sin(h), 0.0);
    mover.sway_hz = 0.8 + 0.6 * phase(rng);
    const int index = static_cast<int>(scene->movers.size());
    scene->movers.push_back(mover);
    ScenePiece skin;
    skin.texture = texture;
    skin.texel_m = length / 700.0;  // the texture's width about twice along the body
    skin.tint = large ? Eigen::Vector3f(0.8f, 0.85f, 0.9f) : Eigen::Vector3f(1.1f, 1.05f, 0.9f);
    skin.mover = index;
    const Eigen::Vector3d size(length, 0.35 * length, 0.25 * length);
    AddBox(Eigen::Vector3d(0, 0, -0.5 * size.z()), size, 0.0, skin, &scene->pieces);
    // A tail: a triangle behind the body, in its vertical mid-plane.
    ScenePiece tail = skin;
    tail.shape = ScenePiece::Shape::kTriangle;
    tail.origin = Eigen::Vector3d(-0.5 * length, 0, 0);
    tail.edge_u = Eigen::Vector3d(-0.3 * length, 0.15 * length, 0.1 * length);
    tail.edge_v = Eigen::Vector3d(-0.3 * length, -0.15 * length, -0.1 * length);
    scene->pieces.push_back(tail);
  }
}

CausticsField::CausticsField(const SceneWater& water)
    : inv_scale_(static_cast<float>(2.0 * kPi) / std::max(water.caustics_scale_m, 1e-3f)),
      omega_(static_cast<float>(2.0 * kPi) * water.caustics_speed_hz) {
  if (water.caustics <= 0.0f) return;
  // The net's mean over a patch of many cells and a few instants (so Gain's mean is 1).
  double sum = 0.0;
  int n = 0;
  const float step = 0.037f * water.caustics_scale_m;
  for (int t = 0; t < 4; ++t) {
    for (int j = 0; j < 96; ++j) {
      for (int i = 0; i < 96; ++i) {
        sum += Net(i * step, j * step, 1.7f * t);
        ++n;
      }
    }
  }
  mean_ = static_cast<float>(sum / n);
  scale_ = water.caustics / std::max(1.0f - mean_, 1e-3f);
}

void MarineSnow(const SceneWater& water, float ambient, const Rigid3d& world_from_cam, double t_s,
                std::vector<SnowParticle>* particles) {
  particles->clear();
  if (water.snow <= 0.0f) return;
  const Eigen::Vector3d c = world_from_cam.translation();
  const Rigid3d cam_from_world = world_from_cam.Inverse();
  const int reach = static_cast<int>(std::ceil(kSnowFarM / kSnowCellM));
  const int cx = static_cast<int>(std::floor(c.x() / kSnowCellM));
  const int cy = static_cast<int>(std::floor(c.y() / kSnowCellM));
  const int cz = static_cast<int>(std::floor(c.z() / kSnowCellM));
  const Eigen::Vector3d axis = world_from_cam.rotation() * Eigen::Vector3d::UnitZ();
  for (int k = -reach; k <= reach; ++k) {
    for (int j = -reach; j <= reach; ++j) {
      for (int i = -reach; i <= reach; ++i) {
        const Eigen::Vector3d cell_centre =
            kSnowCellM * Eigen::Vector3d(cx + i + 0.5, cy + j + 0.5, cz + k + 0.5) - c;
        if (cell_centre.dot(axis) < 0.0) continue;  // behind the camera
        const uint32_t h = Hash3(cx + i, cy + j, cz + k, water.seed);
        if (Unit(h) >= water.snow) continue;
        // Position in the cell, drifting (sinking slowly, wandering) and wrapping inside it.
        const uint32_t h1 = Hash3(cx + i, cy + j, cz + k, water.seed + 101u);
        const uint32_t h2 = Hash3(cx + i, cy + j, cz + k, water.seed + 202u);
        const double phase = 6.283 * Unit(h2);
        Eigen::Vector3d local(Unit(h1) + 0.01 * std::sin(0.7 * t_s + phase),
                              Unit(h1 >> 7) + 0.01 * std::cos(0.5 * t_s + phase),
                              Unit(h2 >> 5) - 0.03 * t_s);
        for (int a = 0; a < 3; ++a) local[a] -= std::floor(local[a]);
        const Eigen::Vector3d world =
            kSnowCellM * (Eigen::Vector3d(cx + i, cy + j, cz + k) + local);
        const Eigen::Vector3d p = cam_from_world * world;
        const double d = p.norm();
        if (p.z() <= 0.0 || d < kSnowNearM || d > kSnowFarM) continue;
        // White flakes, lit by the ambient light and by the rig's light.
        const float brightness = 0.7f + 0.6f * Unit(h2 >> 11);
        const float radiance =
            brightness * (ambient + water.snow_light / static_cast<float>(d * d));
        particles->push_back({p.cast<float>(), radiance});
      }
    }
  }
}

}  // namespace fathom
