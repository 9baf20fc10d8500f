#include "slam/feature/stereo_front_end.h"

#ifdef __linux__
#include <pthread.h>
#endif

namespace fathom {

namespace {

// The right keypoints only serve as stereo candidates (their x comes from the SAD fit), so they
// skip the sub-pixel step.
OrbOptions RightOptions(OrbOptions options) {
  options.subpixel = false;
  return options;
}

}  // namespace

StereoFrontEnd::StereoFrontEnd(const OrbOptions& orb_options, const StereoGeometry& geometry,
                               const StereoMatcherOptions& matcher_options, bool parallel)
    : left_extractor_(orb_options),
      right_extractor_(RightOptions(orb_options)),
      matcher_(geometry, matcher_options),
      parallel_(parallel) {
  if (parallel_) worker_ = std::thread([this] { WorkerLoop(); });
}

StereoFrontEnd::~StereoFrontEnd() {
  if (!worker_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  worker_.join();
}

void StereoFrontEnd::WorkerLoop() {
#ifdef __linux__
  // Named for per-thread CPU accounting (fathom replay's stats.json, top -H).
  pthread_setname_np(pthread_self(), "fathom-orb-r");
#endif
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    cv_.wait(lock, [this] { return stop_ || job_pending_; });
    if (stop_) return;
    job_pending_ = false;
    const std::function<void()>* job = job_;
    lock.unlock();
    (*job)();
    lock.lock();
    job_done_ = true;
    cv_.notify_all();
  }
}

void StereoFrontEnd::Process(const cv::Mat& left, const cv::Mat& right, StereoFeatures* frame) {
  ExtractBoth([&] { left_extractor_.Extract(left, &frame->left); },
              [&] { right_extractor_.Extract(right, &frame->right); });
  matcher_.Match(frame);
}

void StereoFrontEnd::Process(cv::Size size, const ImageWriter& write, StereoFeatures* frame) {
  auto extract = [&](OrbExtractor& extractor, int camera, OrbFeatures* features) {
    extractor.Extract(
        size, [&](cv::Mat* image) { write(camera, image); }, features);
  };
  ExtractBoth([&] { extract(left_extractor_, 0, &frame->left); },
              [&] { extract(right_extractor_, 1, &frame->right); });
  matcher_.Match(frame);
}

void StereoFrontEnd::ExtractBoth(const std::function<void()>& left,
                                 const std::function<void()>& right) {
  if (!parallel_) {
    left();
    right();
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    job_ = &right;
    job_done_ = false;
    job_pending_ = true;
  }
  cv_.notify_all();
  left();
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait(lock, [this] { return job_done_; });
}

}  // namespace fathom
