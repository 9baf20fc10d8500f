// Pure helpers of the V4L2 backend: pixel format choice, fourcc names, control value mapping.
#pragma once

#include "drivers/camera/pairing/free_running_assembler.h"
#include "slam/base/image.h"

#include <cstdint>
#include <span>
#include <string>

namespace fathom {

// What to ask the driver for and how its buffers become the delivered images.
struct V4l2FormatChoice {
  uint32_t fourcc = 0;
  SourceLayout layout = SourceLayout::kCopy;
  PixelFormat delivered = PixelFormat::kMono8;
};

// The V4L2 fourcc with the same layout as `format` (GREY, RGGB, GRBG, GBRG, BGGR, RGB3, BGR3).
uint32_t V4l2FourccOf(PixelFormat format);
// Picks a format the device offers for `wanted`: the same layout if offered; else YUYV
// converted (to Bgr8 for colour requests, to Mono8 for Mono8). False if neither is offered.
bool ChooseV4l2Format(PixelFormat wanted, std::span<const uint32_t> offered,
                      V4l2FormatChoice* choice);
// "YUYV", "RGGB", ... (non-printable bytes as '?').
std::string FourccName(uint32_t fourcc);

// A V4L2 integer control's range, from VIDIOC_QUERYCTRL.
struct V4l2ControlRange {
  int32_t minimum = 0;
  int32_t maximum = 0;
  int32_t step = 1;
};
// The value for V4L2_CID_EXPOSURE_ABSOLUTE (units of 100 µs), clamped and stepped.
int32_t ExposureAbsoluteValue(double exposure_us, const V4l2ControlRange& range);
// The value for V4L2_CID_EXPOSURE when the driver documents it in lines (sensor drivers): one
// line lasts `line_time_us`.
int32_t ExposureLinesValue(double exposure_us, double line_time_us, const V4l2ControlRange& range);
// The value for a gain control whose units the driver does not define (UVC GAIN, sensor
// ANALOGUE_GAIN codes): gain_db in [0, max_db] maps linearly in amplitude onto [min, max], so
// 0 dB is the minimum and max_db the maximum. An approximation; see docs/hardware.md.
int32_t GainValue(double gain_db, double max_db, const V4l2ControlRange& range);
// The gain in dB a control value stands for under the same mapping.
double GainDbOfValue(int32_t value, double max_db, const V4l2ControlRange& range);

}  // namespace fathom
