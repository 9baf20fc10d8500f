// fathom-virtual-rig: two virtual GigE Vision cameras on loopback showing a rendered scene.
#include "drivers/virtual/virtual_rig.h"

#include <CLI/CLI.hpp>
#include <pthread.h>

#include <csignal>
#include <cstdio>
#include <iostream>

int main(int argc, char** argv) {
  CLI::App app{"fathom-virtual-rig: a rendered scene served as two GigE Vision cameras"};
  fathom::VirtualRigOptions options;
  std::string time = "triggered", format = "Mono8";
  app.add_option("--scene", options.scene,
                 "Built-in scene (tunnel, facade, seabed, bright-background) or scene YAML")
      ->capture_default_str();
  app.add_option("--path", options.path_file, "YAML file whose `path:` replaces the scene's path");
  app.add_option("--time", time,
                 "triggered: each frame advances the path by one period; realtime: wall clock")
      ->check(CLI::IsMember({"triggered", "realtime"}))
      ->capture_default_str();
  app.add_option("--rate", options.rate_hz, "Frame rate in Hz (default: the scene's, 20)");
  app.add_option("--lost-packets", options.lost_packet_ratio, "Ratio of GVSP packets dropped")
      ->capture_default_str();
  app.add_option("--width", options.width, "Initial Width (default: the scene's, 1280)");
  app.add_option("--height", options.height, "Initial Height (default: the scene's, 1024)");
  app.add_option("--format", format, "Initial PixelFormat: Mono8 or BayerRG8")
      ->capture_default_str();
  app.add_option("--address0", options.addresses[0], "cam0 (left) address")->capture_default_str();
  app.add_option("--address1", options.addresses[1], "cam1 (right) address")->capture_default_str();
  app.add_option("--serial0", options.serials[0], "cam0 serial number")->capture_default_str();
  app.add_option("--serial1", options.serials[1], "cam1 serial number")->capture_default_str();
  app.add_option("--ground-truth", options.ground_truth_path,
                 "Side file: a line per served frame (camera frame_id index timestamp_ns t_s "
                 "and cam0's pose, TUM order)");
  app.add_option("--calibration-out", options.calibration_path,
                 "Write the served rig's calibration (fathom rig YAML) here");
  std::string camera = "both";
  app.add_option("--camera", camera,
                 "Serve both cameras, or only the left (cam0) or the right (cam1) one, e.g. to "
                 "unplug one camera alone by stopping its process")
      ->check(CLI::IsMember({"both", "left", "right"}))
      ->capture_default_str();
  app.add_option("--clock-origin-ns", options.clock_origin_ns,
                 "Realtime: the CLOCK_MONOTONIC time (ns) of path time 0, the same for two "
                 "one-camera processes (default: at start)");
  bool no_noise = false;
  app.add_flag("--no-noise", no_noise, "Noise-free pixels");
  CLI11_PARSE(app, argc, argv);
  options.time = time == "realtime" ? fathom::VirtualRigOptions::Time::kRealtime
                                    : fathom::VirtualRigOptions::Time::kTriggered;
  options.noise = !no_noise;
  options.only_camera = camera == "left" ? 0 : camera == "right" ? 1 : -1;
  if (!fathom::ParsePixelFormat(format, &options.format) ||
      (options.format != fathom::PixelFormat::kMono8 &&
       options.format != fathom::PixelFormat::kBayerRG8)) {
    std::cerr << "fathom-virtual-rig: --format: expected Mono8 or BayerRG8, got '" << format
              << "'\n";
    return 2;
  }

  // Block the stop signals in every thread (Aravis' threads inherit this mask), then wait for
  // them here, so SIGTERM ends the process through the rig's destructor.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  std::string error;
  std::unique_ptr<fathom::VirtualRig> rig = fathom::VirtualRig::Start(options, &error);
  if (rig == nullptr) {
    std::cerr << "fathom-virtual-rig: " << error << "\n";
    return 1;
  }
  // The cameras answer discovery already; "ready" also means frames come without delay.
  rig->WaitUntilRendering();
  const fathom::RigCalibration calibration = rig->Calibration();
  std::string served;
  for (int c = 0; c < 2; ++c) {
    if (!rig->serves(c)) continue;
    served += (served.empty() ? "" : " and ") + options.serials[c] + " on " + options.addresses[c];
  }
  std::printf("fathom-virtual-rig: serving '%s' as %s (%dx%d %s, %s, %.1f Hz); ready\n",
              rig->scene()->name.c_str(), served.c_str(), calibration.cameras[0].width,
              calibration.cameras[0].height, format.c_str(), time.c_str(), rig->rate_hz());
  std::fflush(stdout);
  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  rig.reset();
  std::printf("fathom-virtual-rig: stopped (signal %d)\n", signal_number);
  return 0;
}
