#include "firmware/quicklook/geotiff.h"

#include <cpl_conv.h>
#include <gdal_priv.h>
#include <ogr_spatialref.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <mutex>

namespace fathom {
namespace {

// The survey's local engineering frame: x along the plane's u axis, y along v, metres.
std::string LocalFrameWkt() {
  OGRSpatialReference srs;
  srs.SetLocalCS("fathom survey plane (local engineering frame, metres)");
  srs.SetLinearUnits(SRS_UL_METER, 1.0);
  char* wkt = nullptr;
  srs.exportToWkt(&wkt);
  std::string out = wkt ? wkt : "";
  CPLFree(wkt);
  return out;
}

struct DatasetCloser {
  void operator()(GDALDataset* d) const { GDALClose(d); }
};

// Creates the file (as PATH.tmp, renamed by Commit) with the grid's georeferencing.
std::unique_ptr<GDALDataset, DatasetCloser> Create(const std::string& tmp, const GeoTiffGrid& grid,
                                                   int bands, GDALDataType type,
                                                   std::string* error) {
  static std::once_flag registered;
  std::call_once(registered, [] { GDALAllRegister(); });
  GDALDriver* driver = GetGDALDriverManager()->GetDriverByName("GTiff");
  if (!driver) {
    *error = "GDAL has no GTiff driver";
    return nullptr;
  }
  char** options = nullptr;
  options = CSLSetNameValue(options, "COMPRESS", "DEFLATE");
  options = CSLSetNameValue(options, "TILED", "YES");
  if (bands == 3) options = CSLSetNameValue(options, "PHOTOMETRIC", "RGB");
  std::unique_ptr<GDALDataset, DatasetCloser> ds(
      driver->Create(tmp.c_str(), grid.width, grid.height, bands, type, options));
  CSLDestroy(options);
  if (!ds) {
    *error = tmp + ": GDAL cannot create the GeoTIFF (" + CPLGetLastErrorMsg() + ")";
    return nullptr;
  }
  double transform[6] = {grid.u_min, grid.cell_m, 0.0, grid.v_max, 0.0, -grid.cell_m};
  ds->SetGeoTransform(transform);
  ds->SetProjection(LocalFrameWkt().c_str());
  for (const auto& [key, value] : grid.metadata) ds->SetMetadataItem(key.c_str(), value.c_str());
  return ds;
}

bool Commit(std::unique_ptr<GDALDataset, DatasetCloser> ds, const std::string& tmp,
            const std::string& path, std::string* error) {
  ds->FlushCache();
  ds.reset();
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    *error = path + ": cannot rename the GeoTIFF into place";
    return false;
  }
  return true;
}

}  // namespace

bool WriteHeightGeoTiff(const std::string& path, const GeoTiffGrid& grid,
                        const std::vector<float>& height_m, std::string* error) {
  const std::string tmp = path + ".tmp";
  auto ds = Create(tmp, grid, 1, GDT_Float32, error);
  if (!ds) return false;
  std::vector<float> values(height_m);
  for (float& v : values) {
    if (!std::isfinite(v)) v = static_cast<float>(kHeightNoData);
  }
  GDALRasterBand* band = ds->GetRasterBand(1);
  band->SetNoDataValue(kHeightNoData);
  band->SetUnitType("m");
  band->SetDescription("height above the surface plane");
  if (band->RasterIO(GF_Write, 0, 0, grid.width, grid.height, values.data(), grid.width,
                     grid.height, GDT_Float32, 0, 0) != CE_None) {
    *error = path + ": GDAL cannot write the height band (" + CPLGetLastErrorMsg() + ")";
    return false;
  }
  return Commit(std::move(ds), tmp, path, error);
}

bool WriteOrthoGeoTiff(const std::string& path, const GeoTiffGrid& grid,
                       const std::vector<uint8_t>& bgr, int channels, std::string* error) {
  const std::string tmp = path + ".tmp";
  auto ds = Create(tmp, grid, channels, GDT_Byte, error);
  if (!ds) return false;
  const int colour_order[3] = {2, 1, 0};  // band 1 red = B,G,R's third byte
  std::vector<uint8_t> plane(static_cast<size_t>(grid.width) * grid.height);
  for (int b = 0; b < channels; ++b) {
    const int k = channels == 1 ? 0 : colour_order[b];
    for (size_t i = 0; i < plane.size(); ++i) plane[i] = bgr[3 * i + k];
    GDALRasterBand* band = ds->GetRasterBand(b + 1);
    band->SetNoDataValue(0.0);
    if (channels == 3) band->SetColorInterpretation(static_cast<GDALColorInterp>(GCI_RedBand + b));
    if (band->RasterIO(GF_Write, 0, 0, grid.width, grid.height, plane.data(), grid.width,
                       grid.height, GDT_Byte, 0, 0) != CE_None) {
      *error = path + ": GDAL cannot write the orthophoto (" + CPLGetLastErrorMsg() + ")";
      return false;
    }
  }
  return Commit(std::move(ds), tmp, path, error);
}

}  // namespace fathom
