// fathomd: the real-time daemon (capture, tracking, guidance, survey, web viewer).
#include "firmware/app/config.h"
#include "firmware/app/version.h"
#include "firmware/daemon/daemon.h"

#include <CLI/CLI.hpp>
#include <signal.h>
#include <spdlog/spdlog.h>

#include <cstdlib>
#include <filesystem>
#include <iostream>

namespace {

// The viewer bundle: --ui, else build/ui_web beside build/bin, else the installed copy.
std::string FindUiDir(const char* argv0) {
  std::error_code ec;
  const auto exe = std::filesystem::canonical("/proc/self/exe", ec);
  const std::filesystem::path candidates[] = {
      ec ? std::filesystem::path(argv0).parent_path() / "../ui_web"
         : exe.parent_path() / "../ui_web",
      "/usr/share/fathom/ui_web"};
  for (const auto& c : candidates) {
    if (std::filesystem::exists(c / "index.html", ec))
      return std::filesystem::weakly_canonical(c).string();
  }
  return candidates[0].string();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"fathomd: the fathom stereo camera daemon"};
  std::string config_path, ui_dir;
  int port = -1;
  app.add_option("--config", config_path, "fathom.yaml")->required()->check(CLI::ExistingFile);
  app.add_option("--ui", ui_dir,
                 "Folder of the built viewer (default: build/ui_web or /usr/share/fathom/ui_web)");
  app.add_option("--port", port, "Web port (overrides web.port; 0 = any free port)");
  app.set_version_flag("--version", std::string("fathomd ") + fathom::kVersion);
  CLI11_PARSE(app, argc, argv);

  fathom::DaemonOptions options;
  std::string error;
  if (!fathom::LoadConfig(config_path, &options.config, &error)) {
    std::cerr << "fathomd: " << error << "\n";
    return 2;
  }
  if (port >= 0) options.config.web.port = port;
  options.config_path = config_path;
  options.ui_dir = ui_dir.empty() ? FindUiDir(argv[0]) : ui_dir;
  options.notify_systemd = std::getenv("NOTIFY_SOCKET") != nullptr;

  // SIGINT/SIGTERM are taken by this thread only (sigtimedwait), so no thread is interrupted.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  signal(SIGPIPE, SIG_IGN);
  // A file-size limit makes the survey writer's writes fail (saving stops with a warning)
  // instead of killing the daemon.
  signal(SIGXFSZ, SIG_IGN);

  fathom::Daemon daemon(options);
  if (!daemon.Start(&error)) {
    std::cerr << "fathomd: " << error << "\n";
    return 1;
  }
  std::cout << "fathomd " << fathom::kVersion
            << ": viewer at http://localhost:" << daemon.web_port() << "/" << std::endl;
  const timespec tick{0, 200'000'000};
  while (true) {
    const int sig = sigtimedwait(&signals, nullptr, &tick);
    if (sig == SIGINT || sig == SIGTERM) {
      spdlog::info("fathomd: {} received, closing", sig == SIGINT ? "SIGINT" : "SIGTERM");
      break;
    }
    if (daemon.SourceEnded()) {
      spdlog::info("fathomd: the source ended");
      break;
    }
  }
  daemon.Stop();
  return 0;
}
