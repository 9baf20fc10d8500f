// MapMirror: the map as the viewers and sparse.ply see it, kept from the SLAM's map updates.
// The mapping thread applies updates; the tracking thread sets the pose the GSD classes are
// taken from and reads the points for sparse.ply. Every method is thread-safe.
#pragma once

#include "firmware/guidance/guidance.h"
#include "firmware/survey/survey_format.h"
#include "slam/base/rigid3.h"
#include "slam/track/publisher.h"

#include <Eigen/Core>

#include <cstdint>
#include <functional>
#include <mutex>
#include <span>
#include <unordered_map>
#include <vector>

namespace fathom {

namespace web {
struct MapDiff;
}

class MapMirror {
 public:
  struct Point {
    Eigen::Vector3f position;
    float gsd_m = 0.0f;
    uint32_t multiplicity = 0;  // saved pairs observing it
    GsdClass gsd_class = GsdClass::kUnknown;
    SpeedClass speed_class = SpeedClass::kUnknown;  // at the last saved pair observing it
  };

  // Mapping thread (or the tracking thread after a map load): merges `update`, classing each
  // point by its GSD from the latest trusted pose, and fills `diff` for the viewers.
  // `world_from_cam0` turns a keyframe's rect0_from_world into the pose the viewers draw.
  void Apply(const MapUpdate& update, double focal_px, const GuidanceConfig& guidance,
             const std::function<Rigid3d(const Rigid3d&)>& world_from_cam0, web::MapDiff* diff);
  // Tracking thread.
  void SetLatestPose(const Rigid3d& rect0_from_world);
  Rigid3d LatestPose() const;
  void Clear();
  void ResetMultiplicity();
  // A saved pair observes `ids`, taken at `speed_class`: their multiplicity and speed class.
  void CountSavedObservations(std::span<const uint64_t> ids, SpeedClass speed_class);
  std::vector<SparsePoint> SparsePoints() const;

 private:
  mutable std::mutex mutex_;
  std::unordered_map<PointId, Point> points_;
  Rigid3d latest_rect0_from_world_;
};

}  // namespace fathom
