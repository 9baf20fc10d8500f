// Daemon: fathomd's pipeline threads, survey control, guidance, exposure and the web feed.
#pragma once

#include "firmware/app/config.h"

#include <nlohmann/json.hpp>

#include <memory>
#include <string>

namespace fathom {

struct DaemonOptions {
  FathomConfig config;
  std::string ui_dir;           // the built viewer (build/ui_web or /usr/share/fathom/ui_web)
  std::string config_path;      // for the token file's default place
  bool notify_systemd = false;  // sd_notify READY/WATCHDOG/STOPPING (under systemd)
};

struct DaemonImpl;

// One running fathomd. Threads (each owned and joined here):
//   capture   StereoSource::NextPair → capture queue (capacity 2, oldest dropped and counted)
//   tracking  grey → rectify → ORB → SLAM → guidance → exposure command → capture policy →
//             survey writer queue; status and thumbnail to the web feed
//   mapping   the SLAM's local mapping (inside the TrackingPipeline)
//   writer    the SurveyWriter's own thread (bounded slots)
//   web       the WebServer's I/O threads (per-client bounded queues)
//   house     1 Hz: system monitor, GPIO events, LED, stats.json, systemd watchdog
// A slow phone or SD card costs dropped items, never tracking latency; a camera fault leaves
// the web server serving "camera disconnected".
class Daemon {
 public:
  explicit Daemon(DaemonOptions options);
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  // Opens the cameras, the calibration, the web server; starts every thread. False with one
  // sentence in `error` (nothing left running).
  bool Start(std::string* error);
  // Finishes the pair in flight, closes an open survey cleanly, stops and joins every thread.
  // Idempotent; called by the destructor.
  void Stop();
  // True once the source ended by itself (a replay reached its end).
  bool SourceEnded() const;

  // The port the web server listens on (after Start).
  int web_port() const;
  // The same snapshot as stats.json.
  nlohmann::json StatsJson() const;

 private:
  std::unique_ptr<DaemonImpl> impl_;
};

}  // namespace fathom
