// fathom-soak: fathomd on the virtual rig in real time for hours, driven as a surveyor would
// (`make soak HOURS=N`, tests/soak/run.sh). Two phones (a control phone that starts and stops
// surveys and saves and loads maps, a viewer that only watches) and an HTTP poller as the
// viewer page does; every --sample-s the daemon's RSS, open descriptors, threads, tracking
// latency p50/p99 and drop counters go to curve.csv (one line per sample, flushed), then
// summary.txt at the end. Exit 0 when nothing grew (the rule is in GrowthVerdict), 1 otherwise.
// Threads: main (spawns, samples, judges), one per phone, one for the HTTP poller.
#include "tests/e2e/e2e_support.h"

#include <boost/beast/http.hpp>
#include <dirent.h>
#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace {

using namespace fathom::e2e;  // NOLINT(google-build-using-namespace): test helpers
namespace http = boost::beast::http;

struct Options {
  std::string bin;  // folder holding fathomd, fathom, fathom-virtual-rig
  std::string out;  // run folder: curve.csv, events.csv, summary.txt, logs, data/
  double hours = 0.05;
  double sample_s = 10;
  double survey_s = 150;  // each survey's length
  double idle_s = 30;     // between surveys (after the map is saved and loaded): more than the
                          // 12.7 s after which a daemon lost with no survey open starts a new map
  int port = 18590;
  int width = 752, height = 480;
  double rate_hz = 10;
};

// What the phones saw since the last sample (reset by each sample) and in total.
struct Observed {
  std::mutex mu;
  std::vector<double> frame_ms;  // stage_ms.frame: the tracking thread's time per pair
  std::vector<double> age_ms;    // trigger -> status received by the phone
  int statuses = 0, tracked = 0;
  json last;  // the newest status
  int cmds_ok = 0, cmds_failed = 0, http_ok = 0, http_failed = 0, phone_errors = 0;
};

double NowUnixMs() {
  return std::chrono::duration<double, std::milli>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1,
                    static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5))];
}

void Record(Observed* seen, const json& s) {
  std::lock_guard<std::mutex> lock(seen->mu);
  ++seen->statuses;
  seen->tracked += s.contains("pose") && s["pose"].is_array();
  if (s.contains("stage_ms") && s["stage_ms"].is_object()) {
    seen->frame_ms.push_back(s["stage_ms"].value("frame", 0.0));
  }
  const double t = s.value("t_trigger_ms", 0.0);
  if (t > 0) seen->age_ms.push_back(NowUnixMs() - t);
  seen->last = s;
}

// Reads messages until `until`, recording statuses; the reply/error with `id` if one came.
std::optional<json> Pump(Phone* phone, Observed* seen, Clock::time_point until, int id = -1) {
  while (Clock::now() < until) {
    auto m = phone->Next();
    if (!m) return json{{"type", "disconnected"}};
    const std::string type = m->value("type", "");
    if (type == "status") Record(seen, *m);
    if ((type == "reply" || type == "error") && id >= 0 && m->value("id", -1) == id) return m;
  }
  return std::nullopt;
}

class EventLog {
 public:
  explicit EventLog(const std::string& path) : f_(std::fopen(path.c_str(), "w")) {
    if (f_) std::fprintf(f_, "t_s,event,ok,detail\n");
  }
  ~EventLog() {
    if (f_) std::fclose(f_);
  }
  void Add(double t_s, const std::string& event, bool ok, const std::string& detail) {
    std::lock_guard<std::mutex> lock(mu_);
    if (!f_) return;
    std::string d = detail;
    std::replace(d.begin(), d.end(), ',', ';');
    std::replace(d.begin(), d.end(), '\n', ' ');
    std::fprintf(f_, "%.1f,%s,%d,%s\n", t_s, event.c_str(), ok ? 1 : 0, d.c_str());
    std::fflush(f_);
  }

 private:
  std::mutex mu_;
  FILE* f_;
};

std::string Trimmed(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

bool Hello(Phone* phone, const std::string& token) {
  json hello = {{"type", "hello"}, {"v", 1}, {"id", 0}};
  if (!token.empty()) hello["token"] = token;
  phone->Send(hello);
  auto answer = phone->NextOfType("hello", std::chrono::seconds(10));
  return answer && (token.empty() || answer->value("role", "") == "control");
}

// The surveyor: start, survey, stop, save the map, load the base map back, wait; again until
// `stop`. Old survey folders beyond the last two are checked and removed (the disk stays flat).
void ControlPhone(const Options& o, const fs::path& data, const std::string& token,
                  const Clock::time_point t0, std::atomic<bool>* stop, Observed* seen,
                  EventLog* events) {
  Phone phone(o.port);
  auto t_s = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  if (!phone.Connect(std::chrono::seconds(30)) || !Hello(&phone, token)) {
    events->Add(t_s(), "control_connect", false, "no control hello");
    std::lock_guard<std::mutex> lock(seen->mu);
    ++seen->phone_errors;
    return;
  }
  int id = 1;
  bool have_base = false;
  std::vector<std::string> surveys;
  auto command = [&](const std::string& cmd, const json& args, bool must) {
    const int this_id = id++;
    phone.Send({{"type", "cmd"}, {"id", this_id}, {"cmd", cmd}, {"args", args}});
    const auto sent = Clock::now();
    auto r = Pump(&phone, seen, Clock::now() + std::chrono::seconds(60), this_id);
    const bool ok = r && r->value("type", "") == "reply";
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - sent).count();
    events->Add(t_s(), cmd, ok,
                (r ? r->value("message", r->value("type", "")) : std::string("no answer")) + " (" +
                    std::to_string(static_cast<int>(ms)) + " ms)");
    std::lock_guard<std::mutex> lock(seen->mu);
    if (ok) {
      ++seen->cmds_ok;
    } else if (must) {
      ++seen->cmds_failed;
    }
    return r ? *r : json{{"type", "none"}};
  };
  auto wait = [&](double seconds) {
    const auto until = Clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 1000));
    while (!stop->load() && Clock::now() < until) {
      auto r = Pump(&phone, seen, std::min(until, Clock::now() + std::chrono::seconds(1)));
      if (r && r->value("type", "") == "disconnected") return false;
    }
    return true;
  };
  while (!stop->load()) {
    const json started = command("start", json::object(), true);
    if (started.value("type", "") == "disconnected") break;
    const std::string name = started.value("survey", "");
    if (!wait(o.survey_s)) break;
    command("stop", json::object(), true);
    if (stop->load()) break;
    if (!name.empty()) surveys.push_back(name);
    // A map exists once something was tracked; "no map yet" is not the daemon's fault.
    const json saved = command("save_map", {{"name", "soak-latest"}}, false);
    if (!have_base && saved.value("type", "") == "reply") {
      have_base = command("save_map", {{"name", "soak-base"}}, true).value("type", "") == "reply";
    }
    if (have_base) command("load_map", {{"name", "soak-base"}}, true);
    while (surveys.size() > 2) {
      const fs::path old = data / "surveys" / surveys.front();
      const std::string log = (fs::path(o.out) / "check.log").string();
      const pid_t check = Spawn({o.bin + "/fathom", "survey", "check", old.string()}, log);
      const auto code = WaitExit(check, std::chrono::seconds(120));
      const bool ok = code && *code == 0;
      events->Add(t_s(), "survey_check", ok, surveys.front() + ": " + Trimmed(ReadFile(log)));
      if (!ok) {
        std::lock_guard<std::mutex> lock(seen->mu);
        ++seen->cmds_failed;
      }
      std::error_code ec;
      fs::remove_all(old, ec);
      surveys.erase(surveys.begin());
    }
    if (!wait(o.idle_s)) break;
  }
  if (!stop->load()) {
    events->Add(t_s(), "control_phone", false, "the daemon closed the connection");
    std::lock_guard<std::mutex> lock(seen->mu);
    ++seen->phone_errors;
  }
}

// A viewer: no token, watches statuses until `stop`; reconnects when dropped (counted).
void ViewerPhone(const Options& o, std::atomic<bool>* stop, Observed* seen, EventLog* events,
                 Clock::time_point t0) {
  while (!stop->load()) {
    Phone phone(o.port);
    if (!phone.Connect(std::chrono::seconds(30)) || !Hello(&phone, "")) {
      events->Add(std::chrono::duration<double>(Clock::now() - t0).count(), "viewer_connect", false,
                  "no hello");
      std::lock_guard<std::mutex> lock(seen->mu);
      ++seen->phone_errors;
      std::this_thread::sleep_for(std::chrono::seconds(5));
      continue;
    }
    while (!stop->load()) {
      auto r = Pump(&phone, seen, Clock::now() + std::chrono::seconds(1));
      if (r && r->value("type", "") == "disconnected") break;
    }
    if (!stop->load()) {
      events->Add(std::chrono::duration<double>(Clock::now() - t0).count(), "viewer_phone", false,
                  "dropped");
      std::lock_guard<std::mutex> lock(seen->mu);
      ++seen->phone_errors;
    }
  }
}

// One HTTP GET on 127.0.0.1:`port`; the status code, 0 when the connection failed.
int HttpGet(int port, const std::string& target, const std::string& token) {
  try {
    boost::asio::io_context io;
    tcp::socket socket(io);
    socket.connect(
        tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), static_cast<uint16_t>(port)));
    http::request<http::empty_body> req(http::verb::get, target, 11);
    req.set(http::field::host, "127.0.0.1:" + std::to_string(port));
    if (!token.empty()) req.set(http::field::authorization, "Bearer " + token);
    req.keep_alive(false);
    http::write(socket, req);
    beast::flat_buffer buffer;
    http::response<http::string_body> res;
    http::read(socket, buffer, res);
    return static_cast<int>(res.result_int());
  } catch (const std::exception&) {
    return 0;
  }
}

// The viewer page's polling: /api/info every 2 s, the survey list every 30 s.
void HttpPoller(const Options& o, const std::string& token, std::atomic<bool>* stop,
                Observed* seen) {
  for (int i = 0; !stop->load(); ++i) {
    const int a = HttpGet(o.port, "/api/info", "");
    const int b = i % 15 == 0 ? HttpGet(o.port, "/api/surveys", token) : 200;
    {
      std::lock_guard<std::mutex> lock(seen->mu);
      (a == 200 ? seen->http_ok : seen->http_failed)++;
      if (i % 15 == 0) (b == 200 ? seen->http_ok : seen->http_failed)++;
    }
    std::this_thread::sleep_for(std::chrono::seconds(2));
  }
}

struct ProcSample {
  long rss_kb = -1;
  int threads = -1;
  int fds = -1;
};

ProcSample SampleProc(pid_t pid) {
  ProcSample s;
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) s.rss_kb = std::atol(line.c_str() + 6);
    if (line.rfind("Threads:", 0) == 0) s.threads = std::atoi(line.c_str() + 8);
  }
  if (DIR* d = opendir(("/proc/" + std::to_string(pid) + "/fd").c_str())) {
    s.fds = 0;
    while (dirent* e = readdir(d)) s.fds += e->d_name[0] != '.';
    closedir(d);
  }
  return s;
}

struct Row {
  double t_s = 0;
  ProcSample daemon;
  double frame_p50 = 0, frame_p99 = 0, age_p50 = 0, age_p99 = 0;
  uint64_t drops_capture = 0, drops_writer = 0, drops_camera = 0;
};

uint64_t Drop(const json& status, const char* key) {
  const json d = status.value("drops", json::object());
  return d.is_object() ? d.value(key, uint64_t{0}) : 0;
}

double Median(std::vector<double> v) { return Percentile(std::move(v), 0.5); }

// The growth rule. The first 20% of the samples are warm-up (the map, caches and thread pools
// fill); the baseline is the next 20%, the end the last 20%. Growth is a failure when
//   RSS:     median(end) > median(baseline) + max(32 MiB, 15% of it)
//   fds:     max(end)    > max(baseline) + 4
//   threads: max(end)    > max(baseline) + 2
// and every command was answered, the phones stayed connected, fathomd stayed up and exited 0
// on SIGTERM. Latency p99 (first vs last hour, or first vs last 20% when shorter) and drops are
// reported, not judged: this machine is shared, so they measure the neighbours too.
std::vector<std::string> GrowthVerdict(const std::vector<Row>& rows, std::string* report) {
  std::vector<std::string> failures;
  const size_t n = rows.size();
  if (n < 5) {
    failures.push_back("only " + std::to_string(n) + " samples: too short to judge growth");
    return failures;
  }
  auto window = [&](size_t from, size_t to, auto get) {
    std::vector<double> v;
    for (size_t i = from; i < to && i < n; ++i) v.push_back(get(rows[i]));
    return v;
  };
  const size_t w = n / 5, b_end = std::max(w + 1, 2 * n / 5),
               e_begin = n - std::max<size_t>(1, n / 5);
  auto rss = [](const Row& r) { return static_cast<double>(r.daemon.rss_kb); };
  auto fds = [](const Row& r) { return static_cast<double>(r.daemon.fds); };
  auto thr = [](const Row& r) { return static_cast<double>(r.daemon.threads); };
  const double rss_b = Median(window(w, b_end, rss)), rss_e = Median(window(e_begin, n, rss));
  const auto maxof = [](std::vector<double> v) { return *std::max_element(v.begin(), v.end()); };
  const double fds_b = maxof(window(w, b_end, fds)), fds_e = maxof(window(e_begin, n, fds));
  const double thr_b = maxof(window(w, b_end, thr)), thr_e = maxof(window(e_begin, n, thr));
  char line[512];
  std::snprintf(
      line, sizeof(line),
      "growth: RSS median %.1f -> %.1f MiB (limit +%.1f), fds max %.0f -> %.0f (limit "
      "+4), threads max %.0f -> %.0f (limit +2); baseline samples %zu..%zu, end %zu..%zu\n",
      rss_b / 1024, rss_e / 1024, std::max(32.0 * 1024, 0.15 * rss_b) / 1024, fds_b, fds_e, thr_b,
      thr_e, w, b_end - 1, e_begin, n - 1);
  *report += line;
  if (rss_e > rss_b + std::max(32.0 * 1024, 0.15 * rss_b)) failures.push_back("RSS grew");
  if (fds_e > fds_b + 4) failures.push_back("open file descriptors grew");
  if (thr_e > thr_b + 2) failures.push_back("threads grew");
  return failures;
}

// Latency p99 (median of the samples' p99) of the first and last hour, or of the first and
// last 20% of the run when it is shorter than two hours.
void LatencyReport(const std::vector<Row>& rows, std::string* report) {
  if (rows.empty()) return;
  const double total_s = rows.back().t_s;
  const double span = total_s >= 7200 ? 3600 : 0.2 * total_s;
  std::vector<double> f_first, f_last, a_first, a_last;
  for (const Row& r : rows) {
    if (r.t_s <= span) f_first.push_back(r.frame_p99), a_first.push_back(r.age_p99);
    if (r.t_s >= total_s - span) f_last.push_back(r.frame_p99), a_last.push_back(r.age_p99);
  }
  char line[512];
  std::snprintf(line, sizeof(line),
                "latency (median of per-sample p99) first %.0f s vs last %.0f s: tracking frame "
                "%.1f -> %.1f ms, trigger->phone %.0f -> %.0f ms\n",
                span, span, Median(f_first), Median(f_last), Median(a_first), Median(a_last));
  *report += line;
}

bool ParseOptions(int argc, char** argv, Options* o) {
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--bin")
      o->bin = v;
    else if (k == "--out")
      o->out = v;
    else if (k == "--hours")
      o->hours = std::atof(v.c_str());
    else if (k == "--sample-s")
      o->sample_s = std::atof(v.c_str());
    else if (k == "--survey-s")
      o->survey_s = std::atof(v.c_str());
    else if (k == "--idle-s")
      o->idle_s = std::atof(v.c_str());
    else if (k == "--port")
      o->port = std::atoi(v.c_str());
    else {
      std::fprintf(stderr, "fathom-soak: unknown option %s\n", k.c_str());
      return false;
    }
  }
  if (o->bin.empty() || o->out.empty() || o->hours <= 0 || o->sample_s <= 0) {
    std::fprintf(stderr,
                 "usage: fathom-soak --bin DIR --out DIR --hours H [--sample-s 10] "
                 "[--survey-s 150] [--idle-s 20] [--port 18590]\n");
    return false;
  }
  return true;
}

void WriteConfig(const Options& o, const fs::path& dir) {
  std::ofstream(dir / "fathom.yaml")
      << "device:\n  name: soak\n  data_dir: " << (dir / "data").string() << "\n"
      << "cameras:\n  backend: aravis\n"
      << "  left: {id: FATHOM-SOAK0}\n  right: {id: FATHOM-SOAK1}\n"
      << "  pixel_format: BayerRG8\n  width: " << o.width << "\n  height: " << o.height << "\n"
      << "  rate_hz: " << o.rate_hz << "\n  exposure_us: 4000\n  packet_size: 8192\n"
      << "  calibration: " << (dir / "rig.yaml").string() << "\n"
      << "tracking:\n  features: 800\n"
      << "survey:\n  exposure_mode: fixed\n  capture_mode: timed\n  timed_rate_hz: 1\n"
      << "web:\n  port: " << o.port << "\n  bind: 127.0.0.1\n";
}

pid_t StartRig(const Options& o, const fs::path& dir) {
  const fs::path calib = dir / "rig.yaml";
  fs::remove(calib);
  const pid_t rig = Spawn({o.bin + "/fathom-virtual-rig",
                           "--scene",
                           "tunnel",
                           "--time",
                           "realtime",
                           "--rate",
                           std::to_string(o.rate_hz),
                           "--width",
                           std::to_string(o.width),
                           "--height",
                           std::to_string(o.height),
                           "--format",
                           "BayerRG8",
                           "--address0",
                           "127.0.0.51",
                           "--address1",
                           "127.0.0.52",
                           "--serial0",
                           "FATHOM-SOAK0",
                           "--serial1",
                           "FATHOM-SOAK1",
                           "--calibration-out",
                           calib.string()},
                          (dir / "virtual-rig.log").string());
  for (int i = 0; i < 300 && !fs::exists(calib); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return fs::exists(calib) ? rig : -rig;
}

void StopProcess(pid_t pid) {
  if (pid <= 0) return;
  kill(pid, SIGTERM);
  if (!WaitExit(pid, std::chrono::seconds(10))) {
    kill(pid, SIGKILL);
    WaitExit(pid, std::chrono::seconds(5));
  }
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  if (!ParseOptions(argc, argv, &o)) return 2;
  const fs::path dir = o.out;
  fs::create_directories(dir);
  fs::remove_all(dir / "data");
  const pid_t rig = StartRig(o, dir);
  if (rig <= 0) {
    std::fprintf(stderr, "fathom-soak: the virtual rig did not start: %s\n",
                 ReadFile(dir / "virtual-rig.log").c_str());
    StopProcess(-rig);
    return 2;
  }
  WriteConfig(o, dir);
  const pid_t daemon = Spawn({o.bin + "/fathomd", "--config", (dir / "fathom.yaml").string()},
                             (dir / "fathomd.log").string());
  const fs::path token_file = dir / "data" / "control_token";
  for (int i = 0; i < 300 && !fs::exists(token_file); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  const std::string token = Trimmed(ReadFile(token_file));
  const auto t0 = Clock::now();
  const auto end = t0 + std::chrono::milliseconds(static_cast<int64_t>(o.hours * 3600e3));
  std::atomic<bool> stop{false};
  Observed seen;
  EventLog events((dir / "events.csv").string());
  std::thread control(ControlPhone, std::cref(o), dir / "data", token, t0, &stop, &seen, &events);
  std::thread viewer(ViewerPhone, std::cref(o), &stop, &seen, &events, t0);
  std::thread poller(HttpPoller, std::cref(o), token, &stop, &seen);

  FILE* curve = std::fopen((dir / "curve.csv").c_str(), "w");
  std::fprintf(curve,
               "t_s,rss_kib,fds,threads,frame_p50_ms,frame_p99_ms,age_p50_ms,age_p99_ms,"
               "statuses,tracked,state,pairs_saved,drops_capture_queue,drops_writer,drops_camera,"
               "cmds_ok,cmds_failed,http_ok,http_failed,phone_errors,rig_rss_kib\n");
  std::vector<Row> rows;
  bool daemon_died = false;
  auto next = t0;
  while (Clock::now() < end) {
    next += std::chrono::milliseconds(static_cast<int64_t>(o.sample_s * 1000));
    std::this_thread::sleep_until(std::min(next, end));
    if (WaitExit(daemon, std::chrono::seconds(0))) {
      daemon_died = true;
      break;
    }
    Row r;
    r.t_s = std::chrono::duration<double>(Clock::now() - t0).count();
    r.daemon = SampleProc(daemon);
    const ProcSample rig_s = SampleProc(rig);
    std::lock_guard<std::mutex> lock(seen.mu);
    r.frame_p50 = Percentile(seen.frame_ms, 0.5);
    r.frame_p99 = Percentile(seen.frame_ms, 0.99);
    r.age_p50 = Percentile(seen.age_ms, 0.5);
    r.age_p99 = Percentile(seen.age_ms, 0.99);
    r.drops_capture = Drop(seen.last, "capture_queue");
    r.drops_writer = Drop(seen.last, "writer");
    r.drops_camera = Drop(seen.last, "camera");
    std::fprintf(curve,
                 "%.1f,%ld,%d,%d,%.2f,%.2f,%.1f,%.1f,%d,%d,%s,%d,%" PRIu64 ",%" PRIu64 ",%" PRIu64
                 ",%d,%d,%d,%d,%d,%ld\n",
                 r.t_s, r.daemon.rss_kb, r.daemon.fds, r.daemon.threads, r.frame_p50, r.frame_p99,
                 r.age_p50, r.age_p99, seen.statuses, seen.tracked,
                 seen.last.value("state", "-").c_str(), seen.last.value("pairs_saved", 0),
                 r.drops_capture, r.drops_writer, r.drops_camera, seen.cmds_ok, seen.cmds_failed,
                 seen.http_ok, seen.http_failed, seen.phone_errors, rig_s.rss_kb);
    std::fflush(curve);
    seen.frame_ms.clear();
    seen.age_ms.clear();
    seen.statuses = seen.tracked = 0;
    rows.push_back(r);
  }
  std::fclose(curve);
  // The phones finish first (the control phone closes its survey), then fathomd is stopped.
  stop = true;
  control.join();
  viewer.join();
  poller.join();
  std::optional<int> code;
  if (!daemon_died) {
    kill(daemon, SIGTERM);
    code = WaitExit(daemon, std::chrono::seconds(30));
    if (!code) {
      kill(daemon, SIGKILL);
      WaitExit(daemon, std::chrono::seconds(5));
    }
  } else {
    code = -1;
  }
  StopProcess(rig);

  std::string report;
  char line[512];
  const double run_s = rows.empty() ? 0 : rows.back().t_s;
  std::snprintf(line, sizeof(line),
                "soak: %.0f s (%.2f h) of fathomd on the virtual rig "
                "(%dx%d BayerRG8 at %.0f Hz), %zu samples every %.0f s\n",
                run_s, run_s / 3600, o.width, o.height, o.rate_hz, rows.size(), o.sample_s);
  report += line;
  if (!rows.empty()) {
    const Row& a = rows.front();
    const Row& b = rows.back();
    std::snprintf(line, sizeof(line),
                  "start -> end: RSS %.1f -> %.1f MiB, fds %d -> %d, threads %d -> %d; drops "
                  "capture %" PRIu64 " writer %" PRIu64 " camera %" PRIu64 " at the end\n",
                  a.daemon.rss_kb / 1024.0, b.daemon.rss_kb / 1024.0, a.daemon.fds, b.daemon.fds,
                  a.daemon.threads, b.daemon.threads, b.drops_capture, b.drops_writer,
                  b.drops_camera);
    report += line;
  }
  std::snprintf(line, sizeof(line),
                "commands answered ok %d, failed %d; HTTP ok %d, failed %d; phone errors %d\n",
                seen.cmds_ok, seen.cmds_failed, seen.http_ok, seen.http_failed, seen.phone_errors);
  report += line;
  LatencyReport(rows, &report);
  std::vector<std::string> failures = GrowthVerdict(rows, &report);
  if (daemon_died) failures.push_back("fathomd died during the soak (fathomd.log)");
  if (!daemon_died && (!code || *code != 0))
    failures.push_back("fathomd did not exit 0 on SIGTERM");
  if (seen.cmds_failed > 0) failures.push_back("commands failed (events.csv)");
  if (seen.http_failed > 0) failures.push_back("HTTP polls failed");
  if (seen.phone_errors > 0) failures.push_back("a phone lost its connection (events.csv)");
  report += failures.empty() ? "verdict: PASS\n" : "verdict: FAIL:";
  for (const auto& f : failures) report += " " + f + ";";
  if (!failures.empty()) report += "\n";
  std::ofstream(dir / "summary.txt") << report;
  std::fputs(report.c_str(), stdout);
  return failures.empty() ? 0 : 1;
}
