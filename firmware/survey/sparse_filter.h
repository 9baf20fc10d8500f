// SparseFilter: which map points go into the sparse cloud a surveyor takes home (sparse.ply):
// those the saved pairs observe from enough viewpoints, with enough parallax and a bounded
// reprojection error, re-intersected in the saved poses. The full map goes to sparse_map.ply.
// Called from the survey writer's thread (and by tools on a survey read back).
#pragma once

#include "firmware/survey/survey_format.h"
#include "slam/camera/rig.h"

#include <array>
#include <cstdint>
#include <span>
#include <unordered_map>
#include <vector>

namespace fathom {

// fathom.yaml survey.sparse.* (docs/formats.md). The defaults were measured on the rendered
// facade, seabed and tunnel (tests/survey/README.md, "Sparse cloud").
struct SparseFilterOptions {
  bool enabled = true;            // false: sparse.ply is the whole map, as sparse_map.ply
  int min_pairs = 3;              // saved pairs observing the point
  double min_parallax_deg = 3.0;  // largest angle between two of its observing rays
  double max_error_px = 0.5;      // every kept observation's reprojection error, raw pixels
};

struct SparseFilterStats {
  int map_points = 0;
  int kept = 0;
  int unobserved = 0;    // in no saved pair
  int few_pairs = 0;     // in fewer than min_pairs saved pairs (after the error filter)
  int low_parallax = 0;  // rays closer than min_parallax_deg
  int failed = 0;        // could not be re-intersected (behind a camera, diverged)
};

// The saved pairs' poses and observations, accumulated as pairs are written; Filter picks and
// re-intersects the points for sparse.ply.
class SparseTracks {
 public:
  void Clear();
  void AddPair(const ImageRow& row, std::span<const Observation> observations);
  // The points of `map` (the whole map, ids and positions) that pass `options`, each moved to
  // its least-squares intersection in the saved poses (observations further than
  // max_error_px from it dropped, then refined again); the other fields are kept.
  std::vector<SparsePoint> Filter(const RigCalibration& rig, const std::vector<SparsePoint>& map,
                                  const SparseFilterOptions& options,
                                  SparseFilterStats* stats) const;
  size_t pairs() const { return poses_.size(); }

 private:
  struct Ray {
    uint32_t pair = 0;  // index into poses_
    uint8_t camera = 0;
    float u = 0.0f, v = 0.0f;
  };
  std::vector<std::array<Rigid3d, 2>> poses_;  // cam_from_world of left and right
  std::unordered_map<uint64_t, std::vector<Ray>> rays_;
};

// The same from a survey read back (images.csv, observations.csv, `survey.points` as the map).
std::vector<SparsePoint> FilterSurveyPoints(const Survey& survey,
                                            const std::vector<SparsePoint>& map,
                                            const SparseFilterOptions& options,
                                            SparseFilterStats* stats);

}  // namespace fathom
