// What the fathomd end-to-end tests share: spawning the daemon and the virtual rig, reading
// their files, and a phone (a WebSocket client speaking the viewer protocol).
#pragma once

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace fathom::e2e {

namespace fs = std::filesystem;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = boost::asio::ip::tcp;
using Clock = std::chrono::steady_clock;
using json = nlohmann::json;

// Starts `args` (argv[0] a path) in its own process group, stdout and stderr to `log`.
inline pid_t Spawn(const std::vector<std::string>& args, const std::string& log) {
  const pid_t pid = fork();
  if (pid == 0) {
    setpgid(0, 0);
    FILE* out = std::fopen(log.c_str(), "w");
    if (out != nullptr) {
      dup2(fileno(out), 1);
      dup2(fileno(out), 2);
    }
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

// Waits for `pid` up to `timeout` (0: just looks); its exit status, or nothing if it still runs.
inline std::optional<int> WaitExit(pid_t pid, std::chrono::seconds timeout) {
  const auto end = Clock::now() + timeout;
  do {
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) {
      return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    }
    if (timeout.count() > 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  } while (Clock::now() < end);
  return std::nullopt;
}

inline std::string ReadFile(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Lines of a CSV that are neither empty nor comments.
inline int CountLines(const fs::path& p) {
  std::ifstream in(p);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] != '#') ++n;
  }
  return n;
}

// A phone: a WebSocket client on the daemon's /ws at 127.0.0.1:`port`. With `receive_buffer` > 0
// the socket's receive buffer is made that small before connecting, so a client that stops reading
// fills the daemon's side quickly.
class Phone {
 public:
  explicit Phone(int port) : port_(port) {}
  bool Connect(std::chrono::seconds timeout, int receive_buffer = 0) {
    const auto end = Clock::now() + timeout;
    while (Clock::now() < end) {
      try {
        ws_ = std::make_unique<websocket::stream<tcp::socket>>(io_);
        tcp::socket& socket = ws_->next_layer();
        socket.open(tcp::v4());
        if (receive_buffer > 0) {
          socket.set_option(boost::asio::socket_base::receive_buffer_size(receive_buffer));
        }
        socket.connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"),
                                     static_cast<uint16_t>(port_)));
        ws_->set_option(
            websocket::stream_base::decorator([port = port_](websocket::request_type& req) {
              req.set(beast::http::field::origin, "http://127.0.0.1:" + std::to_string(port));
            }));
        ws_->handshake("127.0.0.1:" + std::to_string(port_), "/ws");
        return true;
      } catch (const std::exception&) {
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
      }
    }
    return false;
  }
  void Send(const json& message) { ws_->write(boost::asio::buffer(message.dump())); }
  std::optional<json> Next() {
    try {
      while (true) {
        beast::flat_buffer buffer;
        ws_->read(buffer);
        if (!ws_->got_text()) {
          // Binary: byte 0 kind (2 = map points), bytes 2..3 flags (bit 0 reset).
          const auto* b = static_cast<const uint8_t*>(buffer.data().data());
          if (buffer.size() >= 4 && b[0] == 2 && (b[2] & 1) != 0) ++map_resets_;
          continue;
        }
        return json::parse(beast::buffers_to_string(buffer.data()));
      }
    } catch (const std::exception&) {
      return std::nullopt;
    }
  }
  std::optional<json> NextOfType(const std::string& type, std::chrono::seconds timeout) {
    const auto end = Clock::now() + timeout;
    while (Clock::now() < end) {
      auto m = Next();
      if (!m) return std::nullopt;
      if (m->value("type", "") == type) return m;
    }
    return std::nullopt;
  }
  std::optional<json> Answer(int id, std::chrono::seconds timeout) {
    const auto end = Clock::now() + timeout;
    while (Clock::now() < end) {
      auto m = Next();
      if (!m) return std::nullopt;
      const std::string t = m->value("type", "");
      if ((t == "reply" || t == "error") && m->value("id", -1) == id) return m;
    }
    return std::nullopt;
  }
  // Map-point frames with the reset flag received so far (a full resync starts with one).
  int map_resets() const { return map_resets_; }
  // The local port, to find this client in the daemon's link statistics.
  int local_port() const { return ws_->next_layer().local_endpoint().port(); }

 private:
  boost::asio::io_context io_;
  std::unique_ptr<websocket::stream<tcp::socket>> ws_;
  int map_resets_ = 0;
  int port_;
};

inline const std::string kBin = std::string(FATHOM_BINARY_DIR) + "/bin/";

// A virtual rig (facade, 320×256, 8 Hz, realtime) on 127.0.0.1/.2 and a fathom.yaml for a fathomd
// on it (web on 127.0.0.1:`port`, timed capture at 2 Hz), in FATHOM_BINARY_DIR/tests/`folder`.
// StartDaemon() starts fathomd; TearDown stops both.
class RigAndDaemonTest : public ::testing::Test {
 protected:
  RigAndDaemonTest(std::string folder, int port) : folder_(std::move(folder)), port_(port) {}
  // A rig of its own on `address0`/`address1` with serials `serial`0/1, apart from the other
  // suites' 127.0.0.1/.2 (for suites that run outside ctest's gige lock, e.g. make test-faults).
  RigAndDaemonTest(std::string folder, int port, std::string address0, std::string address1,
                   std::string serial)
      : address0_(std::move(address0)),
        address1_(std::move(address1)),
        serial_(std::move(serial)),
        folder_(std::move(folder)),
        port_(port) {}

  void SetUp() override {
    dir_ = fs::path(FATHOM_BINARY_DIR) / "tests" / folder_;
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const std::string calib = (dir_ / "rig.yaml").string();
    if (!StartRig("facade")) {
      const std::string log = ReadFile(dir_ / "virtual-rig.log");
      if (log.find("root") != std::string::npos) GTEST_SKIP() << log;
      FAIL() << "the virtual rig did not start: " << log;
    }
    std::ofstream(dir_ / "fathom.yaml")
        << "device:\n  name: e2e\n  data_dir: " << dir_.string() << "/data\n"
        << "cameras:\n  backend: aravis\n"
        << "  left: {id: " << serial_ << "0}\n  right: {id: " << serial_ << "1}\n"
        << "  pixel_format: BayerRG8\n  width: 320\n  height: 256\n"
        << "  rate_hz: 8\n  exposure_us: 3000\n"
        << "  calibration: " << calib << "\n"
        << "tracking:\n  features: 500\n"
        << "survey:\n  gsd_min_mm: 1\n  gsd_max_mm: 5\n"
        << "  capture_mode: timed\n  timed_rate_hz: 2\n"
        << "web:\n  port: " << port_ << "\n  bind: 127.0.0.1\n";
  }
  void TearDown() override {
    if (daemon_ > 0) {
      kill(daemon_, SIGKILL);
      WaitExit(daemon_, std::chrono::seconds(5));
    }
    StopRig();
  }
  // The rig serving `scene` (its log in virtual-rig.log); true once it has written its
  // calibration (it serves from then on). The calibration is the same for every scene.
  bool StartRig(const std::string& scene) {
    const fs::path calib = dir_ / "rig.yaml";
    fs::remove(calib);
    rig_ = Spawn({kBin + "fathom-virtual-rig",
                  "--scene",
                  scene,
                  "--time",
                  "realtime",
                  "--rate",
                  "8",
                  "--width",
                  "320",
                  "--height",
                  "256",
                  "--address0",
                  address0_,
                  "--address1",
                  address1_,
                  "--serial0",
                  serial_ + "0",
                  "--serial1",
                  serial_ + "1",
                  "--calibration-out",
                  calib.string()},
                 (dir_ / "virtual-rig.log").string());
    for (int i = 0; i < 100 && !fs::exists(calib); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return fs::exists(calib);
  }
  void StopRig() {
    if (rig_ <= 0) return;
    kill(rig_, SIGTERM);
    if (!WaitExit(rig_, std::chrono::seconds(5))) {
      kill(rig_, SIGKILL);
      WaitExit(rig_, std::chrono::seconds(5));
    }
    rig_ = -1;
  }
  void StartDaemon() {
    daemon_ = Spawn({kBin + "fathomd", "--config", (dir_ / "fathom.yaml").string()},
                    (dir_ / "fathomd.log").string());
  }
  std::string DaemonLog() { return ReadFile(dir_ / "fathomd.log"); }

  std::string address0_ = "127.0.0.1", address1_ = "127.0.0.2", serial_ = "FATHOM-VR";
  fs::path dir_;
  pid_t rig_ = -1;
  pid_t daemon_ = -1;

 private:
  std::string folder_;
  int port_;
};

}  // namespace fathom::e2e
