// LoopCloser: the loop-closing thread. Per keyframe local mapping has finished: place-index
// candidates, stereo verification, pairwise consistency, then correction (pose graph, map moved,
// duplicates fused) and the keyframe's own entry in the place index.
#pragma once

#include "slam/loop/loop_consistency.h"
#include "slam/loop/loop_correction.h"
#include "slam/loop/loop_detector.h"
#include "slam/loop/loop_verifier.h"
#include "slam/map/map.h"
#include "slam/place/place_index.h"

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace fathom {

struct LoopCloserOptions {
  LoopDetectorOptions detector;
  LoopVerifierOptions verifier;
  LoopConsistencyOptions consistency;
  LoopCorrectionOptions correction;
  // Keyframes waiting; past this the oldest are only indexed, not searched for loops (counted).
  size_t queue_capacity = 16;
  // Verified hypotheses kept for the consistency check, and for how many query keyframes.
  size_t max_hypotheses = 16;
  int hypothesis_lifetime_keyframes = 15;
  // An accepted loop whose measurement differs from the map by less than this is already closed
  // (a confirmation): its edge is added and its duplicates fused, but no pose graph is solved.
  double min_correction_m = 0.003;
  double min_correction_rad = 0.002;
  // A verified loop must be one the odometry could have drifted into: its measurement may
  // differ from the map by at most floor + per_m · (path between its two keyframes), in
  // translation and in rotation. Generous against real drift (≤ 0.1 % of path measured,
  // tests/slam/README.md) and far below what look-alike places a corridor's width or a room's
  // side apart differ by: on the rendered tunnel two mutually consistent loops between its
  // opposite walls (8.9 m apart after 17 m of path) passed verification and consistency.
  double max_drift_floor_m = 0.3;
  double max_drift_per_m = 0.03;
  double max_drift_floor_rad = 0.05;
  double max_drift_per_m_rad = 0.002;
};

struct LoopCloserStats {
  int64_t keyframes = 0;             // searched for loops
  int64_t keyframes_index_only = 0;  // indexed without a search (the thread was behind)
  int64_t detected = 0;              // candidates past the detector's filters
  int64_t verified = 0;              // hypotheses past geometric verification
  int64_t rejected_drift = 0;        // verified, but further from the map than drift allows
  int64_t rejected_consistency = 0;  // verified, never part of an accepted set
  int64_t applied = 0;               // loops accepted and added to the map
  int64_t corrections = 0;           // pose-graph corrections (applied loops that moved it)
  double last_correction_ms = 0.0;
  double last_solve_ms = 0.0;
  double last_join_error_before_m = 0.0;
  double last_join_error_after_m = 0.0;
  std::vector<float> keyframe_ms;  // bounded ring: loop-closing time per keyframe
};

// What the loop closer asks of its owner (StereoSlam): each may be empty.
struct LoopCloserHooks {
  std::function<void()> pause_mapping;  // returns once local mapping holds still
  std::function<void()> resume_mapping;
  // After a correction, with mapping still paused: refine around a loop's two ends (local BA).
  std::function<void(KeyframeId query, KeyframeId candidate)> refine;
  // After a loop was added (and maybe corrected): publish what moved.
  std::function<void()> publish;
};

// Owns the loop-closing thread (Start/Stop) or runs on the caller's (ProcessPending, for
// deterministic runs). Enqueue comes from the local mapping thread.
class LoopCloser {
 public:
  LoopCloser(const StereoIntrinsics& camera, Map* map, PlaceIndex* index,
             const LoopCloserOptions& options, LoopCloserHooks hooks);
  ~LoopCloser();
  LoopCloser(const LoopCloser&) = delete;
  LoopCloser& operator=(const LoopCloser&) = delete;

  void Start();
  void Stop();  // finishes what is queued, then joins
  // A keyframe local mapping has finished. Never blocks.
  void Enqueue(KeyframeId id);
  int ProcessPending();
  void WaitIdle();
  // Blocks until at most `n` keyframes wait (a replay's bound, from the tracking thread, so that
  // no keyframe is only indexed because the thread fell behind on a loaded machine). Returns at
  // once when the thread is not started.
  void WaitQueueAtMost(size_t n);
  // After the map was replaced (a map loaded): the index is rebuilt from every keyframe, and
  // the hypotheses and consistency groups are forgotten. Caller: the thread that replaced the
  // map, with the loop closer idle.
  void RebuildIndex();
  // After the map was emptied.
  void Reset();

  LoopCloserStats Stats() const;

 private:
  void Run();
  void ProcessKeyframe(KeyframeId id, bool search);
  void AddToIndex(KeyframeId id);
  void SearchLoops(KeyframeId id);
  // MaxDrift's test of a verified loop against the map as it is (takes the map's lock).
  bool WithinDrift(const LoopHypothesis& h);
  void ConsiderHypotheses();
  void Accept(const std::vector<int>& set);

  StereoIntrinsics camera_;
  Map* map_;
  PlaceIndex* index_;
  LoopCloserOptions options_;
  LoopCloserHooks hooks_;
  LoopDetector detector_;
  LoopVerifier verifier_;

  struct Pending {
    VerifiedLoop loop;
    int64_t born = 0;  // keyframes_ count when verified
  };
  std::vector<Pending> hypotheses_;  // loop thread only
  std::vector<OrbDescriptor> descriptors_;

  mutable std::mutex queue_mutex_;
  std::condition_variable queue_cv_, idle_cv_;
  std::deque<KeyframeId> queue_;
  bool stop_ = false;
  bool busy_ = false;
  std::thread thread_;

  mutable std::mutex stats_mutex_;
  LoopCloserStats stats_;
};

}  // namespace fathom
