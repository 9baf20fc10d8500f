// `fathom quicklook SURVEY [--out DIR]`: the dense height map and orthophoto of a survey
// (firmware/quicklook/quicklook.h), with progress on stderr.
#include "firmware/app/commands.h"
#include "firmware/quicklook/quicklook.h"

#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

namespace fathom {

void RegisterQuicklookCommands(CLI::App& app) {
  struct Args {
    std::string survey, out;
    bool quiet = false;
    QuicklookOptions options;
  };
  auto args = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "quicklook", "Dense height map and orthophoto of a survey (GeoTIFF and PNG previews)");
  cmd->add_option("survey", args->survey, "Survey folder")->required();
  cmd->add_option("--out", args->out, "Output folder (default: SURVEY/quicklook)");
  cmd->add_option("--width", args->options.width_px, "Width the pairs are matched at, pixels")
      ->capture_default_str()
      ->check(CLI::Range(64, 8192));
  cmd->add_option("--cell-mm", args->options.cell_mm,
                  "Cell size in mm (default: the saved pairs' median GSD at --width)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--floor", args->options.floor,
                "Height map of the floor (a corridor, a tunnel) instead of the best-fit plane");
  cmd->add_flag("--quiet", args->quiet, "Print errors only");
  cmd->callback([args] {
    const std::string out = args->out.empty() ? args->survey + "/" + kQuicklookDir : args->out;
    auto last = std::chrono::steady_clock::now();
    const auto start = last;
    const bool quiet = args->quiet;
    QuicklookProgress progress = [&](int done, int total) {
      const auto now = std::chrono::steady_clock::now();
      if (quiet || (done < total && now - last < std::chrono::seconds(2))) return;
      last = now;
      std::fprintf(stderr, "fathom quicklook: %d/%d pairs matched, %.0f s\n", done, total,
                   std::chrono::duration<double>(now - start).count());
    };
    QuicklookResult result;
    std::string error;
    if (!ComputeQuicklook(args->survey, args->options, progress, &result, &error) ||
        !WriteQuicklook(result, args->options, out, &error)) {
      std::cerr << "error: " << error << "\n";
      throw CLI::RuntimeError(1);
    }
    for (const std::string& why : result.skipped) std::cerr << "warning: left out " << why << "\n";
    if (!quiet) {
      std::printf(
          "quicklook %s: %d of %d pairs, %d x %d cells of %.1f mm, %.1f %% seen (%.1f %% by >= 2 "
          "pairs), %.0f ms a pair (median), %.1f s\n",
          out.c_str(), result.pairs_used, result.pairs, result.rasters.width, result.rasters.height,
          result.rasters.cell_m * 1e3, 100 * result.covered_share, 100 * result.covered2_share,
          result.stereo_ms_median, result.seconds);
    }
  });
}

}  // namespace fathom
