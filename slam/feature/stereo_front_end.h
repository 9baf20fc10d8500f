// StereoFrontEnd: ORB on the left and right rectified images (two threads) and stereo matching.
#pragma once

#include "slam/feature/orb.h"
#include "slam/feature/stereo_matcher.h"

#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

namespace fathom {

// The tracking thread's front end for one rectified pair. With `parallel`, the right image is
// processed on a worker thread this object owns (started in the constructor, joined in the
// destructor) while the caller's thread does the left; otherwise both run on the caller's
// thread. Results are the same either way. Process must be called from one thread at a time.
class StereoFrontEnd {
 public:
  StereoFrontEnd(const OrbOptions& orb_options, const StereoGeometry& geometry,
                 const StereoMatcherOptions& matcher_options = {}, bool parallel = true);
  ~StereoFrontEnd();
  StereoFrontEnd(const StereoFrontEnd&) = delete;
  StereoFrontEnd& operator=(const StereoFrontEnd&) = delete;

  // Extracts both images' features and matches them into `frame` (whose buffers are reused).
  // Both images are rectified 8-bit single-channel and of the same size.
  void Process(const cv::Mat& left, const cv::Mat& right, StereoFeatures* frame);
  // The same for images that `write` puts straight into the pyramids' level 0: it gets camera
  // `camera`'s (0 left, 1 right) 8-bit grey view of `size` to fill in place, e.g.
  // rectifier.Rectify(camera, raw[camera], image), which saves copying each image into its
  // pyramid. With `parallel`, camera 1's write runs on the worker thread.
  using ImageWriter = std::function<void(int camera, cv::Mat* image)>;
  void Process(cv::Size size, const ImageWriter& write, StereoFeatures* frame);

  StereoMatcher& matcher() { return matcher_; }

 private:
  void WorkerLoop();
  // Runs `left` here and `right` on the worker thread (both here without `parallel`).
  void ExtractBoth(const std::function<void()>& left, const std::function<void()>& right);

  OrbExtractor left_extractor_;
  OrbExtractor right_extractor_;
  StereoMatcher matcher_;
  bool parallel_;

  std::mutex mutex_;
  std::condition_variable cv_;
  // The right image's extraction, owned by the ExtractBoth call that waits for it (so it is
  // not copied each frame); guarded by mutex_.
  const std::function<void()>* job_ = nullptr;
  bool job_pending_ = false;
  bool job_done_ = false;
  bool stop_ = false;
  std::thread worker_;
};

}  // namespace fathom
