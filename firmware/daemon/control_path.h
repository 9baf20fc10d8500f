// ControlPath: fathomd's commands (phone, GPIO buttons) and the survey state machine, carried
// out one at a time on the daemon's control thread. Opening and closing survey folders and
// reading and writing map files happen here, off the web I/O threads and the tracking thread
// and under no lock the others take; a command's reply says what was done.
#pragma once

#include "firmware/app/config.h"
#include "firmware/daemon/command_queue.h"
#include "firmware/daemon/daemon_stats.h"
#include "firmware/daemon/survey_state.h"
#include "firmware/daemon/tracking_actions.h"
#include "firmware/guidance/capture_policy.h"
#include "firmware/guidance/exposure.h"
#include "firmware/guidance/guidance.h"
#include "firmware/web/protocol.h"
#include "firmware/web/web_server.h"
#include "slam/camera/rig.h"

#include <atomic>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>

namespace fathom {

class TrackingPipeline;

// The settings the surveyor can change while running; versioned so the tracking thread copies
// them only when they changed.
struct LiveSettings {
  GuidanceConfig guidance;
  CaptureConfig capture;
  ExposureControlConfig exposure;
};
LiveSettings LiveSettingsFromConfig(const FathomConfig& config);
// The settings a status reports: what the surveyor set, as the daemon took it.
void SetStatusSettings(const GuidanceConfig& guidance, const CaptureConfig& capture,
                       const ExposureControlConfig& exposure, web::Status* st);

// The survey as the tracking and house threads see it.
struct SurveyView {
  SurveyState state = SurveyState::kIdle;
  bool open = false;    // surveying or paused
  bool saving = false;  // surveying
  std::string name;     // the open survey's folder name, "" when none
};

// Commands that may wait for the control thread; more are refused with a "busy" reply.
constexpr size_t kCommandQueueCapacity = 8;
// A map file larger than this is refused before it is read (it is read whole into memory).
constexpr uint64_t kMaxMapFileBytes = uint64_t{1} << 30;

class ControlPath {
 public:
  struct Parts {
    const FathomConfig* config = nullptr;
    std::string surveys_dir;
    std::string maps_dir;
    RigCalibration rig;
    TrackingPipeline* pipeline = nullptr;
    web::WebServer* web = nullptr;       // the phone's clock for survey names; may be null
    TrackingActions* actions = nullptr;  // to the tracking thread
    DaemonStats* stats = nullptr;        // the closed survey's durable pairs; may be null
  };
  ControlPath(Parts parts, LiveSettings settings);
  ~ControlPath();
  ControlPath(const ControlPath&) = delete;
  ControlPath& operator=(const ControlPath&) = delete;

  // Starts / stops and joins the control thread. Stop() carries out the command in hand and
  // refuses what still waits ("fathomd is stopping").
  void Start();
  void Stop();
  // Before Start(): the web server (for the phone's clock), made after the control path.
  void set_web(web::WebServer* web) { parts_.web = web; }

  // Any thread (the web I/O threads): queues `command`; `done` is called on the control thread
  // once it has been carried out, or at once with a "busy" error when the queue is full.
  void Submit(const web::Command& command, web::CommandDone done);
  // Any thread (the house thread, for the buttons): the same for a survey command.
  void SubmitSurvey(SurveyCommand command, const std::string& label, web::CommandDone done);

  // Any thread.
  SurveyView Survey() const;
  LiveSettings Settings() const;
  // Copies the settings into `out` when they changed since `*seen_version`; tracking thread.
  bool TakeSettings(uint64_t* seen_version, LiveSettings* out) const;
  uint64_t commands_refused() const { return queue_.refused(); }

 private:
  struct Queued {
    bool survey_command = false;
    SurveyCommand survey = SurveyCommand::kStart;
    std::string label;
    web::Command command;
    web::CommandDone done;
  };
  void Push(Queued q);
  void Run();  // control thread
  web::CommandReply Execute(const Queued& q);
  web::CommandReply SurveyControl(SurveyCommand command, const std::string& label);
  web::CommandReply OpenSurvey(const SurveyTransition& t);
  web::CommandReply CloseSurvey();
  web::CommandReply ApplySetting(const web::Command& c);
  web::CommandReply SaveMap(const std::string& name);
  web::CommandReply LoadMap(const std::string& name);
  // Hands `action` to the tracking thread and waits for its answer; false when it stopped.
  bool Hand(TrackingAction action, ActionResult* result);
  std::string NewSurveyName(bool* clock_from_phone) const;

  Parts parts_;
  CommandQueue<Queued> queue_{kCommandQueueCapacity};
  std::atomic<bool> stopping_{false};
  std::thread thread_;

  mutable std::mutex mutex_;  // held only to read or change what follows, never across I/O
  SurveyStateMachine state_machine_;
  LiveSettings settings_;
  std::string current_survey_;
  std::atomic<uint64_t> settings_version_{1};
};

}  // namespace fathom
