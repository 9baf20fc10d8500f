#include "firmware/daemon/map_mirror.h"

#include "firmware/daemon/wire.h"
#include "firmware/web/protocol.h"

#include <algorithm>

namespace fathom {

void MapMirror::Apply(const MapUpdate& update, double focal_px, const GuidanceConfig& guidance,
                      const std::function<Rigid3d(const Rigid3d&)>& world_from_cam0,
                      web::MapDiff* diff) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& [id, position] : update.point_positions) {
    const Eigen::Vector3d p_cam = latest_rect0_from_world_ * position.cast<double>();
    Point& m = points_[id];
    m.position = position;
    if (p_cam.z() > 0.0) {
      m.gsd_m = static_cast<float>(GsdM(p_cam.z(), focal_px));
      m.gsd_class = ClassifyGsd(m.gsd_m, guidance);
    }
    web::MapPointUpdate u;
    u.id = static_cast<uint32_t>(id);
    u.xyz = {position.x(), position.y(), position.z()};
    u.gsd_class = ToWire(m.gsd_class);
    u.gsd_m = m.gsd_m;
    u.speed_class = ToWire(m.speed_class);
    u.multiplicity = static_cast<uint16_t>(std::min<uint32_t>(m.multiplicity, 65535));
    diff->points.push_back(u);
  }
  for (PointId id : update.diff.removed_points) {
    points_.erase(id);
    diff->removed_points.push_back(static_cast<uint32_t>(id));
  }
  for (const auto& [id, rect0_from_world] : update.keyframe_poses) {
    web::KeyframeUpdate k;
    k.id = static_cast<uint32_t>(id);
    k.world_from_cam = world_from_cam0(rect0_from_world);
    diff->keyframes.push_back(k);
  }
  for (KeyframeId id : update.diff.removed_keyframes) {
    diff->removed_keyframes.push_back(static_cast<uint32_t>(id));
  }
}

void MapMirror::SetLatestPose(const Rigid3d& rect0_from_world) {
  std::lock_guard<std::mutex> lock(mutex_);
  latest_rect0_from_world_ = rect0_from_world;
}

Rigid3d MapMirror::LatestPose() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return latest_rect0_from_world_;
}

void MapMirror::Clear() {
  std::lock_guard<std::mutex> lock(mutex_);
  points_.clear();
}

void MapMirror::ResetMultiplicity() {
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto& [id, m] : points_) {
    m.multiplicity = 0;
    m.speed_class = SpeedClass::kUnknown;
  }
}

void MapMirror::CountSavedObservations(std::span<const uint64_t> ids, SpeedClass speed_class) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const uint64_t id : ids) {
    auto it = points_.find(static_cast<PointId>(id));
    if (it == points_.end()) continue;
    ++it->second.multiplicity;
    it->second.speed_class = speed_class;
  }
}

std::vector<SparsePoint> MapMirror::SparsePoints() const {
  std::vector<SparsePoint> sparse;
  std::lock_guard<std::mutex> lock(mutex_);
  sparse.reserve(points_.size());
  for (const auto& [id, m] : points_) {
    sparse.push_back({static_cast<uint64_t>(id), m.position.cast<double>(), m.gsd_m, m.multiplicity,
                      m.gsd_class});
  }
  return sparse;
}

}  // namespace fathom
