// WebServer on Boost.Beast: static viewer, survey list and tar downloads, WebSocket feed.
#include "firmware/web/web_server.h"

#include "firmware/web/control_token.h"
#include "firmware/web/http_files.h"

#include <boost/asio/bind_executor.hpp>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/version.hpp>
#include <boost/beast/websocket.hpp>
#include <nettle/base64.h>
#include <nettle/sha2.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <map>
#include <mutex>
#include <thread>

namespace fathom::web {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
namespace fs = std::filesystem;

namespace {

constexpr auto kAcceptRetry = std::chrono::milliseconds(100);  // after an accept error
// Commands of one viewer awaiting their answer before its next message is read (less than
// FeedLimits::max_replies, so their replies always fit in its reply queue).
constexpr int kMaxCommandsInFlight = 8;

int64_t SteadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::string Lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

// Browsers send Origin on every WebSocket handshake; the page's own origin has the same
// host:port as the Host header. Clients without Origin are not browsers (no CSRF risk).
bool OriginAllowed(std::string_view origin, std::string_view host,
                   const std::vector<std::string>& allowed) {
  if (origin.empty()) return true;
  for (const auto& a : allowed) {
    if (a == "*" || Lower(a) == Lower(origin)) return true;
  }
  std::string o = Lower(origin);
  for (const char* scheme : {"http://", "https://"}) {
    if (o.rfind(scheme, 0) == 0) {
      o = o.substr(std::strlen(scheme));
      return !host.empty() && o == Lower(host);
    }
  }
  return false;
}

}  // namespace

class WsSession;

// One counted connection; released when the last session holding it (HTTP, then WebSocket)
// goes.
struct ConnectionSlot {
  explicit ConnectionSlot(std::atomic<std::size_t>* count) : count_(count) {}
  ~ConnectionSlot() { count_->fetch_sub(1); }
  ConnectionSlot(const ConnectionSlot&) = delete;
  ConnectionSlot& operator=(const ConnectionSlot&) = delete;

 private:
  std::atomic<std::size_t>* count_;
};

// Headers on every HTTP response: the control page may not be framed by another site
// (clickjacking), scripts and connections only from the device itself.
template <typename Response>
void SetSecurityHeaders(Response& res) {
  res.set(http::field::server, "fathomd");
  res.set("X-Frame-Options", "DENY");
  res.set("X-Content-Type-Options", "nosniff");
  res.set("Referrer-Policy", "no-referrer");
  res.set("Content-Security-Policy",
          "default-src 'self'; script-src 'self'; connect-src 'self'; img-src 'self' blob: data:; "
          "style-src 'self' 'unsafe-inline'; object-src 'none'; base-uri 'none'; "
          "form-action 'none'; frame-ancestors 'none'");
}

// The report page's CSP: only its own inline script (by its SHA-256) runs, nothing is fetched.
std::string ReportCsp(const std::string& html) {
  const size_t open = html.rfind("<script>");
  const size_t close = html.rfind("</script>");
  std::string hash;
  if (open != std::string::npos && close != std::string::npos && close > open) {
    sha256_ctx ctx;
    sha256_init(&ctx);
    sha256_update(&ctx, close - open - 8, reinterpret_cast<const uint8_t*>(html.data() + open + 8));
    uint8_t digest[SHA256_DIGEST_SIZE];
    sha256_digest(&ctx, sizeof(digest), digest);
    char b64[BASE64_ENCODE_RAW_LENGTH(SHA256_DIGEST_SIZE) + 1] = {};
    base64_encode_raw(b64, sizeof(digest), digest);
    hash = std::string(" 'sha256-") + b64 + "'";
  }
  return "default-src 'none'; script-src" + (hash.empty() ? std::string(" 'none'") : hash) +
         "; style-src 'unsafe-inline'; img-src data: blob:; base-uri 'none'; form-action 'none'; "
         "frame-ancestors 'none'";
}

struct WebServerImpl {
  explicit WebServerImpl(WebServerOptions o) : options(std::move(o)) {}

  WebServerOptions options;

  // Everything below mutex is shared between the publisher and the I/O threads.
  mutable std::mutex mutex;
  Feed feed{options.feed};
  std::map<int, std::weak_ptr<WsSession>> sessions;
  WebServerStats stats;
  std::optional<ClientClock> client_clock;
  std::atomic<uint64_t> status_seq{0};  // publisher side
  std::atomic<uint64_t> statuses_published{0};
  std::atomic<std::size_t> client_count{0};

  std::mutex handler_mutex;
  AsyncCommandHandler handler;

  // The control token may change while running (SetControlToken); sessions remember the
  // generation they were granted control in.
  mutable std::mutex token_mutex;
  std::string token = options.control_token;
  std::atomic<uint64_t> token_generation{0};
  std::string Token() const {
    std::lock_guard lock(token_mutex);
    return token;
  }
  bool TokenMatches(std::string_view candidate) const {
    std::lock_guard lock(token_mutex);
    return !candidate.empty() && !token.empty() && ConstantTimeEquals(candidate, token);
  }

  // Open connections, for max_connections; each session holds a slot.
  std::atomic<std::size_t> connections{0};
  std::optional<asio::steady_timer> accept_retry;

  // The publishers' mailbox: they only ever wait for this lock, held for a pointer swap or a
  // push, never for the I/O threads' encoding. Drain() moves it into the feed on the I/O side.
  struct Op {
    enum class Kind { kDiff, kSaved, kClearMap, kClearSaved } kind;
    MapDiff diff;
    SavedPose pose;
  };
  std::mutex mailbox_mutex;
  std::shared_ptr<const std::string> mailbox_status;
  std::shared_ptr<const std::string> mailbox_thumbnail;
  std::vector<Op> mailbox_ops;
  std::atomic<bool> drain_scheduled{false};
  std::vector<Op> drain_ops;  // drain strand only

  // Declared after the shared state: sessions that die with the io_context still find it.
  asio::io_context ioc{std::max(1, options.io_threads)};
  asio::strand<asio::io_context::executor_type> drain_strand{asio::make_strand(ioc)};
  std::optional<tcp::acceptor> acceptor;
  std::optional<asio::steady_timer> watchdog;
  std::vector<std::thread> threads;
  uint16_t bound_port = 0;
  std::atomic<bool> running{false};

  void Accept();
  void Watchdog();
  // Wakes every idle session, then releases `lock`. Sessions are only let go after the unlock:
  // a session's destructor takes the mutex.
  void WakeAll(std::unique_lock<std::mutex>& lock);
  // Publisher side: queue an operation / wake the drain (at most one pending).
  void Post(Op op) {
    {
      std::lock_guard lock(mailbox_mutex);
      mailbox_ops.push_back(std::move(op));
    }
    ScheduleDrain();
  }
  void ScheduleDrain() {
    if (!drain_scheduled.exchange(true)) asio::post(drain_strand, [this] { Drain(); });
  }
  void Drain();
  void Handle(const Command& cmd, CommandDone done) {
    AsyncCommandHandler h;
    {
      std::lock_guard lock(handler_mutex);
      h = handler;
    }
    if (!h) return done({false, "the device does not accept commands yet", {}});
    h(cmd, std::move(done));
  }
};

// One viewer's WebSocket: a read loop for commands, and a write chain that always sends the
// highest-priority pending message (Feed::Next). At most one write is in flight.
class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  WsSession(WebServerImpl* server, tcp::socket&& socket, std::shared_ptr<ConnectionSlot> slot)
      : server_(server), ws_(std::move(socket)), slot_(std::move(slot)) {}

  ~WsSession() {
    std::lock_guard lock(server_->mutex);
    server_->feed.RemoveClient(id_);
    server_->sessions.erase(id_);
    server_->stats.clients = server_->feed.clients();
    server_->client_count = server_->stats.clients;
  }

  void Run(http::request<http::string_body> req, std::string peer) {
    {
      std::lock_guard lock(server_->mutex);
      id_ = server_->feed.AddClient(std::move(peer));
      server_->sessions[id_] = weak_from_this();
      server_->stats.clients = server_->feed.clients();
      server_->client_count = server_->stats.clients;
    }
    beast::get_lowest_layer(ws_).expires_never();
    auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::server);
    timeouts.idle_timeout = std::chrono::seconds(20);
    ws_.set_option(timeouts);
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "fathomd"); }));
    ws_.read_message_max(server_->options.max_message_bytes);
    ws_.auto_fragment(false);
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().set_option(tcp::no_delay(true), ec);
    tokens_ = server_->options.message_burst;
    last_refill_ns_ = SteadyNs();
    ws_.async_accept(req, beast::bind_front_handler(&WsSession::OnAccept, shared_from_this()));
  }

  // From any thread: schedule Pump() unless a write or a wake is already pending.
  void WakeLocked() {
    if (idle_) {
      idle_ = false;
      asio::post(ws_.get_executor(),
                 beast::bind_front_handler(&WsSession::Pump, shared_from_this()));
    }
  }

  // From the watchdog: how long the current write has waited, in seconds.
  double WriteWaitS(int64_t now_ns) const {
    const int64_t started = write_started_ns_.load();
    return started == 0 ? 0.0 : (now_ns - started) * 1e-9;
  }

  void Kill() {
    asio::post(ws_.get_executor(), [self = shared_from_this()] {
      beast::error_code ec;
      beast::get_lowest_layer(self->ws_).socket().shutdown(tcp::socket::shutdown_both, ec);
      beast::get_lowest_layer(self->ws_).socket().close(ec);
    });
  }

 private:
  void OnAccept(beast::error_code ec) {
    if (ec) return;
    accepted_ = true;
    Read();
    Pump();
  }

  void Read() {
    ws_.async_read(read_buffer_, beast::bind_front_handler(&WsSession::OnRead, shared_from_this()));
  }

  bool TakeToken() {
    const int64_t now = SteadyNs();
    tokens_ = std::min(server_->options.message_burst,
                       tokens_ + (now - last_refill_ns_) * 1e-9 * server_->options.message_rate_hz);
    last_refill_ns_ = now;
    if (tokens_ < 1) return false;
    tokens_ -= 1;
    return true;
  }

  void Reply(std::string text) {
    std::lock_guard lock(server_->mutex);
    server_->feed.QueueReply(id_, std::move(text));
  }

  void OnRead(beast::error_code ec, std::size_t) {
    if (ec) return;  // closed, too big (Beast answers 1009), or timed out
    const bool text = ws_.got_text();
    const std::string message = beast::buffers_to_string(read_buffer_.data());
    read_buffer_.consume(read_buffer_.size());
    if (!TakeToken()) {
      std::lock_guard lock(server_->mutex);
      ++server_->stats.rate_limited;
      if (++rate_violations_ <= 3) {
        server_->feed.QueueReply(
            id_, ErrorJson(0, "rate_limited",
                           "too many messages; at most " +
                               std::to_string(static_cast<int>(server_->options.message_rate_hz)) +
                               " per second"));
      }
    } else if (!text) {
      std::lock_guard lock(server_->mutex);
      ++server_->stats.messages_rejected;
      server_->feed.QueueReply(id_,
                               ErrorJson(0, "bad_request", "binary messages are not accepted"));
    } else {
      rate_violations_ = 0;
      HandleText(message);
    }
    Pump();
    // Back-pressure instead of loss: with kMaxCommandsInFlight commands of this viewer still
    // waiting for their answer, its next message stays in the socket until one is answered, so
    // a burst of commands is neither dropped nor pushes older replies out of its reply queue.
    if (commands_in_flight_.load() >= kMaxCommandsInFlight) {
      read_paused_ = true;
      return;
    }
    Read();
  }

  void HandleText(const std::string& message) {
    ClientMessage msg;
    std::string error;
    if (!ParseClientMessage(message, &msg, &error)) {
      {
        std::lock_guard lock(server_->mutex);
        ++server_->stats.messages_rejected;
      }
      Reply(ErrorJson(msg.id, "bad_request", error));
      return;
    }
    switch (msg.type) {
      case ClientMessage::Type::kHello: {
        const uint64_t generation = server_->token_generation.load();
        const bool control = server_->TokenMatches(msg.token);
        control_ = control;
        control_generation_ = generation;
        nlohmann::json hello = {{"type", "hello"},           {"id", msg.id},
                                {"v", kProtocolVersion},     {"role", control ? "control" : "view"},
                                {"token_accepted", control}, {"server_t_ms", UnixMs()}};
        if (!msg.token.empty() && !control) hello["message"] = "the control token is not valid";
        std::lock_guard lock(server_->mutex);
        server_->feed.SetControl(id_, control);
        if (msg.client_time_ms) server_->client_clock = ClientClock{*msg.client_time_ms, UnixMs()};
        if (!msg.token.empty() && !control) ++server_->stats.unauthorized;
        server_->feed.QueueReply(id_, hello.dump());
        return;
      }
      case ClientMessage::Type::kPing: {
        nlohmann::json pong = {
            {"type", "pong"}, {"id", msg.id}, {"t_ms", msg.t_ms}, {"server_t_ms", UnixMs()}};
        Reply(pong.dump());
        return;
      }
      case ClientMessage::Type::kCommand: {
        if (control_ && control_generation_ != server_->token_generation.load()) {
          control_ = false;  // the token was regenerated since this viewer's hello
          std::lock_guard lock(server_->mutex);
          server_->feed.SetControl(id_, false);
        }
        if (!control_) {
          {
            std::lock_guard lock(server_->mutex);
            ++server_->stats.unauthorized;
          }
          Reply(ErrorJson(msg.id, "unauthorized",
                          std::string("command \"") + CommandName(msg.command.kind) +
                              "\" needs the control token (send it in a hello message)"));
          return;
        }
        // The handler runs without the feed lock: it may publish. Its reply may come later
        // from another thread; it is queued like any reply and wakes the writer.
        commands_in_flight_.fetch_add(1);
        // The answer holds the session: while its reading is paused (OnRead) nothing else may.
        server_->Handle(msg.command, [self = shared_from_this(), id = msg.id,
                                      kind = msg.command.kind](CommandReply reply) {
          {
            std::lock_guard lock(self->server_->mutex);
            self->server_->feed.QueueReply(self->id_, ReplyJson(id, kind, reply));
            self->WakeLocked();
          }
          if (self->commands_in_flight_.fetch_sub(1) == kMaxCommandsInFlight) {
            asio::post(self->ws_.get_executor(), [self] {
              if (!self->read_paused_) return;
              self->read_paused_ = false;
              self->Read();
            });
          }
        });
        return;
      }
    }
  }

  // On the strand: start the next write if none is in flight.
  void Pump() {
    if (writing_ || !accepted_) return;
    {
      std::lock_guard lock(server_->mutex);
      if (!server_->feed.Next(id_, &out_, &chunk_)) {
        idle_ = true;  // under the lock, so a publisher that follows sees it and wakes us
        return;
      }
      idle_ = false;
    }
    writing_ = true;
    write_started_ns_.store(SteadyNs());
    ws_.binary(out_.binary);
    asio::const_buffer buffer = out_.chunk != nullptr
                                    ? asio::const_buffer(out_.chunk->data(), out_.chunk->size())
                                    : asio::const_buffer(out_.shared->data(), out_.shared->size());
    ws_.async_write(buffer, beast::bind_front_handler(&WsSession::OnWrite, shared_from_this()));
  }

  void OnWrite(beast::error_code ec, std::size_t) {
    writing_ = false;
    write_started_ns_.store(0);
    if (ec) {
      std::lock_guard lock(server_->mutex);
      idle_ = false;  // never wake a dead session
      return;
    }
    {
      std::lock_guard lock(server_->mutex);
      server_->feed.Sent(id_, out_);
    }
    out_ = Outgoing{};
    Pump();
  }

  WebServerImpl* server_;
  websocket::stream<beast::tcp_stream> ws_;
  std::shared_ptr<ConnectionSlot> slot_;
  beast::flat_buffer read_buffer_;
  int id_ = 0;
  // Strand-only state.
  bool accepted_ = false;
  bool writing_ = false;
  bool control_ = false;
  uint64_t control_generation_ = 0;
  bool read_paused_ = false;  // see OnRead
  // Commands handed to the daemon and not yet answered (answers come from other threads).
  std::atomic<int> commands_in_flight_{0};
  Outgoing out_;
  std::vector<uint8_t> chunk_;
  double tokens_ = 0;
  int64_t last_refill_ns_ = 0;
  int rate_violations_ = 0;
  // Guarded by server_->mutex.
  bool idle_ = false;
  std::atomic<int64_t> write_started_ns_{0};
};

// One HTTP connection: static files, the survey API and downloads; hands WebSocket upgrades
// to a WsSession.
class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(WebServerImpl* server, tcp::socket&& socket, std::shared_ptr<ConnectionSlot> slot)
      : server_(server), stream_(std::move(socket)), slot_(std::move(slot)) {}

  void Run() {
    asio::dispatch(stream_.get_executor(),
                   beast::bind_front_handler(&HttpSession::Read, shared_from_this()));
  }

 private:
  void Read() {
    parser_.emplace();
    parser_->header_limit(8 * 1024);
    parser_->body_limit(4 * 1024);
    stream_.expires_after(
        std::chrono::milliseconds(static_cast<int64_t>(1000 * server_->options.header_timeout_s)));
    http::async_read(stream_, buffer_, *parser_,
                     beast::bind_front_handler(&HttpSession::OnRead, shared_from_this()));
  }

  void OnRead(beast::error_code ec, std::size_t) {
    if (ec) return;
    http::request<http::string_body> req = parser_->release();
    {
      std::lock_guard lock(server_->mutex);
      ++server_->stats.http_requests;
    }
    const std::string_view host(req[http::field::host].data(), req[http::field::host].size());
    if (!HostAllowed(host, server_->options.allowed_hosts)) {
      {
        std::lock_guard lock(server_->mutex);
        ++server_->stats.host_rejected;
      }
      spdlog::warn("web: request for host \"{}\" refused", std::string(host.substr(0, 100)));
      return SendText(req, http::status::misdirected_request,
                      "this device answers to its IP address or its own name only\n");
    }
    if (websocket::is_upgrade(req)) {
      Upgrade(std::move(req));
      return;
    }
    Handle(std::move(req));
  }

  void Upgrade(http::request<http::string_body> req) {
    if (req.target() != "/ws") {
      return SendText(req, http::status::not_found, "WebSocket is at /ws\n");
    }
    const bool origin_ok = OriginAllowed(
        std::string_view(req[http::field::origin].data(), req[http::field::origin].size()),
        std::string_view(req[http::field::host].data(), req[http::field::host].size()),
        server_->options.allowed_origins);
    std::size_t clients;
    {
      std::lock_guard lock(server_->mutex);
      clients = server_->feed.clients();
      if (!origin_ok) ++server_->stats.ws_rejected_origin;
      if (origin_ok && clients >= server_->options.max_clients) ++server_->stats.ws_rejected_full;
    }
    if (!origin_ok) {
      spdlog::warn("web: WebSocket from origin {} refused", std::string(req[http::field::origin]));
      return SendText(req, http::status::forbidden, "WebSocket origin not allowed\n");
    }
    if (clients >= server_->options.max_clients) {
      return SendText(req, http::status::service_unavailable, "too many viewers connected\n");
    }
    beast::error_code ec;
    const auto remote = stream_.socket().remote_endpoint(ec);
    const std::string peer =
        ec ? "?" : remote.address().to_string() + ":" + std::to_string(remote.port());
    std::make_shared<WsSession>(server_, stream_.release_socket(), slot_)
        ->Run(std::move(req), peer);
  }

  void Reject(const http::request<http::string_body>& req, http::status status,
              const std::string& why) {
    {
      std::lock_guard lock(server_->mutex);
      ++server_->stats.http_rejected;
    }
    SendText(req, status, why + "\n");
  }

  void Handle(http::request<http::string_body> req) {
    if (req.method() != http::verb::get && req.method() != http::verb::head) {
      return Reject(req, http::status::method_not_allowed, "only GET and HEAD are served");
    }
    const std::string target(req.target());
    const std::string path = target.substr(0, target.find('?'));
    if (path == "/api/info") {
      nlohmann::json info;
      {
        std::lock_guard lock(server_->mutex);
        info = {{"protocol", kProtocolVersion},
                {"clients", server_->feed.clients()},
                {"points", server_->feed.points()},
                {"keyframes", server_->feed.keyframes()},
                {"saved_poses", server_->feed.saved_poses()}};
      }
      return SendJson(req, info);
    }
    const bool survey_api = path == "/api/surveys" || path.rfind("/api/surveys/", 0) == 0;
    if (survey_api && !server_->TokenMatches(
                          RequestToken(std::string_view(req[http::field::authorization].data(),
                                                        req[http::field::authorization].size()),
                                       target))) {
      {
        std::lock_guard lock(server_->mutex);
        ++server_->stats.unauthorized;
      }
      return SendText(req, http::status::unauthorized,
                      "surveys need the control token (Authorization: Bearer <token>, or "
                      "?token=<token> on a download link)\n");
    }
    if (path == "/api/surveys" || path == "/api/surveys/") {
      if (server_->options.surveys_dir.empty())
        return SendJson(req, {{"surveys", nlohmann::json::array()}});
      return SendJson(req, ListSurveys(server_->options.surveys_dir));
    }
    if (path.rfind("/api/surveys/", 0) == 0) {
      std::string name = path.substr(std::strlen("/api/surveys/"));
      constexpr std::string_view kReport = "/report.html";
      if (name.size() > kReport.size() && name.ends_with(kReport)) {
        name.resize(name.size() - kReport.size());
        if (!ValidSurveyName(name) || !server_->options.survey_report) {
          return Reject(req, http::status::not_found, "no such survey report");
        }
        return SendReport(req, name);
      }
      if (name.size() < 5 || name.substr(name.size() - 4) != ".tar") {
        return Reject(req, http::status::not_found, "downloads are /api/surveys/<name>.tar");
      }
      name.resize(name.size() - 4);
      if (!ValidSurveyName(name) || server_->options.surveys_dir.empty()) {
        return Reject(req, http::status::bad_request, "survey name must be [A-Za-z0-9._-]");
      }
      return SendTar(req, name);
    }
    if (path.rfind("/api/", 0) == 0) return Reject(req, http::status::not_found, "no such API");
    fs::path file;
    std::string error;
    if (!ResolveStaticPath(server_->options.static_dir, target, &file, &error)) {
      spdlog::warn("web: refused {}: {}", target.substr(0, 200), error);
      return Reject(req, http::status::forbidden, error);
    }
    http::file_body::value_type body;
    beast::error_code ec;
    body.open(file.c_str(), beast::file_mode::scan, ec);
    if (ec) return SendText(req, http::status::not_found, "not found\n");
    const auto size = body.size();
    http::response<http::file_body> res{std::piecewise_construct, std::make_tuple(std::move(body)),
                                        std::make_tuple(http::status::ok, req.version())};
    SetSecurityHeaders(res);
    res.set(http::field::content_type, MimeType(file));
    res.set(http::field::cache_control, "no-cache");
    res.content_length(size);
    res.keep_alive(req.keep_alive());
    if (req.method() == http::verb::head) {
      http::response<http::empty_body> head{http::status::ok, req.version()};
      SetSecurityHeaders(head);
      head.set(http::field::content_type, MimeType(file));
      head.content_length(size);
      head.keep_alive(req.keep_alive());
      return Send(std::move(head));
    }
    Send(std::move(res));
  }

  void SendReport(const http::request<http::string_body>& req, const std::string& name) {
    std::string html, error;
    int status = 500;
    if (!server_->options.survey_report(name, &html, &status, &error)) {
      return Reject(req, static_cast<http::status>(status), error);
    }
    http::response<http::string_body> res{http::status::ok, req.version()};
    SetSecurityHeaders(res);
    res.set(http::field::content_type, "text/html; charset=utf-8");
    res.set("Content-Security-Policy", ReportCsp(html));
    res.set(http::field::cache_control, "no-store");
    res.body() = std::move(html);
    res.prepare_payload();
    res.keep_alive(req.keep_alive());
    Send(std::move(res));
  }

  void SendJson(const http::request<http::string_body>& req, const nlohmann::json& j) {
    http::response<http::string_body> res{http::status::ok, req.version()};
    SetSecurityHeaders(res);
    res.set(http::field::content_type, "application/json");
    res.set(http::field::cache_control, "no-store");
    res.body() = j.dump();
    res.prepare_payload();
    res.keep_alive(req.keep_alive());
    Send(std::move(res));
  }

  void SendText(const http::request<http::string_body>& req, http::status status,
                std::string text) {
    http::response<http::string_body> res{status, req.version()};
    SetSecurityHeaders(res);
    res.set(http::field::content_type, "text/plain; charset=utf-8");
    res.body() = std::move(text);
    res.prepare_payload();
    res.keep_alive(req.keep_alive());
    Send(std::move(res));
  }

  template <typename Body>
  void Send(http::response<Body>&& res) {
    auto sp = std::make_shared<http::response<Body>>(std::move(res));
    response_ = sp;
    stream_.expires_after(std::chrono::seconds(30));
    http::async_write(
        stream_, *sp,
        beast::bind_front_handler(&HttpSession::OnWrite, shared_from_this(), sp->need_eof()));
  }

  void OnWrite(bool close, beast::error_code ec, std::size_t) {
    response_.reset();
    if (ec) return;
    if (close) {
      stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
      return;
    }
    Read();
  }

  // A survey folder as a tar stream: header first, then 64 KiB pieces read as they are sent.
  void SendTar(const http::request<http::string_body>& req, const std::string& name) {
    const fs::path dir = server_->options.surveys_dir / name;
    tar_ = std::make_unique<TarStream>();
    std::string error;
    std::error_code ec;
    if (fs::is_symlink(dir, ec) || !fs::is_directory(dir, ec)) {
      tar_.reset();
      return Reject(req, http::status::not_found, "no survey named " + name);
    }
    if (!tar_->Open(dir, name, &error)) {
      tar_.reset();
      spdlog::error("web: survey download refused: {}", error);
      return SendText(req, http::status::internal_server_error, error + "\n");
    }
    tar_res_ = std::make_unique<http::response<http::buffer_body>>(http::status::ok, req.version());
    SetSecurityHeaders(*tar_res_);
    tar_res_->set(http::field::content_type, "application/x-tar");
    tar_res_->set(http::field::content_disposition, "attachment; filename=\"" + name + ".tar\"");
    tar_res_->content_length(tar_->TotalBytes());
    tar_res_->keep_alive(false);
    tar_res_->body().data = nullptr;
    tar_res_->body().more = true;
    tar_sr_ = std::make_unique<http::response_serializer<http::buffer_body>>(*tar_res_);
    tar_buffer_.resize(64 * 1024);
    head_only_ = req.method() == http::verb::head;
    stream_.expires_after(std::chrono::seconds(60));
    http::async_write_header(
        stream_, *tar_sr_, beast::bind_front_handler(&HttpSession::OnTarWrite, shared_from_this()));
  }

  void OnTarWrite(beast::error_code ec, std::size_t) {
    if (ec == http::error::need_buffer) ec = {};
    if (ec || head_only_ || tar_sr_->is_done()) {
      tar_sr_.reset();
      tar_res_.reset();
      tar_.reset();
      beast::error_code ignored;
      stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
      return;
    }
    const std::size_t n = tar_->Read(tar_buffer_);
    if (tar_->failed()) {
      // Never zeros in place of a file: the download stops short of its Content-Length, so
      // the phone's browser reports it failed.
      spdlog::error("web: survey download aborted: {}", tar_->failure());
      tar_sr_.reset();
      tar_res_.reset();
      tar_.reset();
      beast::error_code ignored;
      stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
      stream_.socket().close(ignored);
      return;
    }
    tar_res_->body().data = n > 0 ? tar_buffer_.data() : nullptr;
    tar_res_->body().size = n;
    tar_res_->body().more = !tar_->Done();
    stream_.expires_after(std::chrono::seconds(60));
    http::async_write(stream_, *tar_sr_,
                      beast::bind_front_handler(&HttpSession::OnTarWrite, shared_from_this()));
  }

  WebServerImpl* server_;
  beast::tcp_stream stream_;
  std::shared_ptr<ConnectionSlot> slot_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<void> response_;
  std::unique_ptr<TarStream> tar_;
  std::unique_ptr<http::response<http::buffer_body>> tar_res_;
  std::unique_ptr<http::response_serializer<http::buffer_body>> tar_sr_;
  std::vector<uint8_t> tar_buffer_;
  bool head_only_ = false;
};

// Out of file descriptors (EMFILE, ENFILE) or any other accept error: accepting pauses for
// kAcceptRetry and is tried again, never re-armed at once (that was a busy loop). Over
// max_connections a new connection is closed at once; the ones held go on.
void WebServerImpl::Accept() {
  acceptor->async_accept(asio::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
    if (!running.load()) return;
    if (ec) {
      uint64_t errors;
      {
        std::lock_guard lock(mutex);
        errors = ++stats.accept_errors;
      }
      if (errors == 1 || errors % 100 == 0) {
        spdlog::warn("web: accept failed ({}); pausing new connections for {} ms ({} so far)",
                     ec.message(), kAcceptRetry.count(), errors);
      }
      accept_retry->expires_after(kAcceptRetry);
      accept_retry->async_wait([this](beast::error_code wait_ec) {
        if (!wait_ec && running.load()) Accept();
      });
      return;
    }
    if (connections.fetch_add(1) >= options.max_connections) {
      connections.fetch_sub(1);
      beast::error_code ignored;
      socket.close(ignored);
      std::lock_guard lock(mutex);
      if (++stats.connections_refused == 1) {
        spdlog::warn("web: {} connections open; further ones are closed", options.max_connections);
      }
    } else {
      auto slot = std::make_shared<ConnectionSlot>(&connections);
      std::make_shared<HttpSession>(this, std::move(socket), std::move(slot))->Run();
    }
    Accept();
  });
}

void WebServerImpl::Watchdog() {
  watchdog->expires_after(std::chrono::seconds(1));
  watchdog->async_wait([this](beast::error_code ec) {
    if (ec || !running.load()) return;
    const int64_t now = SteadyNs();
    std::vector<std::shared_ptr<WsSession>> live;  // released after the unlock
    std::vector<WsSession*> stalled;
    {
      std::lock_guard lock(mutex);
      for (auto& [id, weak] : sessions) {
        auto s = weak.lock();
        if (s == nullptr) continue;
        const double wait_s = s->WriteWaitS(now);
        if (ClientLinkStats* st = feed.MutableStats(id)) st->write_in_flight_s = wait_s;
        if (wait_s > options.write_stall_timeout_s) {
          stalled.push_back(s.get());
          ++stats.stalled_dropped;
        }
        live.push_back(std::move(s));
      }
    }
    for (WsSession* s : stalled) {
      spdlog::warn("web: dropping a viewer that stopped reading");
      s->Kill();
    }
    Watchdog();
  });
}

void WebServerImpl::WakeAll(std::unique_lock<std::mutex>& lock) {
  thread_local std::vector<std::shared_ptr<WsSession>> keep;  // reused: no per-call allocation
  for (auto& [id, weak] : sessions) {
    if (auto s = weak.lock()) {
      s->WakeLocked();
      keep.push_back(std::move(s));
    }
  }
  lock.unlock();
  keep.clear();
}

void WebServerImpl::Drain() {
  drain_scheduled = false;  // anything published from here on schedules another drain
  std::shared_ptr<const std::string> status, thumbnail;
  {
    std::lock_guard lock(mailbox_mutex);
    status.swap(mailbox_status);
    thumbnail.swap(mailbox_thumbnail);
    drain_ops.swap(mailbox_ops);
  }
  std::unique_lock lock(mutex);
  if (status != nullptr) feed.SetStatus(std::move(status));
  if (thumbnail != nullptr) feed.SetThumbnailFrame(std::move(thumbnail));
  for (const Op& op : drain_ops) {
    switch (op.kind) {
      case Op::Kind::kDiff:
        feed.ApplyMapDiff(op.diff);
        break;
      case Op::Kind::kSaved:
        feed.AddSavedPose(op.pose);
        break;
      case Op::Kind::kClearMap:
        feed.ClearMap();
        break;
      case Op::Kind::kClearSaved:
        feed.ClearSavedPoses();
        break;
    }
  }
  WakeAll(lock);
  drain_ops.clear();  // the diffs are freed outside both locks
}

WebServer::WebServer(WebServerOptions options)
    : impl_(std::make_unique<WebServerImpl>(std::move(options))) {}

WebServer::~WebServer() { Stop(); }

bool WebServer::Start(std::string* error) {
  WebServerImpl& s = *impl_;
  if (s.running.load()) return true;
  beast::error_code ec;
  const auto address = asio::ip::make_address(s.options.bind_address, ec);
  if (ec) {
    *error = "web server bind address \"" + s.options.bind_address + "\" is not an IP address";
    return false;
  }
  s.acceptor.emplace(s.ioc);
  const tcp::endpoint endpoint(address, s.options.port);
  s.acceptor->open(endpoint.protocol(), ec);
  if (!ec) s.acceptor->set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) s.acceptor->bind(endpoint, ec);
  if (!ec) s.acceptor->listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    *error = "web server cannot listen on " + s.options.bind_address + ":" +
             std::to_string(s.options.port) + " (" + ec.message() + ")";
    s.acceptor.reset();
    return false;
  }
  s.bound_port = s.acceptor->local_endpoint(ec).port();
  s.running = true;
  s.watchdog.emplace(s.ioc);
  s.accept_retry.emplace(s.ioc);
  s.Accept();
  s.Watchdog();
  const int n = std::max(1, s.options.io_threads);
  for (int i = 0; i < n; ++i) s.threads.emplace_back([&s] { s.ioc.run(); });
  spdlog::info("web: serving {} on {}:{}", s.options.static_dir.string(), s.options.bind_address,
               s.bound_port);
  return true;
}

void WebServer::Stop() {
  WebServerImpl& s = *impl_;
  if (!s.running.exchange(false)) return;
  asio::post(s.ioc, [&s] {
    beast::error_code ec;
    if (s.acceptor) s.acceptor->close(ec);
    if (s.watchdog) s.watchdog->cancel();
    if (s.accept_retry) s.accept_retry->cancel();
  });
  std::vector<std::shared_ptr<WsSession>> live;  // released after the unlock
  {
    std::lock_guard lock(s.mutex);
    for (auto& [id, weak] : s.sessions) {
      if (auto session = weak.lock()) live.push_back(std::move(session));
    }
  }
  for (auto& session : live) session->Kill();
  live.clear();
  // Give the closes a moment to go out, then stop.
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  s.ioc.stop();
  for (auto& t : s.threads) t.join();
  s.threads.clear();
}

uint16_t WebServer::port() const { return impl_->bound_port; }

void WebServer::PublishStatus(const nlohmann::json& status) {
  nlohmann::json j = status.is_object() ? status : nlohmann::json::object();
  WebServerImpl& s = *impl_;
  j["type"] = "status";
  j["v"] = kProtocolVersion;
  j["seq"] = ++s.status_seq;
  j["clients"] = s.client_count.load();
  j["t_pub_ms"] = UnixMs();
  auto text = std::make_shared<const std::string>(
      j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
  {
    std::lock_guard lock(s.mailbox_mutex);
    s.mailbox_status = std::move(text);  // an undrained older status is simply replaced
  }
  s.statuses_published.fetch_add(1);
  s.ScheduleDrain();
}

void WebServer::PublishThumbnail(std::span<const uint8_t> jpeg, double t_s) {
  auto frame = Feed::MakeThumbnailFrame(jpeg, t_s);
  {
    std::lock_guard lock(impl_->mailbox_mutex);
    impl_->mailbox_thumbnail = std::move(frame);
  }
  impl_->ScheduleDrain();
}

void WebServer::PublishMapDiff(const MapDiff& diff) {
  impl_->Post({WebServerImpl::Op::Kind::kDiff, diff, {}});
}

void WebServer::PublishSavedPose(const SavedPose& pose) {
  impl_->Post({WebServerImpl::Op::Kind::kSaved, {}, pose});
}

void WebServer::ClearMap() { impl_->Post({WebServerImpl::Op::Kind::kClearMap, {}, {}}); }

void WebServer::ClearSavedPoses() { impl_->Post({WebServerImpl::Op::Kind::kClearSaved, {}, {}}); }

void WebServer::SetCommandHandler(CommandHandler handler) {
  SetAsyncCommandHandler(
      [handler = std::move(handler)](const Command& c, CommandDone done) { done(handler(c)); });
}

void WebServer::SetControlToken(const std::string& token) {
  {
    std::lock_guard lock(impl_->token_mutex);
    if (impl_->token == token) return;
    impl_->token = token;
  }
  impl_->token_generation.fetch_add(1);
}

void WebServer::SetAsyncCommandHandler(AsyncCommandHandler handler) {
  std::lock_guard lock(impl_->handler_mutex);
  impl_->handler = std::move(handler);
}

std::size_t WebServer::ClientCount() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->feed.clients();
}

std::vector<ClientLinkStats> WebServer::LinkStats() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->feed.Stats();
}

WebServerStats WebServer::Stats() const {
  std::lock_guard lock(impl_->mutex);
  WebServerStats s = impl_->stats;
  s.clients = impl_->feed.clients();
  s.statuses_published = impl_->statuses_published.load();
  return s;
}

std::optional<ClientClock> WebServer::LastClientClock() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->client_clock;
}

}  // namespace fathom::web
