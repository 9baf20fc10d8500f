// OpenGpiodLines for builds without libgpiod: always reports that GPIO is unavailable.
#include "drivers/gpio/gpio_lines.h"

namespace fathom {

std::unique_ptr<GpioLines> OpenGpiodLines(const GpioPanelConfig& config, std::string* error) {
  *error = "gpio: this build has no libgpiod (install libgpiod-dev and rebuild) so chip '" +
           config.chip + "' cannot be opened";
  return nullptr;
}

}  // namespace fathom
