// Water: the under-water effects of a scene (caustics, fish, marine snow, colour loss) as the
// renderer needs them. Pure functions of the scene and the time, callable from any thread.
#pragma once

#include "drivers/virtual/scene.h"
#include "slam/base/rigid3.h"

#include <Eigen/Core>

#include <vector>

namespace fathom {

// A fish's body in the world at path time `t_s`.
Rigid3d WorldFromMover(const SceneMover& mover, double t_s);

// Adds `water.fish` fish to the scene (movers and their box-shaped, `texture`-painted pieces)
// crossing under the rig's path; the path must be valid (CameraPath::Build).
void AddFish(const SceneWater& water, int texture, Scene* scene);

// cos(x) to ~1e-3 for |x| < 1e6, with no libm call and no branch (it vectorises).
inline float FastCos(float x) {
  constexpr float kInvTwoPi = 0.159154943f, kTwoPi = 6.28318531f, kPi = 3.14159265f;
  const float k = x * kInvTwoPi + 0.25f;  // cos(x) = sin(x + π/2)
  const float n = static_cast<float>(static_cast<int>(k + (k >= 0.0f ? 0.5f : -0.5f)));
  const float r = (k - n) * kTwoPi;  // in [−π, π]
  const float abs_r = r < 0.0f ? -r : r;
  const float y = (4.0f / kPi) * r - (4.0f / (kPi * kPi)) * r * abs_r;
  const float abs_y = y < 0.0f ? -y : y;
  return 0.225f * (y * abs_y - y) + y;
}

// The caustics' light net: Gain(p, t) multiplies the radiance of the surface at world point p;
// its mean over the plane is 1, its peak (on the net's lines) 1 + water.caustics, and it is 1
// everywhere when water.caustics is 0.
class CausticsField {
 public:
  explicit CausticsField(const SceneWater& water);
  // Net brightness in [0, 1]: bright lines where three warped moving waves cancel.
  float Net(float x_m, float y_m, float t_s) const {
    const float u = x_m * inv_scale_, v = y_m * inv_scale_;
    const float wt = omega_ * t_s;
    const float wu = u + 0.9f * FastCos(0.7f * v + 1.3f * wt);
    const float wv = v + 0.9f * FastCos(0.6f * u - 1.1f * wt + 1.0f);
    const float w = FastCos(wu + wt) + FastCos(0.5f * wu + 0.866f * wv - 0.8f * wt) +
                    FastCos(-0.5f * wu + 0.866f * wv + 1.1f * wt + 2.0f);
    const float a = 1.0f - (w < 0.0f ? -w : w) * (1.0f / 1.2f);
    const float c = a > 0.0f ? a : 0.0f;
    return c * c * c;
  }
  float Gain(float x_m, float y_m, float z_m, float t_s) const {
    // The net is cast from above: a surface lower down sees it shifted a little.
    return 1.0f + scale_ * (Net(x_m + 0.25f * z_m, y_m + 0.15f * z_m, t_s) - mean_);
  }

 private:
  float inv_scale_, omega_;
  float mean_ = 0.0f, scale_ = 0.0f;  // Gain = 1 + scale·(Net − mean): mean 1, peak 1 + strength
};

// A marine snow particle seen from a camera: position in the camera frame and radiance (before
// the water between it and the camera).
struct SnowParticle {
  Eigen::Vector3f position_cam;
  float radiance;
};
// The particles within reach of a camera at `world_from_cam` at time `t_s` (world-fixed, so both
// cameras of the rig see the same ones; each drifts slowly inside its 0.15 m cell).
void MarineSnow(const SceneWater& water, float ambient, const Rigid3d& world_from_cam, double t_s,
                std::vector<SnowParticle>* particles);

}  // namespace fathom
