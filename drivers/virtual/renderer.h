// Renderer: ray-casts a Scene through a camera model and turns radiance into sensor pixels.
#pragma once

#include "drivers/virtual/camera_path.h"
#include "drivers/virtual/rig_model.h"
#include "drivers/virtual/scene.h"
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
// plus shot noise (Poisson, drawn as Gaussian) and read noise, clipped at the full well; then
// DN = electrons × gain × 255 / full_well, rounded and clipped to 8 bits. Radiance 1 is a white
// surface under the scene's ambient light.
struct SensorModel {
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

// Renders one camera of a scene: a bearing per pixel is computed once (the lens model is
// inverted at construction), then each frame intersects those rays with the scene's pieces
// (culled per 16×16 tile by bounding cones), samples the mip-mapped textures and applies haze.
// Not thread-safe: use one CameraRenderer per thread (it holds scratch buffers).
class CameraRenderer {
 public:
  CameraRenderer(std::shared_ptr<const Scene> scene, const CameraModel& camera);
  ~CameraRenderer();
  CameraRenderer(const CameraRenderer&) = delete;
  CameraRenderer& operator=(const CameraRenderer&) = delete;

  const CameraModel& camera() const { return camera_; }
  // The unit bearing of every pixel (3 floats a pixel; NaN where the lens model has none).
  const float* bearings() const { return bearings_.data(); }

  // Linear RGB radiance (3 floats a pixel, row-major, width×height) seen from
  // `world_from_cam`; `weight` scales it, and `accumulate` adds to `rgb` instead of writing.
  // With `luminance_only`, one float a pixel: texel luminance × tint luminance (what a Mono8
  // sensor sees; exact for grey tints), about twice as fast.
  void RenderRadiance(const Rigid3d& world_from_cam, float weight, bool accumulate, float* rgb,
                      bool luminance_only = false);
  // The first scene hit along a camera-frame ray; false when it hits nothing.
  bool CastRay(const Rigid3d& world_from_cam, const Eigen::Vector3d& bearing_cam,
               double* distance_m, int* piece = nullptr) const;

 private:
  struct Tile {  // a bounding cone of the bearings of a block of pixels
    float axis[3];
    float half, cos_half, sin_half;  // cos_half > 1: the tile sees nothing
    int x0, y0, x1, y1;
  };
  struct FramePiece;  // a piece in camera coordinates, ready for the pixel loop

  template <int kChannels>
  void RenderTiles(float weight, bool accumulate, float* rgb);
  void BuildTiles();
  void PreparePieces(const Rigid3d& world_from_cam);

  std::shared_ptr<const Scene> scene_;
  CameraModel camera_;
  std::vector<float> bearings_;  // 3 per pixel, unit; NaN where the model cannot unproject
  std::vector<Tile> tiles_;      // fine tiles, row-major
  std::vector<Tile> coarse_;     // groups of kCoarse×kCoarse fine tiles
  int tiles_x_ = 0, tiles_y_ = 0, coarse_x_ = 0, coarse_y_ = 0;
  float pixel_angle_rad_ = 0.0f;  // angular size of a pixel near the centre
  std::vector<FramePiece> frame_pieces_;
  std::vector<uint32_t> coarse_candidates_;
  std::vector<uint32_t> candidates_;
};

// Renders both cameras of a rig moving along a scene's path, through the sensor model, with
// motion blur (the exposure is integrated over K sub-frames along the true motion, K growing
// with the blur length). Render(0, ...) and Render(1, ...) may run concurrently on two threads;
// calls for the same camera must not overlap.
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
};

}  // namespace fathom
