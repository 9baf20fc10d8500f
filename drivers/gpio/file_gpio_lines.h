// FileGpioLines: GPIO lines simulated through two files of a folder (fathom.yaml
// `gpio.backend: fake`), so an end-to-end test drives the daemon's buttons and reads its LED
// without a GPIO chip.
#pragma once

#include "drivers/gpio/gpio_lines.h"

#include <memory>
#include <string>

namespace fathom {

// Opens the fake lines of `config` in folder `dir` (created if missing):
//  - `dir/inputs`, written by whoever plays the buttons: one line per level change,
//    "LINE LEVEL\n", LINE a configured button's line offset, LEVEL 1 pressed or 0 released
//    (logical, active_low does not apply). Read from its start; lines naming an unconfigured
//    offset or not of that form are skipped. Polled every 2 ms; an edge is stamped with the
//    monotonic time it was read.
//  - `dir/outputs`, written by the lines (truncated at open): one line per output change,
//    "T_NS LINE LEVEL\n", T_NS on CLOCK_MONOTONIC (std::chrono::steady_clock on Linux), LINE
//    the LED's offset, LEVEL 1 on or 0 off.
// Returns nullptr and one sentence in *error when the folder or a file cannot be opened.
// Threads: as GpioLines (one thread at a time).
std::unique_ptr<GpioLines> OpenFileGpioLines(const GpioPanelConfig& config, const std::string& dir,
                                             std::string* error);

}  // namespace fathom
