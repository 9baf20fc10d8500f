// AnchoredPoses: frame poses kept relative to their reference keyframe, so that a trajectory
// or a survey written after the map moved (local BA, a loop correction) carries the map's
// final estimate instead of the poses as they were tracked. Owned by one thread (the one that
// adds); Corrections reads the map under its lock, held by the caller.
#pragma once

#include "slam/base/rigid3.h"
#include "slam/map/map.h"
#include "slam/track/publisher.h"

#include <cstdint>
#include <unordered_map>
#include <vector>

namespace fathom {

class AnchoredPoses {
 public:
  // A trusted frame's anchor (report.reference_keyframe, report.cam_from_reference) and its
  // tracked pose. Returns the entry's index; untrusted or unanchored frames are kept too (their
  // correction is that of the nearest anchored entry in time) so indices follow the caller's.
  // `key` names the entry for CorrectionsByKey (the survey's t_ns of the frame).
  size_t Add(const FrameReport& report, int64_t key = 0);
  size_t size() const { return entries_.size(); }
  void Clear() { entries_.clear(); }

  // Per entry, the world-side correction D with world_from_cam_now = D · world_from_cam_tracked,
  // for any camera rigidly attached to the tracked one (cam0 unrectified, the right camera).
  // An entry whose keyframe is still in the map gets D from that keyframe's pose now; one whose
  // keyframe was culled (or that had none) gets the D of the nearest entry in time that has
  // one; identity when none has. The caller holds map.mutex().
  std::vector<Rigid3d> Corrections(const Map& map) const;
  // The same by key (a later entry with the same key wins).
  std::unordered_map<int64_t, Rigid3d> CorrectionsByKey(const Map& map) const;

 private:
  struct Entry {
    int64_t key = 0;
    KeyframeId keyframe = kNoId;
    Rigid3d cam_from_keyframe;
    Rigid3d world_from_cam;  // as tracked
  };
  std::vector<Entry> entries_;
};

}  // namespace fathom
