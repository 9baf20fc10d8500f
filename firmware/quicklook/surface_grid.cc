#include "firmware/quicklook/surface_grid.h"

#include "firmware/quicklook/dense_stereo.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <limits>

namespace fathom {

Eigen::Vector3d SurfacePlane::ToPlane(const Eigen::Vector3d& world) const {
  const Eigen::Vector3d d = world - origin;
  return {u.dot(d), v.dot(d), normal.dot(d)};
}

Eigen::Vector3d SurfacePlane::ToWorld(const Eigen::Vector3d& p) const {
  return origin + p.x() * u + p.y() * v + p.z() * normal;
}

namespace {

// Mean and covariance of points (optionally projected off `drop` first).
void Moments(const std::vector<Eigen::Vector3d>& points, Eigen::Vector3d* mean,
             Eigen::Matrix3d* cov) {
  *mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) *mean += p;
  *mean /= static_cast<double>(points.size());
  *cov = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& p : points) *cov += (p - *mean) * (p - *mean).transpose();
  *cov /= static_cast<double>(points.size());
}

}  // namespace

bool FitSurfacePlane(const std::vector<Eigen::Vector3d>& points,
                     const std::vector<Eigen::Vector3d>& camera_centres, SurfacePlane* plane,
                     std::string* error) {
  if (points.size() < 10) {
    *error = "the survey has " + std::to_string(points.size()) +
             " sparse points; at least 10 are needed to fit the surface's plane";
    return false;
  }
  Eigen::Vector3d mean;
  Eigen::Matrix3d cov;
  Moments(points, &mean, &cov);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);  // eigenvalues ascending
  if (eig.eigenvalues()(1) < 1e-8) {
    *error = "the survey's sparse points lie on a line; no surface plane can be fitted";
    return false;
  }
  plane->origin = mean;
  plane->normal = eig.eigenvectors().col(0);
  Eigen::Vector3d cameras = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& c : camera_centres) cameras += c;
  if (!camera_centres.empty()) cameras /= static_cast<double>(camera_centres.size());
  if (plane->normal.dot(cameras - mean) < 0.0) plane->normal = -plane->normal;
  plane->u = eig.eigenvectors().col(2);
  plane->v = plane->normal.cross(plane->u);
  return true;
}

bool FitFloorPlane(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& up,
                   double quantile, SurfacePlane* plane, std::string* error) {
  if (points.size() < 10) {
    *error = "the survey has " + std::to_string(points.size()) +
             " sparse points; at least 10 are needed to find the floor";
    return false;
  }
  const Eigen::Vector3d n = up.normalized();
  std::vector<double> heights;
  heights.reserve(points.size());
  for (const Eigen::Vector3d& p : points) heights.push_back(n.dot(p));
  const size_t k = std::min(heights.size() - 1, static_cast<size_t>(quantile * heights.size()));
  std::nth_element(heights.begin(), heights.begin() + k, heights.end());
  Eigen::Vector3d mean;
  Eigen::Matrix3d cov;
  Moments(points, &mean, &cov);
  const Eigen::Matrix3d flat = (Eigen::Matrix3d::Identity() - n * n.transpose()) * cov *
                               (Eigen::Matrix3d::Identity() - n * n.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(flat);
  plane->normal = n;
  plane->u = eig.eigenvectors().col(2);
  plane->v = n.cross(plane->u);
  plane->origin = mean + (heights[k] - n.dot(mean)) * n;
  return true;
}

bool SurfaceGrid::Init(const SurfacePlane& plane, double u0, double u1, double v0, double v1,
                       double cell_m, double layer_m, size_t max_cells, std::string* error) {
  plane_ = plane;
  cell_m_ = cell_m;
  layer_m_ = layer_m;
  u_min_ = std::floor(u0 / cell_m) * cell_m;
  v_max_ = std::ceil(v1 / cell_m) * cell_m;
  width_ = static_cast<int>(std::ceil((u1 - u_min_) / cell_m));
  height_ = static_cast<int>(std::ceil((v_max_ - v0) / cell_m));
  const double cells = static_cast<double>(width_) * height_;
  if (!(cell_m > 0.0) || width_ <= 0 || height_ <= 0) {
    *error = "the surface grid is empty (cell " + std::to_string(cell_m) + " m)";
    return false;
  }
  if (cells > static_cast<double>(max_cells)) {
    *error = "the surface grid would have " + std::to_string(width_) + " x " +
             std::to_string(height_) + " cells, more than " + std::to_string(max_cells) +
             "; choose a larger cell (--cell-mm)";
    return false;
  }
  const size_t n = static_cast<size_t>(cells);
  height_sum_.assign(n, 0.0f);
  pairs_.assign(n, 0);
  colour_sum_.assign(n, {0.0f, 0.0f, 0.0f});
  pair_top_.assign(n, -std::numeric_limits<float>::infinity());
  pair_sum_.assign(n, 0.0f);
  pair_count_.assign(n, 0);
  pair_colour_.assign(n, {0.0f, 0.0f, 0.0f});
  touched_.clear();
  return true;
}

int SurfaceGrid::AddPair(const Rigid3d& world_from_cam0, const std::vector<DensePoint>& points,
                         bool grey, double min_height_m, double max_height_m) {
  all_grey_ = all_grey_ && grey;
  // Plane from cam0, as one affine map in float.
  const Eigen::Matrix3d axes =
      (Eigen::Matrix3d() << plane_.u.transpose(), plane_.v.transpose(), plane_.normal.transpose())
          .finished();
  const Eigen::Matrix3f r = (axes * world_from_cam0.RotationMatrix()).cast<float>();
  const Eigen::Vector3f t = (axes * (world_from_cam0.translation() - plane_.origin)).cast<float>();
  const float inv_cell = static_cast<float>(1.0 / cell_m_);
  const float u_min = static_cast<float>(u_min_), v_max = static_cast<float>(v_max_);
  std::vector<uint32_t> cell_of(points.size(), UINT32_MAX);
  std::vector<float> height_of(points.size());
  touched_.clear();
  // First pass: each cell's top (the surface this pair sees nearest along the normal).
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3f p = r * points[i].cam0 + t;
    if (p.z() < min_height_m || p.z() > max_height_m) continue;
    const int col = static_cast<int>(std::floor((p.x() - u_min) * inv_cell));
    const int row = static_cast<int>(std::floor((v_max - p.y()) * inv_cell));
    if (col < 0 || row < 0 || col >= width_ || row >= height_) continue;
    const uint32_t c = static_cast<uint32_t>(row) * width_ + col;
    cell_of[i] = c;
    height_of[i] = p.z();
    if (pair_count_[c] == 0) {
      touched_.push_back(c);
      pair_count_[c] = 1;  // marks the cell touched; recounted below
    }
    pair_top_[c] = std::max(pair_top_[c], p.z());
  }
  for (const uint32_t c : touched_) pair_count_[c] = 0;
  // Second pass: the layer within layer_m of the top.
  const float layer = static_cast<float>(layer_m_);
  for (size_t i = 0; i < points.size(); ++i) {
    const uint32_t c = cell_of[i];
    if (c == UINT32_MAX || height_of[i] < pair_top_[c] - layer) continue;
    pair_sum_[c] += height_of[i];
    ++pair_count_[c];
    for (int k = 0; k < 3; ++k) pair_colour_[c][k] += points[i].bgr[k];
  }
  for (const uint32_t c : touched_) {
    const float n = pair_count_[c];
    height_sum_[c] += pair_sum_[c] / n;
    for (int k = 0; k < 3; ++k) colour_sum_[c][k] += pair_colour_[c][k] / n;
    if (pairs_[c] < UINT16_MAX) ++pairs_[c];
    pair_top_[c] = -std::numeric_limits<float>::infinity();
    pair_sum_[c] = 0.0f;
    pair_count_[c] = 0;
    pair_colour_[c] = {0.0f, 0.0f, 0.0f};
  }
  return static_cast<int>(touched_.size());
}

SurfaceRasters SurfaceGrid::Finish() const {
  SurfaceRasters out;
  out.width = width_;
  out.height = height_;
  out.cell_m = cell_m_;
  out.u_min = u_min_;
  out.v_max = v_max_;
  out.channels = all_grey_ ? 1 : 3;
  const size_t n = height_sum_.size();
  out.height_m.assign(n, std::numeric_limits<float>::quiet_NaN());
  out.bgr.assign(3 * n, 0);
  out.pairs = pairs_;
  for (size_t c = 0; c < n; ++c) {
    if (pairs_[c] == 0) continue;
    out.height_m[c] = height_sum_[c] / pairs_[c];
    for (int k = 0; k < 3; ++k) {
      // 0 is the orthophoto's nodata: a seen cell is at least 1.
      out.bgr[3 * c + k] =
          static_cast<uint8_t>(std::clamp(std::lround(colour_sum_[c][k] / pairs_[c]), 1L, 255L));
    }
  }
  return out;
}

}  // namespace fathom
