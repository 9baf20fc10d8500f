// SurveyWriter: writes a survey folder on its own thread behind bounded queues, crash-safely.
#pragma once

#include "firmware/survey/sparse_filter.h"
#include "firmware/survey/survey_format.h"
#include "firmware/survey/survey_lock.h"
#include "firmware/survey/survey_poses.h"
#include "slam/base/image.h"
#include "slam/camera/rig.h"

#include <nlohmann/json.hpp>
#include <opencv2/core/mat.hpp>

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <span>
#include <string>
#include <thread>
#include <vector>

namespace fathom {

struct SurveyWriterOptions {
  // Queue capacities. Pairs hold two full images each (copied into preallocated slots, so a
  // camera's buffer is never held); rows are small.
  int pair_slots = 4;
  int row_capacity = 2048;
  int observation_capacity_per_pair = 8192;
  int png_compression = 1;  // 0..9; 1 is fast and still lossless
  double trajectory_fsync_period_s = 1.0;
  double sparse_checkpoint_period_s = 10.0;
  // Disk space set aside at Open (the file .reserve in the folder) and given back when saving
  // stops or the survey closes, so survey.json can still say why on a full disk.
  uint64_t reserve_bytes = 512 * 1024;
  // Which map points sparse.ply holds (the whole map goes to sparse_map.ply).
  SparseFilterOptions sparse_filter;
  // Tests: the writer fails with ENOSPC once this many bytes have been written (0 = never).
  uint64_t fail_after_bytes = 0;
};

// What the survey is, written into survey.json at open.
struct SurveyInfo {
  std::string software;  // "fathom 0.1.0"; empty: this build's version
  RigCalibration rig;
  nlohmann::json config;          // the daemon's configuration snapshot
  std::string name;               // survey name (the folder's), informational
  bool clock_from_phone = false;  // the device had no synchronised clock
};

// Counters and health, readable from any thread.
struct SurveyWriterStatus {
  uint64_t frames_written = 0;
  uint64_t pairs_queued = 0;
  uint64_t pairs_written = 0;
  uint64_t pairs_dropped = 0;  // queue full, or saving stopped
  uint64_t rows_dropped = 0;
  uint64_t bytes_written = 0;
  bool saving_stopped = false;  // a write failed (disk full...); see `warning`
  std::string warning;
  int pairs_in_queue = 0;
};

// Writes one survey folder. Open() creates it (survey.json, calibration.yaml, CSV headers);
// AddFrame/SavePair/SetMapPoints are called from the tracking thread and never block on I/O:
// when a queue is full the item is dropped and counted. A writer thread does all the I/O.
//
// Crash safety: images are written to a temporary name, fsync'ed and renamed; a pair's row is
// appended to images.csv (and fsync'ed) only after both images are durable, so after a kill at
// any moment every listed image exists and at most the pair in flight is lost. CSVs are
// append-only (a torn last line is tolerated by every reader); survey.json and sparse.ply are
// replaced by write-then-rename. When a write fails (disk full) saving stops with a warning;
// the calls keep returning at once so tracking goes on.
class SurveyWriter {
 public:
  static constexpr const char* kReserveFile = ".reserve";
  explicit SurveyWriter(const SurveyWriterOptions& options = {});
  ~SurveyWriter();  // closes the survey if still open
  SurveyWriter(const SurveyWriter&) = delete;
  SurveyWriter& operator=(const SurveyWriter&) = delete;

  // Creates `dir` (which must not exist or be empty), locks it (SurveyLock) and starts the
  // writer thread.
  bool Open(const std::string& dir, const SurveyInfo& info, std::string* error);
  // Drains the queues, writes sparse.ply and the final survey.json, joins the thread.
  // `summary` is merged into survey.json's "summary". With `corrections` (the map's final
  // estimate of each frame, survey_poses.h), trajectory.csv, trajectory.tum and images.csv are
  // then rewritten (write-then-rename) with the corrected poses, and survey.json's summary says
  // how many rows moved and by how much at most (`poses_corrected`).
  void Close(const nlohmann::json& summary = nlohmann::json::object(),
             const PoseCorrections* corrections = nullptr);
  bool is_open() const { return open_; }

  // One tracked frame for trajectory.csv/.tum. False when dropped.
  bool AddFrame(const TrajectoryRow& row);
  // A pair to save: pixels are copied now (no allocation once the slots have the size).
  // `row` gives the poses; its image paths are filled in here. Observations of map points in
  // these images go to observations.csv. False when dropped (queue full or saving stopped).
  bool SavePair(const Image& left, const Image& right, const ImageRow& row,
                std::span<const Observation> observations = {});
  // Blocks until SavePair would find a free slot (or saving stopped / the survey closed). For
  // offline writers (`fathom replay`) that must not drop pairs; never call it from fathomd's
  // tracking thread. False when no slot will come (saving stopped or not open).
  bool WaitForPairSlot();
  // The latest map for sparse.ply (checkpointed periodically and at Close).
  void SetMapPoints(std::vector<SparsePoint> points);

  SurveyWriterStatus status() const;
  const std::string& dir() const { return dir_; }

 private:
  struct PairSlot {
    Image left, right;
    ImageRow row;
    std::vector<Observation> observations;
  };
  void Run();
  bool WritePair(PairSlot& slot);
  bool WriteRows(const std::vector<TrajectoryRow>& rows);
  bool WriteSparse(const std::vector<SparsePoint>& points);
  bool WriteSurveyJson(bool closed, const nlohmann::json& summary);
  // Close's rewrite of the three pose files; false (saving stopped, the files as they were)
  // when one cannot be read or replaced.
  bool RewritePoses(const PoseCorrections& corrections, PoseCorrectionCount* count);
  bool WriteFileAtomically(const std::string& rel_path, std::string_view data);
  bool WriteAll(int fd, const char* data, size_t size, const std::string& what);
  void StopSaving(const std::string& what, int err);
  void MakeReserve();
  void ReleaseReserve();

  SurveyWriterOptions options_;
  std::string dir_;
  SurveyInfo info_;
  std::atomic<bool> open_{false};
  SurveyLock lock_;  // held while open: `fathom survey check` leaves a live survey alone
  std::string start_utc_;
  int64_t start_wall_ns_ = 0;

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable slot_freed_;  // WaitForPairSlot
  bool stop_ = false;
  std::vector<PairSlot> slots_;
  std::deque<int> free_slots_;  // bounded by pair_slots
  std::deque<int> full_slots_;
  std::vector<TrajectoryRow> rows_;  // pending rows, capacity row_capacity
  std::vector<SparsePoint> pending_points_;
  bool points_dirty_ = false;
  SurveyWriterStatus status_;
  std::atomic<bool> saving_stopped_{false};

  // Writer-thread state.
  std::thread thread_;
  int trajectory_fd_ = -1, tum_fd_ = -1, images_fd_ = -1, observations_fd_ = -1;
  std::vector<uint8_t> png_;
  cv::Mat bgr_;
  std::string text_;
  double path_length_m_ = 0.0;
  bool has_last_position_ = false;
  Eigen::Vector3d last_position_ = Eigen::Vector3d::Zero();
  uint64_t map_points_ = 0;
  SparseTracks tracks_;  // the written pairs' poses and observations, for sparse.ply
  SparseFilterStats sparse_stats_;
};

}  // namespace fathom
