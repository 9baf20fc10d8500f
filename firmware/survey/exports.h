// Exports of a survey to photogrammetry software: a COLMAP project (text model, images,
// database) and a Metashape reference CSV (docs/formats.md, "Exports").
#pragma once

#include "firmware/survey/survey_format.h"

#include <array>
#include <string>
#include <vector>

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
//   rig_config.json        the stereo rig for `colmap rig_bundle_adjuster --rig_config_path`:
//                          camera 1 the reference, camera 2 at cam1_from_cam0
//                          (WriteColmapRigConfig)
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

// COLMAP's rig configuration (COLMAP 3.8, src/exe/sfm.cc ReadCameraRigConfig): one rig, camera 1
// (images "left/...") the reference, camera 2 ("right/...") with rel_qvec (w x y z) / rel_tvec
// its pose from the reference, cam1_from_cam0. Snapshots pair left/<t>.png with right/<t>.png.
bool WriteColmapRigConfig(const RigCalibration& rig, const std::string& path, std::string* error);

// The trajectory in KITTI odometry's form: DIR/poses.txt, one line per trajectory.csv row, the
// 3×4 matrix (12 numbers, row-major) taking points of cam0 at that frame into the first row's
// cam0 frame (the devkit's "poses/XX.txt"), and DIR/times.txt, the row's time in seconds from
// the first. False with one sentence on error.
bool ExportKitti(const Survey& survey, const std::string& out_dir, int* rows, std::string* error);

// `points` as binary little-endian PLY: double x y z (world, metres), float mean_gsd (m), uint
// multiplicity, uchar red green blue: the colour of the point in the first saved left image
// observing it (observations.csv), grey when none does.
bool ExportBinaryPly(const Survey& survey, const std::vector<SparsePoint>& points,
                     const std::string& out_ply, std::string* error);

// Metashape cameras XML (the "Agisoft XML" of File > Import/Export Cameras): sensor 0 the left
// camera and sensor 1 the right with master_id 0 and its fixed offset (location: the right
// camera's centre in the left camera's frame, metres; rotation: right-to-left, row-major), each
// with its calibration (f = fy and b1 = fx − fy in pixels, cx cy from the image centre, k1 k2 k3
// and Metashape's p1 = OpenCV's p2, p2 = p1; fisheye cameras as type "fisheye" with k1..k4);
// one camera per image, labelled <t_ns>_L / <t_ns>_R, the right one naming its pair's left as
// master_id, each with its camera-to-world 4×4 transform (row-major; Metashape's camera axes are
// fathom's: x right, y down, z forward). Images are linked under those labels into
// "<xml stem>_images/" as for the reference CSV.
bool ExportMetashapeXml(const Survey& survey, const std::string& out_xml, int* cameras,
                        std::string* error);

// ω, φ, κ (radians) of a camera-to-world rotation for the classical axes; and back.
std::array<double, 3> OmegaPhiKappaFromRotation(const Eigen::Matrix3d& world_from_photo);
Eigen::Matrix3d RotationFromOmegaPhiKappa(double omega, double phi, double kappa);
// world_from_photo for a camera pose in fathom's convention (x right, y down, z forward).
Eigen::Matrix3d PhotogrammetricRotation(const Rigid3d& world_from_cam);

}  // namespace fathom
