#include "slam/optimize/local_ba_synthetic.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace fathom {

SyntheticBaProblem MakeSyntheticBaProblem(const SyntheticBaOptions& options) {
  SyntheticBaProblem s;
  StereoIntrinsics& camera = s.camera;
  camera.fx = camera.fy = 450.0;
  camera.cx = 376.0;
  camera.cy = 240.0;
  camera.baseline_m = 0.12;
  camera.width = 752;
  camera.height = 480;
  std::mt19937 rng(options.seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<double> n01(0.0, 1.0);

  // Keyframes walk along +z down a 3 m × 2.4 m corridor, yawing gently; fixed ones first.
  const int num_keyframes = options.fixed_keyframes + options.free_keyframes;
  for (int k = 0; k < num_keyframes; ++k) {
    const Eigen::Vector3d centre(0.1 * std::sin(0.3 * k), 0.02 * k, options.keyframe_spacing_m * k);
    const Eigen::Quaterniond q(
        Eigen::AngleAxisd(0.05 * std::sin(0.2 * k), Eigen::Vector3d::UnitY()));
    s.truth_poses.push_back(Rigid3d(q, centre).Inverse());
    BaKeyframe kf;
    kf.fixed = k < options.fixed_keyframes;
    kf.cam_from_world = s.truth_poses.back();
    if (!kf.fixed) {
      Vector6d d;
      for (int j = 0; j < 3; ++j) d[j] = options.pose_noise_m * n01(rng);
      for (int j = 3; j < 6; ++j) d[j] = 0.2 * options.pose_noise_m * n01(rng);
      kf.cam_from_world = Rigid3d::Exp(d) * kf.cam_from_world;
    }
    s.keyframes.push_back(kf);
  }

  const double z_end = options.keyframe_spacing_m * num_keyframes + 8.0;
  std::vector<int> visible;
  while (static_cast<int>(s.truth_points.size()) < options.points) {
    Eigen::Vector3d x;
    const double along = 1.0 + (z_end - 1.0) * u01(rng);
    switch (static_cast<int>(4.0 * u01(rng))) {
      case 0:
        x = Eigen::Vector3d(-1.5, -1.2 + 2.4 * u01(rng), along);
        break;
      case 1:
        x = Eigen::Vector3d(1.5, -1.2 + 2.4 * u01(rng), along);
        break;
      case 2:
        x = Eigen::Vector3d(-1.5 + 3.0 * u01(rng), -1.2, along);
        break;
      default:
        x = Eigen::Vector3d(-1.5 + 3.0 * u01(rng), 1.2, along);
        break;
    }
    visible.clear();
    for (int k = 0; k < num_keyframes; ++k) {
      const Eigen::Vector3d p = s.truth_poses[k] * x;
      Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
      if (p.z() < 0.5 || p.z() > 15.0 || !camera.Project(p, &uvr)) continue;
      if (camera.InImage(uvr.x(), uvr.y(), 10.0)) visible.push_back(k);
    }
    if (visible.size() < 2) continue;
    const int length = std::min<int>(static_cast<int>(visible.size()),
                                     2 + static_cast<int>((options.max_track - 1) * u01(rng)));
    const int first = static_cast<int>((visible.size() - length + 1) * u01(rng));
    const int point = static_cast<int>(s.truth_points.size());
    s.truth_points.push_back(x);
    BaPoint bp;
    for (int j = 0; j < 3; ++j) bp.position_world[j] = x[j] + options.point_noise_m * n01(rng);
    s.points.push_back(bp);
    const int level = static_cast<int>(4.0 * u01(rng));
    const double sigma = options.pixel_sigma * std::pow(1.2, level);
    for (int t = first; t < first + length; ++t) {
      const int k = visible[t];
      Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
      camera.Project(s.truth_poses[k] * x, &uvr);
      BaObservation o;
      o.keyframe = k;
      o.point = point;
      o.pixel = uvr.head<2>() + sigma * Eigen::Vector2d(n01(rng), n01(rng));
      o.right_u = u01(rng) < options.stereo_fraction ? uvr.z() + sigma * n01(rng) : -1.0;
      o.information = 1.0 / (sigma * sigma);
      const bool gross = u01(rng) < options.outlier_fraction;
      if (gross) o.pixel.x() += (u01(rng) < 0.5 ? -1.0 : 1.0) * (25.0 + 20.0 * u01(rng));
      s.gross.push_back(gross);
      s.observations.push_back(o);
    }
  }
  return s;
}

}  // namespace fathom
