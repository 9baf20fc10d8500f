// The replay pipeline: a loader thread decodes and rectifies pairs into a small ring of
// preallocated slots; the calling thread runs the stereo front end and the SLAM; local mapping
// runs on the thread StereoSlam owns. Nothing here allocates per frame once running.
#include "firmware/app/replay.h"

#include "drivers/camera/replay/dataset_reader.h"
#include "firmware/app/config.h"
#include "firmware/daemon/tracking_pipeline.h"
#include "slam/camera/rig_io.h"

#include <opencv2/imgproc.hpp>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <mutex>
#include <sstream>
#include <thread>

namespace fathom {
namespace {

using Clock = std::chrono::steady_clock;

double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

StageTiming Timing(std::vector<float> values) {
  StageTiming t;
  if (values.empty()) return t;
  std::sort(values.begin(), values.end());
  t.median_ms = values[(values.size() - 1) / 2];
  t.p90_ms = values[std::min(values.size() - 1, values.size() * 9 / 10)];
  return t;
}

double PeakRssMb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // Linux reports kilobytes
}

// Resident memory now (not the peak), from /proc/self/statm; 0 when unreadable.
double CurrentRssMb() {
  std::ifstream statm("/proc/self/statm");
  long pages_total = 0, pages_resident = 0;
  if (!(statm >> pages_total >> pages_resident)) return 0.0;
  return static_cast<double>(pages_resident) * static_cast<double>(sysconf(_SC_PAGESIZE)) /
         (1024.0 * 1024.0);
}

// One pair in flight between the loader and the tracker.
struct Slot {
  cv::Mat raw[2];
  cv::Mat gray[2];
  cv::Mat rectified[2];
  int64_t index = 0;
  int64_t t_ns = 0;
  float decode_ms = 0.0f;
  float rectify_ms = 0.0f;
  bool ok = false;
};

// Fixed ring of slots handed back and forth through two index queues.
class SlotRing {
 public:
  explicit SlotRing(size_t n) : slots_(n) {
    for (size_t i = 0; i < n; ++i) free_.push_back(i);
  }
  Slot& operator[](size_t i) { return slots_[i]; }
  // Blocks for a free slot; false when closed.
  bool TakeFree(size_t* i) { return Take(&free_, i); }
  bool TakeReady(size_t* i) { return Take(&ready_, i); }
  void PutFree(size_t i) { Put(&free_, i); }
  void PutReady(size_t i) { Put(&ready_, i); }
  // No more ready slots will come; TakeReady returns false once they are drained.
  void CloseReady() {
    std::lock_guard lock(mutex_);
    ready_closed_ = true;
    cv_.notify_all();
  }
  void Cancel() {
    std::lock_guard lock(mutex_);
    cancelled_ = true;
    cv_.notify_all();
  }

 private:
  bool Take(std::deque<size_t>* q, size_t* i) {
    std::unique_lock lock(mutex_);
    cv_.wait(lock, [&] { return cancelled_ || !q->empty() || (q == &ready_ && ready_closed_); });
    if (cancelled_ || q->empty()) return false;
    *i = q->front();
    q->pop_front();
    return true;
  }
  void Put(std::deque<size_t>* q, size_t i) {
    std::lock_guard lock(mutex_);
    q->push_back(i);
    cv_.notify_all();
  }

  std::vector<Slot> slots_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<size_t> free_, ready_;
  bool ready_closed_ = false;
  bool cancelled_ = false;
};

// OUT/trajectory.tum: cam0 in world for every trusted frame, dataset time in seconds.
class TrajectorySink : public ReplaySink {
 public:
  bool Begin(const ReplayContext& context, std::string* error) override {
    path_ = (std::filesystem::path(context.out_dir) / "trajectory.tum").string();
    out_.open(path_);
    if (!out_) {
      *error = path_ + ": cannot be written.";
      return false;
    }
    out_ << "# t tx ty tz qx qy qz qw (cam0 in world, fathom replay)\n";
    return true;
  }
  void OnFrame(const ReplayFrame& frame) override {
    if (!frame.report->Trusted()) return;
    const auto tum = frame.world_from_cam0.ToTum();
    char line[256];
    std::snprintf(line, sizeof(line), "%.9f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n",
                  frame.t_ns * 1e-9, tum[0], tum[1], tum[2], tum[3], tum[4], tum[5], tum[6]);
    out_ << line;
  }
  bool End(std::string* error) override {
    out_.close();
    if (!out_) {
      *error = path_ + ": write failed.";
      return false;
    }
    return true;
  }

 private:
  std::string path_;
  std::ofstream out_;
};

}  // namespace

bool RunReplay(const ReplayOptions& options, const std::vector<ReplaySink*>& extra_sinks,
               ReplayStats* stats, std::string* error) {
  *stats = ReplayStats();
  DatasetReader reader;
  if (!reader.Open(options.dataset, error)) return false;
  FathomConfig config;
  if (!options.config_path.empty() && !LoadConfig(options.config_path, &config, error)) {
    return false;
  }
  RigCalibration rig;
  if (!options.calib_path.empty()) {
    if (!ReadRigYaml(options.calib_path, &rig, error)) return false;
  } else if (reader.has_calibration()) {
    rig = reader.calibration();
  } else {
    *error = options.dataset + ": the dataset carries no calibration; pass --calib rig.yaml.";
    return false;
  }
  if (rig.cameras[0].width != reader.width() || rig.cameras[0].height != reader.height()) {
    *error = "calibration is for " + std::to_string(rig.cameras[0].width) + "x" +
             std::to_string(rig.cameras[0].height) + " images but " + options.dataset + " has " +
             std::to_string(reader.width()) + "x" + std::to_string(reader.height()) + ".";
    return false;
  }
  std::error_code ec;
  std::filesystem::create_directories(options.out_dir, ec);
  if (ec) {
    *error = options.out_dir + ": cannot create the output folder (" + ec.message() + ").";
    return false;
  }

  TrackingPipelineOptions pipeline_options;
  pipeline_options.tracking_width = config.tracking.width;
  pipeline_options.features = config.tracking.features;
  pipeline_options.pyramid_levels = config.tracking.pyramid_levels;
  pipeline_options.scale_factor = config.tracking.scale_factor;
  std::unique_ptr<TrackingPipeline> pipeline =
      TrackingPipeline::Create(rig, pipeline_options, nullptr, error);
  if (!pipeline) return false;
  const StereoRectifier& rectifier = pipeline->rectifier();
  const RectifiedStereo& rect = pipeline->tracking_camera();
  StereoSlam& slam = pipeline->slam();

  TrajectorySink trajectory;
  std::vector<ReplaySink*> sinks;
  if (std::none_of(extra_sinks.begin(), extra_sinks.end(),
                   [](const ReplaySink* sink) { return sink->WritesTrajectoryTum(); })) {
    sinks.push_back(&trajectory);
  }
  sinks.insert(sinks.end(), extra_sinks.begin(), extra_sinks.end());
  ReplayContext context;
  context.out_dir = options.out_dir;
  context.rig = rig;
  context.rectifier = &rectifier;
  context.width = reader.width();
  context.height = reader.height();
  context.pipeline = pipeline.get();
  context.config = &config;
  for (ReplaySink* sink : sinks) {
    if (!sink->Begin(context, error)) return false;
  }

  // One lap of the dataset; looping repeats it with timestamps shifted by whole laps.
  const size_t lap_frames =
      options.max_frames > 0 ? std::min<size_t>(reader.size(), options.max_frames) : reader.size();
  const size_t total = options.loop_to_frames > 0 && lap_frames > 0
                           ? static_cast<size_t>(options.loop_to_frames)
                           : lap_frames;
  int64_t lap_ns = 0;
  if (lap_frames > 1) {
    const int64_t first = reader.frames()[0].time_ns;
    const int64_t last = reader.frames()[lap_frames - 1].time_ns;
    lap_ns = last - first + (last - first) / static_cast<int64_t>(lap_frames - 1);
  }
  SlotRing ring(4);
  const auto start = Clock::now();
  const int64_t t0_ns = reader.frames().empty() ? 0 : reader.frames()[0].time_ns;
  std::thread loader([&] {
    std::vector<uint8_t> scratch;
    std::string read_error;
    for (size_t i = 0; i < total; ++i) {
      size_t s;
      if (!ring.TakeFree(&s)) return;
      Slot& slot = ring[s];
      const size_t frame = i % lap_frames;
      slot.index = static_cast<int64_t>(i);
      slot.t_ns = reader.frames()[frame].time_ns + static_cast<int64_t>(i / lap_frames) * lap_ns;
      if (options.realtime) {
        std::this_thread::sleep_until(start + std::chrono::nanoseconds(slot.t_ns - t0_ns));
      }
      const auto a = Clock::now();
      slot.ok = reader.Read(frame, &slot.raw[0], &slot.raw[1], &scratch, &read_error);
      const auto b = Clock::now();
      if (slot.ok) {
        for (int c = 0; c < 2; ++c) {
          const cv::Mat* gray = &slot.raw[c];
          if (slot.raw[c].channels() == 3) {
            cv::cvtColor(slot.raw[c], slot.gray[c], cv::COLOR_BGR2GRAY);
            gray = &slot.gray[c];
          }
          rectifier.Rectify(c, *gray, &slot.rectified[c], RectifiedResolution::kTracking);
        }
      } else {
        std::cerr << "fathom replay: skipping pair " << frame << ": " << read_error << "\n";
      }
      slot.decode_ms = static_cast<float>(Ms(a, b));
      slot.rectify_ms = static_cast<float>(Ms(b, Clock::now()));
      ring.PutReady(s);
    }
    ring.CloseReady();
  });

  std::vector<float> decode_ms, rectify_ms, features_ms, track_ms, frame_ms;
  for (auto* v : {&decode_ms, &rectify_ms, &features_ms, &track_ms, &frame_ms}) v->reserve(total);
  auto last_progress = Clock::now();
  auto sample_memory = [&] {
    MemorySample m;
    m.frame = stats->frames_in;
    m.rss_mb = CurrentRssMb();
    std::lock_guard lock(slam.map().mutex());
    m.keyframes = static_cast<int64_t>(slam.map().NumKeyframes());
    m.map_points = static_cast<int64_t>(slam.map().NumPoints());
    stats->memory.push_back(m);
  };
  size_t s;
  while (ring.TakeReady(&s)) {
    Slot& slot = ring[s];
    ++stats->frames_in;
    if (options.memory_sample_interval > 0 &&
        stats->frames_in % options.memory_sample_interval == 0) {
      sample_memory();
    }
    if (!slot.ok) {
      ring.PutFree(s);
      continue;
    }
    const auto a = Clock::now();
    const FrameReport& report =
        pipeline->ProcessRectified(slot.rectified[0], slot.rectified[1], slot.t_ns);
    const auto c = Clock::now();
    ReplayFrame frame;
    frame.index = slot.index;
    frame.t_ns = slot.t_ns;
    frame.report = &report;
    frame.world_from_cam0 = pipeline->WorldFromCam0(report);
    frame.left = &slot.rectified[0];
    frame.right = &slot.rectified[1];
    frame.raw_left = &slot.raw[0];
    frame.raw_right = &slot.raw[1];
    for (ReplaySink* sink : sinks) sink->OnFrame(frame);
    decode_ms.push_back(slot.decode_ms);
    rectify_ms.push_back(slot.rectify_ms);
    features_ms.push_back(pipeline->timings().features_ms);
    track_ms.push_back(pipeline->timings().track_ms);
    frame_ms.push_back(slot.decode_ms + slot.rectify_ms + static_cast<float>(Ms(a, c)));
    ring.PutFree(s);
    if (!options.quiet && Ms(last_progress, Clock::now()) > 1000.0) {
      last_progress = Clock::now();
      const double seconds = Ms(start, last_progress) / 1000.0;
      std::fprintf(stderr,
                   "fathom replay: %lld/%zu pairs, %.1f pairs/s, %s, lost %lld times, %.0f MB\n",
                   static_cast<long long>(stats->frames_in), total, stats->frames_in / seconds,
                   TrackingStateName(report.state),
                   static_cast<long long>(slam.tracker().stats().times_lost), CurrentRssMb());
    }
  }
  loader.join();
  slam.Finish();
  sample_memory();
  stats->wall_s = Ms(start, Clock::now()) / 1000.0;

  const TrackerStats& ts = slam.tracker().stats();
  stats->frames_tracked = ts.frames_tracked;
  stats->times_lost = ts.times_lost;
  stats->keyframes_created = ts.keyframes_created;
  {
    std::lock_guard lock(slam.map().mutex());
    stats->keyframes = static_cast<int64_t>(slam.map().NumKeyframes());
    stats->map_points = static_cast<int64_t>(slam.map().NumPoints());
  }
  stats->pairs_per_second = stats->wall_s > 0.0 ? stats->frames_in / stats->wall_s : 0.0;
  stats->peak_rss_mb = PeakRssMb();
  stats->width = reader.width();
  stats->height = reader.height();
  stats->tracking_width = rect.width;
  stats->tracking_height = rect.height;
  stats->decode = Timing(decode_ms);
  stats->rectify = Timing(rectify_ms);
  stats->features = Timing(features_ms);
  stats->track = Timing(track_ms);
  stats->frame_total = Timing(frame_ms);
  const LocalMapperStats ms = slam.mapper().Stats();
  stats->mapping_keyframe = Timing(ms.process_ms);
  stats->local_ba = Timing(ms.ba_ms);

  for (ReplaySink* sink : sinks) {
    if (!sink->End(error)) return false;
  }
  const std::string stats_path = (std::filesystem::path(options.out_dir) / "stats.json").string();
  std::ofstream out(stats_path);
  out << ReplayStatsJson(*stats, options) << "\n";
  if (!out) {
    *error = stats_path + ": cannot be written.";
    return false;
  }
  return true;
}

std::string ReplayStatsJson(const ReplayStats& s, const ReplayOptions& options) {
  std::ostringstream o;
  auto timing = [&](const char* name, const StageTiming& t, bool last = false) {
    o << "    \"" << name << "\": {\"median\": " << t.median_ms << ", \"p90\": " << t.p90_ms << "}"
      << (last ? "\n" : ",\n");
  };
  std::string dataset;
  for (char ch : options.dataset) {
    if (ch == '"' || ch == '\\') dataset += '\\';
    dataset += ch;
  }
  o << std::setprecision(6);
  o << "{\n  \"dataset\": \"" << dataset << "\",\n"
    << "  \"image_size\": [" << s.width << ", " << s.height << "],\n"
    << "  \"tracking_size\": [" << s.tracking_width << ", " << s.tracking_height << "],\n"
    << "  \"frames_in\": " << s.frames_in << ",\n"
    << "  \"frames_tracked\": " << s.frames_tracked << ",\n"
    << "  \"times_lost\": " << s.times_lost << ",\n"
    << "  \"keyframes\": " << s.keyframes << ",\n"
    << "  \"keyframes_created\": " << s.keyframes_created << ",\n"
    << "  \"map_points\": " << s.map_points << ",\n"
    << "  \"wall_s\": " << s.wall_s << ",\n"
    << "  \"pairs_per_second\": " << s.pairs_per_second << ",\n"
    << "  \"peak_rss_mb\": " << s.peak_rss_mb << ",\n"
    << "  \"realtime\": " << (options.realtime ? "true" : "false") << ",\n"
    << "  \"timings_ms\": {\n";
  timing("decode", s.decode);
  timing("rectify", s.rectify);
  timing("features", s.features);
  timing("track", s.track);
  timing("frame_total", s.frame_total);
  timing("mapping_per_keyframe", s.mapping_keyframe);
  timing("local_ba", s.local_ba, true);
  o << "  },\n  \"loop_to_frames\": " << options.loop_to_frames << ",\n";
  // [pairs so far, resident MB, keyframes, map points], every memory_sample_interval pairs.
  o << "  \"memory\": [";
  for (size_t i = 0; i < s.memory.size(); ++i) {
    const MemorySample& m = s.memory[i];
    o << (i == 0 ? "\n    [" : ",\n    [") << m.frame << ", " << m.rss_mb << ", " << m.keyframes
      << ", " << m.map_points << "]";
  }
  o << (s.memory.empty() ? "]\n}" : "\n  ]\n}");
  return o.str();
}

}  // namespace fathom
