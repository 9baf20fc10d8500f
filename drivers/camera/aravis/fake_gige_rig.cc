// FakeGigeRig: in-process ArvGvFakeCamera pair with a stamping fill pattern.
#include "drivers/camera/aravis/fake_gige_rig.h"

#include <arpa/inet.h>
#include <arv.h>
#include <ifaddrs.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <ctime>

namespace fathom {
namespace {

void FillStamped(ArvBuffer* buffer, void* data, guint32 exposure_us, guint32 gain,
                 ArvPixelFormat format) {
  auto* counter = static_cast<FakeGigeRig::Counter*>(data);
  // arv_buffer_get_data reports size 0 here, yet the fake sends width × height × bpp from it.
  auto* pixels = static_cast<uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, nullptr)));
  const int width = arv_buffer_get_image_width(buffer);
  const int height = arv_buffer_get_image_height(buffer);
  const int bpp = ARV_PIXEL_FORMAT_BIT_PER_PIXEL(format) / 8;
  if (pixels == nullptr || width <= 0 || height <= 0 || bpp <= 0) return;
  FakeFrameStamp stamp;
  stamp.magic = kFakeFrameMagic;
  stamp.camera = counter->camera;
  stamp.count = counter->count.fetch_add(1) + 1;
  stamp.exposure_us = exposure_us;
  stamp.gain_raw = gain;
  timespec now{};
  clock_gettime(CLOCK_MONOTONIC, &now);
  stamp.fill_ns = static_cast<int64_t>(now.tv_sec) * 1'000'000'000 + now.tv_nsec;
  const size_t bytes = static_cast<size_t>(width) * height * bpp;
  // A ramp (texture for anyone looking), then the stamp in the first bytes.
  for (int y = 0; y < height; ++y) {
    std::memset(pixels + static_cast<size_t>(y) * width * bpp, (y + stamp.count) & 0xff,
                static_cast<size_t>(width) * bpp);
  }
  if (bytes >= sizeof(stamp)) std::memcpy(pixels, &stamp, sizeof(stamp));
}

// The fakes with a trigger fault armed, by their ArvFakeCamera (read on the fakes' threads).
constexpr int kMaxFaultyFakes = 4;
std::array<std::atomic<ArvFakeCamera*>, kMaxFaultyFakes> g_faulty_fakes{};
std::array<std::atomic<FakeGigeRig::Counter*>, kMaxFaultyFakes> g_faulty_counters{};

void RegisterFaultyFake(ArvFakeCamera* fake, FakeGigeRig::Counter* counter) {
  for (int i = 0; i < kMaxFaultyFakes; ++i) {
    if (g_faulty_fakes[i].load() == fake) return;
  }
  for (int i = 0; i < kMaxFaultyFakes; ++i) {
    if (g_faulty_fakes[i].load() == nullptr) {
      g_faulty_counters[i].store(counter);
      g_faulty_fakes[i].store(fake);
      return;
    }
  }
}

void UnregisterFaultyFake(ArvFakeCamera* fake) {
  for (int i = 0; i < kMaxFaultyFakes; ++i) {
    if (g_faulty_fakes[i].load() == fake) g_faulty_fakes[i].store(nullptr);
  }
}

// True when `fake` is to ignore this trigger command (and counts it).
bool IgnoreThisTrigger(ArvFakeCamera* fake) {
  for (int i = 0; i < kMaxFaultyFakes; ++i) {
    if (g_faulty_fakes[i].load() != fake) continue;
    FakeGigeRig::Counter* counter = g_faulty_counters[i].load();
    int left = counter->ignore_next.load();
    while (left > 0 && !counter->ignore_next.compare_exchange_weak(left, left - 1)) {
    }
    if (left <= 0) return false;
    counter->ignored.fetch_add(1);
    return true;
  }
  return false;
}

bool AddressOnLoopback(const std::string& address) {
  ifaddrs* list = nullptr;
  if (getifaddrs(&list) != 0) return false;
  bool found = false;
  for (ifaddrs* it = list; it != nullptr && !found; it = it->ifa_next) {
    if (it->ifa_addr == nullptr || it->ifa_addr->sa_family != AF_INET) continue;
    char text[INET_ADDRSTRLEN] = {};
    inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(it->ifa_addr)->sin_addr, text, sizeof(text));
    found = address == text;
  }
  freeifaddrs(list);
  return found;
}

}  // namespace

bool ReadFakeFrameStamp(const Image& image, FakeFrameStamp* stamp) {
  if (image.empty() || image.size_bytes() < sizeof(FakeFrameStamp)) return false;
  std::memcpy(stamp, image.data(), sizeof(FakeFrameStamp));
  return stamp->magic == kFakeFrameMagic;
}

FakeGigeRig::FakeGigeRig() {
  counters_[0].camera = 0;
  counters_[1].camera = 1;
}

FakeGigeRig::~FakeGigeRig() {
  Kill(0);
  Kill(1);
}

bool FakeGigeRig::EnsureLoopbackAddress(const std::string& address, std::string* why) {
  if (AddressOnLoopback(address)) return true;
  if (geteuid() != 0) {
    *why =
        address + " is not on lo and adding it needs root (ip addr add " + address + "/32 dev lo)";
    return false;
  }
  const std::string command = "ip addr add " + address + "/32 dev lo 2>/dev/null";
  if (std::system(command.c_str()) != 0 && !AddressOnLoopback(address)) {
    *why = "could not add " + address + " to lo";
    return false;
  }
  return AddressOnLoopback(address);
}

bool FakeGigeRig::Start(std::string* why) {
  for (int i = 0; i < 2; ++i) {
    if (!EnsureLoopbackAddress(addresses_[i], why)) return false;
    if (!StartOne(i, why)) return false;
  }
  return true;
}

bool FakeGigeRig::StartOne(int index, std::string* why) {
  Kill(index);
  ArvGvFakeCamera* camera =
      arv_gv_fake_camera_new(addresses_[index].c_str(), serials_[index].c_str());
  if (camera == nullptr || !arv_gv_fake_camera_is_running(camera)) {
    if (camera != nullptr) g_object_unref(camera);
    *why = "the fake camera " + serials_[index] + " could not bind GVCP port 3956 on " +
           addresses_[index] + " (address missing or port in use)";
    return false;
  }
  g_object_set(camera, "gvsp-lost-ratio", lost_ratio_, nullptr);
  ArvFakeCamera* fake = arv_gv_fake_camera_get_fake_camera(camera);
  arv_fake_camera_set_fill_pattern(fake, &FillStamped, &counters_[index]);
  arv_fake_camera_set_trigger_frequency(fake, trigger_poll_hz_);
  counters_[index].count = 0;
  counters_[index].ignore_next = 0;
  counters_[index].ignored = 0;
  cameras_[index] = camera;
  return true;
}

bool FakeGigeRig::SetUserName(int index, const std::string& name) {
  if (cameras_[index] == nullptr || name.size() > 15) return false;
  constexpr guint32 kUserDefinedNameOffset = 0x00e8;  // 16 bytes, NUL padded
  char bytes[16] = {};
  name.copy(bytes, name.size());
  return arv_fake_camera_write_memory(arv_gv_fake_camera_get_fake_camera(cameras_[index]),
                                      kUserDefinedNameOffset, sizeof(bytes), bytes);
}

void FakeGigeRig::Kill(int index) {
  if (cameras_[index] == nullptr) return;
  UnregisterFaultyFake(arv_gv_fake_camera_get_fake_camera(cameras_[index]));
  g_object_unref(cameras_[index]);
  cameras_[index] = nullptr;
}

bool FakeGigeRig::Restart(int index, std::string* why) { return StartOne(index, why); }

void FakeGigeRig::SetLostPacketRatio(double ratio) {
  lost_ratio_ = ratio;
  for (ArvGvFakeCamera* camera : cameras_) {
    if (camera != nullptr) g_object_set(camera, "gvsp-lost-ratio", ratio, nullptr);
  }
}

void FakeGigeRig::IgnoreNextTriggers(int index, int count) {
  if (cameras_[index] == nullptr) return;
  RegisterFaultyFake(arv_gv_fake_camera_get_fake_camera(cameras_[index]), &counters_[index]);
  counters_[index].ignore_next.store(count);
}

void FakeGigeRig::SetTriggerPollHz(double hz) {
  trigger_poll_hz_ = hz;
  for (ArvGvFakeCamera* camera : cameras_) {
    if (camera != nullptr) {
      arv_fake_camera_set_trigger_frequency(arv_gv_fake_camera_get_fake_camera(camera), hz);
    }
  }
}

}  // namespace fathom

// Aravis' fake camera thread asks this whether a software trigger came, after handling the
// GVCP commands of its poll period. libaravis calls it through its PLT, and the linker exports
// this definition from the executable (a shared library it links defines the same symbol), so
// it replaces the library's for every fake in the process. It does what the library's does
// (consume the TriggerSoftware register) and then, for a fake with a fault armed, drops the
// trigger: no frame, no frame id step. `triggers_ignored` shows that the fault took effect.
extern "C" gboolean arv_fake_camera_check_and_acknowledge_software_trigger(ArvFakeCamera* camera) {
  guint32 value = 0;
  if (!arv_fake_camera_read_register(camera, ARV_FAKE_CAMERA_REGISTER_TRIGGER_SOFTWARE, &value) ||
      value != 1) {
    return FALSE;
  }
  arv_fake_camera_write_register(camera, ARV_FAKE_CAMERA_REGISTER_TRIGGER_SOFTWARE, 0);
  return fathom::IgnoreThisTrigger(camera) ? FALSE : TRUE;
}
