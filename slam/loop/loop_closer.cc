// The loop-closing thread: queue, per-keyframe search, hypothesis pool, acceptance, correction.
#include "slam/loop/loop_closer.h"

#include <pthread.h>

#include <algorithm>
#include <chrono>

namespace fathom {
namespace {

constexpr size_t kTimingRing = 512;

double MsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

}  // namespace

LoopCloser::LoopCloser(const StereoIntrinsics& camera, Map* map, PlaceIndex* index,
                       const LoopCloserOptions& options, LoopCloserHooks hooks)
    : camera_(camera),
      map_(map),
      index_(index),
      options_(options),
      hooks_(std::move(hooks)),
      detector_(options.detector),
      verifier_(camera, options.verifier) {}

LoopCloser::~LoopCloser() { Stop(); }

void LoopCloser::Start() {
  if (thread_.joinable()) return;
  {
    std::lock_guard lock(queue_mutex_);
    stop_ = false;
  }
  thread_ = std::thread([this] { Run(); });
}

void LoopCloser::Stop() {
  {
    std::lock_guard lock(queue_mutex_);
    stop_ = true;
  }
  queue_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void LoopCloser::Enqueue(KeyframeId id) {
  {
    std::lock_guard lock(queue_mutex_);
    queue_.push_back(id);
  }
  queue_cv_.notify_one();
}

int LoopCloser::ProcessPending() {
  int n = 0;
  for (;;) {
    KeyframeId id;
    bool search;
    {
      std::lock_guard lock(queue_mutex_);
      if (queue_.empty()) break;
      search = queue_.size() <= options_.queue_capacity;
      id = queue_.front();
      queue_.pop_front();
    }
    ProcessKeyframe(id, search);
    ++n;
  }
  return n;
}

void LoopCloser::WaitIdle() {
  if (!thread_.joinable()) {
    ProcessPending();
    return;
  }
  std::unique_lock lock(queue_mutex_);
  idle_cv_.wait(lock, [this] { return queue_.empty() && !busy_; });
}

void LoopCloser::WaitQueueAtMost(size_t n) {
  if (!thread_.joinable()) return;
  std::unique_lock lock(queue_mutex_);
  idle_cv_.wait(lock, [this, n] { return stop_ || queue_.size() <= n; });
}

void LoopCloser::Run() {
  pthread_setname_np(pthread_self(), "fathom-loop");
  for (;;) {
    KeyframeId id;
    bool search;
    {
      std::unique_lock lock(queue_mutex_);
      queue_cv_.wait(lock, [this] { return stop_ || !queue_.empty(); });
      if (queue_.empty()) break;  // stop requested and nothing left
      // Behind by more than the capacity: the oldest are indexed only, so the index stays whole
      // and the search stays at the newest keyframes.
      search = queue_.size() <= options_.queue_capacity;
      id = queue_.front();
      queue_.pop_front();
      busy_ = true;
    }
    ProcessKeyframe(id, search);
    {
      std::lock_guard lock(queue_mutex_);
      busy_ = false;
    }
    idle_cv_.notify_all();
  }
  idle_cv_.notify_all();
}

void LoopCloser::ProcessKeyframe(KeyframeId id, bool search) {
  const auto start = std::chrono::steady_clock::now();
  if (search) SearchLoops(id);
  AddToIndex(id);
  std::lock_guard lock(stats_mutex_);
  if (search) {
    ++stats_.keyframes;
  } else {
    ++stats_.keyframes_index_only;
  }
  if (stats_.keyframe_ms.size() >= kTimingRing)
    stats_.keyframe_ms.erase(stats_.keyframe_ms.begin());
  stats_.keyframe_ms.push_back(static_cast<float>(MsSince(start)));
}

void LoopCloser::AddToIndex(KeyframeId id) {
  {
    std::lock_guard lock(map_->mutex());
    const Keyframe* kf = map_->keyframe(id);
    if (kf == nullptr) return;  // culled meanwhile
    IndexedDescriptors(*map_, *kf, &descriptors_);
  }
  index_->Add(id, descriptors_);
}

bool LoopCloser::WithinDrift(const LoopHypothesis& h) {
  std::lock_guard lock(map_->mutex());
  double t = 0.0, r = 0.0;
  if (!LoopDiscrepancy(*map_, h, &t, &r)) return false;
  const Keyframe* q = map_->keyframe(h.query);
  const Keyframe* c = map_->keyframe(h.candidate);
  const int64_t t0 = std::min(q->t_ns, c->t_ns), t1 = std::max(q->t_ns, c->t_ns);
  // The path between them: keyframe centres in time order (culled keyframes shorten it a
  // little, which only tightens the bound).
  std::vector<std::pair<int64_t, Eigen::Vector3d>> between;
  for (const auto& [kid, kf] : map_->keyframes()) {
    if (kf->t_ns >= t0 && kf->t_ns <= t1) between.emplace_back(kf->t_ns, kf->Centre());
  }
  std::sort(between.begin(), between.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  double path_m = 0.0;
  for (size_t i = 1; i < between.size(); ++i) {
    path_m += (between[i].second - between[i - 1].second).norm();
  }
  return t <= options_.max_drift_floor_m + options_.max_drift_per_m * path_m &&
         r <= options_.max_drift_floor_rad + options_.max_drift_per_m_rad * path_m;
}

void LoopCloser::SearchLoops(KeyframeId id) {
  std::vector<KeyframeId> candidates;
  {
    std::lock_guard lock(map_->mutex());
    Keyframe* kf = map_->keyframe(id);
    if (kf == nullptr) return;
    IndexedDescriptors(*map_, *kf, &descriptors_);
    candidates = detector_.Detect(*map_, *kf, descriptors_, *index_);
  }
  int verified = 0, too_far = 0;
  for (KeyframeId candidate : candidates) {
    Pending p;
    std::string reason;
    if (!verifier_.Verify(map_, id, candidate, &p.loop, &reason)) continue;
    if (!WithinDrift(p.loop.hypothesis)) {
      ++too_far;
      continue;
    }
    p.born = stats_.keyframes;
    hypotheses_.push_back(std::move(p));
    ++verified;
    break;  // one verified hypothesis per keyframe: the best-scoring candidate that passes
  }
  {
    std::lock_guard lock(stats_mutex_);
    stats_.detected += static_cast<int64_t>(candidates.size());
    stats_.verified += verified + too_far;
    stats_.rejected_drift += too_far;
  }
  ConsiderHypotheses();
}

void LoopCloser::ConsiderHypotheses() {
  // Age out hypotheses whose query keyframes are long past: they were never confirmed.
  const int64_t now = stats_.keyframes;
  int64_t expired = 0;
  auto old = [&](const Pending& p) {
    return now - p.born > options_.hypothesis_lifetime_keyframes;
  };
  expired += std::count_if(hypotheses_.begin(), hypotheses_.end(), old);
  hypotheses_.erase(std::remove_if(hypotheses_.begin(), hypotheses_.end(), old), hypotheses_.end());
  while (hypotheses_.size() > options_.max_hypotheses) {
    hypotheses_.erase(hypotheses_.begin());
    ++expired;
  }
  if (expired > 0) {
    std::lock_guard lock(stats_mutex_);
    stats_.rejected_consistency += expired;
  }
  if (hypotheses_.empty()) return;
  std::vector<LoopHypothesis> pool;
  for (const Pending& p : hypotheses_) pool.push_back(p.loop.hypothesis);
  std::vector<int> set;
  {
    std::lock_guard lock(map_->mutex());
    KeyframePoseFn pose = [this](KeyframeId id, Rigid3d* out) {
      const Keyframe* kf = map_->keyframe(id);
      if (kf == nullptr) return false;
      *out = kf->cam_from_world;
      return true;
    };
    set = LargestConsistentSet(pool, pose, options_.consistency);
  }
  if (AcceptableSet(pool, set, options_.consistency)) Accept(set);
}

void LoopCloser::Accept(const std::vector<int>& set) {
  std::vector<VerifiedLoop> loops;
  for (int i : set) loops.push_back(hypotheses_[i].loop);
  for (auto it = set.rbegin(); it != set.rend(); ++it) hypotheses_.erase(hypotheses_.begin() + *it);
  bool solve = false;
  {
    std::lock_guard lock(map_->mutex());
    for (const VerifiedLoop& l : loops) {
      double t = 0.0, r = 0.0;
      if (LoopDiscrepancy(*map_, l.hypothesis, &t, &r)) {
        solve |= t > options_.min_correction_m || r > options_.min_correction_rad;
      }
    }
  }
  if (hooks_.pause_mapping) hooks_.pause_mapping();
  LoopCorrectionResult result;
  const bool ok = CorrectLoops(map_, loops, solve, options_.correction, &result);
  if (ok && hooks_.refine)
    hooks_.refine(loops.back().hypothesis.query, loops.back().hypothesis.candidate);
  if (hooks_.resume_mapping) hooks_.resume_mapping();
  if (ok && hooks_.publish) hooks_.publish();
  std::lock_guard lock(stats_mutex_);
  if (!ok) return;
  stats_.applied += static_cast<int64_t>(loops.size());
  if (solve) {
    ++stats_.corrections;
    stats_.last_solve_ms = result.solve_ms;
  }
  stats_.last_correction_ms = result.total_ms;
  stats_.last_join_error_before_m = result.join_error_before_m;
  stats_.last_join_error_after_m = result.join_error_after_m;
}

void LoopCloser::RebuildIndex() {
  index_->Clear();
  hypotheses_.clear();
  detector_.Reset();
  std::vector<std::pair<KeyframeId, std::vector<OrbDescriptor>>> all;
  {
    std::lock_guard lock(map_->mutex());
    for (const auto& [id, kf] : map_->keyframes()) {
      all.emplace_back(id, std::vector<OrbDescriptor>());
      IndexedDescriptors(*map_, *kf, &all.back().second);
    }
  }
  for (const auto& [id, d] : all) index_->Add(id, d);
}

void LoopCloser::Reset() {
  index_->Clear();
  hypotheses_.clear();
  detector_.Reset();
}

LoopCloserStats LoopCloser::Stats() const {
  std::lock_guard lock(stats_mutex_);
  return stats_;
}

}  // namespace fathom
