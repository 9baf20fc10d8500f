#include "firmware/quicklook/quicklook.h"

#include "firmware/quicklook/geotiff.h"
#include "firmware/survey/survey_format.h"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>

namespace fathom {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// The points the plane is fitted to: sparse_map.ply when the folder has it (the whole map covers
// the surface more evenly), else sparse.ply.
std::vector<Eigen::Vector3d> SurfacePoints(const Survey& survey) {
  std::vector<SparsePoint> map = survey.points;
  std::string text, error;
  std::vector<SparsePoint> whole;
  if (ReadTextFile(survey.dir + "/" + kSparseMapPly, &text) &&
      ParseSparsePly(text, kSparseMapPly, &whole, &error) && whole.size() > map.size()) {
    map.swap(whole);
  }
  std::vector<Eigen::Vector3d> points;
  points.reserve(map.size());
  for (const SparsePoint& p : map) points.push_back(p.position);
  return points;
}

// The plane, and the grid's extent: the surface points' 1st..99th percentiles on it, plus 5 %.
bool PlaneAndExtent(const Survey& survey, const QuicklookOptions& options, SurfacePlane* plane,
                    Eigen::Vector4d* extent, std::string* error) {
  const std::vector<Eigen::Vector3d> points = SurfacePoints(survey);
  std::vector<Eigen::Vector3d> centres;
  Eigen::Vector3d up = Eigen::Vector3d::Zero();
  for (const ImageRow& row : survey.images) {
    centres.push_back(row.world_from_cam0.translation());
    up -= row.world_from_cam0.RotationMatrix().col(1);  // cam0's y points down
  }
  const bool ok = options.floor ? FitFloorPlane(points, up, 0.05, plane, error)
                                : FitSurfacePlane(points, centres, plane, error);
  if (!ok) {
    *error = survey.dir + ": " + *error;
    return false;
  }
  std::vector<double> us, vs;
  for (const Eigen::Vector3d& p : points) {
    const Eigen::Vector3d q = plane->ToPlane(p);
    us.push_back(q.x());
    vs.push_back(q.y());
  }
  const double u0 = Quantile(us, 0.01), u1 = Quantile(us, 0.99);
  const double v0 = Quantile(vs, 0.01), v1 = Quantile(vs, 0.99);
  const double mu = 0.05 * (u1 - u0), mv = 0.05 * (v1 - v0);
  *extent = Eigen::Vector4d(u0 - mu, u1 + mu, v0 - mv, v1 + mv);
  return true;
}

// Loads one saved image; grey (for matching) and as stored (for colour).
bool LoadImage(const Survey& survey, const std::string& rel, const CameraModel& cam, cv::Mat* grey,
               cv::Mat* stored, std::string* why) {
  *stored = cv::imread(survey.dir + "/" + rel, cv::IMREAD_UNCHANGED);
  if (stored->empty()) {
    *why = rel + ": missing or not an image";
    return false;
  }
  if (stored->cols != cam.width || stored->rows != cam.height || stored->depth() != CV_8U) {
    *why = rel + ": " + std::to_string(stored->cols) + "x" + std::to_string(stored->rows) +
           " 8-bit expected " + std::to_string(cam.width) + "x" + std::to_string(cam.height);
    return false;
  }
  if (stored->channels() == 4) cv::cvtColor(*stored, *stored, cv::COLOR_BGRA2BGR);
  if (stored->channels() == 3) {
    cv::cvtColor(*stored, *grey, cv::COLOR_BGR2GRAY);
  } else {
    *grey = *stored;
  }
  return true;
}

// Matches and fuses one pair; false with `why` when it is left out.
bool FusePair(const Survey& survey, const ImageRow& row, const StereoRectifier& rectifier,
              DenseStereo* stereo, SurfaceGrid* grid, const QuicklookOptions& options,
              std::string* why) {
  cv::Mat grey[2], stored[2], rect[2], rect_colour;
  const std::string* names[2] = {&row.left_image, &row.right_image};
  for (int i = 0; i < 2; ++i) {
    if (!LoadImage(survey, *names[i], survey.rig.cameras[i], &grey[i], &stored[i], why)) {
      return false;
    }
    rectifier.Rectify(i, grey[i], &rect[i]);
  }
  const bool colour = stored[0].channels() == 3;
  if (colour) rectifier.Rectify(0, stored[0], &rect_colour);
  std::vector<DensePoint> points;
  points.reserve(static_cast<size_t>(rect[0].total()));
  const double distance = row.median_distance_m > 0 ? row.median_distance_m : 2.0;
  if (stereo->Compute(rect[0], rect[1], colour ? rect_colour : rect[0], distance, &points) == 0) {
    *why = row.left_image + ": no pixel matched";
    return false;
  }
  double min_h = -1e9, max_h = 1e9;
  if (options.floor) {  // the floor only: up to half the rig's height above it
    const double rig_h = grid->plane().ToPlane(row.world_from_cam0.translation()).z();
    min_h = -0.5 * rig_h;
    max_h = 0.5 * rig_h;
  }
  grid->AddPair(row.world_from_cam0, points, !colour, min_h, max_h);
  return true;
}

}  // namespace

bool ComputeQuicklook(const std::string& survey_dir, const QuicklookOptions& options,
                      const QuicklookProgress& progress, QuicklookResult* result,
                      std::string* error) {
  const auto start = std::chrono::steady_clock::now();
  std::error_code ec;
  if (!fs::is_directory(survey_dir, ec)) {
    *error = survey_dir + ": no such survey folder";
    return false;
  }
  if (!fs::exists(fs::path(survey_dir) / kCalibrationYaml, ec)) {
    *error = survey_dir + "/" + kCalibrationYaml +
             ": missing; the quick-look needs the rig calibration (`fathom survey check` rebuilds "
             "it from survey.json)";
    return false;
  }
  Survey survey;
  if (!ReadSurvey(survey_dir, &survey, nullptr, error)) return false;
  result->pairs = static_cast<int>(survey.images.size());
  if (survey.images.empty()) {
    *error = survey_dir + "/" + kImagesCsv + ": no saved pairs; the quick-look needs at least one";
    return false;
  }
  RectificationOptions ro;
  ro.tracking_scale =
      std::min(1.0, static_cast<double>(options.width_px) / survey.rig.cameras[0].width);
  StereoRectifier rectifier;
  if (!StereoRectifier::Create(survey.rig, ro, &rectifier, error)) {
    *error = survey_dir + "/" + kCalibrationYaml + ": cannot rectify the rig: " + *error;
    return false;
  }
  Eigen::Vector4d extent;
  if (!PlaneAndExtent(survey, options, &result->plane, &extent, error)) return false;
  std::vector<double> gsd;
  for (const ImageRow& row : survey.images) {
    if (row.median_gsd_m > 0) gsd.push_back(row.median_gsd_m);
  }
  const double cell_m = options.cell_mm > 0
                            ? options.cell_mm * 1e-3
                            : (gsd.empty() ? 0.005 : Quantile(gsd, 0.5)) / ro.tracking_scale;
  SurfaceGrid grid;
  if (!grid.Init(result->plane, extent[0], extent[1], extent[2], extent[3], cell_m,
                 options.layer_mm > 0 ? options.layer_mm * 1e-3 : 3 * cell_m, options.max_cells,
                 error)) {
    *error = survey_dir + ": " + *error;
    return false;
  }
  DenseStereo stereo(rectifier, options.stereo);
  std::vector<double> ms;
  for (size_t i = 0; i < survey.images.size(); ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    std::string why;
    if (FusePair(survey, survey.images[i], rectifier, &stereo, &grid, options, &why)) {
      ++result->pairs_used;
      ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    } else {
      result->skipped.push_back(why);
    }
    if (progress) progress(static_cast<int>(i + 1), result->pairs);
  }
  if (result->pairs_used == 0) {
    *error = survey_dir + ": none of the " + std::to_string(result->pairs) +
             " saved pairs could be matched (" + result->skipped.front() + ")";
    return false;
  }
  result->rasters = grid.Finish();
  size_t seen = 0, seen2 = 0;
  for (const uint16_t n : result->rasters.pairs) seen += n >= 1, seen2 += n >= 2;
  result->covered_share = static_cast<double>(seen) / result->rasters.pairs.size();
  result->covered2_share = static_cast<double>(seen2) / result->rasters.pairs.size();
  result->stereo_ms_median = Quantile(ms, 0.5);
  result->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return true;
}

namespace {

// The range a preview's colours span: the heights' 2nd..98th percentiles.
void HeightRange(const std::vector<float>& h, double* lo, double* hi) {
  std::vector<double> v;
  for (const float x : h) {
    if (std::isfinite(x)) v.push_back(x);
  }
  *lo = Quantile(v, 0.02);
  *hi = Quantile(v, 0.98);
  if (*hi <= *lo) *hi = *lo + 1e-3;
}

bool WritePreviews(const QuicklookResult& r, int preview_px, const fs::path& dir, double lo,
                   double hi, std::string* error) {
  const SurfaceRasters& g = r.rasters;
  cv::Mat level(g.height, g.width, CV_8UC1), ortho(g.height, g.width, CV_8UC4);
  cv::Mat alpha(g.height, g.width, CV_8UC1);
  for (int y = 0; y < g.height; ++y) {
    for (int x = 0; x < g.width; ++x) {
      const size_t c = static_cast<size_t>(y) * g.width + x;
      const float h = g.height_m[c];
      const bool seen = std::isfinite(h);
      level.at<uint8_t>(y, x) =
          static_cast<uint8_t>(seen ? std::clamp(255.0 * (h - lo) / (hi - lo), 0.0, 255.0) : 0.0);
      alpha.at<uint8_t>(y, x) = seen ? 255 : 0;
      ortho.at<cv::Vec4b>(y, x) =
          cv::Vec4b(g.bgr[3 * c], g.bgr[3 * c + 1], g.bgr[3 * c + 2], seen ? 255 : 0);
    }
  }
  cv::Mat coloured, height;
  cv::applyColorMap(level, coloured, cv::COLORMAP_VIRIDIS);
  cv::Mat planes[4];
  cv::split(coloured, planes);
  planes[3] = alpha;
  cv::merge(planes, 4, height);
  const double scale = std::min(1.0, static_cast<double>(preview_px) / std::max(g.width, g.height));
  for (auto& [name, image] : {std::pair{"height.png", height}, std::pair{"ortho.png", ortho}}) {
    cv::Mat out = image;
    if (scale < 1.0) cv::resize(image, out, cv::Size(), scale, scale, cv::INTER_NEAREST);
    if (!cv::imwrite((dir / name).string(), out)) {
      *error = (dir / name).string() + ": cannot write the preview";
      return false;
    }
  }
  return true;
}

json PlaneJson(const SurfacePlane& p) {
  auto v = [](const Eigen::Vector3d& x) { return json::array({x.x(), x.y(), x.z()}); };
  return {{"origin", v(p.origin)}, {"u", v(p.u)}, {"v", v(p.v)}, {"normal", v(p.normal)}};
}

}  // namespace

bool WriteQuicklook(const QuicklookResult& r, const QuicklookOptions& options,
                    const std::string& out_dir, std::string* error) {
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) {
    *error = out_dir + ": cannot create the folder (" + ec.message() + ")";
    return false;
  }
  const SurfaceRasters& g = r.rasters;
  GeoTiffGrid grid{g.width, g.height, g.cell_m, g.u_min, g.v_max, {}};
  const json plane = PlaneJson(r.plane);
  grid.metadata["FATHOM_SURFACE"] = options.floor ? "floor" : "best-fit plane";
  grid.metadata["FATHOM_PLANE"] = plane.dump();
  const fs::path dir(out_dir);
  if (!WriteHeightGeoTiff((dir / "height.tif").string(), grid, g.height_m, error) ||
      !WriteOrthoGeoTiff((dir / "ortho.tif").string(), grid, g.bgr, g.channels, error)) {
    return false;
  }
  double lo = 0, hi = 0;
  HeightRange(g.height_m, &lo, &hi);
  if (!WritePreviews(r, options.preview_px, dir, lo, hi, error)) return false;
  const json summary = {{"format", "fathom-quicklook"},
                        {"surface", options.floor ? "floor" : "best-fit plane"},
                        {"plane", plane},
                        {"cell_m", g.cell_m},
                        {"width", g.width},
                        {"height", g.height},
                        {"origin_uv_m", {g.u_min, g.v_max}},
                        {"pairs", r.pairs},
                        {"pairs_used", r.pairs_used},
                        {"skipped", r.skipped},
                        {"covered_share", r.covered_share},
                        {"covered2_share", r.covered2_share},
                        {"preview_height_range_m", {lo, hi}},
                        {"stereo_ms_per_pair_median", r.stereo_ms_median},
                        {"seconds", r.seconds}};
  std::ofstream file(dir / "quicklook.json");
  file << summary.dump(2) << "\n";
  if (!file) {
    *error = (dir / "quicklook.json").string() + ": cannot write";
    return false;
  }
  return true;
}

}  // namespace fathom
