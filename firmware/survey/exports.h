// Exports of a survey to photogrammetry software: a COLMAP project (text model, images,
// database) and a Metashape reference CSV (docs/formats.md, "Exports").
#pragma once

#include "firmware/survey/survey_format.h"

#include <array>
#include <string>

namespace fathom {

struct ColmapExportOptions {
  bool link_images = true;     // hard-link (or copy) the images into DIR/images
  bool write_database = true;  // DIR/database.db with keypoints and matches (SQLite)
  int min_shared_points = 15;  // image pairs sharing fewer tie points get no match entry
  // Each point is re-intersected from its observations in the exported (fixed) poses, starting
  // at the map's position, and observations further than this from its reprojection are left
  // out of its track (COLMAP's own filter_max_reproj_error); 0: the map positions as they are.
  double reintersect_max_error_px = 4.0;
};

struct ColmapExportStats {
  int cameras = 0;
  int images = 0;
  int points = 0;                           // points3D with a track of at least two images
  int observations = 0;                     // track elements
  int observations_filtered = 0;            // left out by the re-intersection's error filter
  int image_pairs = 0;                      // pairs written to the database
  double mean_reprojection_error_px = 0.0;  // of the exported points in the exported poses
};

// Writes a COLMAP project into `out_dir`:
//   sparse/0/cameras.txt   camera 1 = left, 2 = right (PINHOLE, OPENCV, FULL_OPENCV or
//                          OPENCV_FISHEYE after the calibration's model)
//   sparse/0/images.txt    left image k has id 2k+1, right 2k+2; qvec/tvec are cam_from_world
//   sparse/0/points3D.txt  the survey's map points with their tracks (observations.csv),
//                          re-intersected in the exported poses (ColmapExportOptions)
//   images/left/<t_ns>.png, images/right/<t_ns>.png  (names in images.txt: left/<t_ns>.png)
//   database.db            the same cameras, images, keypoints (the POINTS2D) and matches
// Pixel coordinates follow COLMAP (the top-left pixel's centre is 0.5, 0.5). False with one
// sentence in `error` on failure.
bool ExportColmap(const Survey& survey, const std::string& out_dir,
                  const ColmapExportOptions& options, ColmapExportStats* stats, std::string* error);

// Metashape reference CSV: one line per image (left and right), label,x,y,z,omega,phi,kappa.
// x y z: the camera centre in the survey's world frame (metres). Angles in degrees, the
// classical photogrammetric convention: with the camera axes x right, y up, z backward (our
// camera frame turned by diag(1, −1, −1)), camera-to-world rotation R = Rx(ω)·Ry(φ)·Rz(κ).
// Metashape matches labels to photo file names, and both cameras' files are <t_ns>.png, so
// the labels are <t_ns>_L.png and <t_ns>_R.png and the images are hard-linked (or copied)
// under those names into "<csv stem>_images/" beside the CSV: add that folder's photos.
bool ExportMetashape(const Survey& survey, const std::string& out_csv, int* lines,
                     std::string* error);

// ω, φ, κ (radians) of a camera-to-world rotation for the classical axes; and back.
std::array<double, 3> OmegaPhiKappaFromRotation(const Eigen::Matrix3d& world_from_photo);
Eigen::Matrix3d RotationFromOmegaPhiKappa(double omega, double phi, double kappa);
// world_from_photo for a camera pose in fathom's convention (x right, y down, z forward).
Eigen::Matrix3d PhotogrammetricRotation(const Rigid3d& world_from_cam);

}  // namespace fathom
