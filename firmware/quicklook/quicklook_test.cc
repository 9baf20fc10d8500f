// The quick-look's pieces: the plane fit and the grid's fusion on exact points, the GeoTIFFs
// read back by Debian's gdalinfo (size, cell, band type, nodata), and the errors for a survey
// without pairs or calibration. Accuracy on rendered scenes: tests/survey/quicklook_accuracy_test.
#include "firmware/quicklook/quicklook.h"

#include "firmware/quicklook/dense_stereo.h"
#include "firmware/quicklook/geotiff.h"
#include "firmware/quicklook/surface_grid.h"
#include "firmware/survey/survey_report.h"
#include "firmware/survey/synthetic_survey.h"
#include "tests/support/run_command.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace fathom {
namespace {

namespace fs = std::filesystem;

fs::path TestDir(const std::string& name) {
  const fs::path dir = fs::path(FATHOM_BINARY_DIR) / "tests/quicklook" / name;
  fs::remove_all(dir);
  fs::create_directories(dir.parent_path());
  return dir;
}

TEST(SurfacePlane, FitFacesTheCameras) {
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 100; ++i) points.emplace_back(0.1 * (i % 10), 0.05 * (i / 10), 3.0);
  SurfacePlane plane;
  std::string error;
  ASSERT_TRUE(FitSurfacePlane(points, {Eigen::Vector3d::Zero()}, &plane, &error)) << error;
  EXPECT_NEAR(plane.normal.z(), -1.0, 1e-9);      // from the wall back toward the camera
  EXPECT_NEAR(std::abs(plane.u.x()), 1.0, 1e-9);  // the longer extent
  EXPECT_NEAR(plane.u.cross(plane.v).dot(plane.normal), 1.0, 1e-9);
  EXPECT_FALSE(FitSurfacePlane({points.begin(), points.begin() + 5}, {}, &plane, &error));
  EXPECT_NE(error.find("at least 10"), std::string::npos) << error;
}

// Two pairs see a flat floor with a box on it; one sees the box 4 mm higher: the cell holds the
// mean of the pairs, cells no pair saw are holes, and a pair's floor behind the box's edge does
// not mix into the box's top.
TEST(SurfaceGrid, FusesPairsIntoHeightsAndHoles) {
  SurfacePlane plane;  // z up
  SurfaceGrid grid;
  std::string error;
  ASSERT_TRUE(grid.Init(plane, 0.0, 1.0, 0.0, 1.0, 0.01, 0.03, 1 << 20, &error)) << error;
  EXPECT_EQ(grid.width(), 100);
  EXPECT_EQ(grid.height(), 100);
  // Camera 2 m above the origin looking down (cam z = −world z).
  const Rigid3d world_from_cam(Eigen::Matrix3d(Eigen::Vector3d(1, -1, -1).asDiagonal()),
                               Eigen::Vector3d(0, 0, 2));
  for (const float box_top : {0.200f, 0.204f}) {
    std::vector<DensePoint> points;
    for (float x = 0.0025f; x < 0.5f; x += 0.005f) {
      for (float y = 0.0025f; y < 1.0f; y += 0.005f) {
        const bool on_box = x > 0.2f && x < 0.3f && y > 0.2f && y < 0.3f;
        const float z = on_box ? box_top : 0.0f;
        const Eigen::Vector3d cam = world_from_cam.Inverse() * Eigen::Vector3d(x, y, z);
        points.push_back({cam.cast<float>(), {10, 20, 30}});
        if (on_box && x < 0.21f) {  // a stray floor sample in the box's edge cells
          points.push_back(
              {(world_from_cam.Inverse() * Eigen::Vector3d(x, y, 0.0)).cast<float>(), {0, 0, 0}});
        }
      }
    }
    EXPECT_GT(grid.AddPair(world_from_cam, points, true), 4000);
  }
  const SurfaceRasters r = grid.Finish();
  auto at = [&](double u, double v) {
    return static_cast<size_t>((r.v_max - v) / r.cell_m) * r.width +
           static_cast<size_t>((u - r.u_min) / r.cell_m);
  };
  EXPECT_NEAR(r.height_m[at(0.105, 0.505)], 0.0, 1e-6);
  EXPECT_NEAR(r.height_m[at(0.255, 0.255)], 0.202, 1e-5);
  EXPECT_NEAR(r.height_m[at(0.205, 0.255)], 0.202, 1e-5);  // the edge: floor samples dropped
  EXPECT_TRUE(std::isnan(r.height_m[at(0.755, 0.505)]));   // no pair saw x > 0.5
  EXPECT_EQ(r.pairs[at(0.105, 0.505)], 2);
  EXPECT_EQ(r.bgr[3 * at(0.105, 0.505) + 2], 30);
  EXPECT_EQ(r.channels, 1);
}

nlohmann::json GdalInfo(const fs::path& file) {
  std::string out;
  // stderr left out: for a local (engineering) CRS, gdalinfo -json 3.6 reports that it cannot
  // compute the WGS 84 extent ("PROJ: proj_get_ellipsoid: CRS has no geodetic CRS").
  EXPECT_EQ(RunCommand("(gdalinfo -json " + file.string() + " 2>/dev/null)", &out), 0) << out;
  return nlohmann::json::parse(out, nullptr, false);
}

TEST(Quicklook, GeoTiffsReadBackByGdalinfo) {
  const fs::path dir = TestDir("geotiff");
  SyntheticSurveyOptions o;
  o.width = 320;
  o.height = 240;
  o.points = 2000;
  SyntheticSurveyTruth truth;
  std::string error;
  ASSERT_TRUE(WriteSyntheticSurvey((dir / "survey").string(), o, &truth, &error)) << error;
  QuicklookOptions options;
  options.cell_mm = 10.0;
  QuicklookResult result;
  int progress_calls = 0;
  ASSERT_TRUE(ComputeQuicklook((dir / "survey").string(), options,
                               [&](int, int total) {
                                 ++progress_calls;
                                 EXPECT_EQ(total, o.pairs);
                               },
                               &result, &error))
      << error;
  EXPECT_EQ(progress_calls, o.pairs);
  EXPECT_EQ(result.pairs_used, o.pairs);
  ASSERT_TRUE(WriteQuicklook(result, options, (dir / "out").string(), &error)) << error;
  for (const char* f : {"height.tif", "ortho.tif", "height.png", "ortho.png", "quicklook.json"}) {
    EXPECT_TRUE(fs::exists(dir / "out" / f)) << f;
  }

  const nlohmann::json h = GdalInfo(dir / "out/height.tif");
  ASSERT_TRUE(h.is_object());
  EXPECT_EQ(h["driverShortName"], "GTiff");
  EXPECT_EQ(h["size"][0], result.rasters.width);
  EXPECT_EQ(h["size"][1], result.rasters.height);
  EXPECT_DOUBLE_EQ(h["geoTransform"][1].get<double>(), 0.01);   // cell size, metres
  EXPECT_DOUBLE_EQ(h["geoTransform"][5].get<double>(), -0.01);  // north up
  EXPECT_DOUBLE_EQ(h["geoTransform"][0].get<double>(), result.rasters.u_min);
  ASSERT_EQ(h["bands"].size(), 1u);
  EXPECT_EQ(h["bands"][0]["type"], "Float32");
  EXPECT_DOUBLE_EQ(h["bands"][0]["noDataValue"].get<double>(), -9999.0);
  EXPECT_EQ(h["bands"][0]["unit"], "m");
  EXPECT_NE(h["coordinateSystem"]["wkt"].get<std::string>().find("ENGCRS"), std::string::npos);
  const nlohmann::json g = GdalInfo(dir / "out/ortho.tif");
  ASSERT_EQ(g["bands"].size(), 1u);  // grey pairs: one band
  EXPECT_EQ(g["bands"][0]["type"], "Byte");
  EXPECT_DOUBLE_EQ(g["bands"][0]["noDataValue"].get<double>(), 0.0);
  // gdalinfo's own text spelling of the nodata value.
  std::string text;
  ASSERT_EQ(RunCommand("gdalinfo " + (dir / "out/height.tif").string(), &text), 0);
  EXPECT_NE(text.find("NoData Value=-9999"), std::string::npos) << text;
  EXPECT_NE(text.find("Type=Float32"), std::string::npos) << text;
  EXPECT_NE(text.find("Pixel Size = (0.010000000000000,-0.010000000000000)"), std::string::npos)
      << text;
  EXPECT_GT(result.covered_share, 0.0);
  EXPECT_LT(result.covered_share, 1.0);  // the wall's edges lie outside the pairs: holes
}

// `fathom report` shows the previews of SURVEY/quicklook/ (as PNG data URLs: the page stays
// self-contained).
TEST(Quicklook, ReportShowsThePreviews) {
  const fs::path dir = TestDir("report");
  SyntheticSurveyTruth truth;
  std::string error, html;
  ASSERT_TRUE(WriteSyntheticSurvey((dir / "s").string(), {}, &truth, &error)) << error;
  fs::create_directories(dir / "ui");
  std::ofstream(dir / "ui/report.js") << "";
  std::ofstream(dir / "ui/report.css") << "";
  ASSERT_TRUE(MakeSurveyReport((dir / "s").string(), (dir / "ui").string(), &html, &error));
  EXPECT_EQ(html.find("quicklook-height"), std::string::npos);  // none yet
  QuicklookOptions options;
  options.cell_mm = 10.0;
  QuicklookResult result;
  ASSERT_TRUE(ComputeQuicklook((dir / "s").string(), options, nullptr, &result, &error)) << error;
  ASSERT_TRUE(WriteQuicklook(result, options, (dir / "s" / kQuicklookDir).string(), &error));
  ASSERT_TRUE(MakeSurveyReport((dir / "s").string(), (dir / "ui").string(), &html, &error));
  for (const char* id : {"id=\"quicklook-height\"", "id=\"quicklook-ortho\""}) {
    const size_t at = html.find(id);
    ASSERT_NE(at, std::string::npos) << id;
    // A PNG's signature, base64: iVBORw0KGgo.
    EXPECT_NE(html.find("src=\"data:image/png;base64,iVBORw0KGgo", at), std::string::npos) << id;
  }
  EXPECT_NE(html.find("cells of 10.0 mm"), std::string::npos);
}

TEST(Quicklook, SurveyWithoutPairsOrCalibrationSaysSo) {
  const fs::path dir = TestDir("errors");
  SyntheticSurveyOptions o;
  SyntheticSurveyTruth truth;
  std::string error;
  ASSERT_TRUE(WriteSyntheticSurvey((dir / "s").string(), o, &truth, &error)) << error;
  // No saved pairs: images.csv with its header only.
  {
    std::ifstream in(dir / "s/images.csv");
    std::string header;
    std::getline(in, header);
    in.close();
    std::ofstream(dir / "s/images.csv", std::ios::trunc) << header << "\n";
  }
  QuicklookResult result;
  EXPECT_FALSE(ComputeQuicklook((dir / "s").string(), {}, nullptr, &result, &error));
  EXPECT_NE(error.find("images.csv: no saved pairs"), std::string::npos) << error;
  fs::remove(dir / "s/calibration.yaml");
  EXPECT_FALSE(ComputeQuicklook((dir / "s").string(), {}, nullptr, &result, &error));
  EXPECT_NE(error.find("calibration.yaml: missing"), std::string::npos) << error;
  EXPECT_FALSE(ComputeQuicklook((dir / "nothing").string(), {}, nullptr, &result, &error));
  EXPECT_NE(error.find("nothing: no such survey folder"), std::string::npos) << error;
}

}  // namespace
}  // namespace fathom
