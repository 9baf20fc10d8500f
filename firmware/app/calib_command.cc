// `fathom calib import|show|check`: convert, print and sanity-check rig calibration files.
#include "firmware/app/commands.h"
#include "slam/camera/rig_io.h"

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

namespace fathom {
namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

std::string Fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  return buffer;
}

std::string CameraLine(const CameraModel& c) {
  std::ostringstream out;
  out << CameraModelName(c.type) << " " << c.width << "x" << c.height << ", fx " << Fixed(c.fx, 3)
      << " fy " << Fixed(c.fy, 3) << ", cx " << Fixed(c.cx, 3) << " cy " << Fixed(c.cy, 3)
      << ", distortion [";
  const int n = c.type == CameraModelType::kPinholeRadtan ? 5 : 4;
  for (int i = 0; i < n; ++i) out << (i ? " " : "") << c.distortion[i];
  out << "], pixel pitch ";
  if (c.pixel_pitch_um > 0.0) {
    out << c.pixel_pitch_um << " um";
  } else {
    out << "unknown";
  }
  return out.str();
}

[[noreturn]] void Exit(int code) { throw CLI::RuntimeError(code); }

RigCalibration ReadOrExit(const std::string& path) {
  RigCalibration rig;
  std::string error;
  if (!ReadRigYaml(path, &rig, &error)) {
    std::cerr << "error: " << error << "\n";
    Exit(1);
  }
  return rig;
}

// Warnings about values a real rig would not have.
std::vector<std::string> CheckRig(const RigCalibration& rig) {
  std::vector<std::string> warnings;
  const double baseline = rig.BaselineM();
  if (baseline < 1e-3) {
    warnings.push_back("baseline is " + Fixed(baseline * 1000.0, 3) +
                       " mm: the cameras are at the same place, expected a stereo baseline");
  } else if (baseline > 2.0) {
    warnings.push_back("baseline is " + Fixed(baseline, 3) +
                       " m, more than 2 m: is the translation in metres (OpenCV's stereo_calib "
                       "uses the board's square size as the unit)?");
  }
  const Eigen::Vector3d t = rig.cam1_from_cam0.translation();
  if (baseline >= 1e-3 && t.x() > 0.0 && std::abs(t.x()) > 0.5 * baseline) {
    warnings.push_back(
        "cam1 is to the left of cam0 (cam1_from_cam0 translation x > 0): are the cameras "
        "swapped? cam0 is the left camera");
  }
  const double convergence = rig.ConvergenceRad() * kRadToDeg;
  if (convergence > 45.0) {
    warnings.push_back("convergence angle is " + Fixed(convergence, 1) +
                       " deg, more than 45 deg: the two views hardly overlap");
  }
  const double rotation_error =
      (rig.cam1_from_cam0.RotationMatrix().transpose() * rig.cam1_from_cam0.RotationMatrix() -
       Eigen::Matrix3d::Identity())
          .cwiseAbs()
          .maxCoeff();
  if (rotation_error > 1e-9) {
    warnings.push_back(
        "rotation is not orthonormal (max |R^T R - I| = " + std::to_string(rotation_error) + ")");
  }
  const CameraModel& a = rig.cameras[0];
  const CameraModel& b = rig.cameras[1];
  if (a.width != b.width || a.height != b.height) {
    warnings.push_back("the cameras have different image sizes (" + std::to_string(a.width) + "x" +
                       std::to_string(a.height) + " and " + std::to_string(b.width) + "x" +
                       std::to_string(b.height) + ")");
  }
  if (a.type != b.type) warnings.push_back("the cameras use different lens models");
  const double fa = 0.5 * (a.fx + a.fy), fb = 0.5 * (b.fx + b.fy);
  if (std::abs(fa - fb) > 0.2 * std::min(fa, fb)) {
    warnings.push_back("focal lengths differ by " +
                       Fixed(100.0 * std::abs(fa - fb) / std::min(fa, fb), 0) +
                       "% between the cameras (" + Fixed(fa, 1) + " and " + Fixed(fb, 1) +
                       " px), more than 20%: different lenses or a wrong import?");
  }
  for (int i = 0; i < 2; ++i) {
    const CameraModel& c = rig.cameras[i];
    const std::string name = "cam" + std::to_string(i);
    if (std::abs(c.fx - c.fy) > 0.05 * std::min(c.fx, c.fy)) {
      warnings.push_back(name + ": fx " + Fixed(c.fx, 1) + " and fy " + Fixed(c.fy, 1) +
                         " differ by more than 5% (square pixels expected)");
    }
    const double dx = c.cx - 0.5 * (c.width - 1), dy = c.cy - 0.5 * (c.height - 1);
    if (std::abs(dx) > 0.15 * c.width || std::abs(dy) > 0.15 * c.height) {
      warnings.push_back(name + ": principal point (" + Fixed(c.cx, 1) + ", " + Fixed(c.cy, 1) +
                         ") is far from the image centre (" + Fixed(0.5 * (c.width - 1), 1) + ", " +
                         Fixed(0.5 * (c.height - 1), 1) +
                         "), more than 15% of the image size: wrong image size or a bad "
                         "calibration?");
    }
    const double hfov = c.HorizontalFovRad() * kRadToDeg;
    if (c.type == CameraModelType::kPinholeRadtan && (hfov < 5.0 || hfov > 150.0)) {
      warnings.push_back(name + ": horizontal field of view " + Fixed(hfov, 1) +
                         " deg is implausible for a pinhole lens (expected 5 to 150 deg)");
    }
    if (c.pixel_pitch_um > 0.0 && (c.pixel_pitch_um < 0.5 || c.pixel_pitch_um > 30.0)) {
      warnings.push_back(name + ": pixel pitch " + Fixed(c.pixel_pitch_um, 2) +
                         " um is implausible (expected 0.5 to 30 um)");
    }
  }
  return warnings;
}

std::string DescribeRig(const RigCalibration& rig) {
  std::ostringstream out;
  for (int i = 0; i < 2; ++i) {
    const CameraModel& c = rig.cameras[i];
    out << "cam" << i << (i == 0 ? " (left):  " : " (right): ") << CameraLine(c) << "\n";
  }
  for (int i = 0; i < 2; ++i) {
    const CameraModel& c = rig.cameras[i];
    out << "cam" << i << " field of view: " << Fixed(c.HorizontalFovRad() * kRadToDeg, 1) << " x "
        << Fixed(c.VerticalFovRad() * kRadToDeg, 1) << " deg, focal length "
        << Fixed(0.5 * (c.fx + c.fy), 1) << " px";
    if (c.pixel_pitch_um > 0.0) {
      out << " = " << Fixed(0.5 * (c.fx + c.fy) * c.pixel_pitch_um * 1e-3, 2) << " mm";
    }
    out << "\n";
  }
  const Eigen::Vector3d t = rig.cam1_from_cam0.translation();
  out << "baseline " << Fixed(rig.BaselineM(), 4) << " m (cam1_from_cam0 t = [" << Fixed(t.x(), 4)
      << ", " << Fixed(t.y(), 4) << ", " << Fixed(t.z(), 4) << "] m)\n"
      << "convergence angle " << Fixed(rig.ConvergenceRad() * kRadToDeg, 2)
      << " deg, relative rotation " << Fixed(rig.cam1_from_cam0.AngleRad() * kRadToDeg, 2)
      << " deg\n";
  return out.str();
}

}  // namespace

void RegisterCalibCommands(CLI::App& app) {
  CLI::App* calib = app.add_subcommand("calib", "Import, show and check rig calibration files");
  calib->require_subcommand(1);

  // import
  struct ImportArgs {
    std::string from;
    std::vector<std::string> inputs;
    std::string out;
    std::string size;
    double pixel_pitch_um = 0.0;
    bool fisheye = false;
  };
  auto args = std::make_shared<ImportArgs>();
  CLI::App* import = calib->add_subcommand(
      "import",
      "Convert a calibration to fathom's rig YAML. euroc: cam0/sensor.yaml cam1/sensor.yaml; "
      "opencv: intrinsics.yml extrinsics.yml (or one merged file); kalibr: camchain.yaml");
  import->add_option("--from", args->from, "Input format")
      ->required()
      ->check(CLI::IsMember({"euroc", "opencv", "kalibr"}));
  import->add_option("inputs", args->inputs, "Input file(s)")->required();
  import->add_option("--out", args->out, "The rig YAML to write")->required();
  import->add_option("--size", args->size,
                     "Image size WIDTHxHEIGHT (opencv: not recorded by stereo_calib)");
  import
      ->add_option("--pixel-pitch-um", args->pixel_pitch_um,
                   "Physical pixel size in micrometres (none of the inputs record it)")
      ->check(CLI::Range(0.0, 100.0));
  import->add_flag("--fisheye", args->fisheye, "opencv: D1/D2 are cv::fisheye coefficients");
  import->callback([args] {
    RigCalibration rig;
  std::string error;
  bool ok = false;
  const auto& in = args->inputs;
  if (args->from == "euroc") {
    if (in.size() != 2) {
      std::cerr << "error: --from euroc expects two files, cam0/sensor.yaml and "
                   "cam1/sensor.yaml, got "
                << in.size() << ".\n";
      Exit(1);
    }
    ok = ImportEurocRig(in[0], in[1], &rig, &error);
  } else if (args->from == "opencv") {
    OpenCvImportOptions options;
    options.fisheye = args->fisheye;
    options.pixel_pitch_um = args->pixel_pitch_um;
    if (!args->size.empty()) {
      char x = 0;
      std::istringstream size(args->size);
      if (!(size >> options.width >> x >> options.height) || x != 'x' || options.width <= 0 ||
          options.height <= 0) {
        std::cerr << "error: --size: expected WIDTHxHEIGHT such as 1280x1024, got \"" << args->size
                  << "\".\n";
        Exit(1);
      }
    }
    ok = ImportOpenCvStereo(in, options, &rig, &error);
  } else {
    if (in.size() != 1) {
      std::cerr << "error: --from kalibr expects one camchain.yaml, got " << in.size()
                << " files.\n";
      Exit(1);
    }
    ok = ImportKalibrCamchain(in[0], &rig, &error);
  }
  if (!ok) {
    std::cerr << "error: " << error << "\n";
    Exit(1);
  }
  if (args->pixel_pitch_um > 0.0) {
    for (CameraModel& c : rig.cameras) c.pixel_pitch_um = args->pixel_pitch_um;
  }
  if (!WriteRigYaml(rig, args->out, &error)) {
    std::cerr << "error: " << error << "\n";
    Exit(1);
  }
  std::cout << "wrote " << args->out << "\n" << DescribeRig(rig);
  for (const std::string& w : CheckRig(rig)) std::cout << "warning: " << w << "\n";
});

// show
auto show_path = std::make_shared<std::string>();
CLI::App* show = calib->add_subcommand("show", "Print a rig calibration (fathom rig YAML)");
show->add_option("file", *show_path, "Rig YAML")->required();
show->callback([show_path] {
  const RigCalibration rig = ReadOrExit(*show_path);
  std::cout << *show_path << "\n" << DescribeRig(rig) << "cam1_from_cam0:\n";
  const Eigen::Matrix4d m = rig.cam1_from_cam0.Matrix();
  for (int r = 0; r < 4; ++r) {
    std::cout << "  ";
    for (int c = 0; c < 4; ++c) std::cout << (c ? " " : "") << Fixed(m(r, c), 9);
    std::cout << "\n";
  }
});

// check
auto check_path = std::make_shared<std::string>();
CLI::App* check = calib->add_subcommand(
    "check",
    "Print baseline, convergence, fields of view and focal lengths and warn on implausible "
    "values. Exit code 0: plausible, 1: unreadable, 2: warnings");
check->add_option("file", *check_path, "Rig YAML")->required();
check->callback([check_path] {
  const RigCalibration rig = ReadOrExit(*check_path);
  std::cout << DescribeRig(rig);
  const std::vector<std::string> warnings = CheckRig(rig);
  for (const std::string& w : warnings) std::cout << "warning: " << w << "\n";
  if (!warnings.empty()) {
    std::cout << warnings.size() << " warning(s)\n";
    Exit(2);
  }
  std::cout << "ok: the calibration looks plausible\n";
});
}  // namespace fathom

}  // namespace fathom
