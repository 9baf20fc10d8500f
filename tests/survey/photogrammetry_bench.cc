// make bench-photogrammetry: the photogrammetric result of rendered surveys, smart capture against
// timed 1 Hz capture of the same walk. Per scene (facade, seabed, tunnel): `fathom render` (640x512
// at 20 Hz), `fathom replay` twice (survey.capture_mode overlap, then timed at 1 Hz), `fathom
// export colmap`, COLMAP's point_triangulator (tracks from the export's database, points cleared)
// and rig_bundle_adjuster (baseline and intrinsics held), then the triangulated points' distance to
// the scene's true surface (through the adjusted left camera that sees each nearest: its pose in
// the model and the ground truth's at that time, so drift does not count), and the share of the
// true surface seen in the GSD range by ≥ 2 saved pairs, of the surface the walk's frames see in
// range at least twice. Prints one table. Not a test (tens of minutes): tests/survey/README.md,
// "Photogrammetric result".
#include "drivers/virtual/scene.h"
#include "firmware/survey/survey_format.h"
#include "tests/eval/trajectory_eval.h"
#include "tests/support/run_command.h"
#include "tests/survey/scene_ray_caster.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace fathom {
namespace {

namespace fs = std::filesystem;

constexpr double kGsdMinMm = 3.0, kGsdMaxMm = 9.0;  // the range at 640x512 (f = 416 px)

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

struct Row {
  std::string scene, mode;
  int images = 0, points = 0;
  double coverage = 0, rms_mm = 0, p95_mm = 0, rms_gsd = 0, p95_gsd = 0;
};

bool Run(const std::string& command) {
  std::string log;
  std::fprintf(stderr, "+ %s\n", command.c_str());
  const int status = RunCommand(command, &log);
  if (status != 0) std::fprintf(stderr, "failed (%d):\n%s\n", status, log.c_str());
  return status == 0;
}

std::vector<Eigen::Vector3d> ReadPoints3D(const std::string& path) {
  std::vector<Eigen::Vector3d> points;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream f(line);
    long id;
    double x, y, z;
    if (f >> id >> x >> y >> z) points.emplace_back(x, y, z);
  }
  return points;
}

struct View {
  Rigid3d cam_from_survey, scene_from_cam;
};

// The adjusted model's left cameras (images.txt: cam_from_world, names left/<t_ns>.png), each with
// the ground truth's pose at its time: the points are measured in the frame the adjustment left.
std::vector<View> ModelViews(const std::string& images_txt,
                             const std::map<int64_t, Rigid3d>& truth) {
  std::vector<View> views;
  std::ifstream in(images_txt);
  std::string line;
  bool header_line = true;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (header_line) {
      std::istringstream f(line);
      int id, camera;
      double qw, qx, qy, qz, tx, ty, tz;
      std::string name;
      f >> id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> camera >> name;
      if (name.rfind("left/", 0) == 0) {
        const int64_t t_ns = std::stoll(name.substr(5));
        auto it = truth.lower_bound(t_ns - 1000);
        if (it != truth.end() && std::abs(it->first - t_ns) <= 1000) {
          views.push_back({Rigid3d(Eigen::Quaterniond(qw, qx, qy, qz).normalized(),
                                   Eigen::Vector3d(tx, ty, tz)),
                           it->second});
        }
      }
    }
    header_line = !header_line;
  }
  return views;
}

// Distances (mm, GSD) of survey-frame points to the true surface.
void Accuracy(const std::vector<Eigen::Vector3d>& points, const std::vector<View>& views,
              const CameraModel& cam, const RayCaster& caster, Row* row) {
  std::vector<double> mm, gsd;
  double sq_mm = 0, sq_gsd = 0;
  for (const Eigen::Vector3d& p : points) {
    double best_z = 1e9;
    Eigen::Vector3d best;
    for (const View& v : views) {
      const Eigen::Vector3d x = v.cam_from_survey * p;
      Eigen::Vector2d px;
      if (x.z() <= 0.05 || x.z() >= best_z || !cam.Project(x, &px) || !cam.InImage(px)) continue;
      best_z = x.z();
      best = v.scene_from_cam * x;
    }
    if (best_z >= 1e9) continue;
    const double d = caster.Distance(best);
    mm.push_back(d * 1e3);
    gsd.push_back(d / (best_z / cam.fx));
    sq_mm += mm.back() * mm.back();
    sq_gsd += gsd.back() * gsd.back();
  }
  row->points = static_cast<int>(mm.size());
  row->rms_mm = mm.empty() ? 0 : std::sqrt(sq_mm / mm.size());
  row->rms_gsd = gsd.empty() ? 0 : std::sqrt(sq_gsd / gsd.size());
  row->p95_mm = Quantile(mm, 0.95);
  row->p95_gsd = Quantile(gsd, 0.95);
}

// How many of `poses` (scene frame) see each surface point unoccluded within the GSD range.
std::vector<int> InRangeViews(const std::vector<Eigen::Vector3d>& surface,
                              const std::vector<Rigid3d>& poses, const CameraModel& cam,
                              const RayCaster& caster) {
  std::vector<int> count(surface.size(), 0);
  for (const Rigid3d& world_from_cam : poses) {
    const Rigid3d cam_from_world = world_from_cam.Inverse();
    for (size_t i = 0; i < surface.size(); ++i) {
      const Eigen::Vector3d x = cam_from_world * surface[i];
      Eigen::Vector2d px;
      if (x.z() <= 0.05 || !cam.Project(x, &px) || !cam.InImage(px)) continue;
      const double gsd_mm = x.z() / cam.fx * 1e3;
      if (gsd_mm < kGsdMinMm || gsd_mm > kGsdMaxMm) continue;
      const Eigen::Vector3d dir = (surface[i] - world_from_cam.translation()).normalized();
      const double d = (surface[i] - world_from_cam.translation()).norm();
      if (caster.Cast(world_from_cam.translation(), dir) < d - 0.01) continue;  // occluded
      ++count[i];
    }
  }
  return count;
}

bool MeasureMode(const std::string& scene_name, const std::string& mode, const fs::path& data,
                 const fs::path& root, const std::string& bin, const Scene& scene,
                 const std::vector<StampedPose>& truth, Row* row) {
  const fs::path out = root / (scene_name + "_" + mode);
  const fs::path config = root / (mode + ".yaml");
  std::ofstream(config) << "survey:\n  gsd_min_mm: " << kGsdMinMm << "\n  gsd_max_mm: " << kGsdMaxMm
                        << "\n  capture_mode: " << (mode == "timed" ? "timed" : "overlap")
                        << "\n  timed_rate_hz: 1.0\n";
  const std::string colmap = "QT_QPA_PLATFORM=offscreen colmap";
  const std::string c = (out / "colmap").string();
  fs::remove_all(out);
  if (!Run(bin + " replay " + data.string() + " --out " + out.string() + "/survey --config " +
           config.string() + " --quiet") ||
      !Run(bin + " export colmap " + out.string() + "/survey --out " + c) ||
      !Run("mkdir -p " + c + "/tri " + c + "/ba && " + colmap +
           " point_triangulator --database_path " + c + "/database.db --image_path " + c +
           "/images --input_path " + c + "/sparse/0 --output_path " + c +
           "/tri --clear_points 1") ||
      !Run(colmap + " rig_bundle_adjuster --input_path " + c + "/tri --output_path " + c +
           "/ba --rig_config_path " + c +
           "/rig_config.json --estimate_rig_relative_poses 0"
           " --RigBundleAdjustment.refine_relative_poses 0"
           // The rig is calibrated: with the focal length free, a facade's few near-planar
           // images let COLMAP trade focal length for depth (416 → 361 px, the cameras 15 cm
           // nearer the wall, measured).
           " --BundleAdjustment.refine_focal_length 0 --BundleAdjustment.refine_extra_params 0") ||
      !Run(colmap + " model_converter --input_path " + c + "/ba --output_path " + c +
           "/ba --output_type TXT")) {
    return false;
  }
  Survey survey;
  std::string error;
  if (!ReadSurvey((out / "survey").string(), &survey, nullptr, &error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return false;
  }
  std::map<int64_t, Rigid3d> truth_by_ns;
  for (const StampedPose& p : truth) truth_by_ns[std::llround(p.t_s * 1e9)] = p.world_from_cam;
  const RayCaster caster(scene);
  const CameraModel& cam = survey.rig.cameras[0];
  row->scene = scene_name;
  row->mode = mode;
  row->images = 2 * static_cast<int>(survey.images.size());
  Accuracy(ReadPoints3D(c + "/ba/points3D.txt"), ModelViews(c + "/ba/images.txt", truth_by_ns), cam,
           caster, row);
  // Coverage: the true surface the walk sees in range twice (every 5th frame), and of it what
  // the saved pairs' left cameras see in range twice (their true poses).
  const std::vector<Eigen::Vector3d> surface = caster.Sample(20000, 5);
  std::vector<Rigid3d> walk, saved;
  for (size_t i = 0; i < truth.size(); i += 5) walk.push_back(truth[i].world_from_cam);
  for (const ImageRow& image : survey.images) {
    auto it = truth_by_ns.lower_bound(image.t_ns - 1000);
    if (it != truth_by_ns.end()) saved.push_back(it->second);
  }
  const std::vector<int> by_walk = InRangeViews(surface, walk, cam, caster);
  const std::vector<int> by_saved = InRangeViews(surface, saved, cam, caster);
  int reachable = 0, covered = 0;
  for (size_t i = 0; i < surface.size(); ++i) {
    if (by_walk[i] < 2) continue;
    ++reachable;
    covered += by_saved[i] >= 2;
  }
  row->coverage = reachable ? 100.0 * covered / reachable : 0.0;
  return true;
}

}  // namespace
}  // namespace fathom

int main(int argc, char** argv) {
  using namespace fathom;
  if (argc < 3) {
    std::fprintf(stderr, "usage: photogrammetry_bench FATHOM_BIN WORK_DIR [FRAMES] [SCENE...]\n");
    return 2;
  }
  const std::string bin = argv[1];
  const fs::path root = argv[2];
  const int frames = argc > 3 ? std::atoi(argv[3]) : 600;
  std::vector<std::string> scenes;
  for (int i = 4; i < argc; ++i) scenes.push_back(argv[i]);
  if (scenes.empty()) scenes = {"facade", "seabed", "tunnel"};
  fs::create_directories(root);
  std::vector<Row> rows;
  for (const std::string& name : scenes) {
    const fs::path data = root / (name + "_" + std::to_string(frames));
    if (!Run(bin + " render " + name + " --out " + data.string() + " --frames " +
             std::to_string(frames) + " --width 640 --height 512 --if-changed --quiet")) {
      return 1;
    }
    Scene scene;
    std::string error;
    std::vector<StampedPose> truth;
    if (!BuiltinScene(name, &scene, &error) ||
        !ReadTumTrajectory((data / "groundtruth.tum").string(), &truth, &error)) {
      std::fprintf(stderr, "%s\n", error.c_str());
      return 1;
    }
    for (const char* mode : {"smart", "timed"}) {
      Row row;
      if (!MeasureMode(name, mode, data, root, bin, scene, truth, &row)) return 1;
      rows.push_back(row);
    }
  }
  std::printf(
      "\n%d frames at 20 Hz (640x512), GSD range %.0f-%.0f mm\n"
      "| scene | capture | images | coverage %% | points | RMS mm | p95 mm | RMS GSD | p95 GSD |\n"
      "| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
      frames, kGsdMinMm, kGsdMaxMm);
  for (const Row& r : rows) {
    std::printf("| %s | %s | %d | %.1f | %d | %.2f | %.2f | %.2f | %.2f |\n", r.scene.c_str(),
                r.mode == "smart" ? "smart" : "timed 1 Hz", r.images, r.coverage, r.points,
                r.rms_mm, r.p95_mm, r.rms_gsd, r.p95_gsd);
  }
  return 0;
}
