// MakeSyntheticBaProblem: a local-BA window of a camera walking down a corridor, with noisy
// starting values, stereo and monocular observations and gross outliers (tests, benchmark).
#pragma once

#include "slam/optimize/local_ba.h"

#include <cstdint>
#include <vector>

namespace fathom {

struct SyntheticBaOptions {
  int free_keyframes = 10;
  int fixed_keyframes = 20;  // the oldest ones, as the mapper's boundary
  int points = 1000;
  double keyframe_spacing_m = 0.25;
  // Each point is observed by 2..max_track consecutive visible keyframes: about 8.5 on average
  // with the defaults, as in the tunnel replay's windows (30 keyframes, ~1000 points, ~8500
  // observations).
  int max_track = 15;
  double stereo_fraction = 0.8;
  double outlier_fraction = 0.03;  // observations moved 25–45 px
  double pixel_sigma = 0.5;        // at level 0; level l has σ·1.2^l
  double pose_noise_m = 0.01;      // start of the free keyframes (per axis, and rad/5)
  double point_noise_m = 0.02;     // start of the points (per axis)
  uint32_t seed = 1;
};

struct SyntheticBaProblem {
  StereoIntrinsics camera;  // 752×480, fx 450, baseline 0.12 m
  std::vector<Rigid3d> truth_poses;
  std::vector<Eigen::Vector3d> truth_points;
  std::vector<BaKeyframe> keyframes;  // noisy start
  std::vector<BaPoint> points;        // noisy start
  std::vector<BaObservation> observations;
  std::vector<uint8_t> gross;  // per observation: a planted outlier
};

SyntheticBaProblem MakeSyntheticBaProblem(const SyntheticBaOptions& options = {});

}  // namespace fathom
