#include "drivers/virtual/scene.h"

#include "drivers/virtual/water.h"

#include <Eigen/Geometry>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <future>
#include <map>
#include <mutex>
#include <random>
#include <sstream>

namespace fathom {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kTextureSize = 512;
const Eigen::Vector3d kZero = Eigen::Vector3d::Zero();

const char kSkimageDir[] = "/usr/lib/python3/dist-packages/skimage/data/";
const char kOpencvDir[] = "/usr/share/doc/opencv-doc/examples/data/";

// "skimage:brick.png" and "opencv:graf1.png" name the Debian packages' image folders.
std::string ResolveTexturePath(const std::string& name) {
  if (name.rfind("skimage:", 0) == 0) return kSkimageDir + name.substr(8);
  if (name.rfind("opencv:", 0) == 0) return kOpencvDir + name.substr(7);
  return name;
}

bool LoadTextures(Scene* scene, const std::string& source, std::string* error) {
  // Textures shared between scenes are loaded once per process.
  static std::mutex mutex;
  static std::map<std::string, std::shared_ptr<const Texture>> cache;
  scene->textures.clear();
  // The ones not loaded yet are decoded on threads (most of a scene's load time, so of the
  // virtual rig's start-up), then entered in order.
  std::lock_guard<std::mutex> lock(mutex);
  std::vector<std::string> paths;
  std::map<std::string, std::future<std::pair<std::shared_ptr<Texture>, std::string>>> loads;
  for (const std::string& name : scene->texture_files) {
    const std::string path = ResolveTexturePath(name);
    paths.push_back(path);
    if (cache.count(path) != 0 || loads.count(path) != 0) continue;
    loads.emplace(path, std::async(std::launch::async, [path] {
                    auto texture = std::make_shared<Texture>();
                    std::string message;
                    if (!Texture::Load(path, kTextureSize, texture.get(), &message))
                      texture.reset();
                    return std::make_pair(texture, message);
                  }));
  }
  std::string failed;
  for (const std::string& path : paths) {  // the first missing file in the scene's order
    auto it = loads.find(path);
    if (it == loads.end() || !it->second.valid()) continue;
    auto [texture, message] = it->second.get();
    if (texture == nullptr) {
      if (failed.empty()) failed = message;
    } else {
      cache.emplace(path, std::move(texture));
    }
  }
  if (!failed.empty()) {
    if (error != nullptr) *error = source + ": textures: " + failed;
    return false;
  }
  for (const std::string& path : paths) scene->textures.push_back(cache.at(path));
  if (scene->textures.empty()) {
    if (error != nullptr) *error = source + ": textures: expected at least one texture";
    return false;
  }
  for (size_t i = 0; i < scene->pieces.size(); ++i) {
    const int t = scene->pieces[i].texture;
    if (t < 0 || t >= static_cast<int>(scene->textures.size())) {
      if (error != nullptr) {
        *error = source + ": pieces[" + std::to_string(i) + "].texture: expected an index below " +
                 std::to_string(scene->textures.size()) + ", got " + std::to_string(t);
      }
      return false;
    }
  }
  return true;
}

ScenePiece Quad(const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v,
                int texture, double texel_m, const Eigen::Vector3f& tint) {
  ScenePiece piece;
  piece.origin = origin;
  piece.edge_u = u;
  piece.edge_v = v;
  piece.texture = texture;
  piece.texel_m = texel_m;
  piece.tint = tint;
  return piece;
}

// Adds a wall (or floor) from `origin` spanning `u` and `v`, cut into pieces no longer than
// `max_piece_m` along u, each with its own texture from `textures`.
void AddStrip(const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v,
              double max_piece_m, const std::vector<int>& textures, double texel_m,
              const Eigen::Vector3f& tint, std::mt19937* rng, std::vector<ScenePiece>* pieces) {
  const int n = std::max(1, static_cast<int>(std::ceil(u.norm() / max_piece_m)));
  std::uniform_int_distribution<size_t> pick(0, textures.size() - 1);
  std::uniform_real_distribution<float> shade(0.85f, 1.15f);
  for (int i = 0; i < n; ++i) {
    const float k = shade(*rng);
    pieces->push_back(Quad(origin + u * (static_cast<double>(i) / n), u / n, v,
                           textures[pick(*rng)], texel_m, tint * k));
  }
}

void BuildTunnel(Scene* scene) {
  scene->name = "tunnel";
  scene->texture_files = {"skimage:brick.png",  "skimage:gravel.png", "opencv:graf1.png",
                          "opencv:leuvenA.jpg", "skimage:grass.png",  "opencv:stuff.jpg",
                          "opencv:building.jpg"};
  std::mt19937 rng(3);
  // A rectangular loop corridor: centreline 14 m × 8 m (44 m a lap), 2.4 m wide, 2.6 m high.
  const double lx = 14.0, ly = 8.0, half_width = 1.2, height = 2.6;
  const std::vector<int> walls = {0, 2, 3, 5, 6, 0};
  const std::vector<int> floor = {1, 1, 4};
  const std::vector<int> ceiling = {4, 5, 1};
  const Eigen::Vector3d z(0, 0, height);
  const Eigen::Vector3f wall_tint(1.0f, 0.95f, 0.9f), floor_tint(0.9f, 0.85f, 0.8f),
      ceiling_tint(0.8f, 0.8f, 0.85f);
  for (double sign : {-1.0, 1.0}) {  // outer (−) and inner (+) walls
    const double o = sign < 0 ? -half_width : half_width;
    const Eigen::Vector3d c0(o, o, 0), c1(lx - o, o, 0), c2(lx - o, ly - o, 0), c3(o, ly - o, 0);
    const Eigen::Vector3d corners[4] = {c0, c1, c2, c3};
    for (int i = 0; i < 4; ++i) {
      AddStrip(corners[i], corners[(i + 1) % 4] - corners[i], z, 2.0, walls, 0.0015, wall_tint,
               &rng, &scene->pieces);
    }
  }
  // Floor and ceiling: four strips each between the walls.
  const Eigen::Vector3d outer[4] = {{-half_width, -half_width, 0},
                                    {lx + half_width, -half_width, 0},
                                    {lx + half_width, ly + half_width, 0},
                                    {-half_width, ly + half_width, 0}};
  const Eigen::Vector3d inward[4] = {{0, 2 * half_width, 0},
                                     {-2 * half_width, 0, 0},
                                     {0, -2 * half_width, 0},
                                     {2 * half_width, 0, 0}};
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector3d along = outer[(i + 1) % 4] - outer[i];
    AddStrip(outer[i], along, inward[i], 2.0, floor, 0.002, floor_tint, &rng, &scene->pieces);
    AddStrip(outer[i] + z, along, inward[i], 2.0, ceiling, 0.002, ceiling_tint, &rng,
             &scene->pieces);
  }
  // Crates and pillars against the walls so the corridor has depth structure.
  std::uniform_real_distribution<double> size(0.35, 0.7);
  for (int i = 0; i < 12; ++i) {
    const int side = i % 4;
    const double f = 0.2 + 0.6 * ((i / 4) / 2.0);
    const Eigen::Vector3d wall_point = outer[side] + (outer[(side + 1) % 4] - outer[side]) * f;
    const Eigen::Vector3d in = inward[side].normalized();
    const double s = size(rng);
    ScenePiece crate = Quad(kZero, kZero, kZero, i % 2 == 0 ? 5 : 0, 0.0015, {0.9f, 0.8f, 0.7f});
    AddBox(wall_point + in * (s / 2 + 0.05), Eigen::Vector3d(s, s, s * 1.3), 0.3 * i, crate,
           &scene->pieces);
  }
  scene->light.ambient = 1.0f;
  scene->light.background = Eigen::Vector3f(0.2f, 0.2f, 0.2f);
  PathSpec& path = scene->path;
  path.waypoints = {{0, 0, 1.3}, {lx, 0, 1.3}, {lx, ly, 1.3}, {0, ly, 1.3}};
  path.closed = true;
  path.orientation = PathSpec::Orientation::kTangent;
  path.yaw_offset_deg = -20.0;
  path.pitch_deg = -5.0;
  path.speed_mps = 0.4;
  path.corner_radius_m = 1.0;
  scene->rig.exposure_us = 4000.0;
  RandomizeTextureFrames(11, &scene->pieces);
}

void BuildFacade(Scene* scene) {
  scene->name = "facade";
  scene->texture_files = {"skimage:brick.png",  "opencv:leuvenA.jpg", "opencv:building.jpg",
                          "skimage:gravel.png", "opencv:graf1.png",   "skimage:grass.png"};
  std::mt19937 rng(5);
  const double length = 14.0, height = 5.0;
  // The wall in the plane y = 0, seen from −y.
  AddStrip({-1, 0, 0}, {length, 0, 0}, {0, 0, height}, 1.5, {0, 1, 2, 0, 4}, 0.0015,
           {1.0f, 0.92f, 0.85f}, &rng, &scene->pieces);
  // Ground in front of it.
  AddStrip({-1, -7, 0}, {length, 0, 0}, {0, 7, 0}, 2.0, {3, 5}, 0.002, {0.8f, 0.8f, 0.75f}, &rng,
           &scene->pieces);
  // Pillars every 2.5 m and a plinth.
  for (int i = 0; i < 6; ++i) {
    ScenePiece pillar = Quad(kZero, kZero, kZero, i % 2 == 0 ? 1 : 0, 0.0015, {0.95f, 0.9f, 0.85f});
    AddBox(Eigen::Vector3d(0.25 + 2.5 * i, -0.22, 0), Eigen::Vector3d(0.45, 0.45, height), 0.0,
           pillar, &scene->pieces);
  }
  ScenePiece plinth = Quad(kZero, kZero, kZero, 3, 0.0015, {0.7f, 0.7f, 0.7f});
  AddBox(Eigen::Vector3d(length / 2 - 1, -0.1, 0), Eigen::Vector3d(length, 0.2, 0.5), 0.0, plinth,
         &scene->pieces);
  scene->light.background = Eigen::Vector3f(1.2f, 1.3f, 1.5f);  // sky
  PathSpec& path = scene->path;
  // Two horizontal strips 2.5 m from the wall, at 1.2 m and 2.6 m, the rig facing the wall.
  path.waypoints = {{0.5, -2.5, 1.2}, {11.5, -2.5, 1.2}, {11.5, -2.5, 2.6}, {0.5, -2.5, 2.6}};
  path.orientation = PathSpec::Orientation::kWaypoints;
  path.yaw_pitch_roll_deg = {{90, 0, 0}, {90, 0, 0}, {90, 0, 0}, {90, 0, 0}};
  path.closed = false;
  path.speed_mps = 0.4;
  path.corner_radius_m = 0.5;
  scene->rig.exposure_us = 3000.0;
  RandomizeTextureFrames(13, &scene->pieces);
}

void BuildSeabed(Scene* scene) {
  scene->name = "seabed";
  scene->texture_files = {"skimage:gravel.png", "skimage:grass.png", "opencv:aero1.jpg",
                          "skimage:brick.png", "opencv:stuff.jpg"};
  std::mt19937 rng(7);
  // A terrain grid of 1 m cells, each two triangles, heights from a few smooth waves.
  const int nx = 16, ny = 12;
  std::uniform_real_distribution<double> phase(0, 2 * kPi);
  const double p1 = phase(rng), p2 = phase(rng), p3 = phase(rng);
  auto height = [&](double x, double y) {
    return 0.12 * std::sin(0.7 * x + p1) * std::cos(0.9 * y + p2) +
           0.06 * std::sin(1.9 * x + 1.3 * y + p3);
  };
  std::uniform_int_distribution<int> ground_texture(0, 2);
  std::uniform_real_distribution<float> shade(0.85f, 1.15f);
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const double x0 = i - 1.0, y0 = j - 1.0;
      const Eigen::Vector3d a(x0, y0, height(x0, y0)), b(x0 + 1, y0, height(x0 + 1, y0)),
          c(x0, y0 + 1, height(x0, y0 + 1)), d(x0 + 1, y0 + 1, height(x0 + 1, y0 + 1));
      const int texture = ground_texture(rng);
      const Eigen::Vector3f tint = Eigen::Vector3f(0.85f, 0.8f, 0.65f) * shade(rng);
      ScenePiece t1 = Quad(a, b - a, c - a, texture, 0.0015, tint);
      t1.shape = ScenePiece::Shape::kTriangle;
      ScenePiece t2 = Quad(d, c - d, b - d, texture, 0.0015, tint);
      t2.shape = ScenePiece::Shape::kTriangle;
      scene->pieces.push_back(t1);
      scene->pieces.push_back(t2);
    }
  }
  std::uniform_real_distribution<double> x(0.0, 14.0), y(0.0, 10.0), size(0.15, 0.55),
      yaw(0.0, kPi);
  for (int i = 0; i < 36; ++i) {
    const double px = x(rng), py = y(rng), s = size(rng);
    ScenePiece rock = Quad(kZero, kZero, kZero, i % 2 == 0 ? 3 : 4, 0.0012,
                           Eigen::Vector3f(0.7f, 0.68f, 0.6f) * shade(rng));
    AddBox(Eigen::Vector3d(px, py, height(px, py) - 0.05), Eigen::Vector3d(s, s * 0.8, s * 0.6),
           yaw(rng), rock, &scene->pieces);
  }
  scene->light.ambient = 0.9f;
  scene->light.haze_beta_per_m = 0.12f;
  scene->light.haze_colour = Eigen::Vector3f(0.05f, 0.25f, 0.3f);
  scene->light.background = scene->light.haze_colour;
  PathSpec& path = scene->path;
  // Lawnmower transects 2 m above the bottom, looking straight down.
  path.waypoints = {{1, 2, 2}, {13, 2, 2}, {13, 4, 2}, {1, 4, 2},
                    {1, 6, 2}, {13, 6, 2}, {13, 8, 2}, {1, 8, 2}};
  path.orientation = PathSpec::Orientation::kWaypoints;
  path.yaw_pitch_roll_deg.assign(path.waypoints.size(), Eigen::Vector3d(0, -90, 0));
  path.closed = false;
  path.speed_mps = 0.25;
  path.corner_radius_m = 0.6;
  scene->rig.exposure_us = 6000.0;
  RandomizeTextureFrames(17, &scene->pieces);
}

void BuildBrightBackground(Scene* scene) {
  scene->name = "bright-background";
  scene->texture_files = {"skimage:brick.png", "skimage:gravel.png", "opencv:graf1.png"};
  std::mt19937 rng(9);
  // A bright wall 8 m away, a dark textured object at 2.5 m, sky above.
  AddStrip({-8, 8, 0}, {16, 0, 0}, {0, 0, 6}, 2.0, {0, 2}, 0.003, {5.0f, 5.0f, 4.8f}, &rng,
           &scene->pieces);
  AddStrip({-8, -3, 0}, {16, 0, 0}, {0, 11, 0}, 2.0, {1}, 0.002, {0.35f, 0.35f, 0.33f}, &rng,
           &scene->pieces);
  ScenePiece object = Quad(kZero, kZero, kZero, 2, 0.001, {0.18f, 0.16f, 0.15f});
  AddBox(Eigen::Vector3d(0, 2.5, 0), Eigen::Vector3d(1.2, 0.6, 1.6), 0.2, object, &scene->pieces);
  scene->light.background = Eigen::Vector3f(4.0f, 4.2f, 4.5f);
  PathSpec& path = scene->path;
  path.waypoints = {{-1.0, 0, 1.0}, {1.0, 0, 1.0}};
  path.orientation = PathSpec::Orientation::kWaypoints;
  path.yaw_pitch_roll_deg = {{90, 0, 0}, {90, 0, 0}};
  path.speed_mps = 0.2;
  scene->rig.exposure_us = 16000.0;  // meters the dark object; the wall saturates
  RandomizeTextureFrames(19, &scene->pieces);
}

// ---- YAML ----

struct YamlContext {
  std::string source;
  std::string* error;
  bool Fail(const std::string& field, const std::string& expected) {
    if (error != nullptr) *error = source + ": " + field + ": " + expected;
    return false;
  }
};

bool ReadDouble(const YAML::Node& node, const std::string& field, double* value, YamlContext* ctx) {
  try {
    *value = node.as<double>();
    return std::isfinite(*value) || ctx->Fail(field, "expected a finite number");
  } catch (const YAML::Exception&) {
    return ctx->Fail(field, "expected a number");
  }
}

template <int N>
bool ReadVector(const YAML::Node& node, const std::string& field, Eigen::Matrix<double, N, 1>* v,
                YamlContext* ctx) {
  if (!node.IsSequence() || node.size() != N) {
    return ctx->Fail(field, "expected a list of " + std::to_string(N) + " numbers");
  }
  for (int i = 0; i < N; ++i) {
    if (!ReadDouble(node[i], field + "[" + std::to_string(i) + "]", &(*v)[i], ctx)) return false;
  }
  return true;
}

bool CheckKeys(const YAML::Node& node, const std::string& field,
               const std::vector<std::string>& allowed, YamlContext* ctx) {
  if (!node.IsMap()) return ctx->Fail(field, "expected a mapping");
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
      std::string list;
      for (const std::string& a : allowed) list += (list.empty() ? "" : ", ") + a;
      return ctx->Fail(field.empty() ? key : field + "." + key,
                       "unknown key (expected one of " + list + ")");
    }
  }
  return true;
}

bool ReadPiece(const YAML::Node& node, const std::string& field, Scene* scene, YamlContext* ctx) {
  if (!CheckKeys(node, field,
                 {"type", "origin", "u", "v", "base", "size", "yaw_deg", "texture", "texel_m",
                  "tint", "angle_deg", "offset_m"},
                 ctx)) {
    return false;
  }
  ScenePiece piece;
  const std::string type = node["type"] ? node["type"].as<std::string>() : "quad";
  if (node["texture"]) {
    double t;
    if (!ReadDouble(node["texture"], field + ".texture", &t, ctx)) return false;
    piece.texture = static_cast<int>(t);
  }
  if (node["texel_m"]) {
    if (!ReadDouble(node["texel_m"], field + ".texel_m", &piece.texel_m, ctx)) return false;
    if (!(piece.texel_m > 0)) return ctx->Fail(field + ".texel_m", "expected a positive size");
  }
  if (node["tint"]) {
    Eigen::Vector3d tint;
    if (!ReadVector<3>(node["tint"], field + ".tint", &tint, ctx)) return false;
    piece.tint = tint.cast<float>();
  }
  if (node["angle_deg"]) {
    double a;
    if (!ReadDouble(node["angle_deg"], field + ".angle_deg", &a, ctx)) return false;
    piece.texture_angle_rad = a * kPi / 180.0;
  }
  if (node["offset_m"] &&
      !ReadVector<2>(node["offset_m"], field + ".offset_m", &piece.texture_offset_m, ctx)) {
    return false;
  }
  if (type == "quad" || type == "triangle") {
    for (const char* key : {"origin", "u", "v"}) {
      if (!node[key])
        return ctx->Fail(field + "." + key, "missing (a " + type + " needs origin, u and v)");
    }
    if (!ReadVector<3>(node["origin"], field + ".origin", &piece.origin, ctx) ||
        !ReadVector<3>(node["u"], field + ".u", &piece.edge_u, ctx) ||
        !ReadVector<3>(node["v"], field + ".v", &piece.edge_v, ctx)) {
      return false;
    }
    if (piece.edge_u.cross(piece.edge_v).norm() < 1e-9) {
      return ctx->Fail(field, "u and v are parallel (the piece has no area)");
    }
    piece.shape = type == "quad" ? ScenePiece::Shape::kParallelogram : ScenePiece::Shape::kTriangle;
    scene->pieces.push_back(piece);
    return true;
  }
  if (type == "box") {
    Eigen::Vector3d base, size;
    double yaw = 0.0;
    if (!node["base"] || !node["size"]) return ctx->Fail(field, "a box needs base and size");
    if (!ReadVector<3>(node["base"], field + ".base", &base, ctx) ||
        !ReadVector<3>(node["size"], field + ".size", &size, ctx)) {
      return false;
    }
    if (node["yaw_deg"] && !ReadDouble(node["yaw_deg"], field + ".yaw_deg", &yaw, ctx))
      return false;
    if (size.minCoeff() <= 0) return ctx->Fail(field + ".size", "expected three positive sizes");
    AddBox(base, size, yaw * kPi / 180.0, piece, &scene->pieces);
    return true;
  }
  return ctx->Fail(field + ".type", "expected quad, triangle or box, got '" + type + "'");
}

bool ReadPath(const YAML::Node& node, PathSpec* path, YamlContext* ctx) {
  if (!CheckKeys(
          node, "path",
          {"closed", "speed_mps", "corner_radius_m", "orientation", "yaw_offset_deg", "pitch_deg",
           "shake_translation_m", "shake_rotation_deg", "shake_seed", "ramp_s", "waypoints"},
          ctx)) {
    return false;
  }
  if (node["closed"]) path->closed = node["closed"].as<bool>(false);
  for (auto [key, value] : std::initializer_list<std::pair<const char*, double*>>{
           {"speed_mps", &path->speed_mps},
           {"corner_radius_m", &path->corner_radius_m},
           {"yaw_offset_deg", &path->yaw_offset_deg},
           {"pitch_deg", &path->pitch_deg},
           {"shake_translation_m", &path->shake_translation_m},
           {"shake_rotation_deg", &path->shake_rotation_deg},
           {"ramp_s", &path->ramp_s}}) {
    if (node[key] && !ReadDouble(node[key], std::string("path.") + key, value, ctx)) return false;
  }
  if (node["shake_seed"]) {
    double seed;
    if (!ReadDouble(node["shake_seed"], "path.shake_seed", &seed, ctx)) return false;
    path->shake_seed = static_cast<uint32_t>(seed);
  }
  if (node["orientation"]) {
    const std::string o = node["orientation"].as<std::string>();
    if (o == "tangent") {
      path->orientation = PathSpec::Orientation::kTangent;
    } else if (o == "waypoints") {
      path->orientation = PathSpec::Orientation::kWaypoints;
    } else {
      return ctx->Fail("path.orientation", "expected 'tangent' or 'waypoints', got '" + o + "'");
    }
  }
  if (node["waypoints"]) {
    const YAML::Node w = node["waypoints"];
    if (!w.IsSequence()) return ctx->Fail("path.waypoints", "expected a list");
    path->waypoints.clear();
    path->yaw_pitch_roll_deg.clear();
    for (size_t i = 0; i < w.size(); ++i) {
      const std::string field = "path.waypoints[" + std::to_string(i) + "]";
      Eigen::Vector3d p, ypr = Eigen::Vector3d::Zero();
      if (w[i].IsMap()) {
        if (!CheckKeys(w[i], field, {"position", "yaw_pitch_roll_deg"}, ctx)) return false;
        if (!w[i]["position"]) return ctx->Fail(field + ".position", "missing");
        if (!ReadVector<3>(w[i]["position"], field + ".position", &p, ctx)) return false;
        if (w[i]["yaw_pitch_roll_deg"] &&
            !ReadVector<3>(w[i]["yaw_pitch_roll_deg"], field + ".yaw_pitch_roll_deg", &ypr, ctx)) {
          return false;
        }
      } else if (!ReadVector<3>(w[i], field, &p, ctx)) {
        return false;
      }
      path->waypoints.push_back(p);
      path->yaw_pitch_roll_deg.push_back(ypr);
    }
  }
  CameraPath check;
  std::string message;
  if (!check.Build(*path, &message)) {
    if (ctx->error != nullptr) *ctx->error = ctx->source + ": " + message;
    return false;
  }
  return true;
}

bool ReadWater(const YAML::Node& node, SceneWater* water, YamlContext* ctx) {
  const std::initializer_list<std::pair<const char*, float*>> floats = {
      {"caustics", &water->caustics},
      {"caustics_scale_m", &water->caustics_scale_m},
      {"caustics_speed_hz", &water->caustics_speed_hz},
      {"fish_every_s", &water->fish_every_s},
      {"fish_depth_m", &water->fish_depth_m},
      {"fish_speed_mps", &water->fish_speed_mps},
      {"fish_length_m", &water->fish_length_m},
      {"fish_large_m", &water->fish_large_m},
      {"snow", &water->snow},
      {"snow_light", &water->snow_light},
      {"snow_size_m", &water->snow_size_m},
      {"attenuation", &water->attenuation}};
  std::vector<std::string> keys = {"fish", "attenuation_per_m", "seed"};
  for (const auto& [key, value] : floats) keys.push_back(key);
  if (!CheckKeys(node, "water", keys, ctx)) return false;
  double v;
  for (const auto& [key, value] : floats) {
    if (!node[key]) continue;
    if (!ReadDouble(node[key], std::string("water.") + key, &v, ctx)) return false;
    *value = static_cast<float>(v);
  }
  if (node["fish"]) {
    if (!ReadDouble(node["fish"], "water.fish", &v, ctx)) return false;
    water->fish = static_cast<int>(v);
  }
  if (node["seed"]) {
    if (!ReadDouble(node["seed"], "water.seed", &v, ctx)) return false;
    water->seed = static_cast<uint32_t>(v);
  }
  if (node["attenuation_per_m"]) {
    Eigen::Vector3d beta;
    if (!ReadVector<3>(node["attenuation_per_m"], "water.attenuation_per_m", &beta, ctx))
      return false;
    water->attenuation_per_m = beta.cast<float>();
  }
  return true;
}

}  // namespace

bool SetSceneWater(const SceneWater& water, Scene* scene, std::string* error) {
  auto fail = [&](const std::string& message) {
    if (error != nullptr) *error = "scene " + scene->name + ": water." + message;
    return false;
  };
  for (auto [key, value] :
       std::initializer_list<std::pair<const char*, float>>{{"caustics", water.caustics},
                                                            {"snow", water.snow},
                                                            {"snow_light", water.snow_light},
                                                            {"attenuation", water.attenuation}}) {
    if (!(value >= 0.0f)) return fail(std::string(key) + ": expected a strength of 0 or more");
  }
  if (water.snow > 1.0f) return fail("snow: expected a share of cells between 0 and 1");
  if (water.fish < 0 || water.fish > 1000) return fail("fish: expected 0 to 1000 fish");
  if (!(water.caustics_scale_m > 0.0f) || !(water.fish_every_s > 0.0f) ||
      !(water.fish_length_m > 0.0f) || !(water.fish_large_m > 0.0f) ||
      !(water.fish_depth_m > 0.0f) || !(water.snow_size_m > 0.0f)) {
    return fail("caustics_scale_m, fish_every_s, fish_*_m, snow_size_m: expected positive values");
  }
  // Fish already there (a scene set twice) are replaced.
  std::vector<ScenePiece> kept;
  for (const ScenePiece& piece : scene->pieces) {
    if (piece.mover < 0) kept.push_back(piece);
  }
  scene->pieces = std::move(kept);
  scene->movers.clear();
  scene->water = water;
  if (water.fish == 0) return true;
  const std::string fish_texture = "skimage:chelsea.png";
  auto it = std::find(scene->texture_files.begin(), scene->texture_files.end(), fish_texture);
  const int texture = static_cast<int>(it - scene->texture_files.begin());
  if (it == scene->texture_files.end()) {
    scene->texture_files.push_back(fish_texture);
    if (!LoadTextures(scene, "scene " + scene->name, error)) return false;
  }
  AddFish(water, texture, scene);
  return true;
}

void AddBox(const Eigen::Vector3d& base, const Eigen::Vector3d& size, double yaw_rad,
            const ScenePiece& piece, std::vector<ScenePiece>* pieces) {
  const Eigen::Matrix3d r = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector3d ex = r * Eigen::Vector3d(size.x(), 0, 0);
  const Eigen::Vector3d ey = r * Eigen::Vector3d(0, size.y(), 0);
  const Eigen::Vector3d ez(0, 0, size.z());
  const Eigen::Vector3d o = base - ex / 2 - ey / 2;  // bottom corner
  auto face = [&](const Eigen::Vector3d& origin, const Eigen::Vector3d& u,
                  const Eigen::Vector3d& v) {
    ScenePiece p = piece;
    p.shape = ScenePiece::Shape::kParallelogram;
    p.origin = origin;
    p.edge_u = u;
    p.edge_v = v;
    pieces->push_back(p);
  };
  face(o, ex, ez);       // front (−y side)
  face(o + ey, ex, ez);  // back
  face(o, ey, ez);       // left
  face(o + ex, ey, ez);  // right
  face(o + ez, ex, ey);  // top
}

void RandomizeTextureFrames(uint32_t seed, std::vector<ScenePiece>* pieces) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> angle(0.0, 2.0 * kPi), offset(0.0, 10.0);
  for (ScenePiece& piece : *pieces) {
    piece.texture_angle_rad = angle(rng);
    piece.texture_offset_m = Eigen::Vector2d(offset(rng), offset(rng));
  }
}

void UseFisheyeLens(SceneRigSpec* spec) {
  spec->lens = CameraModelType::kFisheyeKb4;
  spec->focal_px = 190.97847715128717 * 1280.0 / 512.0;
  spec->distortion = {0.0034823894022493434, 0.0007150348452162257, -0.0020532361418706202,
                      0.00020293673591811182, 0.0};
}

std::vector<std::string> BuiltinSceneNames() {
  return {"tunnel", "facade", "seabed", "bright-background", "seabed-water"};
}

bool BuiltinScene(std::string_view name, Scene* scene, std::string* error) {
  *scene = Scene();
  if (name == "tunnel") {
    BuildTunnel(scene);
  } else if (name == "facade") {
    BuildFacade(scene);
  } else if (name == "seabed") {
    BuildSeabed(scene);
  } else if (name == "bright-background") {
    BuildBrightBackground(scene);
  } else if (name == "seabed-water") {
    // The seabed under real water: every effect on at its default strength.
    BuildSeabed(scene);
    scene->name = "seabed-water";
    SceneWater water;
    water.caustics = 1.0f;
    water.fish = 6;
    water.snow = 0.3f;
    water.attenuation = 1.0f;
    if (!LoadTextures(scene, "scene seabed-water", error)) return false;
    return SetSceneWater(water, scene, error);
  } else {
    if (error != nullptr) {
      *error = "scene '" + std::string(name) +
               "': not a built-in scene (tunnel, facade, seabed, bright-background, seabed-water) "
               "nor a file";
    }
    return false;
  }
  return LoadTextures(scene, "scene " + std::string(name), error);
}

bool LoadSceneYaml(const std::string& path, Scene* scene, std::string* error) {
  *scene = Scene();
  YamlContext ctx{path, error};
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    return ctx.Fail("file", "cannot be opened");
  } catch (const YAML::Exception& e) {
    return ctx.Fail("line " + std::to_string(e.mark.line + 1), "not valid YAML (" + e.msg + ")");
  }
  try {
    if (!CheckKeys(
            root, "",
            {"name", "textures", "pieces", "light", "path", "rig", "randomize_textures", "water"},
            &ctx)) {
      return false;
    }
    scene->name = root["name"] ? root["name"].as<std::string>() : path;
    if (!root["textures"] || !root["textures"].IsSequence()) {
      return ctx.Fail("textures", "expected a list of image files (or skimage:NAME / opencv:NAME)");
    }
    for (const auto& t : root["textures"]) scene->texture_files.push_back(t.as<std::string>());
    if (!root["pieces"] || !root["pieces"].IsSequence() || root["pieces"].size() == 0) {
      return ctx.Fail("pieces", "expected a non-empty list of quads, triangles or boxes");
    }
    for (size_t i = 0; i < root["pieces"].size(); ++i) {
      if (!ReadPiece(root["pieces"][i], "pieces[" + std::to_string(i) + "]", scene, &ctx))
        return false;
    }
    if (root["randomize_textures"]) {
      RandomizeTextureFrames(root["randomize_textures"].as<uint32_t>(), &scene->pieces);
    }
    if (const YAML::Node light = root["light"]) {
      if (!CheckKeys(light, "light", {"ambient", "background", "haze_beta_per_m", "haze_colour"},
                     &ctx))
        return false;
      double v;
      Eigen::Vector3d c;
      if (light["ambient"]) {
        if (!ReadDouble(light["ambient"], "light.ambient", &v, &ctx)) return false;
        scene->light.ambient = static_cast<float>(v);
      }
      if (light["haze_beta_per_m"]) {
        if (!ReadDouble(light["haze_beta_per_m"], "light.haze_beta_per_m", &v, &ctx)) return false;
        scene->light.haze_beta_per_m = static_cast<float>(v);
      }
      if (light["background"]) {
        if (!ReadVector<3>(light["background"], "light.background", &c, &ctx)) return false;
        scene->light.background = c.cast<float>();
      }
      if (light["haze_colour"]) {
        if (!ReadVector<3>(light["haze_colour"], "light.haze_colour", &c, &ctx)) return false;
        scene->light.haze_colour = c.cast<float>();
      }
    }
    if (const YAML::Node rig = root["rig"]) {
      if (!CheckKeys(rig, "rig",
                     {"width", "height", "focal_px", "pixel_pitch_um", "baseline_m",
                      "convergence_deg", "distortion", "lens", "exposure_us", "rate_hz"},
                     &ctx)) {
        return false;
      }
      // The lens first: it sets focal_px and distortion, which the file may then override.
      if (rig["lens"]) {
        const std::string lens = rig["lens"].IsScalar() ? rig["lens"].Scalar() : "";
        if (lens == "fisheye") {
          UseFisheyeLens(&scene->rig);
        } else if (lens != "pinhole") {
          return ctx.Fail("rig.lens", "expected pinhole or fisheye");
        }
      }
      double v;
      if (rig["width"]) {
        if (!ReadDouble(rig["width"], "rig.width", &v, &ctx)) return false;
        scene->rig.width = static_cast<int>(v);
      }
      if (rig["height"]) {
        if (!ReadDouble(rig["height"], "rig.height", &v, &ctx)) return false;
        scene->rig.height = static_cast<int>(v);
      }
      for (auto [key, value] : std::initializer_list<std::pair<const char*, double*>>{
               {"focal_px", &scene->rig.focal_px},
               {"pixel_pitch_um", &scene->rig.pixel_pitch_um},
               {"baseline_m", &scene->rig.baseline_m},
               {"convergence_deg", &scene->rig.convergence_deg},
               {"exposure_us", &scene->rig.exposure_us},
               {"rate_hz", &scene->rig.rate_hz}}) {
        if (rig[key] && !ReadDouble(rig[key], std::string("rig.") + key, value, &ctx)) return false;
      }
      if (rig["distortion"]) {
        Eigen::Matrix<double, 5, 1> d;
        if (!ReadVector<5>(rig["distortion"], "rig.distortion", &d, &ctx)) return false;
        for (int i = 0; i < 5; ++i) scene->rig.distortion[i] = d[i];
      }
      if (scene->rig.width <= 0 || scene->rig.height <= 0 || scene->rig.width > 2048 ||
          scene->rig.height > 2048) {
        return ctx.Fail("rig.width", "expected a size between 1 and 2048 pixels");
      }
      if (!(scene->rig.focal_px > 0))
        return ctx.Fail("rig.focal_px", "expected a positive focal length");
      if (!(scene->rig.rate_hz > 0)) return ctx.Fail("rig.rate_hz", "expected a positive rate");
    }
    if (!root["path"]) return ctx.Fail("path", "missing (waypoints the rig moves through)");
    if (!ReadPath(root["path"], &scene->path, &ctx)) return false;
    if (const YAML::Node water = root["water"]) {
      if (!ReadWater(water, &scene->water, &ctx)) return false;
    }
  } catch (const YAML::Exception& e) {
    return ctx.Fail("line " + std::to_string(e.mark.line + 1), "unexpected value (" + e.msg + ")");
  }
  if (!LoadTextures(scene, path, error)) return false;
  const SceneWater water = scene->water;
  return SetSceneWater(water, scene, error);
}

bool LoadScene(const std::string& name_or_path, Scene* scene, std::string* error) {
  for (const std::string& name : BuiltinSceneNames()) {
    if (name == name_or_path) return BuiltinScene(name, scene, error);
  }
  if (name_or_path.find('/') == std::string::npos && name_or_path.find('.') == std::string::npos) {
    return BuiltinScene(name_or_path, scene, error);  // reports the unknown name
  }
  return LoadSceneYaml(name_or_path, scene, error);
}

}  // namespace fathom
