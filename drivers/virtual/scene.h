// Scene: the textured planar world the virtual rig renders, its light, and the path through it.
#pragma once

#include "drivers/virtual/camera_path.h"
#include "drivers/virtual/texture.h"
#include "slam/camera/camera_model.h"

#include <Eigen/Core>

#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace fathom {

// One flat textured piece: a parallelogram (corners o, o+u, o+v, o+u+v) or a triangle
// (o, o+u, o+v). Both sides are visible. The texture is laid on the piece's plane with
// `texel_m` metres per texel, rotated by `texture_angle_rad` and shifted by `texture_offset_m`
// (in the plane's u/v directions), and tiles beyond its edge.
struct ScenePiece {
  enum class Shape { kParallelogram, kTriangle };
  Shape shape = Shape::kParallelogram;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d edge_u = Eigen::Vector3d::UnitX();
  Eigen::Vector3d edge_v = Eigen::Vector3d::UnitY();
  int texture = 0;  // index into Scene::textures
  double texel_m = 0.001;
  double texture_angle_rad = 0.0;
  Eigen::Vector2d texture_offset_m = Eigen::Vector2d::Zero();
  // Multiplies the texture's albedo per colour channel (R, G, B); above 1 for lit or emitting
  // surfaces (a bright wall, the sky).
  Eigen::Vector3f tint = Eigen::Vector3f::Ones();
  // ≥ 0: the piece belongs to Scene::movers[mover] (a fish) and is given in that mover's body
  // frame; −1: it is part of the static world (the ground truth geometry).
  int mover = -1;
};

// A body moving through the scene on its own (a fish): straight at `velocity_mps`, passing
// `position_m` at `time_s`, heading along its velocity and swaying its yaw by
// `sway_rad`·sin(2π·`sway_hz`·t).
struct SceneMover {
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d velocity_mps = Eigen::Vector3d::UnitX();
  double time_s = 0.0;
  double sway_rad = 0.15;
  double sway_hz = 1.0;
};

// Under-water effects (drivers/virtual/water.h renders them). Each is off at 0.
struct SceneWater {
  // Sunlight caustics: a moving light net multiplies the surface radiance by
  // 1 + caustics·(P − mean(P))/(1 − mean(P)), P ∈ [0, 1] the net's brightness (so the mean gain
  // is 1 and the net's lines get 1 + caustics), cells `caustics_scale_m` across, changing at
  // `caustics_speed_hz`.
  float caustics = 0.0f;
  float caustics_scale_m = 0.6f;
  float caustics_speed_hz = 0.4f;
  // Fish: `fish` of them cross under the rig's path, one every `fish_every_s` (the first half
  // of that after the start), `fish_depth_m` below the rig, at `fish_speed_mps`; length
  // `fish_length_m`, every third one `fish_large_m` long and 1 m below the rig (a quarter of
  // the view).
  int fish = 0;
  float fish_every_s = 3.0f;
  float fish_depth_m = 0.8f;
  float fish_speed_mps = 0.35f;
  float fish_length_m = 0.3f;
  float fish_large_m = 0.9f;
  // Marine snow: particles `snow_size_m` across, about `snow` of them per 0.15 m cell (0..1)
  // between 0.15 m and 2.5 m from the camera, drifting; radiance (ambient + light/d²), so a
  // light on the rig (`snow_light`, radiance of a white particle at 1 m) makes backscatter.
  float snow = 0.0f;
  float snow_light = 0.0f;
  float snow_size_m = 0.004f;
  // Colour loss: I_c = I_c·e^(−k·β_c·d) + A_c·(1 − e^(−k·β_c·d)) per channel, k = attenuation,
  // β = `attenuation_per_m` (red lost first), A the scene's haze colour.
  float attenuation = 0.0f;
  Eigen::Vector3f attenuation_per_m = Eigen::Vector3f(0.45f, 0.09f, 0.05f);
  uint32_t seed = 1;
  bool Any() const { return caustics > 0 || fish > 0 || snow > 0 || attenuation > 0; }
};

// Light and medium. Radiance of a surface point = ambient × tint × albedo; with haze (water),
// the radiance reaching the camera over a distance d is I = J·e^(−βd) + A·(1 − e^(−βd)).
struct SceneLight {
  float ambient = 1.0f;
  Eigen::Vector3f background = Eigen::Vector3f(0.6f, 0.65f, 0.7f);  // rays that hit nothing
  float haze_beta_per_m = 0.0f;
  Eigen::Vector3f haze_colour = Eigen::Vector3f(0.1f, 0.35f, 0.4f);  // A
};

// The rig a scene is meant for (the defaults of `fathom render` and the virtual rig).
struct SceneRigSpec {
  int width = 1280;
  int height = 1024;
  double focal_px = 833.0;      // at width 1280; scaled with the width
  double pixel_pitch_um = 4.8;  // at width 1280
  double baseline_m = 0.27;
  double convergence_deg = 0.0;
  std::array<double, 5> distortion = {-0.05, 0.01, 0.0, 0.0, 0.0};  // mild radtan k1 k2 p1 p2 k3
  // kFisheyeKb4: `distortion` holds Kannala-Brandt k1..k4 (the fifth 0), focal_px the
  // equidistant focal length.
  CameraModelType lens = CameraModelType::kPinholeRadtan;
  double exposure_us = 4000.0;  // an exposure that images the scene well at 0 dB
  double rate_hz = 20.0;
};

// Puts a fisheye lens on the rig: TUM-VI's 512x512 Kannala-Brandt camera scaled to the rig's
// width (equidistant focal length 190.978 px at 512, 477.4 px at 1280: about 150° across the
// width, 1.85 mm on 4.8 µm pixels is the same), with TUM-VI cam0's k1..k4.
void UseFisheyeLens(SceneRigSpec* spec);

struct Scene {
  std::string name;
  std::vector<std::string> texture_files;                // as named in the scene
  std::vector<std::shared_ptr<const Texture>> textures;  // loaded, same order
  std::vector<ScenePiece> pieces;
  SceneLight light;
  PathSpec path;
  SceneRigSpec rig;
  std::vector<SceneMover> movers;  // the pieces with mover ≥ 0 ride on these
  SceneWater water;
};

// The built-in scenes: "tunnel", "facade", "seabed", "bright-background".
std::vector<std::string> BuiltinSceneNames();
// Builds a built-in scene with its textures loaded; false with one sentence in `error` for an
// unknown name or a missing texture file.
bool BuiltinScene(std::string_view name, Scene* scene, std::string* error);
// Reads a scene YAML file (format in drivers/virtual/README.md) and loads its textures.
bool LoadSceneYaml(const std::string& path, Scene* scene, std::string* error);
// A built-in name, or else a YAML file path.
bool LoadScene(const std::string& name_or_path, Scene* scene, std::string* error);

// Sets `water` on a loaded scene: its fish are added as moving pieces (with their texture) and
// the other effects are stored for the renderer; false with one sentence for a bad value.
bool SetSceneWater(const SceneWater& water, Scene* scene, std::string* error);

// Adds the five visible faces (not the bottom) of a box standing on z = `base.z()`, centred
// at `base` in x/y, rotated by `yaw_rad` about z. `piece` gives texture and tint.
void AddBox(const Eigen::Vector3d& base, const Eigen::Vector3d& size, double yaw_rad,
            const ScenePiece& piece, std::vector<ScenePiece>* pieces);

// Seeds random texture angles and offsets for every piece (so no two walls look alike).
void RandomizeTextureFrames(uint32_t seed, std::vector<ScenePiece>* pieces);

}  // namespace fathom
