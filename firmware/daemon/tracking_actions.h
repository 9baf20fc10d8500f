// TrackingActions: what fathomd's control thread hands its tracking thread (a survey writer to
// save into, a mark, a loaded map) and the tracking thread's answer. Never drops: the control
// thread hands one action at a time and waits for its answer.
#pragma once

#include "firmware/survey/survey_writer.h"
#include "slam/map/map_io.h"

#include <nlohmann/json.hpp>

#include <deque>
#include <future>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

namespace fathom {

// The tracking thread's answer: kDetachSurvey gives the writer back (to be closed off the
// tracking thread) with the survey's summary for survey.json.
struct ActionResult {
  std::unique_ptr<SurveyWriter> writer;
  nlohmann::json summary = nlohmann::json::object();
  PoseCorrections corrections;  // kDetachSurvey: the map's final estimate of each saved frame
};

struct TrackingAction {
  enum class Kind { kAttachSurvey, kDetachSurvey, kMark, kLoadMap } kind = Kind::kMark;
  std::unique_ptr<SurveyWriter> writer;    // kAttachSurvey: open, ready for pairs
  std::string name;                        // kLoadMap: the map's name
  std::string label;                       // kMark
  std::shared_ptr<const MapSnapshot> map;  // kLoadMap: read and checked by the control thread
  std::promise<ActionResult> done;         // set by the tracking thread once carried out
};

class TrackingActions {
 public:
  // Control thread. False once the tracking thread has stopped taking actions (the action,
  // and the writer in it, stay with the caller).
  bool Push(TrackingAction& action) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (closed_) return false;
    items_.push_back(std::move(action));
    return true;
  }
  // Tracking thread.
  std::optional<TrackingAction> TryPop() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (items_.empty()) return std::nullopt;
    TrackingAction a = std::move(items_.front());
    items_.pop_front();
    return a;
  }
  // Tracking thread, when it stops: nothing more is taken.
  void Close() {
    std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
  }

 private:
  std::mutex mutex_;
  std::deque<TrackingAction> items_;
  bool closed_ = false;
};

}  // namespace fathom
