// Pure helpers of the libcamera backend: camera selection, format choice, control conversion.
#pragma once

#include "drivers/camera/pairing/free_running_assembler.h"
#include "slam/base/image.h"

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace fathom {

// Which of `ids` (libcamera camera ids, in CameraManager order) `wanted` names: the exact id,
// else a decimal index ("0", "1"), else the only id containing `wanted` as a substring (e.g.
// "i2c@88000" on a Pi 5's CAM1 port, "imx296"). -1 when none or ambiguous; *why says which.
int FindCameraId(std::span<const std::string> ids, std::string_view wanted, std::string* why);

// A libcamera pixel format (by its name, "YUV420", "RGB888", "SRGGB8", "R8") and how its first
// plane becomes the delivered image.
struct LibcameraFormatChoice {
  std::string name;
  SourceLayout layout = SourceLayout::kCopy;
  PixelFormat delivered = PixelFormat::kMono8;
};
// Picks from the stream's `offered` format names. Mono8: R8 (mono sensors), else the Y plane
// of YUV420/NV12 (what the Raspberry Pi ISP gives for every sensor). Bgr8: RGB888 (libcamera's
// RGB888 is B,G,R in memory, as DRM's). Rgb8: BGR888. Bayer: the same 8-bit raw order.
bool ChooseLibcameraFormat(PixelFormat wanted, std::span<const std::string> offered,
                           LibcameraFormatChoice* choice);

// AnalogueGain is a linear factor ≥ 1; the StereoSource API speaks dB.
float AnalogueGainOfDb(double gain_db);
double DbOfAnalogueGain(double gain);
// FrameDurationLimits (µs, min = max) for a fixed rate; {0, 0} = unconstrained for rate ≤ 0.
std::array<int64_t, 2> FrameDurationLimitsUs(double rate_hz);

}  // namespace fathom
