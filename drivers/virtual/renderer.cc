#include "drivers/virtual/renderer.h"

#include "drivers/virtual/water.h"

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <thread>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

// The vectorised pixel loops get an AVX2 clone next to the baseline one, picked at load time
// (GCC/Clang function multiversioning). AVX2 alone implies no FMA, so no product is fused and
// both clones give the same bits.
#if defined(__x86_64__) && defined(__GNUC__) && defined(__ELF__)
#define FATHOM_VECTOR_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define FATHOM_VECTOR_CLONES
#endif

namespace fathom {
namespace {

constexpr int kTile = 16;   // pixels per fine tile side
constexpr int kCoarse = 8;  // fine tiles per coarse tile side
constexpr float kNearM = 0.01f;
constexpr float kPi = 3.14159265358979f;

inline uint32_t Hash(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}

// floor(x) for |x| < 2³¹, without the libm call that x86-64's baseline (no SSE4.1) needs.
inline int FloorToInt(float x) {
  const int i = static_cast<int>(x);
  return i - (static_cast<float>(i) > x);
}

// floor(x) for |x| < 2²², and x − floor(x) in `fraction`, from the bits of x + 1.5·2²³ (which
// rounds x to an integer in the mantissa): the same values as FloorToInt, but with no float to
// int conversion, so it vectorises under a select and any input (NaN, inf) is defined.
inline int32_t FloorBits(float x, float* fraction) {
  constexpr float kMagic = 12582912.0f;  // 1.5 · 2²³
  const float rounded = x + kMagic;
  int32_t bits;
  std::memcpy(&bits, &rounded, sizeof bits);
  const float nearest = rounded - kMagic;
  const int32_t down = nearest > x ? 1 : 0;
  const int32_t floor = bits - 0x4b400000 - down;
  *fraction = x - (nearest - static_cast<float>(down));
  return floor;
}

inline float Dot(const float* a, const float* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// The four texels (indices into one mip level, with wrap-around) and the fractions of a
// bilinear sample; from the sample's position in that level's texels, split into its floor
// (`is`, `it`) and fraction (`ax`, `ay`) by the vectorised surface pass.
struct BilinearTaps {
  int a, b, c, d;  // (x0, y0), (x1, y0), (x0, y1), (x1, y1)
  float ax, ay;
};
inline BilinearTaps TapsAt(int log2_size, int level, int is, int it, float ax, float ay) {
  const int log2 = log2_size - level;
  const int mask = (1 << log2) - 1;
  const int x0 = is & mask, y0 = it & mask;
  const int x1 = (x0 + 1) & mask, y1 = (y0 + 1) & mask;
  return {(y0 << log2) + x0, (y0 << log2) + x1, (y1 << log2) + x0, (y1 << log2) + x1, ax, ay};
}

// Bilinear sample of packed RGBA texels. `rgb` gets 4 floats (the fourth is alpha × weights,
// unused). With SSE2 the four channels go through one vector; the arithmetic (each product,
// then the sums in the order a, b, c, d) is the scalar path's, so the pixels do not depend on
// which one is compiled.
inline void SampleBilinear(const uint32_t* texels, const BilinearTaps& k, float* rgb) {
  const float ax = k.ax, ay = k.ay;
  const uint32_t a = texels[k.a], b = texels[k.b];
  const uint32_t c = texels[k.c], d = texels[k.d];
  const float wa = (1 - ax) * (1 - ay), wb = ax * (1 - ay), wc = (1 - ax) * ay, wd = ax * ay;
#if defined(__SSE2__)
  const __m128i zero = _mm_setzero_si128();
  const auto channels = [zero](uint32_t texel) {
    const __m128i bytes = _mm_cvtsi32_si128(static_cast<int>(texel));
    return _mm_cvtepi32_ps(_mm_unpacklo_epi16(_mm_unpacklo_epi8(bytes, zero), zero));
  };
  __m128 sum = _mm_add_ps(_mm_mul_ps(_mm_set1_ps(wa), channels(a)),
                          _mm_mul_ps(_mm_set1_ps(wb), channels(b)));
  sum = _mm_add_ps(sum, _mm_mul_ps(_mm_set1_ps(wc), channels(c)));
  sum = _mm_add_ps(sum, _mm_mul_ps(_mm_set1_ps(wd), channels(d)));
  _mm_storeu_ps(rgb, sum);
#else
  for (int ch = 0; ch < 4; ++ch) {
    const int shift = 8 * ch;
    rgb[ch] = wa * static_cast<float>((a >> shift) & 0xff) +
              wb * static_cast<float>((b >> shift) & 0xff) +
              wc * static_cast<float>((c >> shift) & 0xff) +
              wd * static_cast<float>((d >> shift) & 0xff);
  }
#endif
}

// Bilinear sample of a level stored one byte a texel: the luminance (Mono8) or one colour
// channel (a Bayer mosaic).
inline float SampleBilinearByte(const uint8_t* bytes, const BilinearTaps& k) {
  const float a = bytes[k.a], b = bytes[k.b];
  const float c = bytes[k.c], d = bytes[k.d];
  const float top = a + k.ax * (b - a), bottom = c + k.ax * (d - c);
  return top + k.ay * (bottom - top);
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

// The bearing of `pixel` of a pinhole camera by Newton steps on its projection of (x, y, 1),
// starting from `xy` (a neighbouring pixel's solution), which it updates; false (use
// CameraModel::Unproject) when it does not converge to 1e-9 px within a few steps.
bool UnprojectFrom(const CameraModel& camera, const Eigen::Vector2d& pixel, Eigen::Vector2d* xy,
                   Eigen::Vector3d* bearing) {
  Eigen::Vector2d p = *xy;
  for (int iter = 0; iter < 6; ++iter) {
    Eigen::Vector2d projected;
    Eigen::Matrix<double, 2, 3> jacobian;
    if (!camera.Project(Eigen::Vector3d(p.x(), p.y(), 1.0), &projected, &jacobian)) return false;
    const Eigen::Vector2d r = projected - pixel;
    if (r.squaredNorm() < 1e-18) {
      *xy = p;
      *bearing = Eigen::Vector3d(p.x(), p.y(), 1.0);
      return true;
    }
    p -= jacobian.leftCols<2>().inverse() * r;
    if (!p.allFinite()) return false;
  }
  return false;
}

}  // namespace

struct CameraRenderer::FramePiece {
  float n[3], d;    // plane n·p = d in the camera frame, n unit
  float ua[3], a0;  // α = ua·p + a0 (first edge parameter)
  float va[3], b0;  // β = va·p + b0
  float ts[3], s0;  // texture column in level-0 texels
  float tt[3], t0;  // texture row
  float tint[3];
  float tint_luma;  // follows tint: the shading loads tint[0..2] and it as one vector
  float inv_texel;
  float sum_max;  // α + β ≤ sum_max: 1 for a triangle, 2 (no constraint) for a parallelogram
  float corner[4][3];
  int corners;
  float near;  // no point of the piece is closer to the camera than this
  const Texture* texture;
};

namespace {

// Pixels of a fine tile, padded: the tile-major bearing arrays hold kTile² entries a tile.
constexpr int kTilePixels = kTile * kTile;

}  // namespace

CameraRenderer::CameraRenderer(std::shared_ptr<const Scene> scene, const CameraModel& camera)
    : scene_(std::move(scene)), camera_(camera) {
  const int w = camera_.width, h = camera_.height;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  tiles_x_ = (w + kTile - 1) / kTile;
  tiles_y_ = (h + kTile - 1) / kTile;
  const size_t n_tiles = static_cast<size_t>(tiles_x_) * tiles_y_;
  bearings_.assign(n_tiles * 3 * kTilePixels, nan);
  cos4_.assign(static_cast<size_t>(w) * h, nan);
  distances_.assign(static_cast<size_t>(w) * h, 0.0f);
  piece_ids_.assign(static_cast<size_t>(w) * h, -1);
  for (int y = 0; y < h; ++y) {
    // A pinhole camera's rays are found by Newton steps on the projection, started from the
    // previous pixel's solution (two or three steps instead of Unproject's dozen from the
    // distorted point): the rig's start-up is mostly this loop.
    Eigen::Vector2d previous(0.0, 0.0);
    bool warm = false;
    for (int x = 0; x < w; ++x) {
      Eigen::Vector3d bearing;
      const Eigen::Vector2d pixel(x, y);
      if (!(warm && UnprojectFrom(camera_, pixel, &previous, &bearing))) {
        if (!camera_.Unproject(pixel, &bearing) || !std::isfinite(bearing.z())) {
          warm = false;
          continue;
        }
        warm = camera_.type == CameraModelType::kPinholeRadtan && bearing.z() > 0.0;
        if (warm) previous = bearing.head<2>() / bearing.z();
      }
      bearing.normalize();
      const size_t tile = static_cast<size_t>(y / kTile) * tiles_x_ + x / kTile;
      float* b = &bearings_[tile * 3 * kTilePixels + (y % kTile) * kTile + x % kTile];
      b[0] = static_cast<float>(bearing.x());
      b[kTilePixels] = static_cast<float>(bearing.y());
      b[2 * kTilePixels] = static_cast<float>(bearing.z());
      const float z = std::max(static_cast<float>(bearing.z()), 0.0f);
      cos4_[static_cast<size_t>(y) * w + x] = z * z * z * z;
    }
  }
  pixel_angle_rad_ = static_cast<float>(1.0 / std::max(camera_.fx, camera_.fy));

  tiles_.resize(n_tiles);
  for (int ty = 0; ty < tiles_y_; ++ty) {
    for (int tx = 0; tx < tiles_x_; ++tx) {
      Tile& tile = tiles_[static_cast<size_t>(ty) * tiles_x_ + tx];
      tile.x0 = tx * kTile;
      tile.y0 = ty * kTile;
      tile.x1 = std::min(w, tile.x0 + kTile);
      tile.y1 = std::min(h, tile.y0 + kTile);
      BuildFrustum(tile.x0, tile.y0, tile.x1, tile.y1, &tile.frustum);
      // The projection's Jacobian at the tile centre, for a point at distance 1 on its bearing.
      std::memset(tile.jacobian, 0, sizeof tile.jacobian);
      Eigen::Vector3d bearing;
      Eigen::Vector2d pixel;
      Eigen::Matrix<double, 2, 3> jacobian;
      if (camera_.Unproject(
              Eigen::Vector2d(0.5 * (tile.x0 + tile.x1 - 1), 0.5 * (tile.y0 + tile.y1 - 1)),
              &bearing) &&
          std::isfinite(bearing.z()) && camera_.Project(bearing.normalized(), &pixel, &jacobian)) {
        for (int r = 0; r < 2; ++r) {
          for (int c = 0; c < 3; ++c) tile.jacobian[r][c] = static_cast<float>(jacobian(r, c));
        }
      }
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
      BuildFrustum(coarse.x0 * kTile, coarse.y0 * kTile, std::min(w, coarse.x1 * kTile),
                   std::min(h, coarse.y1 * kTile), &coarse.frustum);
    }
  }
  BuildFrustum(0, 0, w, h, &image_frustum_);
  caustics_ = std::make_unique<CausticsField>(scene_->water);
  frame_pieces_.resize(scene_->pieces.size());
  visible_.reserve(scene_->pieces.size());
  coarse_candidates_.reserve(scene_->pieces.size());
  candidates_.reserve(scene_->pieces.size());
}

CameraRenderer::~CameraRenderer() = default;

bool CameraRenderer::BuildFrustum(int x0, int y0, int x1, int y1, Frustum* frustum) const {
  frustum->usable = false;
  const int xs[4] = {x0, x1 - 1, x1 - 1, x0}, ys[4] = {y0, y0, y1 - 1, y1 - 1};
  Eigen::Vector3d corner[4];
  for (int k = 0; k < 4; ++k) {
    if (!camera_.Unproject(Eigen::Vector2d(xs[k], ys[k]), &corner[k]) ||
        !std::isfinite(corner[k].z())) {
      return false;
    }
    corner[k].normalize();
  }
  const Eigen::Vector3d axis = (corner[0] + corner[1] + corner[2] + corner[3]).normalized();
  // The rays of the region's outermost pixels, to size the margins. The lens maps the region
  // continuously and one to one onto the sphere, so the rays of its inner pixels lie inside
  // the curve its border pixels trace, and a convex cone that holds the border holds them too.
  std::vector<Eigen::Vector3d> rays;
  rays.reserve(2 * static_cast<size_t>(x1 - x0 + y1 - y0));
  for (int y = y0; y < y1; ++y) {
    const bool border_row = y == y0 || y == y1 - 1;
    for (int x = x0; x < x1; x += (border_row || x == x1 - 1) ? 1 : std::max(1, x1 - 1 - x0)) {
      const size_t tile = static_cast<size_t>(y / kTile) * tiles_x_ + x / kTile;
      const float* b = &bearings_[tile * 3 * kTilePixels + (y % kTile) * kTile + x % kTile];
      if (!std::isfinite(b[0])) return false;
      rays.emplace_back(b[0], b[kTilePixels], b[2 * kTilePixels]);
    }
  }
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d& a = corner[k];
    const Eigen::Vector3d& b = corner[(k + 1) % 4];
    Eigen::Vector3d normal = a.cross(b);
    if (normal.norm() < 1e-12) return false;
    normal.normalize();
    if (normal.dot(axis) < 0.0) normal = -normal;
    // In the plane, perpendicular to the edge and pointing at it: tilting the plane towards it
    // by an angle m lets rays up to m outside the plane in.
    Eigen::Vector3d along = normal.cross((b - a).normalized());
    if (along.dot(a + b) < 0.0) along = -along;
    double violation = 0.0;
    for (const Eigen::Vector3d& ray : rays) violation = std::max(violation, -normal.dot(ray));
    double margin = std::asin(std::min(1.0, violation)) + 0.25 * pixel_angle_rad_;
    bool ok = false;
    for (int attempt = 0; attempt < 8 && !ok; ++attempt) {
      const Eigen::Vector3d tilted = std::cos(margin) * normal + std::sin(margin) * along;
      ok = true;
      for (const Eigen::Vector3d& ray : rays) {
        if (tilted.dot(ray) < 1e-7) {
          ok = false;
          break;
        }
      }
      if (ok) {
        for (int c = 0; c < 3; ++c) frustum->normal[k][c] = static_cast<float>(tilted[c]);
      } else {
        margin = 2.0 * margin + pixel_angle_rad_;
      }
    }
    if (!ok) return false;
  }
  frustum->usable = true;
  return true;
}

bool CameraRenderer::Culled(const Frustum& frustum, const FramePiece& fp) {
  if (!frustum.usable) return false;
  for (int k = 0; k < 4; ++k) {
    bool all_outside = true;
    for (int c = 0; c < fp.corners && all_outside; ++c) {
      all_outside = Dot(frustum.normal[k], fp.corner[c]) < 0.0f;
    }
    if (all_outside) return true;
  }
  return false;
}

void CameraRenderer::PreparePieces(const Rigid3d& world_from_cam, double time_s) {
  const Rigid3d cam_from_world = world_from_cam.Inverse();
  const Eigen::Matrix3d r_world = cam_from_world.RotationMatrix();
  // A fish's pieces are in its body frame: cam_from_body at this time, once per mover.
  mover_from_body_.resize(scene_->movers.size());
  for (size_t m = 0; m < scene_->movers.size(); ++m) {
    mover_from_body_[m] = cam_from_world * WorldFromMover(scene_->movers[m], time_s);
  }
  for (size_t i = 0; i < scene_->pieces.size(); ++i) {
    const ScenePiece& piece = scene_->pieces[i];
    FramePiece& fp = frame_pieces_[i];
    const Rigid3d& cam_from_piece =
        piece.mover >= 0 ? mover_from_body_[piece.mover] : cam_from_world;
    const Eigen::Matrix3d r = piece.mover >= 0 ? cam_from_piece.RotationMatrix() : r_world;
    const Eigen::Vector3d o = cam_from_piece * piece.origin;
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
    const bool triangle = piece.shape == ScenePiece::Shape::kTriangle;
    fp.sum_max = triangle ? 1.0f : 2.0f;
    fp.texture = scene_->textures[piece.texture].get();
    const Eigen::Vector3d corners[4] = {o, o + u, o + u + v, o + v};
    const int order[4] = {0, 1, 2, 3}, triangle_order[3] = {0, 1, 3};
    fp.corners = triangle ? 3 : 4;
    for (int k = 0; k < fp.corners; ++k) {
      const Eigen::Vector3d& p = corners[triangle ? triangle_order[k] : order[k]];
      for (int j = 0; j < 3; ++j) fp.corner[k][j] = static_cast<float>(p[j]);
    }
    // The nearest point of the piece: the camera's foot on the plane if it falls inside, else
    // the nearest point of an edge.
    const Eigen::Vector3d foot = n * n.dot(o);
    const double alpha = ua.dot(foot - o), beta = va.dot(foot - o);
    double near;
    if (alpha >= 0.0 && beta >= 0.0 &&
        (triangle ? alpha + beta <= 1.0 : alpha <= 1.0 && beta <= 1.0)) {
      near = foot.norm();
    } else {
      near = std::numeric_limits<double>::infinity();
      for (int k = 0; k < fp.corners; ++k) {
        const Eigen::Vector3d a(fp.corner[k][0], fp.corner[k][1], fp.corner[k][2]);
        const int k1 = (k + 1) % fp.corners;
        const Eigen::Vector3d b(fp.corner[k1][0], fp.corner[k1][1], fp.corner[k1][2]);
        const Eigen::Vector3d ab = b - a;
        const double f = std::clamp(-a.dot(ab) / std::max(ab.squaredNorm(), 1e-18), 0.0, 1.0);
        near = std::min(near, (a + f * ab).norm());
      }
    }
    // float rounding of the corners and of the ray parameter: stay on the safe side.
    fp.near = static_cast<float>(std::max(0.0, near * (1.0 - 1e-5) - 1e-5));
  }
}

void CameraRenderer::RenderRadiance(const Rigid3d& world_from_cam, float weight, bool accumulate,
                                    float* out, Radiance radiance, const MosaicPattern& mosaic,
                                    double time_s) {
  PreparePieces(world_from_cam, time_s);
  switch (radiance) {
    case Radiance::kLuminance:
      RenderTiles<Radiance::kLuminance>(weight, accumulate, out, mosaic);
      break;
    case Radiance::kMosaic:
      RenderTiles<Radiance::kMosaic>(weight, accumulate, out, mosaic);
      break;
    default:
      RenderTiles<Radiance::kRgb>(weight, accumulate, out, mosaic);
      break;
  }
}

CameraRenderer::MosaicPattern CameraRenderer::BayerPattern(PixelFormat format) {
  switch (format) {
    case PixelFormat::kBayerGR8:
      return {1, 0, 2, 1};
    case PixelFormat::kBayerGB8:
      return {1, 2, 0, 1};
    case PixelFormat::kBayerBG8:
      return {2, 1, 1, 0};
    default:  // RG
      return {0, 1, 1, 2};
  }
}

namespace {

// The depth pass of one tile for one piece: every ray that hits the piece nearer than its
// current best takes it. Written without branches so that it vectorises; returns the largest
// best distance left in the tile (a pixel without a bearing counts 0: it never hits).
FATHOM_VECTOR_CLONES float IntersectTile(const float* __restrict bx, const float* __restrict by,
                                         const float* __restrict bz, const float n[3], float d,
                                         const float ua[3], float a0, const float va[3], float b0,
                                         float sum_max, int32_t id, float* __restrict best_t,
                                         int32_t* __restrict best_id) {
  const float nx = n[0], ny = n[1], nz = n[2];
  const float ux = ua[0], uy = ua[1], uz = ua[2];
  const float vx = va[0], vy = va[1], vz = va[2];
  for (int i = 0; i < kTilePixels; ++i) {
    const float denom = nx * bx[i] + ny * by[i] + nz * bz[i];
    const float t = d / denom;
    const float alpha = t * (ux * bx[i] + uy * by[i] + uz * bz[i]) + a0;
    const float beta = t * (vx * bx[i] + vy * by[i] + vz * bz[i]) + b0;
    const bool hit = (t > kNearM) & (t < best_t[i]) & (alpha >= 0.0f) & (beta >= 0.0f) &
                     (alpha <= 1.0f) & (beta <= 1.0f) & (alpha + beta <= sum_max);
    best_t[i] = hit ? t : best_t[i];
    best_id[i] = hit ? id : best_id[i];
  }
  // Distances are ≥ 0 (or +inf): their bit patterns order like integers, and an integer
  // maximum vectorises where a float one (NaN rules) does not.
  int32_t farthest = 0;
  for (int i = 0; i < kTilePixels; ++i) {
    int32_t bits;
    std::memcpy(&bits, &best_t[i], sizeof bits);
    farthest = std::max(farthest, bits);
  }
  float result;
  std::memcpy(&result, &farthest, sizeof result);
  return result;
}

// e^x for x ≤ 0 (haze transmission), to 1e-6 relative, in a form the compiler vectorises:
// 2^(x·log2 e) split into an integer power (exponent bits) and a polynomial of the fraction.
inline float ExpNegative(float x) {
  const float y = std::max(x * 1.44269504f, -126.0f);
  const int yi = FloorToInt(y);
  const float f = (y - static_cast<float>(yi)) * 0.69314718f;  // in [0, ln 2)
  const float p =
      1.0f +
      f * (1.0f + f * (0.5f + f * (1.0f / 6 +
                                   f * (1.0f / 24 +
                                        f * (1.0f / 120 + f * (1.0f / 720 + f * (1.0f / 5040)))))));
  const int32_t bits = (yi + 127) << 23;
  float scale;
  std::memcpy(&scale, &bits, sizeof scale);
  return p * scale;
}

// One row through the sensor: electrons, noise, full well, gain, 8 bits (a loop the compiler
// vectorises). The noise is Gaussian to a good approximation: the sum of the four bytes of a
// hash of the pixel (Irwin–Hall, σ = 147.8), reproducible from the seed, no table, no branch.
FATHOM_VECTOR_CLONES void SensorRow(const float* __restrict value, const float* __restrict cos4,
                                    int w, uint32_t first_pixel, uint32_t seed,
                                    float electrons_per_radiance, float vignetting,
                                    float read_variance, float noise_scale, float full_well,
                                    float dn_per_electron, uint8_t* __restrict out) {
  for (int x = 0; x < w; ++x) {
    const float vig = cos4[x] == cos4[x] ? 1.0f - vignetting * (1.0f - cos4[x]) : 0.0f;
    float e = value[x] * electrons_per_radiance * vig;
    const float sigma = std::sqrt(std::max(e, 0.0f) + read_variance);
    const uint32_t bits = Hash((first_pixel + 3u * static_cast<uint32_t>(x)) ^ seed);
    const int sum = static_cast<int>((bits & 0xffu) + ((bits >> 8) & 0xffu) +
                                     ((bits >> 16) & 0xffu) + (bits >> 24));
    const float normal = static_cast<float>(sum - 510) * (1.0f / 147.8f);
    e += noise_scale * sigma * normal;
    e = std::min(std::max(e, 0.0f), full_well);
    const float dn = std::min(e * dn_per_electron + 0.5f, 255.0f);
    out[x] = static_cast<uint8_t>(static_cast<int>(dn));
  }
}

// One row of the motion blur (RigRenderer::Render): what a pixel of it integrates is the
// mean of K samples of the sharp frame along its motion, centred on it, at most 1 px apart
// (bilinear; K = 1, the sharp value, under 1 px). A mosaic's samples interpolate the
// photosites of the pixel's own colour: the lattice of pixels `pitch` 2 apart with the
// pixel's parity (else every pixel, pitch 1).
struct BlurRow {
  const float* sharp;   // the whole frame, `channels` floats a pixel
  const float* motion;  // this row's, 2 floats a pixel
  int w, y, channels, c;
  int pitch;
  float inv_pitch;
  int oy, ny;  // the lattice's row parity and its number of rows
  int down;    // floats from one lattice row to the next
  int right;   // floats from one lattice column to the next
};

// Pixel x of the row: its blurred value, or `sharp` when it moves under 1 px.
inline float BlurredValue(const BlurRow& r, int x, float sharp) {
  const float mx = r.motion[2 * x], my = r.motion[2 * x + 1];
  const float length2 = mx * mx + my * my;
  // Under 1 px of motion K = 1: the one sample is the pixel itself (the sharp value).
  if (!(length2 >= 1.0f)) return sharp;
  const int k_samples = std::min(48, 1 + FloorToInt(std::sqrt(length2)));
  const float step = 1.0f / static_cast<float>(k_samples);
  const int ox = r.pitch == 2 ? x & 1 : 0;
  const int nx = (r.w - ox + r.pitch - 1) / r.pitch;
  const float lattice_max_x = static_cast<float>(nx - 1);
  const float lattice_max_y = static_cast<float>(r.ny - 1);
  // Sample positions in lattice units (for pitch 1 the pixel's, exactly).
  float sx =
      (static_cast<float>(x) - 0.5f * (1.0f - step) * mx - static_cast<float>(ox)) * r.inv_pitch;
  float sy = (static_cast<float>(r.y) - 0.5f * (1.0f - step) * my - static_cast<float>(r.oy)) *
             r.inv_pitch;
  const float dx = step * mx * r.inv_pitch, dy = step * my * r.inv_pitch;
  const float* lattice = &r.sharp[(static_cast<size_t>(r.oy) * r.w + ox) * r.channels + r.c];
  const size_t down = static_cast<size_t>(r.down);
  const int right = r.right;
  float sum = 0.0f;
  for (int k = 0; k < k_samples; ++k, sx += dx, sy += dy) {
    const float cx = std::clamp(sx, 0.0f, lattice_max_x);
    const float cy = std::clamp(sy, 0.0f, lattice_max_y);
    const int x0 = static_cast<int>(cx), y0 = static_cast<int>(cy);
    const int x1 = std::min(x0 + 1, nx - 1);
    const size_t below = y0 + 1 < r.ny ? down : 0;
    const float ax = cx - static_cast<float>(x0), ay = cy - static_cast<float>(y0);
    const float* p0 = lattice + static_cast<size_t>(y0) * down + x0 * right;
    const float* p1 = p0 + (x1 - x0) * right;
    const float top = p0[0] + ax * (p1[0] - p0[0]);
    const float bottom = p0[below] + ax * (p1[below] - p0[below]);
    sum += top + ay * (bottom - top);
  }
  return sum * step;
}

#if defined(__x86_64__) && defined(__GNUC__)
// Eight pixels [x, x + 8) of BlurredValue at once with AVX2 gathers, for the pixels whose
// samples all lie inside the image (the clamps there change nothing, and every sample has its
// right and lower neighbours); the others go to BlurredValue. Lane by lane the same operations
// in the same order as BlurredValue, so the same bits.
__attribute__((target("avx2"))) void BlurEight(const BlurRow& r, int x, float* value) {
  alignas(32) float mxs[8], mys[8];
  for (int j = 0; j < 8; ++j) {
    mxs[j] = r.motion[2 * (x + j)];
    mys[j] = r.motion[2 * (x + j) + 1];
  }
  const __m256 mx = _mm256_load_ps(mxs), my = _mm256_load_ps(mys);
  const __m256 length2 = _mm256_add_ps(_mm256_mul_ps(mx, mx), _mm256_mul_ps(my, my));
  const __m256 one = _mm256_set1_ps(1.0f);
  // Lanes that move 1 px or more, and not absurdly far (those take the scalar path).
  const __m256 moving = _mm256_cmp_ps(length2, one, _CMP_GE_OQ);
  const int moving_bits = _mm256_movemask_ps(moving);
  if (moving_bits == 0) return;
  const __m256 sane = _mm256_cmp_ps(length2, _mm256_set1_ps(1e6f), _CMP_LE_OQ);
  // k = min(48, 1 + floor(sqrt(length2))): truncation is the floor of a positive value.
  const __m256 root = _mm256_min_ps(_mm256_sqrt_ps(length2), _mm256_set1_ps(1e3f));
  __m256i k = _mm256_add_epi32(_mm256_set1_epi32(1), _mm256_cvttps_epi32(root));
  k = _mm256_min_epi32(k, _mm256_set1_epi32(48));
  const __m256 kf = _mm256_cvtepi32_ps(k);
  const __m256 step = _mm256_div_ps(one, kf);
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i xs = _mm256_add_epi32(_mm256_set1_epi32(x), lane);
  const __m256i ox =
      r.pitch == 2 ? _mm256_and_si256(xs, _mm256_set1_epi32(1)) : _mm256_setzero_si256();
  // nx = (w − ox + pitch − 1) / pitch, for pitch 1 or 2.
  __m256i nx = _mm256_sub_epi32(_mm256_set1_epi32(r.w + r.pitch - 1), ox);
  if (r.pitch == 2) nx = _mm256_srli_epi32(nx, 1);
  const __m256 lattice_max_x = _mm256_cvtepi32_ps(_mm256_sub_epi32(nx, _mm256_set1_epi32(1)));
  const __m256 lattice_max_y = _mm256_set1_ps(static_cast<float>(r.ny - 1));
  const __m256 inv_pitch = _mm256_set1_ps(r.inv_pitch);
  const __m256 half_span = _mm256_mul_ps(_mm256_set1_ps(0.5f), _mm256_sub_ps(one, step));
  __m256 sx = _mm256_mul_ps(
      _mm256_sub_ps(_mm256_sub_ps(_mm256_cvtepi32_ps(xs), _mm256_mul_ps(half_span, mx)),
                    _mm256_cvtepi32_ps(ox)),
      inv_pitch);
  __m256 sy = _mm256_mul_ps(_mm256_sub_ps(_mm256_sub_ps(_mm256_set1_ps(static_cast<float>(r.y)),
                                                        _mm256_mul_ps(half_span, my)),
                                          _mm256_set1_ps(static_cast<float>(r.oy))),
                            inv_pitch);
  const __m256 dx = _mm256_mul_ps(_mm256_mul_ps(step, mx), inv_pitch);
  const __m256 dy = _mm256_mul_ps(_mm256_mul_ps(step, my), inv_pitch);
  const __m256 k_minus_1 = _mm256_sub_ps(kf, one);
  const __m256 last_x = _mm256_add_ps(sx, _mm256_mul_ps(k_minus_1, dx));
  const __m256 last_y = _mm256_add_ps(sy, _mm256_mul_ps(k_minus_1, dy));
  // The margin covers the rounding of the incremental positions against the last estimated.
  const __m256 margin = _mm256_set1_ps(0.01f);
  __m256 inside = _mm256_cmp_ps(_mm256_min_ps(sx, last_x), margin, _CMP_GE_OQ);
  inside = _mm256_and_ps(inside, _mm256_cmp_ps(_mm256_max_ps(sx, last_x),
                                               _mm256_sub_ps(lattice_max_x, margin), _CMP_LE_OQ));
  inside = _mm256_and_ps(inside, _mm256_cmp_ps(_mm256_min_ps(sy, last_y), margin, _CMP_GE_OQ));
  inside = _mm256_and_ps(inside, _mm256_cmp_ps(_mm256_max_ps(sy, last_y),
                                               _mm256_sub_ps(lattice_max_y, margin), _CMP_LE_OQ));
  const __m256 fast = _mm256_and_ps(_mm256_and_ps(inside, sane), moving);
  const int fast_bits = _mm256_movemask_ps(fast);
  if (fast_bits != 0) {
    // The lattice's first float for each lane, then a sample's four taps from it.
    const __m256i base = _mm256_add_epi32(_mm256_set1_epi32(r.oy * r.w * r.channels + r.c),
                                          _mm256_mullo_epi32(ox, _mm256_set1_epi32(r.channels)));
    const __m256i down = _mm256_set1_epi32(r.down), right = _mm256_set1_epi32(r.right);
    alignas(32) int32_t ks[8];
    _mm256_store_si256(reinterpret_cast<__m256i*>(ks), k);
    int k_max = 0;
    for (int j = 0; j < 8; ++j) {
      if ((fast_bits >> j) & 1) k_max = std::max(k_max, ks[j]);
    }
    const __m256 zero = _mm256_setzero_ps();
    __m256 sum = zero;
    for (int s = 0; s < k_max; ++s) {
      const __m256 active =
          _mm256_and_ps(fast, _mm256_castsi256_ps(_mm256_cmpgt_epi32(k, _mm256_set1_epi32(s))));
      const __m256i x0 = _mm256_cvttps_epi32(sx), y0 = _mm256_cvttps_epi32(sy);
      const __m256 ax = _mm256_sub_ps(sx, _mm256_cvtepi32_ps(x0));
      const __m256 ay = _mm256_sub_ps(sy, _mm256_cvtepi32_ps(y0));
      const __m256i i00 = _mm256_add_epi32(
          base, _mm256_add_epi32(_mm256_mullo_epi32(y0, down), _mm256_mullo_epi32(x0, right)));
      const __m256i i01 = _mm256_add_epi32(i00, right);
      const __m256i i10 = _mm256_add_epi32(i00, down);
      const __m256i i11 = _mm256_add_epi32(i10, right);
      const __m256 p00 = _mm256_mask_i32gather_ps(zero, r.sharp, i00, active, 4);
      const __m256 p01 = _mm256_mask_i32gather_ps(zero, r.sharp, i01, active, 4);
      const __m256 p10 = _mm256_mask_i32gather_ps(zero, r.sharp, i10, active, 4);
      const __m256 p11 = _mm256_mask_i32gather_ps(zero, r.sharp, i11, active, 4);
      const __m256 top = _mm256_add_ps(p00, _mm256_mul_ps(ax, _mm256_sub_ps(p01, p00)));
      const __m256 bottom = _mm256_add_ps(p10, _mm256_mul_ps(ax, _mm256_sub_ps(p11, p10)));
      const __m256 v = _mm256_add_ps(top, _mm256_mul_ps(ay, _mm256_sub_ps(bottom, top)));
      sum = _mm256_blendv_ps(sum, _mm256_add_ps(sum, v), active);
      sx = _mm256_add_ps(sx, dx);
      sy = _mm256_add_ps(sy, dy);
    }
    const __m256 blurred = _mm256_mul_ps(sum, step);
    _mm256_storeu_ps(value + x, _mm256_blendv_ps(_mm256_loadu_ps(value + x), blurred, fast));
  }
  const int slow_bits = moving_bits & ~fast_bits;
  for (int j = 0; j < 8; ++j) {
    if ((slow_bits >> j) & 1) value[x + j] = BlurredValue(r, x + j, value[x + j]);
  }
}
#endif

// A row of values (the sharp ones on entry) blurred: eight pixels at a time with AVX2 where
// the CPU has it, else (and for the rest) one by one.
void BlurRowValues(const BlurRow& r, float* value) {
  int x = 0;
#if defined(__x86_64__) && defined(__GNUC__)
  static const bool avx2 = __builtin_cpu_supports("avx2");
  if (avx2) {
    for (; x + 8 <= r.w; x += 8) BlurEight(r, x, value);
  }
#endif
  for (; x < r.w; ++x) value[x] = BlurredValue(r, x, value[x]);
}

}  // namespace

// Where each pixel of a tile samples its texture: mip level, and the sample's position in
// that level's texels as floor and fraction.
struct CameraRenderer::TexelCoordinates {
  alignas(64) int32_t level[kTilePixels];
  alignas(64) int32_t s[kTilePixels];
  alignas(64) int32_t t[kTilePixels];
  alignas(64) float ax[kTilePixels];
  alignas(64) float ay[kTilePixels];
};

FATHOM_VECTOR_CLONES void CameraRenderer::SurfaceCoordinates(
    const float* __restrict bx, const float* __restrict by, const float* __restrict bz,
    const FramePiece& fp, int32_t id, float texels_per_radian, const float* __restrict best_t,
    const int32_t* __restrict best_id, TexelCoordinates* __restrict out) {
  const float nx = fp.n[0], ny = fp.n[1], nz = fp.n[2];
  const float sx = fp.ts[0], sy = fp.ts[1], sz = fp.ts[2], s0 = fp.s0;
  const float tx = fp.tt[0], ty = fp.tt[1], tz = fp.tt[2], t0 = fp.t0;
  const int32_t top_level = fp.texture->levels() - 1;
  for (int i = 0; i < kTilePixels; ++i) {
    const float distance = best_t[i];
    const float si = distance * (sx * bx[i] + sy * by[i] + sz * bz[i]) + s0;
    const float ti = distance * (tx * bx[i] + ty * by[i] + tz * bz[i]) + t0;
    const float cosine = std::fabs(nx * bx[i] + ny * by[i] + nz * bz[i]);
    // The pixel's footprint on the surface in texels (geometric mean of the foreshortened and
    // the unforeshortened axis) picks the mip level: round(log2(footprint)).
    const float footprint = distance * texels_per_radian / std::sqrt(cosine);
    // (Selects rather than std::min/max and branches, so that the loop vectorises.)
    const int32_t log2 = FloorLog2(footprint * 1.41421356f);
    int32_t level = log2 < top_level ? log2 : top_level;
    level = footprint > 1.41421356f ? level : 0;
    // 1 / 2^level, exactly, from the exponent bits.
    const int32_t scale_bits = (127 - level) << 23;
    float scale;
    std::memcpy(&scale, &scale_bits, sizeof scale);
    const float sl = si * scale - 0.5f, tl = ti * scale - 0.5f;
    float ax, ay;
    const int32_t is = FloorBits(sl, &ax), it = FloorBits(tl, &ay);
    const bool mine = best_id[i] == id;
    // (Loads first: a select between two lvalues would be a branch.)
    const int32_t old_level = out->level[i], old_s = out->s[i], old_t = out->t[i];
    const float old_ax = out->ax[i], old_ay = out->ay[i];
    out->level[i] = mine ? level : old_level;
    out->s[i] = mine ? is : old_s;
    out->t[i] = mine ? it : old_t;
    out->ax[i] = mine ? ax : old_ax;
    out->ay[i] = mine ? ay : old_ay;
  }
}

template <CameraRenderer::Radiance kRadiance>
void CameraRenderer::RenderTiles(float weight, bool accumulate, float* rgb,
                                 const MosaicPattern& mosaic) {
  constexpr int kChannels = kRadiance == Radiance::kRgb ? 3 : 1;
  const int w = camera_.width;
  const SceneLight& light = scene_->light;
  const float haze_beta = light.haze_beta_per_m;
  float background[3] = {}, haze[3] = {};
  if (kRadiance == Radiance::kLuminance) {
    background[0] = Luma(light.background) * weight;
    haze[0] = Luma(light.haze_colour) * weight;
  } else {
    for (int k = 0; k < 3; ++k) {
      background[k] = light.background[k] * weight;
      haze[k] = light.haze_colour[k] * weight;
    }
  }
  const float inf = std::numeric_limits<float>::infinity();
  visible_.clear();
  for (size_t i = 0; i < frame_pieces_.size(); ++i) {
    if (!Culled(image_frustum_, frame_pieces_[i])) visible_.push_back(static_cast<uint32_t>(i));
  }
  alignas(64) float best_t[kTilePixels];
  alignas(64) int32_t best_id[kTilePixels];
  TexelCoordinates texel;
  alignas(64) float transmission[kTilePixels];
  constexpr int kMaxUsed = 64;
  uint32_t used[kMaxUsed];
  for (const Tile& coarse : coarse_) {
    coarse_candidates_.clear();
    for (uint32_t i : visible_) {
      if (!Culled(coarse.frustum, frame_pieces_[i])) coarse_candidates_.push_back(i);
    }
    // Nearest first, so that a tile stops as soon as every ray's hit is nearer than anything
    // left (looking down a corridor, the wall pieces behind the first are skipped).
    std::sort(coarse_candidates_.begin(), coarse_candidates_.end(), [this](uint32_t a, uint32_t b) {
      return frame_pieces_[a].near < frame_pieces_[b].near;
    });
    for (int ty = coarse.y0; ty < coarse.y1; ++ty) {
      for (int tx = coarse.x0; tx < coarse.x1; ++tx) {
        const size_t tile_index = static_cast<size_t>(ty) * tiles_x_ + tx;
        const Tile& tile = tiles_[tile_index];
        const float* bx = &bearings_[tile_index * 3 * kTilePixels];
        const float* by = bx + kTilePixels;
        const float* bz = by + kTilePixels;
        for (int i = 0; i < kTilePixels; ++i) {
          best_t[i] = bz[i] == bz[i] ? inf : 0.0f;  // NaN: the pixel has no bearing
          best_id[i] = -1;
        }
        float farthest = inf;
        int n_used = 0;
        for (uint32_t c : coarse_candidates_) {
          const FramePiece& fp = frame_pieces_[c];
          if (fp.near >= farthest) break;
          if (Culled(tile.frustum, fp)) continue;
          if (n_used < kMaxUsed) {
            used[n_used++] = c;
          } else {  // more pieces than the list holds: list the winners at the end
            n_used = kMaxUsed + 1;
          }
          farthest = IntersectTile(bx, by, bz, fp.n, fp.d, fp.ua, fp.a0, fp.va, fp.b0, fp.sum_max,
                                   static_cast<int32_t>(c), best_t, best_id);
        }
        if (n_used > kMaxUsed) {  // rare: list the pieces that won a pixel
          n_used = 0;
          for (int i = 0; i < kTilePixels && n_used < kMaxUsed; ++i) {
            const uint32_t id = static_cast<uint32_t>(best_id[i]);
            if (best_id[i] >= 0 && std::find(used, used + n_used, id) == used + n_used) {
              used[n_used++] = id;
            }
          }
        }
        // Shading: surface coordinates a piece at a time (vectorised), then the texel fetch.
        for (int u = 0; u < n_used; ++u) {
          const FramePiece& fp = frame_pieces_[used[u]];
          SurfaceCoordinates(bx, by, bz, fp, static_cast<int32_t>(used[u]),
                             pixel_angle_rad_ * fp.inv_texel, best_t, best_id, &texel);
        }
        if (haze_beta > 0.0f) {
          for (int i = 0; i < kTilePixels; ++i) {
            transmission[i] = ExpNegative(-haze_beta * best_t[i]);
          }
        }
        for (int y = tile.y0; y < tile.y1; ++y) {
          for (int x = tile.x0; x < tile.x1; ++x) {
            const int i = (y - tile.y0) * kTile + (x - tile.x0);
            const size_t index = static_cast<size_t>(y) * w + x;
            float* out = &rgb[index * kChannels];
            float value[kChannels];
            // The first channel this pixel holds (the photosite's, for a mosaic).
            const int ch = kRadiance == Radiance::kMosaic ? mosaic[((y & 1) << 1) | (x & 1)] : 0;
            distances_[index] = best_t[i];
            piece_ids_[index] = best_id[i];
            if (best_id[i] < 0) {
              for (int k = 0; k < kChannels; ++k)
                value[k] = best_t[i] > 0.0f ? background[ch + k] : 0.0f;
            } else {
              const FramePiece* best = &frame_pieces_[best_id[i]];
              const BilinearTaps taps = TapsAt(best->texture->log2_size(), texel.level[i],
                                               texel.s[i], texel.t[i], texel.ax[i], texel.ay[i]);
              if (kRadiance == Radiance::kLuminance) {
                value[0] = SampleBilinearByte(best->texture->luma(texel.level[i]), taps) *
                           best->tint_luma * weight;
              } else if (kRadiance == Radiance::kMosaic) {
                value[0] = SampleBilinearByte(best->texture->channel(texel.level[i], ch), taps) *
                           best->tint[ch] * weight;
              } else {
                float texel_rgb[4];
                SampleBilinear(best->texture->level(texel.level[i]), taps, texel_rgb);
#if defined(__SSE2__)
                // tint[3] and tint_luma are adjacent: lanes 0–2 are the scalar products.
                float tinted[4];
                _mm_storeu_ps(tinted, _mm_mul_ps(_mm_mul_ps(_mm_loadu_ps(texel_rgb),
                                                            _mm_loadu_ps(best->tint)),
                                                 _mm_set1_ps(weight)));
                for (int k = 0; k < kChannels; ++k) value[k] = tinted[k];
#else
                for (int k = 0; k < kChannels; ++k)
                  value[k] = texel_rgb[k] * best->tint[k] * weight;
#endif
              }
              if (haze_beta > 0.0f) {
                for (int k = 0; k < kChannels; ++k) {
                  value[k] = value[k] * transmission[i] + haze[ch + k] * (1.0f - transmission[i]);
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

FATHOM_VECTOR_CLONES void CameraRenderer::PixelMotion(const Rigid3d& start_from_cam,
                                                      const Rigid3d& end_from_cam, float* motion) {
  // A point p = t·b moves by δ = (R_e − R_s)·p + (c_e − c_s) between the poses; its image
  // moves by J·δ/t with J the projection's Jacobian at distance 1 (constant over a tile).
  const Eigen::Matrix3d dr = end_from_cam.RotationMatrix() - start_from_cam.RotationMatrix();
  const Eigen::Vector3d dc = end_from_cam.translation() - start_from_cam.translation();
  const int w = camera_.width;
  for (size_t tile_index = 0; tile_index < tiles_.size(); ++tile_index) {
    const Tile& tile = tiles_[tile_index];
    float m[2][3], j[2];
    for (int r = 0; r < 2; ++r) {
      for (int c = 0; c < 3; ++c) {
        m[r][c] =
            static_cast<float>(tile.jacobian[r][0] * dr(0, c) + tile.jacobian[r][1] * dr(1, c) +
                               tile.jacobian[r][2] * dr(2, c));
      }
      j[r] = static_cast<float>(tile.jacobian[r][0] * dc[0] + tile.jacobian[r][1] * dc[1] +
                                tile.jacobian[r][2] * dc[2]);
    }
    const float* bx = &bearings_[tile_index * 3 * kTilePixels];
    const float* by = bx + kTilePixels;
    const float* bz = by + kTilePixels;
    for (int y = tile.y0; y < tile.y1; ++y) {
      const int row = (y - tile.y0) * kTile;
      float* out = &motion[(static_cast<size_t>(y) * w + tile.x0) * 2];
      const float* distance = &distances_[static_cast<size_t>(y) * w + tile.x0];
      for (int x = 0; x < tile.x1 - tile.x0; ++x) {
        const int i = row + x;
        const float t = distance[x];
        const float inv_t = t > 0.0f ? 1.0f / t : 0.0f;  // +inf (sky): rotation only
        const float u = m[0][0] * bx[i] + m[0][1] * by[i] + m[0][2] * bz[i] + j[0] * inv_t;
        const float v = m[1][0] * bx[i] + m[1][1] * by[i] + m[1][2] * bz[i] + j[1] * inv_t;
        out[2 * x] = std::isfinite(u) ? u : 0.0f;
        out[2 * x + 1] = std::isfinite(v) ? v : 0.0f;
      }
    }
  }
}

void CameraRenderer::ApplyWater(const Rigid3d& world_from_cam, double time_s, float* out,
                                Radiance radiance, const MosaicPattern& mosaic) {
  const SceneWater& water = scene_->water;
  if (!water.Any()) return;
  const int w = camera_.width;
  const int channels = radiance == Radiance::kRgb ? 3 : 1;
  const SceneLight& light = scene_->light;
  const bool caustics = water.caustics > 0.0f;
  const bool attenuation = water.attenuation > 0.0f;
  if (caustics || attenuation) {
    const Eigen::Matrix3f r = world_from_cam.RotationMatrix().cast<float>();
    const Eigen::Vector3f c = world_from_cam.translation().cast<float>();
    const float t = static_cast<float>(time_s);
    const float haze_beta = light.haze_beta_per_m;
    const Eigen::Vector3f beta = water.attenuation * water.attenuation_per_m;
    const Eigen::Vector3f a = light.haze_colour;
    const float luma_w[3] = {0.299f, 0.587f, 0.114f};
    for (size_t tile_index = 0; tile_index < tiles_.size(); ++tile_index) {
      const Tile& tile = tiles_[tile_index];
      const float* bx = &bearings_[tile_index * 3 * kTilePixels];
      const float* by = bx + kTilePixels;
      const float* bz = by + kTilePixels;
      for (int y = tile.y0; y < tile.y1; ++y) {
        for (int x = tile.x0; x < tile.x1; ++x) {
          const int i = (y - tile.y0) * kTile + (x - tile.x0);
          const size_t index = static_cast<size_t>(y) * w + x;
          const float d = distances_[index];
          if (!(d > 0.0f)) continue;  // no bearing
          const bool hit = piece_ids_[index] >= 0;
          float* v = &out[index * channels];
          // The channels this pixel holds: R, G, B; the photosite's; or luminance (−1).
          int chs[3] = {0, 1, 2};
          int n = channels;
          if (radiance == Radiance::kMosaic) chs[0] = mosaic[((y & 1) << 1) | (x & 1)];
          if (radiance == Radiance::kLuminance) chs[0] = -1;
          const float haze_t = hit && haze_beta > 0.0f ? ExpNegative(-haze_beta * d) : 1.0f;
          float gain = 1.0f;
          if (caustics && hit) {
            const Eigen::Vector3f p = c + d * (r * Eigen::Vector3f(bx[i], by[i], bz[i]));
            gain = caustics_->Gain(p.x(), p.y(), p.z(), t);
          }
          for (int k = 0; k < n; ++k) {
            const int ch = chs[k];
            float a_ch = 0.0f;
            if (ch < 0) {
              a_ch = Luma(a);
            } else {
              a_ch = a[ch];
            }
            if (gain != 1.0f) {
              // Only the light from the surface is modulated, not the haze in front of it.
              const float surface = std::max(0.0f, v[k] - a_ch * (1.0f - haze_t));
              v[k] += (gain - 1.0f) * surface;
            }
            if (attenuation) {
              if (ch < 0) {
                // A grey pixel: the luminance of the three channels' losses.
                float t_l = 0.0f, a_l = 0.0f;
                for (int j = 0; j < 3; ++j) {
                  const float tj = hit ? ExpNegative(-beta[j] * d) : 0.0f;
                  t_l += luma_w[j] * tj;
                  a_l += luma_w[j] * a[j] * (1.0f - tj);
                }
                v[k] = v[k] * t_l + a_l;
              } else {
                const float tc = hit ? ExpNegative(-beta[ch] * d) : 0.0f;
                v[k] = v[k] * tc + a_ch * (1.0f - tc);
              }
            }
          }
        }
      }
    }
  }
  if (water.snow > 0.0f) DrawSnow(world_from_cam, time_s, out, radiance, mosaic);
}

void CameraRenderer::DrawSnow(const Rigid3d& world_from_cam, double time_s, float* out,
                              Radiance radiance, const MosaicPattern& mosaic) {
  const SceneWater& water = scene_->water;
  const int w = camera_.width, h = camera_.height;
  const int channels = radiance == Radiance::kRgb ? 3 : 1;
  snow_.assign(static_cast<size_t>(w) * h, 0);
  MarineSnow(water, scene_->light.ambient, world_from_cam, time_s, &snow_particles_);
  const Eigen::Vector3f beta = water.attenuation * water.attenuation_per_m +
                               Eigen::Vector3f::Constant(scene_->light.haze_beta_per_m);
  const float luma_w[3] = {0.299f, 0.587f, 0.114f};
  for (const SnowParticle& particle : snow_particles_) {
    Eigen::Vector2d pixel;
    const Eigen::Vector3f& p = particle.position_cam;
    if (!camera_.Project(p.cast<double>(), &pixel)) continue;
    const float z = p.norm();
    const float radius = 0.5f * water.snow_size_m * static_cast<float>(camera_.fx) / z;
    // A particle under a pixel keeps its light: it covers a share of a 0.7 px blob.
    const float sigma = std::max(radius, 0.7f);
    const float peak = std::min(1.0f, (radius * radius) / (sigma * sigma));
    const int reach = static_cast<int>(std::ceil(2.5f * sigma));
    const int px = static_cast<int>(std::lround(pixel.x())),
              py = static_cast<int>(std::lround(pixel.y()));
    if (px + reach < 0 || py + reach < 0 || px - reach >= w || py - reach >= h) continue;
    float colour[3];
    for (int j = 0; j < 3; ++j) colour[j] = particle.radiance * ExpNegative(-beta[j] * z);
    const float grey = luma_w[0] * colour[0] + luma_w[1] * colour[1] + luma_w[2] * colour[2];
    const float inv_two_s2 = 1.0f / (2.0f * sigma * sigma);
    for (int y = std::max(0, py - reach); y <= std::min(h - 1, py + reach); ++y) {
      for (int x = std::max(0, px - reach); x <= std::min(w - 1, px + reach); ++x) {
        const size_t index = static_cast<size_t>(y) * w + x;
        if (!(distances_[index] > z)) continue;  // behind the surface (or no bearing)
        const float dx = static_cast<float>(x - pixel.x()), dy = static_cast<float>(y - pixel.y());
        const float alpha = peak * ExpNegative(-(dx * dx + dy * dy) * inv_two_s2);
        if (alpha < 0.02f) continue;
        float* v = &out[index * channels];
        if (radiance == Radiance::kRgb) {
          for (int k = 0; k < 3; ++k) v[k] += alpha * (colour[k] - v[k]);
        } else if (radiance == Radiance::kMosaic) {
          const int ch = mosaic[((y & 1) << 1) | (x & 1)];
          v[0] += alpha * (colour[ch] - v[0]);
        } else {
          v[0] += alpha * (grey - v[0]);
        }
        if (alpha >= 0.25f) snow_[index] = 1;
      }
    }
  }
}

void CameraRenderer::Labels(uint8_t* out) const {
  const size_t n = piece_ids_.size();
  const bool snow = snow_.size() == n && scene_->water.snow > 0.0f;
  for (size_t i = 0; i < n; ++i) {
    const int32_t id = piece_ids_[i];
    uint8_t label = kLabelStatic;
    if (id >= 0 && scene_->pieces[id].mover >= 0) label = kLabelMover;
    if (snow && snow_[i] != 0) label = kLabelSnow;
    out[i] = label;
  }
}

bool CameraRenderer::CastRay(const Rigid3d& world_from_cam, const Eigen::Vector3d& bearing_cam,
                             double* distance_m, int* piece_index, double time_s) const {
  const Eigen::Vector3d origin = world_from_cam.translation();
  const Eigen::Vector3d dir = world_from_cam.rotation() * bearing_cam.normalized();
  double best = std::numeric_limits<double>::infinity();
  int best_index = -1;
  for (size_t i = 0; i < scene_->pieces.size(); ++i) {
    ScenePiece piece = scene_->pieces[i];
    if (piece.mover >= 0) {
      const Rigid3d world_from_body = WorldFromMover(scene_->movers[piece.mover], time_s);
      piece.origin = world_from_body * piece.origin;
      piece.edge_u = world_from_body.rotation() * piece.edge_u;
      piece.edge_v = world_from_body.rotation() * piece.edge_v;
    }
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
  // Inverting the lens for every pixel is most of the rig's start-up: the two cameras are set
  // up on two threads.
  std::thread second([this] {
    cameras_[1] = std::make_unique<CameraRenderer>(scene_, geometry_.calibration.cameras[1]);
  });
  cameras_[0] = std::make_unique<CameraRenderer>(scene_, geometry_.calibration.cameras[0]);
  second.join();
}

void RigRenderer::SetResolution(int index, int width, int height) {
  const CameraModel& current = cameras_[index]->camera();
  if (current.width == width && current.height == height) return;
  const CameraModel base = MakeRigGeometry(scene_->rig).calibration.cameras[index];
  cameras_[index] = std::make_unique<CameraRenderer>(scene_, ScaleCamera(base, width, height));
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
  const bool mono = settings.format == PixelFormat::kMono8;
  const bool rgb_out =
      settings.format == PixelFormat::kRgb8 || settings.format == PixelFormat::kBgr8;
  const bool bgr = settings.format == PixelFormat::kBgr8;
  // A Bayer sensor's pixels need one channel each: the radiance is rendered as the mosaic.
  const bool mosaic = !mono && !rgb_out;
  const CameraRenderer::Radiance radiance_kind = mono     ? CameraRenderer::Radiance::kLuminance
                                                 : mosaic ? CameraRenderer::Radiance::kMosaic
                                                          : CameraRenderer::Radiance::kRgb;
  const CameraRenderer::MosaicPattern pattern = CameraRenderer::BayerPattern(settings.format);
  const int channels = rgb_out ? 3 : 1;
  const int w = camera.width, h = camera.height;
  radiance.resize(static_cast<size_t>(w) * h * channels);  // allocates on the first frame only
  const float* sharp = radiance.data();
  bool blur = false;  // per-pixel motion blur (kPixelMotion) in motion_[index]
  if (sensor_.motion_blur == SensorModel::MotionBlur::kSubframes) {
    const int k_frames = SubframesForBlur(BlurPixels(index, t_s, settings.exposure_us));
    for (int k = 0; k < k_frames; ++k) {
      const double t = t_s + ((k + 0.5) / k_frames - 0.5) * exposure_s;
      renderer.RenderRadiance(WorldFromCam(index, t), 1.0f / static_cast<float>(k_frames), k > 0,
                              radiance.data(), radiance_kind, pattern, t);
    }
    if (scene_->water.Any()) {
      renderer.ApplyWater(WorldFromCam(index, t_s), t_s, radiance.data(), radiance_kind, pattern);
    }
  } else {
    const Rigid3d world_from_cam = WorldFromCam(index, t_s);
    renderer.RenderRadiance(world_from_cam, 1.0f, false, radiance.data(), radiance_kind, pattern,
                            t_s);
    if (scene_->water.Any()) {
      renderer.ApplyWater(world_from_cam, t_s, radiance.data(), radiance_kind, pattern);
    }
    // Each pixel integrates its own surface's motion over the exposure: K samples of the sharp
    // frame along the pixel's motion vector, centred on it (K as SubframesForBlur).
    const Rigid3d start_from_cam =
        WorldFromCam(index, t_s - 0.5 * exposure_s).Inverse() * world_from_cam;
    const Rigid3d end_from_cam =
        WorldFromCam(index, t_s + 0.5 * exposure_s).Inverse() * world_from_cam;
    std::vector<float>& motion = motion_[index];
    motion.resize(static_cast<size_t>(w) * h * 2);
    renderer.PixelMotion(start_from_cam, end_from_cam, motion.data());
    float largest = 0.0f;
    for (size_t i = 0; i < motion.size(); ++i) largest = std::max(largest, std::fabs(motion[i]));
    // Pixels that move under 1 px take one sample, at the pixel itself: some pixel may move
    // 1 px when a component reaches 1/√2 (|m| ≤ √2 · largest component).
    blur = largest >= 0.7f;
  }
  const float* motion = motion_[index].data();

  // Sensor: radiance → electrons → noise → full well → gain → 8 bits.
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
  const float noise_scale = sensor_.noise ? 1.0f : 0.0f;
  const float* cos4 = renderer.cos4();
  std::vector<float>& values = row_values_[index];
  values.resize(static_cast<size_t>(w));
  std::vector<uint8_t>& dns = row_dn_[index];
  dns.resize(static_cast<size_t>(w));
  for (int y = 0; y < h; ++y) {
    uint8_t* row = out + static_cast<ptrdiff_t>(y) * stride;
    const size_t row_start = static_cast<size_t>(y) * w;
    for (int c = 0; c < (rgb_out ? 3 : 1); ++c) {
      // 1. The radiance each photosite integrates (BlurredValue).
      float* value = values.data();
      BlurRow r;
      r.sharp = sharp;
      r.motion = motion + 2 * row_start;
      r.w = w;
      r.y = y;
      r.channels = channels;
      r.c = c;
      r.pitch = mosaic ? 2 : 1;
      r.inv_pitch = mosaic ? 0.5f : 1.0f;
      r.oy = mosaic ? y & 1 : 0;
      r.ny = (h - r.oy + r.pitch - 1) / r.pitch;
      r.down = r.pitch * w * channels;
      r.right = r.pitch * channels;
      const float* sharp_row = sharp + row_start * channels + c;
      for (int x = 0; x < w; ++x) value[x] = sharp_row[static_cast<size_t>(x) * channels];
      if (blur) BlurRowValues(r, value);
      // 2. The sensor.
      SensorRow(value, cos4 + row_start, w, static_cast<uint32_t>(row_start) * 3u + c, seed,
                electrons_per_radiance, vignetting, read_variance, noise_scale, full_well,
                dn_per_electron, dns.data());
      const uint8_t* dn_row = dns.data();
      if (rgb_out) {
        const int offset = bgr ? 2 - c : c;
        for (int x = 0; x < w; ++x) row[3 * x + offset] = dn_row[x];
      } else {
        std::memcpy(row, dn_row, static_cast<size_t>(w));
      }
    }
  }
}

Image RigRenderer::Labels(int index) const {
  Image image = Image::Allocate(width(index), height(index), PixelFormat::kMono8);
  std::vector<uint8_t> labels(static_cast<size_t>(width(index)) * height(index));
  cameras_[index]->Labels(labels.data());
  for (int y = 0; y < height(index); ++y) {
    std::memcpy(image.data() + static_cast<ptrdiff_t>(y) * image.stride(),
                labels.data() + static_cast<size_t>(y) * width(index), width(index));
  }
  return image;
}

Image RigRenderer::Render(int index, double t_s, const ExposureSettings& settings,
                          uint64_t noise_seed) {
  Image image = Image::Allocate(width(index), height(index), settings.format);
  Render(index, t_s, settings, noise_seed, image.data(), image.stride());
  return image;
}

}  // namespace fathom
