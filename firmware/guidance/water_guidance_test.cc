// Guidance under water, on the rendered seabed with a large fish (a quarter of the view) under
// the rig: exposure metered on the seabed, GSD and distance from the seabed, and no save
// triggered by the fish's new points.
#include "drivers/virtual/renderer.h"
#include "firmware/guidance/capture_policy.h"
#include "firmware/guidance/exposure.h"
#include "firmware/guidance/guidance.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

namespace fathom {
namespace {

constexpr int kW = 376, kH = 240;

// The seabed with three fish; the second (large, silver: brighter than the seabed) fills about
// a quarter of the view at its crossing time.
struct FishView {
  std::shared_ptr<Scene> scene = std::make_shared<Scene>();
  std::unique_ptr<RigRenderer> rig;
  double t_s = 0.0;
  double focal_px = 0.0;
  FishView() {
    std::string error;
    EXPECT_TRUE(BuiltinScene("seabed", scene.get(), &error)) << error;
    SceneWater water;
    water.fish = 3;
    EXPECT_TRUE(SetSceneWater(water, scene.get(), &error)) << error;
    for (ScenePiece& piece : scene->pieces) {
      if (piece.mover == 1) piece.tint = Eigen::Vector3f(1.7f, 1.7f, 1.75f);
    }
    t_s = scene->movers[1].time_s;
    SensorModel sensor;
    sensor.noise = false;
    rig = std::make_unique<RigRenderer>(scene, sensor, kW, kH);
    focal_px = rig->Calibration().cameras[0].fx;
  }
  // Renders cam0; `points` a grid of pixels with their true depths (the stereo points the
  // pipeline would give), `labels` what each pixel saw.
  Image Render(double exposure_us, double gain_db, std::vector<StereoPoint>* points,
               Image* labels) {
    ExposureSettings settings;
    settings.exposure_us = exposure_us;
    settings.gain_db = gain_db;
    Image image = rig->Render(0, t_s, settings, 1);
    *labels = rig->Labels(0);
    // A copy: Calibration() returns by value (a reference into it dangles: ASan).
    const CameraModel camera = rig->Calibration().cameras[0];
    points->clear();
    for (int y = 6; y < kH - 6; y += 8) {
      for (int x = 6; x < kW - 6; x += 8) {
        Eigen::Vector3d bearing;
        if (!camera.Unproject(Eigen::Vector2d(x, y), &bearing)) continue;
        const float d = rig->Distances(0)[static_cast<size_t>(y) * kW + x];
        points->push_back({float(x), float(y), float(d * bearing.normalized().z())});
      }
    }
    return image;
  }
};

// Mean level of the pixels with label `label` (0 seabed, 255 fish), and their share.
double LabelMean(const Image& image, const Image& labels, uint8_t label, double* share) {
  double sum = 0;
  int n = 0;
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) {
      if (labels.row(y)[x] != label) continue;
      sum += image.row(y)[x];
      ++n;
    }
  }
  *share = static_cast<double>(n) / (kW * kH);
  return n > 0 ? sum / n : 0.0;
}

GuidanceConfig SeabedRange() {
  GuidanceConfig config;  // the seabed at ~2 m is in range at f = 245 px, a fish at 1 m is not
  config.gsd_min_m = 0.006;
  config.gsd_max_m = 0.011;
  return config;
}

// Runs the exposure loop (command applied one frame later) and returns the seabed's level.
double SeabedLevelAfterLoop(FishView* view, MeteringMode mode, double* fish_share) {
  const GuidanceConfig g = SeabedRange();
  ExposureController controller;
  double exposure = 1500.0, gain = 0.0;
  ExposureCommand pending{exposure, gain, false, false};
  std::vector<StereoPoint> points;
  Image labels;
  for (int i = 0; i < 25; ++i) {
    const Image image = view->Render(exposure, gain, &points, &labels);
    ExposureInput in;
    in.meter =
        MeterImage(image, points, g.gsd_min_m * view->focal_px, g.gsd_max_m * view->focal_px, mode);
    in.exposure_us = exposure;
    in.gain_db = gain;
    const ExposureCommand cmd = controller.Update(in);
    exposure = pending.exposure_us;
    gain = pending.gain_db;
    pending = cmd;
  }
  const Image image = view->Render(exposure, gain, &points, &labels);
  LabelMean(image, labels, 255, fish_share);
  double share = 0;
  return LabelMean(image, labels, 0, &share);
}

TEST(WaterGuidanceTest, ExposureIsMeteredOnTheSeabedWithAFishFillingAQuarterOfTheView) {
  FishView view;
  const double target = ExposureControlConfig().target_level;
  double fish_share = 0;
  const double seabed = SeabedLevelAfterLoop(&view, MeteringMode::kObject, &fish_share);
  std::printf("fish share %.3f, seabed level %.1f (target %.0f, error %+.1f %%)\n", fish_share,
              seabed, target, 100.0 * (seabed / target - 1.0));
  EXPECT_GT(fish_share, 0.2);
  EXPECT_NEAR(seabed / target, 1.0, 0.10);
  // The camera's own whole-image metering is fooled by the bright fish.
  const double whole = SeabedLevelAfterLoop(&view, MeteringMode::kWholeImage, &fish_share);
  std::printf("whole-image metering: seabed level %.1f (error %+.1f %%)\n", whole,
              100.0 * (whole / target - 1.0));
  EXPECT_LT(whole / target, 0.9);
}

TEST(WaterGuidanceTest, GsdAndDistanceComeFromTheSeabedNotTheFish) {
  FishView view;
  std::vector<StereoPoint> points;
  Image labels;
  view.Render(6000.0, 0.0, &points, &labels);
  Guidance guidance(SeabedRange());
  GuidanceInput in;
  in.state = TrackingState::kTracking;
  in.confidence = 1.0;
  in.points = points;
  in.exposure_us = 6000.0;
  in.focal_px = view.focal_px;
  in.width = kW;
  in.height = kH;
  const GuidanceOutput out = guidance.Update(in);
  // The seabed under the rig is 2 m away; the fish 1 m.
  EXPECT_NEAR(out.median_distance_m, 2.0, 0.25);
  EXPECT_EQ(out.gsd_class, GsdClass::kInRange);
  EXPECT_NEAR(out.median_gsd_m, 2.0 / view.focal_px, 0.25 / view.focal_px);
  EXPECT_LT(out.near_distance_m, 1.2) << "the fish is seen (the near distance), not followed";
}

TEST(WaterGuidanceTest, AFishsNewPointsDoNotTriggerASave) {
  FishView view;
  std::vector<StereoPoint> points;
  Image labels;
  view.Render(6000.0, 0.0, &points, &labels);
  // The survey saved this stretch of seabed already: every seabed point is in it. The fish
  // hides part of it and brings its own points, new to the survey.
  std::vector<uint64_t> ids;
  std::vector<Eigen::Vector2f> pixels;
  std::vector<float> depths;
  std::vector<uint64_t> saved;
  uint64_t next_fish = 1000000;
  for (size_t i = 0; i < points.size(); ++i) {
    const bool fish =
        labels.row(static_cast<int>(points[i].v))[static_cast<int>(points[i].u)] == 255;
    ids.push_back(fish ? next_fish++ : i + 1);
    if (!fish) saved.push_back(i + 1);
    pixels.emplace_back(points[i].u, points[i].v);
    depths.push_back(points[i].depth_m);
  }
  NewPointCounter counter;
  counter.MarkSaved(saved);
  const int fish_points = static_cast<int>(next_fish - 1000000);
  CaptureConfig capture;
  capture.mode = CaptureMode::kNewPoints;
  ASSERT_GT(fish_points, capture.new_points_min) << "the fish alone would trigger a save";
  // Counted without depths, the fish's points are new surface (the cells it covers hold no
  // survey point): a save.
  EXPECT_GE(counter.CountOnNewSurface(ids, pixels, kW, kH), capture.new_points_min);
  // Points closer than the target range (a fish between rig and seabed) are not new surface.
  const GuidanceConfig g = SeabedRange();
  EXPECT_EQ(counter.CountOnNewSurface(ids, pixels, depths, g.gsd_min_m * view.focal_px, kW, kH), 0);
}

}  // namespace
}  // namespace fathom
