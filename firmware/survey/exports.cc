// Exports of a survey to photogrammetry software: a COLMAP project (text model, images,
// database) and a Metashape reference CSV (docs/formats.md, "Exports").
#include "firmware/survey/exports.h"

#include <sqlite3.h>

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
