// The water effects of the renderer: each does what it says, and the ground truth stays.
#include "drivers/virtual/water.h"

#include "drivers/virtual/renderer.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

namespace fathom {
namespace {

constexpr int kWidth = 376;
constexpr int kHeight = 240;

std::shared_ptr<Scene> Seabed(const SceneWater& water) {
  auto scene = std::make_shared<Scene>();
  std::string error;
  EXPECT_TRUE(BuiltinScene("seabed", scene.get(), &error)) << error;
  EXPECT_TRUE(SetSceneWater(water, scene.get(), &error)) << error;
  return scene;
}

CameraModel SmallCamera(const Scene& scene) {
  return MakeRigGeometry(scene.rig, kWidth, kHeight).calibration.cameras[0];
}

// Radiance (Radiance::kRgb unless said) of camera 0 at `world_from_cam`, water applied.
std::vector<float> RenderAt(const std::shared_ptr<Scene>& scene, const Rigid3d& world_from_cam,
                            double t_s,
                            CameraRenderer::Radiance kind = CameraRenderer::Radiance::kRgb,
                            std::vector<uint8_t>* labels = nullptr,
                            std::vector<float>* distances = nullptr) {
  CameraRenderer renderer(scene, SmallCamera(*scene));
  const int channels = kind == CameraRenderer::Radiance::kRgb ? 3 : 1;
  std::vector<float> out(static_cast<size_t>(kWidth) * kHeight * channels);
  renderer.RenderRadiance(world_from_cam, 1.0f, false, out.data(), kind, {}, t_s);
  renderer.ApplyWater(world_from_cam, t_s, out.data(), kind);
  if (labels != nullptr) {
    labels->resize(static_cast<size_t>(kWidth) * kHeight);
    renderer.Labels(labels->data());
  }
  if (distances != nullptr) {
    distances->assign(renderer.distances(), renderer.distances() + kWidth * kHeight);
  }
  return out;
}

Rigid3d PoseOnPath(const Scene& scene, double t_s) {
  CameraPath path;
  std::string error;
  EXPECT_TRUE(path.Build(scene.path, &error)) << error;
  return path.WorldFromRig(t_s);
}

double Mean(const std::vector<float>& v) {
  double sum = 0;
  for (float x : v) sum += x;
  return sum / static_cast<double>(v.size());
}

TEST(WaterTest, CausticsChangeTheImageOverTimeAtAFixedPose) {
  SceneWater water;
  const Rigid3d pose = PoseOnPath(*Seabed(water), 4.0);
  const auto clear0 = RenderAt(Seabed(water), pose, 0.0, CameraRenderer::Radiance::kLuminance);
  const auto clear1 = RenderAt(Seabed(water), pose, 1.0, CameraRenderer::Radiance::kLuminance);
  EXPECT_EQ(clear0, clear1);  // without caustics time changes nothing at a fixed pose
  water.caustics = 1.0f;
  const auto scene = Seabed(water);
  const auto lit0 = RenderAt(scene, pose, 0.0, CameraRenderer::Radiance::kLuminance);
  const auto lit1 = RenderAt(scene, pose, 1.0, CameraRenderer::Radiance::kLuminance);
  double change = 0, contrast = 0;
  for (size_t i = 0; i < lit0.size(); ++i) {
    change += std::fabs(lit1[i] - lit0[i]) / (clear0[i] + 1e-3);
    contrast += std::fabs(lit0[i] - clear0[i]) / (clear0[i] + 1e-3);
  }
  change /= static_cast<double>(lit0.size());
  contrast /= static_cast<double>(lit0.size());
  EXPECT_GT(change, 0.15) << "the light net moves: one second later pixels differ";
  EXPECT_GT(contrast, 0.15) << "the net modulates the seabed";
  // The net redistributes light; on average the seabed is about as bright.
  EXPECT_NEAR(Mean(lit0) / Mean(clear0), 1.0, 0.15);
}

TEST(WaterTest, FishMoveIndependentlyAndALargeOneFillsAQuarterOfTheView) {
  SceneWater water;
  water.fish = 3;
  const auto scene = Seabed(water);
  ASSERT_EQ(scene->movers.size(), 3u);
  // The second fish is the large one; at its crossing time it is under the rig.
  const double t = scene->movers[1].time_s;
  const Rigid3d pose = PoseOnPath(*scene, t);
  std::vector<uint8_t> labels0, labels1;
  std::vector<float> d0, d_clear;
  RenderAt(scene, pose, t, CameraRenderer::Radiance::kLuminance, &labels0, &d0);
  // The same pose half a second later: the rig has not moved, the fish has.
  RenderAt(scene, pose, t + 0.5, CameraRenderer::Radiance::kLuminance, &labels1);
  auto centroid = [](const std::vector<uint8_t>& labels, double* share) {
    Eigen::Vector2d sum(0, 0);
    int n = 0;
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x) {
        if (labels[static_cast<size_t>(y) * kWidth + x] == CameraRenderer::kLabelMover) {
          sum += Eigen::Vector2d(x, y);
          ++n;
        }
      }
    }
    *share = static_cast<double>(n) / (kWidth * kHeight);
    return n > 0 ? Eigen::Vector2d(sum / n) : Eigen::Vector2d(-1, -1);
  };
  double share0 = 0, share1 = 0;
  const Eigen::Vector2d c0 = centroid(labels0, &share0), c1 = centroid(labels1, &share1);
  EXPECT_GT(share0, 0.2) << "the large fish fills about a quarter of the view";
  ASSERT_GT(share1, 0.0);
  // 0.21 m/s for 0.5 s at 1 m: ~10 px at this size (f = 244 px).
  EXPECT_GT((c1 - c0).norm(), 8.0) << "fish pixels move while the camera stands still";
  // Where there is no fish the static world is the same as without fish (ground truth kept).
  RenderAt(Seabed(SceneWater()), pose, t, CameraRenderer::Radiance::kLuminance, nullptr, &d_clear);
  int differ = 0;
  for (size_t i = 0; i < d0.size(); ++i) {
    if (labels0[i] == CameraRenderer::kLabelStatic && d0[i] != d_clear[i]) ++differ;
    if (labels0[i] == CameraRenderer::kLabelMover) {
      EXPECT_LT(d0[i], d_clear[i]);
    }
  }
  EXPECT_EQ(differ, 0);
}

TEST(WaterTest, AttenuationTakesRedFirstAndContrastFallsWithRange) {
  // Looking 50° down from 2 m: the seabed from ~2.6 m at the bottom of the view to far beyond.
  const Rigid3d pose(Eigen::Matrix3d(Eigen::AngleAxisd(-1.5708, Eigen::Vector3d::UnitZ()) *
                                     Eigen::AngleAxisd(-2.44, Eigen::Vector3d::UnitX())),
                     Eigen::Vector3d(6, 1, 2.0));
  SceneWater water;
  std::vector<float> distances;
  const auto clear =
      RenderAt(Seabed(water), pose, 0.0, CameraRenderer::Radiance::kRgb, nullptr, &distances);
  water.attenuation = 1.0f;
  const auto murky = RenderAt(Seabed(water), pose, 0.0);
  // Per range band: each channel's mean ratio murky/clear, and the contrast (std) ratio.
  struct Band {
    double lo, hi;
    double ratio[3] = {0, 0, 0};
    double sum[3] = {0, 0, 0}, sum2[3] = {0, 0, 0}, csum[3] = {0, 0, 0}, csum2[3] = {0, 0, 0};
    int n = 0;
  };
  Band bands[2] = {{2.0, 3.0}, {4.5, 7.0}};
  for (size_t i = 0; i < distances.size(); ++i) {
    for (Band& b : bands) {
      if (!(distances[i] >= b.lo && distances[i] < b.hi)) continue;
      ++b.n;
      for (int c = 0; c < 3; ++c) {
        const double m = murky[3 * i + c], k = clear[3 * i + c];
        b.sum[c] += m;
        b.sum2[c] += m * m;
        b.csum[c] += k;
        b.csum2[c] += k * k;
      }
    }
  }
  double contrast[2][3];
  for (int j = 0; j < 2; ++j) {
    Band& b = bands[j];
    ASSERT_GT(b.n, 1000) << "band " << b.lo << "-" << b.hi << " m";
    for (int c = 0; c < 3; ++c) {
      const double m = b.sum[c] / b.n, k = b.csum[c] / b.n;
      const double sm = std::sqrt(b.sum2[c] / b.n - m * m),
                   sk = std::sqrt(b.csum2[c] / b.n - k * k);
      b.ratio[c] = m / k;
      contrast[j][c] = sm / sk;
    }
    // Red is lost first: less red is left than blue.
    EXPECT_LT(b.ratio[0], 0.8 * b.ratio[2]) << "band " << b.lo << "-" << b.hi << " m";
    EXPECT_LT(contrast[j][0], contrast[j][2]);
  }
  // Further away, less red and less contrast in every channel.
  EXPECT_LT(bands[1].ratio[0], 0.7 * bands[0].ratio[0]);
  for (int c = 0; c < 3; ++c) EXPECT_LT(contrast[1][c], contrast[0][c]) << "channel " << c;
}

TEST(WaterTest, MarineSnowIsBrightNearTheCameraAndBrighterWithALight) {
  SceneWater water;
  const auto clear_scene = Seabed(water);
  const Rigid3d pose = PoseOnPath(*clear_scene, 4.0);
  const auto clear = RenderAt(clear_scene, pose, 4.0, CameraRenderer::Radiance::kLuminance);
  water.snow = 0.3f;
  std::vector<uint8_t> labels;
  const auto snowy =
      RenderAt(Seabed(water), pose, 4.0, CameraRenderer::Radiance::kLuminance, &labels);
  water.snow_light = 2.0f;
  const auto lit = RenderAt(Seabed(water), pose, 4.0, CameraRenderer::Radiance::kLuminance);
  int particles = 0;
  double gain_ambient = 0, gain_light = 0;
  for (size_t i = 0; i < labels.size(); ++i) {
    if (labels[i] != CameraRenderer::kLabelSnow) continue;
    ++particles;
    gain_ambient += snowy[i] - clear[i];
    gain_light += lit[i] - clear[i];
  }
  EXPECT_GT(particles, 100);
  EXPECT_LT(particles, static_cast<int>(labels.size() / 10));
  EXPECT_GT(gain_ambient, 0.0) << "particles are brighter than the seabed behind them";
  EXPECT_GT(gain_light, 2.0 * gain_ambient) << "a light on the rig lights them up";
  // Away from particles nothing changed.
  int changed = 0;
  for (size_t i = 0; i < labels.size(); ++i) {
    if (labels[i] == CameraRenderer::kLabelStatic && std::fabs(snowy[i] - clear[i]) > 0.05f)
      ++changed;
  }
  EXPECT_LT(changed, static_cast<int>(labels.size() / 50));
}

TEST(WaterTest, GroundTruthIsTheSameWithEveryEffect) {
  const auto clear = Seabed(SceneWater());
  SceneWater water;
  water.caustics = 1.0f;
  water.fish = 6;
  water.snow = 0.3f;
  water.attenuation = 1.0f;
  const auto wet = Seabed(water);
  RigRenderer a(clear, {}, kWidth, kHeight), b(wet, {}, kWidth, kHeight);
  for (double t : {0.0, 3.3, 10.0}) {
    EXPECT_EQ(a.WorldFromCam(0, t).Matrix(), b.WorldFromCam(0, t).Matrix());
    EXPECT_EQ(a.WorldFromCam(1, t).Matrix(), b.WorldFromCam(1, t).Matrix());
  }
  size_t statics = 0;
  for (const ScenePiece& piece : wet->pieces) statics += piece.mover < 0;
  ASSERT_EQ(statics, clear->pieces.size());
  for (size_t i = 0; i < clear->pieces.size(); ++i) {
    EXPECT_EQ(wet->pieces[i].origin, clear->pieces[i].origin);
    EXPECT_EQ(wet->pieces[i].edge_u, clear->pieces[i].edge_u);
  }
  // The built-in "seabed-water" is the seabed with every effect on.
  Scene builtin;
  std::string error;
  ASSERT_TRUE(BuiltinScene("seabed-water", &builtin, &error)) << error;
  EXPECT_TRUE(builtin.water.Any());
  EXPECT_EQ(builtin.movers.size(), 6u);
}

TEST(WaterTest, SceneFileWaterSectionAndItsErrors) {
  const std::string path = ::testing::TempDir() + "/water_scene.yaml";
  auto write = [&](const std::string& water) {
    std::ofstream(path) << "name: pool\ntextures: [skimage:gravel.png]\n"
                        << "pieces:\n  - {type: quad, origin: [-5, -5, 0], u: [10, 0, 0], v: "
                           "[0, 10, 0], texture: 0}\n"
                        << "path:\n  waypoints:\n    - {position: [0, 0, 2], yaw_pitch_roll_deg: "
                           "[0, -90, 0]}\n    - {position: [2, 0, 2], yaw_pitch_roll_deg: [0, "
                           "-90, 0]}\n"
                        << water;
  };
  write(
      "water: {caustics: 0.4, fish: 2, snow: 0.2, snow_light: 1, attenuation: 0.5, "
      "attenuation_per_m: [0.5, 0.1, 0.05]}\n");
  Scene scene;
  std::string error;
  ASSERT_TRUE(LoadSceneYaml(path, &scene, &error)) << error;
  EXPECT_FLOAT_EQ(scene.water.caustics, 0.4f);
  EXPECT_EQ(scene.movers.size(), 2u);
  EXPECT_FLOAT_EQ(scene.water.attenuation_per_m.x(), 0.5f);
  write("water: {snow: 3}\n");
  EXPECT_FALSE(LoadSceneYaml(path, &scene, &error));
  EXPECT_NE(error.find("water.snow"), std::string::npos) << error;
  write("water: {fog: 1}\n");
  EXPECT_FALSE(LoadSceneYaml(path, &scene, &error));
  EXPECT_NE(error.find("fog"), std::string::npos) << error;
  std::remove(path.c_str());
}

}  // namespace
}  // namespace fathom
