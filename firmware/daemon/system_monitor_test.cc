#include "firmware/daemon/system_monitor.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

namespace fathom {
namespace {

namespace fs = std::filesystem;

class FakeSysfs : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("fathom_sysfs_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
             "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_);
  }
  void TearDown() override { fs::remove_all(root_); }
  void Write(const std::string& rel, const std::string& text) {
    fs::create_directories((root_ / rel).parent_path());
    std::ofstream(root_ / rel) << text << "\n";
  }
  fs::path root_;
};

TEST_F(FakeSysfs, ReadsThePiCpuZoneAndThrottleFlags) {
  Write("sys/class/thermal/thermal_zone0/type", "gpu-thermal");
  Write("sys/class/thermal/thermal_zone0/temp", "41000");
  Write("sys/class/thermal/thermal_zone1/type", "cpu-thermal");
  Write("sys/class/thermal/thermal_zone1/temp", "82345");
  Write("sys/devices/platform/soc/soc:firmware/get_throttled", "0x50008");
  Write("proc/self/status", "Name:\tfathomd\nVmHWM:\t  2048 kB\nVmRSS:\t  1024 kB\n");
  const SystemStatus s = SystemMonitor(root_.string(), root_.string()).Read();
  ASSERT_TRUE(s.has_temperature);
  EXPECT_NEAR(s.cpu_temp_c, 82.345, 1e-9);
  ASSERT_TRUE(s.has_throttle_flags);
  EXPECT_TRUE(s.soft_temp_limit_now());
  EXPECT_FALSE(s.throttled_now());
  EXPECT_FALSE(s.under_voltage_now());
  EXPECT_TRUE(s.throttled_since_boot());  // 0x40000: throttling has occurred
  EXPECT_EQ(s.rss_bytes, 1024u * 1024u);
  EXPECT_EQ(s.peak_rss_bytes, 2048u * 1024u);
  EXPECT_GT(s.storage_total_bytes, 0u);
  EXPECT_EQ(TrackingDecimation(s), 2);
}

TEST_F(FakeSysfs, MissingFilesLeaveFieldsUnknown) {
  const SystemStatus s = SystemMonitor(root_.string(), root_.string()).Read();
  EXPECT_FALSE(s.has_temperature);
  EXPECT_FALSE(s.has_throttle_flags);
  EXPECT_EQ(s.rss_bytes, 0u);
  EXPECT_EQ(TrackingDecimation(s), 1);
}

TEST_F(FakeSysfs, GarbageInSysfsIsIgnored) {
  Write("sys/class/thermal/thermal_zone0/type", "cpu-thermal");
  Write("sys/class/thermal/thermal_zone0/temp", "hot");
  Write("sys/devices/platform/soc/soc:firmware/get_throttled", "zz");
  const SystemStatus s = SystemMonitor(root_.string(), root_.string()).Read();
  EXPECT_FALSE(s.has_temperature);
  EXPECT_FALSE(s.has_throttle_flags);
}

TEST(TrackingDecimationTest, ThrottlingAndHeatLowerTheRate) {
  SystemStatus s;
  s.has_temperature = true;
  s.cpu_temp_c = 60;
  EXPECT_EQ(TrackingDecimation(s), 1);
  s.cpu_temp_c = 86;
  EXPECT_EQ(TrackingDecimation(s), 3);
  s.cpu_temp_c = 60;
  s.has_throttle_flags = true;
  s.throttled_raw = 0x4;
  EXPECT_EQ(TrackingDecimation(s), 3);
}

TEST(SystemMonitorTest, ReadsThisMachinesOwnProcess) {
  const SystemStatus s = SystemMonitor("/").Read();
  EXPECT_GT(s.rss_bytes, 0u);
  EXPECT_GE(s.peak_rss_bytes, s.rss_bytes);
  EXPECT_GT(s.storage_free_bytes, 0u);
}

}  // namespace
}  // namespace fathom
