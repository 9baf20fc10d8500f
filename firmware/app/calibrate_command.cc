// `fathom calibrate`: stereo calibration from chessboard image pairs, written as a rig YAML.
#include "firmware/app/commands.h"
#include "slam/camera/calibration.h"
#include "slam/camera/rig_io.h"

#include <CLI/CLI.hpp>
#include <glob.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

namespace fathom {
namespace {

// The files a shell pattern names, sorted (pairs are formed by position in this order).
std::vector<std::string> Expand(const std::string& pattern) {
  std::vector<std::string> paths;
  glob_t result{};
  if (glob(pattern.c_str(), 0, nullptr, &result) == 0) {
    for (size_t i = 0; i < result.gl_pathc; ++i) paths.emplace_back(result.gl_pathv[i]);
  }
  globfree(&result);
  std::sort(paths.begin(), paths.end());
  return paths;
}

bool ParseBoard(const std::string& text, int* columns, int* rows) {
  const size_t x = text.find_first_of("xX");
  if (x == std::string::npos) return false;
  try {
    size_t used = 0;
    *columns = std::stoi(text.substr(0, x), &used);
    if (used != x) return false;
    *rows = std::stoi(text.substr(x + 1), &used);
    if (used != text.size() - x - 1) return false;
  } catch (const std::exception&) {
    return false;
  }
  return *columns >= 2 && *rows >= 2;
}

struct CalibrateArgs {
  std::string left, right, board = "9x6", model = "pinhole-radtan", out, report;
  double square_m = 0.025;
  double pixel_pitch_um = 0.0;
};

int RunCalibrate(const CalibrateArgs& args) {
  CalibrationOptions options;
  options.square_m = args.square_m;
  options.pixel_pitch_um = args.pixel_pitch_um;
  if (!ParseBoard(args.board, &options.board_columns, &options.board_rows)) {
    std::cerr << "error: --board " << args.board
              << ": expected inner corners as COLUMNSxROWS, e.g. 9x6\n";
    return 2;
  }
  if (!ParseCameraModel(args.model, &options.model)) {
    std::cerr << "error: --model " << args.model << ": expected pinhole-radtan or fisheye-kb4\n";
    return 2;
  }
  const std::vector<std::string> left = Expand(args.left);
  const std::vector<std::string> right = Expand(args.right);
  if (left.empty()) {
    std::cerr << "error: --left '" << args.left << "' matches no file\n";
    return 1;
  }
  if (right.empty()) {
    std::cerr << "error: --right '" << args.right << "' matches no file\n";
    return 1;
  }
  CalibrationReport report;
  std::string error;
  if (!CalibrateStereo(left, right, options, &report, &error)) {
    std::cerr << "error: " << error << "\n";
    return 1;
  }
  const std::string text = report.ToString();
  std::cout << text;
  if (!WriteRigYaml(report.rig, args.out, &error)) {
    std::cerr << "error: " << error << "\n";
    return 1;
  }
  const std::string report_path = args.report.empty() ? args.out + ".report.txt" : args.report;
  std::ofstream report_file(report_path);
  report_file << text;
  if (!report_file) {
    std::cerr << "error: " << report_path << ": cannot write the report\n";
    return 1;
  }
  std::cout << "wrote " << args.out << " and " << report_path << "\n";
  return 0;
}

}  // namespace

void RegisterCalibrateCommands(CLI::App& app) {
  auto args = std::make_shared<CalibrateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate", "Calibrate a stereo rig from chessboard image pairs and write its rig YAML");
  cmd->add_option("--left", args->left, "Left images, a quoted shell pattern ('DIR/left*.jpg')")
      ->required();
  cmd->add_option("--right", args->right, "Right images, paired with the left ones in sorted order")
      ->required();
  cmd->add_option("--board", args->board, "Inner corners COLUMNSxROWS")->capture_default_str();
  cmd->add_option("--square", args->square_m, "Square size in metres")->capture_default_str();
  cmd->add_option("--model", args->model, "pinhole-radtan or fisheye-kb4")->capture_default_str();
  cmd->add_option("--pixel-pitch-um", args->pixel_pitch_um, "Sensor pixel pitch to record");
  cmd->add_option("--out", args->out, "The rig YAML to write")->required();
  cmd->add_option("--report", args->report, "The report file (default: OUT.report.txt)");
  cmd->callback([args] {
    const int code = RunCalibrate(*args);
    if (code != 0) throw CLI::RuntimeError(code);
  });
}

}  // namespace fathom
