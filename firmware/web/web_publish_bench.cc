// Benchmarks of the web publisher: what PublishStatus costs the daemon's thread with 0 and 4
// connected viewers, and what encoding a 16 KiB map chunk costs the I/O thread.
#include "firmware/web/feed.h"
#include "firmware/web/web_server.h"

#include <arpa/inet.h>
#include <benchmark/benchmark.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <thread>

namespace fathom::web {
namespace {

double ProcessCpuUs() {
  rusage u{};
  ::getrusage(RUSAGE_SELF, &u);
  return 1e6 * (u.ru_utime.tv_sec + u.ru_stime.tv_sec) + u.ru_utime.tv_usec + u.ru_stime.tv_usec;
}

// A viewer on a raw socket: completes the WebSocket handshake, then reads and discards.
class RawViewer {
 public:
  explicit RawViewer(uint16_t port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(port);
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) return;
    const std::string upgrade =
        "GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";
    if (::write(fd_, upgrade.data(), upgrade.size()) < 0) return;
    reader_ = std::thread([this] {
      char buf[65536];
      while (::read(fd_, buf, sizeof buf) > 0) bytes_ += 1;
    });
  }
  ~RawViewer() {
    ::shutdown(fd_, SHUT_RDWR);
    if (reader_.joinable()) reader_.join();
    ::close(fd_);
  }

 private:
  int fd_ = -1;
  std::thread reader_;
  std::atomic<uint64_t> bytes_{0};
};

nlohmann::json TypicalStatus() {
  Status s;
  s.state = "surveying";
  s.pose_valid = true;
  s.stage_ms = {{"capture", 1.2}, {"track", 18.5}, {"mapping", 9.0}, {"web", 0.3}};
  s.drops = {{"capture", 0}, {"writer", 0}, {"web", 0}};
  return StatusJson(s);
}

void BM_PublishStatus(benchmark::State& state) {
  WebServerOptions options;
  options.bind_address = "127.0.0.1";
  options.port = 0;
  options.static_dir = std::filesystem::temp_directory_path();
  WebServer server(options);
  std::string error;
  if (!server.Start(&error)) {
    state.SkipWithError(error.c_str());
    return;
  }
  std::vector<std::unique_ptr<RawViewer>> viewers;
  for (int i = 0; i < state.range(0); ++i)
    viewers.push_back(std::make_unique<RawViewer>(server.port()));
  for (int i = 0; i < 2000 && server.ClientCount() < viewers.size(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  const nlohmann::json status = TypicalStatus();
  const double cpu0 = ProcessCpuUs();
  for (auto _ : state) server.PublishStatus(status);
  // Process CPU (publisher + I/O threads + the readers) per status.
  state.counters["process_cpu_us"] =
      benchmark::Counter((ProcessCpuUs() - cpu0) / static_cast<double>(state.iterations()));
  state.counters["clients"] = static_cast<double>(server.ClientCount());
  viewers.clear();
  server.Stop();
}
BENCHMARK(BM_PublishStatus)->Arg(0)->Arg(4)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_FeedMapChunk(benchmark::State& state) {
  Feed feed;
  MapDiff diff;
  for (uint32_t i = 0; i < 100000; ++i) {
    MapPointUpdate p;
    p.id = i;
    p.xyz = {static_cast<float>(i), 0, 1};
    diff.points.push_back(p);
  }
  feed.ApplyMapDiff(diff);
  std::vector<uint8_t> buffer;
  Outgoing out;
  int client = feed.AddClient("bench");
  uint64_t bytes = 0;
  for (auto _ : state) {
    if (!feed.Next(client, &out, &buffer)) {
      feed.RemoveClient(client);
      client = feed.AddClient("bench");  // a fresh snapshot
      continue;
    }
    bytes += out.Bytes();
  }
  state.SetBytesProcessed(static_cast<int64_t>(bytes));
}
BENCHMARK(BM_FeedMapChunk)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace fathom::web

BENCHMARK_MAIN();
