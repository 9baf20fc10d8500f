#include "firmware/daemon/daemon_stats.h"

#include <algorithm>

namespace fathom {

void TimingWindow::Add(float ms) {
  if (values_.size() < kCapacity) {
    values_.push_back(ms);
  } else {
    values_[next_] = ms;
  }
  next_ = (next_ + 1) % kCapacity;
}

void TimingWindow::Summary(double* median, double* p90) const {
  *median = *p90 = 0.0;
  if (values_.empty()) return;
  std::vector<float> v = values_;
  std::sort(v.begin(), v.end());
  *median = v[(v.size() - 1) / 2];
  *p90 = v[std::min(v.size() - 1, v.size() * 9 / 10)];
}

float TimingWindow::last() const {
  return values_.empty() ? 0.0f : values_[(next_ + kCapacity - 1) % kCapacity];
}

nlohmann::json TimingWindow::SummaryJson() const {
  double median, p90;
  Summary(&median, &p90);
  return nlohmann::json{{"median_ms", median}, {"p90_ms", p90}};
}

nlohmann::json DaemonStats::CountersJson(int tracking_decimation) const {
  nlohmann::json j;
  std::lock_guard<std::mutex> lock(mutex);
  j["frames_in"] = frames_in;
  j["frames_tracked"] = frames_tracked;
  j["frames_skipped_thermal"] = frames_skipped;
  j["times_lost"] = times_lost;
  j["relocalizations"] = relocalizations;
  j["map"] = {{"loaded", loaded_map}, {"loads", maps_loaded}, {"new_maps", new_maps}};
  j["pairs_saved"] = pairs_saved;
  j["pairs_durable"] = pairs_durable;
  j["loops"] = {{"enabled", loops.enabled},
                {"detected", loops.detected},
                {"verified", loops.verified},
                {"rejected_drift", loops.rejected_drift},
                {"rejected_consistency", loops.rejected_consistency},
                {"applied", loops.applied},
                {"corrections", loops.corrections},
                {"last_join_error_after_m", loops.last_join_error_after_m}};
  j["saving"] = {{"stopped", saving_stopped}, {"warning", saving_warning}};
  j["fps"] = fps;
  j["stages"] = {{"grey", t_grey.SummaryJson()},         {"rectify", t_rectify.SummaryJson()},
                 {"features", t_features.SummaryJson()}, {"track", t_track.SummaryJson()},
                 {"guidance", t_guidance.SummaryJson()}, {"frame", t_frame.SummaryJson()}};
  j["system"] = {{"cpu_temp_c", system.has_temperature ? system.cpu_temp_c : -1.0},
                 {"throttled_raw", system.throttled_raw},
                 {"tracking_decimation", tracking_decimation},
                 {"storage_free_bytes", system.storage_free_bytes},
                 {"rss_bytes", system.rss_bytes},
                 {"peak_rss_bytes", system.peak_rss_bytes}};
  j["threads"] = threads;
  return j;
}

}  // namespace fathom
