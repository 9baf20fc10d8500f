#include "firmware/survey/sparse_filter.h"

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>
#include <set>

namespace fathom {
namespace {

struct Measured {
  const Rigid3d* cam_from_world;
  const CameraModel* camera;
  Eigen::Vector2d pixel;
  uint32_t pair;
};

bool Residual(const Measured& m, const Eigen::Vector3d& x, Eigen::Vector2d* r,
              Eigen::Matrix<double, 2, 3>* jacobian) {
  Eigen::Vector2d px;
  Eigen::Matrix<double, 2, 3> d_px_d_cam;
  const Eigen::Vector3d p_cam = *m.cam_from_world * x;
  if (p_cam.z() <= 1e-6 || !m.camera->Project(p_cam, &px, &d_px_d_cam)) return false;
  *r = px - m.pixel;
  if (jacobian) *jacobian = d_px_d_cam * m.cam_from_world->RotationMatrix();
  return true;
}

// Gauss–Newton on the reprojection error from `x`; false when a ray cannot image the point.
bool Refine(const std::vector<Measured>& track, Eigen::Vector3d* x) {
  for (int iteration = 0; iteration < 10; ++iteration) {
    Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (const Measured& m : track) {
      Eigen::Vector2d r;
      Eigen::Matrix<double, 2, 3> j;
      if (!Residual(m, *x, &r, &j)) return false;
      h += j.transpose() * j;
      g += j.transpose() * r;
    }
    const Eigen::Vector3d step = h.ldlt().solve(-g);
    if (!step.allFinite()) return false;
    *x += step;
    if (step.norm() < 1e-9 * (1.0 + x->norm())) break;
  }
  return true;
}

// The largest angle between two observing rays, degrees.
double ParallaxDeg(const std::vector<Measured>& track, const Eigen::Vector3d& x) {
  std::vector<Eigen::Vector3d> rays;
  rays.reserve(track.size());
  for (const Measured& m : track) {
    const Eigen::Vector3d centre = m.cam_from_world->Inverse().translation();
    rays.push_back((x - centre).normalized());
  }
  double min_cos = 1.0;
  for (size_t i = 0; i < rays.size(); ++i) {
    for (size_t j = i + 1; j < rays.size(); ++j) min_cos = std::min(min_cos, rays[i].dot(rays[j]));
  }
  return std::acos(std::clamp(min_cos, -1.0, 1.0)) * 180.0 / M_PI;
}

int CountPairs(const std::vector<Measured>& track) {
  std::set<uint32_t> pairs;
  for (const Measured& m : track) pairs.insert(m.pair);
  return static_cast<int>(pairs.size());
}

// One point through the filter; true when it is kept (`x` then its re-intersection).
bool FilterPoint(std::vector<Measured> track, const SparseFilterOptions& options,
                 Eigen::Vector3d* x, SparseFilterStats* stats) {
  for (int round = 0; round < 3; ++round) {
    if (CountPairs(track) < options.min_pairs || track.size() < 2) {
      ++stats->few_pairs;
      return false;
    }
    if (!Refine(track, x)) {
      ++stats->failed;
      return false;
    }
    const size_t before = track.size();
    std::erase_if(track, [&](const Measured& m) {
      Eigen::Vector2d r;
      return !Residual(m, *x, &r, nullptr) || r.norm() > options.max_error_px;
    });
    if (track.size() == before) break;
    if (round == 2) {  // still dropping: not a consistent point
      ++stats->failed;
      return false;
    }
  }
  if (CountPairs(track) < options.min_pairs || track.size() < 2) {
    ++stats->few_pairs;
    return false;
  }
  if (ParallaxDeg(track, *x) < options.min_parallax_deg) {
    ++stats->low_parallax;
    return false;
  }
  return true;
}

}  // namespace

void SparseTracks::Clear() {
  poses_.clear();
  rays_.clear();
}

void SparseTracks::AddPair(const ImageRow& row, std::span<const Observation> observations) {
  const auto pair = static_cast<uint32_t>(poses_.size());
  poses_.push_back({row.world_from_cam0.Inverse(), row.world_from_cam1.Inverse()});
  for (const Observation& o : observations) {
    if (o.camera > 1) continue;  // the pair's own (the writer stamps them with row.t_ns)
    rays_[o.point_id].push_back({pair, o.camera, o.u, o.v});
  }
}

std::vector<SparsePoint> SparseTracks::Filter(const RigCalibration& rig,
                                              const std::vector<SparsePoint>& map,
                                              const SparseFilterOptions& options,
                                              SparseFilterStats* stats) const {
  SparseFilterStats local;
  if (!stats) stats = &local;
  *stats = {};
  stats->map_points = static_cast<int>(map.size());
  std::vector<SparsePoint> kept;
  if (!options.enabled) {
    stats->kept = stats->map_points;
    return map;
  }
  std::vector<Measured> track;
  for (const SparsePoint& p : map) {
    const auto it = rays_.find(p.id);
    if (it == rays_.end()) {
      ++stats->unobserved;
      continue;
    }
    track.clear();
    for (const Ray& ray : it->second) {
      track.push_back({&poses_[ray.pair][ray.camera], &rig.cameras[ray.camera],
                       Eigen::Vector2d(ray.u, ray.v), ray.pair});
    }
    Eigen::Vector3d x = p.position;
    if (!FilterPoint(track, options, &x, stats)) continue;
    SparsePoint out = p;
    out.position = x;
    kept.push_back(out);
  }
  stats->kept = static_cast<int>(kept.size());
  return kept;
}

std::vector<SparsePoint> FilterSurveyPoints(const Survey& survey,
                                            const std::vector<SparsePoint>& map,
                                            const SparseFilterOptions& options,
                                            SparseFilterStats* stats) {
  SparseTracks tracks;
  std::unordered_map<int64_t, std::vector<Observation>> by_pair;
  for (const Observation& o : survey.observations) by_pair[o.t_ns].push_back(o);
  for (const ImageRow& row : survey.images) tracks.AddPair(row, by_pair[row.t_ns]);
  return tracks.Filter(survey.rig, map, options, stats);
}

}  // namespace fathom
