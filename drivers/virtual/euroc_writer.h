// EuRoC writer: renders a scene's path into an EuRoC/ASL folder with groundtruth.tum.
#pragma once

#include "drivers/virtual/renderer.h"
#include "slam/base/image.h"

#include <functional>
#include <string>

namespace fathom {

struct RenderDatasetOptions {
  std::string out_dir;
  int frames = 100;
  int width = 0;  // 0: the scene's
  int height = 0;
  double rate_hz = 0.0;      // 0: the scene's
  double exposure_us = 0.0;  // 0: the scene's
  double gain_db = 0.0;
  double start_time_s = 0.0;                 // path time of the first frame
  PixelFormat format = PixelFormat::kMono8;  // Mono8 or BayerRG8 (a raw mosaic PNG)
  uint64_t seed = 1;
  int threads = 2;  // one per camera at most
  // Motion blur from K whole sub-frames (exact, slower) instead of along each pixel's motion.
  bool subframe_blur = false;
  bool fisheye = false;  // the scene's rig with a fisheye (KB4) lens (UseFisheyeLens)
  // The scene's water effects (SceneWater), each replaced when ≥ 0.
  float caustics = -1.0f;
  int fish = -1;
  float snow = -1.0f;
  float snow_light = -1.0f;
  float attenuation = -1.0f;
  // Also writes OUT/mav0/cam{0,1}/labels/<t_ns>.png: what each pixel saw (255 a fish, 128
  // marine snow, 0 the static world; RigRenderer::Labels).
  bool labels = false;
};

// Writes OUT/mav0/cam{0,1}/{data.csv,data/<t_ns>.png,sensor.yaml} (T_BS: body = cam0), OUT/rig.yaml
// (fathom's rig calibration), OUT/groundtruth.tum (cam0 in world, every frame, time in seconds,
// the exposure centre), OUT/render.yaml (scene, size, exposure, format). Frame i is at path
// time start + i / rate; its timestamp is 1 s + i / rate in nanoseconds (EuRoC style). False
// with one sentence in `error` on a write failure.
bool RenderEurocDataset(const std::string& scene_name_or_path, const RenderDatasetOptions& options,
                        std::string* error,
                        const std::function<void(int frame)>& progress = nullptr);

// The timestamp the writer gives frame `index`.
int64_t DatasetTimestampNs(int index, double rate_hz);

}  // namespace fathom
