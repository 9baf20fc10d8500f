// The replay pipeline: two loader threads, one per camera, decode and rectify the left and the
// right image of each pair in parallel into a ring of kPrefetchPairs preallocated slots; the
// calling thread runs the stereo front end (the right image's ORB on the front end's worker)
// and tracking; local mapping runs on the thread StereoSlam owns. Nothing here allocates per
// frame once running, and the per-stage timings are fixed-size histograms.
#include "firmware/app/replay.h"

#include "drivers/camera/replay/dataset_reader.h"
#include "drivers/camera/stereo_source.h"
#include "firmware/app/config.h"
#include "firmware/app/duration_histogram.h"
#include "firmware/app/replay_ate.h"
#include "firmware/daemon/tracking_pipeline.h"
#include "slam/camera/rig_io.h"
#include "slam/track/anchored_poses.h"

#include <opencv2/imgproc.hpp>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <ctime>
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

StageTiming Timing(const DurationHistogram& h) {
  StageTiming t;
  t.median_ms = h.Quantile(0.5);
  t.p90_ms = h.Quantile(0.9);
  return t;
}

StageTiming Timing(std::vector<float> values) {
  StageTiming t;
  if (values.empty()) return t;
  std::sort(values.begin(), values.end());
  t.median_ms = values[(values.size() - 1) / 2];
  t.p90_ms = values[std::min(values.size() - 1, values.size() * 9 / 10)];
  return t;
}

void CopyLoopStats(const LoopCloserStats& l, ReplayStats* out) {
  out->loop_closing = true;
  out->loops_detected = l.detected;
  out->loops_verified = l.verified;
  out->loops_rejected = l.rejected_consistency;
  out->loops_rejected_drift = l.rejected_drift;
  out->loops_applied = l.applied;
  out->loop_corrections = l.corrections;
  out->loop_join_before_m = l.last_join_error_before_m;
  out->loop_join_after_m = l.last_join_error_after_m;
  out->loop_keyframe = Timing(l.keyframe_ms);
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

// Pairs decoded and rectified ahead of the tracker: enough to ride out one slow PNG or a
// keyframe's extra tracking work without starving the tracker, few enough to stay small
// (2 × (raw + rectified) images each: 5 MB a slot at 1280×1024).
constexpr size_t kPrefetchPairs = 4;

int64_t ThreadCpuNs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// One pair in flight between the loaders and the tracker; camera c's half is written by
// loader c only.
struct Slot {
  cv::Mat raw[2];
  cv::Mat gray[2];
  cv::Mat rectified[2];
  int64_t t_ns = 0;
  size_t frame = 0;  // index in the dataset
  bool ok[2] = {false, false};
  std::string error[2];
  float decode_ms[2] = {0.0f, 0.0f};  // wall time of each camera's decode
  float rectify_ms[2] = {0.0f, 0.0f};
  int64_t decode_cpu_ns[2] = {0, 0};  // the loader thread's CPU time over the same calls
  int64_t rectify_cpu_ns[2] = {0, 0};
};

// A fixed ring: pair i always goes to slot i % size. The slot may hold pair i once the
// tracker is done with pair i − size; camera c's loader writes its half and marks it done; the
// tracker takes pair i when both halves are done. One mutex for the ring (a handful of locks
// per pair), no allocation.
class SlotRing {
 public:
  explicit SlotRing(size_t n) : slots_(n), state_(n) {
    for (size_t s = 0; s < n; ++s) state_[s].pair = s;
  }
  size_t size() const { return slots_.size(); }
  // Slot k itself, for setting it up before the loaders start.
  Slot& operator[](size_t k) { return slots_[k]; }

  // Loader `camera`: blocks until pair i's slot is free for it; false when cancelled.
  bool WaitWritable(size_t i, int camera, Slot** slot) {
    std::unique_lock lock(mutex_);
    State& st = state_[i % slots_.size()];
    cv_.wait(lock, [&] { return cancelled_ || (st.pair == i && !st.done[camera]); });
    *slot = &slots_[i % slots_.size()];
    return !cancelled_;
  }
  void MarkWritten(size_t i, int camera) {
    std::lock_guard lock(mutex_);
    state_[i % slots_.size()].done[camera] = true;
    cv_.notify_all();
  }
  // The tracker: blocks until both halves of pair i are written; false when cancelled.
  bool WaitReadable(size_t i, Slot** slot) {
    std::unique_lock lock(mutex_);
    State& st = state_[i % slots_.size()];
    cv_.wait(lock, [&] { return cancelled_ || (st.pair == i && st.done[0] && st.done[1]); });
    *slot = &slots_[i % slots_.size()];
    return !cancelled_;
  }
  // The tracker is done with pair i: its slot goes to pair i + size.
  void Release(size_t i) {
    std::lock_guard lock(mutex_);
    State& st = state_[i % slots_.size()];
    st.pair = i + slots_.size();
    st.done[0] = st.done[1] = false;
    cv_.notify_all();
  }
  void Cancel() {
    std::lock_guard lock(mutex_);
    cancelled_ = true;
    cv_.notify_all();
  }

 private:
  struct State {
    size_t pair = 0;
    bool done[2] = {false, false};
  };
  std::vector<Slot> slots_;
  std::vector<State> state_;
  std::mutex mutex_;
  std::condition_variable cv_;
  bool cancelled_ = false;
};

// CPU time (user + system) of each live thread of this process, from /proc/self/task.
struct ThreadCpu {
  pid_t tid = 0;
  std::string name;
  double cpu_s = 0.0;
};
std::vector<ThreadCpu> ThreadCpuTimes() {
  std::vector<ThreadCpu> threads;
  std::error_code ec;
  const double tick = static_cast<double>(sysconf(_SC_CLK_TCK));
  for (const auto& entry : std::filesystem::directory_iterator("/proc/self/task", ec)) {
    std::ifstream in(entry.path() / "stat");
    std::string line;
    if (!std::getline(in, line)) continue;
    // "tid (comm) state ppid ... utime stime ...": utime and stime are fields 14 and 15.
    const size_t open = line.find('('), close = line.rfind(')');
    if (open == std::string::npos || close == std::string::npos) continue;
    std::istringstream rest(line.substr(close + 2));
    std::string field;
    double utime = 0.0, stime = 0.0;
    for (int k = 3; k <= 15 && rest >> field; ++k) {
      if (k == 14) utime = std::atof(field.c_str());
      if (k == 15) stime = std::atof(field.c_str());
    }
    threads.push_back({static_cast<pid_t>(std::atol(line.c_str())),
                       line.substr(open + 1, close - open - 1), (utime + stime) / tick});
  }
  return threads;
}

double ProcessCpuS() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_utime.tv_sec + usage.ru_stime.tv_sec +
         (usage.ru_utime.tv_usec + usage.ru_stime.tv_usec) * 1e-6;
}

// OUT/trajectory.tum: cam0 in world for every trusted frame, dataset time in seconds, written
// at the end with the map's final estimate: each pose follows its reference keyframe through
// local BA and loop corrections (AnchoredPoses), as the survey writer's poses do at close.
class TrajectorySink : public ReplaySink {
 public:
  bool Begin(const ReplayContext& context, std::string* error) override {
    path_ = (std::filesystem::path(context.out_dir) / "trajectory.tum").string();
    slam_ = &context.pipeline->slam();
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
    anchors_.Add(*frame.report);
    rows_.push_back({frame.t_ns, frame.world_from_cam0});
  }
  bool End(std::string* error) override {
    std::vector<Rigid3d> corrections;
    {
      std::lock_guard lock(slam_->map().mutex());
      corrections = anchors_.Corrections(slam_->map());
    }
    for (size_t i = 0; i < rows_.size(); ++i) {
      const auto tum = (corrections[i] * rows_[i].second).ToTum();
      char line[256];
      std::snprintf(line, sizeof(line), "%.9f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n",
                    rows_[i].first * 1e-9, tum[0], tum[1], tum[2], tum[3], tum[4], tum[5], tum[6]);
      out_ << line;
    }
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
  StereoSlam* slam_ = nullptr;
  AnchoredPoses anchors_;
  std::vector<std::pair<int64_t, Rigid3d>> rows_;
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
  pipeline_options.fisheye_hfov_deg = config.tracking.fisheye_hfov_deg;
  pipeline_options.threaded_mapping = config.tracking.threaded_mapping;
  pipeline_options.loop_closing = config.tracking.loop_closing;
  pipeline_options.revisit_defer_s = config.tracking.revisit_defer_s;
  pipeline_options.reject_moving_points = config.tracking.reject_moving_points;
  pipeline_options.near_point_ratio = config.tracking.near_point_ratio;
  pipeline_options.max_mapping_lag_keyframes = config.tracking.replay_mapping_lag_keyframes;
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
  SlotRing ring(kPrefetchPairs);
  // Pre-size every slot's images, so the loaders decode in place from the first pair on.
  const int raw_type = BytesPerPixel(reader.pixel_format()) == 1 ? CV_8UC1 : CV_8UC3;
  for (size_t k = 0; k < ring.size(); ++k) {
    for (cv::Mat& m : ring[k].raw) m.create(reader.height(), reader.width(), raw_type);
  }
  const auto start = Clock::now();
  const int64_t t0_ns = reader.frames().empty() ? 0 : reader.frames()[0].time_ns;
  std::atomic<pid_t> loader_tids[2] = {0, 0};
  auto load = [&](int camera) {
    loader_tids[camera] = static_cast<pid_t>(syscall(SYS_gettid));
    DatasetReader::ImageScratch scratch;
    for (size_t i = 0; i < total; ++i) {
      Slot* slot = nullptr;
      if (!ring.WaitWritable(i, camera, &slot)) return;
      const size_t frame = i % lap_frames;
      const int64_t t_ns =
          reader.frames()[frame].time_ns + static_cast<int64_t>(i / lap_frames) * lap_ns;
      if (camera == 0) {
        slot->frame = frame;
        slot->t_ns = t_ns;
      }
      if (options.realtime) {
        std::this_thread::sleep_until(start + std::chrono::nanoseconds(t_ns - t0_ns));
      }
      const auto a = Clock::now();
      const int64_t a_cpu = ThreadCpuNs();
      slot->ok[camera] =
          reader.ReadImage(frame, camera, &slot->raw[camera], &scratch, &slot->error[camera]);
      const auto b = Clock::now();
      const int64_t b_cpu = ThreadCpuNs();
      if (slot->ok[camera]) {
        const cv::Mat* gray = &slot->raw[camera];
        if (reader.pixel_format() != PixelFormat::kMono8) {  // colour, or a Bayer mosaic
          const cv::Mat& raw = slot->raw[camera];
          ToGrey(Image::Wrap(raw.data, raw.cols, raw.rows, static_cast<int>(raw.step[0]),
                             reader.pixel_format(), nullptr),
                 &slot->gray[camera]);
          gray = &slot->gray[camera];
        }
        rectifier.Rectify(camera, *gray, &slot->rectified[camera], RectifiedResolution::kTracking);
      }
      slot->decode_ms[camera] = static_cast<float>(Ms(a, b));
      slot->rectify_ms[camera] = static_cast<float>(Ms(b, Clock::now()));
      slot->decode_cpu_ns[camera] = b_cpu - a_cpu;
      slot->rectify_cpu_ns[camera] = ThreadCpuNs() - b_cpu;
      ring.MarkWritten(i, camera);
    }
  };
  std::thread loaders[2] = {std::thread(load, 0), std::thread(load, 1)};

  DurationHistogram decode_ms, rectify_ms, features_ms, track_ms, frame_ms;
  int64_t decode_cpu_ns = 0, rectify_cpu_ns = 0, tracking_cpu_ns = 0;
  int64_t frames_processed = 0;
  auto last_progress = Clock::now();
  auto sample_memory = [&] {
    MemorySample m;
    m.frame = stats->frames_in;
    m.rss_mb = CurrentRssMb();
    m.keyframes_created = slam.tracker().stats().keyframes_created;
    m.keyframes_culled = slam.mapper().Stats().keyframes_culled;
    std::lock_guard lock(slam.map().mutex());
    m.keyframes = static_cast<int64_t>(slam.map().NumKeyframes());
    m.map_points = static_cast<int64_t>(slam.map().NumPoints());
    stats->memory.push_back(m);
  };
  const double process_cpu_start_s = ProcessCpuS();
  for (size_t i = 0; i < total; ++i) {
    Slot* slot_ptr = nullptr;
    if (!ring.WaitReadable(i, &slot_ptr)) break;
    Slot& slot = *slot_ptr;
    ++stats->frames_in;
    if (options.memory_sample_interval > 0 &&
        stats->frames_in % options.memory_sample_interval == 0) {
      sample_memory();
    }
    if (!slot.ok[0] || !slot.ok[1]) {
      std::cerr << "fathom replay: skipping pair " << slot.frame << ": "
                << slot.error[slot.ok[0] ? 1 : 0] << "\n";
      ring.Release(i);
      continue;
    }
    const auto a = Clock::now();
    const int64_t a_cpu = ThreadCpuNs();
    const FrameReport& report =
        pipeline->ProcessRectified(slot.rectified[0], slot.rectified[1], slot.t_ns);
    tracking_cpu_ns += ThreadCpuNs() - a_cpu;
    const auto c = Clock::now();
    ReplayFrame frame;
    frame.index = static_cast<int64_t>(i);
    frame.t_ns = slot.t_ns;
    frame.report = &report;
    frame.world_from_cam0 = pipeline->WorldFromCam0(report);
    frame.left = &slot.rectified[0];
    frame.right = &slot.rectified[1];
    frame.raw_left = &slot.raw[0];
    frame.raw_right = &slot.raw[1];
    frame.raw_format = reader.pixel_format();
    for (ReplaySink* sink : sinks) sink->OnFrame(frame);
    // Per pair, the work of both images (they are decoded and rectified on two threads at once).
    decode_ms.Add(slot.decode_ms[0] + slot.decode_ms[1]);
    rectify_ms.Add(slot.rectify_ms[0] + slot.rectify_ms[1]);
    decode_cpu_ns += slot.decode_cpu_ns[0] + slot.decode_cpu_ns[1];
    rectify_cpu_ns += slot.rectify_cpu_ns[0] + slot.rectify_cpu_ns[1];
    features_ms.Add(pipeline->timings().features_ms);
    track_ms.Add(pipeline->timings().track_ms);
    // The pair's latency from the start of its decode: the slower camera's load, then tracking.
    frame_ms.Add(
        std::max(slot.decode_ms[0] + slot.rectify_ms[0], slot.decode_ms[1] + slot.rectify_ms[1]) +
        Ms(a, c));
    ++frames_processed;
    ring.Release(i);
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
  ring.Cancel();
  for (std::thread& loader : loaders) loader.join();
  // Every thread's CPU time while they are all alive (local mapping's stops at Finish): the
  // front end's worker and the mapper are "other threads".
  std::vector<ThreadCpu> threads = ThreadCpuTimes();
  std::sort(threads.begin(), threads.end(),
            [](const ThreadCpu& x, const ThreadCpu& y) { return x.tid < y.tid; });
  slam.Finish();
  const double process_cpu_end_s = ProcessCpuS();
  sample_memory();
  stats->wall_s = Ms(start, Clock::now()) / 1000.0;

  const TrackerStats& ts = slam.tracker().stats();
  stats->frames_tracked = ts.frames_tracked;
  stats->times_lost = ts.times_lost;
  stats->keyframes_created = ts.keyframes_created;
  stats->revisits_deferred = ts.revisits_deferred;
  stats->revisits_joined_after_loop = ts.revisits_joined_after_loop;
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
  if (frames_processed > 0) {
    const double per_pair = 1.0 / static_cast<double>(frames_processed);
    CpuPerPair& cpu = stats->cpu;
    cpu.decode_ms = decode_cpu_ns * 1e-6 * per_pair;
    cpu.rectify_ms = rectify_cpu_ns * 1e-6 * per_pair;
    cpu.tracking_thread_ms = tracking_cpu_ns * 1e-6 * per_pair;
    cpu.process_ms = (process_cpu_end_s - process_cpu_start_s) * 1e3 * per_pair;
    const pid_t main_tid = static_cast<pid_t>(syscall(SYS_gettid));
    for (const ThreadCpu& t : threads) {
      if (t.tid == main_tid || t.tid == loader_tids[0] || t.tid == loader_tids[1]) continue;
      cpu.other_threads.push_back({t.name, t.cpu_s * 1e3 * per_pair});
    }
  }
  const LocalMapperStats ms = slam.mapper().Stats();
  stats->mapping_keyframe = Timing(ms.process_ms);
  stats->local_ba = Timing(ms.ba_ms);
  if (const LoopCloser* closer = slam.loop_closer()) CopyLoopStats(closer->Stats(), stats);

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
  // OUT/ate.json when the dataset carries ground truth (replay_ate.h).
  return WriteReplayAte(reader, options.out_dir, lap_frames, &stats->ate_summary, error);
}

// stats.json's "loops" line.
void WriteLoopStats(const ReplayStats& s, std::ostream& o) {
  o << "  \"loops\": {\"enabled\": " << (s.loop_closing ? "true" : "false")
    << ", \"detected\": " << s.loops_detected << ", \"verified\": " << s.loops_verified
    << ", \"rejected_drift\": " << s.loops_rejected_drift
    << ", \"rejected_consistency\": " << s.loops_rejected << ", \"applied\": " << s.loops_applied
    << ", \"corrections\": " << s.loop_corrections
    << ", \"revisits_deferred\": " << s.revisits_deferred
    << ", \"revisits_joined_after_loop\": " << s.revisits_joined_after_loop
    << ", \"last_join_error_before_m\": " << s.loop_join_before_m
    << ", \"last_join_error_after_m\": " << s.loop_join_after_m
    << ", \"per_keyframe_ms\": {\"median\": " << s.loop_keyframe.median_ms
    << ", \"p90\": " << s.loop_keyframe.p90_ms << "}},\n";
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
  o << "  },\n";
  // CPU time per tracked pair: the loaders' decode and rectify (both images), the tracking
  // thread's front end and tracking, every other thread (the front end's right-image worker,
  // local mapping) and the whole process; the process figure bounds pairs/s at cores / it.
  o << "  \"cpu_ms_per_pair\": {\"decode\": " << s.cpu.decode_ms
    << ", \"rectify\": " << s.cpu.rectify_ms
    << ", \"tracking_thread\": " << s.cpu.tracking_thread_ms
    << ", \"process\": " << s.cpu.process_ms << ", \"other_threads\": [";
  for (size_t i = 0; i < s.cpu.other_threads.size(); ++i) {
    o << (i == 0 ? "" : ", ") << "[\"" << s.cpu.other_threads[i].first << "\", "
      << s.cpu.other_threads[i].second << "]";
  }
  o << "]},\n  \"loop_to_frames\": " << options.loop_to_frames << ",\n";
  WriteLoopStats(s, o);
  // [pairs so far, resident MB, keyframes, map points, keyframes created so far, keyframes
  // culled so far], every memory_sample_interval pairs.
  o << "  \"memory\": [";
  for (size_t i = 0; i < s.memory.size(); ++i) {
    const MemorySample& m = s.memory[i];
    o << (i == 0 ? "\n    [" : ",\n    [") << m.frame << ", " << m.rss_mb << ", " << m.keyframes
      << ", " << m.map_points << ", " << m.keyframes_created << ", " << m.keyframes_culled << "]";
  }
  o << (s.memory.empty() ? "]\n}" : "\n  ]\n}");
  return o.str();
}

}  // namespace fathom
