// GeoTIFF output of the quick-look through GDAL: one raster on the surface grid, in a local
// engineering frame (the survey's plane axes, metres), cell size = the grid's cell.
// Any thread (GDAL's driver registration is done once, under GDAL's own lock).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace fathom {

struct GeoTiffGrid {
  int width = 0, height = 0;
  double cell_m = 0.0;
  double u_min = 0.0, v_max = 0.0;              // top-left corner of the top-left cell
  std::map<std::string, std::string> metadata;  // written as GDAL metadata items
};

// The nodata value of the height raster (GDAL_NODATA tag; gdalinfo: "NoData Value=-9999").
inline constexpr double kHeightNoData = -9999.0;

// Writes `height_m` (width×height, row-major, NaN = not seen) as one Float32 band, metres,
// nodata kHeightNoData, DEFLATE-compressed and tiled. False with a sentence naming `path`.
bool WriteHeightGeoTiff(const std::string& path, const GeoTiffGrid& grid,
                        const std::vector<float>& height_m, std::string* error);

// Writes the orthophoto: `channels` Byte bands (1 grey, 3 RGB from `bgr`, 3 bytes a cell),
// nodata 0 (a seen cell is never 0).
bool WriteOrthoGeoTiff(const std::string& path, const GeoTiffGrid& grid,
                       const std::vector<uint8_t>& bgr, int channels, std::string* error);

}  // namespace fathom
