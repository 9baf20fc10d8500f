// Fuzz harness: the calibration importers (slam/camera/rig_io.h). The first byte picks one:
// 0 fathom rig YAML, 1 EuRoC sensor.yaml pair (two parts), 2 OpenCV stereo YAML, 3 Kalibr
// camchain.yaml; the rest is the file (parts separated as fuzz_support.h says).
#include "slam/camera/rig_io.h"
#include "tests/fuzz/fuzz_support.h"

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const int which = data[0] % 4;
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  const auto& dir = fathom::fuzz::ScratchDir();
  fathom::RigCalibration rig;
  std::string error;
  bool ok = false;
  switch (which) {
    case 0:
      ok = fathom::ParseRigYaml(text, "rig.yaml", &rig, &error);
      break;
    case 1: {
      const auto parts = fathom::fuzz::SplitParts(text, 2);
      fathom::fuzz::WriteWhole(dir / "cam0.yaml", parts[0]);
      fathom::fuzz::WriteWhole(dir / "cam1.yaml", parts.size() > 1 ? parts[1] : parts[0]);
      ok = fathom::ImportEurocRig((dir / "cam0.yaml").string(), (dir / "cam1.yaml").string(), &rig,
                                  &error);
      break;
    }
    case 2: {
      fathom::fuzz::WriteWhole(dir / "stereo.yml", text);
      fathom::OpenCvImportOptions options;
      options.width = 640;
      options.height = 480;
      ok = fathom::ImportOpenCvStereo({(dir / "stereo.yml").string()}, options, &rig, &error);
      break;
    }
    default: {
      fathom::fuzz::WriteWhole(dir / "camchain.yaml", text);
      std::optional<fathom::Rigid3d> cam0_from_imu;
      ok = fathom::ImportKalibrCamchain((dir / "camchain.yaml").string(), &rig, &error,
                                        &cam0_from_imu);
      break;
    }
  }
  if (!ok && error.empty()) __builtin_trap();  // a refusal always says why
  return 0;
}
