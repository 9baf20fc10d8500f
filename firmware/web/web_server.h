// WebServer: the daemon's HTTP + WebSocket server (Boost.Beast) that feeds the phone viewers.
#pragma once

#include "firmware/web/feed.h"
#include "firmware/web/protocol.h"

#include <nlohmann/json.hpp>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace fathom::web {

struct WebServerOptions {
  std::string bind_address = "0.0.0.0";
  uint16_t port = 8080;  // 0 picks a free port (see WebServer::port())
  // The built viewer (build/ui_web); "/" serves its index.html.
  std::filesystem::path static_dir;
  // Survey folders listed at /api/surveys and downloaded as /api/surveys/<name>.tar.
  std::filesystem::path surveys_dir;
  // The device's control token; empty means no client may control.
  std::string control_token;
  // WebSocket origins accepted besides the page's own (Origin host == Host header); "*" = any.
  std::vector<std::string> allowed_origins;
  // Host names (besides IP addresses and "localhost") a request may name in its Host header;
  // any other is refused (421), so a rebound DNS name of another site cannot reach the device.
  std::vector<std::string> allowed_hosts;
  // Open TCP connections of every kind (page, API, downloads, WebSockets); a connection beyond
  // it is closed at once, so a flood of clients cannot take the file descriptors the survey
  // writer needs.
  std::size_t max_connections = 64;
  // A client must have sent its request headers within this time (slow-header clients).
  double header_timeout_s = 10;
  // A fixed pool: one thread may block on an SD-card read of a download while another serves
  // the WebSockets.
  int io_threads = 2;
  std::size_t max_clients = 8;
  std::size_t max_message_bytes = 4096;
  // Messages a client may send: a token bucket of this rate and depth.
  double message_rate_hz = 20;
  double message_burst = 40;
  // A client whose current write has waited this long (it stopped reading) is disconnected.
  double write_stall_timeout_s = 15;
  FeedLimits feed;
  // GET /api/surveys/<name>/report.html (token as the other survey API): the report of a closed
  // survey, made on the I/O thread. False with the HTTP status to send and a sentence. Unset:
  // 404.
  std::function<bool(const std::string& name, std::string* html, int* status, std::string* error)>
      survey_report;
};

// Called on an I/O thread for each command from a client with the control role. Must return
// quickly (hand the command to the daemon's state machine); may call the Publish methods.
using CommandHandler = std::function<CommandReply(const Command&)>;
// The reply to one command; may be called once, from any thread, at any later time (after the
// client left it is dropped). Calling it after WebServer::Stop() is harmless.
using CommandDone = std::function<void(CommandReply)>;
// Called on an I/O thread for each command from a client with the control role; must not block
// (queue the command and call `done` when it has been carried out, or at once to refuse it).
using AsyncCommandHandler = std::function<void(const Command&, CommandDone done)>;

struct WebServerStats {
  std::size_t clients = 0;
  uint64_t http_requests = 0;
  uint64_t http_rejected = 0;  // bad paths, methods, traversal attempts
  uint64_t ws_rejected_origin = 0;
  uint64_t ws_rejected_full = 0;
  uint64_t messages_rejected = 0;  // unparsable or invalid messages
  uint64_t unauthorized = 0;       // commands from viewers without the token
  uint64_t rate_limited = 0;
  uint64_t stalled_dropped = 0;  // clients dropped because they stopped reading
  uint64_t statuses_published = 0;
  uint64_t connections_refused = 0;  // over max_connections
  uint64_t accept_errors = 0;        // accept() failed (EMFILE...): accepting paused, retried
  uint64_t host_rejected = 0;        // Host header not this device's (DNS rebinding)
};

// The phone's clock, from its last hello (the device has no real-time clock).
struct ClientClock {
  int64_t client_time_ms = 0;
  double received_unix_ms = 0;  // this device's clock when it arrived
};

struct WebServerImpl;  // in web_server.cc

// All Publish methods are thread-safe and never wait for the network or the I/O threads: they
// drop the message into a mailbox (a pointer swap or a push under a lock nobody holds for
// longer) and wake a drain on the I/O side, which merges it into the Feed and wakes the
// clients' writers. A client that stops reading costs O(1) memory and nothing to the caller.
// Map diffs and saved poses wait in the mailbox only until the next drain (normally well under
// a millisecond); status and thumbnail there are latest-value slots.
class WebServer {
 public:
  explicit WebServer(WebServerOptions options);
  ~WebServer();
  WebServer(const WebServer&) = delete;
  WebServer& operator=(const WebServer&) = delete;

  // Binds and starts the I/O threads. False with one sentence in `error` if it cannot bind.
  bool Start(std::string* error);
  // Closes every connection and joins the I/O threads; idempotent.
  void Stop();
  // The bound port (useful with options.port == 0).
  uint16_t port() const;

  // `status` is an object (see StatusJson); the server adds type, v, seq and t_pub_ms.
  void PublishStatus(const nlohmann::json& status);
  void PublishStatus(const Status& status) { PublishStatus(StatusJson(status)); }
  void PublishThumbnail(std::span<const uint8_t> jpeg, double t_s);
  void PublishMapDiff(const MapDiff& diff);
  void PublishSavedPose(const SavedPose& pose);
  // A map was loaded or reset: every client gets a fresh snapshot.
  void ClearMap();
  // A new survey started: the saved-pair frusta are cleared on every client.
  void ClearSavedPoses();

  void SetCommandHandler(CommandHandler handler);
  // Any thread: a new control token (the file was regenerated). Viewers holding the old one
  // lose the control role at once and can only view until they send the new one.
  void SetControlToken(const std::string& token);
  // Replies when the daemon has done the command (fathomd: after the survey folder is open).
  void SetAsyncCommandHandler(AsyncCommandHandler handler);

  std::size_t ClientCount() const;
  std::vector<ClientLinkStats> LinkStats() const;
  WebServerStats Stats() const;
  std::optional<ClientClock> LastClientClock() const;

 private:
  std::unique_ptr<WebServerImpl> impl_;
};

}  // namespace fathom::web
