// SurveyWriter: writes a survey folder on its own thread behind bounded queues, crash-safely.
#include "firmware/survey/survey_writer.h"

#include "drivers/camera/stereo_source.h"
#include "firmware/survey/survey_checksums.h"
#include "slam/camera/rig_io.h"

#include <fcntl.h>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cinttypes>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <thread>

#ifndef FATHOM_VERSION_STRING
#define FATHOM_VERSION_STRING "unknown"
#endif

namespace fathom {
namespace {

std::string UtcNow() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buffer[32];
  std::strftime(buffer, sizeof(buffer), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buffer;
}

double MonotonicS() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void FsyncDir(const std::string& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

void CloseFd(int* fd) {
  if (*fd >= 0) ::close(*fd);
  *fd = -1;
}

// open(2) for writing; out of file descriptors (EMFILE, ENFILE: another part of the process,
// e.g. a flood of viewers, holds them for a moment) it waits and tries again for a while
// instead of failing: saving must not stop for good because the web server was busy.
constexpr double kFdWaitS = 10.0;
int OpenForWrite(const std::string& path, int flags) {
  const double give_up_s = MonotonicS() + kFdWaitS;
  while (true) {
    const int fd = ::open(path.c_str(), flags | O_WRONLY | O_CREAT | O_CLOEXEC, 0644);
    if (fd >= 0 || (errno != EMFILE && errno != ENFILE) || MonotonicS() > give_up_s) return fd;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

}  // namespace

SurveyWriter::SurveyWriter(const SurveyWriterOptions& options) : options_(options) {
  slots_.resize(std::max(1, options_.pair_slots));
  for (PairSlot& slot : slots_) {
    slot.observations.reserve(options_.observation_capacity_per_pair);
  }
  rows_.reserve(options_.row_capacity);
}

SurveyWriter::~SurveyWriter() {
  if (open_) Close();
}

bool SurveyWriter::WriteAll(int fd, const char* data, size_t size, const std::string& what) {
  size_t limit = size;
  bool inject = false;
  if (options_.fail_after_bytes > 0) {
    const uint64_t done = status_.bytes_written;  // writer thread only writes this field
    if (done + size > options_.fail_after_bytes) {
      limit = options_.fail_after_bytes > done ? options_.fail_after_bytes - done : 0;
      inject = true;
    }
  }
  size_t written = 0;
  while (written < limit) {
    const ssize_t n = ::write(fd, data + written, limit - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      StopSaving(what, errno);
      return false;
    }
    written += static_cast<size_t>(n);
    std::lock_guard<std::mutex> lock(mutex_);
    status_.bytes_written += static_cast<uint64_t>(n);
  }
  if (inject) {
    StopSaving(what, ENOSPC);
    return false;
  }
  return true;
}

void SurveyWriter::StopSaving(const std::string& what, int err) {
  if (saving_stopped_.exchange(true)) return;
  const std::string warning = "survey " + dir_ + ": writing " + what + " failed (" +
                              std::strerror(err) + "); saving stopped, tracking continues";
  spdlog::warn("{}", warning);
  std::lock_guard<std::mutex> lock(mutex_);
  status_.saving_stopped = true;
  status_.warning = warning;
  slot_freed_.notify_all();
}

bool SurveyWriter::WriteFileAtomically(const std::string& rel_path, std::string_view data) {
  const std::string path = dir_ + "/" + rel_path;
  const std::string tmp = path + ".tmp";
  const int fd = OpenForWrite(tmp, O_TRUNC);
  if (fd < 0) {
    StopSaving(rel_path, errno);
    return false;
  }
  bool ok = WriteAll(fd, data.data(), data.size(), rel_path);
  if (ok && ::fsync(fd) != 0) {
    StopSaving(rel_path, errno);
    ok = false;
  }
  ::close(fd);
  if (!ok) {
    ::unlink(tmp.c_str());
    return false;
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    StopSaving(rel_path, errno);
    return false;
  }
  FsyncDir(std::filesystem::path(path).parent_path().string());
  return true;
}

bool SurveyWriter::Open(const std::string& dir, const SurveyInfo& info, std::string* error) {
  auto fail = [&](const std::string& message) {
    if (error) *error = message;
    lock_.Unlock();
    return false;
  };
  if (open_) {  // not through fail(): the open survey keeps its lock
    if (error) *error = "survey writer: already open on " + dir_;
    return false;
  }
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_empty(dir, ec)) {
    return fail(dir + ": the survey folder exists and is not empty; choose a new folder");
  }
  fs::create_directories(fs::path(dir) / kLeftDir, ec);
  if (!ec) fs::create_directories(fs::path(dir) / kRightDir, ec);
  if (ec) return fail(dir + ": cannot create the survey folder: " + ec.message());
  bool busy = false;
  std::string lock_error;
  if (!lock_.TryLock(dir, &busy, &lock_error)) {
    return fail(busy ? dir + ": another process is writing this survey" : lock_error);
  }

  dir_ = dir;
  info_ = info;
  if (info_.software.empty()) info_.software = std::string("fathom ") + FATHOM_VERSION_STRING;
  start_utc_ = UtcNow();
  status_ = {};
  saving_stopped_ = false;
  stop_ = false;
  path_length_m_ = 0.0;
  has_last_position_ = false;
  tracks_.Clear();
  free_slots_.clear();
  full_slots_.clear();
  for (int i = 0; i < static_cast<int>(slots_.size()); ++i) free_slots_.push_back(i);

  if (!WriteFileAtomically(kCalibrationYaml, RigYamlString(info_.rig)) ||
      !WriteFileAtomically(kSparsePly, SparsePlyString({})) ||
      !WriteFileAtomically(kSparseMapPly, SparsePlyString({})) ||
      !WriteSurveyJson(false, nlohmann::json::object())) {
    return fail(dir + ": cannot write the survey's first files: " + status_.warning);
  }
  struct Csv {
    int* fd;
    const char* name;
    std::string_view header;
  };
  const Csv csvs[] = {{&trajectory_fd_, kTrajectoryCsv, TrajectoryCsvHeader()},
                      {&tum_fd_, kTrajectoryTum, ""},
                      {&images_fd_, kImagesCsv, ImagesCsvHeader()},
                      {&observations_fd_, kObservationsCsv, ObservationsCsvHeader()}};
  for (const Csv& csv : csvs) {
    const std::string path = dir_ + "/" + csv.name;
    *csv.fd = OpenForWrite(path, O_APPEND);
    if (*csv.fd < 0) return fail(path + ": cannot create: " + std::strerror(errno));
    if (csv.header.empty()) continue;
    std::string line(csv.header);
    line.push_back('\n');
    if (!WriteAll(*csv.fd, line.data(), line.size(), csv.name) || ::fsync(*csv.fd) != 0) {
      return fail(path + ": cannot write the header: " + status_.warning);
    }
  }
  MakeReserve();
  FsyncDir(dir_);
  open_ = true;
  thread_ = std::thread([this] { Run(); });
  return true;
}

// Room kept on the disk for the last survey.json and sparse.ply: a full disk still gets told
// why saving stopped. Best effort (a disk too full for the reserve has no room to keep).
void SurveyWriter::MakeReserve() {
  const std::string path = dir_ + "/" + kReserveFile;
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) return;
  if (::posix_fallocate(fd, 0, static_cast<off_t>(options_.reserve_bytes)) != 0) {
    ::close(fd);
    ::unlink(path.c_str());
    return;
  }
  ::fsync(fd);
  ::close(fd);
}

void SurveyWriter::ReleaseReserve() { ::unlink((dir_ + "/" + kReserveFile).c_str()); }

bool SurveyWriter::AddFrame(const TrajectoryRow& row) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!open_ || saving_stopped_ || static_cast<int>(rows_.size()) >= options_.row_capacity) {
    ++status_.rows_dropped;
    return false;
  }
  rows_.push_back(row);
  wake_.notify_one();
  return true;
}

bool SurveyWriter::SavePair(const Image& left, const Image& right, const ImageRow& row,
                            std::span<const Observation> observations) {
  int index = -1;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!open_ || saving_stopped_ || free_slots_.empty() || left.empty() || right.empty()) {
      ++status_.pairs_dropped;
      return false;
    }
    index = free_slots_.front();
    free_slots_.pop_front();
  }
  // The slot is ours until it is queued: copy without holding the lock.
  PairSlot& slot = slots_[index];
  auto copy = [](const Image& from, Image* to) {
    if (to->empty() || to->width() != from.width() || to->height() != from.height() ||
        to->format() != from.format()) {
      *to = Image::Allocate(from.width(), from.height(), from.format());
    }
    const size_t row_bytes = static_cast<size_t>(from.width()) * BytesPerPixel(from.format());
    for (int y = 0; y < from.height(); ++y) std::memcpy(to->row(y), from.row(y), row_bytes);
  };
  copy(left, &slot.left);
  copy(right, &slot.right);
  slot.row = row;
  char name[64];
  std::snprintf(name, sizeof(name), "%s/%" PRId64 ".png", kLeftDir, row.t_ns);
  slot.row.left_image = name;
  std::snprintf(name, sizeof(name), "%s/%" PRId64 ".png", kRightDir, row.t_ns);
  slot.row.right_image = name;
  slot.observations.clear();
  const size_t n = std::min(observations.size(), slot.observations.capacity());
  slot.observations.insert(slot.observations.end(), observations.begin(), observations.begin() + n);
  std::lock_guard<std::mutex> lock(mutex_);
  full_slots_.push_back(index);
  ++status_.pairs_queued;
  wake_.notify_one();
  return true;
}

bool SurveyWriter::WaitForPairSlot() {
  std::unique_lock<std::mutex> lock(mutex_);
  slot_freed_.wait(lock, [&] { return !open_ || saving_stopped_ || !free_slots_.empty(); });
  return open_ && !saving_stopped_ && !free_slots_.empty();
}

void SurveyWriter::SetMapPoints(std::vector<SparsePoint> points) {
  std::lock_guard<std::mutex> lock(mutex_);
  pending_points_ = std::move(points);
  points_dirty_ = true;
  wake_.notify_one();
}

SurveyWriterStatus SurveyWriter::status() const {
  std::lock_guard<std::mutex> lock(mutex_);
  SurveyWriterStatus s = status_;
  s.pairs_in_queue = static_cast<int>(full_slots_.size());
  return s;
}

bool SurveyWriter::WriteRows(const std::vector<TrajectoryRow>& rows) {
  text_.clear();
  for (const TrajectoryRow& row : rows) FormatTrajectoryRow(row, &text_);
  if (!WriteAll(trajectory_fd_, text_.data(), text_.size(), kTrajectoryCsv)) return false;
  text_.clear();
  for (const TrajectoryRow& row : rows) {
    FormatTumRow(row.t_ns, row.world_from_cam0, &text_);
    const Eigen::Vector3d p = row.world_from_cam0.translation();
    if (has_last_position_) path_length_m_ += (p - last_position_).norm();
    last_position_ = p;
    has_last_position_ = true;
  }
  if (!WriteAll(tum_fd_, text_.data(), text_.size(), kTrajectoryTum)) return false;
  std::lock_guard<std::mutex> lock(mutex_);
  status_.frames_written += rows.size();
  return true;
}

bool SurveyWriter::WritePair(PairSlot& slot) {
  const std::vector<int> params = {cv::IMWRITE_PNG_COMPRESSION, options_.png_compression};
  const Image* images[2] = {&slot.left, &slot.right};
  const std::string* names[2] = {&slot.row.left_image, &slot.row.right_image};
  for (int i = 0; i < 2; ++i) {
    const Image& image = *images[i];
    bool encoded = false;
    if (image.format() == PixelFormat::kMono8 || image.format() == PixelFormat::kBgr8) {
      encoded = cv::imencode(".png", image.Mat(), png_, params);
    } else {
      ToBgr(image, &bgr_);
      encoded = cv::imencode(".png", bgr_, png_, params);
    }
    if (!encoded) {
      StopSaving(*names[i] + " (PNG encoding)", EINVAL);
      return false;
    }
    const std::string tmp = dir_ + "/" + *names[i] + ".tmp";
    const int fd = OpenForWrite(tmp, O_TRUNC);
    if (fd < 0) {
      StopSaving(*names[i], errno);
      return false;
    }
    bool ok = WriteAll(fd, reinterpret_cast<const char*>(png_.data()), png_.size(), *names[i]);
    if (ok && ::fsync(fd) != 0) {
      StopSaving(*names[i], errno);
      ok = false;
    }
    ::close(fd);
    if (!ok) {
      ::unlink(tmp.c_str());
      return false;
    }
  }
  for (int i = 0; i < 2; ++i) {
    const std::string path = dir_ + "/" + *names[i];
    if (::rename((path + ".tmp").c_str(), path.c_str()) != 0) {
      StopSaving(*names[i], errno);
      return false;
    }
  }
  FsyncDir(dir_ + "/" + kLeftDir);
  FsyncDir(dir_ + "/" + kRightDir);
  // Observations first, then the row that makes the pair part of the survey.
  text_.clear();
  for (Observation obs : slot.observations) {
    obs.t_ns = slot.row.t_ns;
    FormatObservation(obs, &text_);
  }
  if (!WriteAll(observations_fd_, text_.data(), text_.size(), kObservationsCsv)) return false;
  text_.clear();
  FormatImageRow(slot.row, &text_);
  if (!WriteAll(images_fd_, text_.data(), text_.size(), kImagesCsv)) return false;
  ::fdatasync(observations_fd_);
  if (::fdatasync(images_fd_) != 0) {
    StopSaving(kImagesCsv, errno);
    return false;
  }
  tracks_.AddPair(slot.row, slot.observations);
  return true;
}

// The whole map to sparse_map.ply, the points the saved pairs hold well to sparse.ply.
bool SurveyWriter::WriteSparse(const std::vector<SparsePoint>& points) {
  map_points_ = points.size();
  const std::vector<SparsePoint> kept =
      tracks_.Filter(info_.rig, points, options_.sparse_filter, &sparse_stats_);
  return WriteFileAtomically(kSparseMapPly, SparsePlyString(points)) &&
         WriteFileAtomically(kSparsePly, SparsePlyString(kept));
}

bool SurveyWriter::WriteSurveyJson(bool closed, const nlohmann::json& summary) {
  nlohmann::json j;
  j["format"] = "fathom-survey";
  j["format_version"] = kSurveyFormatVersion;
  j["software"] = info_.software;
  j["name"] = info_.name;
  j["start_utc"] = start_utc_;
  j["end_utc"] = closed ? nlohmann::json(UtcNow()) : nlohmann::json(nullptr);
  j["closed"] = closed;
  j["clock_from_phone"] = info_.clock_from_phone;
  j["config"] = info_.config.is_null() ? nlohmann::json::object() : info_.config;
  j["calibration_yaml"] = RigYamlString(info_.rig);
  nlohmann::json s = nlohmann::json::object();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    s["frames"] = status_.frames_written;
    s["pairs_saved"] = status_.pairs_written;
    s["pairs_dropped"] = status_.pairs_dropped;
    s["rows_dropped"] = status_.rows_dropped;
    s["saving_stopped"] = status_.saving_stopped;
    s["warning"] = status_.warning;
  }
  s["path_length_m"] = path_length_m_;
  s["map_points"] = map_points_;
  s["sparse_points"] = sparse_stats_.kept;
  s["sparse_filter"] = {{"unobserved", sparse_stats_.unobserved},
                        {"few_pairs", sparse_stats_.few_pairs},
                        {"low_parallax", sparse_stats_.low_parallax},
                        {"failed", sparse_stats_.failed}};
  if (summary.is_object()) s.update(summary);
  j["summary"] = s;
  return WriteFileAtomically(kSurveyJson, j.dump(2) + "\n");
}

void SurveyWriter::Run() {
  std::vector<TrajectoryRow> rows;
  rows.reserve(options_.row_capacity);
  std::vector<SparsePoint> points;
  double last_fsync_s = MonotonicS();
  double last_sparse_s = MonotonicS();
  bool trajectory_dirty = false;
  bool stop_recorded = false;
  while (true) {
    int slot = -1;
    bool write_points = false;
    bool stopping = false;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait_for(lock, std::chrono::milliseconds(250), [&] {
        return stop_ || !rows_.empty() || !full_slots_.empty() ||
               (points_dirty_ &&
                MonotonicS() - last_sparse_s >= options_.sparse_checkpoint_period_s);
      });
      rows.swap(rows_);
      if (!full_slots_.empty()) {
        slot = full_slots_.front();
        full_slots_.pop_front();
      }
      if (points_dirty_ &&
          (stop_ || MonotonicS() - last_sparse_s >= options_.sparse_checkpoint_period_s)) {
        points.swap(pending_points_);
        points_dirty_ = false;
        write_points = true;
      }
      stopping = stop_ && rows_.empty() && full_slots_.empty() && slot < 0;
    }
    const bool stopped = saving_stopped_;
    if (!rows.empty()) {
      if (!stopped && WriteRows(rows)) {
        trajectory_dirty = true;
      } else {
        std::lock_guard<std::mutex> lock(mutex_);
        status_.rows_dropped += rows.size();
      }
      rows.clear();
    }
    if (slot >= 0) {
      const bool ok = !saving_stopped_ && WritePair(slots_[slot]);
      std::lock_guard<std::mutex> lock(mutex_);
      ok ? ++status_.pairs_written : ++status_.pairs_dropped;
      free_slots_.push_back(slot);
      slot_freed_.notify_all();
    }
    if (trajectory_dirty &&
        (stopping || MonotonicS() - last_fsync_s >= options_.trajectory_fsync_period_s)) {
      ::fdatasync(trajectory_fd_);
      ::fdatasync(tum_fd_);
      trajectory_dirty = false;
      last_fsync_s = MonotonicS();
    }
    if (write_points) {
      if (!saving_stopped_) WriteSparse(points);
      last_sparse_s = MonotonicS();
    }
    if (saving_stopped_ && !stop_recorded) {
      // The folder says at once why saving stopped, not only at Close: the reserve makes room
      // for survey.json on a full disk.
      stop_recorded = true;
      ReleaseReserve();
      WriteSurveyJson(false, nlohmann::json::object());
    }
    if (stopping) break;
  }
}

bool SurveyWriter::RewritePoses(const PoseCorrections& corrections, PoseCorrectionCount* count) {
  using Transform = std::string (*)(std::string_view, const PoseCorrections&, PoseCorrectionCount*);
  const std::pair<const char*, Transform> files[] = {{kTrajectoryCsv, &CorrectTrajectoryCsv},
                                                     {kTrajectoryTum, &CorrectTrajectoryTum},
                                                     {kImagesCsv, &CorrectImagesCsv}};
  for (const auto& [name, transform] : files) {
    std::ifstream in(dir_ + "/" + name, std::ios::binary);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (!in && !in.eof()) {
      StopSaving(name, EIO);
      return false;
    }
    if (!WriteFileAtomically(name, transform(text, corrections, count))) return false;
  }
  return true;
}

void SurveyWriter::Close(const nlohmann::json& summary, const PoseCorrections* corrections) {
  if (!open_) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
    wake_.notify_one();
  }
  thread_.join();
  open_ = false;
  ::fsync(trajectory_fd_);
  ::fsync(tum_fd_);
  ::fsync(images_fd_);
  ::fsync(observations_fd_);
  CloseFd(&trajectory_fd_);
  CloseFd(&tum_fd_);
  CloseFd(&images_fd_);
  CloseFd(&observations_fd_);
  nlohmann::json final_summary = summary;
  if (corrections != nullptr && !corrections->empty() && !status().saving_stopped) {
    PoseCorrectionCount count;
    const bool ok = RewritePoses(*corrections, &count);
    final_summary["poses_corrected"] = {
        {"rows", count.rows}, {"max_shift_m", count.max_shift_m}, {"complete", ok}};
  }
  // survey.json is written even after a failure (it replaces the old one atomically or not
  // at all), so the folder says why saving stopped.
  ReleaseReserve();
  WriteSurveyJson(true, final_summary);
  // Last: the checksums of everything above (docs/formats.md, "SHA256SUMS").
  std::string error;
  if (!WriteSurveyChecksums(dir_, &error)) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (status_.warning.empty()) status_.warning = error;
  }
  lock_.Unlock();
}

}  // namespace fathom
