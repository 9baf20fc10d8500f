#include "drivers/virtual/renderer.h"

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

namespace fathom {
namespace {

constexpr int kTile = 16;   // pixels per fine tile side
constexpr int kCoarse = 8;  // fine tiles per coarse tile side
constexpr float kNearM = 0.01f;
constexpr float kPi = 3.14159265358979f;

// 65536 standard-normal samples, drawn once; pixels index them through a hash, which is far
// cheaper than drawing a Gaussian per pixel and still reproducible from the seed.
const std::vector<float>& NormalTable() {
  static const std::vector<float> table = [] {
    std::vector<float> values(65536);
    std::mt19937 rng(12345);
    std::normal_distribution<float> normal(0.0f, 1.0f);
    for (float& v : values) v = normal(rng);
    return values;
  }();
  return table;
}

inline uint32_t Hash(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}

inline float Dot(const float* a, const float* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// Bilinear sample of one mip level with wrap-around; s, t in level-0 texels.
inline void SampleBilinear(const Texture& texture, int level, float s, float t, float* rgb) {
  const int log2 = texture.log2_size() - level;
  const int mask = (1 << log2) - 1;
  const float scale = 1.0f / static_cast<float>(1 << level);
  const float sl = s * scale - 0.5f, tl = t * scale - 0.5f;
  const float fs = std::floor(sl), ft = std::floor(tl);
  const float ax = sl - fs, ay = tl - ft;
  const int x0 = static_cast<int>(fs) & mask, y0 = static_cast<int>(ft) & mask;
  const int x1 = (x0 + 1) & mask, y1 = (y0 + 1) & mask;
  const uint32_t* texels = texture.level(level);
  const uint32_t a = texels[(y0 << log2) + x0], b = texels[(y0 << log2) + x1];
  const uint32_t c = texels[(y1 << log2) + x0], d = texels[(y1 << log2) + x1];
  const float wa = (1 - ax) * (1 - ay), wb = ax * (1 - ay), wc = (1 - ax) * ay, wd = ax * ay;
  for (int ch = 0; ch < 3; ++ch) {
    const int shift = 8 * ch;
    rgb[ch] = wa * static_cast<float>((a >> shift) & 0xff) +
              wb * static_cast<float>((b >> shift) & 0xff) +
              wc * static_cast<float>((c >> shift) & 0xff) +
              wd * static_cast<float>((d >> shift) & 0xff);
  }
}

// Luminance of a linear RGB triple (the Mono8 sensor's response).
inline float Luma(const Eigen::Vector3f& rgb) {
  return 0.299f * rgb[0] + 0.587f * rgb[1] + 0.114f * rgb[2];
}

// floor(log2(x)) for a normal positive float, from its exponent bits.
inline int FloorLog2(float x) {
  uint32_t bits;
  std::memcpy(&bits, &x, sizeof bits);
  return static_cast<int>((bits >> 23) & 0xffu) - 127;
}

// Bilinear sample of the luminance of one mip level (see SampleBilinear).
inline float SampleBilinearLuma(const Texture& texture, int level, float s, float t) {
  const int log2 = texture.log2_size() - level;
  const int mask = (1 << log2) - 1;
  const float scale = 1.0f / static_cast<float>(1 << level);
  const float sl = s * scale - 0.5f, tl = t * scale - 0.5f;
  const float fs = std::floor(sl), ft = std::floor(tl);
  const float ax = sl - fs, ay = tl - ft;
  const int x0 = static_cast<int>(fs) & mask, y0 = static_cast<int>(ft) & mask;
  const int x1 = (x0 + 1) & mask, y1 = (y0 + 1) & mask;
  const uint8_t* texels = texture.luma(level);
  const float a = texels[(y0 << log2) + x0], b = texels[(y0 << log2) + x1];
  const float c = texels[(y1 << log2) + x0], d = texels[(y1 << log2) + x1];
  const float top = a + ax * (b - a), bottom = c + ax * (d - c);
  return top + ay * (bottom - top);
}

}  // namespace

struct CameraRenderer::FramePiece {
  float n[3], d;    // plane n·p = d in the camera frame, n unit
  float ua[3], a0;  // α = ua·p + a0 (first edge parameter)
  float va[3], b0;  // β = va·p + b0
  float ts[3], s0;  // texture column in level-0 texels
  float tt[3], t0;  // texture row
  float tint[3];
  float tint_luma;
  float inv_texel;
  float centre[3], radius, distance;  // bounding sphere (centre as a unit direction)
  float gamma, cos_gamma, sin_gamma;  // its angular radius
  float near;                         // no point of the piece is closer than this
  bool triangle;
  bool contains_camera;
  const Texture* texture;
};

CameraRenderer::CameraRenderer(std::shared_ptr<const Scene> scene, const CameraModel& camera)
    : scene_(std::move(scene)), camera_(camera) {
  const int w = camera_.width, h = camera_.height;
  bearings_.resize(static_cast<size_t>(w) * h * 3);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      Eigen::Vector3d bearing;
      float* out = &bearings_[(static_cast<size_t>(y) * w + x) * 3];
      if (camera_.Unproject(Eigen::Vector2d(x, y), &bearing) && std::isfinite(bearing.z())) {
        bearing.normalize();
        out[0] = static_cast<float>(bearing.x());
        out[1] = static_cast<float>(bearing.y());
        out[2] = static_cast<float>(bearing.z());
      } else {
        out[0] = out[1] = out[2] = nan;
      }
    }
  }
  pixel_angle_rad_ = static_cast<float>(1.0 / std::max(camera_.fx, camera_.fy));
  BuildTiles();
  frame_pieces_.resize(scene_->pieces.size());
  coarse_candidates_.reserve(scene_->pieces.size());
  candidates_.reserve(scene_->pieces.size());
}

CameraRenderer::~CameraRenderer() = default;

void CameraRenderer::BuildTiles() {
  const int w = camera_.width, h = camera_.height;
  tiles_x_ = (w + kTile - 1) / kTile;
  tiles_y_ = (h + kTile - 1) / kTile;
  tiles_.resize(static_cast<size_t>(tiles_x_) * tiles_y_);
  for (int ty = 0; ty < tiles_y_; ++ty) {
    for (int tx = 0; tx < tiles_x_; ++tx) {
      Tile& tile = tiles_[static_cast<size_t>(ty) * tiles_x_ + tx];
      tile.x0 = tx * kTile;
      tile.y0 = ty * kTile;
      tile.x1 = std::min(w, tile.x0 + kTile);
      tile.y1 = std::min(h, tile.y0 + kTile);
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (int y = tile.y0; y < tile.y1; ++y) {
        for (int x = tile.x0; x < tile.x1; ++x) {
          const float* b = &bearings_[(static_cast<size_t>(y) * w + x) * 3];
          if (std::isfinite(b[2])) sum += Eigen::Vector3d(b[0], b[1], b[2]);
        }
      }
      if (sum.norm() < 1e-9) {  // no pixel of this tile sees anything
        tile.axis[0] = tile.axis[1] = 0.0f;
        tile.axis[2] = 1.0f;
        tile.half = 0.0f;
        tile.cos_half = 2.0f;  // never a candidate
        tile.sin_half = 0.0f;
        continue;
      }
      const Eigen::Vector3d axis = sum.normalized();
      double half = 0.0;
      for (int y = tile.y0; y < tile.y1; ++y) {
        for (int x = tile.x0; x < tile.x1; ++x) {
          const float* b = &bearings_[(static_cast<size_t>(y) * w + x) * 3];
          if (!std::isfinite(b[2])) continue;
          const double c = std::clamp(axis.dot(Eigen::Vector3d(b[0], b[1], b[2])), -1.0, 1.0);
          half = std::max(half, std::acos(c));
        }
      }
      half += 2.0 * pixel_angle_rad_;
      for (int k = 0; k < 3; ++k) tile.axis[k] = static_cast<float>(axis[k]);
      tile.half = static_cast<float>(half);
      tile.cos_half = static_cast<float>(std::cos(half));
      tile.sin_half = static_cast<float>(std::sin(half));
    }
  }
  coarse_x_ = (tiles_x_ + kCoarse - 1) / kCoarse;
  coarse_y_ = (tiles_y_ + kCoarse - 1) / kCoarse;
  coarse_.resize(static_cast<size_t>(coarse_x_) * coarse_y_);
  for (int cy = 0; cy < coarse_y_; ++cy) {
    for (int cx = 0; cx < coarse_x_; ++cx) {
      Tile& coarse = coarse_[static_cast<size_t>(cy) * coarse_x_ + cx];
      coarse.x0 = cx * kCoarse;  // in fine-tile units
      coarse.y0 = cy * kCoarse;
      coarse.x1 = std::min(tiles_x_, coarse.x0 + kCoarse);
      coarse.y1 = std::min(tiles_y_, coarse.y0 + kCoarse);
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (int ty = coarse.y0; ty < coarse.y1; ++ty) {
        for (int tx = coarse.x0; tx < coarse.x1; ++tx) {
          const Tile& t = tiles_[static_cast<size_t>(ty) * tiles_x_ + tx];
          if (t.cos_half <= 1.0f) sum += Eigen::Vector3d(t.axis[0], t.axis[1], t.axis[2]);
        }
      }
      if (sum.norm() < 1e-9) {
        coarse.axis[0] = coarse.axis[1] = 0.0f;
        coarse.axis[2] = 1.0f;
        coarse.half = 0.0f;
        coarse.cos_half = 2.0f;
        coarse.sin_half = 0.0f;
        continue;
      }
      const Eigen::Vector3d axis = sum.normalized();
      double half = 0.0;
      for (int ty = coarse.y0; ty < coarse.y1; ++ty) {
        for (int tx = coarse.x0; tx < coarse.x1; ++tx) {
          const Tile& t = tiles_[static_cast<size_t>(ty) * tiles_x_ + tx];
          if (t.cos_half > 1.0f) continue;
          const double c =
              std::clamp(axis.dot(Eigen::Vector3d(t.axis[0], t.axis[1], t.axis[2])), -1.0, 1.0);
          half = std::max(half, std::acos(c) + t.half);
        }
      }
      half = std::min(half, static_cast<double>(kPi));
      for (int k = 0; k < 3; ++k) coarse.axis[k] = static_cast<float>(axis[k]);
      coarse.half = static_cast<float>(half);
      coarse.cos_half = static_cast<float>(std::cos(half));
      coarse.sin_half = static_cast<float>(std::sin(half));
    }
  }
}

void CameraRenderer::PreparePieces(const Rigid3d& world_from_cam) {
  const Rigid3d cam_from_world = world_from_cam.Inverse();
  const Eigen::Matrix3d r = cam_from_world.RotationMatrix();
  for (size_t i = 0; i < scene_->pieces.size(); ++i) {
    const ScenePiece& piece = scene_->pieces[i];
    FramePiece& fp = frame_pieces_[i];
    const Eigen::Vector3d o = cam_from_world * piece.origin;
    const Eigen::Vector3d u = r * piece.edge_u, v = r * piece.edge_v;
    const Eigen::Vector3d n = u.cross(v).normalized();
    const Eigen::Vector3d ua = v.cross(n) / u.dot(v.cross(n));
    const Eigen::Vector3d va = n.cross(u) / v.dot(n.cross(u));
    // Texture axes in the plane: e1 along u, e2 = n × e1, turned by the piece's angle.
    const Eigen::Vector3d e1 = u.normalized(), e2 = n.cross(e1);
    const double c = std::cos(piece.texture_angle_rad), s = std::sin(piece.texture_angle_rad);
    const double inv_texel = 1.0 / piece.texel_m;
    const Eigen::Vector3d ts = (c * e1 - s * e2) * inv_texel;
    const Eigen::Vector3d tt = (s * e1 + c * e2) * inv_texel;
    for (int k = 0; k < 3; ++k) {
      fp.n[k] = static_cast<float>(n[k]);
      fp.ua[k] = static_cast<float>(ua[k]);
      fp.va[k] = static_cast<float>(va[k]);
      fp.ts[k] = static_cast<float>(ts[k]);
      fp.tt[k] = static_cast<float>(tt[k]);
      fp.tint[k] = piece.tint[k] * scene_->light.ambient / 255.0f;
    }
    fp.tint_luma = Luma(piece.tint) * scene_->light.ambient / 255.0f;
    fp.d = static_cast<float>(n.dot(o));
    fp.a0 = static_cast<float>(-ua.dot(o));
    fp.b0 = static_cast<float>(-va.dot(o));
    fp.s0 = static_cast<float>(-ts.dot(o) + piece.texture_offset_m.x() * inv_texel);
    fp.t0 = static_cast<float>(-tt.dot(o) + piece.texture_offset_m.y() * inv_texel);
    fp.inv_texel = static_cast<float>(inv_texel);
    fp.triangle = piece.shape == ScenePiece::Shape::kTriangle;
    fp.texture = scene_->textures[piece.texture].get();
    const Eigen::Vector3d centre =
        fp.triangle ? Eigen::Vector3d(o + (u + v) / 3.0) : Eigen::Vector3d(o + (u + v) / 2.0);
    double radius = (o - centre).norm();
    radius = std::max(radius, (o + u - centre).norm());
    radius = std::max(radius, (o + v - centre).norm());
    if (!fp.triangle) radius = std::max(radius, (o + u + v - centre).norm());
    radius += 1e-3;
    const double distance = centre.norm();
    for (int k = 0; k < 3; ++k)
      fp.centre[k] = static_cast<float>(centre[k] / std::max(distance, 1e-9));
    fp.radius = static_cast<float>(radius);
    fp.distance = static_cast<float>(distance);
    fp.contains_camera = distance <= radius;
    fp.near = static_cast<float>(std::max(0.0, distance - radius));
    fp.gamma = fp.contains_camera ? kPi : static_cast<float>(std::asin(radius / distance));
    fp.cos_gamma = std::cos(fp.gamma);
    fp.sin_gamma = std::sin(fp.gamma);
  }
}

void CameraRenderer::RenderRadiance(const Rigid3d& world_from_cam, float weight, bool accumulate,
                                    float* rgb, bool luminance_only) {
  PreparePieces(world_from_cam);
  if (luminance_only) {
    RenderTiles<1>(weight, accumulate, rgb);
  } else {
    RenderTiles<3>(weight, accumulate, rgb);
  }
}

template <int kChannels>
void CameraRenderer::RenderTiles(float weight, bool accumulate, float* rgb) {
  const int w = camera_.width;
  const SceneLight& light = scene_->light;
  const float haze_beta = light.haze_beta_per_m;
  float background[3], haze[3];
  if (kChannels == 1) {
    background[0] = Luma(light.background) * weight;
    haze[0] = Luma(light.haze_colour) * weight;
  } else {
    for (int k = 0; k < 3; ++k) {
      background[k] = light.background[k] * weight;
      haze[k] = light.haze_colour[k] * weight;
    }
  }
  auto overlaps = [](const Tile& tile, const FramePiece& fp) {
    if (fp.contains_camera) return true;
    if (tile.half + fp.gamma >= kPi) return true;
    return Dot(tile.axis, fp.centre) >= tile.cos_half * fp.cos_gamma - tile.sin_half * fp.sin_gamma;
  };
  const size_t n_pieces = frame_pieces_.size();
  for (const Tile& coarse : coarse_) {
    coarse_candidates_.clear();
    if (coarse.cos_half <= 1.0f) {
      for (size_t i = 0; i < n_pieces; ++i) {
        if (overlaps(coarse, frame_pieces_[i])) {
          coarse_candidates_.push_back(static_cast<uint32_t>(i));
        }
      }
    }
    for (int ty = coarse.y0; ty < coarse.y1; ++ty) {
      for (int tx = coarse.x0; tx < coarse.x1; ++tx) {
        const Tile& tile = tiles_[static_cast<size_t>(ty) * tiles_x_ + tx];
        candidates_.clear();
        if (tile.cos_half <= 1.0f) {
          for (uint32_t i : coarse_candidates_) {
            if (overlaps(tile, frame_pieces_[i])) candidates_.push_back(i);
          }
          // Nearest first, so that a pixel stops as soon as its hit is nearer than anything
          // left (looking down a corridor, the wall pieces behind the first are skipped).
          std::sort(candidates_.begin(), candidates_.end(), [this](uint32_t a, uint32_t b) {
            return frame_pieces_[a].near < frame_pieces_[b].near;
          });
        }
        const uint32_t* candidates = candidates_.data();
        const size_t n_candidates = candidates_.size();
        for (int y = tile.y0; y < tile.y1; ++y) {
          for (int x = tile.x0; x < tile.x1; ++x) {
            const size_t index = static_cast<size_t>(y) * w + x;
            const float* b = &bearings_[index * 3];
            float* out = &rgb[index * kChannels];
            float value[kChannels];
            if (!std::isfinite(b[2])) {
              for (int k = 0; k < kChannels; ++k) value[k] = 0.0f;
            } else {
              float best_t = std::numeric_limits<float>::infinity(), best_denom = 0.0f;
              const FramePiece* best = nullptr;
              for (size_t c = 0; c < n_candidates; ++c) {
                const FramePiece& fp = frame_pieces_[candidates[c]];
                if (fp.near >= best_t) break;
                const float denom = Dot(fp.n, b);
                if (std::fabs(denom) < 1e-7f) continue;
                const float t = fp.d / denom;
                if (!(t > kNearM && t < best_t)) continue;
                const float p[3] = {t * b[0], t * b[1], t * b[2]};
                const float alpha = Dot(fp.ua, p) + fp.a0;
                const float beta = Dot(fp.va, p) + fp.b0;
                if (alpha < 0.0f || beta < 0.0f) continue;
                if (fp.triangle ? alpha + beta > 1.0f : (alpha > 1.0f || beta > 1.0f)) continue;
                best_t = t;
                best_denom = denom;
                best = &fp;
              }
              if (best == nullptr) {
                for (int k = 0; k < kChannels; ++k) value[k] = background[k];
              } else {
                const float p[3] = {best_t * b[0], best_t * b[1], best_t * b[2]};
                const float s = Dot(best->ts, p) + best->s0;
                const float tc = Dot(best->tt, p) + best->t0;
                // Pixel footprint on the surface in texels (geometric mean of the foreshortened
                // and the unforeshortened axis) picks the mip level: round(log2(footprint)).
                const float footprint =
                    best_t * pixel_angle_rad_ * best->inv_texel / std::sqrt(std::fabs(best_denom));
                int level = 0;
                if (footprint > 1.41421356f) {
                  level = std::min(FloorLog2(footprint * 1.41421356f), best->texture->levels() - 1);
                }
                if (kChannels == 1) {
                  value[0] =
                      SampleBilinearLuma(*best->texture, level, s, tc) * best->tint_luma * weight;
                } else {
                  float texel[3];
                  SampleBilinear(*best->texture, level, s, tc, texel);
                  for (int k = 0; k < kChannels; ++k) value[k] = texel[k] * best->tint[k] * weight;
                }
                if (haze_beta > 0.0f) {
                  const float transmission = std::exp(-haze_beta * best_t);
                  for (int k = 0; k < kChannels; ++k) {
                    value[k] = value[k] * transmission + haze[k] * (1.0f - transmission);
                  }
                }
              }
            }
            if (accumulate) {
              for (int k = 0; k < kChannels; ++k) out[k] += value[k];
            } else {
              for (int k = 0; k < kChannels; ++k) out[k] = value[k];
            }
          }
        }
      }
    }
  }
}

bool CameraRenderer::CastRay(const Rigid3d& world_from_cam, const Eigen::Vector3d& bearing_cam,
                             double* distance_m, int* piece_index) const {
  const Eigen::Vector3d origin = world_from_cam.translation();
  const Eigen::Vector3d dir = world_from_cam.rotation() * bearing_cam.normalized();
  double best = std::numeric_limits<double>::infinity();
  int best_index = -1;
  for (size_t i = 0; i < scene_->pieces.size(); ++i) {
    const ScenePiece& piece = scene_->pieces[i];
    Eigen::Matrix3d a;
    a << piece.edge_u, piece.edge_v, -dir;
    const Eigen::FullPivLU<Eigen::Matrix3d> lu(a);
    if (!lu.isInvertible()) continue;
    const Eigen::Vector3d x = lu.solve(origin - piece.origin);  // α, β, t
    if (x.z() <= kNearM || x.z() >= best || x.x() < 0.0 || x.y() < 0.0) continue;
    if (piece.shape == ScenePiece::Shape::kTriangle ? x.x() + x.y() > 1.0
                                                    : (x.x() > 1.0 || x.y() > 1.0)) {
      continue;
    }
    best = x.z();
    best_index = static_cast<int>(i);
  }
  if (best_index < 0) return false;
  *distance_m = best;
  if (piece_index != nullptr) *piece_index = best_index;
  return true;
}

RigRenderer::RigRenderer(std::shared_ptr<const Scene> scene, const SensorModel& sensor, int width,
                         int height)
    : scene_(std::move(scene)), sensor_(sensor) {
  std::string error;
  if (!path_.Build(scene_->path, &error)) {
    // A scene's path is validated when the scene is loaded; a hand-made scene with a broken
    // path gets a still rig at the origin rather than a crash.
    PathSpec still;
    still.waypoints = {Eigen::Vector3d::Zero(), Eigen::Vector3d(0.0, 0.0, 1e-3)};
    path_.Build(still, &error);
  }
  geometry_ = MakeRigGeometry(scene_->rig, width, height);
  for (int i = 0; i < 2; ++i) {
    cameras_[i] = std::make_unique<CameraRenderer>(scene_, geometry_.calibration.cameras[i]);
  }
  for (int i = 0; i < 2; ++i) {
    const CameraModel& c = cameras_[i]->camera();
    radiance_[i].assign(static_cast<size_t>(c.width) * c.height * 3, 0.0f);
  }
}

void RigRenderer::SetResolution(int index, int width, int height) {
  const CameraModel& current = cameras_[index]->camera();
  if (current.width == width && current.height == height) return;
  const CameraModel base = MakeRigGeometry(scene_->rig).calibration.cameras[index];
  cameras_[index] = std::make_unique<CameraRenderer>(scene_, ScaleCamera(base, width, height));
  radiance_[index].assign(static_cast<size_t>(width) * height * 3, 0.0f);
}

RigCalibration RigRenderer::Calibration() const {
  RigCalibration calibration = geometry_.calibration;
  for (int i = 0; i < 2; ++i) calibration.cameras[i] = cameras_[i]->camera();
  return calibration;
}

Rigid3d RigRenderer::WorldFromCam(int index, double t_s) const {
  return path_.WorldFromRig(t_s) * geometry_.rig_from_cam[index];
}

int RigRenderer::SubframesForBlur(double blur_px) {
  if (!(blur_px >= 0.5)) return 1;
  return std::clamp(static_cast<int>(std::ceil(2.0 * blur_px)), 2, 48);
}

double RigRenderer::BlurPixels(int index, double t_s, double exposure_us) const {
  const CameraModel& camera = cameras_[index]->camera();
  const double half = exposure_us * 0.5e-6;
  const Rigid3d world_from_cam = WorldFromCam(index, t_s);
  const Rigid3d start_from_world = WorldFromCam(index, t_s - half).Inverse();
  const Rigid3d end_from_world = WorldFromCam(index, t_s + half).Inverse();
  double blur = 0.0;
  for (double fy : {0.1, 0.5, 0.9}) {
    for (double fx : {0.1, 0.5, 0.9}) {
      Eigen::Vector3d bearing;
      if (!camera.Unproject(Eigen::Vector2d(fx * camera.width, fy * camera.height), &bearing)) {
        continue;
      }
      double distance = 0.0;
      if (!cameras_[index]->CastRay(world_from_cam, bearing, &distance)) distance = 50.0;
      const Eigen::Vector3d world = world_from_cam * (bearing.normalized() * distance);
      Eigen::Vector2d a, b;
      if (camera.Project(start_from_world * world, &a) &&
          camera.Project(end_from_world * world, &b)) {
        blur = std::max(blur, (a - b).norm());
      }
    }
  }
  return blur;
}

void RigRenderer::Render(int index, double t_s, const ExposureSettings& settings,
                         uint64_t noise_seed, uint8_t* out, int stride) {
  CameraRenderer& renderer = *cameras_[index];
  const CameraModel& camera = renderer.camera();
  std::vector<float>& radiance = radiance_[index];
  const double exposure_s = settings.exposure_us * 1e-6;
  const int k_frames = SubframesForBlur(BlurPixels(index, t_s, settings.exposure_us));
  const bool mono = settings.format == PixelFormat::kMono8;
  for (int k = 0; k < k_frames; ++k) {
    const double t = t_s + ((k + 0.5) / k_frames - 0.5) * exposure_s;
    renderer.RenderRadiance(WorldFromCam(index, t), 1.0f / static_cast<float>(k_frames), k > 0,
                            radiance.data(), mono);
  }

  // Sensor: radiance → electrons → noise → full well → gain → 8 bits.
  const std::vector<float>& normal = NormalTable();
  const uint32_t seed =
      Hash(static_cast<uint32_t>(noise_seed) ^
           Hash(static_cast<uint32_t>(noise_seed >> 32) + 0x9e3779b9u * (index + 1)));
  const float electrons_per_radiance =
      static_cast<float>(sensor_.electrons_per_radiance_us * settings.exposure_us);
  const float full_well = static_cast<float>(sensor_.full_well_e);
  const float read_variance = static_cast<float>(sensor_.read_noise_e * sensor_.read_noise_e);
  const float dn_per_electron =
      static_cast<float>(255.0 / sensor_.full_well_e * std::pow(10.0, settings.gain_db / 20.0) *
                         sensor_.gain_mismatch[index]);
  const float vignetting = static_cast<float>(sensor_.vignetting);
  const bool noise = sensor_.noise;
  const int w = camera.width, h = camera.height;
  auto to_dn = [&](float value, float vig, uint32_t pixel) -> uint8_t {
    float e = value * electrons_per_radiance * vig;
    if (noise) {
      const float sigma = std::sqrt(std::max(e, 0.0f) + read_variance);
      e += sigma * normal[Hash(pixel ^ seed) & 0xffffu];
    }
    e = std::clamp(e, 0.0f, full_well);
    const float dn = e * dn_per_electron + 0.5f;
    return static_cast<uint8_t>(std::min(dn, 255.0f));
  };
  const float* bearings = renderer.bearings();
  for (int y = 0; y < h; ++y) {
    uint8_t* row = out + static_cast<ptrdiff_t>(y) * stride;
    for (int x = 0; x < w; ++x) {
      const size_t i = static_cast<size_t>(y) * w + x;
      const float* rgb = &radiance[i * (mono ? 1 : 3)];
      const float z = std::max(bearings[i * 3 + 2], 0.0f);
      const float z2 = z * z;
      const float vig = std::isfinite(z) ? 1.0f - vignetting * (1.0f - z2 * z2) : 0.0f;
      const uint32_t pixel = static_cast<uint32_t>(i) * 3u;
      switch (settings.format) {
        case PixelFormat::kMono8:
          row[x] = to_dn(rgb[0], vig, pixel);  // luminance, rendered as such
          break;
        case PixelFormat::kRgb8:
        case PixelFormat::kBgr8: {
          const bool bgr = settings.format == PixelFormat::kBgr8;
          for (int c = 0; c < 3; ++c)
            row[3 * x + (bgr ? 2 - c : c)] = to_dn(rgb[c], vig, pixel + c);
          break;
        }
        default: {  // Bayer: which colour this photosite sees
          int channel;
          const int xo = x & 1, yo = y & 1;
          switch (settings.format) {
            case PixelFormat::kBayerGR8:
              channel = (xo == yo) ? 1 : (yo == 0 ? 0 : 2);
              break;
            case PixelFormat::kBayerGB8:
              channel = (xo == yo) ? 1 : (yo == 0 ? 2 : 0);
              break;
            case PixelFormat::kBayerBG8:
              channel = (xo != yo) ? 1 : (yo == 0 ? 2 : 0);
              break;
            default:
              channel = (xo != yo) ? 1 : (yo == 0 ? 0 : 2);
              break;  // RG
          }
          row[x] = to_dn(rgb[channel], vig, pixel);
          break;
        }
      }
    }
  }
}

Image RigRenderer::Render(int index, double t_s, const ExposureSettings& settings,
                          uint64_t noise_seed) {
  Image image = Image::Allocate(width(index), height(index), settings.format);
  Render(index, t_s, settings, noise_seed, image.data(), image.stride());
  return image;
}

}  // namespace fathom
