// StereoSlam: wiring of map, tracker and local mapper, and the mapping thread's lifetime.
#include "slam/track/stereo_slam.h"

namespace fathom {
namespace {

LocalMapperOptions MapperOptions(const StereoSlamOptions& options) {
  LocalMapperOptions mapper = options.mapper;
  if (options.max_mapping_lag_keyframes >= 0) mapper.skip_ba_when_busy = false;
  return mapper;
}

TrackerOptions TrackerOptionsFor(const StereoSlamOptions& options) {
  TrackerOptions tracker = options.tracker;
  // With the loop closer, a revisit is first left to it (TrackerOptions::revisit_defer_s), so
  // the drift around the loop is corrected instead of absorbed at the join.
  if (options.loop_closing && tracker.revisit_defer_s <= 0.0) {
    tracker.revisit_defer_s = options.revisit_defer_s;
  }
  return tracker;
}

}  // namespace

StereoSlam::StereoSlam(const StereoIntrinsics& camera, double cx_offset_px,
                       const StereoSlamOptions& options, SlamPublisher* publisher)
    : options_(options),
      map_(options.map),
      place_index_(CreateHashedPlaceIndex(options.place)),
      mapper_(camera, &map_, publisher != nullptr ? publisher : &null_publisher_,
              MapperOptions(options)),
      tracker_(camera, cx_offset_px, &map_, &mapper_,
               publisher != nullptr ? publisher : &null_publisher_, TrackerOptionsFor(options)) {
  if (options_.loop_closing) {
    loop_closer_ = std::make_unique<LoopCloser>(camera, &map_, place_index_.get(), options_.loop,
                                                MakeLoopHooks());
    mapper_.SetListener(&feed_);
    // The index holds every keyframe only when loop closing feeds it; without it the tracker
    // keeps its whole-map sweep.
    tracker_.SetPlaceIndex(place_index_.get());
  }
  if (options_.threaded_mapping) {
    mapper_.Start();
    if (loop_closer_) loop_closer_->Start();
  }
}

void StereoSlam::MapperFeed::OnKeyframeProcessed(KeyframeId id) {
  slam_->loop_closer_->Enqueue(id);
}

void StereoSlam::MapperFeed::OnKeyframeErased(KeyframeId id) { slam_->place_index_->Remove(id); }

LoopCloserHooks StereoSlam::MakeLoopHooks() {
  LoopCloserHooks hooks;
  hooks.pause_mapping = [this] { mapper_.Pause(); };
  hooks.resume_mapping = [this] { mapper_.Resume(); };
  hooks.refine = [this](KeyframeId query, KeyframeId candidate) {
    mapper_.FuseLoop(query, candidate);
    mapper_.RefineAround(query);
    mapper_.RefineAround(candidate);
  };
  hooks.publish = [this] { mapper_.PublishChanges(true); };
  return hooks;
}

StereoSlam::~StereoSlam() { Finish(); }

FrameReport StereoSlam::Process(const StereoFeatures& features, int64_t t_ns) {
  FrameReport report = tracker_.Track(features, t_ns);
  if (!options_.threaded_mapping) {
    mapper_.ProcessPending();
    if (loop_closer_) loop_closer_->ProcessPending();
  } else if (options_.max_mapping_lag_keyframes >= 0) {
    mapper_.WaitQueueAtMost(static_cast<size_t>(options_.max_mapping_lag_keyframes));
    if (loop_closer_) loop_closer_->WaitQueueAtMost(options_.loop.queue_capacity / 2);
  }
  return report;
}

void StereoSlam::SaveSnapshot(const MapFileCamera& camera, MapSnapshot* out) {
  std::lock_guard lock(map_.mutex());
  SnapshotMap(map_, camera, out);
}

void StereoSlam::WaitIdle() {
  // Mapping feeds the loop closer, and a correction pauses mapping: wait for both in turn
  // until neither has work.
  for (int round = 0; round < 3; ++round) {
    mapper_.WaitIdle();
    if (loop_closer_) loop_closer_->WaitIdle();
  }
  mapper_.WaitIdle();
}

void StereoSlam::LoadMap(const MapSnapshot& snapshot, const Rigid3d& hint) {
  WaitIdle();
  {
    std::lock_guard lock(map_.mutex());
    RestoreMap(snapshot, &map_);
  }
  if (loop_closer_) {
    loop_closer_->RebuildIndex();
  } else {
    place_index_->Clear();
  }
  tracker_.ResetToLoadedMap(hint);
}

void StereoSlam::Reset() {
  WaitIdle();
  {
    std::lock_guard lock(map_.mutex());
    map_.Clear();
  }
  if (loop_closer_) loop_closer_->Reset();
  place_index_->Clear();
  tracker_.Reset();
}

void StereoSlam::Finish() {
  WaitIdle();
  if (loop_closer_) loop_closer_->Stop();
  mapper_.Stop();
  tracker_.EraseWaterColumnPoints();
}

}  // namespace fathom
