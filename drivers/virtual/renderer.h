// Renderer: ray-casts a Scene through a camera model and turns radiance into sensor pixels.
#pragma once

#include "drivers/virtual/camera_path.h"
#include "drivers/virtual/rig_model.h"
#include "drivers/virtual/scene.h"
#include "drivers/virtual/water.h"
#include "slam/base/image.h"
#include "slam/base/rigid3.h"
#include "slam/camera/camera_model.h"

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

namespace fathom {

// A linear sensor: electrons = radiance × electrons_per_radiance_us × exposure × vignetting,
// plus shot noise (Poisson, drawn as a near-Gaussian from a hash of the pixel) and read noise,
// clipped at the full well; then DN = electrons × gain × 255 / full_well, rounded and clipped to 8
// bits. Radiance 1 is a white surface under the scene's ambient light.
struct SensorModel {
  // How the exposure is integrated along the motion. kPixelMotion renders the frame once at the
  // exposure centre and averages each pixel's radiance along that pixel's own motion over the
  // exposure (from the depth it sees and the true poses at the exposure's start and end; K
  // samples a pixel, K = 1 below 0.5 px of motion). kSubframes renders K whole sub-frames along
  // the path: exact at occlusion edges too, and K times slower.
  enum class MotionBlur { kPixelMotion, kSubframes };
  MotionBlur motion_blur = MotionBlur::kPixelMotion;
  double full_well_e = 10000.0;
  double read_noise_e = 5.0;
  double electrons_per_radiance_us = 2.5;
  double vignetting = 0.3;  // relative fall-off toward the corners: 1 − v·(1 − cos⁴θ)
  bool noise = true;
  std::array<double, 2> gain_mismatch = {1.0, 1.025};  // per camera, multiplies the gain
};

// What the camera's registers say for one frame.
struct ExposureSettings {
  double exposure_us = 4000.0;
  double gain_db = 0.0;
  PixelFormat format = PixelFormat::kMono8;  // Mono8, BayerRG8 (RGGB), Rgb8 or Bgr8
};

// Renders one camera of a scene. The lens model is inverted once at construction (a bearing
// per pixel, stored tile by tile) and every 16×16 tile, 128×128 block and the whole image get
// four bounding planes through the camera centre that contain all their pixel rays. Per frame,
// each piece is culled against those planes (image, block, tile: a piece whose corners all lie
// outside one plane cannot be hit by any ray of that tile), the tile's survivors are sorted by
// their true nearest distance, and a depth pass intersects the tile's rays with one piece at a
// time (a loop the compiler vectorises) until no piece left can be nearer; a shading pass then
// samples the mip-mapped texture of each pixel's piece and applies haze.
// Not thread-safe: use one CameraRenderer per thread (it holds scratch buffers).
class CameraRenderer {
 public:
  CameraRenderer(std::shared_ptr<const Scene> scene, const CameraModel& camera);
  ~CameraRenderer();
  CameraRenderer(const CameraRenderer&) = delete;
  CameraRenderer& operator=(const CameraRenderer&) = delete;

  const CameraModel& camera() const { return camera_; }
  // cos⁴ of each pixel's angle to the optical axis (row-major; NaN where the lens model has no
  // bearing), for vignetting.
  const float* cos4() const { return cos4_.data(); }

  // What RenderRadiance writes for each pixel.
  enum class Radiance {
    kRgb,        // linear RGB, 3 floats
    kLuminance,  // 1 float: texel luminance × tint luminance (what a Mono8 sensor sees; exact
                 // for grey tints), about twice as fast as kRgb
    kMosaic,     // 1 float: the colour channel of the pixel's photosite only (a Bayer sensor)
  };
  // The colour channel (0 R, 1 G, 2 B) of the photosites at (even x, even y), (odd, even),
  // (even, odd), (odd, odd): a Bayer mosaic.
  using MosaicPattern = std::array<uint8_t, 4>;
  static MosaicPattern BayerPattern(PixelFormat format);

  // The radiance seen from `world_from_cam` (row-major, width×height, `radiance` says how many
  // floats a pixel); `weight` scales it, and `accumulate` adds to `out` instead of writing.
  // `mosaic` is the photosites' channels for Radiance::kMosaic.
  // `time_s` places the scene's movers (fish).
  void RenderRadiance(const Rigid3d& world_from_cam, float weight, bool accumulate, float* out,
                      Radiance radiance = Radiance::kRgb, const MosaicPattern& mosaic = {},
                      double time_s = 0.0);
  // The scene's water (Scene::water) on a radiance image of the last RenderRadiance from
  // `world_from_cam` at `time_s`: caustics on the surfaces, colour loss with range, marine snow
  // in front (its pixels marked in labels()). A no-op when the scene has no water.
  void ApplyWater(const Rigid3d& world_from_cam, double time_s, float* out, Radiance radiance,
                  const MosaicPattern& mosaic = {});
  // The piece each pixel saw in the last RenderRadiance (row-major; −1 for none).
  const int32_t* piece_ids() const { return piece_ids_.data(); }
  // Per pixel of the last frame: kLabelStatic, kLabelMover (a fish) or kLabelSnow (a marine
  // snow particle in front of whatever is behind it), row-major.
  static constexpr uint8_t kLabelStatic = 0, kLabelMover = 255, kLabelSnow = 128;
  void Labels(uint8_t* out) const;
  // The distance (metres along the ray) of every pixel's hit in the last RenderRadiance
  // (row-major; +inf where the ray hits nothing, 0 where the pixel has no bearing).
  const float* distances() const { return distances_.data(); }
  // Motion of every pixel (2 floats a pixel, row-major, in pixels) between two poses of this
  // camera, `start_from_cam` and `end_from_cam` relative to the pose of the last
  // RenderRadiance, for the surface each pixel saw there (first order in the motion).
  void PixelMotion(const Rigid3d& start_from_cam, const Rigid3d& end_from_cam, float* motion);
  // The first scene hit along a camera-frame ray; false when it hits nothing. Brute force over
  // every piece (a reference for tests).
  bool CastRay(const Rigid3d& world_from_cam, const Eigen::Vector3d& bearing_cam,
               double* distance_m, int* piece = nullptr, double time_s = 0.0) const;

 private:
  // Four planes through the camera centre (inward unit normals) that contain every pixel ray
  // of a region; `usable` false when the region has pixels without a bearing near its corners.
  struct Frustum {
    float normal[4][3];
    bool usable;
  };
  struct Tile {
    int x0, y0, x1, y1;
    Frustum frustum;
    float jacobian[2][3];  // d(pixel)/d(point) at the tile centre for a point at distance 1
  };
  struct FramePiece;        // a piece in camera coordinates, ready for the pixel loop
  struct TexelCoordinates;  // per pixel of a tile: mip level and position in its texels

  template <Radiance kRadiance>
  void RenderTiles(float weight, bool accumulate, float* out, const MosaicPattern& mosaic);
  bool BuildFrustum(int x0, int y0, int x1, int y1, Frustum* frustum) const;
  void PreparePieces(const Rigid3d& world_from_cam, double time_s);
  void DrawSnow(const Rigid3d& world_from_cam, double time_s, float* out, Radiance radiance,
                const MosaicPattern& mosaic);
  // True when no ray of `frustum` can hit piece `fp` (all its corners are outside one plane).
  static bool Culled(const Frustum& frustum, const FramePiece& fp);
  // The mip level (from the footprint, texels a pixel) and the texel position of the pixels of
  // a tile whose nearest hit is piece `id`; the other pixels keep their values.
  static void SurfaceCoordinates(const float* bx, const float* by, const float* bz,
                                 const FramePiece& fp, int32_t id, float texels_per_radian,
                                 const float* best_t, const int32_t* best_id,
                                 TexelCoordinates* out);

  std::shared_ptr<const Scene> scene_;
  CameraModel camera_;
  std::vector<float> bearings_;           // per tile: x[256], y[256], z[256]; NaN where none
  std::vector<float> cos4_;               // row-major
  std::vector<float> distances_;          // row-major, from the last RenderRadiance
  std::vector<int32_t> piece_ids_;        // row-major, from the last RenderRadiance
  std::vector<uint8_t> snow_;             // row-major: 1 where ApplyWater drew marine snow
  std::vector<Rigid3d> mover_from_body_;  // per mover: cam_from_body of the current frame
  std::vector<SnowParticle> snow_particles_;
  std::unique_ptr<CausticsField> caustics_;
  std::vector<Tile> tiles_;   // fine tiles, row-major
  std::vector<Tile> coarse_;  // blocks of kCoarse×kCoarse fine tiles (x0.. in tile units)
  Frustum image_frustum_;
  int tiles_x_ = 0, tiles_y_ = 0, coarse_x_ = 0, coarse_y_ = 0;
  float pixel_angle_rad_ = 0.0f;  // angular size of a pixel near the centre
  std::vector<FramePiece> frame_pieces_;
  std::vector<uint32_t> visible_;
  std::vector<uint32_t> coarse_candidates_;
  std::vector<uint32_t> candidates_;
};

// Renders both cameras of a rig moving along a scene's path, through the sensor model, with
// motion blur (SensorModel::motion_blur: along each pixel's true motion, or K sub-frames, K
// growing with the blur length). Render(0, ...) and Render(1, ...) may run concurrently on two
// threads; calls for the same camera must not overlap.
class RigRenderer {
 public:
  // `width`/`height` 0: the scene's rig size.
  RigRenderer(std::shared_ptr<const Scene> scene, const SensorModel& sensor = {}, int width = 0,
              int height = 0);

  const Scene& scene() const { return *scene_; }
  const CameraPath& path() const { return path_; }
  const VirtualRigGeometry& geometry() const { return geometry_; }
  const SensorModel& sensor() const { return sensor_; }
  int width(int index) const { return cameras_[index]->camera().width; }
  int height(int index) const { return cameras_[index]->camera().height; }

  // Renders camera `index` with the exposure centred at `t_s` into `out` (rows `stride` bytes
  // apart; 1 byte a pixel, 3 for Rgb8/Bgr8). `noise_seed` makes the noise reproducible.
  void Render(int index, double t_s, const ExposureSettings& settings, uint64_t noise_seed,
              uint8_t* out, int stride);
  Image Render(int index, double t_s, const ExposureSettings& settings, uint64_t noise_seed);
  // What camera `index`'s pixels of its last Render saw (CameraRenderer::Labels): 255 a fish,
  // 128 marine snow, 0 the static world (Mono8, the camera's size).
  Image Labels(int index) const;
  // The distance along each pixel's ray of camera `index`'s last Render (CameraRenderer::
  // distances(); row-major, the camera's size).
  const float* Distances(int index) const { return cameras_[index]->distances(); }

  // Changes one camera's resolution (intrinsics scaled, see ScaleCamera). Allocates: call it
  // when a consumer changes Width/Height, not per frame.
  void SetResolution(int index, int width, int height);

  // Ground truth: camera `index` in the world at `t_s` (exposure centre).
  Rigid3d WorldFromCam(int index, double t_s) const;
  // The calibration matching the current resolutions.
  RigCalibration Calibration() const;
  // Motion blur in pixels over an exposure centred at `t_s` (largest over a 3×3 grid of
  // pixels), and the number of sub-frames Render uses for it.
  double BlurPixels(int index, double t_s, double exposure_us) const;
  static int SubframesForBlur(double blur_px);

 private:
  std::shared_ptr<const Scene> scene_;
  SensorModel sensor_;
  CameraPath path_;
  VirtualRigGeometry geometry_;
  std::array<std::unique_ptr<CameraRenderer>, 2> cameras_;
  std::array<std::vector<float>, 2> radiance_;
  std::array<std::vector<float>, 2> motion_;      // 2 floats a pixel
  std::array<std::vector<float>, 2> row_values_;  // scratch: one row of radiance
  std::array<std::vector<uint8_t>, 2> row_dn_;    // scratch: one row of pixel values
};

}  // namespace fathom
