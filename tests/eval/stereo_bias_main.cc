// fathom-stereo-bias: measures the depth the estimator sees against the rendered scene's true
// depth, on a folder written by `fathom render` (its scene is ray cast for the ground truth).
//
//   fathom-stereo-bias DATASET [--frames N] [--step K] [--csv FILE] [--tum FILE] [--features N]
//
// Runs the whole tracking pipeline (rectification, ORB stereo front end, SLAM with local
// mapping on the calling thread, so the run is deterministic) over the first N pairs and reports
//  1. the stereo disparity of every matched left feature of every K-th pair against the true
//     disparity at that left pixel (the scene ray cast from the ground-truth cam0 pose through
//     the rectified pixel), by disparity, pyramid level and sub-pixel phase;
//  2. at the end, the depth of every map-point observation in its keyframe (estimated pose and
//     point) against the true depth along that keyframe feature's ray from the keyframe's
//     ground-truth pose: the map's scale, which is what the trajectory's scale error follows;
//  3. every frame's tracked map points whose depth is off by more than 20 % from the scene's
//     (wrong map points the pose optimisation used), the distinct ones by origin (stereo depth
//     in the keyframe that made them, or triangulated there from a mono feature), every frame's
//     stereo matches whose depth is off by > 20 % (by level), and the trajectory twice: as
//     tracked, and ORB-SLAM2's way (each frame relative to its reference keyframe, composed with
//     that keyframe's last pose at the end).
#include "drivers/virtual/scene.h"
#include "firmware/daemon/tracking_pipeline.h"
#include "slam/camera/rig_io.h"
#include "tests/eval/trajectory_eval.h"
#include "tests/survey/scene_ray_caster.h"

#include <CLI/CLI.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <string>
#include <vector>

namespace fathom {
namespace {

struct Stats {
  std::vector<double> values;
  void Add(double v) { values.push_back(v); }
  double Mean() const {
    double s = 0.0;
    for (double v : values) s += v;
    return values.empty() ? 0.0 : s / values.size();
  }
  double Median() const {
    if (values.empty()) return 0.0;
    std::vector<double> v = values;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  }
  // Mean of the values within 3 robust sigmas of the median (wrong matches left out).
  double TrimmedMean() const {
    if (values.empty()) return 0.0;
    const double m = Median();
    const double limit = 3.0 * std::max(Mad(), 1.4826 * 1e-6);
    double s = 0.0;
    int n = 0;
    for (double v : values) {
      if (std::abs(v - m) <= limit) {
        s += v;
        ++n;
      }
    }
    return n > 0 ? s / n : 0.0;
  }
  double Mad() const {
    if (values.empty()) return 0.0;
    const double m = Median();
    std::vector<double> dev;
    for (double v : values) dev.push_back(std::abs(v - m));
    std::nth_element(dev.begin(), dev.begin() + dev.size() / 2, dev.end());
    return 1.4826 * dev[dev.size() / 2];
  }
};

void PrintRow(const char* label, const Stats& s) {
  std::printf("  %-22s n %6zu  mean %+8.4f  trimmed %+8.4f  median %+8.4f  sigma(MAD) %7.4f\n",
              label, s.values.size(), s.Mean(), s.TrimmedMean(), s.Median(), s.Mad());
}

std::string RenderYamlValue(const std::string& path, const std::string& key) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) {
      std::string v = line.substr(key.size() + 1);
      v.erase(0, v.find_first_not_of(' '));
      return v;
    }
  }
  return {};
}

int Main(int argc, char** argv) {
  CLI::App app{"Stereo depth and map depth against a rendered scene's true depth"};
  std::string dataset, csv_path;
  int frames = 150, step = 5;
  TrackingPipelineOptions options;
  app.add_option("dataset", dataset, "a folder written by fathom render")->required();
  app.add_option("--frames", frames, "pairs to run");
  app.add_option("--step", step, "measure the stereo matches of every step-th pair");
  app.add_option("--csv", csv_path, "per-match rows: frame level u v d_true d_meas");
  std::string tum_path;
  app.add_option("--tum", tum_path, "write the estimated trajectory (cam0 in world, TUM)");
  app.add_option("--features", options.features, "ORB features per image (fathom.yaml's default)");
  CLI11_PARSE(app, argc, argv);

  std::string error;
  const std::string scene_name = RenderYamlValue(dataset + "/render.yaml", "scene");
  Scene scene;
  if (!LoadScene(scene_name, &scene, &error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 1;
  }
  const RayCaster caster(scene);
  RigCalibration rig;
  if (!ReadRigYaml(dataset + "/rig.yaml", &rig, &error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 1;
  }
  std::vector<StampedPose> gt;
  if (!ReadTumTrajectory(dataset + "/groundtruth.tum", &gt, &error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 1;
  }
  std::vector<int64_t> stamps;
  {
    std::ifstream in(dataset + "/mav0/cam0/data.csv");
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      stamps.push_back(std::stoll(line.substr(0, line.find(','))));
    }
  }
  options.threaded_mapping = false;
  options.parallel_front_end = false;
  auto pipeline = TrackingPipeline::Create(rig, options, nullptr, &error);
  if (!pipeline) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 1;
  }
  const RectifiedStereo& rect = pipeline->tracking_camera();
  const Eigen::Matrix3d cam0_from_rect0 = pipeline->rectifier().RectFromCam(0).transpose();
  const double bf = rect.focal_px * rect.baseline_m;
  std::printf("%s (%s): %dx%d rectified f %.4f px, baseline %.6f m, cx %.4f / %.4f, cy %.4f\n",
              dataset.c_str(), scene_name.c_str(), rect.width, rect.height, rect.focal_px,
              rect.baseline_m, rect.cx[0], rect.cx[1], rect.cy);

  // The true depth (rectified-left z) seen through rectified left pixel (u, v) from cam0 pose
  // `world_from_cam0`; ≤ 0 when the ray hits nothing.
  auto true_depth = [&](const Rigid3d& world_from_cam0, double u, double v) {
    const Eigen::Vector3d ray_rect((u - rect.cx[0]) / rect.focal_px, (v - rect.cy) / rect.focal_px,
                                   1.0);
    const Eigen::Vector3d dir_cam0 = (cam0_from_rect0 * ray_rect).normalized();
    const Eigen::Vector3d dir_world = world_from_cam0.rotation() * dir_cam0;
    const double t = caster.Cast(world_from_cam0.translation(), dir_world);
    if (!std::isfinite(t)) return -1.0;
    return t / ray_rect.norm();
  };
  // The true depths at pixel (u, v) and 3 px around it (a corner on a depth border is right at
  // either side's depth); false when every ray misses.
  auto true_depth_range = [&](const Rigid3d& world_from_cam0, double u, double v, double* z_min,
                              double* z_max) {
    *z_min = 1e9;
    *z_max = 0.0;
    for (const auto& [du, dv] : {std::pair{0, 0}, {3, 0}, {-3, 0}, {0, 3}, {0, -3}}) {
      const double z = true_depth(world_from_cam0, u + du, v + dv);
      if (z <= 0.0) continue;
      *z_min = std::min(*z_min, z);
      *z_max = std::max(*z_max, z);
    }
    return *z_max > 0.0;
  };
  auto gt_at = [&](int64_t t_ns, Rigid3d* pose) {
    const double t = t_ns * 1e-9;
    for (const StampedPose& p : gt) {
      if (std::abs(p.t_s - t) < 1e-6) {
        *pose = p.world_from_cam;
        return true;
      }
    }
    return false;
  };

  std::FILE* csv = csv_path.empty() ? nullptr : std::fopen(csv_path.c_str(), "w");
  if (csv) std::fprintf(csv, "frame,level,u,v,right_x,d_true,d_meas\n");
  Stats all, by_level[8];
  std::map<int, Stats> by_disparity;  // 10 px bins
  Stats by_phase[10];                 // phase of the true right column's fraction
  Stats relative;                     // (d_meas − d_true) / d_true
  const int n = std::min<int>(frames, static_cast<int>(stamps.size()));
  int tracked = 0;
  int64_t tracked_points = 0, wrong_points = 0, wrong_near = 0, wrong_far = 0, wrong_half = 0;
  int frames_with_wrong = 0;
  // Every frame's stereo matches against the scene's depth at the keypoint (and 3 px around).
  int64_t stereo_matches = 0, stereo_wrong = 0, stereo_wrong_by_level[8] = {};
  // The distinct wrong map points by origin: stereo depth in the keyframe that made them, or
  // triangulated across keyframes (mono there); frames each was tracked in.
  std::map<PointId, std::pair<int, int>> wrong_ids;  // id -> (origin 1 stereo / 0 mono, frames)
  std::vector<StampedPose> trajectory;
  struct RelativePose {
    double t_s;
    KeyframeId reference;
    Rigid3d frame_from_reference;
  };
  std::vector<RelativePose> relative_poses;
  std::map<KeyframeId, Rigid3d> keyframe_poses;  // the last pose each keyframe had
  // Call with the map locked.
  auto note_keyframe_poses = [&](const Map& map) {
    for (const auto& [id, kf] : map.keyframes()) keyframe_poses[id] = kf->cam_from_world;
  };
  for (int i = 0; i < n; ++i) {
    const std::string name = std::to_string(stamps[i]) + ".png";
    const cv::Mat left = cv::imread(dataset + "/mav0/cam0/data/" + name, cv::IMREAD_GRAYSCALE);
    const cv::Mat right = cv::imread(dataset + "/mav0/cam1/data/" + name, cv::IMREAD_GRAYSCALE);
    if (left.empty() || right.empty()) continue;
    const FrameReport& report = pipeline->Process(left, right, stamps[i]);
    if (report.state == TrackingState::kTracking || report.state == TrackingState::kRelocalized) {
      ++tracked;
      trajectory.push_back({stamps[i] * 1e-9, pipeline->WorldFromCam0(report)});
      // ORB-SLAM2's convention: the frame's pose relative to its reference keyframe, composed
      // at the end with that keyframe's final (bundle-adjusted) pose.
      Map& map = pipeline->slam().map();
      std::lock_guard lock(map.mutex());
      note_keyframe_poses(map);
      const KeyframeId ref = pipeline->slam().tracker().reference_keyframe();
      if (keyframe_poses.count(ref) != 0) {
        relative_poses.push_back(
            {stamps[i] * 1e-9, ref, report.cam_from_world * keyframe_poses[ref].Inverse()});
      }
    }
    Rigid3d pose;
    if (!gt_at(stamps[i], &pose)) continue;
    // The tracked points against the scene: a point whose depth in this frame is off by more
    // than 20 % is a wrong map point the pose optimisation used (a wrong stereo or
    // triangulation match); one close point outweighs hundreds of right ones.
    if (report.points != nullptr && report.Trusted()) {
      int wrong = 0;
      for (const TrackedPoint& t : *report.points) {
        if (t.depth_m <= 0.0f) continue;
        double z_min, z_max;
        if (!true_depth_range(pose, t.u, t.v, &z_min, &z_max)) continue;
        ++tracked_points;
        if (t.depth_m < 0.8 * z_min) {
          ++wrong_near;
          wrong_half += t.depth_m < 0.5 * z_min;
        } else if (t.depth_m > 1.2 * z_max) {
          ++wrong_far;
        } else {
          continue;
        }
        ++wrong;
        auto [it, inserted] = wrong_ids.try_emplace(t.id, -1, 0);
        ++it->second.second;
        if (inserted) {
          Map& map = pipeline->slam().map();
          std::lock_guard lock(map.mutex());
          const MapPoint* p = map.point(t.id);
          const Keyframe* kf = p != nullptr ? map.keyframe(p->first_keyframe) : nullptr;
          if (kf != nullptr) {
            for (const auto& [okf, feature] : p->observations) {
              if (okf == kf->id) it->second.first = kf->features[feature].right_u >= 0.0f;
            }
          }
        }
      }
      wrong_points += wrong;
      frames_with_wrong += wrong > 0;
    }
    const StereoFeatures& f = pipeline->features();
    for (int k = 0; k < f.left.size(); ++k) {
      if (!f.HasDepth(k)) continue;
      const Keypoint& kp = f.left.keypoints[k];
      double z_min, z_max;
      if (!true_depth_range(pose, kp.x, kp.y, &z_min, &z_max)) continue;
      ++stereo_matches;
      if (f.depth[k] < 0.8 * z_min || f.depth[k] > 1.2 * z_max) {
        ++stereo_wrong;
        ++stereo_wrong_by_level[std::clamp(kp.level, 0, 7)];
      }
    }
    if (i % step != 0) continue;
    for (int k = 0; k < f.left.size(); ++k) {
      if (f.right_x[k] < 0.0f) continue;
      const Keypoint& kp = f.left.keypoints[k];
      const double z = true_depth(pose, kp.x, kp.y);
      if (z <= 0.0) continue;
      const double d_true = bf / z;
      const double d_meas = kp.x - f.right_x[k] - rect.CxOffsetPx();
      const double e = d_meas - d_true;
      if (std::abs(e) > 3.0) continue;  // a wrong match, not a bias
      all.Add(e);
      relative.Add(e / d_true);
      by_level[std::clamp(kp.level, 0, 7)].Add(e);
      by_disparity[static_cast<int>(d_true / 10.0)].Add(e);
      const double true_right = kp.x - rect.CxOffsetPx() - d_true;
      const double phase = true_right - std::floor(true_right);
      by_phase[std::clamp(static_cast<int>(phase * 10.0), 0, 9)].Add(e);
      if (csv) {
        std::fprintf(csv, "%d,%d,%.3f,%.3f,%.4f,%.5f,%.5f\n", i, kp.level, kp.x, kp.y, f.right_x[k],
                     d_true, d_meas);
      }
    }
  }
  pipeline->Finish();
  if (csv) std::fclose(csv);
  std::printf("tracked %d/%d pairs\n", tracked, n);
  std::printf(
      "tracked map points with depth off by > 20 %%: %lld of %lld (%lld nearer, %lld of them at "
      "less than half the true depth; %lld farther), in %d of %d frames\n",
      static_cast<long long>(wrong_points), static_cast<long long>(tracked_points),
      static_cast<long long>(wrong_near), static_cast<long long>(wrong_half),
      static_cast<long long>(wrong_far), frames_with_wrong, tracked);
  {
    int n_by[3] = {}, f_by[3] = {};
    for (const auto& [id, w] : wrong_ids) {
      n_by[w.first + 1] += 1;
      f_by[w.first + 1] += w.second;
    }
    std::printf(
        "wrong map points: %zu distinct; made from stereo %d (%d frames), triangulated %d (%d "
        "frames), unknown %d (%d frames)\n",
        wrong_ids.size(), n_by[2], f_by[2], n_by[1], f_by[1], n_by[0], f_by[0]);
  }
  std::printf("stereo matches with depth off by > 20 %%: %lld of %lld, by level:",
              static_cast<long long>(stereo_wrong), static_cast<long long>(stereo_matches));
  for (int64_t w : stereo_wrong_by_level) std::printf(" %lld", static_cast<long long>(w));
  std::printf("\n");
  {
    std::vector<StampedPose> matched_gt, matched_est;
    AssociateByTime(gt, trajectory, 0.002, &matched_gt, &matched_est);
    if (!tum_path.empty() && !WriteTumTrajectory(tum_path, trajectory, &error)) {
      std::fprintf(stderr, "%s\n", error.c_str());
    }
    std::printf("trajectory (mapping on the tracking thread): %s\n",
                AteResultJson(EvaluateTrajectory(matched_gt, matched_est)).c_str());
    {
      Map& map = pipeline->slam().map();
      std::lock_guard lock(map.mutex());
      note_keyframe_poses(map);
    }
    std::vector<StampedPose> composed;
    for (const RelativePose& r : relative_poses) {
      composed.push_back({r.t_s, pipeline->WorldFromCam0Pose(r.frame_from_reference *
                                                             keyframe_poses[r.reference])});
    }
    AssociateByTime(gt, composed, 0.002, &matched_gt, &matched_est);
    std::printf("trajectory relative to the final keyframes (ORB-SLAM2's): %s\n",
                AteResultJson(EvaluateTrajectory(matched_gt, matched_est)).c_str());
  }
  std::printf("stereo disparity error d_meas - d_true (px), matches within 3 px of the truth:\n");
  PrintRow("all", all);
  std::printf("  relative (d_meas-d_true)/d_true: trimmed mean %+.5f %%, median %+.5f %%\n",
              100.0 * relative.TrimmedMean(), 100.0 * relative.Median());
  for (int l = 0; l < 8; ++l) {
    if (by_level[l].values.empty()) continue;
    char label[32];
    std::snprintf(label, sizeof(label), "level %d", l);
    PrintRow(label, by_level[l]);
  }
  for (const auto& [bin, s] : by_disparity) {
    char label[32];
    std::snprintf(label, sizeof(label), "d_true %3d-%3d px", bin * 10, bin * 10 + 10);
    PrintRow(label, s);
  }
  for (int p = 0; p < 10; ++p) {
    char label[32];
    std::snprintf(label, sizeof(label), "right phase %.1f-%.1f", p / 10.0, (p + 1) / 10.0);
    PrintRow(label, by_phase[p]);
  }

  // The map: every observation's estimated depth in its keyframe against the true depth.
  Stats map_ratio, map_ratio_stereo, map_ratio_mono, kf_scale;
  Stats repeat_u[8], repeat_v[8];  // keypoint error by level (pixels), below
  {
    Map& map = pipeline->slam().map();
    std::lock_guard lock(map.mutex());
    for (const auto& [id, kf] : map.keyframes()) {
      Rigid3d pose;
      if (!gt_at(kf->t_ns, &pose)) continue;
      for (size_t j = 0; j < kf->point_ids.size(); ++j) {
        if (kf->point_ids[j] == kNoId) continue;
        const MapPoint* p = map.point(kf->point_ids[j]);
        if (p == nullptr) continue;
        const MapFeature& m = kf->features[j];
        const double z_est = (kf->cam_from_world * p->position_world).z();
        const double z_true = true_depth(pose, m.u, m.v);
        if (z_true <= 0.0 || z_est <= 0.0) continue;
        const double r = z_est / z_true - 1.0;
        if (std::abs(r) > 0.2) continue;
        map_ratio.Add(r);
        (m.right_u >= 0.0f ? map_ratio_stereo : map_ratio_mono).Add(r);
      }
    }
    // Keypoint repeatability: the true surface point behind each keyframe observation of a map
    // point (ray cast from that keyframe's ground-truth pose), and how far each observation lies
    // from the others' mean projected with the true pose. With exact keypoints every
    // observation of one point would hit the same surface point; the spread is the left
    // keypoints' own error, the noise the pose optimisation weighs by level.
    const Eigen::Matrix3d rect0_from_cam0 = cam0_from_rect0.transpose();
    struct Hit {
      Rigid3d world_from_cam0;
      Eigen::Vector3d x_world;
      double u, v;
      int level;
    };
    std::vector<Hit> hits;
    for (const auto& [pid, point] : map.points()) {
      hits.clear();
      for (const auto& [kf_id, feature] : point->observations) {
        const Keyframe* kf = map.keyframe(kf_id);
        Rigid3d pose;
        if (kf == nullptr || !gt_at(kf->t_ns, &pose)) continue;
        const MapFeature& m = kf->features[feature];
        const double z = true_depth(pose, m.u, m.v);
        if (z <= 0.0) continue;
        const Eigen::Vector3d p_rect((m.u - rect.cx[0]) / rect.focal_px * z,
                                     (m.v - rect.cy) / rect.focal_px * z, z);
        hits.push_back({pose, pose * (cam0_from_rect0 * p_rect), m.u, m.v, m.level});
      }
      if (hits.size() < 3) continue;
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (const Hit& h : hits) sum += h.x_world;
      for (const Hit& h : hits) {
        const Eigen::Vector3d others = (sum - h.x_world) / static_cast<double>(hits.size() - 1);
        const Eigen::Vector3d p = rect0_from_cam0 * (h.world_from_cam0.Inverse() * others);
        if (p.z() <= 0.0) continue;
        const double du = h.u - (rect.focal_px * p.x() / p.z() + rect.cx[0]);
        const double dv = h.v - (rect.focal_px * p.y() / p.z() + rect.cy);
        if (std::abs(du) > 10.0 || std::abs(dv) > 10.0) continue;  // a ray past a depth border
        const int l = std::clamp(h.level, 0, 7);
        repeat_u[l].Add(du);
        repeat_v[l].Add(dv);
      }
    }
    // Keyframe-to-keyframe distances against the true ones (the trajectory's own scale).
    std::vector<std::pair<int64_t, const Keyframe*>> ordered;
    for (const auto& [id, kf] : map.keyframes()) ordered.emplace_back(kf->t_ns, kf.get());
    std::sort(ordered.begin(), ordered.end());
    const Rigid3d cam0_from_rect0_pose(Eigen::Quaterniond(cam0_from_rect0),
                                       Eigen::Vector3d::Zero());
    for (size_t k = 1; k < ordered.size(); ++k) {
      Rigid3d a, b;
      if (!gt_at(ordered[k - 1].first, &a) || !gt_at(ordered[k].first, &b)) continue;
      const double true_d = (a.translation() - b.translation()).norm();
      const double est_d = (ordered[k - 1].second->Centre() - ordered[k].second->Centre()).norm();
      if (true_d > 0.05) kf_scale.Add(est_d / true_d - 1.0);
    }
  }
  std::printf("map: observation depth z_est / z_true - 1 (%% ; |.| < 20 %%):\n");
  auto pct = [](const char* label, const Stats& s) {
    std::printf("  %-22s n %6zu  trimmed mean %+.4f %%  median %+.4f %%  sigma %.4f %%\n", label,
                s.values.size(), 100.0 * s.TrimmedMean(), 100.0 * s.Median(), 100.0 * s.Mad());
  };
  pct("all observations", map_ratio);
  pct("stereo observations", map_ratio_stereo);
  pct("mono observations", map_ratio_mono);
  pct("keyframe steps", kf_scale);
  std::printf(
      "keypoints: observation minus the true surface point of the point's other keyframe\n"
      "observations, projected with the true pose (px; sigma against level scale 1.2^l):\n");
  for (int l = 0; l < 8; ++l) {
    if (repeat_u[l].values.empty()) continue;
    std::printf(
        "  level %d  n %6zu  u: median %+.3f sigma %.3f  v: median %+.3f sigma %.3f  "
        "sigma / 1.2^l %.3f\n",
        l, repeat_u[l].values.size(), repeat_u[l].Median(), repeat_u[l].Mad(), repeat_v[l].Median(),
        repeat_v[l].Mad(), 0.5 * (repeat_u[l].Mad() + repeat_v[l].Mad()) / std::pow(1.2, l));
  }
  return 0;
}

}  // namespace
}  // namespace fathom

int main(int argc, char** argv) { return fathom::Main(argc, argv); }
