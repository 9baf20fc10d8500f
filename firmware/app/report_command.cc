// `fathom report SURVEY [--out report.html]`: the survey report, one self-contained HTML file.
#include "firmware/app/commands.h"
#include "firmware/survey/survey_report.h"

#include <CLI/CLI.hpp>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>

namespace fathom {
namespace {

namespace fs = std::filesystem;

// The viewer's bundle (report.js, report.css): build/ui_web beside build/bin, or installed.
std::string DefaultUiDir() {
  std::error_code ec;
  const fs::path exe = fs::canonical("/proc/self/exe", ec);
  for (const fs::path& dir :
       {exe.parent_path() / "../ui_web", fs::path("/usr/share/fathom/ui_web")}) {
    if (!ec && fs::exists(dir / "report.js", ec)) return fs::weakly_canonical(dir).string();
  }
  return (exe.parent_path() / "../ui_web").string();
}

}  // namespace

void RegisterReportCommands(CLI::App& app) {
  struct Args {
    std::string survey, out, ui;
  };
  auto args = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "report", "The survey report: one self-contained HTML file (summary, plots, gaps)");
  cmd->add_option("survey", args->survey, "Survey folder")->required();
  cmd->add_option("--out", args->out, "Output HTML file (default: SURVEY/report.html)");
  cmd->add_option("--ui", args->ui, "Folder with report.js and report.css (the built ui_web)");
  cmd->callback([args] {
    const auto start = std::chrono::steady_clock::now();
    const std::string out = args->out.empty() ? args->survey + "/report.html" : args->out;
    std::string html, error;
    if (!MakeSurveyReport(args->survey, args->ui.empty() ? DefaultUiDir() : args->ui, &html,
                          &error)) {
      std::cerr << "error: " << error << "\n";
      throw CLI::RuntimeError(1);
    }
    std::ofstream file(out, std::ios::binary | std::ios::trunc);
    file << html;
    file.close();
    if (!file) {
      std::cerr << "error: " << out << ": cannot write the report\n";
      throw CLI::RuntimeError(1);
    }
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    std::cout << "report " << out << ": " << html.size() / 1024 << " KiB in " << ms << " ms\n";
  });
}

}  // namespace fathom
