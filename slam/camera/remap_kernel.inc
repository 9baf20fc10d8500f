// The grey remap's vector loop over one interior run (StereoRectifier::RemapGrey), written
// once in OpenCV's width-agnostic universal intrinsics (cv::v_uint16, vx_*) and compiled per
// instruction set: rectification.cc includes it for the baseline (SSE2, NEON: 8 pixels a
// step), rectification_avx2.cc for AVX2 (16). Not a header: include it inside a namespace
// that differs per instruction set, after <opencv2/core/hal/intrin.hpp>. Every build gives
// the same bytes (exact integer arithmetic).
//
// Pixels [u, end) of a rectified row whose four taps are inside the raw image: `m` and `f` the
// row's xy and fraction tables (fy·32 + fx), `pairs` the interleaved raw copy (pairs[y][2x] =
// raw(x, y), pairs[y][2x + 1] = raw(x, y + 1), rows `pair_stride` = 2·raw width ≤ 32767
// apart), `d` the row's output. Whole vectors only: returns the first pixel not written.
#if CV_SIMD256
inline cv::v_uint64 TapWords(const uint64_t* w) { return cv::v_uint64(w[0], w[1], w[2], w[3]); }
#else
inline cv::v_uint64 TapWords(const uint64_t* w) { return cv::v_uint64(w[0], w[1]); }
#endif

int RemapInteriorRun(const uint8_t* pairs, int pair_stride, const int16_t* m, const uint16_t* f,
                     int u, int end, uint8_t* d) {
  using cv::v_reinterpret_as_s16;
  using cv::v_reinterpret_as_u32;
  constexpr int kPixels = cv::v_uint16::nlanes;
  const cv::v_int16 offset_weights =
      cv::v_reinterpret_as_s16(cv::vx_setall_u32(2u | (static_cast<uint32_t>(pair_stride) << 16)));
  const cv::v_uint16 mask5 = cv::vx_setall_u16(31), k32 = cv::vx_setall_u16(32);
  const cv::v_int32 round = cv::vx_setall_s32(512);
  for (; u + kPixels <= end; u += kPixels) {
    // The offsets 2x + y·pair_stride of the pixels' taps: a 16-bit multiply-add of (x, y).
    alignas(64) int32_t offsets[kPixels];
    cv::v_store_aligned(offsets, cv::v_dotprod(cv::vx_load(m + 2 * u), offset_weights));
    cv::v_store_aligned(offsets + kPixels / 2,
                        cv::v_dotprod(cv::vx_load(m + 2 * u + kPixels), offset_weights));
    // Taps (top-left, bottom-left, top-right, bottom-right) of two pixels per word, assembled
    // in general registers (through memory they would stall on store forwarding).
    uint64_t words[kPixels / 2];
    for (int k = 0; k < kPixels / 2; ++k) {
      uint32_t a, b;
      std::memcpy(&a, pairs + offsets[2 * k], 4);
      std::memcpy(&b, pairs + offsets[2 * k + 1], 4);
      words[k] = a | (static_cast<uint64_t>(b) << 32);
    }
    const cv::v_uint8 taps_lo = cv::v_reinterpret_as_u8(TapWords(words));  // first half
    const cv::v_uint8 taps_hi = cv::v_reinterpret_as_u8(TapWords(words + kPixels / 4));
    const cv::v_uint16 idx = cv::vx_load(f + u);
    const cv::v_uint16 fx = idx & mask5, fy = idx >> 5;
    cv::v_uint16 wx0, wx1, wy0, wy1;  // (32 − f, f) pairs for each half's pixels
    cv::v_zip(k32 - fx, fx, wx0, wx1);
    cv::v_zip(k32 - fy, fy, wy0, wy1);
    // Each pixel's vertical pair twice: for its left and its right column.
    cv::v_uint32 wy00, wy01, wy10, wy11;
    cv::v_zip(v_reinterpret_as_u32(wy0), v_reinterpret_as_u32(wy0), wy00, wy01);
    cv::v_zip(v_reinterpret_as_u32(wy1), v_reinterpret_as_u32(wy1), wy10, wy11);
    auto blend = [&](const cv::v_uint8& taps, const cv::v_uint32& wy_a, const cv::v_uint32& wy_b,
                     const cv::v_uint16& wx) {
      cv::v_uint16 t0, t1;  // (top, bottom) pairs of the left and right columns
      cv::v_expand(taps, t0, t1);
      const cv::v_int16 columns =
          cv::v_pack(cv::v_dotprod(v_reinterpret_as_s16(t0), v_reinterpret_as_s16(wy_a)),
                     cv::v_dotprod(v_reinterpret_as_s16(t1), v_reinterpret_as_s16(wy_b)));
      return (cv::v_dotprod(columns, v_reinterpret_as_s16(wx)) + round) >> 10;
    };
    const cv::v_int32 s0 = blend(taps_lo, wy00, wy01, wx0);
    const cv::v_int32 s1 = blend(taps_hi, wy10, wy11, wx1);
    cv::v_pack_u_store(d + u, cv::v_pack(s0, s1));
  }
  return u;
}
