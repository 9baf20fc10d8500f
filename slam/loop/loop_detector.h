// LoopDetector: place-recognition candidates for a new keyframe, filtered by covisibility, score
// and consistency over consecutive keyframes. Used by the loop-closing thread only.
#pragma once

#include "slam/map/map.h"
#include "slam/place/place_index.h"

#include <cstdint>
#include <vector>

namespace fathom {

struct LoopDetectorOptions {
  int index_candidates = 12;  // asked of the place index per keyframe
  // Keyframes made within this time of the query are its neighbours in time, never loops; nor
  // are keyframes that already share points with the query.
  double min_interval_s = 3.0;
  // The query's covisible neighbours (made within min_interval_s) whose lowest place score is
  // the bar a candidate must reach (ORB-SLAM's rule: a loop looks at least as alike as the
  // keyframes the query shares points with).
  int score_neighbours = 10;
  // A candidate's group (itself and its covisible neighbours) must have been a candidate's
  // group for this many consecutive query keyframes (1: the first sighting is enough).
  int min_consecutive = 2;
  int group_neighbours = 10;
};

struct LoopDetectorStats {
  int64_t keyframes_queried = 0;
  int64_t index_candidates = 0;  // returned by the index
  int64_t after_score = 0;       // passing the time and score filters
  int64_t detected = 0;          // passing the consistency filter too
};

class LoopDetector {
 public:
  explicit LoopDetector(const LoopDetectorOptions& options = {}) : options_(options) {}

  // The candidates for `query` (best first), whose indexed descriptors are `descriptors`.
  // The caller holds map.mutex(); `index` is queried under it (it has its own lock and never
  // calls back into the map). The query keyframe must not be in the index yet.
  std::vector<KeyframeId> Detect(Map& map, const Keyframe& query,
                                 const std::vector<OrbDescriptor>& descriptors,
                                 const PlaceIndex& index);
  // Forgets the consistency groups (after a map change that renames every keyframe).
  void Reset() { groups_.clear(); }
  const LoopDetectorStats& stats() const { return stats_; }

 private:
  struct Group {
    std::vector<KeyframeId> members;  // sorted
    int consecutive = 0;
  };
  float MinNeighbourScore(Map& map, const Keyframe& query,
                          const std::vector<OrbDescriptor>& descriptors, const PlaceIndex& index);

  LoopDetectorOptions options_;
  std::vector<Group> groups_;  // of the previous query keyframe
  std::vector<Keyframe*> scratch_;
  LoopDetectorStats stats_;
};

// The descriptors a keyframe is indexed by: those of its features that observe a map point.
// The caller holds map.mutex().
void IndexedDescriptors(const Map& map, const Keyframe& keyframe, std::vector<OrbDescriptor>* out);

}  // namespace fathom
