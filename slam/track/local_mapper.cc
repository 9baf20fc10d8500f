// Local mapping: per keyframe, point probation, cross-keyframe triangulation, duplicate fusion,
// local bundle adjustment (solved without the map lock) and redundant keyframe culling.
#include "slam/track/local_mapper.h"

#include <pthread.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <unordered_map>
#include <unordered_set>

namespace fathom {
namespace {

constexpr size_t kTimingRing = 512;

void PushRing(std::vector<float>* ring, float value) {
  if (ring->size() >= kTimingRing) ring->erase(ring->begin());
  ring->push_back(value);
}

double MsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

// Stereo observations count twice (ORB-SLAM), so a point seen in stereo by two keyframes
// has weight 4 and one seen by a single keyframe has weight 2.
int ObservationWeight(Map* map, const MapPoint& p) {
  int w = 0;
  for (const auto& [kf_id, feature] : p.observations) {
    const Keyframe* kf = map->keyframe(kf_id);
    if (kf != nullptr) w += kf->features[feature].right_u >= 0.0f ? 2 : 1;
  }
  return w;
}

}  // namespace

LocalMapper::LocalMapper(const StereoIntrinsics& camera, Map* map, SlamPublisher* publisher,
                         const LocalMapperOptions& options)
    : camera_(camera), map_(map), publisher_(publisher), options_(options) {}

LocalMapper::~LocalMapper() { Stop(); }

void LocalMapper::Start() {
  if (thread_.joinable()) return;
  {
    std::lock_guard lock(queue_mutex_);
    stop_ = false;
  }
  thread_ = std::thread([this] { Run(); });
}

void LocalMapper::Stop() {
  {
    std::lock_guard lock(queue_mutex_);
    stop_ = true;
  }
  queue_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

bool LocalMapper::Enqueue(KeyframeId id) {
  {
    std::lock_guard lock(queue_mutex_);
    if (queue_.size() >= options_.queue_capacity) return false;
    queue_.push_back(id);
  }
  queue_cv_.notify_one();
  return true;
}

size_t LocalMapper::QueueSize() const {
  std::lock_guard lock(queue_mutex_);
  return queue_.size();
}

int LocalMapper::ProcessPending() {
  int n = 0;
  for (;;) {
    KeyframeId id;
    {
      std::lock_guard lock(queue_mutex_);
      if (queue_.empty()) break;
      id = queue_.front();
      queue_.pop_front();
    }
    ProcessKeyframe(id);
    ++n;
  }
  return n;
}

void LocalMapper::WaitIdle() {
  if (!thread_.joinable()) {
    ProcessPending();
    return;
  }
  std::unique_lock lock(queue_mutex_);
  idle_cv_.wait(lock, [this] { return queue_.empty() && !busy_.load(); });
}

void LocalMapper::WaitQueueAtMost(size_t n) {
  if (!thread_.joinable()) return;
  std::unique_lock lock(queue_mutex_);
  idle_cv_.wait(lock, [this, n] { return queue_.size() + (busy_.load() ? 1 : 0) <= n; });
}

void LocalMapper::Run() {
  // Named so that per-thread CPU figures (fathom replay's stats.json, top -H) can tell it apart.
  pthread_setname_np(pthread_self(), "fathom-mapper");
  for (;;) {
    KeyframeId id;
    {
      std::unique_lock lock(queue_mutex_);
      queue_cv_.wait(lock, [this] { return stop_ || (!paused_ && !queue_.empty()); });
      if (queue_.empty() || (paused_ && !stop_)) {
        if (stop_ && queue_.empty()) break;  // stop requested and nothing left
        continue;
      }
      id = queue_.front();
      queue_.pop_front();
      busy_ = true;
    }
    ProcessKeyframe(id);
    {
      std::lock_guard lock(queue_mutex_);
      busy_ = false;
    }
    idle_cv_.notify_all();
  }
  idle_cv_.notify_all();
}

void LocalMapper::Pause() {
  if (!thread_.joinable()) return;
  std::unique_lock lock(queue_mutex_);
  paused_ = true;
  idle_cv_.wait(lock, [this] { return !busy_.load(); });
}

void LocalMapper::Resume() {
  {
    std::lock_guard lock(queue_mutex_);
    paused_ = false;
  }
  queue_cv_.notify_all();
}

LocalMapperStats LocalMapper::Stats() const {
  std::lock_guard lock(stats_mutex_);
  return stats_;
}

void LocalMapper::ProcessKeyframe(KeyframeId id) {
  const auto start = std::chrono::steady_clock::now();
  {
    std::lock_guard lock(map_->mutex());
    Keyframe* kf = map_->keyframe(id);
    if (kf == nullptr) return;
    // The appearance of the points this keyframe observes is refreshed once, after fusion.
    for (size_t i = 0; i < kf->point_ids.size(); ++i) {
      MapPoint* p = kf->point_ids[i] == kNoId ? nullptr : map_->point(kf->point_ids[i]);
      if (p != nullptr && p->first_keyframe == id) recent_points_.push_back(p->id);
    }
    map_->UpdateCovisibility(kf);
    CullRecentPoints(kf);
    Triangulate(kf);
    Fuse(kf);
    map_->UpdateCovisibility(kf);
    AttachToSpanningTree(kf);
  }
  bool queue_empty;
  {
    std::lock_guard lock(queue_mutex_);
    queue_empty = queue_.empty();
  }
  if (options_.run_ba && (queue_empty || !options_.skip_ba_when_busy)) LocalBundleAdjustment(id);
  erased_.clear();
  {
    std::lock_guard lock(map_->mutex());
    CullKeyframes(id);
  }
  PublishChanges(false);
  if (listener_ != nullptr) {
    for (KeyframeId e : erased_) listener_->OnKeyframeErased(e);
    listener_->OnKeyframeProcessed(id);
  }
  std::lock_guard lock(stats_mutex_);
  ++stats_.keyframes_processed;
  PushRing(&stats_.process_ms, static_cast<float>(MsSince(start)));
}

void LocalMapper::CullRecentPoints(Keyframe* kf) {
  int culled = 0;
  auto keep = recent_points_.begin();
  for (PointId id : recent_points_) {
    MapPoint* p = map_->point(id);
    if (p == nullptr) continue;
    const KeyframeId age = kf->id - p->first_keyframe;
    if (p->FoundRatio() < options_.min_found_ratio ||
        (age >= 2 && ObservationWeight(map_, *p) <= 2)) {
      map_->ErasePoint(id);
      ++culled;
      continue;
    }
    if (age >= 3) continue;  // survived probation
    *keep++ = id;
  }
  recent_points_.erase(keep, recent_points_.end());
  std::lock_guard lock(stats_mutex_);
  stats_.points_culled += culled;
}

void LocalMapper::Triangulate(Keyframe* kf) {
  // Features of `kf` without a point, matched by descriptor to features of neighbours without a
  // point under the epipolar constraint, triangulated where the parallax says more than stereo.
  std::vector<Keyframe*> neighbours;
  map_->BestCovisible(*kf, options_.triangulation_neighbours, &neighbours);
  const Rigid3d world_from_kf = kf->cam_from_world.Inverse();
  const Eigen::Vector3d centre = world_from_kf.translation();
  std::vector<int> free_kf;
  for (size_t i = 0; i < kf->features.size(); ++i) {
    if (kf->point_ids[i] == kNoId) free_kf.push_back(static_cast<int>(i));
  }
  if (free_kf.empty()) return;
  // The free features of a neighbour, sorted by pyramid level (by index within a level) as
  // flat arrays (normalised coordinates, the epipolar tolerance in pixels), built once per
  // neighbour: a feature of `kf` at level l only meets those at levels l − 1 … l + 1, one
  // contiguous range, and its epipolar distances to them are computed as one vector expression.
  const int num_levels = map_->options().num_levels;
  std::vector<int> free_n, level_begin;
  Eigen::ArrayXd free_n_x, free_n_y, free_n_tolerance_px, dist_px;
  std::vector<uint8_t> taken(kf->features.size(), 0);
  int created = 0;
  for (Keyframe* n : neighbours) {
    const Rigid3d n_from_kf = n->cam_from_world * world_from_kf;
    const double baseline = n_from_kf.translation().norm();
    if (baseline < 0.5 * camera_.baseline_m) continue;  // stereo already sees as much
    level_begin.assign(num_levels + 1, 0);
    for (size_t j = 0; j < n->features.size(); ++j) {
      if (n->point_ids[j] == kNoId)
        ++level_begin[std::clamp(n->features[j].level, 0, num_levels - 1) + 1];
    }
    for (int l = 0; l < num_levels; ++l) level_begin[l + 1] += level_begin[l];
    const int num_free_n = level_begin[num_levels];
    free_n.resize(num_free_n);
    free_n_x.resize(num_free_n);
    free_n_y.resize(num_free_n);
    free_n_tolerance_px.resize(num_free_n);
    dist_px.resize(num_free_n);
    std::vector<int> fill(level_begin.begin(), level_begin.end() - 1);
    for (size_t j = 0; j < n->features.size(); ++j) {
      if (n->point_ids[j] != kNoId) continue;
      const MapFeature& b = n->features[j];
      const int jj = fill[std::clamp(b.level, 0, num_levels - 1)]++;
      free_n[jj] = static_cast<int>(j);
      free_n_x[jj] = (b.u - camera_.cx) / camera_.fx;
      free_n_y[jj] = (b.v - camera_.cy) / camera_.fy;
      free_n_tolerance_px[jj] = 2.0 * map_->LevelScale(b.level);
    }
    const Eigen::Matrix3d r = n_from_kf.RotationMatrix();
    const Eigen::Vector3d t = n_from_kf.translation();
    const Rigid3d world_from_n = n->cam_from_world.Inverse();
    for (int i : free_kf) {
      if (taken[i]) continue;
      const MapFeature& a = kf->features[i];
      const Eigen::Vector3d ray_a((a.u - camera_.cx) / camera_.fx, (a.v - camera_.cy) / camera_.fy,
                                  1.0);
      // Epipolar line in n: l = [t]× R ray_a (normalised coordinates).
      const Eigen::Vector3d line = t.cross(r * ray_a);
      const double line_norm = std::hypot(line.x(), line.y());
      if (line_norm < 1e-12) continue;
      const double px_per_line_unit = camera_.fx / line_norm;
      const int level_a = std::clamp(a.level, 0, num_levels - 1);
      const int begin = level_begin[std::max(level_a - 1, 0)];
      const int end = level_begin[std::min(level_a + 2, num_levels)];
      dist_px.segment(begin, end - begin) =
          (line.x() * free_n_x.segment(begin, end - begin) +
           line.y() * free_n_y.segment(begin, end - begin) + line.z())
              .abs() *
          px_per_line_unit;
      // The nearest descriptor on the line; ties go to the lowest feature index.
      int best = -1, best_d = options_.fusion_max_hamming + 1;
      for (int jj = begin; jj < end; ++jj) {
        if (dist_px[jj] > free_n_tolerance_px[jj]) continue;
        const int j = free_n[jj];
        const int d = DescriptorDistance(kf->descriptors[i], n->descriptors[j]);
        if (d < best_d || (d == best_d && j < best)) {
          best_d = d;
          best = j;
        }
      }
      if (best < 0) continue;
      const MapFeature& b = n->features[best];
      const Eigen::Vector3d ray_b((b.u - camera_.cx) / camera_.fx, (b.v - camera_.cy) / camera_.fy,
                                  1.0);
      // Parallax check: the two rays must diverge more than a stereo ray pair does.
      const Eigen::Vector3d ray_a_n = r * ray_a.normalized();
      const double cos_parallax = ray_a_n.dot(ray_b.normalized());
      const double cos_stereo_a =
          a.depth > 0.0f ? std::cos(2.0 * std::atan2(camera_.baseline_m / 2.0, a.depth)) : 1.0;
      const double cos_stereo_b =
          b.depth > 0.0f ? std::cos(2.0 * std::atan2(camera_.baseline_m / 2.0, b.depth)) : 1.0;
      if (cos_parallax > 0.9998 || cos_parallax > std::min(cos_stereo_a, cos_stereo_b)) continue;
      // Linear triangulation in kf's frame: p = s·ray_a, and n's ray: R p + t = u·ray_b.
      Eigen::Matrix<double, 3, 2> m;
      m.col(0) = r * ray_a;
      m.col(1) = -ray_b;
      const Eigen::Vector2d su = m.colPivHouseholderQr().solve(-t);
      const Eigen::Vector3d p_a = su.x() * ray_a;
      const Eigen::Vector3d p_b = n_from_kf * p_a;
      if (p_a.z() <= 0.05 || p_b.z() <= 0.05) continue;
      Eigen::Vector3d uvr_a = Eigen::Vector3d::Zero(), uvr_b = Eigen::Vector3d::Zero();
      camera_.Project(p_a, &uvr_a);
      camera_.Project(p_b, &uvr_b);
      const double e_a = (uvr_a.head<2>() - Eigen::Vector2d(a.u, a.v)).squaredNorm() *
                         map_->LevelInformation(a.level);
      const double e_b = (uvr_b.head<2>() - Eigen::Vector2d(b.u, b.v)).squaredNorm() *
                         map_->LevelInformation(b.level);
      if (e_a > 5.991 || e_b > 5.991) continue;
      if (a.right_u >= 0.0f &&
          std::pow(uvr_a.z() - a.right_u, 2) * map_->LevelInformation(a.level) > 7.8) {
        continue;
      }
      const Eigen::Vector3d p_world = world_from_kf * p_a;
      const double dist_a = (p_world - centre).norm();
      const double dist_b = (p_world - world_from_n.translation()).norm();
      const double ratio_dist = dist_a / dist_b;
      const double ratio_octave = map_->LevelScale(a.level) / map_->LevelScale(b.level);
      if (ratio_dist * 1.8 < ratio_octave || ratio_dist > ratio_octave * 1.8) continue;
      MapPoint* point = map_->AddPoint(p_world, kf, i);
      map_->AddObservation(point, n, best);
      map_->UpdatePointAppearance(point);
      recent_points_.push_back(point->id);
      taken[i] = 1;
      ++created;
      // The neighbour's feature is taken: a negative tolerance keeps it off every line.
      free_n_tolerance_px[std::find(free_n.begin(), free_n.end(), best) - free_n.begin()] = -1.0;
    }
  }
  std::lock_guard lock(stats_mutex_);
  stats_.points_triangulated += created;
}

// Projects `points` into `target` and merges each with the feature it lands on: an
// observation when the feature has no point, a fusion of duplicates when it has another one.
static int FuseInto(const StereoIntrinsics& camera, Map* map, Keyframe* target,
                    const std::vector<PointId>& points, const LocalMapperOptions& options,
                    std::vector<int>* candidates) {
  int fused = 0;
  const Rigid3d world_from_cam = target->cam_from_world.Inverse();
  const Eigen::Vector3d centre = world_from_cam.translation();
  const float log_scale = std::log(map->options().scale_factor);
  for (PointId id : points) {
    MapPoint* p = map->point(id);
    if (p == nullptr) continue;
    bool seen = false;
    for (const auto& o : p->observations) seen |= o.first == target->id;
    if (seen) continue;
    const Eigen::Vector3d pc = target->cam_from_world * p->position_world;
    Eigen::Vector3d uvr = Eigen::Vector3d::Zero();
    if (!camera.Project(pc, &uvr, 0.05) || !camera.InImage(uvr.x(), uvr.y())) continue;
    const Eigen::Vector3d ray = p->position_world - centre;
    const double dist = ray.norm();
    if (dist < 0.8 * p->min_distance_m || dist > 1.2 * p->max_distance_m) continue;
    if (ray.dot(p->normal) < 0.5 * dist) continue;
    const int level =
        std::clamp(static_cast<int>(std::ceil(std::log(p->max_distance_m / dist) / log_scale)), 0,
                   map->options().num_levels - 1);
    const float radius = options.fusion_radius_px * map->LevelScale(level);
    candidates->clear();
    target->grid.Query(static_cast<float>(uvr.x()), static_cast<float>(uvr.y()), radius,
                       candidates);
    int best = -1, best_d = options.fusion_max_hamming + 1;
    for (int idx : *candidates) {
      const MapFeature& m = target->features[idx];
      if (m.level < level - 1 || m.level > level) continue;
      const double info = map->LevelInformation(m.level);
      double e2 = (std::pow(uvr.x() - m.u, 2) + std::pow(uvr.y() - m.v, 2)) * info;
      if (m.right_u >= 0.0f) {
        e2 += std::pow(uvr.z() - m.right_u, 2) * info;
        if (e2 > 7.8) continue;
      } else if (e2 > 5.99) {
        continue;
      }
      const int d = DescriptorDistance(p->descriptor, target->descriptors[idx]);
      if (d < best_d) {
        best_d = d;
        best = idx;
      }
    }
    if (best < 0) continue;
    const PointId existing = target->point_ids[best];
    if (existing == kNoId) {
      map->AddObservation(p, target, best);
      ++fused;
    } else if (existing != id) {
      MapPoint* q = map->point(existing);
      if (q == nullptr) continue;
      if (q->observations.size() >= p->observations.size()) {
        map->ReplacePoint(id, existing);
      } else {
        map->ReplacePoint(existing, id);
      }
      ++fused;
    }
  }
  return fused;
}

void LocalMapper::Fuse(Keyframe* kf) {
  std::vector<Keyframe*> first, second, targets;
  map_->BestCovisible(*kf, options_.fusion_neighbours, &first);
  targets = first;
  for (Keyframe* n : first) {
    map_->BestCovisible(*n, 5, &second);
    for (Keyframe* m : second) {
      if (m != kf && std::find(targets.begin(), targets.end(), m) == targets.end()) {
        targets.push_back(m);
      }
    }
  }
  std::vector<PointId> own;
  for (PointId id : kf->point_ids) {
    if (id != kNoId) own.push_back(id);
  }
  std::vector<int> candidates;
  int fused = 0;
  std::vector<PointId> theirs;
  std::unordered_set<PointId> seen(own.begin(), own.end());
  for (Keyframe* target : targets) {
    fused += FuseInto(camera_, map_, target, own, options_, &candidates);
    for (PointId id : target->point_ids) {
      if (id != kNoId && seen.insert(id).second) theirs.push_back(id);
    }
    // Own points may have been merged away: refresh the list.
    own.clear();
    for (PointId id : kf->point_ids) {
      if (id != kNoId) own.push_back(id);
    }
  }
  fused += FuseInto(camera_, map_, kf, theirs, options_, &candidates);
  for (PointId id : kf->point_ids) {
    if (MapPoint* p = id == kNoId ? nullptr : map_->point(id)) map_->UpdatePointAppearance(p);
  }
  std::lock_guard lock(stats_mutex_);
  stats_.points_fused += fused;
}

// The keyframe and its `n` best covisible ones, the keyframe first.
static std::vector<Keyframe*> Neighbourhood(Map* map, Keyframe* kf, int n) {
  std::vector<Keyframe*> out;
  map->BestCovisible(*kf, n, &out);
  out.insert(out.begin(), kf);
  return out;
}

int LocalMapper::FuseLoop(KeyframeId query, KeyframeId candidate) {
  std::lock_guard lock(map_->mutex());
  Keyframe* q = map_->keyframe(query);
  Keyframe* c = map_->keyframe(candidate);
  if (q == nullptr || c == nullptr) return 0;
  const std::vector<Keyframe*> targets = Neighbourhood(map_, q, options_.fusion_neighbours);
  std::unordered_set<KeyframeId> query_side;
  for (Keyframe* t : targets) query_side.insert(t->id);
  std::vector<PointId> old_points;
  std::unordered_set<PointId> seen;
  for (Keyframe* k : Neighbourhood(map_, c, options_.fusion_neighbours)) {
    if (query_side.count(k->id) != 0) continue;  // already one map there
    for (PointId id : k->point_ids) {
      if (id != kNoId && seen.insert(id).second) old_points.push_back(id);
    }
  }
  std::vector<int> candidates;
  int fused = 0;
  for (Keyframe* target : targets) {
    fused += FuseInto(camera_, map_, target, old_points, options_, &candidates);
  }
  std::unordered_set<KeyframeId> touched(query_side);
  for (PointId id : old_points) {
    MapPoint* p = map_->point(id);
    if (p == nullptr) continue;  // merged into a query-side point
    for (const auto& o : p->observations) touched.insert(o.first);
    map_->UpdatePointAppearance(p);
  }
  for (KeyframeId id : touched) {
    if (Keyframe* kf = map_->keyframe(id)) map_->UpdateCovisibility(kf);
  }
  std::lock_guard stats_lock(stats_mutex_);
  stats_.points_fused_loop += fused;
  return fused;
}

void LocalMapper::LocalBundleAdjustment(KeyframeId id) {
  const auto start = std::chrono::steady_clock::now();
  std::vector<KeyframeId> kf_ids;
  std::vector<PointId> point_ids;
  std::vector<BaKeyframe> keyframes;
  std::vector<BaPoint> points;
  std::vector<BaObservation> observations;
  std::vector<std::pair<PointId, KeyframeId>> observation_ids;
  uint64_t epoch = 0;
  {
    std::lock_guard lock(map_->mutex());
    Keyframe* kf = map_->keyframe(id);
    if (kf == nullptr) return;
    epoch = map_->correction_epoch();
    std::vector<Keyframe*> window;
    map_->BestCovisible(*kf, options_.ba_window - 1, &window);
    window.insert(window.begin(), kf);
    // Keyframe id → (index in `keyframes`, keyframe), point pointers beside their ids: one hash
    // lookup per point and per observation.
    std::unordered_map<KeyframeId, std::pair<int, const Keyframe*>> kf_index;
    for (Keyframe* w : window) {
      kf_index.emplace(w->id, std::make_pair(static_cast<int>(kf_ids.size()), w));
      kf_ids.push_back(w->id);
      keyframes.push_back(BaKeyframe{w->cam_from_world, w->id == map_->first_keyframe()});
    }
    std::unordered_set<PointId> in_window;
    std::vector<const MapPoint*> window_points;
    size_t num_observations = 0;
    for (Keyframe* w : window) {
      for (PointId pid : w->point_ids) {
        if (pid == kNoId || !in_window.insert(pid).second) continue;
        const MapPoint* p = map_->point(pid);
        if (p == nullptr) {
          in_window.erase(pid);
          continue;
        }
        point_ids.push_back(pid);
        window_points.push_back(p);
        points.push_back(BaPoint{p->position_world});
        num_observations += p->observations.size();
      }
    }
    observations.reserve(num_observations);
    observation_ids.reserve(num_observations);
    int fixed = 0;
    for (size_t pi = 0; pi < point_ids.size(); ++pi) {
      for (const auto& [okf, feature] : window_points[pi]->observations) {
        auto it = kf_index.find(okf);
        if (it == kf_index.end()) {
          if (fixed >= options_.ba_max_fixed) continue;
          const Keyframe* f = map_->keyframe(okf);
          if (f == nullptr) continue;
          it = kf_index.emplace(okf, std::make_pair(static_cast<int>(kf_ids.size()), f)).first;
          kf_ids.push_back(okf);
          keyframes.push_back(BaKeyframe{f->cam_from_world, true});
          ++fixed;
        }
        const MapFeature& m = it->second.second->features[feature];
        BaObservation b;
        b.keyframe = it->second.first;
        b.point = static_cast<int>(pi);
        b.pixel = Eigen::Vector2d(m.u, m.v);
        b.right_u = m.right_u;
        b.information = map_->LevelInformation(m.level);
        observations.push_back(b);
        observation_ids.emplace_back(point_ids[pi], okf);
      }
    }
    // Gauge: with no fixed keyframe (the map's first steps), hold the oldest one.
    bool any_fixed = false;
    for (const BaKeyframe& k : keyframes) any_fixed |= k.fixed;
    if (!any_fixed && !keyframes.empty()) {
      size_t oldest = 0;
      for (size_t k = 1; k < kf_ids.size(); ++k) {
        if (kf_ids[k] < kf_ids[oldest]) oldest = k;
      }
      keyframes[oldest].fixed = true;
    }
  }
  std::vector<uint8_t> is_outlier;
  const LocalBaResult result =
      SolveLocalBa(camera_, &keyframes, &points, observations, &is_outlier, options_.ba);
  if (!result.solved) return;
  {
    std::lock_guard lock(map_->mutex());
    // A loop correction moved the map while this window was solved: its result is in the old
    // frame and would undo part of the correction.
    if (map_->correction_epoch() != epoch) return;
    for (size_t k = 0; k < kf_ids.size(); ++k) {
      if (keyframes[k].fixed) continue;
      if (Keyframe* kf = map_->keyframe(kf_ids[k])) {
        kf->cam_from_world = keyframes[k].cam_from_world;
        map_->MarkMoved(kf);
      }
    }
    for (size_t i = 0; i < observations.size(); ++i) {
      if (is_outlier[i])
        map_->EraseObservation(observation_ids[i].first, observation_ids[i].second);
    }
    for (size_t pi = 0; pi < point_ids.size(); ++pi) {
      if (MapPoint* p = map_->point(point_ids[pi])) {
        p->position_world = points[pi].position_world;
        map_->MarkMoved(p);
      }
    }
  }
  std::lock_guard lock(stats_mutex_);
  ++stats_.ba_runs;
  PushRing(&stats_.ba_ms, static_cast<float>(MsSince(start)));
}

void LocalMapper::AttachToSpanningTree(Keyframe* kf) {
  if (kf->parent != kNoId || kf->id == map_->first_keyframe()) return;
  // The older keyframe sharing most points (an older one, so the tree has no cycle); with none,
  // the newest older keyframe.
  KeyframeId parent = kNoId;
  for (const auto& [weight, other] : kf->ordered_neighbours) {
    if (other < kf->id) {
      parent = other;
      break;
    }
  }
  if (parent == kNoId) {
    for (const auto& [other, k] : map_->keyframes()) {
      if (other < kf->id && (parent == kNoId || other > parent)) parent = other;
    }
  }
  if (parent != kNoId) map_->SetParent(kf, parent);
}

bool LocalMapper::IsRedundant(const Keyframe& n) const {
  int total = 0, redundant = 0;
  for (size_t i = 0; i < n.point_ids.size(); ++i) {
    const MapPoint* p = n.point_ids[i] == kNoId ? nullptr : map_->point(n.point_ids[i]);
    if (p == nullptr) continue;
    const MapFeature& f = n.features[i];
    if (f.depth > options_.close_depth_m || (f.right_u >= 0.0f && f.depth < 0.0f)) continue;
    ++total;
    if (p->observations.size() <= 3) continue;
    int others = 0;
    for (const auto& [okf, feature] : p->observations) {
      if (okf == n.id) continue;
      const Keyframe* o = map_->keyframe(okf);
      if (o != nullptr && o->features[feature].level <= f.level + 1) ++others;
      if (others >= 3) break;
    }
    redundant += others >= 3;
  }
  return total > 0 && redundant > options_.redundant_fraction * total;
}

void LocalMapper::CullKeyframes(KeyframeId id) {
  Keyframe* kf = map_->keyframe(id);
  if (kf == nullptr) return;
  std::vector<Keyframe*> neighbours;
  map_->BestCovisible(*kf, 1000, &neighbours);
  // By id: erasing a keyframe frees it, and changes its neighbours' redundancy.
  std::vector<KeyframeId> candidates;
  candidates.reserve(neighbours.size());
  for (const Keyframe* n : neighbours) candidates.push_back(n->id);
  int culled = 0;
  for (KeyframeId candidate : candidates) {
    if (culled >= options_.max_keyframes_culled_per_step) break;
    if (candidate == map_->first_keyframe() || candidate == id) continue;
    const Keyframe* n = map_->keyframe(candidate);
    if (n == nullptr || !IsRedundant(*n)) continue;
    if (!map_->EraseKeyframe(candidate)) continue;
    ++culled;
    erased_.push_back(candidate);
  }
  std::lock_guard lock(stats_mutex_);
  stats_.keyframes_culled += culled;
}

void LocalMapper::PublishChanges(bool loop_correction) {
  if (publisher_ == nullptr) return;
  std::lock_guard publish_lock(publish_mutex_);
  MapUpdate update;
  update.loop_correction = loop_correction;
  {
    std::lock_guard lock(map_->mutex());
    update.diff = map_->TakeDiff();
    for (const auto* list : {&update.diff.added_points, &update.diff.moved_points}) {
      for (PointId id : *list) {
        if (const MapPoint* p = map_->point(id)) {
          update.point_positions.emplace_back(id, p->position_world.cast<float>());
        }
      }
    }
    for (const auto* list : {&update.diff.added_keyframes, &update.diff.moved_keyframes}) {
      for (KeyframeId id : *list) {
        if (const Keyframe* k = map_->keyframe(id)) {
          update.keyframe_poses.emplace_back(id, k->cam_from_world);
        }
      }
    }
    update.num_keyframes = map_->NumKeyframes();
    update.num_points = map_->NumPoints();
  }
  publisher_->OnMapUpdate(update);
}

}  // namespace fathom
