// Device test of the libgpiod lines: opens a real gpiochip; exits 77 (skipped) without one.
// On a Pi, FATHOM_GPIO_TEST_LED=<line> also blinks that line (watch the LED).
#include "drivers/gpio/gpio_panel.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

namespace fathom {
namespace {

std::string FirstChip() {
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/dev", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("gpiochip", 0) == 0) return entry.path().string();
  }
  return "";
}

TEST(GpiodDeviceTest, OpensTheChipAndDrivesTheLed) {
  GpioPanelConfig config;
  config.chip = FirstChip();
  if (const char* led = std::getenv("FATHOM_GPIO_TEST_LED")) config.led.line = std::atoi(led);
  std::string error;
  std::unique_ptr<GpioLines> lines = OpenGpiodLines(config, &error);
  ASSERT_NE(lines, nullptr) << error;
  EXPECT_EQ(lines->num_inputs(), 0);
  EXPECT_EQ(lines->num_outputs(), config.led.line >= 0 ? 1 : 0);
  const int64_t t0 = lines->NowNs();
  GpioEdge edges[4];
  EXPECT_EQ(lines->WaitEdges(t0 + 20'000'000, edges), 0);
  EXPECT_GE(lines->NowNs(), t0 + 20'000'000);
  if (config.led.line >= 0) {
    for (int i = 0; i < 6; ++i) {
      lines->SetOutput(0, i % 2 == 0);
      lines->WaitEdges(lines->NowNs() + 200'000'000, edges);
    }
  }
  // A line far out of range is refused with a message naming it.
  GpioPanelConfig bad = config;
  bad.buttons = {{"record", 4000, true, "pull-up"}};
  EXPECT_EQ(OpenGpiodLines(bad, &error), nullptr);
  EXPECT_NE(error.find("line 4000"), std::string::npos) << error;
}

}  // namespace
}  // namespace fathom

int main(int argc, char** argv) {
  if (fathom::FirstChip().empty()) {
    std::printf("no /dev/gpiochip*: skipped\n");
    return 77;
  }
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
