// The BRIEF patch's 7-tap smoothing, written once over a vector type and compiled per
// instruction set like fast_kernel.inc: fast.cc includes it for the baseline (128-bit: SSE2,
// NEON, OpenCV's scalar emulation elsewhere), fast_avx2.cc for AVX2, where one 256-bit vector
// holds a whole patch row (kBriefPatchStride = 32 bytes), so each pass takes half the
// operations. Not a header: include it inside a namespace that differs per instruction set,
// after <opencv2/core/hal/intrin.hpp>. Every build gives the same bytes (exact byte averages).
//
// Six rounds of rounding pairwise averages along each axis: binomial weights
// 1 6 15 20 15 6 1 / 64 (σ 1.22 px; the OpenCV Gaussian it replaced, 2 7 14 18 14 7 2 / 64, has
// σ 1.37), on 8-bit lanes, half the operations of the 16-bit multiply-adds. Each round rounds
// up (a bias of about a quarter grey level per round, the same everywhere, so it cancels in
// the BRIEF comparisons).
#if CV_SIMD256
using SmoothVector = cv::v_uint8x32;
inline SmoothVector SmoothLoad(const uint8_t* p) { return cv::v256_load(p); }
inline void SmoothStore(uint8_t* p, const SmoothVector& v) { cv::v_store(p, v); }
inline SmoothVector RoundingAverage(const SmoothVector& a, const SmoothVector& b) {
  return SmoothVector(_mm256_avg_epu8(a.val, b.val));
}
#else
using SmoothVector = cv::v_uint8x16;
inline SmoothVector SmoothLoad(const uint8_t* p) { return cv::v_load(p); }
inline void SmoothStore(uint8_t* p, const SmoothVector& v) { cv::v_store(p, v); }
// Rounding average (a + b + 1) / 2 of unsigned bytes, one instruction where the instruction
// set has it (OpenCV 4.6's universal intrinsics do not), three logic ops and a shift otherwise.
inline SmoothVector RoundingAverage(const SmoothVector& a, const SmoothVector& b) {
#if CV_SSE2
  return SmoothVector(_mm_avg_epu8(a.val, b.val));
#elif CV_NEON
  return SmoothVector(vrhaddq_u8(a.val, b.val));
#else
  const SmoothVector half =
      cv::v_reinterpret_as_u8(cv::v_reinterpret_as_u16(a ^ b) >> 1) & cv::v_setall_u8(0x7f);
  return (a | b) - half;
#endif
}
#endif

void SmoothPatchBinomial7(const uint8_t* center, int stride, uint8_t* out) {
  constexpr int kRadius = 3;
  constexpr int kPatternRadius = (kBriefPatchSide - 1) / 2;
  constexpr int kRows = kBriefPatchSide + 2 * kRadius;
  constexpr int kParts = kBriefPatchStride / SmoothVector::nlanes;  // vectors a row
  static_assert(kParts * SmoothVector::nlanes == kBriefPatchStride, "whole vectors a row");
  SmoothVector rows[kRows][kParts];
  for (int y = 0; y < kRows; ++y) {
    const uint8_t* src =
        center + (y - kPatternRadius - kRadius) * stride - kPatternRadius - kRadius;
    for (int h = 0; h < kParts; ++h) {
      const uint8_t* p = src + SmoothVector::nlanes * h;
      const SmoothVector a0 = SmoothLoad(p), a1 = SmoothLoad(p + 1), a2 = SmoothLoad(p + 2),
                         a3 = SmoothLoad(p + 3), a4 = SmoothLoad(p + 4), a5 = SmoothLoad(p + 5),
                         a6 = SmoothLoad(p + 6);
      const SmoothVector b0 = RoundingAverage(a0, a1), b1 = RoundingAverage(a1, a2),
                         b2 = RoundingAverage(a2, a3), b3 = RoundingAverage(a3, a4),
                         b4 = RoundingAverage(a4, a5), b5 = RoundingAverage(a5, a6);
      const SmoothVector c0 = RoundingAverage(b0, b1), c1 = RoundingAverage(b1, b2),
                         c2 = RoundingAverage(b2, b3), c3 = RoundingAverage(b3, b4),
                         c4 = RoundingAverage(b4, b5);
      const SmoothVector d0 = RoundingAverage(c0, c1), d1 = RoundingAverage(c1, c2),
                         d2 = RoundingAverage(c2, c3), d3 = RoundingAverage(c3, c4);
      const SmoothVector e0 = RoundingAverage(d0, d1), e1 = RoundingAverage(d1, d2),
                         e2 = RoundingAverage(d2, d3);
      rows[y][h] = RoundingAverage(RoundingAverage(e0, e1), RoundingAverage(e1, e2));
    }
  }
  // Vertically, a sliding window of the six partial averages per column half.
  for (int h = 0; h < kParts; ++h) {
    SmoothVector r0 = rows[0][h], r1 = rows[1][h], r2 = rows[2][h], r3 = rows[3][h],
                 r4 = rows[4][h], r5 = rows[5][h];
    // b_k = avg(r_k, r_k+1), c_k = avg(b_k, b_k+1), ...: keep the last of each level.
    SmoothVector b0 = RoundingAverage(r0, r1), b1 = RoundingAverage(r1, r2),
                 b2 = RoundingAverage(r2, r3), b3 = RoundingAverage(r3, r4),
                 b4 = RoundingAverage(r4, r5);
    SmoothVector c0 = RoundingAverage(b0, b1), c1 = RoundingAverage(b1, b2),
                 c2 = RoundingAverage(b2, b3), c3 = RoundingAverage(b3, b4);
    SmoothVector d0 = RoundingAverage(c0, c1), d1 = RoundingAverage(c1, c2),
                 d2 = RoundingAverage(c2, c3);
    SmoothVector e0 = RoundingAverage(d0, d1), e1 = RoundingAverage(d1, d2);
    SmoothVector f0 = RoundingAverage(e0, e1);
    for (int y = 0; y < kBriefPatchSide; ++y) {
      // Row y + 6 enters: one new partial average per level.
      const SmoothVector r6 = rows[y + 6][h];
      const SmoothVector b5 = RoundingAverage(r5, r6);
      const SmoothVector c4 = RoundingAverage(b4, b5);
      const SmoothVector d3 = RoundingAverage(c3, c4);
      const SmoothVector e2 = RoundingAverage(d2, d3);
      const SmoothVector f1 = RoundingAverage(e1, e2);
      SmoothStore(out + y * kBriefPatchStride + SmoothVector::nlanes * h, RoundingAverage(f0, f1));
      r5 = r6;
      b4 = b5;
      c3 = c4;
      d2 = d3;
      e1 = e2;
      f0 = f1;
    }
  }
}
