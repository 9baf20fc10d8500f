// The quick-look's grid: the best-fit plane of the surveyed surface, and the fusion of dense
// points from many posed pairs into a height map (height along the plane's normal) and an
// orthophoto on the same cells. Not thread-safe: one thread adds the points of each pair.
#pragma once

#include "slam/base/rigid3.h"

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace fathom {

struct DensePoint;

// A plane frame in the survey's world: `origin`, in-plane unit axes `u`, `v` and the unit
// `normal` (u × v), which points toward the side the cameras saw the surface from. A world point
// x has grid coordinates (u·(x−o), v·(x−o)) and height normal·(x−o).
struct SurfacePlane {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d u = Eigen::Vector3d::UnitX();
  Eigen::Vector3d v = Eigen::Vector3d::UnitY();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();

  Eigen::Vector3d ToPlane(const Eigen::Vector3d& world) const;  // (u, v, height)
  Eigen::Vector3d ToWorld(const Eigen::Vector3d& plane) const;
};

// The least-squares plane of `points` (principal axes: u the longest extent, normal the
// smallest), its normal turned toward the mean of `camera_centres`. False with a sentence when
// fewer than 10 points are given or they lie on a line.
bool FitSurfacePlane(const std::vector<Eigen::Vector3d>& points,
                     const std::vector<Eigen::Vector3d>& camera_centres, SurfacePlane* plane,
                     std::string* error);

// The floor of a corridor or tunnel: a horizontal plane (normal = `up`) through the
// `quantile`-th lowest of `points` along `up`; u is the principal horizontal axis of the points.
bool FitFloorPlane(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& up,
                   double quantile, SurfacePlane* plane, std::string* error);

// The rasters of a finished grid, row 0 at the largest v (north up, as GeoTIFF stores it).
struct SurfaceRasters {
  int width = 0, height = 0;
  double cell_m = 0.0;
  double u_min = 0.0, v_max = 0.0;  // the top-left corner of cell (0, 0), plane coordinates
  std::vector<float> height_m;      // NaN where no pair saw the cell
  std::vector<uint8_t> bgr;         // 3 per cell, 0 0 0 where no pair saw it
  std::vector<uint16_t> pairs;      // pairs that contributed to each cell
  int channels = 3;                 // 1 when every pair was grey (then B = G = R)
};

// Accumulates the points of posed pairs into cells of `cell_m` over [u0, u1] × [v0, v1].
// Each pair contributes one height per cell it sees: the mean of its points in the cell that lie
// within `layer_m` of its highest (so a pair's wall behind a pillar's edge does not mix in);
// the cell's height and colour are the means over its pairs (about 20 bytes a cell).
class SurfaceGrid {
 public:
  // False with a sentence when the grid would be empty or larger than `max_cells`.
  bool Init(const SurfacePlane& plane, double u0, double u1, double v0, double v1, double cell_m,
            double layer_m, size_t max_cells, std::string* error);

  // Adds one pair's points (cam0 frame) seen from `world_from_cam0`; points whose height lies
  // outside [min_height_m, max_height_m] are ignored. Returns the number of cells it touched.
  int AddPair(const Rigid3d& world_from_cam0, const std::vector<DensePoint>& points, bool grey,
              double min_height_m = -1e9, double max_height_m = 1e9);

  SurfaceRasters Finish() const;
  const SurfacePlane& plane() const { return plane_; }
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  SurfacePlane plane_;
  int width_ = 0, height_ = 0;
  double cell_m_ = 0.0, layer_m_ = 0.0, u_min_ = 0.0, v_max_ = 0.0;
  bool all_grey_ = true;
  // Per cell, the sums over the pairs that saw it.
  std::vector<float> height_sum_;
  std::vector<uint16_t> pairs_;
  std::vector<std::array<float, 3>> colour_sum_;
  // Scratch of one pair: per cell its top height, then its layer's sums.
  std::vector<float> pair_top_;
  std::vector<float> pair_sum_;
  std::vector<uint16_t> pair_count_;
  std::vector<std::array<float, 3>> pair_colour_;
  std::vector<uint32_t> touched_;
};

}  // namespace fathom
