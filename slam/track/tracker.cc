// Tracker: motion-model and local-map projection search, pose optimisation, keyframe policy,
// reference-keyframe fallback and relocalisation.
#include "slam/track/tracker.h"

#include <Eigen/Eigenvalues>
#include <opencv2/calib3d.hpp>

#include <algorithm>
#include <cmath>

namespace fathom {

void Tracker::Frame::Reset(size_t n) {
  features.resize(n);
  descriptors.resize(n);
  match_id.assign(n, kNoId);
  match_world.resize(n);
  matched.assign(n, 0);
  match_distance.assign(n, 256);
  rejected.assign(n, 0);
}

Tracker::Tracker(const StereoIntrinsics& camera, double cx_offset_px, Map* map, LocalMapper* mapper,
                 SlamPublisher* publisher, const TrackerOptions& options)
    : camera_(camera),
      cx_offset_px_(cx_offset_px),
      map_(map),
      mapper_(mapper),
      publisher_(publisher),
      options_(options) {}

void Tracker::BuildFrame(const StereoFeatures& f, int64_t t_ns) {
  const int n = f.left.size();
  frame_.index = frame_count_;
  frame_.t_ns = t_ns;
  frame_.Reset(n);
  for (int i = 0; i < n; ++i) {
    const Keypoint& k = f.left.keypoints[i];
    MapFeature& m = frame_.features[i];
    m.u = k.x;
    m.v = k.y;
    m.level = k.level;
    const bool stereo = i < static_cast<int>(f.right_x.size()) && f.right_x[i] >= 0.0f &&
                        i < static_cast<int>(f.depth.size()) && f.depth[i] > 0.0f;
    m.right_u = stereo ? f.right_x[i] + static_cast<float>(cx_offset_px_) : -1.0f;
    m.depth = stereo ? f.depth[i] : -1.0f;
    if (stereo && m.u - m.right_u <= 0.0f) {
      m.right_u = -1.0f;
      m.depth = -1.0f;
    }
  }
  if (options_.reject_floating_points) DropFloatingStereo();
  near_limit_m_ = NearLimitM();
  std::copy(f.left.descriptors.begin(), f.left.descriptors.begin() + n, frame_.descriptors.begin());
  frame_.grid.Build(n, camera_.width, camera_.height, [this](int i) {
    return Eigen::Vector2f(frame_.features[i].u, frame_.features[i].v);
  });
}

float Tracker::NearLimitM() {
  if (options_.near_point_ratio <= 0.0f) return 0.0f;
  scratch_depths_.clear();
  for (const MapFeature& m : frame_.features) {
    if (m.depth > 0.0f) scratch_depths_.push_back(m.depth);
  }
  if (static_cast<int>(scratch_depths_.size()) < options_.near_min_stereo) return 0.0f;
  const size_t k = static_cast<size_t>(options_.far_depth_quantile *
                                       static_cast<float>(scratch_depths_.size() - 1));
  std::nth_element(scratch_depths_.begin(), scratch_depths_.begin() + k, scratch_depths_.end());
  return options_.near_point_ratio * scratch_depths_[k];
}

void Tracker::EraseNearPoints() {
  // Points in view nearer than the limit are in the water column: they may hold the pose while
  // in view (a particle barely moves in a second) but leave the map with the view.
  for (PointId id : visible_) {
    const MapPoint* p = map_->point(id);
    if (p != nullptr && (frame_.cam_from_world * p->position_world).z() < near_limit_m_) {
      near_points_.insert(id);
    }
  }
  for (auto it = near_points_.begin(); it != near_points_.end();) {
    const MapPoint* p = map_->point(*it);
    Eigen::Vector3d uvr;
    if (p != nullptr && camera_.Project(frame_.cam_from_world * p->position_world, &uvr) &&
        uvr.x() >= 0.0 && uvr.y() >= 0.0 && uvr.x() < camera_.width && uvr.y() < camera_.height) {
      ++it;  // still in the image
      continue;
    }
    if (p != nullptr) {
      map_->ErasePoint(*it);
      rejections_.erase(*it);
      ++stats_.near_points_erased;
    }
    it = near_points_.erase(it);
  }
}

void Tracker::EraseWaterColumnPoints() {
  std::lock_guard lock(map_->mutex());
  for (PointId id : near_points_) {
    if (map_->point(id) == nullptr) continue;
    map_->ErasePoint(id);
    rejections_.erase(id);
    ++stats_.near_points_erased;
  }
  near_points_.clear();
}

void Tracker::DropFloatingStereo() {
  // Stereo depths binned in 64 px cells; a feature is compared with the median of the 3×3 cells
  // around its own.
  constexpr int kCell = 64;
  const int cols = (camera_.width + kCell - 1) / kCell, rows = (camera_.height + kCell - 1) / kCell;
  if (cols <= 0 || rows <= 0) return;
  cell_depths_.resize(static_cast<size_t>(cols) * rows);
  for (auto& cell : cell_depths_) cell.clear();
  auto cell_of = [&](const MapFeature& m, int* c, int* r) {
    *c = std::clamp(static_cast<int>(m.u) / kCell, 0, cols - 1);
    *r = std::clamp(static_cast<int>(m.v) / kCell, 0, rows - 1);
  };
  for (const MapFeature& m : frame_.features) {
    if (m.depth <= 0.0f) continue;
    int c, r;
    cell_of(m, &c, &r);
    cell_depths_[static_cast<size_t>(r) * cols + c].push_back(m.depth);
  }
  std::vector<float>& around = scratch_depths_;
  for (MapFeature& m : frame_.features) {
    if (m.depth <= 0.0f) continue;
    int c, r;
    cell_of(m, &c, &r);
    around.clear();
    for (int y = std::max(0, r - 1); y <= std::min(rows - 1, r + 1); ++y) {
      for (int x = std::max(0, c - 1); x <= std::min(cols - 1, c + 1); ++x) {
        const auto& cell = cell_depths_[static_cast<size_t>(y) * cols + x];
        around.insert(around.end(), cell.begin(), cell.end());
      }
    }
    if (static_cast<int>(around.size()) < options_.floating_min_neighbours) continue;
    auto mid = around.begin() + around.size() / 2;
    std::nth_element(around.begin(), mid, around.end());
    if (m.depth < options_.floating_depth_ratio * *mid) {
      m.right_u = -1.0f;  // a particle (or a fish's edge) well in front of its surroundings
      m.depth = -1.0f;
      ++stats_.floating_stereo_dropped;
    }
  }
}

void Tracker::FollowMapCorrection(bool current_frame) {
  const uint64_t epoch = map_->correction_epoch();
  if (epoch == correction_epoch_) return;
  correction_epoch_ = epoch;
  if (state_ == TrackingState::kNotInitialized) return;
  const KeyframeId anchor = reference_kf_ != kNoId ? reference_kf_ : last_kf_;
  const Rigid3d new_from_old = map_->last_correction().Delta(anchor);
  const Rigid3d old_from_new = new_from_old.Inverse();
  auto move = [&](Frame* f) {
    f->cam_from_world = f->cam_from_world * old_from_new;
    for (size_t i = 0; i < f->match_world.size(); ++i) {
      if (f->matched[i]) f->match_world[i] = new_from_old * f->match_world[i];
    }
  };
  last_pose_ = last_pose_ * old_from_new;
  reference_pose_ = reference_pose_ * old_from_new;
  frames_since_correction_ = 0;
  rejections_.clear();
  if (revisit_seen_ns_ >= 0 && !revisit_released_) {
    revisit_released_ = true;  // the loop closer has joined the passes: the earlier one may join
    ++stats_.revisits_joined_after_loop;
  }
  move(&last_frame_);
  if (current_frame) move(&frame_);
}

float ConfidenceFromSigmas(double sigma_translation_m, double sigma_rotation_rad,
                           const TrackerOptions& options) {
  if (sigma_translation_m < 0.0 || sigma_rotation_rad < 0.0) return 0.0f;
  const double r = std::max(sigma_translation_m / options.confident_sigma_translation_m,
                            sigma_rotation_rad / options.confident_sigma_rotation_rad);
  return static_cast<float>(1.0 / (1.0 + r * r));
}

FrameReport Tracker::Track(const StereoFeatures& features, int64_t t_ns) {
  {
    std::lock_guard lock(map_->mutex());
    FollowMapCorrection(false);
  }
  BuildFrame(features, t_ns);
  ++stats_.frames;
  bool ok = false;
  bool recovered = false;
  bool keyframe = false;
  inliers_ = 0;
  sigma_translation_m_ = sigma_rotation_rad_ = -1.0;
  if (state_ == TrackingState::kNotInitialized) {
    ok = Initialize();
    keyframe = ok;
    if (ok) sigma_translation_m_ = sigma_rotation_rad_ = 0.0;  // the map's origin, by definition
  } else {
    ok = TrackOrRecover(&recovered);
    if (ok) {
      UpdateConfidence();
      // A change between low and high confidence: a wrong lock starting (its pose held by
      // look-alikes) or ending, or the pose coming back from a poorly constrained stretch. The
      // tracked pose is checked against the map by matching that owes nothing to it.
      const bool confident = confidence_ >= options_.min_confidence;
      if (!recovered && confident != last_confident_ && VerifyAgainstMap()) UpdateConfidence();
    }
    const bool confident = ok && confidence_ >= options_.min_confidence;
    stats_.low_confidence_frames += ok && !confident;
    // What the frame's final pose rejected, judged only when that pose is trusted.
    if (confident && options_.reject_moving_points) {
      std::lock_guard lock(map_->mutex());
      if (frames_since_correction_ >= options_.moving_hold_frames_after_correction) {
        EraseMovingPoints();
      } else {
        rejected_points_.clear();
      }
    }
    if (confident && near_limit_m_ > 0.0f) {
      std::lock_guard lock(map_->mutex());
      EraseNearPoints();
    }
    frames_since_correction_ = std::min(frames_since_correction_ + 1, 1 << 30);
    // A low-confidence frame makes no keyframe: its points would carry its pose's error.
    if (confident && NeedKeyframe()) {
      CreateKeyframe();
      keyframe = true;
    }
    if (ok) last_confident_ = confident;
  }
  UpdateState(ok, recovered, t_ns);
  FrameReport report = MakeReport(ok, keyframe, t_ns);
  if (ok) PrepareLastFrame();
  ++frame_count_;
  if (publisher_ != nullptr) publisher_->OnFrame(report);
  // report.points stays valid until the next Track call (TrackingPipeline documents it so):
  // fathomd and fathom replay read the tracked points after Process returns.
  return report;
}

bool Tracker::TrackOrRecover(bool* recovered) {
  bool ok = false;
  if (state_ == TrackingState::kTracking || state_ == TrackingState::kRelocalized) {
    const float radius_scale = frame_count_ - last_relocalization_frame_ < 3 ? 2.0f : 1.0f;
    ok = have_velocity_ && TrackMotionModel();
    if (ok) ok = TrackLocalMap(radius_scale);
    // A turn that starts or stops between two frames puts the constant-velocity prediction
    // degrees off: its search then finds a few look-alikes and the local map agrees with a
    // wrong pose (30-60 inliers where the last frame had 400). Such a frame is searched again
    // around the last pose, as when the motion model fails.
    const bool suspicious =
        ok && inliers_ < options_.min_inlier_fraction_of_last * static_cast<float>(last_inliers_);
    if (!ok || suspicious) {
      ++stats_.reference_fallbacks;
      ok = TrackReference(last_pose_) && TrackLocalMap(radius_scale);
    }
  }
  if (!ok) {
    ok = Relocalize();
    *recovered = ok;
    if (ok) {
      ++stats_.relocalizations;
      last_relocalization_frame_ = frame_count_;
    }
  }
  return ok;
}

void Tracker::UpdateConfidence() {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> translation(pose_covariance_.topLeftCorner<3, 3>(),
                                                             Eigen::EigenvaluesOnly);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> rotation(
      pose_covariance_.bottomRightCorner<3, 3>(), Eigen::EigenvaluesOnly);
  // The translational block of the left perturbation is the camera centre's covariance in the
  // camera's axes (c' − c = −Rᵀ·v to first order), so its largest eigenvalue is the centre's.
  sigma_translation_m_ = std::sqrt(std::max(0.0, translation.eigenvalues().maxCoeff()));
  sigma_rotation_rad_ = std::sqrt(std::max(0.0, rotation.eigenvalues().maxCoeff()));
  confidence_ = ConfidenceFromSigmas(sigma_translation_m_, sigma_rotation_rad_, options_);
}

void Tracker::UpdateState(bool ok, bool recovered, int64_t t_ns) {
  if (ok) {
    if (state_ == TrackingState::kTracking || state_ == TrackingState::kRelocalized) {
      velocity_ = frame_.cam_from_world * last_pose_.Inverse();
      velocity_dt_ns_ = t_ns - last_t_ns_;
      have_velocity_ = !recovered;
    }
    state_ = recovered ? TrackingState::kRelocalized : TrackingState::kTracking;
    if (recovered) global_relocalization_ = false;
    last_pose_ = frame_.cam_from_world;
    last_t_ns_ = t_ns;
    last_inliers_ = inliers_;
    lost_frames_ = 0;
    ++stats_.frames_tracked;
  } else if (state_ != TrackingState::kNotInitialized) {
    if (state_ != TrackingState::kLost) ++stats_.times_lost;
    state_ = TrackingState::kLost;
    have_velocity_ = false;
    ++lost_frames_;
  }
}

FrameReport Tracker::MakeReport(bool ok, bool keyframe, int64_t t_ns) {
  FrameReport report;
  report.frame_index = frame_count_;
  report.t_ns = t_ns;
  report.state = state_;
  report.cam_from_world = frame_.cam_from_world;
  report.num_features = static_cast<int>(frame_.features.size());
  for (const MapFeature& m : frame_.features) report.num_stereo += m.right_u >= 0.0f;
  report.num_inliers = inliers_;
  report.is_keyframe = keyframe;
  tracked_points_.clear();
  if (ok && reference_kf_ != kNoId) {
    std::lock_guard lock(map_->mutex());
    if (const Keyframe* ref = map_->keyframe(reference_kf_)) {
      report.reference_keyframe = ref->id;
      report.cam_from_reference = frame_.cam_from_world * ref->cam_from_world.Inverse();
    }
  }
  if (ok) {
    report.sigma_translation_m = sigma_translation_m_;
    report.sigma_rotation_rad = sigma_rotation_rad_;
    report.confidence = ConfidenceFromSigmas(sigma_translation_m_, sigma_rotation_rad_, options_);
    for (size_t i = 0; i < frame_.features.size(); ++i) {
      if (!frame_.matched[i] || frame_.match_id[i] == kNoId) continue;
      TrackedPoint t;
      t.u = frame_.features[i].u;
      t.v = frame_.features[i].v;
      t.depth_m = static_cast<float>((frame_.cam_from_world * frame_.match_world[i]).z());
      t.id = frame_.match_id[i];
      tracked_points_.push_back(t);
    }
  }
  report.points = &tracked_points_;
  return report;
}

void Tracker::Reset() {
  ResetToLoadedMap(Rigid3d());
  state_ = TrackingState::kNotInitialized;
  global_relocalization_ = false;
  last_relocalization_frame_ = -1000;
}

void Tracker::ResetToLoadedMap(const Rigid3d& hint) {
  near_points_.clear();
  state_ = TrackingState::kLost;
  have_velocity_ = false;
  velocity_ = Rigid3d();
  lost_frames_ = 0;
  last_pose_ = hint;
  reference_kf_ = last_kf_ = kNoId;
  reference_tracked_ = 0;
  local_points_.clear();
  local_keyframes_.clear();
  nearby_keyframes_.clear();
  revisit_seen_ns_ = revisit_last_ns_ = -1;
  revisit_released_ = false;
  odometer_started_ = false;
  keyframe_odometer_m_.clear();
  last_frame_.Reset(0);
  global_relocalization_ = true;
  global_cursor_ = 0;
}

bool Tracker::Initialize() {
  int stereo = 0;
  for (const MapFeature& m : frame_.features) stereo += m.right_u >= 0.0f;
  if (stereo < options_.min_init_stereo) return false;
  frame_.cam_from_world = initial_pose_;
  {
    std::lock_guard lock(map_->mutex());
    auto kf = std::make_unique<Keyframe>();
    kf->t_ns = frame_.t_ns;
    kf->frame_index = frame_.index;
    kf->cam_from_world = frame_.cam_from_world;
    kf->features = frame_.features;
    kf->descriptors = frame_.descriptors;
    Keyframe* k = map_->AddKeyframe(std::move(kf), camera_.width, camera_.height);
    AdvanceOdometer(*k);
    const Rigid3d world_from_cam = k->cam_from_world.Inverse();
    for (size_t i = 0; i < frame_.features.size(); ++i) {
      const MapFeature& m = frame_.features[i];
      Eigen::Vector3d p;
      if (m.right_u < 0.0f || !camera_.Triangulate(m.u, m.v, m.right_u, &p)) continue;
      MapPoint* point = map_->AddPoint(world_from_cam * p, k, static_cast<int>(i));
      frame_.match_id[i] = point->id;
      frame_.match_world[i] = point->position_world;
      frame_.matched[i] = 1;
    }
    reference_kf_ = last_kf_ = k->id;
    reference_pose_ = k->cam_from_world;
    reference_frame_index_ = k->frame_index;
    reference_tracked_ = k->NumPoints();
    velocity_ = Rigid3d();
    velocity_dt_ns_ = 0;
    have_velocity_ = true;
    inliers_ = reference_tracked_;
    if (mapper_ != nullptr) mapper_->Enqueue(k->id);
  }
  ++stats_.keyframes_created;
  return true;
}

int Tracker::ProjectSearch(const Eigen::Vector3d& p_world, const OrbDescriptor& d, int level_lo,
                           int level_hi, float radius, bool ratio_test, int* distance) {
  ProjectionSearchOptions search;
  search.level_lo = level_lo;
  search.level_hi = level_hi;
  search.radius_px = radius;
  search.max_hamming = options_.max_hamming;
  search.ratio = ratio_test ? options_.ratio : 0.0f;
  search.min_depth_m = 0.05;
  return SearchByProjection(camera_, frame_.cam_from_world, p_world, d, FrameView(), search,
                            &candidates_, distance);
}

int Tracker::MatchLastFrame(float radius) {
  int count = 0;
  for (size_t i = 0; i < last_frame_.features.size(); ++i) {
    if (!last_frame_.matched[i]) continue;
    const int level = last_frame_.features[i].level;
    const float r = radius * map_->LevelScale(level);
    int dist = 256;
    const int idx = ProjectSearch(last_frame_.match_world[i], last_frame_.descriptors[i], level - 1,
                                  level + 1, r, false, &dist);
    if (idx < 0) continue;
    frame_.matched[idx] = 1;
    frame_.match_id[idx] = last_frame_.match_id[i];
    frame_.match_world[idx] = last_frame_.match_world[i];
    frame_.match_distance[idx] = dist;
    ++count;
  }
  return count;
}

int Tracker::Optimize(PoseOptimizerResult* result) {
  observations_.clear();
  observation_feature_.clear();
  for (size_t i = 0; i < frame_.features.size(); ++i) {
    if (!frame_.matched[i]) continue;
    const MapFeature& m = frame_.features[i];
    PoseObservation o;
    o.point_world = frame_.match_world[i];
    o.pixel = Eigen::Vector2d(m.u, m.v);
    o.right_u = m.right_u;
    // The map's noise model: its χ² gates and Huber threshold are 95 % quantiles of the noise.
    o.information = map_->LevelInformation(m.level);
    observations_.push_back(o);
    observation_feature_.push_back(static_cast<int>(i));
  }
  Rigid3d pose = frame_.cam_from_world;
  rejected_points_.clear();  // only the frame's last optimisation counts
  *result = OptimizePose(camera_, observations_, &pose, &is_outlier_, options_.pose);
  if (!result->valid) return 0;
  frame_.cam_from_world = pose;
  pose_covariance_ = result->covariance;
  int map_inliers = 0;
  for (size_t k = 0; k < observations_.size(); ++k) {
    const int i = observation_feature_[k];
    if (is_outlier_[k]) {
      if (frame_.match_id[i] != kNoId) rejected_points_.push_back(frame_.match_id[i]);
      frame_.rejected[i] = 1;
      frame_.matched[i] = 0;
      frame_.match_id[i] = kNoId;
    } else if (frame_.match_id[i] != kNoId) {
      ++map_inliers;
    }
  }
  return map_inliers;
}

Rigid3d Tracker::PredictPose(int64_t t_ns) const {
  // The velocity spans velocity_dt_ns_; after dropped frames (live, under load) the frame is
  // further on: the twist is scaled by the interval. Within 5 % (timestamp jitter, and every
  // replay of a fixed-rate dataset) the velocity is used as it is.
  const int64_t dt = t_ns - last_t_ns_;
  if (velocity_dt_ns_ <= 0 || dt <= 0 || std::abs(dt - velocity_dt_ns_) * 20 <= velocity_dt_ns_) {
    return velocity_ * last_pose_;
  }
  const double ratio = std::min(static_cast<double>(dt) / velocity_dt_ns_, 10.0);
  return Rigid3d::Exp(ratio * velocity_.Log()) * last_pose_;
}

bool Tracker::TrackMotionModel() {
  frame_.cam_from_world = PredictPose(frame_.t_ns);
  int n = MatchLastFrame(options_.motion_radius_px);
  if (n < options_.min_matches_motion) {
    std::fill(frame_.matched.begin(), frame_.matched.end(), 0);
    std::fill(frame_.match_id.begin(), frame_.match_id.end(), kNoId);
    n = MatchLastFrame(2.0f * options_.motion_radius_px);
  }
  if (n < options_.min_matches_motion) return false;
  PoseOptimizerResult result;
  const int map_inliers = Optimize(&result);
  return result.valid && map_inliers >= 10;
}

int Tracker::MatchBruteForce(const Keyframe& kf) {
  DescriptorMatchOptions match;
  match.max_hamming = options_.max_hamming_strict;
  match.ratio = 0.75f;
  match.max_level_difference = 2;
  matches_.clear();
  MatchKeyframeToFrame(kf, FrameView(), match, &matches_, &candidates_);
  int count = 0;
  for (const FeatureMatch& m : matches_) {
    const MapPoint* p = map_->point(kf.point_ids[m.train]);
    if (p == nullptr) continue;
    frame_.matched[m.query] = 1;
    frame_.match_id[m.query] = p->id;
    frame_.match_world[m.query] = p->position_world;
    frame_.match_distance[m.query] = m.distance;
    ++count;
  }
  return count;
}

bool Tracker::TrackReference(const Rigid3d& start) {
  frame_.cam_from_world = start;
  std::fill(frame_.matched.begin(), frame_.matched.end(), 0);
  std::fill(frame_.match_id.begin(), frame_.match_id.end(), kNoId);
  int n = 0;
  {
    std::lock_guard lock(map_->mutex());
    Keyframe* kf = map_->keyframe(reference_kf_);
    if (kf == nullptr) kf = map_->keyframe(last_kf_);
    if (kf == nullptr) return false;
    for (size_t j = 0; j < kf->point_ids.size(); ++j) {
      const MapPoint* p = kf->point_ids[j] == kNoId ? nullptr : map_->point(kf->point_ids[j]);
      if (p == nullptr) continue;
      const int level = kf->features[j].level;
      int dist = 256;
      const int idx =
          ProjectSearch(p->position_world, kf->descriptors[j], level - 2, level + 2,
                        options_.reference_radius_px * map_->LevelScale(level), true, &dist);
      if (idx < 0) continue;
      frame_.matched[idx] = 1;
      frame_.match_id[idx] = p->id;
      frame_.match_world[idx] = p->position_world;
      ++n;
    }
    if (n < 15) {
      std::fill(frame_.matched.begin(), frame_.matched.end(), 0);
      std::fill(frame_.match_id.begin(), frame_.match_id.end(), kNoId);
      n = MatchBruteForce(*kf);
    }
  }
  if (n < 15) return false;
  PoseOptimizerResult result;
  const int map_inliers = Optimize(&result);
  return result.valid && map_inliers >= 10;
}

bool Tracker::Relocalize() {
  std::vector<KeyframeId> candidates;
  RelocalizationCandidates(&candidates);
  for (KeyframeId id : candidates) {
    if (TryCandidate(id)) return true;
  }
  return false;
}

void Tracker::RelocalizationCandidates(std::vector<KeyframeId>* candidates) {
  // The cheap first source: the reference keyframe, its covisible neighbours, and the
  // keyframes whose centres lie nearest the last trusted pose (a linear scan, only while lost).
  auto add = [candidates](KeyframeId id) {
    if (std::find(candidates->begin(), candidates->end(), id) == candidates->end()) {
      candidates->push_back(id);
    }
  };
  // Without a place index, a rig lost for a while (not after a map load, which sweeps with the
  // full count besides) gives half the nearest candidates to a sweep, so a lost frame costs
  // what it did.
  const bool sweep_lost = place_index_ == nullptr && !global_relocalization_ &&
                          lost_frames_ >= options_.lost_frames_before_sweep;
  const bool sweep = place_index_ == nullptr && (global_relocalization_ || sweep_lost);
  {
    std::lock_guard lock(map_->mutex());
    if (Keyframe* ref = map_->keyframe(reference_kf_)) {
      candidates->push_back(ref->id);
      map_->BestCovisible(*ref, options_.relocalization_candidates / 2, &scratch_keyframes_);
      for (Keyframe* k : scratch_keyframes_) candidates->push_back(k->id);
    }
    const Eigen::Vector3d centre = last_pose_.Inverse().translation();
    std::vector<std::pair<double, KeyframeId>> by_distance;
    for (const auto& [id, kf] : map_->keyframes()) {
      by_distance.emplace_back((kf->Centre() - centre).squaredNorm(), id);
    }
    const int nearest = sweep_lost ? (options_.relocalization_candidates + 1) / 2
                                   : options_.relocalization_candidates;
    const int swept = sweep_lost ? options_.relocalization_candidates - nearest
                                 : options_.relocalization_candidates;
    const size_t n = std::min<size_t>(by_distance.size(), nearest);
    std::partial_sort(by_distance.begin(), by_distance.begin() + n, by_distance.end());
    for (size_t i = 0; i < n; ++i) add(by_distance[i].second);
    if (sweep && by_distance.size() > n) {
      // After a map load the hint may lie anywhere in that map, and a rig lost for a while may
      // be anywhere in its own: sweep it, a few per frame.
      std::sort(by_distance.begin(), by_distance.end(),
                [](const auto& a, const auto& b) { return a.second < b.second; });
      for (int i = 0; i < swept; ++i)
        add(by_distance[global_cursor_++ % by_distance.size()].second);
    }
  }
  // Anywhere in the map: the keyframes that look most like this frame (the index locks
  // itself; keyframes it names may have been culled since, TryCandidate skips those).
  if (place_index_ != nullptr && !frame_.descriptors.empty()) {
    place_index_->Query(frame_.descriptors, options_.place_candidates, &places_);
    for (const PlaceCandidate& p : places_) {
      const size_t before = candidates->size();
      add(p.keyframe_id);
      stats_.place_candidates_tried += candidates->size() > before;
    }
  }
}

bool Tracker::TryCandidate(KeyframeId id) {
  std::fill(frame_.matched.begin(), frame_.matched.end(), 0);
  std::fill(frame_.match_id.begin(), frame_.match_id.end(), kNoId);
  int n = 0;
  {
    std::lock_guard lock(map_->mutex());
    Keyframe* kf = map_->keyframe(id);
    if (kf == nullptr) return false;
    n = MatchBruteForce(*kf);
  }
  if (n < 15) return false;
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
  for (size_t i = 0; i < frame_.features.size(); ++i) {
    if (!frame_.matched[i]) continue;
    object.emplace_back(frame_.match_world[i].x(), frame_.match_world[i].y(),
                        frame_.match_world[i].z());
    image.emplace_back(frame_.features[i].u, frame_.features[i].v);
  }
  const cv::Matx33d k(camera_.fx, 0, camera_.cx, 0, camera_.fy, camera_.cy, 0, 0, 1);
  cv::Mat rvec, tvec;
  std::vector<int> inliers;
  if (!cv::solvePnPRansac(object, image, k, cv::noArray(), rvec, tvec, false, 200, 4.0f, 0.99,
                          inliers, cv::SOLVEPNP_EPNP) ||
      inliers.size() < 12) {
    return false;
  }
  cv::Mat r;
  cv::Rodrigues(rvec, r);
  Eigen::Matrix3d rotation;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) rotation(a, b) = r.at<double>(a, b);
  }
  frame_.cam_from_world = Rigid3d(
      rotation, Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
  PoseOptimizerResult result;
  if (Optimize(&result) < 15 || !result.valid) return false;
  const KeyframeId saved = reference_kf_;
  reference_kf_ = id;
  if (TrackLocalMap(2.0f) && inliers_ >= options_.min_inliers_relocalized) return true;
  reference_kf_ = saved;
  return false;
}

void Tracker::SaveTrackedFrame(TrackedFrame* s) const {
  s->cam_from_world = frame_.cam_from_world;
  s->match_id = frame_.match_id;
  s->match_world = frame_.match_world;
  s->matched = frame_.matched;
  s->match_distance = frame_.match_distance;
  s->inliers = inliers_;
  s->reference_kf = reference_kf_;
  s->reference_pose = reference_pose_;
  s->reference_tracked = reference_tracked_;
  s->reference_frame_index = reference_frame_index_;
  s->covariance = pose_covariance_;
}

void Tracker::RestoreTrackedFrame(const TrackedFrame& s) {
  frame_.cam_from_world = s.cam_from_world;
  frame_.match_id = s.match_id;
  frame_.match_world = s.match_world;
  frame_.matched = s.matched;
  frame_.match_distance = s.match_distance;
  inliers_ = s.inliers;
  reference_kf_ = s.reference_kf;
  reference_pose_ = s.reference_pose;
  reference_tracked_ = s.reference_tracked;
  reference_frame_index_ = s.reference_frame_index;
  pose_covariance_ = s.covariance;
}

bool Tracker::VerifyAgainstMap() {
  ++stats_.verifications;
  std::vector<KeyframeId> candidates;
  {
    std::lock_guard lock(map_->mutex());
    if (Keyframe* ref = map_->keyframe(reference_kf_)) {
      candidates.push_back(ref->id);
      map_->BestCovisible(*ref, options_.verification_candidates - 1, &scratch_keyframes_);
      for (Keyframe* k : scratch_keyframes_) candidates.push_back(k->id);
    }
  }
  // Second source (to come, loop closing): the place index's candidates for this frame.
  SaveTrackedFrame(&verify_saved_);
  const float needed = options_.verification_min_gain * static_cast<float>(verify_saved_.inliers);
  for (KeyframeId id : candidates) {
    if (TryCandidate(id) && static_cast<float>(inliers_) >= needed) {
      ++stats_.verification_corrections;
      return true;
    }
  }
  RestoreTrackedFrame(verify_saved_);
  return false;
}

void Tracker::UpdateLocalMap() {
  // MapPoint::last_frame_seen dedups the local map. It takes a stamp per call, not the frame
  // index: a frame searched twice (the reference fallback, relocalisation's candidates, a
  // verification) would otherwise find every point of its first local map marked, and search
  // its second against what is left.
  const int64_t stamp = ++local_map_stamp_;
  // Keyframes sharing the frame's matched points, by count; then their best neighbours.
  std::vector<std::pair<int, KeyframeId>> counts;
  for (size_t i = 0; i < frame_.features.size(); ++i) {
    if (!frame_.matched[i] || frame_.match_id[i] == kNoId) continue;
    MapPoint* p = map_->point(frame_.match_id[i]);
    if (p == nullptr) {
      frame_.matched[i] = 0;
      frame_.match_id[i] = kNoId;
      continue;
    }
    p->last_frame_seen = stamp;  // already matched: not searched again
    frame_.match_world[i] = p->position_world;
    for (const auto& o : p->observations) {
      auto it = std::find_if(counts.begin(), counts.end(),
                             [&](const auto& c) { return c.second == o.first; });
      if (it == counts.end()) {
        counts.emplace_back(1, o.first);
      } else {
        ++it->first;
      }
    }
  }
  std::sort(counts.begin(), counts.end(), std::greater<>());
  local_keyframes_.clear();
  const size_t direct = std::min<size_t>(counts.size(), options_.max_local_keyframes * 3 / 4);
  for (size_t i = 0; i < direct; ++i) local_keyframes_.push_back(counts[i].second);
  if (!counts.empty()) reference_kf_ = counts.front().second;
  if (local_keyframes_.empty() && map_->keyframe(reference_kf_) != nullptr) {
    local_keyframes_.push_back(reference_kf_);
  }
  for (size_t i = 0;
       i < direct && local_keyframes_.size() < static_cast<size_t>(options_.max_local_keyframes);
       ++i) {
    Keyframe* kf = map_->keyframe(counts[i].second);
    if (kf == nullptr) continue;
    map_->BestCovisible(*kf, 5, &scratch_keyframes_);
    for (Keyframe* n : scratch_keyframes_) {
      if (std::find(local_keyframes_.begin(), local_keyframes_.end(), n->id) ==
          local_keyframes_.end()) {
        local_keyframes_.push_back(n->id);
        if (local_keyframes_.size() >= static_cast<size_t>(options_.max_local_keyframes)) break;
      }
    }
  }
  AddNearbyKeyframes();
  local_points_.clear();
  for (KeyframeId id : local_keyframes_) {
    Keyframe* kf = map_->keyframe(id);
    if (kf == nullptr) continue;
    for (PointId pid : kf->point_ids) {
      if (pid == kNoId) continue;
      MapPoint* p = map_->point(pid);
      if (p == nullptr || p->last_frame_seen == stamp) continue;
      p->last_frame_seen = stamp;
      local_points_.push_back(LocalPoint{p->id, p->position_world, p->normal, p->min_distance_m,
                                         p->max_distance_m, p->descriptor});
      if (local_points_.size() >= static_cast<size_t>(options_.max_local_points)) return;
    }
  }
}

void Tracker::AddNearbyKeyframes() {
  // Keyframes near the current pose that the covisibility graph does not link (an area mapped
  // on an earlier pass): their points join the local map, so revisits re-use the map instead
  // of duplicating it. The scan over keyframe centres runs every few frames only.
  if (frame_.index % options_.nearby_scan_interval == 0) {
    nearby_keyframes_.clear();
    const Rigid3d world_from_cam = frame_.cam_from_world.Inverse();
    const Eigen::Vector3d centre = world_from_cam.translation();
    const Eigen::Vector3d axis = world_from_cam.rotation() * Eigen::Vector3d::UnitZ();
    const double r2 = options_.nearby_radius_m * options_.nearby_radius_m;
    for (const auto& [id, kf] : map_->keyframes()) {
      // Only keyframes the covisibility graph did not bring: on a revisit the keyframes just
      // made are the nearest, and if they filled the list the earlier pass's keyframes would
      // never join, so the tracker would map a new layer on every lap.
      if (std::find(local_keyframes_.begin(), local_keyframes_.end(), id) !=
          local_keyframes_.end()) {
        continue;
      }
      const Rigid3d kf_world_from_cam = kf->cam_from_world.Inverse();
      const double d2 = (kf_world_from_cam.translation() - centre).squaredNorm();
      if (d2 > r2) continue;
      if ((kf_world_from_cam.rotation() * Eigen::Vector3d::UnitZ()).dot(axis) < 0.5) continue;
      nearby_keyframes_.emplace_back(d2, id);
    }
    const size_t n = std::min<size_t>(nearby_keyframes_.size(), options_.max_nearby_keyframes * 4);
    std::partial_sort(nearby_keyframes_.begin(), nearby_keyframes_.begin() + n,
                      nearby_keyframes_.end());
    nearby_keyframes_.resize(n);
  }
  if (revisit_seen_ns_ >= 0) {
    // Still on the revisit while covisibility brings the earlier pass (after it joined).
    for (KeyframeId id : local_keyframes_) {
      const Keyframe* kf = map_->keyframe(id);
      if (kf != nullptr && IsEarlierPass(*kf)) {
        revisit_last_ns_ = frame_.t_ns;
        break;
      }
    }
  }
  int added = 0;
  for (const auto& [d2, id] : nearby_keyframes_) {
    if (added >= options_.max_nearby_keyframes) break;
    if (std::find(local_keyframes_.begin(), local_keyframes_.end(), id) != local_keyframes_.end()) {
      continue;
    }
    const Keyframe* kf = map_->keyframe(id);
    if (kf == nullptr || !RevisitMayJoin(*kf)) continue;
    local_keyframes_.push_back(id);
    ++added;
  }
}

bool Tracker::RevisitMayJoin(const Keyframe& kf) {
  if (options_.revisit_defer_s <= 0.0 || !IsEarlierPass(kf)) return true;
  const int64_t defer_ns = static_cast<int64_t>(options_.revisit_defer_s * 1e9);
  // A revisit ends when no earlier pass has been near for the delay; the next one is
  // deferred again.
  if (revisit_seen_ns_ >= 0 && frame_.t_ns - revisit_last_ns_ > defer_ns) {
    revisit_seen_ns_ = -1;
    revisit_released_ = false;
  }
  revisit_last_ns_ = frame_.t_ns;
  if (revisit_seen_ns_ < 0) {
    revisit_seen_ns_ = frame_.t_ns;
    ++stats_.revisits_deferred;
  }
  return revisit_released_ || frame_.t_ns - revisit_seen_ns_ >= defer_ns;
}

bool Tracker::IsEarlierPass(const Keyframe& kf) const {
  const auto it = keyframe_odometer_m_.find(kf.id);
  if (it == keyframe_odometer_m_.end()) return true;  // loaded with the map
  const double now_m =
      odometer_m_ + (frame_.cam_from_world.Inverse().translation() - odometer_centre_).norm();
  return now_m - it->second > options_.revisit_min_path_m;
}

void Tracker::AdvanceOdometer(const Keyframe& kf) {
  const Eigen::Vector3d centre = kf.Centre();
  if (odometer_started_) odometer_m_ += (centre - odometer_centre_).norm();
  odometer_centre_ = centre;
  odometer_started_ = true;
  keyframe_odometer_m_[kf.id] = odometer_m_;
  // Forget culled keyframes now and then (bounded by the map's size).
  if (keyframe_odometer_m_.size() > 2 * map_->NumKeyframes() + 1024) {
    for (auto i = keyframe_odometer_m_.begin(); i != keyframe_odometer_m_.end();) {
      i = map_->keyframe(i->first) == nullptr ? keyframe_odometer_m_.erase(i) : std::next(i);
    }
  }
}

int Tracker::SearchLocalPoints(float radius_scale) {
  const Rigid3d world_from_cam = frame_.cam_from_world.Inverse();
  const Eigen::Vector3d centre = world_from_cam.translation();
  const float log_scale = std::log(map_->options().scale_factor);
  const int max_level = map_->options().num_levels - 1;
  int count = 0;
  candidates_.reserve(64);
  visible_.clear();
  for (const LocalPoint& lp : local_points_) {
    const Eigen::Vector3d ray = lp.position - centre;
    const double dist = ray.norm();
    if (dist < 0.8 * lp.min_distance || dist > 1.2 * lp.max_distance) continue;
    const double view_cos = ray.dot(lp.normal) / dist;
    if (view_cos < 0.5) continue;
    const Eigen::Vector3d p = frame_.cam_from_world * lp.position;
    if (p.z() <= 0.05) continue;
    Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
    camera_.Project(p, &uvr);
    if (!camera_.InImage(uvr.x(), uvr.y())) continue;
    visible_.push_back(lp.id);
    int level = static_cast<int>(std::ceil(std::log(lp.max_distance / dist) / log_scale));
    level = std::clamp(level, 0, max_level);
    const float r = options_.local_radius_px * (view_cos > 0.998 ? 1.0f : 1.6f) *
                    map_->LevelScale(level) * radius_scale;
    int d = 256;
    const int idx = ProjectSearch(lp.position, lp.descriptor, level - 1, level, r, true, &d);
    if (idx < 0) continue;
    frame_.matched[idx] = 1;
    frame_.match_id[idx] = lp.id;
    frame_.match_world[idx] = lp.position;
    frame_.match_distance[idx] = d;
    ++count;
  }
  return count;
}

bool Tracker::TrackLocalMap(float radius_scale) {
  {
    std::lock_guard lock(map_->mutex());
    UpdateLocalMap();
  }
  SearchLocalPoints(radius_scale);
  // The last frame's temporary stereo points (PrepareLastFrame) carry that frame's pose error
  // into this one: a random walk that shows as scale and drift (tests/slam/README.md, "Scale
  // error"). Where the map alone holds the pose, they sit out the final optimisation.
  int map_matches = 0;
  for (size_t i = 0; i < frame_.features.size(); ++i) {
    map_matches += frame_.matched[i] && frame_.match_id[i] != kNoId;
  }
  if (map_matches >= options_.min_map_matches_without_temporary) {
    for (size_t i = 0; i < frame_.features.size(); ++i) {
      if (frame_.match_id[i] == kNoId) frame_.matched[i] = 0;
    }
  }
  PoseOptimizerResult result;
  const int map_inliers = Optimize(&result);
  inliers_ = map_inliers;
  {
    std::lock_guard lock(map_->mutex());
    for (PointId id : visible_) {
      if (MapPoint* p = map_->point(id)) ++p->visible;
    }
    for (size_t i = 0; i < frame_.features.size(); ++i) {
      if (!frame_.matched[i] || frame_.match_id[i] == kNoId) continue;
      if (MapPoint* p = map_->point(frame_.match_id[i])) {
        ++p->found;
        p->last_frame_matched = frame_.index;
      }
    }
    if (Keyframe* ref = map_->keyframe(reference_kf_)) {
      reference_pose_ = ref->cam_from_world;
      reference_frame_index_ = ref->frame_index;
      const int min_obs = map_->NumKeyframes() > 2 ? 2 : 1;
      reference_tracked_ = 0;
      for (PointId id : ref->point_ids) {
        const MapPoint* p = id == kNoId ? nullptr : map_->point(id);
        reference_tracked_ += p != nullptr && static_cast<int>(p->observations.size()) >= min_obs;
      }
    }
  }
  const int needed = frame_count_ - last_relocalization_frame_ < 3
                         ? options_.min_inliers_relocalized
                         : options_.min_inliers;
  return result.valid && map_inliers >= needed;
}

void Tracker::EraseMovingPoints() {
  // The points rejected this frame (each once, however many optimisations rejected it).
  std::sort(rejected_points_.begin(), rejected_points_.end());
  rejected_points_.erase(std::unique(rejected_points_.begin(), rejected_points_.end()),
                         rejected_points_.end());
  for (PointId id : rejected_points_) {
    MapPoint* p = map_->point(id);
    if (p == nullptr) continue;
    const int rejections = ++rejections_[id];
    if (rejections >= options_.moving_outlier_frames && 3 * rejections > p->found) {
      map_->ErasePoint(id);
      rejections_.erase(id);
      ++stats_.moving_points_erased;
    }
  }
  rejected_points_.clear();
  for (PointId id : visible_) {
    const MapPoint* p = map_->point(id);
    if (p == nullptr || p->visible < options_.stale_min_visible ||
        p->FoundRatio() >= options_.stale_max_found_ratio) {
      continue;
    }
    map_->ErasePoint(id);
    rejections_.erase(id);
    ++stats_.stale_points_erased;
  }
  // Forget the counts of points the mapper erased meanwhile (bounded by the map's size).
  if (rejections_.size() > 4 * map_->NumPoints() + 1024) {
    for (auto it = rejections_.begin(); it != rejections_.end();) {
      it = map_->point(it->first) == nullptr ? rejections_.erase(it) : std::next(it);
    }
  }
}

bool Tracker::NeedKeyframe() const {
  if (mapper_ != nullptr && mapper_->QueueSize() + 1 >= 3) return false;
  const Rigid3d motion = frame_.cam_from_world * reference_pose_.Inverse();
  if (motion.translation().norm() < options_.keyframe_min_translation_m &&
      motion.AngleRad() < options_.keyframe_min_rotation_rad) {
    return false;
  }
  int tracked_close = 0, untracked_close = 0;
  for (size_t i = 0; i < frame_.features.size(); ++i) {
    const MapFeature& m = frame_.features[i];
    if (m.depth <= 0.0f || m.depth > options_.close_depth_m) continue;
    if (frame_.matched[i] && frame_.match_id[i] != kNoId) {
      ++tracked_close;
    } else {
      ++untracked_close;
    }
  }
  const bool need_close = tracked_close < options_.keyframe_min_tracked_close &&
                          untracked_close > options_.keyframe_min_untracked_close;
  const bool revisit = frame_.index - reference_frame_index_ > options_.revisit_age_frames;
  // While local mapping is busy (a keyframe queued or in work) only a larger loss of tracked
  // points makes a keyframe: ORB-SLAM's "the mapper accepts keyframes" rule, as a lower ratio.
  const bool mapping_busy = mapper_ != nullptr && !mapper_->Idle();
  const float ratio =
      std::min(revisit ? options_.keyframe_tracked_ratio_revisit : options_.keyframe_tracked_ratio,
               mapping_busy ? options_.keyframe_tracked_ratio_mapping_busy : 1.0f);
  const bool few_tracked = inliers_ < ratio * reference_tracked_;
  return (few_tracked || need_close) && inliers_ > 15;
}

void Tracker::CreateKeyframe() {
  std::lock_guard lock(map_->mutex());
  // A correction applied while this frame was tracked: the frame joins the corrected world
  // before it becomes a keyframe of it.
  FollowMapCorrection(true);
  auto owned = std::make_unique<Keyframe>();
  owned->t_ns = frame_.t_ns;
  owned->frame_index = frame_.index;
  owned->cam_from_world = frame_.cam_from_world;
  owned->features = frame_.features;
  owned->descriptors = frame_.descriptors;
  owned->point_ids.assign(frame_.features.size(), kNoId);
  for (size_t i = 0; i < frame_.features.size(); ++i) {
    if (frame_.matched[i] && frame_.match_id[i] != kNoId &&
        map_->point(frame_.match_id[i]) != nullptr) {
      owned->point_ids[i] = frame_.match_id[i];
    }
  }
  Keyframe* kf = map_->AddKeyframe(std::move(owned), camera_.width, camera_.height);
  AdvanceOdometer(*kf);
  // New stereo points, closest first: all close ones, and at least new_points_per_keyframe.
  std::vector<std::pair<float, int>> by_depth;
  for (size_t i = 0; i < kf->features.size(); ++i) {
    if (kf->features[i].right_u >= 0.0f && kf->point_ids[i] == kNoId) {
      by_depth.emplace_back(kf->features[i].depth, static_cast<int>(i));
    }
  }
  std::sort(by_depth.begin(), by_depth.end());
  const Rigid3d world_from_cam = kf->cam_from_world.Inverse();
  int created = 0;
  for (const auto& [depth, i] : by_depth) {
    if (depth > options_.close_depth_m && created >= options_.new_points_per_keyframe) break;
    // A feature whose match the pose rejected is on something that moves (or a mismatch).
    if (options_.reject_moving_points && frame_.rejected[i]) continue;
    const MapFeature& m = kf->features[i];
    Eigen::Vector3d p;
    if (!camera_.Triangulate(m.u, m.v, m.right_u, &p)) continue;
    MapPoint* point = map_->AddPoint(world_from_cam * p, kf, i);
    frame_.matched[i] = 1;
    frame_.match_id[i] = point->id;
    frame_.match_world[i] = point->position_world;
    ++created;
  }
  reference_kf_ = last_kf_ = kf->id;
  reference_pose_ = kf->cam_from_world;
  reference_frame_index_ = kf->frame_index;
  reference_tracked_ = kf->NumPoints();
  ++stats_.keyframes_created;
  if (mapper_ != nullptr) mapper_->Enqueue(kf->id);
}

void Tracker::PrepareLastFrame() {
  // Close stereo features without a map point become temporary points for the next frame's
  // motion-model search (visual odometry through sparse map regions, as ORB-SLAM does).
  const Rigid3d world_from_cam = frame_.cam_from_world.Inverse();
  for (size_t i = 0; i < frame_.features.size(); ++i) {
    if (frame_.matched[i]) continue;
    const MapFeature& m = frame_.features[i];
    if (m.right_u < 0.0f || m.depth > options_.close_depth_m) continue;
    Eigen::Vector3d p;
    if (!camera_.Triangulate(m.u, m.v, m.right_u, &p)) continue;
    frame_.matched[i] = 1;
    frame_.match_id[i] = kNoId;
    frame_.match_world[i] = world_from_cam * p;
  }
  std::swap(frame_, last_frame_);
}

}  // namespace fathom
