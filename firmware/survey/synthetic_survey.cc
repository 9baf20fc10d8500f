// A synthetic survey for tests: a rig moving past a textured wall of known points, written
// through SurveyWriter, with exact observations (COLMAP's scene/synthetic idea).
#include "firmware/survey/synthetic_survey.h"

#include <opencv2/imgproc.hpp>

#include <random>

namespace fathom {

bool WriteSyntheticSurvey(const std::string& dir, const SyntheticSurveyOptions& o,
                          SyntheticSurveyTruth* truth, std::string* error) {
  std::mt19937 rng(o.seed);
  RigCalibration rig;
  for (int i = 0; i < 2; ++i) {
    rig.cameras[i] = CameraModel::Pinhole(o.width, o.height, o.focal_px, o.focal_px,
                                          0.5 * o.width - 0.5 + i, 0.5 * o.height - 0.5);
    rig.cameras[i].pixel_pitch_um = 4.8;
    if (o.distortion) rig.cameras[i].distortion = {-0.04 + 0.01 * i, 0.01, 0.0, 0.0, 0.0};
  }
  rig.cam1_from_cam0 =
      Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-o.baseline_m, 0, 0));

  // Points on a wall z = distance (cam0 looks along +z), spread over the whole path.
  const double half_w = 0.5 * o.width / o.focal_px * o.distance_m;
  const double half_h = 0.5 * o.height / o.focal_px * o.distance_m;
  std::uniform_real_distribution<double> ux(-half_w, (o.pairs - 1) * o.step_m + half_w);
  std::uniform_real_distribution<double> uy(-half_h, half_h);
  std::uniform_real_distribution<double> uz(-0.1, 0.1);
  std::normal_distribution<double> noise(0.0, 1.0);
  truth->points.clear();
  for (int i = 0; i < o.points; ++i) {
    SparsePoint p;
    p.id = 1000 + i;
    p.position = Eigen::Vector3d(ux(rng), uy(rng), o.distance_m + uz(rng));
    p.mean_gsd_m = static_cast<float>(p.position.z() / o.focal_px);
    p.gsd_class = GsdClass::kInRange;
    truth->points.push_back(p);
  }
  truth->rig = rig;
  truth->world_from_cam0.clear();

  SurveyWriter writer;
  SurveyInfo info;
  info.rig = rig;
  info.name = "synthetic";
  if (!writer.Open(dir, info, error)) return false;
  std::vector<uint32_t> multiplicity(truth->points.size(), 0);
  int64_t t_ns = 1'000'000'000;
  for (int k = 0; k < o.pairs; ++k) {
    const Rigid3d world_from_cam0(ExpSo3(Eigen::Vector3d(0.02 * std::sin(k), 0.03 * k, 0.0)),
                                  Eigen::Vector3d(k * o.step_m, 0.01 * k, 0.0));
    const Rigid3d world_from_cam1 = world_from_cam0 * rig.cam1_from_cam0.Inverse();
    truth->world_from_cam0.push_back(world_from_cam0);
    std::vector<Observation> observations;
    cv::Mat images[2];
    for (int c = 0; c < 2; ++c) {
      images[c] = cv::Mat(o.height, o.width, CV_8UC1, cv::Scalar(60));
      const Rigid3d cam_from_world = (c == 0 ? world_from_cam0 : world_from_cam1).Inverse();
      for (size_t i = 0; i < truth->points.size(); ++i) {
        Eigen::Vector2d px;
        if (!rig.cameras[c].Project(cam_from_world * truth->points[i].position, &px) ||
            !rig.cameras[c].InImage(px, 2.0)) {
          continue;
        }
        cv::circle(images[c], cv::Point(int(px.x()), int(px.y())), 2, cv::Scalar(220), -1);
        px += o.pixel_noise * Eigen::Vector2d(noise(rng), noise(rng));
        observations.push_back({0, truth->points[i].id, static_cast<uint8_t>(c),
                                static_cast<float>(px.x()), static_cast<float>(px.y())});
        if (c == 0) ++multiplicity[i];
      }
    }
    for (int f = 0; f < o.frames_per_pair; ++f) {
      TrajectoryRow row;
      row.t_ns = t_ns + f * 50'000'000;
      row.world_from_cam0 = world_from_cam0;
      row.confidence = 0.9;
      row.median_distance_m = o.distance_m;
      row.median_gsd_m = o.distance_m / o.focal_px;
      row.exposure_us = 2000;
      row.saved = f == 0;
      writer.AddFrame(row);
    }
    ImageRow image_row;
    image_row.t_ns = t_ns;
    image_row.world_from_cam0 = world_from_cam0;
    image_row.world_from_cam1 = world_from_cam1;
    image_row.median_distance_m = o.distance_m;
    image_row.median_gsd_m = o.distance_m / o.focal_px;
    image_row.exposure_us = 2000;
    Image left, right;
    if (o.format == PixelFormat::kMono8) {
      left = Image::FromMat(images[0], PixelFormat::kMono8);
      right = Image::FromMat(images[1], PixelFormat::kMono8);
    } else {
      cv::Mat bgr[2];
      cv::cvtColor(images[0], bgr[0], cv::COLOR_GRAY2BGR);
      cv::cvtColor(images[1], bgr[1], cv::COLOR_GRAY2BGR);
      left = Image::FromMat(bgr[0], PixelFormat::kBgr8);
      right = Image::FromMat(bgr[1], PixelFormat::kBgr8);
    }
    // The writer has a few slots: wait for room rather than drop (a test wants every pair).
    while (writer.status().pairs_in_queue >= 3) std::this_thread::yield();
    if (!writer.SavePair(left, right, image_row, observations)) {
      if (error)
        *error = dir + ": the synthetic survey's pair " + std::to_string(k) + " was dropped";
      writer.Close();
      return false;
    }
    t_ns += 1'000'000'000;
  }
  for (size_t i = 0; i < truth->points.size(); ++i) truth->points[i].multiplicity = multiplicity[i];
  writer.SetMapPoints(truth->points);
  writer.Close();
  const SurveyWriterStatus status = writer.status();
  if (status.pairs_written != static_cast<uint64_t>(o.pairs)) {
    if (error)
      *error =
          dir + ": wrote " + std::to_string(status.pairs_written) + " pairs: " + status.warning;
    return false;
  }
  return true;
}

}  // namespace fathom
