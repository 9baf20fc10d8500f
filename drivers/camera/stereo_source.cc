// Shared pieces of the StereoSource interface: error names and the grey/colour conversions.
#include "drivers/camera/stereo_source.h"

#include <opencv2/imgproc.hpp>

namespace fathom {
namespace {

// OpenCV names Bayer patterns by the 2×2 block starting at the second row and column, SFNC by
// the first: SFNC BayerRG8 (R G / G B) is OpenCV's BayerBG.
int BayerCode(PixelFormat format, bool to_grey) {
  switch (format) {
    case PixelFormat::kBayerRG8:
      return to_grey ? cv::COLOR_BayerBG2GRAY : cv::COLOR_BayerBG2BGR;
    case PixelFormat::kBayerGR8:
      return to_grey ? cv::COLOR_BayerGB2GRAY : cv::COLOR_BayerGB2BGR;
    case PixelFormat::kBayerGB8:
      return to_grey ? cv::COLOR_BayerGR2GRAY : cv::COLOR_BayerGR2BGR;
    case PixelFormat::kBayerBG8:
      return to_grey ? cv::COLOR_BayerRG2GRAY : cv::COLOR_BayerRG2BGR;
    default:
      return -1;
  }
}

}  // namespace

std::string_view CaptureErrorName(CaptureErrorCode code) {
  switch (code) {
    case CaptureErrorCode::kOk:
      return "ok";
    case CaptureErrorCode::kTimeout:
      return "timeout";
    case CaptureErrorCode::kIncomplete:
      return "incomplete";
    case CaptureErrorCode::kDisconnected:
      return "disconnected";
    case CaptureErrorCode::kEndOfStream:
      return "end of stream";
    case CaptureErrorCode::kError:
      return "error";
  }
  return "unknown";
}

void ToGrey(const Image& image, cv::Mat* grey) {
  const cv::Mat src = image.Mat();
  switch (image.format()) {
    case PixelFormat::kMono8:
      *grey = src;  // shares the pixels (and the caller must keep `image` alive)
      return;
    case PixelFormat::kRgb8:
      cv::cvtColor(src, *grey, cv::COLOR_RGB2GRAY);
      return;
    case PixelFormat::kBgr8:
      cv::cvtColor(src, *grey, cv::COLOR_BGR2GRAY);
      return;
    default:
      cv::cvtColor(src, *grey, BayerCode(image.format(), /*to_grey=*/true));
      return;
  }
}

void ToBgr(const Image& image, cv::Mat* bgr) {
  const cv::Mat src = image.Mat();
  switch (image.format()) {
    case PixelFormat::kMono8:
      cv::cvtColor(src, *bgr, cv::COLOR_GRAY2BGR);
      return;
    case PixelFormat::kRgb8:
      cv::cvtColor(src, *bgr, cv::COLOR_RGB2BGR);
      return;
    case PixelFormat::kBgr8:
      src.copyTo(*bgr);
      return;
    default:
      cv::cvtColor(src, *bgr, BayerCode(image.format(), /*to_grey=*/false));
      return;
  }
}

}  // namespace fathom
