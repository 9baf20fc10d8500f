#include "slam/feature/orb.h"

#include "slam/feature/fast.h"

#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <bit>
#include <cassert>
#include <cmath>
#include <cstring>
#include <numbers>

namespace fathom {
namespace {

// Keypoints stay this far (level pixels) from a level's border, so that the orientation disc
// (radius kPatchRadius) and every rotated BRIEF test point (radius ≤ kPatternRadius) are inside.
constexpr int kPatchRadius = 15;
constexpr int kPatternRadius = 13;
constexpr int kBorder = kPatchRadius + 1;
constexpr int kAngleBins = 30;  // BRIEF steering in 12° steps (as the ORB paper does)
constexpr int kPerCell = 3;     // corners kept per grid cell
// Levels with cells at least this large (level pixels) are searched at high_fast_threshold
// first and only their cells left empty at fast_threshold (see DetectLevel).
constexpr int kCascadeMinCellPx = 48;

struct TestPair {
  int8_t ax, ay, bx, by;
};

// The 256 BRIEF test pairs: points drawn from an isotropic Gaussian (σ = patch/5, BRIEF's
// G II sampling) inside a disc, with a fixed integer PRNG so that every platform gets the same
// pattern.
std::array<TestPair, 256> MakePattern() {
  uint64_t state = 0x9E3779B97F4A7C15ull;
  auto next_uniform = [&state]() {  // splitmix64 → (0, 1)
    state += 0x9E3779B97F4A7C15ull;
    uint64_t z = state;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return (static_cast<double>(z >> 11) + 0.5) / 9007199254740992.0;
  };
  const double sigma = (2 * kPatchRadius + 1) / 5.0;
  auto next_point = [&](int8_t* x, int8_t* y) {
    while (true) {
      const double r = std::sqrt(-2.0 * std::log(next_uniform()));
      const double phi = 2.0 * std::numbers::pi * next_uniform();
      const int px = static_cast<int>(std::lround(sigma * r * std::cos(phi)));
      const int py = static_cast<int>(std::lround(sigma * r * std::sin(phi)));
      if (px * px + py * py <= kPatternRadius * kPatternRadius) {
        *x = static_cast<int8_t>(px);
        *y = static_cast<int8_t>(py);
        return;
      }
    }
  };
  std::array<TestPair, 256> pattern;
  for (TestPair& pair : pattern) {
    do {
      next_point(&pair.ax, &pair.ay);
      next_point(&pair.bx, &pair.by);
    } while (pair.ax == pair.bx && pair.ay == pair.by);
  }
  return pattern;
}

const std::array<TestPair, 256>& Pattern() {
  static const std::array<TestPair, 256> pattern = MakePattern();
  return pattern;
}

// Half-widths of the orientation disc per row offset.
std::array<int, kPatchRadius + 1> MakeDiscHalfWidths() {
  std::array<int, kPatchRadius + 1> umax{};
  for (int v = 0; v <= kPatchRadius; ++v) {
    umax[v] = static_cast<int>(std::floor(std::sqrt(kPatchRadius * kPatchRadius - v * v + 0.5)));
  }
  return umax;
}

using fast::Corner;

// The BRIEF tests read a patch of (2·kPatternRadius + 1)² pixels around the keypoint,
// smoothed by a separable binomial kernel (3, 5 or 7 taps), rows kPatchStride bytes apart.
constexpr int kPatchSide = 2 * kPatternRadius + 1;
constexpr int kPatchStride = 32;
static_assert(kPatchSide == fast::kBriefPatchSide && kPatchStride == fast::kBriefPatchStride,
              "fast::SmoothPatchBinomial7 smooths this patch");

struct SmoothingKernel {
  int radius;      // taps = 2·radius + 1
  int weights[7];  // sum 2^shift
  int shift;
};

const SmoothingKernel& KernelFor(int blur_kernel) {
  static const SmoothingKernel kNone{0, {1}, 0};
  static const SmoothingKernel k3{1, {1, 2, 1}, 2};
  static const SmoothingKernel k5{2, {1, 4, 6, 4, 1}, 4};
  // Radius 3 is smoothed by SmoothPatchBinomial7 (these are its weights, up to rounding).
  static const SmoothingKernel k7{3, {1, 6, 15, 20, 15, 6, 1}, 6};
  if (blur_kernel >= 7) return k7;
  if (blur_kernel >= 5) return k5;
  if (blur_kernel >= 3) return k3;
  return kNone;
}

// Smooths the kPatchSide² patch centred on `center` (rows `stride` apart; the kernel's radius
// more around it must be inside the image, and 8 bytes to the right of it inside the buffer)
// into `out` (kPatchSide rows of kPatchStride; columns past kPatchSide are don't-care).
// Horizontal pass rounded to 8 bits, then vertical: 16-bit arithmetic on whole 32-pixel rows
// with a fixed radius, which the compiler vectorises fully.
template <int kRadius>
void SmoothPatchFixed(const uint8_t* center, int stride, const SmoothingKernel& kernel,
                      uint8_t* out) {
  constexpr int kRows = kPatchSide + 2 * kRadius;
  const uint16_t round = static_cast<uint16_t>((1 << kernel.shift) >> 1);
  const int shift = kernel.shift;
  uint16_t w[2 * kRadius + 1];
  for (int k = 0; k <= 2 * kRadius; ++k) w[k] = static_cast<uint16_t>(kernel.weights[k]);
  uint16_t rows[kRows][kPatchStride];
  for (int y = 0; y < kRows; ++y) {
    const uint8_t* src =
        center + (y - kPatternRadius - kRadius) * stride - kPatternRadius - kRadius;
    uint16_t acc[kPatchStride] = {};
    for (int k = 0; k <= 2 * kRadius; ++k) {
      for (int x = 0; x < kPatchStride; ++x) acc[x] += w[k] * src[x + k];
    }
    for (int x = 0; x < kPatchStride; ++x) rows[y][x] = (acc[x] + round) >> shift;
  }
  for (int y = 0; y < kPatchSide; ++y) {
    uint16_t acc[kPatchStride] = {};
    for (int k = 0; k <= 2 * kRadius; ++k) {
      for (int x = 0; x < kPatchStride; ++x) acc[x] += w[k] * rows[y + k][x];
    }
    uint8_t* dst = out + y * kPatchStride;
    for (int x = 0; x < kPatchStride; ++x) dst[x] = static_cast<uint8_t>((acc[x] + round) >> shift);
  }
}

void SmoothPatch(const uint8_t* center, int stride, const SmoothingKernel& kernel, uint8_t* out) {
  switch (kernel.radius) {
    case 3:  // every build, SIMD or not, so features stay the same on every instruction set
      return fast::SmoothPatchBinomial7(center, stride, out);
    case 2:
      return SmoothPatchFixed<2>(center, stride, kernel, out);
    case 1:
      return SmoothPatchFixed<1>(center, stride, kernel, out);
    default:
      return SmoothPatchFixed<0>(center, stride, kernel, out);
  }
}

// The intensity moments m10 = Σ u·I, m01 = Σ v·I over the disc of radius kPatchRadius around
// `center` (rows `stride` apart; half-widths `umax`). With 128-bit universal intrinsics, each
// pair of rows ±v is 32 pixels from u = −16 (a keypoint is kBorder = 16 from the level's
// edges): u·mask and mask tables per v select the disc, 16-bit pair multiply-adds sum it. The
// integer sums are the scalar loop's exactly, so the angle is the same bit for bit.
void DiscMoments(const uint8_t* center, int stride, const std::array<int, kPatchRadius + 1>& umax,
                 int* m10_out, int* m01_out) {
#if CV_SIMD128
  static_assert(kBorder >= 16 && kPatchRadius <= 15, "32 pixels from u = -16 cover the disc");
  struct Tables {
    alignas(16) int16_t u_weight[kPatchRadius + 1][32];  // u inside row v's chord, else 0
    alignas(16) int16_t inside[kPatchRadius + 1][32];    // -1 (all bits) inside, else 0
  };
  static const Tables tables = [&umax] {
    Tables t{};
    for (int v = 0; v <= kPatchRadius; ++v) {
      for (int i = 0; i < 32; ++i) {
        const int u = i - 16;
        const bool in = std::abs(u) <= umax[v];
        t.u_weight[v][i] = static_cast<int16_t>(in ? u : 0);
        t.inside[v][i] = static_cast<int16_t>(in ? -1 : 0);
      }
    }
    return t;
  }();
  using cv::v_int16x8;
  using cv::v_int32x4;
  auto load_row = [](const uint8_t* p, v_int16x8(&out)[4]) {
    cv::v_uint16x8 a, b, c, d;
    cv::v_expand(cv::v_load(p), a, b);
    cv::v_expand(cv::v_load(p + 16), c, d);
    out[0] = cv::v_reinterpret_as_s16(a);
    out[1] = cv::v_reinterpret_as_s16(b);
    out[2] = cv::v_reinterpret_as_s16(c);
    out[3] = cv::v_reinterpret_as_s16(d);
  };
  v_int32x4 acc10 = cv::v_setzero_s32(), acc01 = cv::v_setzero_s32();
  v_int16x8 mid[4];
  load_row(center - 16, mid);
  for (int k = 0; k < 4; ++k) {
    acc10 += cv::v_dotprod(mid[k], cv::v_load(tables.u_weight[0] + 8 * k));
  }
  for (int v = 1; v <= kPatchRadius; ++v) {
    v_int16x8 below[4], above[4];
    load_row(center + v * stride - 16, below);
    load_row(center - v * stride - 16, above);
    const v_int16x8 vv = cv::v_setall_s16(static_cast<int16_t>(v));
    for (int k = 0; k < 4; ++k) {
      acc10 += cv::v_dotprod(below[k] + above[k], cv::v_load(tables.u_weight[v] + 8 * k));
      const v_int16x8 diff = (below[k] - above[k]) & cv::v_load(tables.inside[v] + 8 * k);
      acc01 += cv::v_dotprod(diff, vv);
    }
  }
  *m10_out = cv::v_reduce_sum(acc10);
  *m01_out = cv::v_reduce_sum(acc01);
#else
  int m10 = 0, m01 = 0;
  for (int u = -kPatchRadius; u <= kPatchRadius; ++u) m10 += u * center[u];
  for (int v = 1; v <= kPatchRadius; ++v) {
    const uint8_t* below = center + v * stride;
    const uint8_t* above = center - v * stride;
    const int d = umax[v];
    int sum_diff = 0;
    for (int u = -d; u <= d; ++u) {
      m10 += u * (below[u] + above[u]);
      sum_diff += below[u] - above[u];
    }
    m01 += v * sum_diff;
  }
  *m10_out = m10;
  *m01_out = m01;
#endif
}

// Orders corners by score, then raster position, so selections never depend on sort stability.
bool StrongerCorner(const Corner& a, const Corner& b) {
  if (a.score != b.score) return a.score > b.score;
  if (a.y != b.y) return a.y < b.y;
  return a.x < b.x;
}

}  // namespace

// Universal intrinsics where the baseline has no popcount instruction (x86-64 without
// -mpopcnt, where std::popcount is a call into libgcc): byte counts of the XOR, summed by
// _mm_sad_epu8 / vaddv. std::popcount where the instruction exists (AArch64, -mpopcnt).
int HammingDistance(const OrbDescriptor& a, const OrbDescriptor& b) {
#if CV_SIMD128 && !defined(__POPCNT__) && !defined(__aarch64__)
  const cv::v_uint8x16 x0 = cv::v_load(a.data()) ^ cv::v_load(b.data());
  const cv::v_uint8x16 x1 = cv::v_load(a.data() + 16) ^ cv::v_load(b.data() + 16);
  return static_cast<int>(cv::v_reduce_sum(cv::v_popcount(x0) + cv::v_popcount(x1)));
#else
  uint64_t wa[4], wb[4];
  std::memcpy(wa, a.data(), 32);
  std::memcpy(wb, b.data(), 32);
  return std::popcount(wa[0] ^ wb[0]) + std::popcount(wa[1] ^ wb[1]) +
         std::popcount(wa[2] ^ wb[2]) + std::popcount(wa[3] ^ wb[3]);
#endif
}

void ImagePyramid::Build(const cv::Mat& image, int num_levels, float scale_factor) {
  assert(image.type() == CV_8UC1);
  image.copyTo(Level0(image.size(), num_levels, scale_factor));
  BuildFromLevel0();
}

cv::Mat ImagePyramid::Level0(cv::Size size, int num_levels, float scale_factor) {
  assert(num_levels >= 1 && scale_factor > 1.0f);
  // Level sizes as cv::resize computes them from the previous level with fx = 1/scale, so that
  // level l maps to level 0 by exactly scale_factor^l: x0 = (xl + 0.5)·s^l − 0.5.
  const double inv_scale = 1.0 / scale_factor;
  std::vector<cv::Size> sizes(num_levels);
  sizes[0] = size;
  int total_rows = sizes[0].height;
  for (int l = 1; l < num_levels; ++l) {
    sizes[l] =
        cv::Size(cvRound(sizes[l - 1].width * inv_scale), cvRound(sizes[l - 1].height * inv_scale));
    total_rows += sizes[l].height;
  }
  // All levels stacked in one buffer with a common stride (a BRIEF offset table then serves
  // every level); allocated only when the image size changes.
  // One spare row: patch filters may read a few bytes past a row's end.
  if (buffer_.rows != total_rows + 1 || buffer_.cols != sizes[0].width) {
    buffer_.create(total_rows + 1, sizes[0].width, CV_8UC1);
  }
  levels_.resize(num_levels);
  scales_.resize(num_levels);
  scale_factor_ = scale_factor;
  int row = 0;
  for (int l = 0; l < num_levels; ++l) {
    levels_[l] = buffer_(cv::Rect(0, row, sizes[l].width, sizes[l].height));
    scales_[l] = static_cast<float>(std::pow(static_cast<double>(scale_factor), l));
    row += sizes[l].height;
  }
  return levels_[0];
}

void ImagePyramid::BuildFromLevel0() {
  // The default scale has its own resampler (about twice as fast as cv::resize's); any other
  // goes through cv::resize.
  const bool six_fifths = scale_factor_ == 1.2f;
  if (six_fifths) row_scratch_.resize(static_cast<size_t>(levels_[0].cols) + 64);
  const double inv_scale = 1.0 / scale_factor_;
  for (size_t l = 1; l < levels_.size(); ++l) {
    if (six_fifths) {
      fast::DownscaleSixFifths(levels_[l - 1], row_scratch_.data(), &levels_[l]);
    } else {
      cv::resize(levels_[l - 1], levels_[l], cv::Size(), inv_scale, inv_scale, cv::INTER_LINEAR);
    }
  }
}

struct OrbExtractor::Scratch {
  std::vector<Corner> corners;  // FAST corners of one pass (sized to the most possible)
  std::vector<Corner> cells;    // kPerCell best corners per grid cell
  std::vector<uint8_t> cell_count;
  std::vector<Corner> selected;
  std::vector<uint8_t> fast_scratch;  // fast::Detect's score rows
  std::vector<int16_t> cell_of_x;     // grid column of each level x
  int offsets_stride = -1;
  std::vector<int32_t> offsets;  // [bin][512] rotated test point offsets for `offsets_stride`
};

OrbExtractor::OrbExtractor(const OrbOptions& options)
    : options_(options), scratch_(std::make_unique<Scratch>()) {
  const int levels = std::max(1, options_.num_levels);
  level_targets_.assign(levels, 0);
  const double factor = 1.0 / options_.scale_factor;
  double per_level = options_.num_features * (1.0 - factor) / (1.0 - std::pow(factor, levels));
  int assigned = 0;
  for (int l = 0; l + 1 < levels; ++l) {
    level_targets_[l] = static_cast<int>(std::lround(per_level));
    assigned += level_targets_[l];
    per_level *= factor;
  }
  level_targets_[levels - 1] = std::max(0, options_.num_features - assigned);
}

OrbExtractor::~OrbExtractor() = default;
OrbExtractor::OrbExtractor(OrbExtractor&&) noexcept = default;
OrbExtractor& OrbExtractor::operator=(OrbExtractor&&) noexcept = default;

void OrbExtractor::Extract(const cv::Mat& gray, OrbFeatures* features) {
  assert(gray.type() == CV_8UC1);
  Extract(
      gray.size(), [&gray](cv::Mat* level0) { gray.copyTo(*level0); }, features);
}

void OrbExtractor::Extract(cv::Size size, const std::function<void(cv::Mat* level0)>& write,
                           OrbFeatures* features) {
  const cv::Mat level0 = features->pyramid.Level0(size, options_.num_levels, options_.scale_factor);
  cv::Mat image = level0;
  write(&image);
  if (image.data != level0.data) {  // `write` reallocated it
    assert(image.size() == size && image.type() == CV_8UC1);
    image.copyTo(level0);
  }
  features->pyramid.BuildFromLevel0();
  Detect(features->pyramid, &features->keypoints);
  Describe(features->pyramid, &features->keypoints, &features->descriptors);
}

void OrbExtractor::DetectLevel(const cv::Mat& image, int level, float scale,
                               std::vector<Keypoint>* out) {
  Scratch& s = *scratch_;
  const int target = level_targets_[level];
  const cv::Rect inner(kBorder, kBorder, image.cols - 2 * kBorder, image.rows - 2 * kBorder);
  if (target <= 0 || image.cols < 40 || inner.width < 16 || inner.height < 3) return;

  // About one cell per wanted feature, no smaller than cell_size_px.
  const double area = static_cast<double>(inner.width) * inner.height;
  const int cell = std::max(std::max(8, options_.cell_size_px / 2),
                            static_cast<int>(std::lround(std::sqrt(area / target))));
  const int cols = std::max(1, (inner.width + cell - 1) / cell);
  const int rows = std::max(1, (inner.height + cell - 1) / cell);
  s.cells.assign(static_cast<size_t>(cols) * rows * kPerCell, Corner{});
  s.cell_count.assign(static_cast<size_t>(cols) * rows, 0);

  s.fast_scratch.resize(static_cast<size_t>(fast::ScratchBytes(image.cols)));
  // Suppression leaves no two corners 8-adjacent: at most one per 2×2 block.
  // (Grown only: level 0 comes again after the small levels, and a resize would clear it.)
  const size_t max_corners = static_cast<size_t>((inner.width + 1) / 2) * ((inner.height + 1) / 2);
  if (s.corners.size() < max_corners) s.corners.resize(max_corners);
  const fast::Image fast_image{image.data, static_cast<int>(image.step[0]), image.cols, image.rows};
  int num_corners = 0;
  auto detect = [&](const cv::Rect& rect, int threshold) {
    num_corners =
        fast::Detect(fast_image, fast::Roi{rect.x, rect.y, rect.width, rect.height}, threshold,
                     s.fast_scratch.data(), s.corners.data(), static_cast<int>(max_corners));
  };

  // Cell of a corner without a division per corner: the column of each x, the first cell of
  // each row of cells.
  s.cell_of_x.resize(image.cols);
  for (int x = 0; x < image.cols; ++x) {
    s.cell_of_x[x] = static_cast<int16_t>(std::max(0, x - kBorder) / cell);
  }
  auto add_to_cells = [&]() {
    int cell_row_y = -1, cell_row_first = 0;
    for (int i = 0; i < num_corners; ++i) {
      const Corner& c = s.corners[i];
      if (c.y != cell_row_y) {  // corners come in raster order
        cell_row_y = c.y;
        cell_row_first = ((c.y - kBorder) / cell) * cols;
      }
      const int ci = cell_row_first + s.cell_of_x[c.x];
      Corner* slots = &s.cells[static_cast<size_t>(ci) * kPerCell];
      uint8_t& n = s.cell_count[ci];
      // A full cell takes only a corner stronger than its weakest: a later one of equal score
      // loses the tie (corners of one cell come in raster order).
      if (n == kPerCell && c.score <= slots[kPerCell - 1].score) continue;
      // Insertion into the cell's short sorted list.
      int pos = n < kPerCell ? n : kPerCell;
      while (pos > 0 && StrongerCorner(c, slots[pos - 1])) --pos;
      if (pos >= kPerCell) continue;
      for (int k = std::min<int>(n, kPerCell - 1); k > pos; --k) slots[k] = slots[k - 1];
      slots[pos] = c;
      if (n < kPerCell) ++n;
    }
  };

  auto cell_rect = [&](int cx, int cy) {
    return cv::Rect(kBorder + cx * cell, kBorder + cy * cell, cell, cell) & inner;
  };
  // Threshold tiers. A corner's score is the largest threshold it passes, and non-maximum
  // suppression only ever lets a stronger corner suppress a weaker one; so the corners of a
  // search at a threshold t are exactly those of a search at a lower one that score above t.
  // One search at the normal threshold gives every threshold's corners at once: a cell keeps
  // its corners above high_fast_threshold if it has any (strong corners first; most of the
  // image's cells), else those above fast_threshold. On levels with large cells (few cells
  // for the area: level 0-2 of 1280×1024 at 1500 features) the whole level is searched at the
  // high threshold first, where the pretests reject most vectors, and only the cells it leaves
  // empty at the normal one (the cascade: ~10 % faster there on Middlebury aloe; with small
  // cells the per-cell searches cost more than the one pass). Cells left without a corner
  // (low contrast: shade, turbid water) are searched again at min_fast_threshold.
  const int first = options_.fast_threshold;
  if (options_.high_fast_threshold > first && cell >= kCascadeMinCellPx) {
    detect(inner, options_.high_fast_threshold);
    add_to_cells();
    for (int cy = 0; cy < rows; ++cy) {
      for (int cx = 0; cx < cols; ++cx) {
        if (s.cell_count[cy * cols + cx] != 0) continue;
        detect(cell_rect(cx, cy), first);
        add_to_cells();
      }
    }
  } else {
    detect(inner, first);
    add_to_cells();
  }
  if (options_.min_fast_threshold < first) {
    for (int cy = 0; cy < rows; ++cy) {
      for (int cx = 0; cx < cols; ++cx) {
        if (s.cell_count[cy * cols + cx] != 0) continue;
        const cv::Rect rect = cell_rect(cx, cy);
        if (rect.width < 1 || rect.height < 1) continue;
        detect(rect, options_.min_fast_threshold);
        add_to_cells();
      }
    }
  }
  // The cascade's tiers: a cell counts only its corners of its best one's tier (≤ off).
  const int high = options_.high_fast_threshold;
  for (size_t ci = 0; ci < s.cell_count.size(); ++ci) {
    const int n = s.cell_count[ci];
    if (n == 0) continue;
    const Corner* slots = &s.cells[ci * kPerCell];
    const int best = slots[0].score;
    const int tier = high > first && best > high ? high
                     : best > first              ? first
                                                 : options_.min_fast_threshold;
    int kept = 1;
    while (kept < n && slots[kept].score > tier) ++kept;
    s.cell_count[ci] = static_cast<uint8_t>(kept);
  }

  // Even selection: every cell's best first, then the cells' second bests, ... each round by
  // strength, until the level's target is met.
  s.selected.clear();
  int remaining = target;
  for (int round = 0; round < kPerCell && remaining > 0; ++round) {
    const size_t first = s.selected.size();
    for (size_t ci = 0; ci < s.cell_count.size(); ++ci) {
      if (s.cell_count[ci] > round) s.selected.push_back(s.cells[ci * kPerCell + round]);
    }
    const int added = static_cast<int>(s.selected.size() - first);
    if (added > remaining) {
      std::nth_element(s.selected.begin() + first, s.selected.begin() + first + remaining,
                       s.selected.end(), StrongerCorner);
      s.selected.resize(first + remaining);
    }
    remaining -= std::min(added, remaining);
  }
  std::sort(s.selected.begin(), s.selected.end(),
            [](const Corner& a, const Corner& b) { return a.y != b.y ? a.y < b.y : a.x < b.x; });
  for (const Corner& c : s.selected) {
    Keypoint kp;
    float dx = 0.0f, dy = 0.0f;
    if (options_.subpixel) {
      // The peak of a parabola through the scores at −1, 0, +1 (c's is the largest of its 3×3
      // neighbourhood, except across a cell border; clamped so that the keypoint still rounds
      // to c, where orientation and descriptor are computed).
      auto peak = [&c](int minus, int plus) {
        const int curvature = minus + plus - 2 * static_cast<int>(c.score);
        if (curvature >= 0) return 0.0f;
        return std::clamp(0.5f * static_cast<float>(minus - plus) / curvature, -0.49f, 0.49f);
      };
      // The neighbours' scores as detection left them (0: not computed there, or no corner).
      auto score = [&fast_image](int stored, int x, int y) {
        return stored != 0 ? stored : fast::Score(fast_image, x, y);
      };
      dx = peak(score(c.left, c.x - 1, c.y), score(c.right, c.x + 1, c.y));
      dy = peak(score(c.up, c.x, c.y - 1), score(c.down, c.x, c.y + 1));
    }
    kp.x = (c.x + dx + 0.5f) * scale - 0.5f;
    kp.y = (c.y + dy + 0.5f) * scale - 0.5f;
    kp.response = c.score;
    kp.level = level;
    out->push_back(kp);
  }
}

void OrbExtractor::Detect(const ImagePyramid& pyramid, std::vector<Keypoint>* keypoints) {
  keypoints->clear();
  keypoints->reserve(options_.num_features);
  const int levels = std::min(pyramid.num_levels(), static_cast<int>(level_targets_.size()));
  for (int l = 0; l < levels; ++l) {
    DetectLevel(pyramid.level(l), l, pyramid.scale(l), keypoints);
  }
}

void OrbExtractor::Describe(const ImagePyramid& pyramid, std::vector<Keypoint>* keypoints,
                            std::vector<OrbDescriptor>* descriptors) {
  Scratch& s = *scratch_;
  const int levels = pyramid.num_levels();
  descriptors->resize(keypoints->size());
  if (levels == 0 || keypoints->empty()) return;

  // Rotated test offsets in the smoothed patch (stride kPatchStride), per angle bin.
  const auto& pattern = Pattern();
  if (s.offsets_stride != kPatchStride) {
    s.offsets.resize(static_cast<size_t>(kAngleBins) * 512);
    for (int bin = 0; bin < kAngleBins; ++bin) {
      const double a = 2.0 * std::numbers::pi * bin / kAngleBins;
      const double ca = std::cos(a), sa = std::sin(a);
      int32_t* o = &s.offsets[static_cast<size_t>(bin) * 512];
      for (int i = 0; i < 256; ++i) {
        const TestPair& t = pattern[i];
        const auto rotate = [&](int px, int py) {
          const int rx = static_cast<int>(std::lround(ca * px - sa * py));
          const int ry = static_cast<int>(std::lround(sa * px + ca * py));
          assert(std::abs(rx) <= kPatternRadius && std::abs(ry) <= kPatternRadius);
          return ry * kPatchStride + rx;
        };
        o[2 * i] = rotate(t.ax, t.ay);
        o[2 * i + 1] = rotate(t.bx, t.by);
      }
    }
    s.offsets_stride = kPatchStride;
  }
  const SmoothingKernel& kernel = KernelFor(options_.blur_kernel);

  static const std::array<int, kPatchRadius + 1> umax = MakeDiscHalfWidths();
  const int level_stride = static_cast<int>(pyramid.level(0).step[0]);
  for (size_t k = 0; k < keypoints->size(); ++k) {
    Keypoint& kp = (*keypoints)[k];
    const float scale = pyramid.scale(kp.level);
    const int lx = static_cast<int>(std::lround((kp.x + 0.5f) / scale - 0.5f));
    const int ly = static_cast<int>(std::lround((kp.y + 0.5f) / scale - 0.5f));

    // Orientation: the intensity centroid of the disc on the unsmoothed level.
    const uint8_t* center = pyramid.level(kp.level).ptr<uint8_t>(ly) + lx;
    int m10 = 0, m01 = 0;
    DiscMoments(center, level_stride, umax, &m10, &m01);
    float angle = std::atan2(static_cast<float>(m01), static_cast<float>(m10));
    if (angle < 0.0f) angle += 2.0f * std::numbers::pi_v<float>;
    kp.angle_rad = angle;

    // Steered BRIEF on the keypoint's patch, smoothed here: 1500 patches of 27×27 are far fewer
    // pixels than the pyramid, and the smoothing is the same wherever the patch lies.
    int bin = static_cast<int>(std::lround(angle * (kAngleBins / (2.0 * std::numbers::pi))));
    if (bin >= kAngleBins) bin -= kAngleBins;
    const int32_t* o = &s.offsets[static_cast<size_t>(bin) * 512];
    uint8_t patch[kPatchSide * kPatchStride];
    SmoothPatch(center, level_stride, kernel, patch);
    const uint8_t* b = patch + kPatternRadius * kPatchStride + kPatternRadius;
    OrbDescriptor& d = (*descriptors)[k];
    for (int j = 0; j < 32; ++j) {
      const int32_t* oj = o + j * 16;
      uint8_t byte = 0;
      for (int i = 0; i < 8; ++i) {
        byte |= static_cast<uint8_t>((b[oj[2 * i]] < b[oj[2 * i + 1]]) << i);
      }
      d[j] = byte;
    }
  }
}

}  // namespace fathom
