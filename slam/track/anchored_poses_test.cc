// AnchoredPoses: a pose follows its keyframe when the keyframe moves; one whose keyframe was
// culled moves with its nearest neighbour in time; untracked frames take a neighbour's too.
#include "slam/track/anchored_poses.h"

#include <gtest/gtest.h>

#include <cmath>

namespace fathom {
namespace {

Rigid3d At(double x, double yaw_rad) {  // world_from_cam
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitY())),
                 Eigen::Vector3d(x, 0.0, 0.0));
}

KeyframeId AddKeyframe(Map* map, const Rigid3d& world_from_cam) {
  auto kf = std::make_unique<Keyframe>();
  kf->cam_from_world = world_from_cam.Inverse();
  return map->AddKeyframe(std::move(kf), 640, 480)->id;
}

FrameReport Tracked(const Map& map, KeyframeId ref, const Rigid3d& world_from_cam) {
  FrameReport r;
  r.state = TrackingState::kTracking;
  r.cam_from_world = world_from_cam.Inverse();
  r.reference_keyframe = ref;
  r.cam_from_reference = r.cam_from_world * map.keyframes().at(ref)->cam_from_world.Inverse();
  return r;
}

double Distance(const Rigid3d& a, const Rigid3d& b) {
  return (a.translation() - b.translation()).norm() + (a.Inverse() * b).AngleRad();
}

TEST(AnchoredPosesTest, PosesFollowTheirKeyframesWhenTheMapMoves) {
  Map map;
  std::lock_guard lock(map.mutex());
  const KeyframeId a = AddKeyframe(&map, At(0.0, 0.0));
  const KeyframeId b = AddKeyframe(&map, At(1.0, 0.1));
  AnchoredPoses poses;
  const Rigid3d f0 = At(0.2, 0.02), f1 = At(1.3, 0.12);
  poses.Add(Tracked(map, a, f0));
  poses.Add(Tracked(map, b, f1));
  // Nothing moved: identity corrections.
  for (const Rigid3d& d : poses.Corrections(map)) EXPECT_LT(Distance(d, Rigid3d()), 1e-12);
  // A loop correction moves b by 0.3 m and turns it; a stays.
  const Rigid3d moved = At(0.05, -0.2) * At(1.0, 0.1) * At(0.3, 0.0);
  map.keyframe(b)->cam_from_world = moved.Inverse();
  const std::vector<Rigid3d> d = poses.Corrections(map);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_LT(Distance(d[0] * f0, f0), 1e-12);
  // f1 keeps its pose relative to b.
  const Rigid3d expected = moved * (At(1.0, 0.1).Inverse() * f1);
  EXPECT_LT(Distance(d[1] * f1, expected), 1e-9);
  EXPECT_GT(Distance(d[1] * f1, f1), 0.1);
}

TEST(AnchoredPosesTest, CulledKeyframesAndLostFramesTakeTheNearestCorrection) {
  Map map;
  std::lock_guard lock(map.mutex());
  const KeyframeId a = AddKeyframe(&map, At(0.0, 0.0));
  const KeyframeId b = AddKeyframe(&map, At(1.0, 0.0));
  const KeyframeId c = AddKeyframe(&map, At(2.0, 0.0));
  AnchoredPoses poses;
  poses.Add(Tracked(map, a, At(0.1, 0.0)));  // 0: a
  poses.Add(Tracked(map, b, At(1.1, 0.0)));  // 1: b, to be culled
  FrameReport lost;
  lost.state = TrackingState::kLost;
  poses.Add(lost);                           // 2: no pose
  poses.Add(Tracked(map, c, At(2.1, 0.0)));  // 3: c
  const Rigid3d shift_c =
      At(0.0, 0.0) * Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.0, 0.0, 0.5));
  map.keyframe(c)->cam_from_world = (shift_c * At(2.0, 0.0)).Inverse();
  ASSERT_TRUE(map.EraseKeyframe(b));
  const std::vector<Rigid3d> d = poses.Corrections(map);
  ASSERT_EQ(d.size(), 4u);
  EXPECT_LT(Distance(d[0], Rigid3d()), 1e-12);  // a did not move
  EXPECT_LT(Distance(d[1], Rigid3d()), 1e-12);  // b culled: entry 0 is nearer than entry 3
  EXPECT_LT(Distance(d[2], shift_c), 1e-12);    // the lost frame: entry 3 is nearer
  EXPECT_LT(Distance(d[3], shift_c), 1e-12);
}

TEST(AnchoredPosesTest, NoAnchorAtAllGivesIdentity) {
  Map map;
  std::lock_guard lock(map.mutex());
  AnchoredPoses poses;
  FrameReport lost;
  poses.Add(lost);
  poses.Add(lost);
  for (const Rigid3d& d : poses.Corrections(map)) EXPECT_LT(Distance(d, Rigid3d()), 1e-12);
}

}  // namespace
}  // namespace fathom
