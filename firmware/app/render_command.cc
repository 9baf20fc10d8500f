// `fathom render SCENE --out DIR`: renders a scene's path into an EuRoC folder (virtual rig).
#include "drivers/virtual/euroc_writer.h"
#include "drivers/virtual/scene.h"
#include "firmware/app/commands.h"

#include <CLI/CLI.hpp>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>

namespace fathom {
namespace {

struct RenderArgs {
  std::string scene;
  std::string format = "Mono8";
  bool if_changed = false;
  bool quiet = false;
  RenderDatasetOptions options;
};

// The arguments that decide a folder's content, so `--if-changed` can skip a current one.
std::string Stamp(const RenderArgs& a) {
  std::ostringstream s;
  s << "scene=" << a.scene << " frames=" << a.options.frames << " width=" << a.options.width
    << " height=" << a.options.height << " rate=" << a.options.rate_hz
    << " exposure=" << a.options.exposure_us << " gain=" << a.options.gain_db
    << " start=" << a.options.start_time_s << " format=" << a.format << " seed=" << a.options.seed
    << " blur=" << (a.options.subframe_blur ? "subframes" : "pixel")
    << (a.options.fisheye ? " lens=fisheye" : "") << " caustics=" << a.options.caustics
    << " fish=" << a.options.fish << " snow=" << a.options.snow
    << " snow_light=" << a.options.snow_light << " attenuation=" << a.options.attenuation
    << (a.options.labels ? " labels" : "")
    << " renderer=3 water=2";  // bump when the renderer's pixels change
  return s.str();
}

void Run(const RenderArgs& args) {
  RenderDatasetOptions options = args.options;
  if (!ParsePixelFormat(args.format, &options.format)) {
    std::cerr << "fathom render: --format: expected Mono8 or BayerRG8, got '" << args.format
              << "'\n";
    throw CLI::RuntimeError(2);
  }
  namespace fs = std::filesystem;
  const fs::path stamp_path = fs::path(options.out_dir) / ".render-stamp";
  const std::string stamp = Stamp(args);
  if (args.if_changed) {
    std::ifstream in(stamp_path);
    std::string existing;
    std::getline(in, existing);
    if (existing == stamp) {
      if (!args.quiet) std::cout << "fathom render: " << options.out_dir << " is current\n";
      return;
    }
  }
  std::error_code ec;
  fs::remove(stamp_path, ec);
  const auto start = std::chrono::steady_clock::now();
  std::string error;
  auto progress = [&](int frame) {
    if (!args.quiet && (frame + 1) % 50 == 0) {
      std::cout << "fathom render: " << frame + 1 << "/" << options.frames << " frames\n"
                << std::flush;
    }
  };
  if (!RenderEurocDataset(args.scene, options, &error, progress)) {
    std::cerr << "fathom render: " << error << "\n";
    throw CLI::RuntimeError(1);
  }
  std::ofstream(stamp_path) << stamp << "\n";
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!args.quiet) {
    std::cout << "fathom render: wrote " << options.frames << " stereo pairs of '" << args.scene
              << "' to " << options.out_dir << " in " << seconds << " s\n";
  }
}

}  // namespace

void RegisterRenderCommands(CLI::App& app) {
  auto args = std::make_shared<RenderArgs>();
  CLI::App* render = app.add_subcommand(
      "render", "Render a virtual-rig scene into an EuRoC folder with groundtruth.tum");
  std::string scenes;
  for (const std::string& name : BuiltinSceneNames()) scenes += (scenes.empty() ? "" : ", ") + name;
  render->add_option("scene", args->scene, "Built-in scene (" + scenes + ") or a scene YAML file")
      ->required();
  render->add_option("--out", args->options.out_dir, "Output folder")->required();
  render->add_option("--frames", args->options.frames, "Stereo pairs to render")
      ->capture_default_str();
  render->add_option("--width", args->options.width, "Image width (default: the scene's, 1280)");
  render->add_option("--height", args->options.height, "Image height (default: the scene's, 1024)");
  render->add_option("--rate", args->options.rate_hz, "Frame rate in Hz (default: the scene's)");
  render->add_option("--exposure-us", args->options.exposure_us,
                     "Exposure time (default: the scene's)");
  render->add_option("--gain-db", args->options.gain_db, "Analogue gain")->capture_default_str();
  render->add_option("--start", args->options.start_time_s, "Path time of the first frame, s")
      ->capture_default_str();
  render->add_option("--format", args->format, "Mono8 or BayerRG8")->capture_default_str();
  render->add_option("--seed", args->options.seed, "Noise seed")->capture_default_str();
  render->add_option("--threads", args->options.threads, "Render threads (1 or 2)")
      ->capture_default_str();
  render->add_flag("--fisheye", args->options.fisheye,
                   "Fisheye (Kannala-Brandt) lenses: TUM-VI's camera scaled to the width, ~150° "
                   "across");
  render->add_option("--caustics", args->options.caustics,
                     "Sunlight caustics: strength of the moving light net (0 off; default: the "
                     "scene's)");
  render->add_option(
      "--fish", args->options.fish,
      "Fish crossing under the path (0 off; every third fills a quarter of the view)");
  render->add_option("--snow", args->options.snow,
                     "Marine snow: share of 0.15 m cells holding a particle, 0-1 (0 off)");
  render->add_option("--snow-light", args->options.snow_light,
                     "A light on the rig: radiance of a white particle at 1 m (backscatter)");
  render->add_option("--attenuation", args->options.attenuation,
                     "Colour loss with range: multiplies the water's per-channel attenuation "
                     "(red first; 0 off)");
  render->add_flag("--labels", args->options.labels,
                   "Also write mav0/camN/labels/<t>.png: 255 fish, 128 marine snow, 0 static");
  render->add_flag("--subframe-blur", args->options.subframe_blur,
                   "Motion blur from whole sub-frames (exact, slower) instead of per-pixel motion");
  render->add_flag("--if-changed", args->if_changed,
                   "Do nothing when OUT was rendered with the same arguments (test fixtures)");
  render->add_flag("--quiet", args->quiet, "Print errors only");
  render->callback([args] { Run(*args); });
}

}  // namespace fathom
