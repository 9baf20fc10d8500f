// LocalMapper: the local mapping thread (fusion, triangulation, local BA, culling).
#pragma once

#include "slam/map/map.h"
#include "slam/optimize/local_ba.h"
#include "slam/optimize/stereo_projection.h"
#include "slam/track/publisher.h"

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <thread>
#include <vector>

namespace fathom {

struct LocalMapperOptions {
  size_t queue_capacity = 8;   // keyframes waiting; the tracker holds back when full
  int fusion_neighbours = 10;  // covisible keyframes searched for duplicates
  int triangulation_neighbours = 8;
  int ba_window = 10;             // keyframes optimised by local BA
  int ba_max_fixed = 20;          // boundary keyframes held fixed
  float fusion_radius_px = 3.0f;  // × level scale
  int fusion_max_hamming = 50;
  float min_found_ratio = 0.25f;    // points matched in fewer of the frames that should see them
  float redundant_fraction = 0.9f;  // keyframe culling (ORB-SLAM)
  int max_keyframes_culled_per_step = 2;
  double close_depth_m = 10.0;  // stereo points beyond this are not "close" (redundancy)
  bool run_ba = true;
  // Skip local BA while more keyframes wait (live: the queue must drain); false runs it after
  // every keyframe, as a replay that never drops frames can afford.
  bool skip_ba_when_busy = true;
  LocalBaOptions ba;
};

struct LocalMapperStats {
  int64_t keyframes_processed = 0;
  int64_t points_triangulated = 0;
  int64_t points_fused = 0;
  int64_t points_fused_loop = 0;  // by FuseLoop
  int64_t points_culled = 0;
  int64_t keyframes_culled = 0;
  int64_t ba_runs = 0;
  std::vector<float> ba_ms;       // bounded ring of recent BA times
  std::vector<float> process_ms;  // bounded ring of recent per-keyframe times
};

// Told of keyframes as local mapping finishes or culls them (the loop closer's feed and the
// place index's removals). Called on the local mapping thread (or the caller's, when not
// started) without the map's lock held; must return quickly.
class MapperListener {
 public:
  virtual ~MapperListener() = default;
  virtual void OnKeyframeProcessed(KeyframeId id) = 0;
  virtual void OnKeyframeErased(KeyframeId id) = 0;
};

// Owns the local mapping thread: started by Start (or run synchronously through
// ProcessPending for deterministic tests), stopped and joined by Stop or the destructor.
class LocalMapper {
 public:
  LocalMapper(const StereoIntrinsics& camera, Map* map, SlamPublisher* publisher,
              const LocalMapperOptions& options = {});
  ~LocalMapper();
  LocalMapper(const LocalMapper&) = delete;
  LocalMapper& operator=(const LocalMapper&) = delete;

  void Start();
  // Finishes the queued keyframes, then joins the thread.
  void Stop();

  // From the tracking thread: a keyframe already in the map, to be processed. False (and
  // nothing queued) when the queue is full.
  bool Enqueue(KeyframeId id);
  size_t QueueSize() const;
  bool Idle() const { return QueueSize() == 0 && !busy_.load(); }
  // Processes everything queued on the calling thread (when not started). Returns the count.
  int ProcessPending();
  // Blocks until the queue is empty and nothing is being processed (for replays that want
  // determinism at the end).
  void WaitIdle();
  // Blocks until at most `n` keyframes are queued or being processed (a replay's bound on how
  // far mapping may lag tracking). Returns at once when the thread is not started.
  void WaitQueueAtMost(size_t n);

  LocalMapperStats Stats() const;

  // Before Start (or while idle): who hears of processed and culled keyframes; may be null.
  void SetListener(MapperListener* listener) { listener_ = listener; }
  // From another thread (the loop closer): lets the keyframe in progress finish, then holds the
  // queue until Resume, so the map's poses stay still while a loop correction is solved and
  // applied. The tracker keeps tracking and queueing meanwhile. Returns at once when the thread
  // is not started (the caller's thread runs mapping then, and is the one calling).
  void Pause();
  void Resume();
  // Takes the map's pending diff and hands it to the publisher, from any thread; serialised so
  // updates reach the publisher in the order the diffs were taken. `loop_correction` marks the
  // update a loop correction made (MapUpdate::loop_correction).
  void PublishChanges(bool loop_correction);
  // Local BA around `id` now, on the calling thread: the loop closer's refinement of a loop's
  // ends, with mapping paused (or not started).
  void RefineAround(KeyframeId id) { LocalBundleAdjustment(id); }
  // After a loop correction, with mapping paused (or not started), on the calling thread: the
  // points of the candidate's local map (the candidate and its best covisible keyframes) are
  // projected into the query and its best covisible keyframes and fused with what they land on
  // (ORB-SLAM's SearchAndFuse), so tracking goes on in the old map instead of duplicating it.
  // Takes the map's lock. Returns the count of observations added or duplicates merged.
  int FuseLoop(KeyframeId query, KeyframeId candidate);

 private:
  void Run();
  void ProcessKeyframe(KeyframeId id);
  void CullRecentPoints(Keyframe* kf);
  void Triangulate(Keyframe* kf);
  void Fuse(Keyframe* kf);
  void LocalBundleAdjustment(KeyframeId id);
  void CullKeyframes(KeyframeId id);
  // Gives a keyframe without one its spanning-tree parent (caller holds the map's lock).
  void AttachToSpanningTree(Keyframe* kf);
  // ORB-SLAM's test: more than redundant_fraction of the keyframe's close points are seen by at
  // least three other keyframes at the same, finer or next-coarser pyramid level.
  bool IsRedundant(const Keyframe& kf) const;

  StereoIntrinsics camera_;
  Map* map_;
  SlamPublisher* publisher_;
  LocalMapperOptions options_;

  mutable std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::condition_variable idle_cv_;
  std::deque<KeyframeId> queue_;
  bool stop_ = false;
  bool paused_ = false;
  std::atomic<bool> busy_{false};
  MapperListener* listener_ = nullptr;
  std::mutex publish_mutex_;
  std::thread thread_;

  std::vector<PointId> recent_points_;  // created lately, on probation (mapping thread only)
  std::vector<KeyframeId> erased_;      // culled by the last step, for the listener
  mutable std::mutex stats_mutex_;
  LocalMapperStats stats_;
};

}  // namespace fathom
