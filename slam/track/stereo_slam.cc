// StereoSlam: wiring of map, tracker and local mapper, and the mapping thread's lifetime.
#include "slam/track/stereo_slam.h"

namespace fathom {
namespace {

LocalMapperOptions MapperOptions(const StereoSlamOptions& options) {
  LocalMapperOptions mapper = options.mapper;
  if (options.max_mapping_lag_keyframes >= 0) mapper.skip_ba_when_busy = false;
  return mapper;
}

}  // namespace

StereoSlam::StereoSlam(const StereoIntrinsics& camera, double cx_offset_px,
                       const StereoSlamOptions& options, SlamPublisher* publisher)
    : options_(options),
      map_(options.map),
      mapper_(camera, &map_, publisher != nullptr ? publisher : &null_publisher_,
              MapperOptions(options)),
      tracker_(camera, cx_offset_px, &map_, &mapper_,
               publisher != nullptr ? publisher : &null_publisher_, options.tracker) {
  if (options_.threaded_mapping) mapper_.Start();
}

StereoSlam::~StereoSlam() { Finish(); }

FrameReport StereoSlam::Process(const StereoFeatures& features, int64_t t_ns) {
  FrameReport report = tracker_.Track(features, t_ns);
  if (!options_.threaded_mapping) {
    mapper_.ProcessPending();
  } else if (options_.max_mapping_lag_keyframes >= 0) {
    mapper_.WaitQueueAtMost(static_cast<size_t>(options_.max_mapping_lag_keyframes));
  }
  return report;
}

void StereoSlam::SaveSnapshot(const MapFileCamera& camera, MapSnapshot* out) {
  std::lock_guard lock(map_.mutex());
  SnapshotMap(map_, camera, out);
}

void StereoSlam::LoadMap(const MapSnapshot& snapshot, const Rigid3d& hint) {
  mapper_.WaitIdle();
  {
    std::lock_guard lock(map_.mutex());
    RestoreMap(snapshot, &map_);
  }
  tracker_.ResetToLoadedMap(hint);
}

void StereoSlam::Reset() {
  mapper_.WaitIdle();
  {
    std::lock_guard lock(map_.mutex());
    map_.Clear();
  }
  tracker_.Reset();
}

void StereoSlam::Finish() {
  mapper_.WaitIdle();
  mapper_.Stop();
}

}  // namespace fathom
