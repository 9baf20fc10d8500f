// The `fathom` subcommand groups; each registers itself from its own <topic>_command.cc.
#pragma once

#include <CLI/CLI.hpp>

namespace fathom {

// Subcommands report failure by throwing CLI::RuntimeError(exit_code) after printing their own
// message to stderr; main's CLI11_PARSE turns that into the process's exit code.

void RegisterCalibCommands(CLI::App& app);      // calib import|show|check (calib_command.cc)
void RegisterRenderCommands(CLI::App& app);     // render SCENE --out DIR (render_command.cc)
void RegisterCalibrateCommands(CLI::App& app);  // calibrate ... (calibrate_command.cc)
void RegisterReplayCommands(CLI::App& app);     // replay DATASET --out DIR (replay_command.cc)
void RegisterExportCommands(CLI::App& app);     // export colmap|metashape (export_command.cc)
void RegisterSurveyCommands(CLI::App& app);     // survey check DIR (survey_command.cc)
void RegisterReportCommands(CLI::App& app);     // report SURVEY [--out FILE] (report_command.cc)
void RegisterQuicklookCommands(CLI::App& app);  // quicklook SURVEY (quicklook_command.cc)
void RegisterCaptureCommands(CLI::App& app);    // capture --config FILE (capture_command.cc)
void RegisterTokenCommands(CLI::App& app);      // token [--config FILE] (token_command.cc)
void RegisterDoctorCommands(CLI::App& app);     // doctor [--config FILE] (doctor_command.cc)
void RegisterBenchCommands(CLI::App& app);      // bench [--size WxH] (bench_command.cc)

}  // namespace fathom
