// The 6/5 pyramid resampler, written once in OpenCV's width-agnostic universal intrinsics
// (cv::v_uint8, vx_*) and compiled once per instruction set like fast_kernel.inc: orb.cc
// includes it for the baseline (SSE2, NEON; scalar where neither), fast_wide.inc for AVX2 and
// AVX-512. Not a header: include it inside a namespace that differs per instruction set, after
// <opencv2/core/hal/intrin.hpp>. Every build gives the same bytes (integer arithmetic).
//
// Bilinear downscaling by exactly 6/5 (cv::resize's INTER_LINEAR geometry: output pixel x
// samples source x' = 1.2·x + 0.1, so every 5 outputs of a row take their taps from 6 source
// pixels with the same 5 fractions 0.1, 0.3, 0.5, 0.7, 0.9; likewise for rows). Vertical pass
// first, into one source-width row of bytes, then the horizontal pass; weights are 7-bit fixed
// point (13, 38, 64, 90, 115 / 128), each pass rounded to bytes, so a pixel differs from
// cv::resize's by at most a grey level or two. The horizontal pass needs no shuffle: a vector
// of G = lanes / 5 groups of 5 outputs (15 of 16 lanes with SSE2 and NEON, 30 of 32 with AVX2,
// 60 of 64 with AVX-512) takes the left taps of group g from the row g pixels on (output j of
// a vector starting at source 6·k reads source 6·k + j + j / 5), i.e. G loads at offsets
// 0 .. G − 1 merged by lane masks (the right taps: offsets 1 .. G) — plain loads and logic ops.
// Taps past the last source pixel are clamped to it, as cv::resize does.
// `row` has room for src.cols + 64 bytes; `dst` is already of the output size, and its rows
// may be written up to 4 bytes past their end (pyramid levels share a wider stride).
constexpr int kSixFifthsWeight[5] = {13, 38, 64, 90, 115};  // fraction · 128, rounded

void DownscaleSixFifths(const cv::Mat& src, uint8_t* row, cv::Mat* dst) {
  const int src_w = src.cols, src_h = src.rows;
  const int dst_w = dst->cols, dst_h = dst->rows;
#if CV_SIMD
  using cv::v_uint16;
  using cv::v_uint8;
  constexpr int kLanes = v_uint8::nlanes;
  constexpr int kGroups = kLanes / 5;
  constexpr int kOutputs = 5 * kGroups;
  // Lane i belongs to group i / 5 and phase i % 5; lanes past kOutputs are don't-care.
  alignas(64) uint8_t masks[kGroups][kLanes];
  alignas(64) uint16_t right_w[kLanes], left_w[kLanes];
  for (int i = 0; i < kLanes; ++i) {
    for (int g = 0; g < kGroups; ++g) masks[g][i] = std::min(i / 5, kGroups - 1) == g ? 0xff : 0;
    right_w[i] = static_cast<uint16_t>(kSixFifthsWeight[i % 5]);
    left_w[i] = static_cast<uint16_t>(128 - right_w[i]);
  }
  v_uint8 m[kGroups];
  for (int g = 0; g < kGroups; ++g) m[g] = cv::vx_load_aligned(masks[g]);
  constexpr int kHalf = v_uint16::nlanes;
  const v_uint16 wl0 = cv::vx_load_aligned(left_w), wl1 = cv::vx_load_aligned(left_w + kHalf);
  const v_uint16 wr0 = cv::vx_load_aligned(right_w), wr1 = cv::vx_load_aligned(right_w + kHalf);
  const v_uint16 half = cv::vx_setall_u16(64);
#endif
  for (int y = 0; y < dst_h; ++y) {
    // Source row y0 = floor(1.2·y + 0.1) and fraction index (12·y + 1) mod 10 = 1, 3, 5, 7, 9.
    const int tenths = 12 * y + 1;
    const int y0 = std::min(tenths / 10, src_h - 1);
    const int y1 = std::min(y0 + 1, src_h - 1);
    const int wy = kSixFifthsWeight[(tenths % 10) / 2];
    const uint8_t* r0 = src.ptr<uint8_t>(y0);
    const uint8_t* r1 = src.ptr<uint8_t>(y1);
    int x = 0;
#if CV_SIMD
    const v_uint16 w1 = cv::vx_setall_u16(static_cast<uint16_t>(wy));
    const v_uint16 w0 = cv::vx_setall_u16(static_cast<uint16_t>(128 - wy));
    for (; x + kLanes <= src_w; x += kLanes) {
      v_uint16 a0, a1, b0, b1;
      cv::v_expand(cv::vx_load(r0 + x), a0, a1);
      cv::v_expand(cv::vx_load(r1 + x), b0, b1);
      const v_uint16 lo = (cv::v_mul_wrap(a0, w0) + cv::v_mul_wrap(b0, w1) + half) >> 7;
      const v_uint16 hi = (cv::v_mul_wrap(a1, w0) + cv::v_mul_wrap(b1, w1) + half) >> 7;
      cv::v_store(row + x, cv::v_pack(lo, hi));
    }
#endif
    for (; x < src_w; ++x) {
      row[x] = static_cast<uint8_t>((r0[x] * (128 - wy) + r1[x] * wy + 64) >> 7);
    }
    // The clamp: one more copy of the last pixel, so the last output's right tap exists.
    row[src_w] = row[src_w - 1];

    uint8_t* out = dst->ptr<uint8_t>(y);
    int ox = 0;
#if CV_SIMD
    // kOutputs outputs from 1.2·ox on; the right tap of the last is source 1.2·ox + 6·G − 1,
    // which must be at most src_w (the clamp copy); later lanes are overwritten next.
    for (; ox + kOutputs <= dst_w && (ox / 5) * 6 + 6 * kGroups - 1 <= src_w; ox += kOutputs) {
      const uint8_t* p = row + (ox / 5) * 6;
      v_uint8 left = cv::vx_load(p) & m[0];
      v_uint8 right = cv::vx_load(p + 1) & m[0];
      for (int g = 1; g < kGroups; ++g) {
        left = left | (cv::vx_load(p + g) & m[g]);
        right = right | (cv::vx_load(p + g + 1) & m[g]);
      }
      v_uint16 l0, l1, r0v, r1v;
      cv::v_expand(left, l0, l1);
      cv::v_expand(right, r0v, r1v);
      const v_uint16 lo = (cv::v_mul_wrap(l0, wl0) + cv::v_mul_wrap(r0v, wr0) + half) >> 7;
      const v_uint16 hi = (cv::v_mul_wrap(l1, wl1) + cv::v_mul_wrap(r1v, wr1) + half) >> 7;
      cv::v_store(out + ox, cv::v_pack(lo, hi));
    }
#endif
    for (; ox < dst_w; ++ox) {
      const int tx = 12 * ox + 1;
      const int x0 = std::min(tx / 10, src_w - 1);
      const int wx = kSixFifthsWeight[(tx % 10) / 2];
      out[ox] = static_cast<uint8_t>((row[x0] * (128 - wx) + row[x0 + 1] * wx + 64) >> 7);
    }
  }
}
