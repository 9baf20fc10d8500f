// The virtual rig over real GigE Vision on loopback: Aravis clients receive the renderer's pixels.
#include "drivers/virtual/virtual_rig.h"

#include <arpa/inet.h>
#include <arv.h>
#include <gtest/gtest.h>
#include <ifaddrs.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <ctime>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace fathom {
namespace {

constexpr int kWidth = 320;  // small frames keep 100 pairs (and their references) quick
constexpr int kHeight = 256;

bool AddressPresent(const std::string& address) {
  ifaddrs* list = nullptr;
  if (getifaddrs(&list) != 0) return false;
  bool found = false;
  for (ifaddrs* it = list; it != nullptr; it = it->ifa_next) {
    if (it->ifa_addr == nullptr || it->ifa_addr->sa_family != AF_INET) continue;
    char text[INET_ADDRSTRLEN] = {};
    inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(it->ifa_addr)->sin_addr, text, sizeof text);
    found = found || address == text;
  }
  freeifaddrs(list);
  return found;
}

bool CanServeSecondAddress() { return geteuid() == 0 || AddressPresent("127.0.0.2"); }

// One Aravis client camera with its stream, in software-trigger mode.
struct Client {
  ArvCamera* camera = nullptr;
  ArvStream* stream = nullptr;
  size_t payload = 0;

  ~Client() {
    if (camera != nullptr) arv_camera_stop_acquisition(camera, nullptr);
    if (stream != nullptr) g_object_unref(stream);
    if (camera != nullptr) g_object_unref(camera);
  }

  bool Open(const char* address, double exposure_us, int gain_db, std::string* error) {
    GError* e = nullptr;
    auto failed = [&](const char* what) {
      *error = std::string(what) + ": " + (e != nullptr ? e->message : "failed");
      g_clear_error(&e);
      return false;
    };
    camera = arv_camera_new(address, &e);
    if (camera == nullptr) return failed("arv_camera_new");
    arv_camera_set_trigger(camera, "Software", &e);
    if (e != nullptr) return failed("TriggerMode/TriggerSource");
    arv_camera_set_exposure_time(camera, exposure_us, &e);
    if (e != nullptr) return failed("ExposureTime");
    arv_camera_set_integer(camera, "GainRaw", gain_db, &e);
    if (e != nullptr) return failed("GainRaw");
    stream = arv_camera_create_stream(camera, nullptr, nullptr, &e);
    if (stream == nullptr) return failed("create_stream");
    if (ARV_IS_GV_STREAM(stream)) {
      g_object_set(stream, "packet-resend", ARV_GV_STREAM_PACKET_RESEND_NEVER, nullptr);
    }
    payload = arv_camera_get_payload(camera, &e);
    if (e != nullptr) return failed("payload");
    for (int i = 0; i < 4; ++i) arv_stream_push_buffer(stream, arv_buffer_new(payload, nullptr));
    arv_camera_start_acquisition(camera, &e);
    if (e != nullptr) return failed("start_acquisition");
    return true;
  }

  void Trigger() { arv_camera_software_trigger(camera, nullptr); }
};

VirtualRigOptions TestOptions() {
  VirtualRigOptions options;
  options.scene = "tunnel";
  options.width = kWidth;
  options.height = kHeight;
  options.time = VirtualRigOptions::Time::kTriggered;
  return options;
}

TEST(VirtualRigTest, HundredTriggeredPairsEqualTheRenderersOutput) {
  if (!CanServeSecondAddress()) GTEST_SKIP() << "127.0.0.2 is absent and adding it needs root";
  VirtualRigOptions options = TestOptions();
  options.ground_truth_path = ::testing::TempDir() + "virtual_rig_gt.txt";
  std::string error;
  std::unique_ptr<VirtualRig> rig = VirtualRig::Start(options, &error);
  ASSERT_NE(rig, nullptr) << error;
  Client clients[2];
  const double exposure_us = 3000.0;
  const int gain_db = 3;
  ASSERT_TRUE(clients[0].Open("127.0.0.1", exposure_us, gain_db, &error)) << error;
  ASSERT_TRUE(clients[1].Open("127.0.0.2", exposure_us, gain_db, &error)) << error;
  ASSERT_EQ(clients[0].payload, static_cast<size_t>(kWidth * kHeight));

  // The reference: a renderer of its own, fed the same scene, size, pose and settings.
  SensorModel sensor;
  RigRenderer reference(rig->scene(), sensor, kWidth, kHeight);
  ExposureSettings settings;
  settings.exposure_us = exposure_us;
  settings.gain_db = gain_db;
  std::vector<uint8_t> expected(kWidth * kHeight);
  int complete = 0, equal = 0;
  guint64 timestamps[2] = {0, 0};
  for (int i = 0; i < 100; ++i) {
    clients[0].Trigger();
    clients[1].Trigger();
    for (int c = 0; c < 2; ++c) {
      ArvBuffer* buffer = arv_stream_timeout_pop_buffer(clients[c].stream, 5000000);
      ASSERT_NE(buffer, nullptr) << "camera " << c << " sent no frame " << i;
      if (arv_buffer_get_status(buffer) == ARV_BUFFER_STATUS_SUCCESS) {
        ++complete;
        size_t size = 0;
        const uint8_t* data = static_cast<const uint8_t*>(arv_buffer_get_data(buffer, &size));
        EXPECT_EQ(arv_buffer_get_image_width(buffer), kWidth);
        reference.Render(c, i / rig->rate_hz(), settings, VirtualRig::FrameSeed(c, i),
                         expected.data(), kWidth);
        if (size == expected.size() && std::memcmp(data, expected.data(), size) == 0) ++equal;
        timestamps[c] = arv_buffer_get_timestamp(buffer);
      }
      arv_stream_push_buffer(clients[c].stream, buffer);
    }
    EXPECT_EQ(timestamps[0], timestamps[1]) << "pair " << i;
  }
  EXPECT_EQ(complete, 200);
  EXPECT_EQ(equal, 200);
  EXPECT_EQ(rig->frames_served(0), 100u);
  EXPECT_EQ(rig->frames_served(1), 100u);

  // The side file has a line per frame with cam0's pose at that frame's time.
  std::ifstream gt(options.ground_truth_path);
  std::string line;
  int lines = 0;
  while (std::getline(gt, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream in(line);
    int camera;
    unsigned long long frame_id, index;
    long long timestamp_ns;
    double t, tum[7];
    in >> camera >> frame_id >> index >> timestamp_ns >> t;
    for (double& v : tum) in >> v;
    ASSERT_TRUE(in) << line;
    const std::array<double, 7> truth = reference.WorldFromCam(0, index / rig->rate_hz()).ToTum();
    for (int k = 0; k < 7; ++k) EXPECT_NEAR(tum[k], truth[k], 1e-8);
    ++lines;
  }
  EXPECT_EQ(lines, 200);
}

TEST(VirtualRigTest, LostPacketsGiveIncompleteBuffersAndNothingHangs) {
  if (!CanServeSecondAddress()) GTEST_SKIP() << "127.0.0.2 is absent and adding it needs root";
  VirtualRigOptions options = TestOptions();
  options.lost_packet_ratio = 0.05;
  std::string error;
  std::unique_ptr<VirtualRig> rig = VirtualRig::Start(options, &error);
  ASSERT_NE(rig, nullptr) << error;
  Client client;
  ASSERT_TRUE(client.Open("127.0.0.1", 2000.0, 0, &error)) << error;
  int incomplete = 0, received = 0;
  for (int i = 0; i < 20; ++i) {
    client.Trigger();
    ArvBuffer* buffer = arv_stream_timeout_pop_buffer(client.stream, 1000000);
    if (buffer == nullptr) continue;  // the leader or trailer was lost: a timeout, not a hang
    ++received;
    if (arv_buffer_get_status(buffer) != ARV_BUFFER_STATUS_SUCCESS) ++incomplete;
    arv_stream_push_buffer(client.stream, buffer);
  }
  EXPECT_GT(received, 10);
  EXPECT_GT(incomplete, 5);
}

TEST(VirtualRigTest, SaysWhyWhenTheAddressIsTaken) {
  if (!CanServeSecondAddress()) GTEST_SKIP() << "127.0.0.2 is absent and adding it needs root";
  std::string error;
  std::unique_ptr<VirtualRig> first = VirtualRig::Start(TestOptions(), &error);
  ASSERT_NE(first, nullptr) << error;
  std::unique_ptr<VirtualRig> second = VirtualRig::Start(TestOptions(), &error);
  EXPECT_EQ(second, nullptr);
  EXPECT_NE(error.find("127.0.0.1:3956 cannot be bound"), std::string::npos) << error;
}

// One camera per rig (as two fathom-virtual-rig processes with --camera left/right): each binds
// only its own address, serves only its camera, and on a shared clock origin the realtime
// frames show the path at the origin's time (here 10 s before the start), not the start's.
TEST(VirtualRigTest, OneCameraPerRigOnASharedClock) {
  if (!CanServeSecondAddress()) GTEST_SKIP() << "127.0.0.2 is absent and adding it needs root";
  std::string error;
  std::unique_ptr<VirtualRig> rigs[2];
  timespec now;
  clock_gettime(CLOCK_MONOTONIC, &now);
  const int64_t origin_ns = (static_cast<int64_t>(now.tv_sec) - 10) * 1000000000LL + now.tv_nsec;
  for (int c = 0; c < 2; ++c) {
    VirtualRigOptions options = TestOptions();
    options.only_camera = c;
    options.time = VirtualRigOptions::Time::kRealtime;
    options.clock_origin_ns = origin_ns;
    options.ground_truth_path = ::testing::TempDir() + "virtual_rig_one_" + std::to_string(c);
    rigs[c] = VirtualRig::Start(options, &error);
    ASSERT_NE(rigs[c], nullptr) << "camera " << c << ": " << error;
    EXPECT_TRUE(rigs[c]->serves(c));
    EXPECT_FALSE(rigs[c]->serves(1 - c));
  }
  Client clients[2];
  ASSERT_TRUE(clients[0].Open("127.0.0.1", 3000.0, 0, &error)) << error;
  ASSERT_TRUE(clients[1].Open("127.0.0.2", 3000.0, 0, &error)) << error;
  for (int c = 0; c < 2; ++c) {
    clients[c].Trigger();
    ArvBuffer* buffer = arv_stream_timeout_pop_buffer(clients[c].stream, 5000000);
    ASSERT_NE(buffer, nullptr) << "camera " << c << " sent no frame";
    arv_stream_push_buffer(clients[c].stream, buffer);
    EXPECT_EQ(rigs[c]->frames_served(c), 1u);
    EXPECT_EQ(rigs[c]->frames_served(1 - c), 0u);
    std::ifstream gt(::testing::TempDir() + "virtual_rig_one_" + std::to_string(c));
    std::string line;
    std::getline(gt, line);  // the header
    ASSERT_TRUE(std::getline(gt, line)) << "camera " << c << ": no ground-truth line";
    std::istringstream in(line);
    int camera;
    unsigned long long frame_id, index;
    long long timestamp_ns;
    double t;
    in >> camera >> frame_id >> index >> timestamp_ns >> t;
    EXPECT_EQ(camera, c);
    EXPECT_GE(t, 10.0) << "the frame's path time must count from the shared origin";
  }
  VirtualRigOptions future = TestOptions();
  future.clock_origin_ns = origin_ns + 3600LL * 1000000000LL;
  EXPECT_EQ(VirtualRig::Start(future, &error), nullptr);
  EXPECT_NE(error.find("--clock-origin-ns"), std::string::npos) << error;
}

TEST(VirtualRigTest, RejectsAnUnknownScene) {
  VirtualRigOptions options = TestOptions();
  options.scene = "moon";
  std::string error;
  EXPECT_EQ(VirtualRig::Start(options, &error), nullptr);
  EXPECT_NE(error.find("moon"), std::string::npos) << error;
}

TEST(VirtualRigTest, ExecutableServesAndStopsCleanlyOnSigterm) {
  if (!CanServeSecondAddress()) GTEST_SKIP() << "127.0.0.2 is absent and adding it needs root";
  const bool had_second = AddressPresent("127.0.0.2");
  int out[2];
  ASSERT_EQ(pipe(out), 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    dup2(out[1], 1);
    close(out[0]);
    execl(FATHOM_VIRTUAL_RIG_BIN, FATHOM_VIRTUAL_RIG_BIN, "--scene", "facade", "--width", "320",
          "--height", "256", nullptr);
    _exit(127);
  }
  close(out[1]);
  // Wait (bounded) for the "ready" line.
  std::string text;
  char chunk[256];
  for (int waited = 0; waited < 200 && text.find("ready") == std::string::npos; ++waited) {
    pollfd p{out[0], POLLIN, 0};
    if (poll(&p, 1, 50) > 0) {
      const ssize_t n = read(out[0], chunk, sizeof chunk);
      if (n <= 0) break;
      text.append(chunk, static_cast<size_t>(n));
    }
  }
  EXPECT_NE(text.find("ready"), std::string::npos) << text;
  std::string error;
  {
    Client client;
    EXPECT_TRUE(client.Open("127.0.0.2", 1000.0, 0, &error)) << error;
    if (client.stream != nullptr) {
      // Packet resend is off, so on a loaded machine a frame can arrive incomplete (CI saw one):
      // up to five triggers for one whole frame. A missing frame (timeout) still fails.
      int whole = 0;
      for (int attempt = 0; attempt < 5 && whole == 0; ++attempt) {
        client.Trigger();
        ArvBuffer* buffer = arv_stream_timeout_pop_buffer(client.stream, 5000000);
        ASSERT_NE(buffer, nullptr) << "no frame for trigger " << attempt;
        if (arv_buffer_get_status(buffer) == ARV_BUFFER_STATUS_SUCCESS) {
          ++whole;
          EXPECT_EQ(arv_buffer_get_image_width(buffer), 320);
        }
        arv_stream_push_buffer(client.stream, buffer);
      }
      EXPECT_EQ(whole, 1) << "five triggers, no complete frame";
    }
  }
  kill(pid, SIGTERM);
  int status = 0;
  for (int waited = 0; waited < 100; ++waited) {
    if (waitpid(pid, &status, WNOHANG) == pid) break;
    usleep(50000);
    if (waited == 99) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      ADD_FAILURE() << "fathom-virtual-rig did not stop within 5 s of SIGTERM";
    }
  }
  close(out[0]);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  EXPECT_EQ(AddressPresent("127.0.0.2"), had_second) << "the rig must remove what it added";
}

}  // namespace
}  // namespace fathom
