// The libcamera backend's extras beyond NewLibcameraStereoSource (stereo_source.h): listing
// the cameras libcamera sees, for `fathom capture` and the device test.
#pragma once

#include <string>
#include <vector>

namespace fathom {

// The ids of the cameras libcamera finds, in its order (e.g. on a Pi 5 with two IMX296:
// "/base/axi/pcie@120000/rp1/i2c@88000/imx296@1a" and ".../i2c@80000/imx296@1a"). Empty with
// *error set when the camera manager cannot start.
std::vector<std::string> LibcameraCameraIds(std::string* error);
// The libcamera library version this build runs with ("v0.0.3", "v0.5.0+rpt...").
std::string LibcameraVersion();

}  // namespace fathom
