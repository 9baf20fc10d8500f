// `fathom quicklook SURVEY`: dense stereo on a survey's saved pairs at reduced size, fused with
// the saved poses into a height map over the surveyed surface's best-fit plane (or a tunnel's
// floor) and an orthophoto on the same grid; GeoTIFF (GDAL) and PNG previews
// (docs/formats.md, "Quick-look"). Runs on the calling thread.
#pragma once

#include "firmware/quicklook/dense_stereo.h"
#include "firmware/quicklook/surface_grid.h"

#include <functional>
#include <string>
#include <vector>

namespace fathom {

inline constexpr const char* kQuicklookDir = "quicklook";

struct QuicklookOptions {
  int width_px = 640;   // the pairs are rectified to this width for matching (never enlarged)
  double cell_mm = 0;   // 0: the saved pairs' median GSD at that width
  bool floor = false;   // a corridor or tunnel: the height map of its floor
  double layer_mm = 0;  // 0: 3 cells (SurfaceGrid's layer)
  size_t max_cells = 16'000'000;
  int preview_px = 1600;  // longest side of the PNG previews
  DenseStereoOptions stereo;
};

struct QuicklookResult {
  int pairs = 0;                     // listed in images.csv
  int pairs_used = 0;                // matched and fused
  std::vector<std::string> skipped;  // one sentence per pair left out
  SurfaceRasters rasters;
  SurfacePlane plane;
  double covered_share = 0.0;     // cells seen by ≥ 1 pair, of the grid
  double covered2_share = 0.0;    // by ≥ 2 pairs
  double stereo_ms_median = 0.0;  // per pair: load, rectify, SGBM, points
  double seconds = 0.0;
};

// Called after each pair: (pairs done, pairs in the survey).
using QuicklookProgress = std::function<void(int, int)>;

// Computes the quick-look of the survey in `survey_dir`. False with one sentence on error (no
// calibration, no saved pairs, too few sparse points for the plane, a grid too large).
bool ComputeQuicklook(const std::string& survey_dir, const QuicklookOptions& options,
                      const QuicklookProgress& progress, QuicklookResult* result,
                      std::string* error);

// Writes height.tif, ortho.tif (GeoTIFF), height.png, ortho.png (previews, holes transparent)
// and quicklook.json into `out_dir` (created). False with a sentence naming the file.
bool WriteQuicklook(const QuicklookResult& result, const QuicklookOptions& options,
                    const std::string& out_dir, std::string* error);

}  // namespace fathom
