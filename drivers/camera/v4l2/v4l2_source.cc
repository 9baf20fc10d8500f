// StereoSource over two V4L2 capture devices (/dev/videoN): mmap streaming, pairing by the
// drivers' monotonic buffer timestamps, exposure and gain through V4L2 controls.
#include "drivers/camera/capture_stats.h"
#include "drivers/camera/pairing/free_running_assembler.h"
#include "drivers/camera/stereo_source.h"
#include "drivers/camera/v4l2/v4l2_format.h"

#include <errno.h>
#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace fathom {
namespace {

constexpr double kMaxGainDb = 24.0;  // gain_db 0..24 maps onto a control's range

int Xioctl(int fd, unsigned long request, void* arg) {
  int r;
  do {
    r = ioctl(fd, request, arg);
  } while (r == -1 && errno == EINTR);
  return r;
}

std::string Errno() { return std::strerror(errno); }

// One V4L2 capture device with its mmap'ed buffers.
class V4l2Camera {
 public:
  V4l2Camera() = default;
  V4l2Camera(const V4l2Camera&) = delete;
  V4l2Camera& operator=(const V4l2Camera&) = delete;
  ~V4l2Camera() { Close(); }

  int fd() const { return fd_; }
  const std::string& path() const { return path_; }
  int width() const { return width_; }
  int height() const { return height_; }
  int stride() const { return stride_; }
  const V4l2FormatChoice& format() const { return format_; }

  CaptureStatus Open(const std::string& role, const std::string& path,
                     const StereoSourceOptions& options, CameraInfo* info) {
    role_ = role;
    path_ = path;
    fd_ = ::open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) return Fail("cannot open (" + Errno() + ")");
    v4l2_capability cap{};
    if (Xioctl(fd_, VIDIOC_QUERYCAP, &cap) < 0)
      return Fail("is not a V4L2 device (" + Errno() + ")");
    const uint32_t caps =
        (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
    if (!(caps & V4L2_CAP_VIDEO_CAPTURE)) return Fail("is not a single-planar capture device");
    if (!(caps & V4L2_CAP_STREAMING)) return Fail("does not support mmap streaming");
    info->vendor = reinterpret_cast<const char*>(cap.driver);
    info->model = reinterpret_cast<const char*>(cap.card);
    info->serial = reinterpret_cast<const char*>(cap.bus_info);
    info->address = path;
    info->transport = "V4L2";

    std::vector<uint32_t> offered;
    for (uint32_t i = 0;; ++i) {
      v4l2_fmtdesc desc{};
      desc.index = i;
      desc.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      if (Xioctl(fd_, VIDIOC_ENUM_FMT, &desc) < 0) break;
      offered.push_back(desc.pixelformat);
    }
    if (!ChooseV4l2Format(options.pixel_format, offered, &format_)) {
      std::string list;
      for (uint32_t f : offered) list += (list.empty() ? "" : ", ") + FourccName(f);
      return Fail("PixelFormat " + std::string(PixelFormatName(options.pixel_format)) +
                  " is not supported (the device offers " + list + ")");
    }
    v4l2_format fmt{};
    fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (Xioctl(fd_, VIDIOC_G_FMT, &fmt) < 0) return Fail("VIDIOC_G_FMT failed (" + Errno() + ")");
    if (options.width > 0) fmt.fmt.pix.width = options.width;
    if (options.height > 0) fmt.fmt.pix.height = options.height;
    fmt.fmt.pix.pixelformat = format_.fourcc;
    fmt.fmt.pix.field = V4L2_FIELD_NONE;
    if (Xioctl(fd_, VIDIOC_S_FMT, &fmt) < 0) return Fail("VIDIOC_S_FMT failed (" + Errno() + ")");
    if (fmt.fmt.pix.pixelformat != format_.fourcc) {
      return Fail("the driver replaced format " + FourccName(format_.fourcc) + " by " +
                  FourccName(fmt.fmt.pix.pixelformat));
    }
    if ((options.width > 0 && static_cast<int>(fmt.fmt.pix.width) != options.width) ||
        (options.height > 0 && static_cast<int>(fmt.fmt.pix.height) != options.height)) {
      return Fail("size " + std::to_string(options.width) + "x" + std::to_string(options.height) +
                  " is not supported (the driver offers " + std::to_string(fmt.fmt.pix.width) +
                  "x" + std::to_string(fmt.fmt.pix.height) + ")");
    }
    width_ = static_cast<int>(fmt.fmt.pix.width);
    height_ = static_cast<int>(fmt.fmt.pix.height);
    stride_ = static_cast<int>(fmt.fmt.pix.bytesperline);
    image_bytes_ = fmt.fmt.pix.sizeimage;
    info->width = width_;
    info->height = height_;
    info->pixel_format = format_.delivered;

    if (options.rate_hz > 0) {
      v4l2_streamparm parm{};
      parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      parm.parm.capture.timeperframe.numerator = 1000;
      parm.parm.capture.timeperframe.denominator =
          static_cast<uint32_t>(std::lround(options.rate_hz * 1000));
      Xioctl(fd_, VIDIOC_S_PARM, &parm);  // optional: many drivers have a fixed rate
    }
    // Manual exposure and gain, where the device has the controls.
    SetControl(V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL);
    SetControl(V4L2_CID_AUTOGAIN, 0);
    has_exposure_abs_ = QueryControl(V4L2_CID_EXPOSURE_ABSOLUTE, &exposure_range_);
    if (!has_exposure_abs_) has_exposure_raw_ = QueryControl(V4L2_CID_EXPOSURE, &exposure_range_);
    gain_cid_ = V4L2_CID_ANALOGUE_GAIN;
    has_gain_ = QueryControl(gain_cid_, &gain_range_);
    if (!has_gain_) {
      gain_cid_ = V4L2_CID_GAIN;
      has_gain_ = QueryControl(gain_cid_, &gain_range_);
    }
    if (has_exposure_abs_) {
      info->exposure_min_us = exposure_range_.minimum * 100.0;
      info->exposure_max_us = exposure_range_.maximum * 100.0;
    } else if (has_exposure_raw_) {
      info->exposure_min_us = exposure_range_.minimum;
      info->exposure_max_us = exposure_range_.maximum;
    }
    info->gain_max_db = has_gain_ ? kMaxGainDb : 0.0;

    v4l2_requestbuffers req{};
    req.count = static_cast<uint32_t>(
        std::clamp(options.buffers_per_camera, 2, FreeRunningAssembler::kMaxBufferIds));
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    if (Xioctl(fd_, VIDIOC_REQBUFS, &req) < 0 || req.count < 2) {
      return Fail("cannot allocate mmap buffers (" + Errno() + ")");
    }
    for (uint32_t i = 0; i < req.count; ++i) {
      v4l2_buffer buf{};
      buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      buf.memory = V4L2_MEMORY_MMAP;
      buf.index = i;
      if (Xioctl(fd_, VIDIOC_QUERYBUF, &buf) < 0) return Fail("VIDIOC_QUERYBUF failed");
      void* p = mmap(nullptr, buf.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, buf.m.offset);
      if (p == MAP_FAILED) return Fail("mmap of buffer " + std::to_string(i) + " failed");
      maps_.push_back({static_cast<uint8_t*>(p), buf.length});
    }
    return CaptureStatus::Ok();
  }

  void Close() {
    if (fd_ < 0) return;
    StreamOff();
    for (const Map& m : maps_) munmap(m.data, m.length);
    maps_.clear();
    ::close(fd_);
    fd_ = -1;
  }

  bool StreamOn() {
    for (uint32_t i = 0; i < maps_.size(); ++i) {
      if (!Queue(i)) return false;
    }
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    streaming_ = Xioctl(fd_, VIDIOC_STREAMON, &type) == 0;
    return streaming_;
  }

  void StreamOff() {
    if (!streaming_) return;
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    Xioctl(fd_, VIDIOC_STREAMOFF, &type);  // also takes back every queued buffer
    streaming_ = false;
  }

  bool Queue(uint32_t index) {
    v4l2_buffer buf{};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    buf.index = index;
    return Xioctl(fd_, VIDIOC_QBUF, &buf) == 0;
  }

  // 1: got a buffer in *view; 0: none ready; -1: device error (gone).
  int Dequeue(StereoSide side, CameraBufferView* view) {
    v4l2_buffer buf{};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    if (Xioctl(fd_, VIDIOC_DQBUF, &buf) < 0) return errno == EAGAIN ? 0 : -1;
    view->side = side;
    view->id = buf.index;
    view->t_ns = static_cast<int64_t>(buf.timestamp.tv_sec) * 1'000'000'000 +
                 static_cast<int64_t>(buf.timestamp.tv_usec) * 1000;
    view->data = maps_[buf.index].data;
    view->stride = stride_;
    view->exposure_us = -1.0;  // V4L2 has no per-buffer exposure metadata
    view->gain_db = -1.0;
    // bytesused 0: drivers that do not fill it in.
    view->complete =
        !(buf.flags & V4L2_BUF_FLAG_ERROR) && (buf.bytesused == 0 || buf.bytesused >= image_bytes_);
    return 1;
  }

  // Applies exposure and gain where the device has the controls; returns what was applied.
  void ApplySettings(double exposure_us, double gain_db, double* applied_us, double* applied_db) {
    *applied_us = exposure_us;
    *applied_db = gain_db;
    if (has_exposure_abs_) {
      const int32_t v = ExposureAbsoluteValue(exposure_us, exposure_range_);
      SetControl(V4L2_CID_EXPOSURE_ABSOLUTE, v);
      *applied_us = v * 100.0;
    } else if (has_exposure_raw_) {
      const int32_t v = ExposureLinesValue(exposure_us, 1.0, exposure_range_);
      SetControl(V4L2_CID_EXPOSURE, v);
      *applied_us = v;
    }
    if (has_gain_) {
      const int32_t v = GainValue(gain_db, kMaxGainDb, gain_range_);
      SetControl(gain_cid_, v);
      *applied_db = GainDbOfValue(v, kMaxGainDb, gain_range_);
    }
  }

 private:
  struct Map {
    uint8_t* data;
    size_t length;
  };

  CaptureStatus Fail(const std::string& what) {
    const std::string message = role_ + " camera '" + path_ + "': " + what;
    Close();
    return CaptureStatus::Error(CaptureErrorCode::kError, message);
  }

  bool QueryControl(uint32_t id, V4l2ControlRange* range) {
    v4l2_queryctrl q{};
    q.id = id;
    if (Xioctl(fd_, VIDIOC_QUERYCTRL, &q) < 0 || (q.flags & V4L2_CTRL_FLAG_DISABLED)) return false;
    *range = {q.minimum, q.maximum, q.step};
    return true;
  }

  void SetControl(uint32_t id, int32_t value) {
    v4l2_control c{};
    c.id = id;
    c.value = value;
    Xioctl(fd_, VIDIOC_S_CTRL, &c);  // absent controls are fine: the device decides
  }

  std::string role_;
  std::string path_;
  int fd_ = -1;
  bool streaming_ = false;
  int width_ = 0, height_ = 0, stride_ = 0;
  uint32_t image_bytes_ = 0;
  V4l2FormatChoice format_;
  std::vector<Map> maps_;
  bool has_exposure_abs_ = false, has_exposure_raw_ = false, has_gain_ = false;
  uint32_t gain_cid_ = 0;
  V4l2ControlRange exposure_range_, gain_range_;
};

class V4l2StereoSource : public StereoSource {
 public:
  ~V4l2StereoSource() override { Stop(); }

  CaptureStatus Open(const StereoSourceOptions& options) override {
    Stop();
    options_ = options;
    stats_.Reset();
    std::array<CameraInfo, 2> infos;
    CaptureStatus status = cameras_[0].Open("left", options.left_id, options, &infos[0]);
    if (!status.ok()) return status;
    status = cameras_[1].Open("right", options.right_id, options, &infos[1]);
    if (!status.ok()) {
      cameras_[0].Close();
      return status;
    }
    if (cameras_[0].width() != cameras_[1].width() ||
        cameras_[0].height() != cameras_[1].height() ||
        cameras_[0].format().fourcc != cameras_[1].format().fourcc) {
      const std::string message =
          "right camera '" + options.right_id + "': delivers " +
          std::to_string(cameras_[1].width()) + "x" + std::to_string(cameras_[1].height()) + " " +
          FourccName(cameras_[1].format().fourcc) + " but the left delivers " +
          std::to_string(cameras_[0].width()) + "x" + std::to_string(cameras_[0].height()) + " " +
          FourccName(cameras_[0].format().fourcc) + "; set cameras.width/height";
      cameras_[0].Close();
      cameras_[1].Close();
      return CaptureStatus::Error(CaptureErrorCode::kError, message);
    }
    {
      std::lock_guard lock(info_mutex_);
      infos_ = infos;
    }
    FreeRunningAssembler::Options a;
    a.width = cameras_[0].width();
    a.height = cameras_[0].height();
    a.format = cameras_[0].format().delivered;
    a.layout = cameras_[0].format().layout;
    // Half a frame period (or 5 ms when the rate is free): free-running cameras are paired
    // with the closest frame of the other.
    a.tolerance_ns =
        options.rate_hz > 0 ? static_cast<int64_t>(0.5e9 / options.rate_hz) - 1 : 5'000'000;
    a.max_pending = std::max(1, std::min(options.buffers_per_camera - 2, 4));
    a.pool_buffers = options.buffers_per_camera;
    a.settle_pairs = 2;
    assembler_ = std::make_unique<FreeRunningAssembler>(a, &stats_);
    requested_exposure_us_ = options.exposure_us;
    requested_gain_db_ = options.gain_db;
    settings_dirty_ = true;
    return CaptureStatus::Ok();
  }

  CaptureStatus Start() override {
    if (!assembler_) return CaptureStatus::Error(CaptureErrorCode::kError, "v4l2: not open");
    if (running_) return CaptureStatus::Ok();
    for (int i = 0; i < 2; ++i) {
      if (!cameras_[i].StreamOn()) {
        cameras_[0].StreamOff();
        cameras_[1].StreamOff();
        return CaptureStatus::Error(CaptureErrorCode::kError,
                                    std::string(i == 0 ? "left" : "right") + " camera '" +
                                        cameras_[i].path() + "': VIDIOC_STREAMON failed (" +
                                        Errno() + ")");
      }
    }
    assembler_->Reopen();
    gone_ = false;
    running_ = true;
    thread_ = std::thread([this] { Run(); });
    return CaptureStatus::Ok();
  }

  void Stop() override {
    if (!running_.exchange(false)) return;
    if (thread_.joinable()) thread_.join();
    FreeRunningAssembler::Released released;
    assembler_->Flush(&released);  // STREAMOFF takes the buffers back anyway
    assembler_->Close();
    cameras_[0].StreamOff();
    cameras_[1].StreamOff();
  }

  CaptureStatus NextPair(std::chrono::milliseconds timeout, StereoFrame* frame) override {
    if (!assembler_) return CaptureStatus::Error(CaptureErrorCode::kError, "v4l2: not open");
    if (assembler_->NextPair(timeout, frame)) return CaptureStatus::Ok();
    if (gone_) {
      return CaptureStatus::Error(CaptureErrorCode::kDisconnected,
                                  "a V4L2 camera stopped responding (unplugged?)");
    }
    if (!running_) return CaptureStatus::Error(CaptureErrorCode::kEndOfStream, "");
    stats_.AddTimeout();
    return CaptureStatus::Error(CaptureErrorCode::kTimeout, "");
  }

  void SetExposure(double exposure_us) override {
    requested_exposure_us_ = exposure_us;
    settings_dirty_ = true;
  }
  void SetGain(double gain_db) override {
    requested_gain_db_ = gain_db;
    settings_dirty_ = true;
  }

  std::array<CameraInfo, 2> cameras() const override {
    std::lock_guard lock(info_mutex_);
    return infos_;
  }
  CaptureCounters Counters() const override { return stats_.Snapshot(); }
  std::string_view backend() const override { return "v4l2"; }

 private:
  void Run() {
    pollfd fds[2] = {{cameras_[0].fd(), POLLIN, 0}, {cameras_[1].fd(), POLLIN, 0}};
    FreeRunningAssembler::Released released;
    const int64_t stale_ns = std::max<int64_t>(
        200'000'000, options_.rate_hz > 0 ? static_cast<int64_t>(3e9 / options_.rate_hz) : 0);
    while (running_) {
      if (settings_dirty_.exchange(false)) {
        double us = 0, db = 0;
        cameras_[0].ApplySettings(requested_exposure_us_, requested_gain_db_, &us, &db);
        cameras_[1].ApplySettings(requested_exposure_us_, requested_gain_db_, &us, &db);
        assembler_->SettingsApplied(us, db);
      }
      const int ready = poll(fds, 2, 100);
      if (ready < 0 && errno != EINTR) break;
      for (int i = 0; i < 2; ++i) {
        if (fds[i].revents & (POLLERR | POLLHUP | POLLNVAL)) {
          // An unplugged UVC camera reports POLLERR; V4L2 cannot reopen a vanished node under
          // the same buffers, so the source reports the loss and the owner reopens it.
          if (!gone_) stats_.AddDisconnect();
          gone_ = true;
          running_ = false;
          assembler_->Close();
          return;
        }
        if (!(fds[i].revents & POLLIN)) continue;
        CameraBufferView view;
        while (cameras_[i].Dequeue(i == 0 ? StereoSide::kLeft : StereoSide::kRight, &view) == 1) {
          assembler_->OnBuffer(view, MonotonicNowNs(), &released);
          Requeue(released);
        }
      }
      assembler_->ReleaseOlderThan(MonotonicNowNs() - stale_ns, &released);
      Requeue(released);
    }
  }

  void Requeue(const FreeRunningAssembler::Released& released) {
    for (int k = 0; k < released.count; ++k) {
      cameras_[static_cast<int>(released.buffers[k].side)].Queue(released.buffers[k].id);
    }
  }

  StereoSourceOptions options_;
  V4l2Camera cameras_[2];
  CaptureStats stats_;
  std::unique_ptr<FreeRunningAssembler> assembler_;
  mutable std::mutex info_mutex_;
  std::array<CameraInfo, 2> infos_;
  std::atomic<double> requested_exposure_us_{0.0};
  std::atomic<double> requested_gain_db_{0.0};
  std::atomic<bool> settings_dirty_{false};
  std::atomic<bool> running_{false};
  std::atomic<bool> gone_{false};
  std::thread thread_;
};

}  // namespace

std::unique_ptr<StereoSource> NewV4l2StereoSource() { return std::make_unique<V4l2StereoSource>(); }

}  // namespace fathom
