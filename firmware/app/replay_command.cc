// `fathom replay DATASET --out DIR [--calib rig.yaml] [--config fathom.yaml] [--realtime]`.
#include "firmware/app/commands.h"
#include "firmware/app/replay.h"

#include <CLI/CLI.hpp>

#include <iostream>
#include <memory>

namespace fathom {

void RegisterReplayCommands(CLI::App& app) {
  auto options = std::make_shared<ReplayOptions>();
  CLI::App* replay = app.add_subcommand(
      "replay", "Run the whole pipeline offline on an EuRoC/ASL or KITTI odometry folder");
  replay->add_option("DATASET", options->dataset, "Dataset folder")->required();
  replay->add_option("--out", options->out_dir, "Output folder (trajectory.tum, stats.json)")
      ->required();
  replay->add_option("--calib", options->calib_path,
                     "Rig calibration YAML (default: the dataset's sensor.yaml / calib.txt)");
  replay->add_option("--config", options->config_path, "fathom.yaml (tracking settings)");
  replay->add_flag("--realtime", options->realtime, "Pace pairs at the recorded rate");
  replay->add_option("--max-frames", options->max_frames, "Stop after this many pairs");
  replay->add_flag("--quiet", options->quiet, "No progress line");
  replay->callback([options] {
    ReplayStats stats;
    std::string error;
    if (!RunReplay(*options, {}, &stats, &error)) {
      std::cerr << "fathom replay: " << error << "\n";
      throw CLI::RuntimeError(1);
    }
    if (!options->quiet) {
      std::cout << "fathom replay: " << stats.frames_tracked << "/" << stats.frames_in
                << " pairs tracked, lost " << stats.times_lost << " times, " << stats.keyframes
                << " keyframes, " << stats.map_points << " points, " << stats.pairs_per_second
                << " pairs/s, peak " << stats.peak_rss_mb << " MB; wrote " << options->out_dir
                << "/trajectory.tum and stats.json\n";
    }
  });
}

}  // namespace fathom
