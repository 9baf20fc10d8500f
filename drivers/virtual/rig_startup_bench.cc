// Start-up time of `fathom-virtual-rig`: from exec until both cameras answer
// arv_camera_new(address) (GVCP discovery and the GenICam XML), then SIGTERM and wait.
// Binds 127.0.0.1/127.0.0.2:3956, so it takes the shared network lock (/tmp/fathom-net.lock)
// around each run.
#include <arpa/inet.h>
#include <arv.h>
#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/file.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace {

// Whether something listens on ADDRESS:3956 (a bind there fails). arv_camera_new on an address
// nobody serves yet waits for its discovery timeout, which would hide the start-up time.
bool Bound(const char* address) {
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  if (fd < 0) return false;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(3956);
  inet_pton(AF_INET, address, &addr.sin_addr);
  const bool bound = bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0;
  close(fd);
  return bound;
}

// Opens the camera at `address`; true when it answers.
bool Answers(const char* address) {
  GError* error = nullptr;
  ArvCamera* camera = arv_camera_new(address, &error);
  if (error != nullptr) g_clear_error(&error);
  if (camera == nullptr) return false;
  g_object_unref(camera);
  return true;
}

void BM_RigStartup(benchmark::State& state, const std::string& scene, int width, int height) {
  const int lock = open("/tmp/fathom-net.lock", O_RDWR | O_CREAT, 0666);
  if (lock >= 0) flock(lock, LOCK_EX);
  const std::string bin = std::string(FATHOM_BINARY_DIR) + "/bin/fathom-virtual-rig";
  const std::string w = std::to_string(width), h = std::to_string(height);
  std::vector<const char*> argv = {bin.c_str(), "--scene", scene.c_str(), "--width",  w.c_str(),
                                   "--height",  h.c_str(), "--time",      "realtime", nullptr};
  for (auto _ : state) {
    const auto start = std::chrono::steady_clock::now();
    pid_t pid = 0;
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
    const int rc =
        posix_spawn(&pid, bin.c_str(), &actions, nullptr, const_cast<char**>(argv.data()), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) {
      state.SkipWithError("cannot start fathom-virtual-rig (build it)");
      break;
    }
    bool up[2] = {false, false};
    int status = 0;
    bool exited = false;
    while (!(up[0] && up[1]) &&
           std::chrono::steady_clock::now() - start < std::chrono::seconds(30)) {
      if (waitpid(pid, &status, WNOHANG) == pid) {
        exited = true;
        break;
      }
      if (!up[0] && Bound("127.0.0.1")) up[0] = Answers("127.0.0.1");
      if (!up[1] && up[0] && Bound("127.0.0.2")) up[1] = Answers("127.0.0.2");
      if (!(up[0] && up[1])) std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    state.SetIterationTime(seconds);
    if (!exited) {
      kill(pid, SIGTERM);
      waitpid(pid, &status, 0);
    }
    if (!(up[0] && up[1])) {
      state.SkipWithError("the rig did not answer on both addresses (root? see its stderr)");
      break;
    }
  }
  if (lock >= 0) close(lock);  // releases the lock
}
BENCHMARK_CAPTURE(BM_RigStartup, tunnel_1280x1024, std::string("tunnel"), 1280, 1024)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->Iterations(5);
BENCHMARK_CAPTURE(BM_RigStartup, seabed_1280x1024, std::string("seabed"), 1280, 1024)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
