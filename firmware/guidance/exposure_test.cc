// Tests of exposure metering and control on a simulated linear sensor with a bright background.
#include "firmware/guidance/exposure.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace fathom {
namespace {

// A 320×240 view: a dark object (radiance 1) in the left half at 1.5 m, a bright background
// (radiance 5) elsewhere. Level = radiance · exposure_us · 10^(gain/20) / 100, clipped.
struct Sim {
  static constexpr int kW = 320, kH = 240;
  std::vector<StereoPoint> points;
  Sim() {
    for (int y = 20; y < kH - 20; y += 20) {
      for (int x = 20; x < kW - 20; x += 20) {
        const bool object = x < kW / 2;
        points.push_back({float(x), float(y), object ? 1.5f : 8.0f});
      }
    }
  }
  Image Render(double exposure_us, double gain_db) const {
    Image image = Image::Allocate(kW, kH, PixelFormat::kMono8);
    const double scale = exposure_us * std::pow(10.0, gain_db / 20.0) / 100.0;
    for (int y = 0; y < kH; ++y) {
      for (int x = 0; x < kW; ++x) {
        const double radiance = x < kW / 2 ? 1.0 + 0.2 * ((x / 3 + y / 3) % 2) : 5.0;
        image.row(y)[x] = static_cast<uint8_t>(std::clamp(radiance * scale, 0.0, 255.0));
      }
    }
    return image;
  }
  // The object's true mean level.
  double ObjectLevel(const Image& image) const {
    double sum = 0;
    int n = 0;
    for (int y = 0; y < kH; ++y) {
      for (int x = 0; x < kW / 2; ++x, ++n) sum += image.row(y)[x];
    }
    return sum / n;
  }
};

TEST(ExposureTest, MetersOnlyInRangePatches) {
  Sim sim;
  const Image image = sim.Render(1000.0, 0.0);  // object ≈ 11, background 50
  const MeterResult object = MeterImage(image, sim.points, 1.0, 2.0, MeteringMode::kObject);
  EXPECT_FALSE(object.fallback);
  EXPECT_GT(object.patch_count, 0);
  EXPECT_NEAR(object.level, sim.ObjectLevel(image), 1.5);
  const MeterResult whole = MeterImage(image, sim.points, 1.0, 2.0, MeteringMode::kWholeImage);
  EXPECT_NEAR(whole.level, 0.5 * (sim.ObjectLevel(image) + 50.0), 1.5);
  // Nothing in range: the centre-weighted fallback, flagged.
  const MeterResult none = MeterImage(image, sim.points, 3.0, 4.0, MeteringMode::kObject);
  EXPECT_TRUE(none.fallback);
  EXPECT_EQ(none.mode_used, MeteringMode::kCentreWeighted);
}

// Runs the loop with a command latency of one frame; returns the object level per frame.
std::vector<double> RunLoop(const Sim& sim, MeteringMode mode, int frames, double speed_mps,
                            double gsd_m, ExposureCommand* last) {
  ExposureController controller;
  double exposure = 200.0, gain = 0.0;
  ExposureCommand pending{exposure, gain, false, false};
  std::vector<double> levels;
  for (int i = 0; i < frames; ++i) {
    const Image image = sim.Render(exposure, gain);
    levels.push_back(sim.ObjectLevel(image));
    ExposureInput in;
    in.meter = MeterImage(image, sim.points, 1.0, 2.0, mode);
    in.exposure_us = exposure;
    in.gain_db = gain;
    in.has_speed = speed_mps > 0;
    in.speed_mps = speed_mps;
    in.gsd_m = gsd_m;
    const ExposureCommand cmd = controller.Update(in);
    exposure = pending.exposure_us;  // the previous command takes effect now
    gain = pending.gain_db;
    pending = cmd;
    *last = cmd;
  }
  return levels;
}

TEST(ExposureTest, ConvergesOnTheObjectNotTheBackground) {
  Sim sim;
  const double target = ExposureControlConfig{}.target_level;
  ExposureCommand last;
  const std::vector<double> object = RunLoop(sim, MeteringMode::kObject, 40, 0.0, 0.0, &last);
  int first_in = -1;
  for (int i = 0; i < static_cast<int>(object.size()); ++i) {
    const bool in = std::abs(object[i] / target - 1.0) <= 0.1;
    if (in && first_in < 0) first_in = i;
    if (first_in >= 0) {
      EXPECT_TRUE(in) << "left the band at frame " << i << ": " << object[i];
    }
  }
  ASSERT_GE(first_in, 0);
  EXPECT_LE(first_in, 15);
  const std::vector<double> whole = RunLoop(sim, MeteringMode::kWholeImage, 40, 0.0, 0.0, &last);
  EXPECT_GE(std::abs(whole.back() / target - 1.0), 0.3) << whole.back();
}

TEST(ExposureTest, FasterMotionShortensExposureAndRaisesGain) {
  Sim sim;
  ExposureCommand slow, fast;
  RunLoop(sim, MeteringMode::kObject, 40, 0.05, 0.0015, &slow);
  RunLoop(sim, MeteringMode::kObject, 40, 1.0, 0.0015, &fast);
  EXPECT_LT(fast.exposure_us, slow.exposure_us);
  EXPECT_GT(fast.gain_db, slow.gain_db);
  EXPECT_TRUE(fast.blur_capped);
  // Predicted blur at the commanded exposure stays within b = 1 px.
  EXPECT_LE(1.0 * fast.exposure_us * 1e-6 / 0.0015, 1.0);
}

TEST(ExposureTest, GainComesDownFirst) {
  ExposureController controller;
  // 2000 µs at 12 dB (×3.98) and the image is twice too bright: halve the product.
  ExposureInput in;
  in.meter.level = 2.0 * controller.config().target_level;
  in.exposure_us = 2000.0;
  in.gain_db = 12.0;
  in.has_speed = true;
  in.speed_mps = 0.5;
  in.gsd_m = 0.0015;  // cap = 1 · 1.5 mm / (1.5 · 0.5 m/s) = 2000 µs
  const ExposureCommand cmd = controller.Update(in);
  EXPECT_TRUE(cmd.changed);
  EXPECT_LT(cmd.gain_db, 12.0);
  EXPECT_GE(cmd.exposure_us, 2000.0);  // exposure does not drop while gain can
}

TEST(ExposureTest, ManualFixedAndDeadband) {
  ExposureControlConfig config;
  config.mode = ExposureMode::kManual;
  config.manual_exposure_us = 800.0;
  config.manual_gain_db = 3.0;
  ExposureInput in;
  in.meter.level = 10.0;
  in.exposure_us = 500.0;
  ExposureCommand cmd = ExposureController(config).Update(in);
  EXPECT_EQ(cmd.exposure_us, 800.0);
  EXPECT_EQ(cmd.gain_db, 3.0);
  EXPECT_TRUE(cmd.changed);
  config.mode = ExposureMode::kFixed;
  cmd = ExposureController(config).Update(in);
  EXPECT_EQ(cmd.exposure_us, 500.0);
  EXPECT_FALSE(cmd.changed);
  config.mode = ExposureMode::kAuto;
  in.meter.level = config.target_level * 1.01;
  cmd = ExposureController(config).Update(in);
  EXPECT_FALSE(cmd.changed);
  in.meter.level = 255.0;  // saturated: the largest step down
  cmd = ExposureController(config).Update(in);
  EXPECT_NEAR(cmd.exposure_us, 500.0 / 4.0, 1.0);
}

}  // namespace
}  // namespace fathom
