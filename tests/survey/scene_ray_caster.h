// RayCaster: a fast ray caster over a virtual-rig scene's flat pieces, for test ground truth.
#pragma once

#include "drivers/virtual/scene.h"

#include <Eigen/Cholesky>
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
  // Distance from `x` to the nearest point of any piece (metres).
  double Distance(const Eigen::Vector3d& x) const {
    double best = std::numeric_limits<double>::infinity();
    for (const ScenePiece& p : pieces_) best = std::min(best, PieceDistance(p, x));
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
  static double SegmentDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                const Eigen::Vector3d& x) {
    const Eigen::Vector3d d = b - a;
    const double t = std::clamp((x - a).dot(d) / std::max(d.squaredNorm(), 1e-18), 0.0, 1.0);
    return (a + t * d - x).norm();
  }
  static double PieceDistance(const ScenePiece& p, const Eigen::Vector3d& x) {
    // x − origin = a·u + b·v + h·n: inside the piece the distance is |h|, else an edge's.
    const Eigen::Vector3d n = p.edge_u.cross(p.edge_v).normalized();
    Eigen::Matrix<double, 3, 2> uv;
    uv << p.edge_u, p.edge_v;
    const Eigen::Vector3d rel = x - p.origin;
    const Eigen::Vector2d ab = (uv.transpose() * uv).ldlt().solve(uv.transpose() * rel);
    const bool triangle = p.shape == ScenePiece::Shape::kTriangle;
    if (ab.x() >= 0.0 && ab.y() >= 0.0 &&
        (triangle ? ab.x() + ab.y() <= 1.0 : ab.x() <= 1.0 && ab.y() <= 1.0)) {
      return std::abs(rel.dot(n));
    }
    const Eigen::Vector3d o = p.origin, u = o + p.edge_u, v = o + p.edge_v;
    double d = std::min(SegmentDistance(o, u, x), SegmentDistance(o, v, x));
    if (triangle) return std::min(d, SegmentDistance(u, v, x));
    const Eigen::Vector3d w = o + p.edge_u + p.edge_v;
    return std::min({d, SegmentDistance(u, w, x), SegmentDistance(v, w, x)});
  }

  std::vector<ScenePiece> pieces_;
};

}  // namespace fathom
