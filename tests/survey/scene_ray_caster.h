// RayCaster: a fast ray caster over a virtual-rig scene's flat pieces, for test ground truth.
#pragma once

#include "drivers/virtual/scene.h"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace fathom {

// A fast ray caster over the scene's flat pieces (Möller–Trumbore on each parallelogram or
// triangle), for the many rays this test casts.
class RayCaster {
 public:
  explicit RayCaster(const Scene& scene) : pieces_(scene.pieces) {}
  // Distance to the first hit along unit `dir` from `origin`; infinity when nothing is hit.
  double Cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
              int* piece = nullptr) const {
    double best = std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < pieces_.size(); ++i) {
      const ScenePiece& p = pieces_[i];
      const Eigen::Vector3d pvec = dir.cross(p.edge_v);
      const double det = p.edge_u.dot(pvec);
      if (std::abs(det) < 1e-12) continue;
      const double inv = 1.0 / det;
      const Eigen::Vector3d tvec = origin - p.origin;
      const double a = tvec.dot(pvec) * inv;
      if (a < 0.0 || a > 1.0) continue;
      const Eigen::Vector3d qvec = tvec.cross(p.edge_u);
      const double b = dir.dot(qvec) * inv;
      if (b < 0.0 || b > 1.0) continue;
      if (p.shape == ScenePiece::Shape::kTriangle && a + b > 1.0) continue;
      const double t = p.edge_v.dot(qvec) * inv;
      if (t > 1e-3 && t < best) {
        best = t;
        if (piece) *piece = static_cast<int>(i);
      }
    }
    return best;
  }
  // Random surface points, area-weighted.
  std::vector<Eigen::Vector3d> Sample(int n, uint32_t seed) const {
    std::vector<double> cumulative;
    double total = 0.0;
    for (const ScenePiece& p : pieces_) {
      double area = p.edge_u.cross(p.edge_v).norm();
      if (p.shape == ScenePiece::Shape::kTriangle) area *= 0.5;
      total += area;
      cumulative.push_back(total);
    }
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<Eigen::Vector3d> points;
    while (static_cast<int>(points.size()) < n) {
      const double r = u(rng) * total;
      const size_t i =
          std::lower_bound(cumulative.begin(), cumulative.end(), r) - cumulative.begin();
      const ScenePiece& p = pieces_[std::min(i, pieces_.size() - 1)];
      double a = u(rng), b = u(rng);
      if (p.shape == ScenePiece::Shape::kTriangle && a + b > 1.0) a = 1.0 - a, b = 1.0 - b;
      points.push_back(p.origin + a * p.edge_u + b * p.edge_v);
    }
    return points;
  }

 private:
  std::vector<ScenePiece> pieces_;
};

}  // namespace fathom
