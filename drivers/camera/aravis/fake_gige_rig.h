// FakeGigeRig: two Aravis GigE Vision fake cameras on loopback addresses inside this process,
// each stamping its frames, so tests and benchmarks drive the real Aravis network path.
#pragma once

#include "slam/base/image.h"

#include <array>
#include <atomic>
#include <cstdint>
#include <string>

typedef struct _ArvGvFakeCamera ArvGvFakeCamera;

namespace fathom {

// What the fill pattern writes into the first bytes of every frame (then a ramp).
struct FakeFrameStamp {
  uint32_t magic = 0;        // kFakeFrameMagic
  uint32_t camera = 0;       // 0 or 1
  uint64_t count = 0;        // frames this fake camera has filled since it (re)started
  uint32_t exposure_us = 0;  // ExposureTimeAbs register at fill time
  uint32_t gain_raw = 0;     // GainRaw register at fill time
  // CLOCK_MONOTONIC at fill time (the clock of MonotonicNowNs() and StereoFrame::trigger_time_ns):
  // a fake fills a triggered frame only after the trigger command reached it.
  int64_t fill_ns = 0;
};
inline constexpr uint32_t kFakeFrameMagic = 0x46544d31;  // "FTM1"

// Reads the stamp of a frame from a FakeGigeRig; false if the image carries none.
bool ReadFakeFrameStamp(const Image& image, FakeFrameStamp* stamp);

// Two ArvGvFakeCamera, "left" and "right", by default on 127.0.0.1 and 127.0.0.2 with serials
// FTM-L0 and FTM-R1. Thread-compatible (use from one test thread).
class FakeGigeRig {
 public:
  FakeGigeRig();
  ~FakeGigeRig();
  FakeGigeRig(const FakeGigeRig&) = delete;
  FakeGigeRig& operator=(const FakeGigeRig&) = delete;

  // Makes sure `address` is on lo (adds it as root); false with *why when it cannot.
  static bool EnsureLoopbackAddress(const std::string& address, std::string* why);

  // Starts both fakes; false with *why (address missing, port in use, ...).
  bool Start(std::string* why);
  // Destroys one fake (its sockets close, as if the cable were pulled) / brings it back.
  void Kill(int index);
  bool Restart(int index, std::string* why);
  bool running(int index) const { return cameras_[index] != nullptr; }

  // Fraction of GVSP packets each fake drops (applies to running and restarted fakes).
  void SetLostPacketRatio(double ratio);
  // How often the fakes look for a software trigger (Aravis' default is 25 Hz).
  void SetTriggerPollHz(double hz);
  // Writes the GigE Vision bootstrap "User-defined Name" (at most 15 characters) of a running
  // fake, the way a user names a camera with its vendor's tool.
  bool SetUserName(int index, const std::string& name);
  uint64_t frames_filled(int index) const { return counters_[index].count.load(); }
  // Fault injection: the running fake `index` ignores its next `count` software-trigger
  // commands, as a busy camera does with a trigger it gets while still exposing: the command
  // is acknowledged on the wire, but no frame is taken and the frame id does not advance.
  void IgnoreNextTriggers(int index, int count);
  // Trigger commands ignored so far by fake `index` (since Start or Restart).
  uint64_t triggers_ignored(int index) const { return counters_[index].ignored.load(); }

  std::string address(int index) const { return addresses_[index]; }
  std::string serial(int index) const { return serials_[index]; }

  struct Counter {
    std::atomic<uint64_t> count{0};
    uint32_t camera = 0;
    std::atomic<int> ignore_next{0};  // trigger commands still to ignore
    std::atomic<uint64_t> ignored{0};
  };

 private:
  bool StartOne(int index, std::string* why);
  std::array<std::string, 2> addresses_ = {"127.0.0.1", "127.0.0.2"};
  std::array<std::string, 2> serials_ = {"FTM-L0", "FTM-R1"};
  std::array<ArvGvFakeCamera*, 2> cameras_ = {nullptr, nullptr};
  std::array<Counter, 2> counters_;
  double lost_ratio_ = 0.0;
  double trigger_poll_hz_ = 1000.0;
};

}  // namespace fathom
