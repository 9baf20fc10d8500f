// AnchoredPoses: per-entry corrections from the keyframes' current poses.
#include "slam/track/anchored_poses.h"

#include <optional>

namespace fathom {

size_t AnchoredPoses::Add(const FrameReport& report, int64_t key) {
  Entry e;
  e.key = key;
  if (report.Trusted()) {
    e.keyframe = report.reference_keyframe;
    e.cam_from_keyframe = report.cam_from_reference;
    e.world_from_cam = report.cam_from_world.Inverse();
  }
  entries_.push_back(e);
  return entries_.size() - 1;
}

std::vector<Rigid3d> AnchoredPoses::Corrections(const Map& map) const {
  const size_t n = entries_.size();
  std::vector<std::optional<Rigid3d>> own(n);
  for (size_t i = 0; i < n; ++i) {
    const Entry& e = entries_[i];
    if (e.keyframe == kNoId) continue;
    auto it = map.keyframes().find(e.keyframe);
    if (it == map.keyframes().end()) continue;
    const Rigid3d world_from_cam_now = (e.cam_from_keyframe * it->second->cam_from_world).Inverse();
    own[i] = world_from_cam_now * e.world_from_cam.Inverse();
  }
  // The nearest entry with its own correction, looking both ways (ties: the earlier one).
  std::vector<long> before(n, -1), after(n, -1);
  long last = -1;
  for (size_t i = 0; i < n; ++i) {
    if (own[i]) last = static_cast<long>(i);
    before[i] = last;
  }
  last = -1;
  for (size_t i = n; i-- > 0;) {
    if (own[i]) last = static_cast<long>(i);
    after[i] = last;
  }
  std::vector<Rigid3d> out(n);
  for (size_t i = 0; i < n; ++i) {
    const long b = before[i], a = after[i];
    long pick = b;
    if (pick < 0 || (a >= 0 && a - static_cast<long>(i) < static_cast<long>(i) - b)) pick = a;
    if (pick >= 0) out[i] = *own[static_cast<size_t>(pick)];
  }
  return out;
}

std::unordered_map<int64_t, Rigid3d> AnchoredPoses::CorrectionsByKey(const Map& map) const {
  const std::vector<Rigid3d> d = Corrections(map);
  std::unordered_map<int64_t, Rigid3d> out;
  out.reserve(d.size());
  for (size_t i = 0; i < d.size(); ++i) out[entries_[i].key] = d[i];
  return out;
}

}  // namespace fathom
