// The quick-look's height map against the rendered scenes' true geometry: `fathom render`
// (facade, seabed; 150 frames at 640x512), `fathom replay`, `fathom quicklook`; every cell of
// height.tif is taken into the scene (the survey frame aligned to the ground truth through the
// trajectory's poses) and compared with the first true surface a ray meets coming down the
// plane's normal from the cameras' side through that cell (the height a DSM holds there).
// Prints one QUICKLOOK line per scene (median and p95 of |error| in mm and in cells).
#include "drivers/virtual/scene.h"
#include "firmware/quicklook/geotiff.h"
#include "firmware/quicklook/quicklook.h"
#include "firmware/survey/survey_format.h"
#include "tests/eval/trajectory_eval.h"
#include "tests/support/run_command.h"
#include "tests/survey/scene_ray_caster.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

namespace fathom {
namespace {

namespace fs = std::filesystem;

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// scene_from_survey: the mean over the trajectory of truth(t) · survey(t)⁻¹.
Rigid3d SceneFromSurvey(const Survey& survey, const std::vector<StampedPose>& truth) {
  std::map<int64_t, Rigid3d> truth_by_ns;
  for (const StampedPose& p : truth) {
    truth_by_ns[static_cast<int64_t>(p.t_s * 1e9 + 0.5)] = p.world_from_cam;
  }
  Eigen::Vector4d q_sum = Eigen::Vector4d::Zero();
  Eigen::Vector3d t_sum = Eigen::Vector3d::Zero();
  int n = 0;
  Eigen::Quaterniond first = Eigen::Quaterniond::Identity();
  for (const TrajectoryRow& row : survey.trajectory) {
    auto it = truth_by_ns.lower_bound(row.t_ns - 1000);
    if (it == truth_by_ns.end() || std::abs(it->first - row.t_ns) > 1000) continue;
    const Rigid3d s = it->second * row.world_from_cam0.Inverse();
    Eigen::Quaterniond q = s.rotation();
    if (n == 0) first = q;
    if (q.dot(first) < 0) q.coeffs() = -q.coeffs();
    q_sum += q.coeffs();
    t_sum += s.translation();
    ++n;
  }
  Eigen::Quaterniond q(q_sum / n);
  q.normalize();
  // The translation that goes with the mean rotation: mean of truth centre − R·survey centre.
  t_sum.setZero();
  n = 0;
  for (const TrajectoryRow& row : survey.trajectory) {
    auto it = truth_by_ns.lower_bound(row.t_ns - 1000);
    if (it == truth_by_ns.end() || std::abs(it->first - row.t_ns) > 1000) continue;
    t_sum += it->second.translation() - q * row.world_from_cam0.translation();
    ++n;
  }
  return Rigid3d(q, t_sum / n);
}

class QuicklookAccuracyTest : public testing::TestWithParam<const char*> {};

TEST_P(QuicklookAccuracyTest, HeightMapLiesOnTheTrueSurface) {
  const std::string name = GetParam();
  const fs::path fixture = fs::path(FATHOM_BINARY_DIR) / "fixtures" / ("quicklook_" + name);
  const fs::path out = fs::path(FATHOM_BINARY_DIR) / "tests/survey/quicklook_accuracy" / name;
  fs::remove_all(out);
  fs::create_directories(out.parent_path());
  std::string log;
  const std::string bin = FATHOM_BIN;
  ASSERT_EQ(RunCommand(bin + " render " + name + " --out " + fixture.string() +
                           " --frames 150 --width 640 --height 512 --if-changed --quiet",
                       &log),
            0)
      << log;
  ASSERT_EQ(
      RunCommand(bin + " replay " + fixture.string() + " --out " + out.string() + " --quiet", &log),
      0)
      << log;
  ASSERT_EQ(RunCommand(bin + " quicklook " + out.string(), &log), 0) << log;
  std::printf("%s", log.c_str());

  Scene scene;
  std::string error;
  ASSERT_TRUE(BuiltinScene(name, &scene, &error)) << error;
  Survey survey;
  ASSERT_TRUE(ReadSurvey(out.string(), &survey, nullptr, &error)) << error;
  std::vector<StampedPose> truth;
  ASSERT_TRUE(ReadTumTrajectory((fixture / "groundtruth.tum").string(), &truth, &error)) << error;
  const Rigid3d scene_from_survey = SceneFromSurvey(survey, truth);

  // The grid: quicklook.json's plane and origin, height.tif's cells (read back by GDAL's tool as
  // a raw Float32 raster: gdal_translate -of ENVI).
  std::string text;
  ASSERT_TRUE(ReadTextFile((out / kQuicklookDir / "quicklook.json").string(), &text));
  const nlohmann::json q = nlohmann::json::parse(text);
  auto vec = [&](const char* key) {
    const auto& a = q["plane"][key];
    return Eigen::Vector3d(a[0].get<double>(), a[1].get<double>(), a[2].get<double>());
  };
  SurfacePlane plane{vec("origin"), vec("u"), vec("v"), vec("normal")};
  const int width = q["width"], height = q["height"];
  const double cell = q["cell_m"], u_min = q["origin_uv_m"][0], v_max = q["origin_uv_m"][1];
  const fs::path raw = out / "height.raw";
  ASSERT_EQ(RunCommand("gdal_translate -q -of ENVI " +
                           (out / kQuicklookDir / "height.tif").string() + " " + raw.string(),
                       &log),
            0)
      << log;
  std::vector<float> h(static_cast<size_t>(width) * height);
  std::ifstream(raw, std::ios::binary).read(reinterpret_cast<char*>(h.data()), h.size() * 4);

  double camera_height = 0.0;
  for (const ImageRow& row : survey.images) {
    camera_height += plane.ToPlane(row.world_from_cam0.translation()).z();
  }
  camera_height /= survey.images.size();
  const RayCaster caster(scene);
  const Eigen::Vector3d down = scene_from_survey.rotation() * -plane.normal;
  std::vector<double> err_mm, signed_mm;
  for (int y = 0; y < height; y += 2) {
    for (int x = 0; x < width; x += 2) {
      const float value = h[static_cast<size_t>(y) * width + x];
      if (value == static_cast<float>(kHeightNoData)) continue;
      const double u = u_min + (x + 0.5) * cell, v = v_max - (y + 0.5) * cell;
      const Eigen::Vector3d top = scene_from_survey * plane.ToWorld({u, v, camera_height});
      const double d = caster.Cast(top, down);
      if (!std::isfinite(d)) continue;
      signed_mm.push_back((value - (camera_height - d)) * 1e3);
      err_mm.push_back(std::abs(signed_mm.back()));
    }
  }
  ASSERT_GT(err_mm.size(), 1000u);
  const double median = Quantile(err_mm, 0.5), p95 = Quantile(err_mm, 0.95);
  std::printf(
      "QUICKLOOK scene=%s cells=%zu cell_mm=%.2f covered=%.1f%% median_abs_mm=%.2f "
      "p95_abs_mm=%.2f median_cells=%.2f p95_cells=%.2f bias_mm=%.2f\n",
      name.c_str(), err_mm.size() * 4, cell * 1e3, 100 * q["covered_share"].get<double>(), median,
      p95, median / (cell * 1e3), p95 / (cell * 1e3), Quantile(signed_mm, 0.5));
  // A fusion with a wrong pose, baseline or plane puts the surface centimetres off (and a wrong
  // baseline or focal length scales every height: a bias). Measured (tests/survey/README.md):
  // median 0.4 / 1.0 cells, p95 2.0 / 2.4 cells, bias under 1 mm on the facade / seabed.
  EXPECT_LT(median, 1.5 * cell * 1e3);
  EXPECT_LT(p95, 4.0 * cell * 1e3);
  EXPECT_LT(std::abs(Quantile(signed_mm, 0.5)), 0.5 * cell * 1e3);
  EXPECT_GT(q["covered_share"].get<double>(), 0.4);
}

INSTANTIATE_TEST_SUITE_P(Scenes, QuicklookAccuracyTest, testing::Values("facade", "seabed"),
                         [](const testing::TestParamInfo<const char*>& info) {
                           return std::string(info.param);
                         });

}  // namespace
}  // namespace fathom
