#include "drivers/virtual/euroc_writer.h"

#include "slam/camera/rig_io.h"

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <thread>

namespace fathom {

int64_t DatasetTimestampNs(int index, double rate_hz) {
  return 1000000000LL + static_cast<int64_t>(std::llround(index * 1e9 / rate_hz));
}

bool RenderEurocDataset(const std::string& scene_name_or_path, const RenderDatasetOptions& options,
                        std::string* error, const std::function<void(int)>& progress) {
  auto fail = [&](const std::string& message) {
    if (error != nullptr) *error = message;
    return false;
  };
  auto scene = std::make_shared<Scene>();
  if (!LoadScene(scene_name_or_path, scene.get(), error)) return false;
  if (options.fisheye) UseFisheyeLens(&scene->rig);
  SceneWater water = scene->water;
  if (options.caustics >= 0) water.caustics = options.caustics;
  if (options.fish >= 0) water.fish = options.fish;
  if (options.snow >= 0) water.snow = options.snow;
  if (options.snow_light >= 0) water.snow_light = options.snow_light;
  if (options.attenuation >= 0) water.attenuation = options.attenuation;
  if (!SetSceneWater(water, scene.get(), error)) return false;
  if (options.frames <= 0) return fail("--frames: expected a positive number of frames");
  if (options.format != PixelFormat::kMono8 && options.format != PixelFormat::kBayerRG8) {
    return fail("--format: expected Mono8 or BayerRG8");
  }
  const double rate = options.rate_hz > 0 ? options.rate_hz : scene->rig.rate_hz;
  ExposureSettings settings;
  settings.exposure_us = options.exposure_us > 0 ? options.exposure_us : scene->rig.exposure_us;
  settings.gain_db = options.gain_db;
  settings.format = options.format;
  SensorModel sensor;
  if (options.subframe_blur) sensor.motion_blur = SensorModel::MotionBlur::kSubframes;
  RigRenderer renderer(scene, sensor, options.width, options.height);

  namespace fs = std::filesystem;
  const fs::path root(options.out_dir);
  std::error_code ec;
  for (int cam = 0; cam < 2; ++cam) {
    fs::create_directories(root / "mav0" / ("cam" + std::to_string(cam)) / "data", ec);
    if (!ec && options.labels) {
      fs::create_directories(root / "mav0" / ("cam" + std::to_string(cam)) / "labels", ec);
    }
    if (ec) return fail(options.out_dir + ": cannot create the folder (" + ec.message() + ")");
  }
  const RigCalibration calibration = renderer.Calibration();
  std::string message;
  if (!WriteRigYaml(calibration, (root / "rig.yaml").string(), &message)) return fail(message);
  const Rigid3d body_from_cam[2] = {Rigid3d::Identity(), calibration.cam1_from_cam0.Inverse()};
  for (int cam = 0; cam < 2; ++cam) {
    const fs::path sensor = root / "mav0" / ("cam" + std::to_string(cam)) / "sensor.yaml";
    if (!WriteEurocSensorYaml(calibration.cameras[cam], body_from_cam[cam], sensor.string(),
                              &message, rate)) {
      return fail(message);
    }
  }
  std::ofstream csv[2];
  for (int cam = 0; cam < 2; ++cam) {
    const fs::path p = root / "mav0" / ("cam" + std::to_string(cam)) / "data.csv";
    csv[cam].open(p);
    if (!csv[cam]) return fail(p.string() + ": cannot be written");
    csv[cam] << "#timestamp [ns],filename\n";
  }
  std::ofstream gt(root / "groundtruth.tum");
  if (!gt) return fail((root / "groundtruth.tum").string() + ": cannot be written");
  gt << "# cam0 in world (TUM: t tx ty tz qx qy qz qw), t in seconds at the exposure centre\n";
  gt << std::setprecision(17);

  Image images[2];
  for (int cam = 0; cam < 2; ++cam) {
    images[cam] = Image::Allocate(renderer.width(cam), renderer.height(cam), settings.format);
  }
  bool write_ok[2] = {true, true};
  for (int i = 0; i < options.frames; ++i) {
    const double t = options.start_time_s + i / rate;
    const int64_t stamp = DatasetTimestampNs(i, rate);
    auto render_one = [&](int cam) {
      renderer.Render(cam, t, settings, options.seed * 1000003ULL + 2ULL * i + cam,
                      images[cam].data(), images[cam].stride());
      const fs::path png =
          root / "mav0" / ("cam" + std::to_string(cam)) / "data" / (std::to_string(stamp) + ".png");
      write_ok[cam] = cv::imwrite(png.string(), images[cam].Mat());
      if (options.labels && write_ok[cam]) {
        const fs::path labels = root / "mav0" / ("cam" + std::to_string(cam)) / "labels" /
                                (std::to_string(stamp) + ".png");
        write_ok[cam] = cv::imwrite(labels.string(), renderer.Labels(cam).Mat());
      }
    };
    if (options.threads >= 2) {
      std::thread second(render_one, 1);
      render_one(0);
      second.join();
    } else {
      render_one(0);
      render_one(1);
    }
    if (!write_ok[0] || !write_ok[1]) {
      return fail(options.out_dir + ": cannot write frame " + std::to_string(i) + " images");
    }
    for (int cam = 0; cam < 2; ++cam) csv[cam] << stamp << "," << stamp << ".png\n";
    const std::array<double, 7> tum = renderer.WorldFromCam(0, t).ToTum();
    gt << stamp * 1e-9;
    for (double v : tum) gt << " " << v;
    gt << "\n";
    if (progress) progress(i);
  }
  std::ofstream info(root / "render.yaml");
  info << "# How this folder was rendered (fathom render)\n"
       << "scene: " << scene->name << "\n"
       << "frames: " << options.frames << "\n"
       << "width: " << renderer.width(0) << "\nheight: " << renderer.height(0) << "\n"
       << "rate_hz: " << rate << "\n"
       << "exposure_us: " << settings.exposure_us << "\n"
       << "gain_db: " << settings.gain_db << "\n"
       << "pixel_format: " << PixelFormatName(settings.format) << "\n"
       << "lens: " << (scene->rig.lens == CameraModelType::kFisheyeKb4 ? "fisheye" : "pinhole")
       << "\n"
       << "start_time_s: " << options.start_time_s << "\n"
       << "seed: " << options.seed << "\n"
       << "path_length_m: " << renderer.path().LengthM() << "\n"
       << "water: {caustics: " << scene->water.caustics << ", fish: " << scene->water.fish
       << ", snow: " << scene->water.snow << ", snow_light: " << scene->water.snow_light
       << ", attenuation: " << scene->water.attenuation << "}\n";
  for (int cam = 0; cam < 2; ++cam) {
    if (!csv[cam].good()) return fail(options.out_dir + ": data.csv could not be written");
  }
  if (!gt.good() || !info.good()) return fail(options.out_dir + ": could not finish writing");
  return true;
}

}  // namespace fathom
