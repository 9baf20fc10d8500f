// FAST-9 corner detection with non-maximum suppression and the pyramid's 6/5 resampler
// (internal to slam/feature): kernels compiled per instruction set, and dispatchers that pick
// the widest the CPU has.
#pragma once

#include <cstdint>

namespace cv {
class Mat;  // declared only: the wide builds must define their CV_* macros before OpenCV's headers
}  // namespace cv

namespace fathom::fast {

struct Corner {
  int16_t x, y;
  uint16_t score;  // the largest threshold at which it is still a corner (≥ 1)
  // Score(x − 1, y), Score(x + 1, y), Score(x, y − 1), Score(x, y + 1) where Detect computed
  // them; 0 where it did not (outside the roi, or rejected by a pretest: no corner there), so
  // 0 means "call Score".
  uint8_t left = 0, right = 0, up = 0, down = 0;
};

// An 8-bit single-channel image: `height` rows of `width` pixels, `stride` bytes apart.
struct Image {
  const uint8_t* data = nullptr;
  int stride = 0;
  int width = 0;
  int height = 0;
};

// The pixels searched: at least 3 pixels inside an image at least 40 pixels wide (a vector
// may start left of the roi, never left of x = 3).
struct Roi {
  int x = 0, y = 0, width = 0, height = 0;
};

// Bytes between the score rows of Detect's scratch, and the scratch's size, for an image
// `width` pixels wide (room for a 32-byte vector load past the row's end).
constexpr int ScratchRowStride(int width) { return (width + 64 + 63) & ~63; }
constexpr int ScratchBytes(int width) { return 4 * ScratchRowStride(width); }

// FAST-9 at `threshold` (1..254) on `roi` with 3×3 non-maximum suppression inside the roi
// (strict against neighbours before it in raster order, non-strict after): writes up to
// `capacity` corners in raster order and returns how many. `scratch`: ScratchBytes(width)
// bytes, any contents. Deterministic, and the same on every instruction set.
int Detect(const Image& image, const Roi& roi, int threshold, uint8_t* scratch, Corner* corners,
           int capacity);

// The score Detect gives a corner, for any pixel at least 3 pixels inside the image: the
// largest t for which max(min(arc) − centre, centre − max(arc)) over the 16 arcs of 9 exceeds
// t − 1, i.e. that value (0 when no arc is brighter or darker than the centre). Scalar.
int Score(const Image& image, int x, int y);

// The pyramid's bilinear 6/5 downscaling (ImagePyramid at scale 1.2; six_fifths_kernel.inc):
// `dst` already of the output size (rows may be written 4 bytes past their end), `row` room
// for src.cols + 64 bytes. The widest build the CPU runs; every build gives the same bytes.
void DownscaleSixFifths(const cv::Mat& src, uint8_t* row, cv::Mat* dst);

// The BRIEF patch orb.cc smooths: kBriefPatchSide² pixels, rows kBriefPatchStride bytes apart.
constexpr int kBriefPatchSide = 27;
constexpr int kBriefPatchStride = 32;

// The BRIEF patch's 7-tap binomial smoothing (smooth_kernel.inc): the patch centred on `center`
// (rows `stride` apart; 3 pixels more around it inside the image, and the bytes up to 38
// right of its left edge inside the buffer) into `out` (kBriefPatchSide rows of
// kBriefPatchStride; columns past kBriefPatchSide are don't-care). The AVX2 build where the
// CPU has it (one vector a row); every build gives the same bytes.
void SmoothPatchBinomial7(const uint8_t* center, int stride, uint8_t* out);

// The kernels behind Detect, DownscaleSixFifths and SmoothPatchBinomial7, public for tests
// that compare them.
namespace baseline {
int Detect(const Image& image, const Roi& roi, int threshold, uint8_t* scratch, Corner* corners,
           int capacity);
void DownscaleSixFifths(const cv::Mat& src, uint8_t* row, cv::Mat* dst);
void SmoothPatchBinomial7(const uint8_t* center, int stride, uint8_t* out);
}  // namespace baseline
namespace avx2 {
// True when this build has the AVX2 kernel and the CPU runs it.
bool Available();
int Detect(const Image& image, const Roi& roi, int threshold, uint8_t* scratch, Corner* corners,
           int capacity);
void DownscaleSixFifths(const cv::Mat& src, uint8_t* row, cv::Mat* dst);
void SmoothPatchBinomial7(const uint8_t* center, int stride, uint8_t* out);
}  // namespace avx2
namespace avx512 {
// True when this build has the AVX-512 kernel (F, BW, DQ, VL, CD) and the CPU runs it.
bool Available();
int Detect(const Image& image, const Roi& roi, int threshold, uint8_t* scratch, Corner* corners,
           int capacity);
void DownscaleSixFifths(const cv::Mat& src, uint8_t* row, cv::Mat* dst);
}  // namespace avx512

}  // namespace fathom::fast
