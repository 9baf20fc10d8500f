#include "slam/feature/stereo_matcher.h"

#include <opencv2/core/hal/intrin.hpp>

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdlib>

namespace fathom {
namespace {

// A window relative to a patch centre: columns [x0, x1], rows [y0, y1].
struct Window {
  int x0, x1, y0, y1;
  int Area() const { return (x1 - x0 + 1) * (y1 - y0 + 1); }
};

Window Square(int w) { return {-w, w, -w, w}; }

// Windows up to 16 pixels wide are done 16 bytes a row with universal intrinsics (SSE2/NEON;
// the bytes past the window are loaded and masked off: callers keep 16 bytes from the window's
// left edge inside the image buffer, which the pyramid's spare row guarantees); wider ones in
// scalar code.
struct LaneMask {
  cv::v_uint16x8 lo, hi;
};

LaneMask MaskFor(int width) {
  alignas(16) uint16_t m[16];
  for (int i = 0; i < 16; ++i) m[i] = i < width ? 0xFFFF : 0;
  return {cv::v_load_aligned(m), cv::v_load_aligned(m + 8)};
}

// Sum of absolute differences between two windows after removing each window's mean, so that
// a small brightness difference between the cameras does not bias the fit.
int PatchSad(const uint8_t* a, const uint8_t* b, int stride, const Window& win, int mean_a,
             int mean_b) {
  const int offset = mean_b - mean_a;
  const int width = win.x1 - win.x0 + 1;
  if (width <= 16) {
    const LaneMask mask = MaskFor(width);
    const cv::v_int16x8 off = cv::v_setall_s16(static_cast<int16_t>(offset));
    cv::v_uint16x8 acc_lo = cv::v_setzero_u16(), acc_hi = acc_lo;
    for (int dy = win.y0; dy <= win.y1; ++dy) {
      cv::v_uint16x8 a_lo, a_hi, b_lo, b_hi;
      cv::v_expand(cv::v_load(a + dy * stride + win.x0), a_lo, a_hi);
      cv::v_expand(cv::v_load(b + dy * stride + win.x0), b_lo, b_hi);
      const cv::v_int16x8 d_lo =
          cv::v_reinterpret_as_s16(a_lo) - cv::v_reinterpret_as_s16(b_lo) + off;
      const cv::v_int16x8 d_hi =
          cv::v_reinterpret_as_s16(a_hi) - cv::v_reinterpret_as_s16(b_hi) + off;
      acc_lo += cv::v_abs(d_lo) & mask.lo;
      acc_hi += cv::v_abs(d_hi) & mask.hi;
    }
    return static_cast<int>(cv::v_reduce_sum(cv::v_expand_low(acc_lo) + cv::v_expand_high(acc_lo) +
                                             cv::v_expand_low(acc_hi) + cv::v_expand_high(acc_hi)));
  }
  int sad = 0;
  for (int dy = win.y0; dy <= win.y1; ++dy) {
    const uint8_t* ra = a + dy * stride;
    const uint8_t* rb = b + dy * stride;
    for (int dx = win.x0; dx <= win.x1; ++dx) sad += std::abs(ra[dx] - rb[dx] + offset);
  }
  return sad;
}

int PatchSum(const uint8_t* a, int stride, const Window& win) {
  const int width = win.x1 - win.x0 + 1;
  if (width <= 16) {
    const LaneMask mask = MaskFor(width);
    cv::v_uint16x8 acc_lo = cv::v_setzero_u16(), acc_hi = acc_lo;
    for (int dy = win.y0; dy <= win.y1; ++dy) {
      cv::v_uint16x8 lo, hi;
      cv::v_expand(cv::v_load(a + dy * stride + win.x0), lo, hi);
      acc_lo += lo & mask.lo;
      acc_hi += hi & mask.hi;
    }
    return static_cast<int>(cv::v_reduce_sum(cv::v_expand_low(acc_lo) + cv::v_expand_high(acc_lo) +
                                             cv::v_expand_low(acc_hi) + cv::v_expand_high(acc_hi)));
  }
  int sum = 0;
  for (int dy = win.y0; dy <= win.y1; ++dy) {
    const uint8_t* ra = a + dy * stride;
    for (int dx = win.x0; dx <= win.x1; ++dx) sum += ra[dx];
  }
  return sum;
}

// The means of the windows at right + [−search, search], from the column sums of the strip
// they cover (one pass over its rows instead of one per shift; the same integers, so the same
// means). False when the strip is wider than 32 bytes or the search too long: use PatchSum.
// Loads stay within the strip, except that a strip narrower than 16 reads up to its 16 bytes
// (no further than PatchSum at the last shift).
constexpr int kMaxStripSearch = 16;
bool RightMeans(const uint8_t* right, int stride, const Window& win, int search, int* means) {
  const int width = win.x1 - win.x0 + 1;
  const int strip = width + 2 * search;
  if (strip > 32 || search > kMaxStripSearch) return false;
  const uint8_t* base = right + win.x0 - search;
  const int second = strip > 16 ? strip - 16 : -1;  // the second load, ending at the strip's end
  cv::v_uint16x8 s0 = cv::v_setzero_u16(), s1 = s0, s2 = s0, s3 = s0;
  for (int dy = win.y0; dy <= win.y1; ++dy) {
    const uint8_t* row = base + dy * stride;
    cv::v_uint16x8 lo, hi;
    cv::v_expand(cv::v_load(row), lo, hi);
    s0 += lo;
    s1 += hi;
    if (second >= 0) {
      cv::v_expand(cv::v_load(row + second), lo, hi);
      s2 += lo;
      s3 += hi;
    }
  }
  alignas(16) uint16_t columns[32];
  cv::v_store_aligned(columns, s0);
  cv::v_store_aligned(columns + 8, s1);
  if (second >= 0) {  // overlapping columns get the same sums again
    cv::v_store(columns + second, s2);
    cv::v_store(columns + second + 8, s3);
  }
  const int area = win.Area();
  int sum = 0;
  for (int k = 0; k < width; ++k) sum += columns[k];
  for (int i = 0; i <= 2 * search; ++i) {
    if (i > 0) sum += columns[i + width - 1] - columns[i - 1];
    means[i] = (sum + area / 2) / area;
  }
  return true;
}

struct SadFit {
  bool ok = false;
  float offset = 0.0f;  // sub-pixel position of the minimum relative to `right`
  int sad = 0;
  int second_sad = INT_MAX;  // the lowest SAD more than one pixel away from the minimum
};

// Slides the window around `left` over `right` + [−search, search] (same stride) and fits a
// parabola through the minimum and its neighbours. Fails for a minimum on the search edge or a
// fit that leaves the ±1 pixel bracket.
SadFit FitSad(const uint8_t* left, const uint8_t* right, int stride, const Window& win, int search,
              int* sad_values) {
  SadFit fit;
  const int area = win.Area();
  const int mean_l = (PatchSum(left, stride, win) + area / 2) / area;
  int means_r[2 * kMaxStripSearch + 1];
  const bool strip = RightMeans(right, stride, win, search, means_r);
  int best_sad = INT_MAX, best_inc = 0;
  for (int inc = -search; inc <= search; ++inc) {
    const uint8_t* pr = right + inc;
    const int mean_r =
        strip ? means_r[inc + search] : (PatchSum(pr, stride, win) + area / 2) / area;
    const int sad = PatchSad(left, pr, stride, win, mean_l, mean_r);
    sad_values[inc + search] = sad;
    if (sad < best_sad) {
      best_sad = sad;
      best_inc = inc;
    }
  }
  if (best_inc == -search || best_inc == search) return fit;
  for (int inc = -search; inc <= search; ++inc) {
    if (std::abs(inc - best_inc) > 1) {
      fit.second_sad = std::min(fit.second_sad, sad_values[inc + search]);
    }
  }
  const float d1 = static_cast<float>(sad_values[best_inc + search - 1]);
  const float d2 = static_cast<float>(sad_values[best_inc + search]);
  const float d3 = static_cast<float>(sad_values[best_inc + search + 1]);
  const float denominator = 2.0f * (d1 + d3 - 2.0f * d2);
  if (denominator <= 0.0f) return fit;
  const float delta = (d1 - d3) / denominator;
  if (delta < -1.0f || delta > 1.0f) return fit;
  fit.ok = true;
  fit.offset = static_cast<float>(best_inc) + delta;
  fit.sad = best_sad;
  return fit;
}

SadFit FitSad(const uint8_t* left, const uint8_t* right, int stride, int w, int search,
              int* sad_values) {
  return FitSad(left, right, stride, Square(w), search, sad_values);
}

// A patch across a depth border (a corner of a nearer object against the background: FAST's
// favourite) holds two disparities, and the whole-window SAD picks the stronger texture's,
// often not the centre pixel's. Each half of the window (left, right, top, bottom) is matched
// alone around the found position; all must agree with it within `tolerance_px`.
bool HalvesAgree(const cv::Mat& left, const cv::Mat& right, float x_left, float x_right, int y,
                 int w, float tolerance_px, int* sad_values) {
  constexpr int kSearch = 2;
  const int xl = static_cast<int>(std::lround(x_left));
  const float disparity = x_left - x_right;
  const int xr = static_cast<int>(std::lround(static_cast<float>(xl) - disparity));
  if (y - w < 0 || y + w >= left.rows || xl - w < 0 || xl + w >= left.cols ||
      xr - kSearch - w < 0 || xr + kSearch + w >= right.cols || left.step[0] != right.step[0]) {
    return false;
  }
  const Window halves[4] = {{-w, 0, -w, w}, {0, w, -w, w}, {-w, w, -w, 0}, {-w, w, 0, w}};
  for (const Window& half : halves) {
    const SadFit fit = FitSad(left.ptr<uint8_t>(y) + xl, right.ptr<uint8_t>(y) + xr,
                              static_cast<int>(left.step[0]), half, kSearch, sad_values);
    if (!fit.ok) return false;
    const float half_disparity = static_cast<float>(xl) - (static_cast<float>(xr) + fit.offset);
    if (std::abs(half_disparity - disparity) > tolerance_px) return false;
  }
  return true;
}

// Matches the right patch at `x_right` back into the left image (row `y`, same stride): the
// disparity found that way must agree with x_left − x_right within `tolerance_px`. Occlusion
// borders and repeated texture, where the left patch has no true counterpart, fail it.
bool LeftRightConsistent(const cv::Mat& left, const cv::Mat& right, float x_left, float x_right,
                         int y, int w, float tolerance_px, int* sad_values) {
  constexpr int kSearch = 2;
  const int xr = static_cast<int>(std::lround(x_right));
  const float disparity = x_left - x_right;
  const int xl = static_cast<int>(std::lround(static_cast<float>(xr) + disparity));
  if (y - w < 0 || y + w >= left.rows || xr - w < 0 || xr + w >= right.cols ||
      xl - kSearch - w < 0 || xl + kSearch + w >= left.cols || left.step[0] != right.step[0]) {
    return false;
  }
  const SadFit back = FitSad(right.ptr<uint8_t>(y) + xr, left.ptr<uint8_t>(y) + xl,
                             static_cast<int>(left.step[0]), w, kSearch, sad_values);
  if (!back.ok) return false;
  const float back_disparity = static_cast<float>(xl) + back.offset - static_cast<float>(xr);
  return std::abs(back_disparity - disparity) <= tolerance_px;
}

float Median(std::vector<float>* values) {
  if (values->empty()) return 0.0f;
  const size_t mid = values->size() / 2;
  std::nth_element(values->begin(), values->begin() + mid, values->end());
  return (*values)[mid];
}

}  // namespace

StereoMatcher::StereoMatcher(const StereoGeometry& geometry, const StereoMatcherOptions& options)
    : geometry_(geometry), options_(options) {}

void StereoMatcher::Match(StereoFeatures* frame) {
  const OrbFeatures& left = frame->left;
  const OrbFeatures& right = frame->right;
  const int n = left.size();
  frame->right_x.assign(n, -1.0f);
  frame->depth.assign(n, -1.0f);
  frame->right_index.assign(n, -1);
  frame->num_matched = 0;
  if (n == 0 || right.size() == 0 || right.pyramid.num_levels() == 0) return;

  // Right keypoints binned by every row their level's band covers (CSR layout).
  const int height = right.pyramid.level(0).rows;
  row_start_.assign(height + 1, 0);
  auto band_rows = [&](const Keypoint& kp, int* lo, int* hi) {
    const float band = options_.row_band_px * right.pyramid.scale(kp.level);
    *lo = std::max(0, static_cast<int>(std::floor(kp.y - band)));
    *hi = std::min(height - 1, static_cast<int>(std::ceil(kp.y + band)));
  };
  for (const Keypoint& kp : right.keypoints) {
    int lo, hi;
    band_rows(kp, &lo, &hi);
    for (int r = lo; r <= hi; ++r) ++row_start_[r + 1];
  }
  for (int r = 0; r < height; ++r) row_start_[r + 1] += row_start_[r];
  row_items_.resize(row_start_[height]);
  {
    // Fill using a moving cursor per row (row_start_ shifted back afterwards).
    for (int j = 0; j < right.size(); ++j) {
      int lo, hi;
      band_rows(right.keypoints[j], &lo, &hi);
      for (int r = lo; r <= hi; ++r) row_items_[row_start_[r]++] = j;
    }
    for (int r = height; r > 0; --r) row_start_[r] = row_start_[r - 1];
    row_start_[0] = 0;
  }

  const double fb = geometry_.fx * geometry_.baseline_m;
  const double max_disparity = options_.min_depth_m > 0.0 ? fb / options_.min_depth_m : 1e9;
  const double min_disparity = options_.max_depth_m > 0.0 ? fb / options_.max_depth_m : 0.0;
  const int w = options_.sad_half_window;
  const int search = options_.sad_search_px;
  const int levels = std::min(left.pyramid.num_levels(), right.pyramid.num_levels());

  sad_.assign(n, -1.0f);
  std::vector<float>& sad_of = sad_;
  int accepted = 0;
  int sad_values[128];
  // Pass 1: the best right candidate of every left keypoint by descriptor.
  best_right_.assign(n, -1);
  best_distance_.assign(n, INT_MAX);
  for (int i = 0; i < n; ++i) {
    const Keypoint& kl = left.keypoints[i];
    const int row = static_cast<int>(std::lround(kl.y));
    if (row < 0 || row >= height || kl.level >= levels) continue;
    const double x_max = kl.x - geometry_.cx_offset_px - min_disparity;
    const double x_min = kl.x - geometry_.cx_offset_px - max_disparity;
    int best = INT_MAX, second = INT_MAX, best_j = -1;
    for (int c = row_start_[row]; c < row_start_[row + 1]; ++c) {
      const int j = row_items_[c];
      const Keypoint& kr = right.keypoints[j];
      if (std::abs(kr.level - kl.level) > 1) continue;
      if (kr.x < x_min || kr.x > x_max) continue;
      const int d = HammingDistance(left.descriptors[i], right.descriptors[j]);
      if (d < best) {
        second = best;
        best = d;
        best_j = j;
      } else if (d < second) {
        second = d;
      }
    }
    if (best_j < 0 || best > options_.max_hamming) continue;
    if (options_.ratio < 1.0f && second != INT_MAX &&
        static_cast<float>(best) >= options_.ratio * static_cast<float>(second)) {
      continue;
    }
    best_right_[i] = best_j;
    best_distance_[i] = best;
  }
  // Uniqueness: a right keypoint claimed by several left ones stays with the closest descriptor
  // (ties: the first); the others were ambiguous or occluded.
  if (options_.unique) {
    right_claim_.assign(right.size(), -1);
    for (int i = 0; i < n; ++i) {
      const int j = best_right_[i];
      if (j < 0) continue;
      const int holder = right_claim_[j];
      if (holder < 0 || best_distance_[i] < best_distance_[holder]) right_claim_[j] = i;
    }
    for (int i = 0; i < n; ++i) {
      if (best_right_[i] >= 0 && right_claim_[best_right_[i]] != i) best_right_[i] = -1;
    }
  }

  // Pass 2: SAD refinement on the left keypoint's level.
  for (int i = 0; i < n; ++i) {
    const int best_j = best_right_[i];
    if (best_j < 0) continue;
    const Keypoint& kl = left.keypoints[i];
    const float scale = left.pyramid.scale(kl.level);
    const cv::Mat& image_l = left.pyramid.level(kl.level);
    const cv::Mat& image_r = right.pyramid.level(kl.level);
    const int xl = static_cast<int>(std::lround((kl.x + 0.5f) / scale - 0.5f));
    const int yl = static_cast<int>(std::lround((kl.y + 0.5f) / scale - 0.5f));
    const int xr0 =
        static_cast<int>(std::lround((right.keypoints[best_j].x + 0.5f) / scale - 0.5f));
    if (yl - w < 0 || yl + w >= image_l.rows || xl - w < 0 || xl + w >= image_l.cols) continue;
    if (xr0 - search - w < 0 || xr0 + search + w >= image_r.cols || yl + w >= image_r.rows) {
      continue;
    }
    const int stride_l = static_cast<int>(image_l.step[0]);
    if (stride_l != static_cast<int>(image_r.step[0])) continue;  // same-size pyramids only
    const SadFit fit = FitSad(image_l.ptr<uint8_t>(yl) + xl, image_r.ptr<uint8_t>(yl) + xr0,
                              stride_l, w, search, sad_values);
    if (!fit.ok) continue;
    // The fit matched the left level pixel xl; a sub-pixel keypoint sits off it along the row
    // by kl.x − xl (level 0), and so does its match.
    const float xl0 = (static_cast<float>(xl) + 0.5f) * scale - 0.5f;
    float x_right = (static_cast<float>(xr0) + fit.offset + 0.5f) * scale - 0.5f + (kl.x - xl0);
    // Keypoints of coarse levels: refine once more on level 0, where a level pixel's error
    // would be scale_factor^level times smaller.
    if (kl.level > 0 && options_.refine_on_level0) {
      const cv::Mat& full_l = left.pyramid.level(0);
      const cv::Mat& full_r = right.pyramid.level(0);
      const int x0 = static_cast<int>(std::lround(kl.x));
      const int y0 = static_cast<int>(std::lround(kl.y));
      const float predicted = static_cast<float>(x0) - (kl.x - x_right);
      const int center = static_cast<int>(std::lround(predicted));
      const int search0 = static_cast<int>(std::ceil(scale)) + 1;
      if (y0 - w >= 0 && y0 + w < full_l.rows && x0 - w >= 0 && x0 + w < full_l.cols &&
          center - search0 - w >= 0 && center + search0 + w < full_r.cols) {
        const SadFit fine = FitSad(full_l.ptr<uint8_t>(y0) + x0, full_r.ptr<uint8_t>(y0) + center,
                                   static_cast<int>(full_l.step[0]), w, search0, sad_values);
        if (fine.ok) x_right = kl.x - (static_cast<float>(x0) - (center + fine.offset));
      }
    }
    const int best_sad = fit.sad;
    if (options_.distinct_sad_ratio > 0.0f && fit.second_sad != INT_MAX &&
        static_cast<float>(fit.sad) >
            options_.distinct_sad_ratio * static_cast<float>(fit.second_sad)) {
      continue;
    }
    if (options_.halves_check_px > 0.0f &&
        !HalvesAgree(left.pyramid.level(0), right.pyramid.level(0), kl.x, x_right,
                     static_cast<int>(std::lround(kl.y)), w, options_.halves_check_px,
                     sad_values)) {
      continue;
    }
    if (options_.lr_check_px > 0.0f &&
        !LeftRightConsistent(left.pyramid.level(0), right.pyramid.level(0), kl.x, x_right,
                             static_cast<int>(std::lround(kl.y)), w, options_.lr_check_px,
                             sad_values)) {
      continue;
    }
    const double disparity = kl.x - x_right - geometry_.cx_offset_px;
    if (disparity <= 0.0 || disparity < min_disparity || disparity > max_disparity) continue;
    frame->right_x[i] = x_right;
    frame->depth[i] = static_cast<float>(fb / disparity);
    frame->right_index[i] = best_j;
    sad_of[i] = static_cast<float>(best_sad);
    ++accepted;
  }
  if (accepted == 0) return;

  // Outlier rejection: SAD far above the frame's median marks a wrong or occluded match.
  std::vector<float>& accepted_sad = median_scratch_;
  accepted_sad.clear();
  for (int i = 0; i < n; ++i) {
    if (sad_of[i] >= 0.0f) accepted_sad.push_back(sad_of[i]);
  }
  const float limit = options_.outlier_factor * Median(&accepted_sad);
  for (int i = 0; i < n; ++i) {
    if (sad_of[i] < 0.0f) continue;
    if (sad_of[i] > limit) {
      frame->right_x[i] = -1.0f;
      frame->depth[i] = -1.0f;
      frame->right_index[i] = -1;
    } else {
      ++frame->num_matched;
    }
  }
}

RowDisparityReport MeasureRowDisparity(const OrbFeatures& left, const OrbFeatures& right,
                                       float row_search_px, int max_hamming) {
  RowDisparityReport report;
  auto best_match = [&](const OrbFeatures& from, int i, const OrbFeatures& to) {
    const Keypoint& k = from.keypoints[i];
    int best = INT_MAX, best_j = -1;
    for (int j = 0; j < to.size(); ++j) {
      const Keypoint& c = to.keypoints[j];
      if (std::abs(c.y - k.y) > row_search_px || std::abs(c.level - k.level) > 1) continue;
      const int d = HammingDistance(from.descriptors[i], to.descriptors[j]);
      if (d < best) {
        best = d;
        best_j = j;
      }
    }
    return best <= max_hamming ? best_j : -1;
  };
  std::vector<float> dy;
  for (int i = 0; i < left.size(); ++i) {
    const int j = best_match(left, i, right);
    if (j < 0 || best_match(right, j, left) != i) continue;
    dy.push_back(left.keypoints[i].y - right.keypoints[j].y);
  }
  report.num_matches = static_cast<int>(dy.size());
  if (dy.empty()) return report;
  report.median_px = Median(&dy);
  for (float& v : dy) v = std::abs(v - report.median_px);
  report.mad_px = Median(&dy);
  return report;
}

}  // namespace fathom
