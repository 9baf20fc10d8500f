// Tests of the fake GPIO lines on files: button levels read from `inputs`, LED changes written
// to `outputs`.
#include "drivers/gpio/file_gpio_lines.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace fathom {
namespace {

namespace fs = std::filesystem;

GpioPanelConfig TwoButtons() {
  GpioPanelConfig config;
  config.backend = "fake";
  config.buttons = {{"start_stop", 17, true, "pull-up"}, {"mark", 22, true, "pull-up"}};
  config.led.line = 23;
  return config;
}

TEST(FileGpioLinesTest, ReadsLevelChangesAndWritesTheLed) {
  const fs::path dir = fs::temp_directory_path() / ("file_gpio_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  std::string error;
  auto lines = OpenFileGpioLines(TwoButtons(), dir.string(), &error);
  ASSERT_NE(lines, nullptr) << error;
  EXPECT_EQ(lines->num_inputs(), 2);
  EXPECT_EQ(lines->num_outputs(), 1);
  std::array<GpioEdge, 8> edges{};
  EXPECT_EQ(lines->WaitEdges(lines->NowNs() + 5'000'000, edges), 0);
  // Unconfigured lines and malformed text are skipped; a half-written line waits.
  std::ofstream(dir / "inputs", std::ios::app) << "22 1\n5 1\nnonsense\n17 1\n17 0\n22";
  const int n = lines->WaitEdges(lines->NowNs() + 50'000'000, edges);
  ASSERT_EQ(n, 3);
  EXPECT_EQ(edges[0].input, 1);
  EXPECT_TRUE(edges[0].active);
  EXPECT_EQ(edges[1].input, 0);
  EXPECT_TRUE(edges[1].active);
  EXPECT_FALSE(edges[2].active);
  EXPECT_TRUE(lines->ReadInput(1));
  EXPECT_FALSE(lines->ReadInput(0));
  std::ofstream(dir / "inputs", std::ios::app) << " 0\n";
  ASSERT_EQ(lines->WaitEdges(lines->NowNs() + 50'000'000, edges), 1);
  EXPECT_FALSE(lines->ReadInput(1));
  lines->SetOutput(0, true);
  lines->SetOutput(0, false);
  std::ifstream out(dir / "outputs");
  int64_t t1 = 0, t2 = 0;
  int line1 = 0, level1 = 0, line2 = 0, level2 = 0;
  ASSERT_TRUE(out >> t1 >> line1 >> level1 >> t2 >> line2 >> level2);
  EXPECT_EQ(line1, 23);
  EXPECT_EQ(level1, 1);
  EXPECT_EQ(level2, 0);
  EXPECT_LE(t1, t2);
  fs::remove_all(dir);
}

TEST(FileGpioLinesTest, AFolderThatCannotBeMadeIsOneSentence) {
  std::string error;
  EXPECT_EQ(OpenFileGpioLines(TwoButtons(), "/proc/no/such/folder", &error), nullptr);
  EXPECT_NE(error.find("gpio.fake_dir: cannot open /proc/no/such/folder/inputs"), std::string::npos)
      << error;
}

}  // namespace
}  // namespace fathom
