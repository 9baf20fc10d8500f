// StereoSlam: the estimator as one object: map, tracker, and the local mapping thread it owns.
#pragma once

#include "slam/loop/loop_closer.h"
#include "slam/map/map.h"
#include "slam/map/map_io.h"
#include "slam/place/hashed_place_index.h"
#include "slam/track/local_mapper.h"
#include "slam/track/publisher.h"
#include "slam/track/tracker.h"

#include <memory>

namespace fathom {

struct StereoSlamOptions {
  MapOptions map;
  TrackerOptions tracker;
  LocalMapperOptions mapper;
  // false: local mapping runs on the caller's thread right after each keyframe (deterministic,
  // for tests); true: on the thread this object owns.
  bool threaded_mapping = true;
  // Threaded only. ≥ 0: after each frame the tracker waits while local mapping holds more than
  // this many keyframes (queued + in progress), and local BA is never skipped for a busy queue
  // (a replay, which never drops frames: its accuracy then barely depends on the machine's
  // load; the loop closer's queue is held to half its capacity the same way, so no keyframe is
  // only indexed). −1: never wait, and BA gives way to a waiting keyframe (the device, live).
  int max_mapping_lag_keyframes = -1;
  // The global map: a place index of every keyframe, and a loop-closing thread (or, when
  // mapping is not threaded, loop closing right after local mapping on the caller's thread).
  // Off by default until revisits stop growing the map with it on (docs/slam-issue15.md). With
  // it on, the tracker's nearby-keyframe search re-attaches a revisit only after
  // `revisit_defer_s` (or at once after a correction), so the loop closer sees the revisit as
  // a loop first (TrackerOptions::revisit_defer_s; a value set there wins).
  bool loop_closing = false;
  double revisit_defer_s = 10.0;
  LoopCloserOptions loop;
  HashedPlaceIndexOptions place;
};

// Feed it rectified stereo features, one pair at a time, from one thread. It does no I/O.
// The local mapping thread starts in the constructor (when threaded) and is joined by Finish
// or the destructor.
class StereoSlam {
 public:
  // `camera`: the rectified left camera and baseline; `cx_offset_px`: cx_left − cx_right of
  // the rectified pair (StereoGeometry::cx_offset_px). `publisher` may be null.
  StereoSlam(const StereoIntrinsics& camera, double cx_offset_px,
             const StereoSlamOptions& options = {}, SlamPublisher* publisher = nullptr);
  ~StereoSlam();
  StereoSlam(const StereoSlam&) = delete;
  StereoSlam& operator=(const StereoSlam&) = delete;

  // The first keyframe's pose (cam_from_world of the left rectified camera).
  void SetInitialPose(const Rigid3d& cam_from_world) { tracker_.SetInitialPose(cam_from_world); }

  FrameReport Process(const StereoFeatures& features, int64_t t_ns);
  // Map files (slam/map/map_io.h), from the tracking thread between two Process calls.
  // SaveSnapshot copies the map under its lock (no I/O). LoadMap waits for local mapping to go
  // idle, replaces the map by `snapshot` and makes the tracker relocalise against it from the
  // next frame, first near `hint` (cam_from_world in the loaded map's world).
  void SaveSnapshot(const MapFileCamera& camera, MapSnapshot* out);
  void LoadMap(const MapSnapshot& snapshot, const Rigid3d& hint);
  // From the tracking thread between two Process calls: waits for local mapping to go idle,
  // empties the map (its keyframes and points freed) and makes the tracker start a new map
  // from the next frame with enough stereo matches (fathomd, lost for long with no survey).
  void Reset();
  // Lets local mapping and loop closing finish what is queued, then stops their threads; then
  // the water-column points still in view leave the map (TrackerOptions::near_point_ratio).
  void Finish();
  // Blocks until local mapping and loop closing have nothing queued (replays, tests).
  void WaitIdle();

  Map& map() { return map_; }
  // Null when loop closing is off.
  const LoopCloser* loop_closer() const { return loop_closer_.get(); }
  const PlaceIndex& place_index() const { return *place_index_; }
  const Tracker& tracker() const { return tracker_; }
  Tracker& tracker() { return tracker_; }
  LocalMapper& mapper() { return mapper_; }

 private:
  // Feeds the loop closer and the place index from local mapping (mapping thread).
  class MapperFeed : public MapperListener {
   public:
    explicit MapperFeed(StereoSlam* slam) : slam_(slam) {}
    void OnKeyframeProcessed(KeyframeId id) override;
    void OnKeyframeErased(KeyframeId id) override;

   private:
    StereoSlam* slam_;
  };
  LoopCloserHooks MakeLoopHooks();

  StereoSlamOptions options_;
  NullPublisher null_publisher_;
  Map map_;
  std::unique_ptr<PlaceIndex> place_index_;
  LocalMapper mapper_;
  Tracker tracker_;
  MapperFeed feed_{this};
  std::unique_ptr<LoopCloser> loop_closer_;
};

}  // namespace fathom
