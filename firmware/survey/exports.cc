// Exports of a survey to photogrammetry software: a COLMAP project (text model, images,
// database) and a Metashape reference CSV (docs/formats.md, "Exports").
#include "firmware/survey/exports.h"

#include <opencv2/imgcodecs.hpp>
#include <sqlite3.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <unordered_map>

namespace fathom {
namespace {

namespace fs = std::filesystem;

bool Fail(std::string* error, const std::string& message) {
  if (error) *error = message;
  return false;
}

// COLMAP's camera model ids and parameter lists.
struct ColmapCamera {
  int model_id = 1;
  const char* model_name = "PINHOLE";
  std::vector<double> params;
};

ColmapCamera ToColmap(const CameraModel& c) {
  ColmapCamera out;
  // COLMAP puts the top-left pixel's centre at (0.5, 0.5), OpenCV at (0, 0).
  const double cx = c.cx + 0.5, cy = c.cy + 0.5;
  const auto& d = c.distortion;
  if (c.type == CameraModelType::kFisheyeKb4) {
    out.model_id = 5;
    out.model_name = "OPENCV_FISHEYE";
    out.params = {c.fx, c.fy, cx, cy, d[0], d[1], d[2], d[3]};
  } else if (!c.HasDistortion()) {
    out.model_id = 1;
    out.model_name = "PINHOLE";
    out.params = {c.fx, c.fy, cx, cy};
  } else if (d[4] == 0.0) {
    out.model_id = 4;
    out.model_name = "OPENCV";
    out.params = {c.fx, c.fy, cx, cy, d[0], d[1], d[2], d[3]};
  } else {
    out.model_id = 6;
    out.model_name = "FULL_OPENCV";
    out.params = {c.fx, c.fy, cx, cy, d[0], d[1], d[2], d[3], d[4], 0.0, 0.0, 0.0};
  }
  return out;
}

// Hard link, else copy; false when neither works.
bool LinkOrCopy(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::remove(to, ec);
  fs::create_hard_link(from, to, ec);
  if (!ec) return true;
  return fs::copy_file(from, to, fs::copy_options::overwrite_existing, ec);
}

struct ExportImage {
  uint32_t id = 0;
  int camera = 0;      // 0 left, 1 right
  std::string name;    // relative to images/
  std::string source;  // path in the survey
  Rigid3d cam_from_world;
  struct Point2D {
    double x, y;          // COLMAP convention
    uint64_t point3d_id;  // 0: none
  };
  std::vector<Point2D> points;
};

// A map point's position refined to its track in the fixed poses: Gauss–Newton on the
// reprojection error (COLMAP pixels), then the observations further than `max_error_px` are
// dropped and the rest refined again. False when fewer than two observations remain or the
// point cannot be imaged by one of them.
bool Reintersect(const std::array<CameraModel, 2>& cameras, const std::vector<ExportImage>& images,
                 double max_error_px, Eigen::Vector3d* position,
                 std::vector<std::pair<uint32_t, uint32_t>>* track) {
  auto residual = [&](const std::pair<uint32_t, uint32_t>& element, const Eigen::Vector3d& x,
                      Eigen::Vector2d* r, Eigen::Matrix<double, 2, 3>* jacobian) {
    const ExportImage& im = images[element.first - 1];
    const ExportImage::Point2D& obs = im.points[element.second];
    Eigen::Vector2d px;
    Eigen::Matrix<double, 2, 3> d_px_d_cam;
    if (!cameras[im.camera].Project(im.cam_from_world * x, &px, &d_px_d_cam)) return false;
    *r = px + Eigen::Vector2d(0.5, 0.5) - Eigen::Vector2d(obs.x, obs.y);
    if (jacobian) *jacobian = d_px_d_cam * im.cam_from_world.RotationMatrix();
    return true;
  };
  for (int round = 0; round < 2; ++round) {
    for (int iteration = 0; iteration < 10; ++iteration) {
      Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
      Eigen::Vector3d g = Eigen::Vector3d::Zero();
      for (const auto& element : *track) {
        Eigen::Vector2d r;
        Eigen::Matrix<double, 2, 3> j;
        if (!residual(element, *position, &r, &j)) return false;
        h += j.transpose() * j;
        g += j.transpose() * r;
      }
      const Eigen::Vector3d step = h.ldlt().solve(-g);
      if (!step.allFinite()) return false;
      *position += step;
      if (step.norm() < 1e-9 * (1.0 + position->norm())) break;
    }
    const size_t before = track->size();
    std::erase_if(*track, [&](const std::pair<uint32_t, uint32_t>& element) {
      Eigen::Vector2d r;
      return !residual(element, *position, &r, nullptr) || r.norm() > max_error_px;
    });
    if (track->size() < 2) return false;
    if (track->size() == before) break;
  }
  return true;
}

}  // namespace

bool WriteColmapRigConfig(const RigCalibration& rig, const std::string& path, std::string* error) {
  // COLMAP's rel_qvec/rel_tvec are camera_from_ref (its CameraRig::ComputeRelativePose), qvec
  // in w x y z order; images are told apart by these prefixes of their names in images.txt.
  const Eigen::Quaterniond& q = rig.cam1_from_cam0.rotation();
  const Eigen::Vector3d& t = rig.cam1_from_cam0.translation();
  std::ofstream out(path);
  char buffer[512];
  std::snprintf(buffer, sizeof(buffer),
                "[\n  {\n    \"ref_camera_id\": 1,\n    \"cameras\": [\n"
                "      {\"camera_id\": 1, \"image_prefix\": \"left/\", \"rel_tvec\": [0, 0, 0], "
                "\"rel_qvec\": [1, 0, 0, 0]},\n"
                "      {\"camera_id\": 2, \"image_prefix\": \"right/\", "
                "\"rel_tvec\": [%.17g, %.17g, %.17g], \"rel_qvec\": [%.17g, %.17g, %.17g, %.17g]}\n"
                "    ]\n  }\n]\n",
                t.x(), t.y(), t.z(), q.w(), q.x(), q.y(), q.z());
  out << buffer;
  if (!out) return Fail(error, path + ": cannot write the COLMAP rig configuration");
  return true;
}

namespace {

bool Exec(sqlite3* db, const char* sql, std::string* error) {
  char* message = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &message) != SQLITE_OK) {
    const std::string m = message ? message : "unknown";
    sqlite3_free(message);
    return Fail(error, std::string("database.db: ") + m);
  }
  return true;
}

// The tables of COLMAP 3.8's database (src/base/database.cc), so that COLMAP opens the file as
// its own (it creates missing tables with IF NOT EXISTS and would find these).
constexpr const char* kColmapSchema = R"sql(
CREATE TABLE IF NOT EXISTS cameras (camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  model INTEGER NOT NULL, width INTEGER NOT NULL, height INTEGER NOT NULL, params BLOB,
  prior_focal_length INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  name TEXT NOT NULL UNIQUE, camera_id INTEGER NOT NULL, prior_qw REAL, prior_qx REAL,
  prior_qy REAL, prior_qz REAL, prior_tx REAL, prior_ty REAL, prior_tz REAL,
  CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),
  FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX IF NOT EXISTS index_name ON images(name);
CREATE TABLE IF NOT EXISTS keypoints (image_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS descriptors (image_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS matches (pair_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB);
CREATE TABLE IF NOT EXISTS two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL,
  F BLOB, E BLOB, H BLOB, qvec BLOB, tvec BLOB);
)sql";

bool WriteDatabase(const std::string& path, const std::array<CameraModel, 2>& cameras,
                   const std::vector<ExportImage>& images, int min_shared, int* pairs_written,
                   std::string* error) {
  std::error_code ec;
  fs::remove(path, ec);
  sqlite3* db = nullptr;
  if (sqlite3_open(path.c_str(), &db) != SQLITE_OK) {
    sqlite3_close(db);
    return Fail(error, path + ": cannot create the SQLite database");
  }
  bool ok = Exec(db, kColmapSchema, error) && Exec(db, "BEGIN TRANSACTION;", error);
  sqlite3_stmt* stmt = nullptr;
  auto prepare = [&](const char* sql) {
    sqlite3_finalize(stmt);
    stmt = nullptr;
    if (sqlite3_prepare_v2(db, sql, -1, &stmt, nullptr) != SQLITE_OK) {
      ok = Fail(error, std::string("database.db: ") + sqlite3_errmsg(db));
    }
    return ok;
  };
  auto step = [&] {
    if (sqlite3_step(stmt) != SQLITE_DONE) {
      ok = Fail(error, std::string("database.db: ") + sqlite3_errmsg(db));
    }
    sqlite3_reset(stmt);
    return ok;
  };
  if (ok && prepare("INSERT INTO cameras VALUES (?, ?, ?, ?, ?, 1);")) {
    for (int c = 0; c < 2 && ok; ++c) {
      const ColmapCamera cc = ToColmap(cameras[c]);
      sqlite3_bind_int(stmt, 1, c + 1);
      sqlite3_bind_int(stmt, 2, cc.model_id);
      sqlite3_bind_int(stmt, 3, cameras[c].width);
      sqlite3_bind_int(stmt, 4, cameras[c].height);
      sqlite3_bind_blob(stmt, 5, cc.params.data(), int(cc.params.size() * sizeof(double)),
                        SQLITE_TRANSIENT);
      step();
    }
  }
  if (ok && prepare("INSERT INTO images VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?);")) {
    for (const ExportImage& im : images) {
      if (!ok) break;
      const Eigen::Quaterniond& q = im.cam_from_world.rotation();
      const Eigen::Vector3d& t = im.cam_from_world.translation();
      sqlite3_bind_int(stmt, 1, int(im.id));
      sqlite3_bind_text(stmt, 2, im.name.c_str(), -1, SQLITE_TRANSIENT);
      sqlite3_bind_int(stmt, 3, im.camera + 1);
      const double prior[7] = {q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z()};
      for (int i = 0; i < 7; ++i) sqlite3_bind_double(stmt, 4 + i, prior[i]);
      step();
    }
  }
  if (ok && prepare("INSERT INTO keypoints VALUES (?, ?, 2, ?);")) {
    std::vector<float> data;
    for (const ExportImage& im : images) {
      if (!ok) break;
      data.clear();
      for (const auto& p : im.points) {
        data.push_back(float(p.x));
        data.push_back(float(p.y));
      }
      sqlite3_bind_int(stmt, 1, int(im.id));
      sqlite3_bind_int(stmt, 2, int(im.points.size()));
      sqlite3_bind_blob(stmt, 3, data.data(), int(data.size() * sizeof(float)), SQLITE_TRANSIENT);
      step();
    }
  }
  // Matches: every pair of images sharing enough tie points; the correspondences are exact
  // (same map point), so they are the verified inliers too (config 2: calibrated).
  int pairs = 0;
  if (ok) {
    std::vector<std::unordered_map<uint64_t, uint32_t>> index(images.size());
    for (size_t i = 0; i < images.size(); ++i) {
      for (uint32_t k = 0; k < images[i].points.size(); ++k) {
        if (images[i].points[k].point3d_id != 0) index[i][images[i].points[k].point3d_id] = k;
      }
    }
    sqlite3_stmt* matches = nullptr;
    sqlite3_stmt* geometries = nullptr;
    ok = sqlite3_prepare_v2(db, "INSERT INTO matches VALUES (?, ?, 2, ?);", -1, &matches,
                            nullptr) == SQLITE_OK &&
         sqlite3_prepare_v2(db,
                            "INSERT INTO two_view_geometries VALUES (?, ?, 2, ?, 2, NULL, NULL, "
                            "NULL, NULL, NULL);",
                            -1, &geometries, nullptr) == SQLITE_OK;
    if (!ok) Fail(error, std::string("database.db: ") + sqlite3_errmsg(db));
    std::vector<uint32_t> data;
    for (size_t i = 0; i < images.size() && ok; ++i) {
      for (size_t j = i + 1; j < images.size() && ok; ++j) {
        data.clear();
        for (const auto& [point, k] : index[i]) {
          const auto it = index[j].find(point);
          if (it == index[j].end()) continue;
          data.push_back(k);
          data.push_back(it->second);
        }
        if (static_cast<int>(data.size() / 2) < min_shared) continue;
        // COLMAP's pair id: 2147483647 · id1 + id2 with id1 < id2 (and the columns swapped
        // accordingly; ids grow with the index here, so they already are in order).
        const int64_t pair_id = 2147483647LL * images[i].id + images[j].id;
        for (sqlite3_stmt* s : {matches, geometries}) {
          sqlite3_bind_int64(s, 1, pair_id);
          sqlite3_bind_int(s, 2, int(data.size() / 2));
          sqlite3_bind_blob(s, 3, data.data(), int(data.size() * sizeof(uint32_t)),
                            SQLITE_TRANSIENT);
          if (sqlite3_step(s) != SQLITE_DONE) {
            ok = Fail(error, std::string("database.db: ") + sqlite3_errmsg(db));
          }
          sqlite3_reset(s);
        }
        ++pairs;
      }
    }
    sqlite3_finalize(matches);
    sqlite3_finalize(geometries);
  }
  sqlite3_finalize(stmt);
  if (ok) ok = Exec(db, "COMMIT;", error);
  sqlite3_close(db);
  *pairs_written = pairs;
  return ok;
}

}  // namespace

bool ExportColmap(const Survey& survey, const std::string& out_dir,
                  const ColmapExportOptions& options, ColmapExportStats* stats,
                  std::string* error) {
  ColmapExportStats local;
  if (!stats) stats = &local;
  *stats = {};
  if (survey.images.empty()) return Fail(error, survey.dir + ": images.csv lists no saved pair");
  std::error_code ec;
  const fs::path root(out_dir);
  fs::create_directories(root / "sparse" / "0", ec);
  if (!ec) fs::create_directories(root / "images" / "left", ec);
  if (!ec) fs::create_directories(root / "images" / "right", ec);
  if (ec) return Fail(error, out_dir + ": cannot create the export folder: " + ec.message());

  // Images, in images.csv order: left 2k+1, right 2k+2.
  std::vector<ExportImage> images;
  std::map<std::pair<int64_t, int>, size_t> by_time_camera;
  for (size_t k = 0; k < survey.images.size(); ++k) {
    const ImageRow& row = survey.images[k];
    for (int c = 0; c < 2; ++c) {
      ExportImage im;
      im.id = static_cast<uint32_t>(2 * k + 1 + c);
      im.camera = c;
      im.source = survey.dir + "/" + (c == 0 ? row.left_image : row.right_image);
      im.name = std::string(c == 0 ? "left/" : "right/") + fs::path(im.source).filename().string();
      im.cam_from_world = (c == 0 ? row.world_from_cam0 : row.world_from_cam1).Inverse();
      by_time_camera[{row.t_ns, c}] = images.size();
      images.push_back(std::move(im));
    }
  }

  // Tracks from observations of known points; keep points seen in at least two images.
  std::unordered_map<uint64_t, size_t> point_index;
  for (size_t i = 0; i < survey.points.size(); ++i) point_index[survey.points[i].id] = i;
  std::vector<std::vector<std::pair<uint32_t, uint32_t>>> tracks(survey.points.size());
  for (const Observation& obs : survey.observations) {
    const auto im = by_time_camera.find({obs.t_ns, obs.camera});
    const auto pt = point_index.find(obs.point_id);
    if (im == by_time_camera.end() || pt == point_index.end()) continue;
    ExportImage& image = images[im->second];
    tracks[pt->second].push_back({image.id, static_cast<uint32_t>(image.points.size())});
    image.points.push_back({obs.u + 0.5, obs.v + 0.5, 0});
  }
  std::vector<char> exported(survey.points.size(), 0);
  std::vector<Eigen::Vector3d> positions(survey.points.size());
  for (size_t i = 0; i < tracks.size(); ++i) {
    positions[i] = survey.points[i].position;
    if (tracks[i].size() < 2) continue;
    if (options.reintersect_max_error_px > 0.0) {
      const size_t observed = tracks[i].size();
      const bool ok = Reintersect(survey.rig.cameras, images, options.reintersect_max_error_px,
                                  &positions[i], &tracks[i]);
      stats->observations_filtered += static_cast<int>(observed - (ok ? tracks[i].size() : 0));
      if (!ok) continue;
    }
    exported[i] = 1;
    for (const auto& [image_id, idx] : tracks[i]) {
      images[image_id - 1].points[idx].point3d_id = survey.points[i].id + 1;
    }
  }

  // cameras.txt
  {
    std::ofstream out(root / "sparse" / "0" / "cameras.txt");
    out << "# Camera list with one line of data per camera:\n"
           "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
           "# Number of cameras: 2 (1 = left, 2 = right), written by fathom export colmap\n";
    char buffer[64];
    for (int c = 0; c < 2; ++c) {
      const ColmapCamera cc = ToColmap(survey.rig.cameras[c]);
      out << c + 1 << " " << cc.model_name << " " << survey.rig.cameras[c].width << " "
          << survey.rig.cameras[c].height;
      for (double p : cc.params) {
        std::snprintf(buffer, sizeof(buffer), " %.17g", p);
        out << buffer;
      }
      out << "\n";
    }
    if (!out) return Fail(error, out_dir + "/sparse/0/cameras.txt: cannot write");
  }
  stats->cameras = 2;

  // points3D.txt, with each point's mean reprojection error in the exported poses.
  double error_sum = 0.0;
  int error_count = 0;
  {
    std::ofstream out(root / "sparse" / "0" / "points3D.txt");
    out << "# 3D point list with one line of data per point:\n"
           "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n";
    char buffer[160];
    for (size_t i = 0; i < survey.points.size(); ++i) {
      if (!exported[i]) continue;
      const SparsePoint& p = survey.points[i];
      const Eigen::Vector3d& position = positions[i];
      double point_error = 0.0;
      for (const auto& [image_id, idx] : tracks[i]) {
        const ExportImage& im = images[image_id - 1];
        Eigen::Vector2d px;
        if (!survey.rig.cameras[im.camera].Project(im.cam_from_world * position, &px)) continue;
        point_error +=
            (px + Eigen::Vector2d(0.5, 0.5) - Eigen::Vector2d(im.points[idx].x, im.points[idx].y))
                .norm();
      }
      point_error /= tracks[i].size();
      error_sum += point_error * tracks[i].size();
      error_count += tracks[i].size();
      uint8_t rgb[3];
      GsdClassColour(p.gsd_class, rgb);
      std::snprintf(buffer, sizeof(buffer), "%" PRIu64 " %.10g %.10g %.10g %u %u %u %.6g", p.id + 1,
                    position.x(), position.y(), position.z(), rgb[0], rgb[1], rgb[2], point_error);
      out << buffer;
      for (const auto& [image_id, idx] : tracks[i]) out << " " << image_id << " " << idx;
      out << "\n";
      ++stats->points;
      stats->observations += tracks[i].size();
    }
    if (!out) return Fail(error, out_dir + "/sparse/0/points3D.txt: cannot write");
  }
  stats->mean_reprojection_error_px = error_count > 0 ? error_sum / error_count : 0.0;

  // images.txt
  {
    std::ofstream out(root / "sparse" / "0" / "images.txt");
    out << "# Image list with two lines of data per image:\n"
           "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
           "#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
    char buffer[256];
    for (const ExportImage& im : images) {
      const Eigen::Quaterniond& q = im.cam_from_world.rotation();
      const Eigen::Vector3d& t = im.cam_from_world.translation();
      std::snprintf(buffer, sizeof(buffer), "%u %.17g %.17g %.17g %.17g %.17g %.17g %.17g %d %s\n",
                    im.id, q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z(), im.camera + 1,
                    im.name.c_str());
      out << buffer;
      bool first = true;
      for (const auto& p : im.points) {
        if (p.point3d_id == 0) {
          std::snprintf(buffer, sizeof(buffer), "%s%.3f %.3f -1", first ? "" : " ", p.x, p.y);
        } else {
          std::snprintf(buffer, sizeof(buffer), "%s%.3f %.3f %" PRIu64, first ? "" : " ", p.x, p.y,
                        p.point3d_id);
        }
        out << buffer;
        first = false;
      }
      out << "\n";
    }
    if (!out) return Fail(error, out_dir + "/sparse/0/images.txt: cannot write");
  }
  stats->images = static_cast<int>(images.size());
  if (!WriteColmapRigConfig(survey.rig, (root / "rig_config.json").string(), error)) return false;

  if (options.link_images) {
    for (const ExportImage& im : images) {
      if (!LinkOrCopy(im.source, root / "images" / im.name)) {
        return Fail(error, im.source + ": cannot link or copy the image into " + out_dir +
                               "/images (is it missing? run fathom survey check)");
      }
    }
  }
  if (options.write_database &&
      !WriteDatabase((root / "database.db").string(), survey.rig.cameras, images,
                     options.min_shared_points, &stats->image_pairs, error)) {
    return false;
  }
  return true;
}

bool ExportKitti(const Survey& survey, const std::string& out_dir, int* rows, std::string* error) {
  if (survey.trajectory.empty()) return Fail(error, survey.dir + ": trajectory.csv has no rows");
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) return Fail(error, out_dir + ": cannot create: " + ec.message());
  std::ofstream poses(fs::path(out_dir) / "poses.txt"), times(fs::path(out_dir) / "times.txt");
  const Rigid3d first_from_world = survey.trajectory.front().world_from_cam0.Inverse();
  const int64_t t0 = survey.trajectory.front().t_ns;
  char buffer[512];
  for (const TrajectoryRow& row : survey.trajectory) {
    const Rigid3d first_from_cam = first_from_world * row.world_from_cam0;
    const Eigen::Matrix3d r = first_from_cam.RotationMatrix();
    const Eigen::Vector3d& t = first_from_cam.translation();
    std::snprintf(buffer, sizeof(buffer),
                  "%.9e %.9e %.9e %.9e %.9e %.9e %.9e %.9e %.9e %.9e %.9e %.9e\n", r(0, 0), r(0, 1),
                  r(0, 2), t.x(), r(1, 0), r(1, 1), r(1, 2), t.y(), r(2, 0), r(2, 1), r(2, 2),
                  t.z());
    poses << buffer;
    std::snprintf(buffer, sizeof(buffer), "%.6e\n", (row.t_ns - t0) * 1e-9);
    times << buffer;
  }
  if (!poses || !times) return Fail(error, out_dir + ": cannot write poses.txt or times.txt");
  if (rows) *rows = static_cast<int>(survey.trajectory.size());
  return true;
}

bool ExportBinaryPly(const Survey& survey, const std::vector<SparsePoint>& points,
                     const std::string& out_ply, std::string* error) {
  // The first left observation of each point, by image.
  std::unordered_map<uint64_t, std::pair<int64_t, Eigen::Vector2f>> first;
  for (const Observation& o : survey.observations) {
    if (o.camera == 0) first.try_emplace(o.point_id, o.t_ns, Eigen::Vector2f(o.u, o.v));
  }
  std::map<int64_t, std::string> image_of;
  for (const ImageRow& row : survey.images) image_of[row.t_ns] = survey.dir + "/" + row.left_image;
  std::map<int64_t, std::vector<size_t>> by_image;
  for (size_t i = 0; i < points.size(); ++i) {
    const auto it = first.find(points[i].id);
    if (it != first.end() && image_of.count(it->second.first))
      by_image[it->second.first].push_back(i);
  }
  std::vector<std::array<uint8_t, 3>> colour(points.size(), {128, 128, 128});
  for (const auto& [t_ns, indices] : by_image) {
    const cv::Mat image = cv::imread(image_of[t_ns], cv::IMREAD_COLOR);  // BGR
    if (image.empty()) continue;
    for (size_t i : indices) {
      const Eigen::Vector2f& uv = first[points[i].id].second;
      const int x = std::clamp(static_cast<int>(std::lround(uv.x())), 0, image.cols - 1);
      const int y = std::clamp(static_cast<int>(std::lround(uv.y())), 0, image.rows - 1);
      const cv::Vec3b bgr = image.at<cv::Vec3b>(y, x);
      colour[i] = {bgr[2], bgr[1], bgr[0]};
    }
  }
  std::ofstream out(out_ply, std::ios::binary | std::ios::trunc);
  out << "ply\nformat binary_little_endian 1.0\n"
         "comment fathom tie points: mean_gsd in metres, multiplicity = saved stereo pairs "
         "observing the point, colour from the first saved left image observing it\n"
      << "element vertex " << points.size() << "\n"
      << "property double x\nproperty double y\nproperty double z\nproperty float mean_gsd\n"
         "property uint multiplicity\nproperty uchar red\nproperty uchar green\n"
         "property uchar blue\nend_header\n";
  static_assert(std::endian::native == std::endian::little, "PLY written little-endian as is");
  for (size_t i = 0; i < points.size(); ++i) {
    const SparsePoint& p = points[i];
    const double xyz[3] = {p.position.x(), p.position.y(), p.position.z()};
    const float gsd = p.mean_gsd_m;
    const uint32_t m = p.multiplicity;
    out.write(reinterpret_cast<const char*>(xyz), sizeof(xyz));
    out.write(reinterpret_cast<const char*>(&gsd), sizeof(gsd));
    out.write(reinterpret_cast<const char*>(&m), sizeof(m));
    out.write(reinterpret_cast<const char*>(colour[i].data()), 3);
  }
  if (!out) return Fail(error, out_ply + ": cannot write");
  return true;
}

namespace {

void AppendMetashapeSensor(const CameraModel& c, int id, const Rigid3d* cam0_from_cam1,
                           std::ostream& out) {
  char b[512];
  const bool fisheye = c.type == CameraModelType::kFisheyeKb4;
  std::snprintf(b, sizeof(b), "      <sensor id=\"%d\" label=\"%s\" type=\"%s\"%s>\n", id,
                id == 0 ? "left" : "right", fisheye ? "fisheye" : "frame",
                cam0_from_cam1 ? " master_id=\"0\"" : "");
  out << b;
  std::snprintf(b, sizeof(b), "        <resolution width=\"%d\" height=\"%d\"/>\n", c.width,
                c.height);
  out << b;
  if (c.pixel_pitch_um > 0.0) {
    std::snprintf(b, sizeof(b),
                  "        <property name=\"pixel_width\" value=\"%.6g\"/>\n"
                  "        <property name=\"pixel_height\" value=\"%.6g\"/>\n"
                  "        <property name=\"focal_length\" value=\"%.6g\"/>\n",
                  c.pixel_pitch_um * 1e-3, c.pixel_pitch_um * 1e-3, c.fy * c.pixel_pitch_um * 1e-3);
    out << b;
  }
  out << "        <property name=\"fixed\" value=\"true\"/>\n";
  std::snprintf(b, sizeof(b),
                "        <calibration type=\"%s\" class=\"adjusted\">\n"
                "          <resolution width=\"%d\" height=\"%d\"/>\n"
                "          <f>%.10g</f>\n          <cx>%.10g</cx>\n          <cy>%.10g</cy>\n"
                "          <b1>%.10g</b1>\n",
                fisheye ? "fisheye" : "frame", c.width, c.height, c.fy, c.cx + 0.5 - c.width / 2.0,
                c.cy + 0.5 - c.height / 2.0, c.fx - c.fy);
  out << b;
  const auto& d = c.distortion;
  if (fisheye) {
    std::snprintf(b, sizeof(b),
                  "          <k1>%.10g</k1>\n          <k2>%.10g</k2>\n          <k3>%.10g</k3>\n"
                  "          <k4>%.10g</k4>\n",
                  d[0], d[1], d[2], d[3]);
  } else {
    std::snprintf(b, sizeof(b),
                  "          <k1>%.10g</k1>\n          <k2>%.10g</k2>\n          <k3>%.10g</k3>\n"
                  "          <p1>%.10g</p1>\n          <p2>%.10g</p2>\n",
                  d[0], d[1], d[4], d[3], d[2]);
  }
  out << b << "        </calibration>\n";
  if (cam0_from_cam1) {
    const Eigen::Vector3d& t = cam0_from_cam1->translation();
    const Eigen::Matrix3d r = cam0_from_cam1->RotationMatrix();
    std::snprintf(b, sizeof(b),
                  "        <location x=\"%.10g\" y=\"%.10g\" z=\"%.10g\" fixed=\"true\"/>\n"
                  "        <rotation fixed=\"true\">%.10g %.10g %.10g %.10g %.10g %.10g %.10g "
                  "%.10g %.10g</rotation>\n",
                  t.x(), t.y(), t.z(), r(0, 0), r(0, 1), r(0, 2), r(1, 0), r(1, 1), r(1, 2),
                  r(2, 0), r(2, 1), r(2, 2));
    out << b;
  }
  out << "      </sensor>\n";
}

void AppendMetashapeCamera(int id, int sensor, const std::string& label, int master,
                           const Rigid3d& world_from_cam, std::ostream& out) {
  char b[640];
  const Eigen::Matrix3d r = world_from_cam.RotationMatrix();
  const Eigen::Vector3d& t = world_from_cam.translation();
  std::snprintf(b, sizeof(b),
                "      <camera id=\"%d\" sensor_id=\"%d\" label=\"%s\"%s>\n        <transform>"
                "%.12g %.12g %.12g %.12g %.12g %.12g %.12g %.12g %.12g %.12g %.12g %.12g 0 0 0 1"
                "</transform>\n      </camera>\n",
                id, sensor, label.c_str(),
                master >= 0 ? (" master_id=\"" + std::to_string(master) + "\"").c_str() : "",
                r(0, 0), r(0, 1), r(0, 2), t.x(), r(1, 0), r(1, 1), r(1, 2), t.y(), r(2, 0),
                r(2, 1), r(2, 2), t.z());
  out << b;
}

}  // namespace

bool ExportMetashapeXml(const Survey& survey, const std::string& out_xml, int* cameras,
                        std::string* error) {
  const fs::path xml_path(out_xml);
  const fs::path image_dir = xml_path.parent_path() / (xml_path.stem().string() + "_images");
  std::error_code ec;
  fs::create_directories(image_dir, ec);
  if (ec) return Fail(error, image_dir.string() + ": cannot create: " + ec.message());
  std::ofstream out(out_xml);
  if (!out) return Fail(error, out_xml + ": cannot create the file");
  const Rigid3d cam0_from_cam1 = survey.rig.cam1_from_cam0.Inverse();
  out << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<document version=\"1.5.0\">\n"
         "  <chunk label=\"fathom survey\" enabled=\"true\">\n    <sensors next_id=\"2\">\n";
  AppendMetashapeSensor(survey.rig.cameras[0], 0, nullptr, out);
  AppendMetashapeSensor(survey.rig.cameras[1], 1, &cam0_from_cam1, out);
  out << "    </sensors>\n    <cameras next_id=\"" << 2 * survey.images.size()
      << "\" next_group_id=\"0\">\n";
  int id = 0;
  for (const ImageRow& row : survey.images) {
    for (int c = 0; c < 2; ++c) {
      const std::string label = std::to_string(row.t_ns) + (c == 0 ? "_L" : "_R");
      const std::string source = survey.dir + "/" + (c == 0 ? row.left_image : row.right_image);
      if (!LinkOrCopy(source, image_dir / (label + ".png"))) {
        return Fail(error, source +
                               ": cannot link or copy the image (is it missing? run fathom "
                               "survey check)");
      }
      AppendMetashapeCamera(id, c, label, c == 0 ? -1 : id - 1,
                            c == 0 ? row.world_from_cam0 : row.world_from_cam1, out);
      ++id;
    }
  }
  out << "    </cameras>\n  </chunk>\n</document>\n";
  if (!out) return Fail(error, out_xml + ": cannot write");
  if (cameras) *cameras = id;
  return true;
}

Eigen::Matrix3d RotationFromOmegaPhiKappa(double omega, double phi, double kappa) {
  return (Eigen::AngleAxisd(omega, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(phi, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(kappa, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

std::array<double, 3> OmegaPhiKappaFromRotation(const Eigen::Matrix3d& r) {
  const double phi = std::asin(std::clamp(r(0, 2), -1.0, 1.0));
  const double omega = std::atan2(-r(1, 2), r(2, 2));
  const double kappa = std::atan2(-r(0, 1), r(0, 0));
  return {omega, phi, kappa};
}

Eigen::Matrix3d PhotogrammetricRotation(const Rigid3d& world_from_cam) {
  return world_from_cam.RotationMatrix() * Eigen::Vector3d(1, -1, -1).asDiagonal();
}

bool ExportMetashape(const Survey& survey, const std::string& out_csv, int* lines,
                     std::string* error) {
  const fs::path csv_path(out_csv);
  const fs::path image_dir = csv_path.parent_path() / (csv_path.stem().string() + "_images");
  std::error_code ec;
  fs::create_directories(image_dir, ec);
  if (ec) return Fail(error, image_dir.string() + ": cannot create: " + ec.message());
  std::ofstream out(out_csv);
  if (!out) return Fail(error, out_csv + ": cannot create the file");
  out << "# fathom survey reference: camera centres (m, survey world frame) and omega phi kappa"
         " (deg; camera axes x right, y up, z back; R_cam_to_world = Rx(omega) Ry(phi) "
         "Rz(kappa))\n"
         "label,x,y,z,omega,phi,kappa\n";
  int count = 0;
  char buffer[256];
  for (const ImageRow& row : survey.images) {
    for (int c = 0; c < 2; ++c) {
      const Rigid3d& pose = c == 0 ? row.world_from_cam0 : row.world_from_cam1;
      const std::string label = std::to_string(row.t_ns) + (c == 0 ? "_L.png" : "_R.png");
      const std::string source = survey.dir + "/" + (c == 0 ? row.left_image : row.right_image);
      if (!LinkOrCopy(source, image_dir / label)) {
        return Fail(error, source +
                               ": cannot link or copy the image (is it missing? run fathom "
                               "survey check)");
      }
      const std::array<double, 3> opk = OmegaPhiKappaFromRotation(PhotogrammetricRotation(pose));
      const Eigen::Vector3d& p = pose.translation();
      constexpr double kDeg = 180.0 / M_PI;
      std::snprintf(buffer, sizeof(buffer), "%s,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f\n", label.c_str(),
                    p.x(), p.y(), p.z(), opk[0] * kDeg, opk[1] * kDeg, opk[2] * kDeg);
      out << buffer;
      ++count;
    }
  }
  if (!out) return Fail(error, out_csv + ": cannot write");
  if (lines) *lines = count;
  return true;
}

}  // namespace fathom
