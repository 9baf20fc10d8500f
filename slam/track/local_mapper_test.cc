// Tests for local mapping on a synthetic two-keyframe map: cross-keyframe triangulation.
#include "slam/track/local_mapper.h"

#include <gtest/gtest.h>

#include <memory>

namespace fathom {
namespace {

StereoIntrinsics Camera() {
  StereoIntrinsics c;
  c.fx = c.fy = 400.0;
  c.cx = 320.0;
  c.cy = 240.0;
  c.baseline_m = 0.1;
  c.width = 640;
  c.height = 480;
  return c;
}

// A descriptor of its own per seed, and one `bits` bits away from another.
OrbDescriptor Descriptor(int seed) {
  OrbDescriptor d{};
  uint32_t x = 2654435761u * static_cast<uint32_t>(seed + 1);
  for (uint8_t& byte : d) {
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    byte = static_cast<uint8_t>(x);
  }
  return d;
}

OrbDescriptor Flipped(OrbDescriptor d, int bits) {
  for (int b = 0; b < bits; ++b) d[b / 8] ^= static_cast<uint8_t>(1u << (b % 8));
  return d;
}

void AddFeature(Keyframe* kf, const StereoIntrinsics& camera, const Eigen::Vector3d& world,
                bool stereo, const OrbDescriptor& descriptor) {
  const Eigen::Vector3d p = kf->cam_from_world * world;
  Eigen::Vector3d uvr;
  ASSERT_TRUE(camera.Project(p, &uvr));
  MapFeature f;
  f.u = static_cast<float>(uvr.x());
  f.v = static_cast<float>(uvr.y());
  f.right_u = stereo ? static_cast<float>(uvr.z()) : -1.0f;
  f.depth = stereo ? static_cast<float>(p.z()) : -1.0f;
  kf->features.push_back(f);
  kf->descriptors.push_back(descriptor);
  kf->point_ids.push_back(kNoId);
}

// Keyframe a at the origin, b 0.4 m to its right (the epipolar lines are image rows), sharing
// 40 stereo points; then mono features without a point, made by `add_free`; b is mapped.
struct TwoKeyframes {
  StereoIntrinsics camera = Camera();
  Map map;
  Keyframe* a = nullptr;
  Keyframe* b = nullptr;

  template <typename AddFree>
  void Build(AddFree add_free) {
    std::lock_guard lock(map.mutex());
    auto a_owned = std::make_unique<Keyframe>();
    auto b_owned = std::make_unique<Keyframe>();
    b_owned->cam_from_world = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.4, 0, 0));
    std::vector<Eigen::Vector3d> shared;
    for (int i = 0; i < 40; ++i) {
      shared.emplace_back(-1.0 + 0.06 * i, -0.6 + 0.03 * (i % 7), 3.0 + 0.05 * (i % 5));
      AddFeature(a_owned.get(), camera, shared.back(), true, Descriptor(100 + i));
      AddFeature(b_owned.get(), camera, shared.back(), true, Descriptor(100 + i));
    }
    add_free(a_owned.get(), b_owned.get());
    a = map.AddKeyframe(std::move(a_owned), camera.width, camera.height);
    b = map.AddKeyframe(std::move(b_owned), camera.width, camera.height);
    for (int i = 0; i < 40; ++i) {
      MapPoint* p = map.AddPoint(shared[i], a, i);
      map.AddObservation(p, b, i);
      map.UpdatePointAppearance(p);
    }
    map.UpdateCovisibility(a);
  }

  void MapB() {
    LocalMapperOptions options;
    options.run_ba = false;
    LocalMapper mapper(camera, &map, nullptr, options);
    ASSERT_TRUE(mapper.Enqueue(b->id));
    mapper.ProcessPending();
  }

  // The point b's feature `feature` observes, nullptr when none.
  const MapPoint* PointOf(int feature) {
    std::lock_guard lock(map.mutex());
    return map.point(b->point_ids[feature]);
  }
};

TEST(LocalMapperTest, TriangulatesAnUnambiguousMonoFeature) {
  TwoKeyframes t;
  const Eigen::Vector3d x(0.2, 0.3, 2.0);
  t.Build([&](Keyframe* a, Keyframe* b) {
    AddFeature(a, t.camera, x, false, Flipped(Descriptor(1), 5));
    AddFeature(b, t.camera, x, false, Descriptor(1));
  });
  t.MapB();
  const MapPoint* p = t.PointOf(40);
  ASSERT_NE(p, nullptr);
  EXPECT_LT((p->position_world - x).norm(), 1e-3);
}

TEST(LocalMapperTest, DoesNotTriangulateWhenALookAlikeLiesOnTheEpipolarLine) {
  // Repetitive texture: on b's feature's epipolar line in a (the same row) lie the true match
  // and, 160 px away, a look-alike whose descriptor is even a little nearer. Taking the
  // nearest descriptor would put a point at 0.67 m where the truth is 2 m: no point is made.
  TwoKeyframes t;
  const Eigen::Vector3d x(0.2, 0.3, 2.0);
  const Eigen::Vector3d look_alike = Eigen::Vector3d(0.5, 0.15, 1.0) * (0.4 / 0.6);
  t.Build([&](Keyframe* a, Keyframe* b) {
    AddFeature(a, t.camera, x, false, Flipped(Descriptor(1), 12));
    AddFeature(a, t.camera, look_alike, false, Flipped(Descriptor(1), 10));
    AddFeature(b, t.camera, x, false, Descriptor(1));
  });
  ASSERT_NEAR(t.a->features[41].v, t.a->features[40].v, 1e-3);  // the same row of a
  t.MapB();
  EXPECT_EQ(t.PointOf(40), nullptr);
}

}  // namespace
}  // namespace fathom
