// The FAST-9 kernel, written once in OpenCV's width-agnostic universal intrinsics (cv::v_uint8,
// vx_*) and compiled once per instruction set: fast.cc includes it for the baseline (SSE2,
// NEON), fast_avx2.cc for AVX2. Not a header: it must be included inside a namespace that
// differs per instruction set, after <opencv2/core/hal/intrin.hpp>, and nowhere else.

// FAST-9 on `roi` of `image` (roi at least 3 pixels inside the image) with 3×3 non-maximum
// suppression inside the roi; writes up to `capacity` corners in raster order (returns how
// many), scored by the largest threshold at which they would still be corners (+1, so ≥ 1):
// min(arc) − centre for a bright arc, centre − max(arc) for a dark one, maximised over the 16
// arcs of 9, with the scores of its 4 neighbours where they were computed. `scratch`:
// ScratchBytes(image.width) bytes, any contents.
//
// A vector of pixels at a time (16 with SSE2 and NEON, 32 with AVX2, 64 with AVX-512), with nothing
// but unsigned byte min/max/saturating subtraction (native everywhere): the best 9-arc's min comes
// from running minima over blocks of 9 (BestArc9, 57 operations per polarity), instead of the
// per-threshold segment test and a separate score. Two pretests reject vectors first: the
// compass (pixels 0, 4, 8, 12) and, at high thresholds, the 8 even pixels. Every row's scores
// (0 where no corner) are stored whole, a vector at a time, into a ring of three rows, and the
// suppression compares a vector of scores with its 8 neighbour vectors at once: only the
// surviving corners are ever handled one by one.
// The 16-pixel Bresenham circle of radius 3, clockwise from the top.
constexpr int kCircle[16][2] = {{0, -3}, {1, -3},  {2, -2},  {3, -1}, {3, 0},  {3, 1},
                                {2, 2},  {1, 3},   {0, 3},   {-1, 3}, {-2, 2}, {-3, 1},
                                {-3, 0}, {-3, -1}, {-2, -2}, {-1, -3}};

struct VMin {
  cv::v_uint8 operator()(const cv::v_uint8& a, const cv::v_uint8& b) const {
    return cv::v_min(a, b);
  }
};
struct VMax {
  cv::v_uint8 operator()(const cv::v_uint8& a, const cv::v_uint8& b) const {
    return cv::v_max(a, b);
  }
};

// outer over the 16 arcs of 9 of inner over the arc's pixels (max of mins for a bright corner),
// lane by lane, with van Herk / Gil-Werman running extremes: the circle unrolled to Q0..Q23
// (Qi = q[i mod 16]) in blocks of 9; every arc [k, k+8] is one block or a suffix of one block
// and a prefix of the next. 57 operations, where the min tree over pairs, quads and eights
// took 80.
template <typename Inner, typename Outer>
inline cv::v_uint8 BestArc9(const cv::v_uint8 (&q)[16], Inner inner, Outer outer) {
  cv::v_uint8 s0[9];  // s0[k] = inner(Q_k..Q_8)
  s0[8] = q[8];
  for (int k = 7; k >= 0; --k) s0[k] = inner(q[k], s0[k + 1]);
  cv::v_uint8 p1[8];  // p1[j − 9] = inner(Q_9..Q_j), j = 9..16
  p1[0] = q[9];
  for (int j = 10; j <= 16; ++j) p1[j - 9] = inner(p1[j - 10], q[j & 15]);
  cv::v_uint8 s1[9];  // s1[k − 9] = inner(Q_k..Q_17), k = 9..17
  s1[8] = q[1];
  for (int k = 16; k >= 9; --k) s1[k - 9] = inner(q[k & 15], s1[k - 8]);
  cv::v_uint8 p2[6];  // p2[j − 18] = inner(Q_18..Q_j), j = 18..23
  p2[0] = q[2];
  for (int j = 19; j <= 23; ++j) p2[j - 18] = inner(p2[j - 19], q[j & 15]);
  cv::v_uint8 best = outer(s0[0], s1[0]);  // arcs [0, 8] and [9, 17]
  for (int k = 1; k <= 8; ++k) best = outer(best, inner(s0[k], p1[k - 1]));
  for (int k = 10; k <= 15; ++k) best = outer(best, inner(s1[k - 9], p2[k - 10]));
  return best;
}

// Bit i set where lane i of `mask` (all ones or zeros per lane) is set: up to 64 lanes.
inline uint64_t LaneBits(const cv::v_uint8& mask) {
  if constexpr (cv::v_uint8::nlanes == 64) {
    return static_cast<uint64_t>(cv::v_signmask(mask));
  } else {
    return static_cast<uint32_t>(cv::v_signmask(mask));
  }
}

int Detect(const Image& image, const Roi& roi, int threshold, uint8_t* scratch, Corner* corners,
           int capacity) {
  using cv::v_uint8;
  constexpr int kLanes = v_uint8::nlanes;
  const int stride = image.stride;
  const int row_stride = ScratchRowStride(image.width);
  int num_corners = 0;
  int offsets[16];
  for (int k = 0; k < 16; ++k) offsets[k] = kCircle[k][1] * stride + kCircle[k][0];
  const uint8_t t_u8 = static_cast<uint8_t>(std::clamp(threshold, 1, 254));
  const v_uint8 t = cv::vx_setall_u8(t_u8);
  const v_uint8 zero = cv::vx_setzero_u8();
  const bool even_test = threshold >= 30;
  const int x_begin = roi.x;
  const int x_end = roi.x + roi.width;
  const int y_end = roi.y + roi.height;
  // The last vector of a row starts here so that its lanes (+3 for the circle) stay inside the
  // image; a vector that reaches outside the roi has those lanes masked to zero.
  const int x_last = std::min(x_end, image.width - 3) - kLanes;
  // Four score rows: a ring of three (row y in slot y mod 3) and one of zeros (the rows above
  // and below the roi). Every score outside the roi stays zero, and so do the scores of vectors
  // a pretest rejected (all at most the threshold: they cannot be corners, and they are no
  // corner's rival either, since a corner scores above the threshold).
  // (Only the columns the roi's vectors and their neighbours read: [x_begin − 1, the last
  // vector's end + 1].)
  const int clear_from = std::max(0, x_begin - 1);
  const int clear_to = std::min(row_stride, x_end + kLanes + 1);
  for (int r = 0; r < 4; ++r) {
    std::memset(scratch + r * row_stride + clear_from, 0,
                static_cast<size_t>(clear_to - clear_from));
  }
  const uint8_t* zero_row = scratch + 3 * row_stride;
  // kLanes zeros, kLanes ones, kLanes zeros: read at an offset, the lanes ≥ a or < b of a vector.
  alignas(64) uint8_t ramp[3 * kLanes];
  for (int i = 0; i < 3 * kLanes; ++i) ramp[i] = (i >= kLanes && i < 2 * kLanes) ? 0xff : 0;

  // Non-maximum suppression of one row against its neighbours, all 8 at once per vector:
  // strict against neighbours earlier in raster order, non-strict against later ones, so
  // exactly one corner of a tied pair survives. Only scores above the threshold are corners;
  // a neighbour at or below it never beats one, so its score there is as good as zero.
  auto retire_row = [&](int y, const uint8_t* up, const uint8_t* mid, const uint8_t* down) {
    for (int x = x_begin; x < x_end; x += kLanes) {
      const v_uint8 s = cv::vx_load(mid + x);
      const v_uint8 corner = s > t;
      if (LaneBits(corner) == 0) continue;
      // s > a ⇔ s − a (saturating) ≠ 0; s ≥ b ⇔ b − s (saturating) = 0.
      const v_uint8 strict =
          cv::v_min(cv::v_min(s - cv::vx_load(up + x - 1), s - cv::vx_load(up + x)),
                    cv::v_min(s - cv::vx_load(up + x + 1), s - cv::vx_load(mid + x - 1)));
      const v_uint8 loose =
          cv::v_max(cv::v_max(cv::vx_load(mid + x + 1) - s, cv::vx_load(down + x - 1) - s),
                    cv::v_max(cv::vx_load(down + x) - s, cv::vx_load(down + x + 1) - s));
      const v_uint8 keep = corner & (strict != zero) & (loose == zero);
      uint64_t bits = LaneBits(keep);
      while (bits != 0) {
        const int lane = std::countr_zero(bits);
        bits &= bits - 1;
        if (num_corners >= capacity) return;
        const int cx = x + lane;
        corners[num_corners++] = {static_cast<int16_t>(cx),
                                  static_cast<int16_t>(y),
                                  mid[cx],
                                  mid[cx - 1],
                                  mid[cx + 1],
                                  up[cx],
                                  down[cx]};
      }
    }
  };

  for (int y = roi.y; y < y_end; ++y) {
    uint8_t* score_row = scratch + (y % 3) * row_stride;
    const uint8_t* row = image.data + static_cast<ptrdiff_t>(y) * stride;
    int done_until = x_begin;
    for (int x0 = x_begin; done_until < x_end; x0 += kLanes) {
      const int x = std::max(3, std::min(x0, x_last));
      const uint8_t* p = row + x;
      done_until = x + kLanes;
      const v_uint8 c = cv::vx_load(p);
      const v_uint8 hi = c + t;  // saturating
      const v_uint8 lo = c - t;
      // A 9-arc holds two neighbouring compass pixels (of 0, 4, 8, 12): one of 0, 8 and one of
      // 4, 12. Rejects most vectors of flat areas with 4 loads.
      {
        const v_uint8 p0 = cv::vx_load(p + offsets[0]), p4 = cv::vx_load(p + offsets[4]);
        const v_uint8 p8 = cv::vx_load(p + offsets[8]), p12 = cv::vx_load(p + offsets[12]);
        const v_uint8 bright = cv::v_min(cv::v_max(p0, p8), cv::v_max(p4, p12)) - hi;
        const v_uint8 dark = lo - cv::v_max(cv::v_min(p0, p8), cv::v_min(p4, p12));
        if (cv::v_check_all((bright | dark) == zero)) {
          cv::v_store(score_row + x, zero);
          continue;
        }
      }
      // A 9-arc also holds four consecutive even pixels (0, 2, ..., 14; five when it starts on
      // an even one): the 8-point version of the same necessary condition. Costs 4 more loads
      // and 46 min/max; on Middlebury aloe at threshold 40 it rejects ~60% of the 32-pixel
      // vectors the compass test lets through (the full test below costs ~160). At 20 most
      // vectors hold a corner and it only costs (+10%).
      if (even_test) {
        v_uint8 e[8];
        for (int k = 0; k < 8; ++k) e[k] = cv::vx_load(p + offsets[2 * k]);
        v_uint8 mn2[8], mx2[8];
        for (int k = 0; k < 8; ++k) {
          mn2[k] = cv::v_min(e[k], e[(k + 1) & 7]);
          mx2[k] = cv::v_max(e[k], e[(k + 1) & 7]);
        }
        v_uint8 best_min = cv::v_min(mn2[0], mn2[2]), best_max = cv::v_max(mx2[0], mx2[2]);
        for (int k = 1; k < 8; ++k) {
          best_min = cv::v_max(best_min, cv::v_min(mn2[k], mn2[(k + 2) & 7]));
          best_max = cv::v_min(best_max, cv::v_max(mx2[k], mx2[(k + 2) & 7]));
        }
        if (cv::v_check_all(((best_min - hi) | (lo - best_max)) == zero)) {
          cv::v_store(score_row + x, zero);
          continue;
        }
      }
      v_uint8 q[16];
      for (int k = 0; k < 16; ++k) q[k] = cv::vx_load(p + offsets[k]);
      const v_uint8 arc_min = BestArc9(q, VMin{}, VMax{});        // brightest arc's darkest pixel
      const v_uint8 arc_max = BestArc9(q, VMax{}, VMin{});        // darkest arc's brightest pixel
      const v_uint8 score = cv::v_max(arc_min - c, c - arc_max);  // saturating
      v_uint8 kept = score;
      if (x < x_begin || x + kLanes > x_end) {  // lanes outside the roi stay zero
        const v_uint8 from = cv::vx_load(ramp + kLanes - std::max(0, x_begin - x));
        const v_uint8 to = cv::vx_load(ramp + 2 * kLanes - std::min(kLanes, x_end - x));
        kept = kept & from & to;
      }
      cv::v_store(score_row + x, kept);
    }
    if (y > roi.y) {
      retire_row(y - 1, y - 1 > roi.y ? scratch + ((y - 2) % 3) * row_stride : zero_row,
                 scratch + ((y - 1) % 3) * row_stride, score_row);
    }
  }
  // The last row: its lower neighbour is outside the roi.
  const int last = y_end - 1;
  retire_row(last, last > roi.y ? scratch + ((last - 1) % 3) * row_stride : zero_row,
             scratch + (last % 3) * row_stride, zero_row);
  return num_corners;
}
