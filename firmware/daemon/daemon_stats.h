// DaemonStats: the figures fathomd's tracking thread publishes for the status, the health line
// and stats.json. Written by the tracking thread, read by the house and control threads.
#pragma once

#include "firmware/daemon/system_monitor.h"
#include "firmware/web/protocol.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

namespace fathom {

// A fixed window of recent timings, for median and p90 without growing. Not thread-safe: it
// lives inside DaemonStats, under its mutex.
class TimingWindow {
 public:
  static constexpr size_t kCapacity = 512;
  void Add(float ms);
  void Summary(double* median, double* p90) const;
  float last() const;
  nlohmann::json SummaryJson() const;  // {"median_ms", "p90_ms"}

 private:
  std::vector<float> values_;
  size_t next_ = 0;
};

// The loop closer's counters (LoopCloserStats), as the status and stats.json show them.
struct LoopCounts {
  bool enabled = false;  // tracking.loop_closing
  int64_t detected = 0, verified = 0, rejected_drift = 0, rejected_consistency = 0, applied = 0;
  int64_t corrections = 0;
  double last_join_error_after_m = 0.0;
};

// Everything below `mutex` is guarded by it. Held only to copy or bump figures, never across
// I/O or a call into another part.
struct DaemonStats {
  mutable std::mutex mutex;
  web::Status last_status;  // the last status built by the tracking thread
  std::chrono::steady_clock::time_point last_status_time{};
  bool tracking_ok = false;
  int64_t frames_in = 0, frames_tracked = 0, frames_skipped = 0, times_lost = 0;
  int64_t relocalizations = 0, maps_loaded = 0;
  int64_t new_maps = 0;    // maps dropped after a loss while idle (StartNewMap)
  std::string loaded_map;  // name of the last map loaded, "" when none
  int pairs_saved = 0;
  // Of those, the ones the writer has made durable (SurveyWriterStatus::pairs_written): set by
  // the tracking thread while the survey is open, by the control thread once it is closed.
  int pairs_durable = 0;
  LoopCounts loops;  // refreshed once a second by the tracking thread
  double fps = 0.0;
  TimingWindow t_grey, t_rectify, t_features, t_track, t_guidance, t_frame;
  SystemStatus system;
  // Saving: the open survey's writer stopped (disk full, write error); the reason.
  bool saving_stopped = false;
  std::string saving_warning;
  // What the capture [0] and tracking [1] threads got of realtime.* (Daemon::ApplyPolicy).
  nlohmann::json threads =
      nlohmann::json::array({nlohmann::json::object(), nlohmann::json::object()});

  // The counters part of stats.json (frames, map, stages, system); the caller adds the rest.
  nlohmann::json CountersJson(int tracking_decimation) const;
};

}  // namespace fathom
