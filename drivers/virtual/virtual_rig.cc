#include "drivers/virtual/virtual_rig.h"

#include "slam/camera/rig_io.h"

#include <arpa/inet.h>
#include <arv.h>
#include <fcntl.h>
#include <ifaddrs.h>
#include <netinet/in.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>
#include <future>

extern char** environ;

namespace fathom {
namespace {

constexpr int kGvcpPort = 3956;

int64_t MonotonicNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

bool AddressOnAnInterface(const std::string& address) {
  ifaddrs* list = nullptr;
  if (getifaddrs(&list) != 0) return false;
  bool found = false;
  for (ifaddrs* it = list; it != nullptr && !found; it = it->ifa_next) {
    if (it->ifa_addr == nullptr || it->ifa_addr->sa_family != AF_INET) continue;
    char text[INET_ADDRSTRLEN] = {};
    inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(it->ifa_addr)->sin_addr, text, sizeof text);
    found = address == text;
  }
  freeifaddrs(list);
  return found;
}

// Runs `ip addr add|del ADDRESS/32 dev lo`; true when it exits 0.
bool RunIp(const char* verb, const std::string& address) {
  const std::string cidr = address + "/32";
  const char* argv[] = {"ip", "addr", verb, cidr.c_str(), "dev", "lo", nullptr};
  pid_t pid;
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  const int rc = posix_spawnp(&pid, "ip", &actions, nullptr, const_cast<char**>(argv), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) return false;
  int status = 0;
  if (waitpid(pid, &status, 0) < 0) return false;
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

// Whether something already listens on ADDRESS:3956 (another rig, a real camera's proxy).
bool PortInUse(const std::string& address, std::string* why) {
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  if (fd < 0) return false;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(kGvcpPort);
  inet_pton(AF_INET, address.c_str(), &addr.sin_addr);
  const bool in_use = bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0;
  if (in_use) *why = std::strerror(errno);
  close(fd);
  return in_use;
}

bool ToPixelFormat(uint32_t arv, PixelFormat* format) {
  switch (arv) {
    case ARV_PIXEL_FORMAT_MONO_8:
      *format = PixelFormat::kMono8;
      return true;
    case ARV_PIXEL_FORMAT_BAYER_RG_8:
      *format = PixelFormat::kBayerRG8;
      return true;
    case ARV_PIXEL_FORMAT_BAYER_GR_8:
      *format = PixelFormat::kBayerGR8;
      return true;
    case ARV_PIXEL_FORMAT_BAYER_GB_8:
      *format = PixelFormat::kBayerGB8;
      return true;
    case ARV_PIXEL_FORMAT_BAYER_BG_8:
      *format = PixelFormat::kBayerBG8;
      return true;
    case ARV_PIXEL_FORMAT_RGB_8_PACKED:
      *format = PixelFormat::kRgb8;
      return true;
    case ARV_PIXEL_FORMAT_BGR_8_PACKED:
      *format = PixelFormat::kBgr8;
      return true;
    default:
      return false;
  }
}

uint32_t ToArvPixelFormat(PixelFormat format) {
  switch (format) {
    case PixelFormat::kBayerRG8:
      return ARV_PIXEL_FORMAT_BAYER_RG_8;
    case PixelFormat::kBayerGR8:
      return ARV_PIXEL_FORMAT_BAYER_GR_8;
    case PixelFormat::kBayerGB8:
      return ARV_PIXEL_FORMAT_BAYER_GB_8;
    case PixelFormat::kBayerBG8:
      return ARV_PIXEL_FORMAT_BAYER_BG_8;
    case PixelFormat::kRgb8:
      return ARV_PIXEL_FORMAT_RGB_8_PACKED;
    case PixelFormat::kBgr8:
      return ARV_PIXEL_FORMAT_BGR_8_PACKED;
    default:
      return ARV_PIXEL_FORMAT_MONO_8;
  }
}

void FillTrampoline(ArvBuffer* buffer, void* data, guint32 exposure_us, guint32 gain,
                    ArvPixelFormat pixel_format) {
  VirtualRig::Fill(buffer, data, exposure_us, gain, pixel_format);
}

bool ReadPathFile(const std::string& path, PathSpec* spec, std::string* error) {
  // The path file is a scene file reduced to `path:`; reuse the scene reader on a scene that
  // borrows a texture so that only the path section matters.
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    *error = path + ": cannot be read as YAML (" + e.msg + ")";
    return false;
  }
  if (!root.IsMap() || !root["path"]) {
    *error = path + ": path: missing (expected a mapping with a `path:` section)";
    return false;
  }
  YAML::Node scene;
  scene["textures"].push_back("skimage:gravel.png");
  YAML::Node piece;
  piece["type"] = "quad";
  piece["origin"] = std::vector<double>{0, 0, 0};
  piece["u"] = std::vector<double>{1, 0, 0};
  piece["v"] = std::vector<double>{0, 1, 0};
  scene["pieces"].push_back(piece);
  scene["path"] = root["path"];
  char name[] = "/tmp/fathom-path-XXXXXX";
  const int fd = mkstemp(name);
  if (fd < 0) {
    *error = path + ": cannot make a temporary file to parse it";
    return false;
  }
  const std::string text = YAML::Dump(scene);
  const bool written = write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size());
  close(fd);
  Scene parsed;
  std::string message;
  const bool ok = written && LoadSceneYaml(name, &parsed, &message);
  unlink(name);
  if (!ok) {
    const std::string prefix = std::string(name) + ": ";
    if (message.rfind(prefix, 0) == 0) message = message.substr(prefix.size());
    *error = path + ": " + message;
    return false;
  }
  *spec = parsed.path;
  return true;
}

}  // namespace

std::unique_ptr<VirtualRig> VirtualRig::Start(const VirtualRigOptions& options,
                                              std::string* error) {
  std::string scratch;
  if (error == nullptr) error = &scratch;
  std::unique_ptr<VirtualRig> rig(new VirtualRig());
  rig->options_ = options;
  auto scene = std::make_shared<Scene>();
  if (!LoadScene(options.scene, scene.get(), error)) return nullptr;
  if (!options.path_file.empty() && !ReadPathFile(options.path_file, &scene->path, error)) {
    return nullptr;
  }
  if (!(options.lost_packet_ratio >= 0.0 && options.lost_packet_ratio < 1.0)) {
    *error = "--lost-packets: expected a ratio in [0, 1)";
    return nullptr;
  }
  if (options.only_camera < -1 || options.only_camera > 1) {
    *error = "--camera: expected left, right or both";
    return nullptr;
  }
  if (options.clock_origin_ns < 0 || options.clock_origin_ns > MonotonicNs()) {
    *error = "--clock-origin-ns: expected a CLOCK_MONOTONIC time in ns, not in the future";
    return nullptr;
  }
  if (options.width < 0 || options.height < 0 || options.width > 2048 || options.height > 2048) {
    *error = "--width/--height: expected a size up to 2048 (the fake camera's sensor)";
    return nullptr;
  }
  rig->scene_ = scene;
  rig->rate_hz_ = options.rate_hz > 0 ? options.rate_hz : scene->rig.rate_hz;
  SensorModel sensor;
  sensor.noise = options.noise;
  // The renderer (a second of lens inversion at 1280×1024) is built on a thread while the
  // cameras start answering; the first frame waits for it (FillFrame). The calibration is the
  // rig model's, known without it.
  rig->calibration_ = MakeRigGeometry(scene->rig, options.width, options.height).calibration;
  VirtualRig* self = rig.get();
  rig->renderer_ready_ = std::async(std::launch::async, [self, scene, sensor, options] {
                           self->renderer_ = std::make_unique<RigRenderer>(
                               scene, sensor, options.width, options.height);
                         }).share();
  if (!options.ground_truth_path.empty()) {
    rig->ground_truth_ = std::fopen(options.ground_truth_path.c_str(), "w");
    if (rig->ground_truth_ == nullptr) {
      *error = options.ground_truth_path + ": cannot be written (" + std::strerror(errno) + ")";
      return nullptr;
    }
    std::fprintf(rig->ground_truth_,
                 "# fathom-virtual-rig ground truth: camera frame_id index timestamp_ns t_s "
                 "tx ty tz qx qy qz qw (cam0 in world, TUM order, at t_s)\n");
    std::fflush(rig->ground_truth_);
  }

  for (int c = 0; c < 2; ++c) {
    if (!rig->serves(c)) continue;
    const std::string& address = options.addresses[c];
    in_addr parsed;
    if (inet_pton(AF_INET, address.c_str(), &parsed) != 1) {
      *error =
          "camera " + std::to_string(c) + " address '" + address + "': expected an IPv4 address";
      return nullptr;
    }
    if (!AddressOnAnInterface(address)) {
      if (!options.add_addresses) {
        *error =
            address + " is not on any interface (add it: ip addr add " + address + "/32 dev lo)";
        return nullptr;
      }
      if (geteuid() != 0) {
        *error = address +
                 " is not on lo and adding it needs root (run as root, or first: sudo ip "
                 "addr add " +
                 address + "/32 dev lo)";
        return nullptr;
      }
      if (!RunIp("add", address)) {
        *error =
            "cannot add " + address + " to lo (`ip addr add " + address + "/32 dev lo` failed)";
        return nullptr;
      }
      rig->added_addresses_.push_back(address);
    }
    std::string why;
    if (PortInUse(address, &why)) {
      *error = address + ":" + std::to_string(kGvcpPort) + " cannot be bound (" + why +
               "): another virtual rig or GigE Vision device is serving there";
      return nullptr;
    }
  }
  rig->start_ns_ = options.clock_origin_ns > 0 ? options.clock_origin_ns : MonotonicNs();
  for (int c = 0; c < 2; ++c) {
    if (!rig->serves(c)) continue;
    Camera& camera = rig->cameras_[c];
    camera.rig = rig.get();
    camera.index = c;
    camera.renderer_ready = rig->renderer_ready_;  // a copy a thread: safe to wait on
    ArvGvFakeCamera* gv = arv_gv_fake_camera_new_full(options.addresses[c].c_str(),
                                                      options.serials[c].c_str(), nullptr);
    camera.gv_camera = gv;
    if (gv == nullptr || !arv_gv_fake_camera_is_running(gv)) {
      *error = "cannot start the GigE Vision camera on " + options.addresses[c] + ":" +
               std::to_string(kGvcpPort) + " (Aravis could not bind it)";
      return nullptr;
    }
    ArvFakeCamera* fake = arv_gv_fake_camera_get_fake_camera(gv);
    camera.fake = fake;
    g_object_set(gv, "gvsp-lost-ratio", options.lost_packet_ratio, nullptr);
    arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_WIDTH,
                                   rig->calibration_.cameras[c].width);
    arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_HEIGHT,
                                   rig->calibration_.cameras[c].height);
    arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_PIXEL_FORMAT,
                                   ToArvPixelFormat(options.format));
    arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_EXPOSURE_TIME_US,
                                   static_cast<uint32_t>(std::lround(scene->rig.exposure_us)));
    arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US,
                                   static_cast<uint32_t>(std::lround(1e6 / rig->rate_hz_)));
    // In trigger mode the camera thread polls for a software trigger at this rate.
    arv_fake_camera_set_trigger_frequency(fake, 1000.0);
    arv_fake_camera_set_fill_pattern(fake, FillTrampoline, &camera);
  }
  // Whoever waits for the calibration file (make demo, the end-to-end tests) starts triggering
  // at once: it is written when frames come without delay. Discovery is answered already.
  if (!options.calibration_path.empty()) {
    rig->renderer_ready_.wait();
    if (!WriteRigYaml(rig->calibration_, options.calibration_path, error)) return nullptr;
  }
  return rig;
}

VirtualRig::~VirtualRig() {
  for (Camera& camera : cameras_) {
    if (camera.gv_camera != nullptr) g_object_unref(camera.gv_camera);
    camera.gv_camera = nullptr;
  }
  if (renderer_ready_.valid()) renderer_ready_.wait();
  for (const std::string& address : added_addresses_) RunIp("del", address);
  if (ground_truth_ != nullptr) std::fclose(ground_truth_);
}

double VirtualRig::TimeNow() const { return (MonotonicNs() - start_ns_) * 1e-9; }

void VirtualRig::Fill(void* buffer, void* data, uint32_t exposure_us, uint32_t gain,
                      uint32_t pixel_format) {
  Camera* camera = static_cast<Camera*>(data);
  camera->rig->FillFrame(*camera, buffer, exposure_us, gain, pixel_format);
}

void VirtualRig::FillFrame(Camera& camera, void* arv_buffer, uint32_t exposure_us, uint32_t gain,
                           uint32_t pixel_format) {
  ArvBuffer* buffer = static_cast<ArvBuffer*>(arv_buffer);
  ArvFakeCamera* fake = static_cast<ArvFakeCamera*>(camera.fake);
  guint32 width = 0, height = 0;
  arv_fake_camera_read_register(fake, ARV_FAKE_CAMERA_REGISTER_WIDTH, &width);
  arv_fake_camera_read_register(fake, ARV_FAKE_CAMERA_REGISTER_HEIGHT, &height);
  // The buffer reports a size of 0 here, yet the camera sends width × height × bytes from it.
  uint8_t* pixels = static_cast<uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, nullptr)));
  PixelFormat format;
  if (pixels == nullptr || width == 0 || height == 0) return;
  if (!ToPixelFormat(pixel_format, &format)) {
    std::memset(pixels, 0, static_cast<size_t>(width) * height);
    return;
  }
  const int c = camera.index;
  camera.renderer_ready.wait();  // the first frame may wait for the renderer (Start)
  if (static_cast<int>(width) != renderer_->width(c) ||
      static_cast<int>(height) != renderer_->height(c)) {
    renderer_->SetResolution(c, static_cast<int>(width), static_cast<int>(height));
  }
  const uint64_t n = camera.served.load();
  const double t = options_.time == VirtualRigOptions::Time::kTriggered ? n / rate_hz_ : TimeNow();
  ExposureSettings settings;
  settings.exposure_us = exposure_us;
  settings.gain_db = static_cast<double>(gain);
  settings.format = format;
  renderer_->Render(c, t, settings, FrameSeed(c, n), pixels,
                    static_cast<int>(width) * BytesPerPixel(format));
  const int64_t timestamp_ns = 1000000000LL + static_cast<int64_t>(std::llround(t * 1e9));
  if (options_.time == VirtualRigOptions::Time::kTriggered) {
    arv_buffer_set_timestamp(buffer, static_cast<guint64>(timestamp_ns));
  }
  if (ground_truth_ != nullptr) {
    const std::array<double, 7> tum = renderer_->WorldFromCam(0, t).ToTum();
    std::lock_guard<std::mutex> lock(ground_truth_mutex_);
    std::fprintf(ground_truth_, "%d %llu %llu %lld %.9f %.9f %.9f %.9f %.12f %.12f %.12f %.12f\n",
                 c, static_cast<unsigned long long>(arv_buffer_get_frame_id(buffer)),
                 static_cast<unsigned long long>(n), static_cast<long long>(timestamp_ns), t,
                 tum[0], tum[1], tum[2], tum[3], tum[4], tum[5], tum[6]);
    std::fflush(ground_truth_);
  }
  camera.served.fetch_add(1);
}

}  // namespace fathom
