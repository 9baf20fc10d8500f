// fathom: the command-line tool (calibration, rendering, capture checks, replay, exports).
// Each group of subcommands registers itself from its own file; this main only dispatches.
#include "firmware/app/commands.h"
#include "firmware/app/version.h"

#include <CLI/CLI.hpp>

#include <iostream>

int main(int argc, char** argv) {
  CLI::App app{"fathom: guided-photogrammetry stereo camera tools"};
  app.require_subcommand(0, 1);
  bool version = false;
  app.add_flag("--version", version, "Print the version and exit");
  fathom::RegisterCalibCommands(app);
  fathom::RegisterRenderCommands(app);
  fathom::RegisterCalibrateCommands(app);
  fathom::RegisterReplayCommands(app);
  fathom::RegisterExportCommands(app);
  fathom::RegisterSurveyCommands(app);
  fathom::RegisterReportCommands(app);
#ifdef FATHOM_HAVE_QUICKLOOK
  fathom::RegisterQuicklookCommands(app);
#endif
  fathom::RegisterCaptureCommands(app);
  fathom::RegisterTokenCommands(app);
  fathom::RegisterDoctorCommands(app);
  fathom::RegisterBenchCommands(app);
  CLI11_PARSE(app, argc, argv);
  if (version) {
    std::cout << "fathom " << fathom::kVersion << "\n";
    return 0;
  }
  if (app.get_subcommands().empty()) {
    std::cout << app.help();
    return 0;
  }
  return 0;
}
