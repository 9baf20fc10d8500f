// Tracker: per-frame stereo tracking against the local map, keyframe decisions, recovery.
#pragma once

#include "slam/base/rigid3.h"
#include "slam/feature/stereo_matcher.h"
#include "slam/map/feature_grid.h"
#include "slam/map/map.h"
#include "slam/match/matcher.h"
#include "slam/optimize/pose_optimizer.h"
#include "slam/optimize/stereo_projection.h"
#include "slam/place/place_index.h"
#include "slam/track/local_mapper.h"
#include "slam/track/publisher.h"

#include <cstdint>
#include <unordered_map>
#include <unordered_set>
#include <vector>

namespace fathom {

struct TrackerOptions {
  int min_init_stereo = 100;          // stereo matches needed to start the map
  double close_depth_m = 10.0;        // "close" points (depth trusted): ORB-SLAM's 40·baseline
  float motion_radius_px = 7.0f;      // search around the constant-velocity prediction, × scale
  float local_radius_px = 2.5f;       // search for local-map points, × scale (×1.6 head-on)
  float reference_radius_px = 20.0f;  // fallback: around the last pose, × scale
  int max_hamming = 100;              // acceptance for projection matches
  int max_hamming_strict = 60;        // for brute-force (fallback, relocalisation)
  float ratio = 0.8f;                 // best/second best in local-map search
  int min_matches_motion = 20;        // below this the motion-model search widens
  int min_inliers = 30;               // below this the frame is not trusted
  int min_inliers_relocalized = 50;
  // A frame tracked from the motion model with fewer local-map inliers than this fraction of
  // the last frame's is searched again around the last pose.
  float min_inlier_fraction_of_last = 0.25f;
  // With at least this many local-map matches the final pose optimisation of a frame uses map
  // points only, not the last frame's temporary stereo points (those only bridge sparse map).
  int min_map_matches_without_temporary = 50;
  int max_local_keyframes = 20;  // bounds of the local map (cost independent of map size)
  int max_local_points = 6000;
  // Keyframe policy (ORB-SLAM's stereo criteria, without the elapsed-time rule).
  // Of the reference keyframe's tracked points. ORB-SLAM's 0.75 left 10-15 keyframes on the
  // 150-pair rendered sequences and a map too thin to hold the rotation/translation mode of a
  // scene seen at one depth; 0.9 halves the ATE there (tests/slam/README.md, "Scale error").
  float keyframe_tracked_ratio = 0.9f;
  // On a revisit (the reference keyframe is older than `revisit_age_frames`: the area is mapped
  // already) ORB-SLAM's 0.75 holds, so a looped path does not keep adding keyframes.
  float keyframe_tracked_ratio_revisit = 0.75f;
  // While local mapping is busy with earlier keyframes (threaded only: a deterministic run's
  // mapper is always idle here). The keyframes 0.9 adds meanwhile were mostly culled again
  // (tests/slam/README.md, "Keyframes while mapping is busy").
  float keyframe_tracked_ratio_mapping_busy = 0.8f;
  int64_t revisit_age_frames = 100;
  int keyframe_min_tracked_close = 100;
  int keyframe_min_untracked_close = 70;
  // A keyframe also needs the rig to have moved from the reference: a rig standing still adds
  // none, whatever the flicker of its features.
  double keyframe_min_translation_m = 0.02;
  double keyframe_min_rotation_rad = 0.02;
  int new_points_per_keyframe = 100;  // stereo points created at least (closest first)
  int relocalization_candidates = 8;
  // With a place index (Tracker::SetPlaceIndex): its best matches for the lost frame's
  // descriptors, tried after the nearest keyframes; they replace the sweep below.
  int place_candidates = 5;
  // Lost for this many consecutive frames, relocalisation also sweeps the whole map (half the
  // nearest-keyframe candidates give way to keyframes taken in turn from all of them, so the
  // cost of a lost frame stays the same): a rig that moved on while lost (frames dropped under
  // load) is found again wherever it is in the map.
  int lost_frames_before_sweep = 5;
  // Revisits: keyframes whose centre lies within this radius (and look the same way) join the
  // local map even without covisibility; scanned every `nearby_scan_interval` frames.
  double nearby_radius_m = 1.5;
  int max_nearby_keyframes = 4;
  int nearby_scan_interval = 5;
  // With loop closing (StereoSlam sets it; 0 = off): a nearby keyframe of an earlier pass (made
  // more than `revisit_min_path_m` of the rig's path ago, or loaded with the map) joins the
  // local map only this long after the first such keyframe came near, or at once after a loop
  // correction. Re-attached at once,
  // the revisit's keyframes become covisible with the earlier pass, so the loop closer excludes
  // them as candidates and the drift around the loop is never corrected; deferred, the revisit
  // is a loop the closer verifies and corrects first. When no loop comes (none verified, or
  // one rejected), the earlier pass joins after the delay, as without loop closing.
  double revisit_defer_s = 0.0;
  double revisit_min_path_m = 5.0;
  // Confidence from the final pose optimisation's covariance (PoseOptimizerResult): σ_t, the
  // largest translational standard deviation (m), and σ_r, the largest rotational one (rad).
  // With r = max(σ_t / confident_sigma_translation_m, σ_r / confident_sigma_rotation_rad),
  // confidence = 1 / (1 + r²): 1 for an exact pose, 0.5 (`min_confidence`) at r = 1, falling
  // monotonically in both σ. Thresholds measured on the rendered scenes and the look-alike
  // scenes (tests/slam/README.md, "Confidence from the covariance").
  double confident_sigma_translation_m = 0.01;
  double confident_sigma_rotation_rad = 0.005;
  // Below this a frame is "low confidence": it creates no keyframe (and the capture policy,
  // whose GuidanceConfig::min_confidence is the same 0.5, saves no pair from it). A change
  // between low and high confidence triggers a verification against the map
  // (Tracker::VerifyAgainstMap).
  float min_confidence = 0.5f;
  // A verification replaces the tracked pose only when its pose holds this many times the
  // tracked pose's local-map inliers.
  float verification_min_gain = 1.5f;
  int verification_candidates = 4;  // the reference keyframe and its best covisible ones
  // Moving things (fish, drifting marine snow: tests/slam/README.md, "Under water"). A map point
  // the final pose optimisation rejects in `moving_outlier_frames` frames, more often than a
  // third of the frames it was found in, is erased from the map; so is one predicted in view
  // `stale_min_visible` times and found in fewer than `stale_max_found_ratio` of them (left in
  // mid-water when its fish swam off, or under caustics that keep changing its look). Features
  // the pose optimisation rejected make no new map point at a keyframe.
  bool reject_moving_points = true;
  // Marine snow near the camera (backscatter): a stereo feature nearer than
  // `floating_depth_ratio` × the median depth of the stereo features within ±1 cell of 64 px
  // around it (at least `floating_min_neighbours` of them) keeps its left keypoint but loses
  // its depth, so it makes no map point. Off: measured not enough (marine snow points went
  // from 1063 to 553 of 1645) and, with every effect on, it starved initialisation
  // (tests/slam/README.md, "Under water").
  bool reject_floating_points = false;
  float floating_depth_ratio = 0.6f;
  // Under water: points in the water column (marine snow lit by the rig's light, fish passing
  // near the lens) are nearer than the surface surveyed. With `near_point_ratio` > 0 a frame's
  // far depth is the `far_depth_quantile` of its stereo depths (with at least
  // `near_min_stereo` of them); a map point in view of a trusted frame nearer than ratio × far
  // depth is a water-column point: it may hold the pose while in view (a particle barely moves
  // in a second, and without them a murky seabed under caustics does not track) but it is
  // erased as soon as a trusted frame no longer predicts it in view, and the rest by
  // EraseWaterColumnPoints (StereoSlam::Finish). 0 (off, the default): on land a near wall
  // beside a far view is surface.
  float near_point_ratio = 0.0f;
  float far_depth_quantile = 0.9f;
  int near_min_stereo = 30;
  int floating_min_neighbours = 8;
  int moving_outlier_frames = 3;
  // After a loop correction the map near the join moved by more than the frame's own pose did
  // (Tracker::FollowMapCorrection moves it by its reference keyframe's correction), so for a
  // few frames points are rejected or missed because of the correction, not because they
  // move: no point is erased as moving or stale for this many frames, and the counts restart.
  int moving_hold_frames_after_correction = 10;
  int stale_min_visible = 12;
  float stale_max_found_ratio = 0.3f;
  PoseOptimizerOptions pose;
};

// The confidence of a pose with largest standard deviations `sigma_translation_m` and
// `sigma_rotation_rad` (TrackerOptions: 1 / (1 + r²)); 0 for a negative σ (no pose).
float ConfidenceFromSigmas(double sigma_translation_m, double sigma_rotation_rad,
                           const TrackerOptions& options);

// Timings of the last frame (milliseconds) and counters, for stats.json.
struct TrackerStats {
  float track_ms = 0.0f;
  int64_t frames = 0;
  int64_t frames_tracked = 0;
  int64_t times_lost = 0;
  int64_t relocalizations = 0;
  int64_t keyframes_created = 0;
  int64_t reference_fallbacks = 0;
  int64_t low_confidence_frames = 0;       // trusted frames below TrackerOptions::min_confidence
  int64_t verifications = 0;               // VerifyAgainstMap calls
  int64_t verification_corrections = 0;    // of which replaced the tracked pose
  int64_t place_candidates_tried = 0;      // relocalisation candidates from the place index
  int64_t moving_points_erased = 0;        // map points erased as moving (TrackerOptions)
  int64_t stale_points_erased = 0;         // map points erased as no longer found where they are
  int64_t floating_stereo_dropped = 0;     // stereo depths dropped as floating (marine snow)
  int64_t near_points_erased = 0;          // map points erased as in the water column (near)
  int64_t revisits_deferred = 0;           // revisits left to the loop closer (revisit_defer_s)
  int64_t revisits_joined_after_loop = 0;  // of which joined once a correction came
};

// Tracks one stereo camera; call Track from one thread (the tracking thread). It reads and
// writes the map under the map's mutex, briefly, and hands keyframes to `mapper`.
class Tracker {
 public:
  Tracker(const StereoIntrinsics& camera, double cx_offset_px, Map* map, LocalMapper* mapper,
          SlamPublisher* publisher, const TrackerOptions& options = {});

  // Sets the pose the first keyframe gets (default identity): cam_from_world of the first
  // rectified left camera.
  void SetInitialPose(const Rigid3d& cam_from_world) { initial_pose_ = cam_from_world; }
  // The place index relocalisation asks for candidates (may be null: then only the keyframes
  // nearest the last pose, and a sweep over the whole map when lost for long). Lent: it must
  // outlive the tracker or be unset. Call between two Track calls.
  void SetPlaceIndex(const PlaceIndex* index) { place_index_ = index; }

  // One rectified stereo frame's features. Returns the report (also published).
  FrameReport Track(const StereoFeatures& features, int64_t t_ns);
  // After the map was replaced (a saved map loaded, StereoSlam::LoadMap): forgets the frames
  // tracked so far and relocalises against the new map from the next frame, first near `hint`
  // (cam_from_world in the new map's world), and, until that succeeds, sweeping the whole map
  // a few keyframes per frame.
  void ResetToLoadedMap(const Rigid3d& hint);
  // After the map was emptied (StereoSlam::Reset): back to kNotInitialized, so the next frame
  // with enough stereo matches starts a new map at the initial pose. Statistics are kept.
  void Reset();
  // TrackerOptions::near_point_ratio: erases the water-column points still in view (at the end
  // of a run, StereoSlam::Finish, so the map left holds the surface only). Takes the map's lock.
  void EraseWaterColumnPoints();

  TrackingState state() const { return state_; }
  const TrackerStats& stats() const { return stats_; }
  // The reference keyframe of the last tracked frame (the keyframe sharing most of its
  // points, or the one it made); kNoId before the map starts.
  KeyframeId reference_keyframe() const { return reference_kf_; }
  // The last trusted pose (left rectified camera).
  const Rigid3d& last_pose() const { return last_pose_; }
  // The constant-velocity prediction of the pose at `t_ns` (the motion model's start): the
  // last velocity, scaled by the interval when that is not the velocity's own (frames dropped).
  Rigid3d PredictPose(int64_t t_ns) const;

 private:
  struct Frame {
    int64_t index = 0;
    int64_t t_ns = 0;
    Rigid3d cam_from_world;
    std::vector<MapFeature> features;
    std::vector<OrbDescriptor> descriptors;
    std::vector<PointId> match_id;  // kNoId: unmatched or a temporary stereo point
    std::vector<Eigen::Vector3d> match_world;
    std::vector<uint8_t> matched;  // 1 when match_world is valid
    std::vector<int> match_distance;
    std::vector<uint8_t> rejected;  // 1: the pose optimisation rejected its match this frame
    FeatureGrid grid;
    void Reset(size_t n);
  };
  // A local-map point as the tracker copies it from the map under the lock.
  struct LocalPoint {
    PointId id;
    Eigen::Vector3d position;
    Eigen::Vector3d normal;
    float min_distance, max_distance;
    OrbDescriptor descriptor;
  };

  void BuildFrame(const StereoFeatures& features, int64_t t_ns);
  // A loop correction moved the map since the last frame: moves the last pose, the last frame's
  // points and the reference pose (and the current frame's, when `current_frame`) with the
  // tracker's reference keyframe, so tracking goes on in the corrected world without a lost
  // frame. The caller holds the map's lock.
  void FollowMapCorrection(bool current_frame);
  bool Initialize();
  bool TrackMotionModel();
  bool TrackReference(const Rigid3d& start);
  bool TrackOrRecover(bool* recovered);
  bool Relocalize();
  void RelocalizationCandidates(std::vector<KeyframeId>* candidates);
  bool TryCandidate(KeyframeId id);
  // A second opinion on the tracked pose that owes nothing to the motion model or the last
  // pose: brute-force matching against the reference keyframe and its best covisible ones,
  // PnP RANSAC, pose optimisation and local-map tracking (TryCandidate). When that pose holds
  // verification_min_gain × the tracked pose's inliers, the frame moves to it (the tracked pose
  // was a wrong lock) and it returns true; else the frame is left as tracked. The place index's
  // candidates are the second source to add here (loop closing's map revision).
  bool VerifyAgainstMap();
  void UpdateConfidence();
  void UpdateState(bool ok, bool recovered, int64_t t_ns);
  FrameReport MakeReport(bool ok, bool keyframe, int64_t t_ns);
  bool TrackLocalMap(float radius_scale);
  // What VerifyAgainstMap restores when it keeps the tracked pose.
  struct TrackedFrame {
    Rigid3d cam_from_world;
    std::vector<PointId> match_id;
    std::vector<Eigen::Vector3d> match_world;
    std::vector<uint8_t> matched;
    std::vector<int> match_distance;
    int inliers = 0;
    KeyframeId reference_kf = kNoId;
    Rigid3d reference_pose;
    int reference_tracked = 0;
    int64_t reference_frame_index = 0;
    Eigen::Matrix<double, 6, 6> covariance;
  };
  void SaveTrackedFrame(TrackedFrame* saved) const;
  void RestoreTrackedFrame(const TrackedFrame& saved);
  int MatchLastFrame(float radius);
  int MatchBruteForce(const Keyframe& kf);
  void UpdateLocalMap();
  // UpdateLocalMap's last step: keyframes near the pose that covisibility did not bring.
  void AddNearbyKeyframes();
  // Whether the earlier pass's keyframe `kf` may join the local map now (revisit_defer_s).
  bool RevisitMayJoin(const Keyframe& kf);
  bool IsEarlierPass(const Keyframe& kf) const;  // TrackerOptions::revisit_min_path_m
  void AdvanceOdometer(const Keyframe& kf);      // a keyframe this tracker just made
  int SearchLocalPoints(float radius_scale);
  int Optimize(PoseOptimizerResult* result);
  bool NeedKeyframe() const;
  void CreateKeyframe();
  void PrepareLastFrame();
  // SearchByProjection (slam/match) of a world point into the current frame at its pose.
  int ProjectSearch(const Eigen::Vector3d& p_world, const OrbDescriptor& d, int level_lo,
                    int level_hi, float radius, bool ratio_test, int* distance);
  // The current frame's features for slam/match, its matched features taken.
  FeatureView FrameView() const {
    return FeatureView{&frame_.features, &frame_.descriptors, &frame_.grid, &frame_.matched};
  }

  StereoIntrinsics camera_;
  double cx_offset_px_;
  Map* map_;
  LocalMapper* mapper_;
  SlamPublisher* publisher_;
  TrackerOptions options_;

  TrackingState state_ = TrackingState::kNotInitialized;
  Rigid3d initial_pose_;
  Frame frame_, last_frame_;
  Rigid3d last_pose_;
  Rigid3d velocity_;  // cam_from_world(k) · world_from_cam(k−1)
  bool have_velocity_ = false;
  int64_t velocity_dt_ns_ = 0;  // t(k) − t(k−1) of the two frames velocity_ comes from
  int64_t last_t_ns_ = 0;       // of the last trusted frame
  int64_t lost_frames_ = 0;     // consecutive frames lost
  KeyframeId reference_kf_ = kNoId;
  KeyframeId last_kf_ = kNoId;
  Rigid3d reference_pose_;             // pose of the reference keyframe when last read
  int reference_tracked_ = 0;          // tracked points of the reference keyframe when it was made
  int64_t reference_frame_index_ = 0;  // frame the reference keyframe was made from
  int64_t frame_count_ = 0;
  int64_t local_map_stamp_ = 0;  // UpdateLocalMap's calls (MapPoint::last_frame_seen)
  int64_t last_relocalization_frame_ = -1000;
  int inliers_ = 0;
  int last_inliers_ = 0;                // of the last tracked frame
  bool global_relocalization_ = false;  // after a map load, until relocalised
  const PlaceIndex* place_index_ = nullptr;
  std::vector<PlaceCandidate> places_;
  // Of the last valid pose optimisation ([v; ω], PoseOptimizerResult::covariance).
  Eigen::Matrix<double, 6, 6> pose_covariance_ = Eigen::Matrix<double, 6, 6>::Zero();
  double sigma_translation_m_ = -1.0;  // of the current frame; −1 when it has no pose
  double sigma_rotation_rad_ = -1.0;
  float confidence_ = 0.0f;
  bool last_confident_ = true;  // the last trusted frame's confidence ≥ min_confidence
  TrackedFrame verify_saved_;
  size_t global_cursor_ = 0;       // next keyframe of the sweep
  uint64_t correction_epoch_ = 0;  // the map's correction epoch last followed

  std::vector<LocalPoint> local_points_;
  std::vector<KeyframeId> local_keyframes_;
  std::vector<std::pair<double, KeyframeId>> nearby_keyframes_;  // squared distance, id
  // Revisit deferral (TrackerOptions::revisit_defer_s): when the current revisit was first
  // seen (-1: none), and whether a correction since then released it.
  int64_t revisit_seen_ns_ = -1;
  int64_t revisit_last_ns_ = -1;  // the last frame on the revisit (an earlier pass in view)
  bool revisit_released_ = false;
  // The rig's path length (m) summed keyframe to keyframe, and at each keyframe this tracker
  // made: what tells an earlier pass from the current one.
  double odometer_m_ = 0.0;
  Eigen::Vector3d odometer_centre_ = Eigen::Vector3d::Zero();
  bool odometer_started_ = false;
  std::unordered_map<KeyframeId, double> keyframe_odometer_m_;
  std::vector<PoseObservation> observations_;
  std::vector<int> observation_feature_;
  std::vector<uint8_t> is_outlier_;
  // Moving-point rejection (TrackerOptions::reject_moving_points): the map points rejected by
  // the last pose optimisation, and each point's count of trusted frames it was rejected in.
  std::vector<PointId> rejected_points_;
  std::unordered_map<PointId, int> rejections_;
  int frames_since_correction_ = 1 << 30;  // frames since FollowMapCorrection moved the tracker
  void EraseMovingPoints();                // the caller holds the map's lock
  void DropFloatingStereo();               // on frame_'s features
  // TrackerOptions::near_point_ratio: the frame's near limit (0: none) and the erasure of the
  // visible map points nearer than it (the caller holds the map's lock).
  float NearLimitM();
  void EraseNearPoints();
  float near_limit_m_ = 0.0f;
  std::unordered_set<PointId> near_points_;  // water-column points still in view
  std::vector<std::vector<float>> cell_depths_;
  std::vector<float> scratch_depths_;
  std::vector<int> candidates_;
  std::vector<FeatureMatch> matches_;
  std::vector<PointId> visible_;  // local points predicted in view this frame
  std::vector<TrackedPoint> tracked_points_;
  std::vector<Keyframe*> scratch_keyframes_;
  TrackerStats stats_;
};

}  // namespace fathom
