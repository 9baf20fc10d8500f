// `fathom capture` end to end: two loopback GigE fake cameras served from this process, the
// built command run against a config naming them, its report and EuRoC output checked.
#include "drivers/camera/aravis/fake_gige_rig.h"

#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

namespace fathom {
namespace {

std::string RunCommand(const std::string& command, int* exit_code) {
  std::string output;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return output;
  std::array<char, 4096> chunk;
  size_t n = 0;
  while ((n = fread(chunk.data(), 1, chunk.size(), pipe)) > 0) output.append(chunk.data(), n);
  const int status = pclose(pipe);
  *exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return output;
}

TEST(CaptureCommandTest, ReportsTheRigAndSavesAnEurocFolder) {
  std::string why;
  for (const char* address : {"127.0.0.1", "127.0.0.2"}) {
    if (!FakeGigeRig::EnsureLoopbackAddress(address, &why)) {
      std::fprintf(stderr, "skipped: %s\n", why.c_str());
      std::exit(77);
    }
  }
  FakeGigeRig rig;
  ASSERT_TRUE(rig.Start(&why)) << why;

  const std::filesystem::path dir =
      std::filesystem::path(FATHOM_BINARY_DIR) / "tests" / "capture_command_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::filesystem::path config = dir / "fathom.yaml";
  std::ofstream(config) << "cameras:\n"
                           "  backend: aravis\n"
                           "  left:\n    id: FTM-L0\n"
                           "  right:\n    id: 127.0.0.2\n"
                           "  pixel_format: BayerRG8\n"
                           "  width: 320\n  height: 240\n"
                           "  rate_hz: 50\n  exposure_us: 3000\n  timeout_ms: 2000\n";
  int code = -1;
  const std::string out = dir / "euroc";
  std::string output = RunCommand(
      std::string(FATHOM_BIN) + " capture --config " + config.string() + " --pairs 20 --out " + out,
      &code);
  EXPECT_EQ(code, 0) << output;
  EXPECT_NE(output.find("serial FTM-L0"), std::string::npos) << output;
  EXPECT_NE(output.find("serial FTM-R1"), std::string::npos) << output;
  EXPECT_NE(output.find("320x240+0+0 BayerRG8"), std::string::npos) << output;
  EXPECT_NE(output.find("pairs 20 of"), std::string::npos) << output;
  EXPECT_NE(output.find("trigger skew p50"), std::string::npos) << output;
  for (const char* cam : {"cam0", "cam1"}) {
    std::ifstream csv(std::filesystem::path(out) / "mav0" / cam / "data.csv");
    std::string line;
    int rows = 0;
    while (std::getline(csv, line)) rows += (!line.empty() && line[0] != '#') ? 1 : 0;
    EXPECT_EQ(rows, 20) << cam;
    int pngs = 0;
    for (const auto& entry :
         std::filesystem::directory_iterator(std::filesystem::path(out) / "mav0" / cam / "data")) {
      pngs += entry.path().extension() == ".png" ? 1 : 0;
    }
    EXPECT_EQ(pngs, 20) << cam;
  }

  // A config naming a camera that is not there: one clear error, non-zero exit.
  std::ofstream(config) << "cameras:\n  backend: aravis\n  left:\n    id: NOT-HERE\n"
                           "  right:\n    id: FTM-R1\n";
  output = RunCommand(std::string(FATHOM_BIN) + " capture --config " + config.string(), &code);
  EXPECT_NE(code, 0);
  EXPECT_NE(output.find("left camera 'NOT-HERE'"), std::string::npos) << output;
}

}  // namespace
}  // namespace fathom
