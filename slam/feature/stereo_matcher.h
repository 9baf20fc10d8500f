// Stereo matching of ORB features on a rectified pair: row-band candidates, Hamming best match,
// SAD patch refinement with a parabolic sub-pixel fit, outlier rejection; depth per left keypoint.
#pragma once

#include "slam/feature/orb.h"

#include <vector>

namespace fathom {

// The rectified pair's geometry, as far as matching needs it (from slam/camera/rectification.h:
// fx = RectifiedStereo::focal_px, baseline_m, cx_offset_px = RectifiedStereo::CxOffsetPx()). A
// point at depth Z seen at left x_l appears in the right image at x_r = x_l − cx_offset_px −
// fx·baseline_m / Z, with cx_offset_px = cx_left − cx_right (0 for a parallel rig rectified with a
// common principal point; non-zero for convergent rigs).
struct StereoGeometry {
  double fx = 0.0;          // rectified focal length, pixels (level 0)
  double baseline_m = 0.0;  // distance between the rectified camera centres
  double cx_offset_px = 0.0;

  // Disparity (level-0 pixels, cx offset removed) of a point at `depth_m`, and back.
  double DisparityFromDepth(double depth_m) const { return fx * baseline_m / depth_m; }
  double DepthFromDisparity(double disparity_px) const { return fx * baseline_m / disparity_px; }
};

struct StereoMatcherOptions {
  double min_depth_m = 0.2;  // nearest depth searched (largest disparity)
  double max_depth_m = 0.0;  // farthest depth searched; 0 = infinity (disparity ≥ 0)
  int max_hamming = 90;      // accept a descriptor match only at or below this distance
  float ratio = 1.0f;        // best/second-best Hamming ratio test; 1 = off
  // A right keypoint matches at most one left keypoint (the closest descriptor). Off by
  // default: on Middlebury it trades ~20% of the matches for ~1-2% more correct ones.
  bool unique = false;
  float row_band_px = 2.0f;      // row tolerance at level 0, scaled by the keypoint's level scale
  int sad_half_window = 5;       // SAD patch is (2w+1)², at the keypoint's level
  int sad_search_px = 5;         // SAD search ± this many level pixels around the descriptor match
  bool refine_on_level0 = true;  // refine coarse-level matches again on the full-size images
  float outlier_factor = 3.0f;   // reject matches whose SAD exceeds factor × median SAD
  // Reject a match whose SAD minimum is not distinct: best > ratio × the lowest SAD more than
  // a pixel away (repeated or faint texture). 0 = off.
  float distinct_sad_ratio = 0.0f;
  // Left-right check: the right patch matched back into the left image (level 0, ±2 px) must
  // give the same disparity within this many pixels. 0 = off (the halves check below catches
  // nearly everything it would, on Middlebury).
  float lr_check_px = 0.0f;
  // Depth-border check: each half of the SAD window (left, right, top, bottom) matched alone on
  // level 0 must give the match's disparity within this many pixels. 0 = off. On Middlebury
  // motorcycle it lifts the share of matches within 1 px from 89% (off) to 97.2% at 0.5 px and
  // 95.6% at 0.75 px (with max_hamming 90 and outlier_factor 3 recovering most of the count).
  // 0.75, not 0.5: the SLAM gains more from the extra right matches than it loses to the few
  // wrong ones, which its pose optimisation rejects (tests/slam/README.md, "Accuracy round 5":
  // sum of the eight 150-pair ATEs −8 %); at 1 px motorcycle falls below 95 %.
  float halves_check_px = 0.75f;
};

// The stereo features of one rectified pair. Per-left-keypoint vectors have left.size() entries.
struct StereoFeatures {
  OrbFeatures left;
  OrbFeatures right;
  std::vector<float> right_x;    // sub-pixel right-image x (level-0 pixels) or -1: unmatched
  std::vector<float> depth;      // depth along the rectified left axis, metres, or -1
  std::vector<int> right_index;  // the matched right keypoint, or -1
  int num_matched = 0;

  bool HasDepth(int i) const { return depth[i] > 0.0f; }
};

// Matches left to right keypoints. Thread-compatible: Match may run concurrently on different
// StereoFeatures with one matcher only if each thread has its own matcher (it keeps scratch).
class StereoMatcher {
 public:
  StereoMatcher(const StereoGeometry& geometry, const StereoMatcherOptions& options = {});

  const StereoGeometry& geometry() const { return geometry_; }
  const StereoMatcherOptions& options() const { return options_; }

  // Fills right_x, depth, right_index and num_matched of `frame` from its left and right
  // features (and their pyramids, used for the SAD refinement).
  void Match(StereoFeatures* frame);

 private:
  StereoGeometry geometry_;
  StereoMatcherOptions options_;
  std::vector<int> row_start_;  // scratch: right keypoints binned by row (CSR)
  std::vector<int> row_items_;
  std::vector<float> sad_;  // scratch: SAD of accepted matches for the outlier test
  std::vector<float> median_scratch_;
  std::vector<int> best_right_;
  std::vector<int> best_distance_;
  std::vector<int> right_claim_;
};

// The live rectification check: how far, in rows, matched features sit apart. A well
// rectified rig gives a median near 0; a knocked rig a median of several pixels.
struct RowDisparityReport {
  int num_matches = 0;
  float median_px = 0.0f;  // median of (y_left − y_right), level-0 pixels
  float mad_px = 0.0f;     // median absolute deviation around the median
};

// Matches by descriptor alone within ±`row_search_px` rows (not the narrow band the matcher
// uses), keeping mutual best matches with Hamming ≤ `max_hamming`, and reports their row
// disparity. Costs about a millisecond for 1500 features: run it every few seconds.
RowDisparityReport MeasureRowDisparity(const OrbFeatures& left, const OrbFeatures& right,
                                       float row_search_px = 40.0f, int max_hamming = 50);

}  // namespace fathom
