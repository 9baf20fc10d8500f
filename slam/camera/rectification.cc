#include "slam/camera/rectification.h"

#include "slam/camera/remap_kernel.h"

#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <utility>

namespace fathom {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

// The largest squared normalised radius (x/z)² + (y/z)² any pixel of `camera` sees, sampled
// along the image border. Rays beyond it are outside the calibrated field; a radtan polynomial
// can fold back there and would map them to wrong pixels inside the image.
double MaxNormalisedRadius2(const CameraModel& camera) {
  double max_r2 = 0.0;
  const int steps = 64;
  for (int k = 0; k <= steps; ++k) {
    const double u = -0.5 + (camera.width) * k / static_cast<double>(steps);
    const double v = -0.5 + (camera.height) * k / static_cast<double>(steps);
    const Eigen::Vector2d samples[4] = {
        {u, -0.5}, {u, camera.height - 0.5}, {-0.5, v}, {camera.width - 0.5, v}};
    for (const Eigen::Vector2d& pixel : samples) {
      Eigen::Vector3d bearing;
      if (!camera.Unproject(pixel, &bearing) || bearing.z() <= 1e-6) continue;
      max_r2 = std::max(max_r2, (bearing.x() * bearing.x() + bearing.y() * bearing.y()) /
                                    (bearing.z() * bearing.z()));
    }
  }
  return max_r2;
}

RectifiedStereo Scaled(const RectifiedStereo& full, double scale) {
  RectifiedStereo out = full;
  out.width = static_cast<int>(std::lround(full.width * scale));
  out.height = static_cast<int>(std::lround(full.height * scale));
  out.focal_px = full.focal_px * scale;
  // Pixel centres: (u + 0.5) scales, so the principal point does the same.
  for (int i = 0; i < 2; ++i) out.cx[i] = (full.cx[i] + 0.5) * scale - 0.5;
  out.cy = (full.cy + 0.5) * scale - 0.5;
  return out;
}

}  // namespace

CameraModel RectifiedStereo::Camera(int i) const {
  return CameraModel::Pinhole(width, height, focal_px, focal_px, cx[i], cy);
}

Rigid3d RectifiedStereo::RectCam1FromRectCam0() const {
  return Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-baseline_m, 0.0, 0.0));
}

bool StereoRectifier::Create(const RigCalibration& rig, const RectificationOptions& options,
                             StereoRectifier* rectifier, std::string* error) {
  auto fail = [error](const std::string& message) {
    if (error != nullptr) *error = message;
    return false;
  };
  for (int i = 0; i < 2; ++i) {
    const CameraModel& c = rig.cameras[i];
    if (c.width <= 0 || c.height <= 0 || c.fx <= 0.0 || c.fy <= 0.0) {
      return fail("rectification: cam" + std::to_string(i) +
                  " needs a positive image size and focal length");
    }
  }
  if (!(options.tracking_scale > 0.0 && options.tracking_scale <= 1.0)) {
    return fail("rectification: tracking_scale must be in (0, 1], got " +
                std::to_string(options.tracking_scale));
  }
  if (options.output_width < 0 || options.output_height < 0 || options.focal_px < 0.0) {
    return fail("rectification: output size and focal length must not be negative");
  }
  const Eigen::Matrix3d cam1_from_cam0 = rig.cam1_from_cam0.RotationMatrix();
  const Eigen::Vector3d center1_in_cam0 =
      -(cam1_from_cam0.transpose() * rig.cam1_from_cam0.translation());
  const double baseline = center1_in_cam0.norm();
  if (baseline < 1e-6) {
    return fail("rectification: cam1_from_cam0 has no baseline (the camera centres coincide)");
  }

  // The rectified frame: x along the baseline (left to right), z the mean of the two optical
  // axes made perpendicular to it, y completing a right-handed frame (down).
  const Eigen::Vector3d x_axis = center1_in_cam0 / baseline;
  const Eigen::Vector3d axis0 = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d axis1 = cam1_from_cam0.transpose() * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d mean_axis = (axis0 + axis1).normalized();
  Eigen::Vector3d y_axis = mean_axis.cross(x_axis);
  if (y_axis.norm() < 0.1) {
    return fail("rectification: the baseline runs along the optical axes; not a side-by-side rig");
  }
  y_axis.normalize();
  const Eigen::Vector3d z_axis = x_axis.cross(y_axis);
  StereoRectifier r;
  r.rig_ = rig;
  r.rect_from_cam_[0].row(0) = x_axis.transpose();
  r.rect_from_cam_[0].row(1) = y_axis.transpose();
  r.rect_from_cam_[0].row(2) = z_axis.transpose();
  r.rect_from_cam_[1] = r.rect_from_cam_[0] * cam1_from_cam0.transpose();

  // Output size and focal length.
  RectifiedStereo& full = r.full_;
  const CameraModel& c0 = rig.cameras[0];
  full.width = options.output_width > 0 ? options.output_width : c0.width;
  full.height = options.output_height > 0 ? options.output_height : c0.height;
  full.baseline_m = baseline;
  const bool fisheye = rig.cameras[0].type == CameraModelType::kFisheyeKb4 ||
                       rig.cameras[1].type == CameraModelType::kFisheyeKb4;
  if (options.focal_px > 0.0) {
    full.focal_px = options.focal_px;
  } else if (fisheye) {
    const double hfov = std::clamp(options.fisheye_hfov_deg, 10.0, 170.0) * kDegToRad;
    full.focal_px = 0.5 * full.width / std::tan(0.5 * hfov);
  } else {
    double f = 0.0;
    for (const CameraModel& c : rig.cameras) f += 0.25 * (c.fx + c.fy);
    full.focal_px = f * full.width / static_cast<double>(c0.width);
  }
  // Each image centred on its own camera's optical axis (this keeps a convergent rig's overlap
  // in view); a common cy keeps rows aligned.
  double mean_ty = 0.0;
  for (int i = 0; i < 2; ++i) {
    const Eigen::Vector3d a = r.rect_from_cam_[i] * Eigen::Vector3d::UnitZ();
    if (a.z() < 0.2) {
      return fail("rectification: cam" + std::to_string(i) +
                  " looks more than 78° away from the rig's mean viewing direction");
    }
    full.cx[i] = 0.5 * (full.width - 1) - full.focal_px * a.x() / a.z();
    mean_ty += 0.5 * a.y() / a.z();
  }
  full.cy = 0.5 * (full.height - 1) - full.focal_px * mean_ty;
  r.tracking_ = Scaled(full, options.tracking_scale);

  // Remap tables: for each rectified pixel, where its ray lands in the raw image.
  for (int res = 0; res < 2; ++res) {
    const RectifiedStereo& g = res == 0 ? r.full_ : r.tracking_;
    RemapTable* tables = res == 0 ? r.tables_full_ : r.tables_tracking_;
    for (int i = 0; i < 2; ++i) {
      const CameraModel& camera = rig.cameras[i];
      const double max_r2 = camera.type == CameraModelType::kPinholeRadtan
                                ? 1.1 * MaxNormalisedRadius2(camera)
                                : std::numeric_limits<double>::infinity();
      const Eigen::Matrix3d cam_from_rect = r.rect_from_cam_[i].transpose();
      cv::Mat map_x(g.height, g.width, CV_32FC1), map_y(g.height, g.width, CV_32FC1);
      for (int v = 0; v < g.height; ++v) {
        float* mx = map_x.ptr<float>(v);
        float* my = map_y.ptr<float>(v);
        for (int u = 0; u < g.width; ++u) {
          const Eigen::Vector3d ray = cam_from_rect * Eigen::Vector3d((u - g.cx[i]) / g.focal_px,
                                                                      (v - g.cy) / g.focal_px, 1.0);
          Eigen::Vector2d pixel;
          bool ok = ray.z() > 1e-6 || camera.type == CameraModelType::kFisheyeKb4;
          if (ok && camera.type == CameraModelType::kPinholeRadtan) {
            ok = (ray.x() * ray.x() + ray.y() * ray.y()) / (ray.z() * ray.z()) <= max_r2;
          }
          ok = ok && camera.Project(ray, &pixel) && camera.InImage(pixel, -1.0);
          mx[u] = ok ? static_cast<float>(pixel.x()) : -100.0f;
          my[u] = ok ? static_cast<float>(pixel.y()) : -100.0f;
        }
      }
      tables[i] = MakeTable(map_x, map_y, camera.width, camera.height);
    }
  }
  *rectifier = std::move(r);
  return true;
}

bool StereoRectifier::Rectify(int i, const cv::Mat& raw, cv::Mat* rectified,
                              RectifiedResolution resolution) const {
  const CameraModel& camera = rig_.cameras[i];
  if (raw.cols != camera.width || raw.rows != camera.height || raw.depth() != CV_8U) {
    return false;
  }
  const RemapTable& table =
      (resolution == RectifiedResolution::kFull ? tables_full_ : tables_tracking_)[i];
  if (raw.type() == CV_8UC1) {
    RemapGrey(raw, table, rectified);
    return true;
  }
  cv::remap(raw, *rectified, table.xy, table.fraction, cv::INTER_LINEAR, cv::BORDER_CONSTANT,
            cv::Scalar::all(0));
  return true;
}

StereoRectifier::RemapTable StereoRectifier::MakeTable(const cv::Mat& map_x, const cv::Mat& map_y,
                                                       int raw_width, int raw_height) {
  RemapTable t;
  cv::convertMaps(map_x, map_y, t.xy, t.fraction, CV_16SC2);
  t.pair_rows.resize(t.xy.rows);
  int pair_rows = 0;
  for (int v = 0; v < t.xy.rows; ++v) {
    const int16_t* m = t.xy.ptr<int16_t>(v);
    int begin = -1;
    for (int u = 0; u <= t.xy.cols; ++u) {
      const bool inside = u < t.xy.cols && m[2 * u] >= 0 && m[2 * u] + 1 < raw_width &&
                          m[2 * u + 1] >= 0 && m[2 * u + 1] + 1 < raw_height;
      if (inside) pair_rows = std::max(pair_rows, m[2 * u + 1] + 1);
      if (inside && begin < 0) begin = u;
      if (!inside && begin >= 0) {
        t.runs.push_back({v, begin, u});
        begin = -1;
      }
    }
    t.pair_rows[v] = pair_rows;
  }
  return t;
}

#if CV_SIMD128
namespace remap::baseline {
#include "slam/camera/remap_kernel.inc"
}  // namespace remap::baseline
#endif

// Bilinear remap of a grey image through cv::convertMaps' fixed-point tables (integer tap xy,
// fraction index fy·32 + fx), with the same arithmetic as cv::remap: the four weights are
// (32 − fx)(32 − fy), fx(32 − fy), (32 − fx)fy and fx·fy, exact, so the weighted sum
// rounded by 2^10 gives cv::remap's pixels bit for bit (taps outside the image count as 0,
// BORDER_CONSTANT). Inside the interior runs, 8 pixels at a time with universal intrinsics,
// from a copy of the raw image with each row interleaved with the next (pairs[y][2x] =
// raw(x, y), pairs[y][2x + 1] = raw(x, y + 1)): one 32-bit load at 2x then fetches all four
// taps of a pixel, so the gather — scalar, as a rectification map is smooth but its taps are
// not a fixed stride apart — costs one load per pixel instead of two. The copy is made row by
// row just ahead of the rectified row that first reads it (table.pair_rows), so it is read
// back from cache. The offsets 2x + y·pair_stride come from a 16-bit multiply-add of the xy
// table. (Packing offset and fraction into one 32-bit word a pixel, 4 bytes of table instead
// of 6, measured ~25 % slower: the kernel is bound by the gather, not by the table reads.) Both
// interpolation steps are multiply-adds of 16-bit pairs (v_dotprod): vertical (top, bottom) first,
// then horizontal (left, right); the integer sum is the same in either order.
void StereoRectifier::RemapGrey(const cv::Mat& raw, const RemapTable& table, cv::Mat* out) {
  const cv::Mat& xy = table.xy;
  const cv::Mat& fraction = table.fraction;
  out->create(xy.rows, xy.cols, CV_8UC1);
  const uint8_t* src = raw.data;
  const ptrdiff_t stride = static_cast<ptrdiff_t>(raw.step[0]);
  const int w = raw.cols, h = raw.rows;
  auto checked = [&](const int16_t* m, const uint16_t* f, uint8_t* d, int from, int to) {
    for (int u = from; u < to; ++u) {
      const int x = m[2 * u], y = m[2 * u + 1];
      const int fx = f[u] & 31, fy = f[u] >> 5;
      auto tap = [&](int tx, int ty) -> int {
        return tx >= 0 && tx < w && ty >= 0 && ty < h ? src[ty * stride + tx] : 0;
      };
      const int top = tap(x, y) * (32 - fx) + tap(x + 1, y) * fx;
      const int bottom = tap(x, y + 1) * (32 - fx) + tap(x + 1, y + 1) * fx;
      d[u] = static_cast<uint8_t>((top * (32 - fy) + bottom * fy + 512) >> 10);
    }
  };
#if CV_SIMD128
  // The interleaved row pairs, per calling thread (Rectify may run on several at once).
  // 2·w must fit the 16-bit multiply-add of the offsets.
  const bool interleave = h >= 2 && 2 * w <= 32767;
  thread_local std::vector<uint8_t> pairs_buffer;
  const int pair_stride = 2 * w;
  if (interleave) pairs_buffer.resize(static_cast<size_t>(pair_stride) * (h - 1) + 16);
  uint8_t* const pairs = pairs_buffer.data();
  int pair_rows_ready = 0;
  auto interleave_rows = [&](int rows) {
    for (; pair_rows_ready < rows; ++pair_rows_ready) {
      const uint8_t* r0 = src + pair_rows_ready * stride;
      const uint8_t* r1 = r0 + stride;
      uint8_t* dst = pairs + static_cast<size_t>(pair_rows_ready) * pair_stride;
      int x = 0;
      for (; x + 16 <= w; x += 16) {
        cv::v_uint8x16 lo, hi;
        cv::v_zip(cv::v_load(r0 + x), cv::v_load(r1 + x), lo, hi);
        cv::v_store(dst + 2 * x, lo);
        cv::v_store(dst + 2 * x + 16, hi);
      }
      for (; x < w; ++x) {
        dst[2 * x] = r0[x];
        dst[2 * x + 1] = r1[x];
      }
    }
  };
  static const bool use_avx2 = remap::avx2::Available();
#endif
  size_t next_run = 0;
  for (int v = 0; v < xy.rows; ++v) {
    const int16_t* m = xy.ptr<int16_t>(v);
    const uint16_t* f = fraction.ptr<uint16_t>(v);
    uint8_t* d = out->ptr<uint8_t>(v);
#if CV_SIMD128
    if (interleave) interleave_rows(table.pair_rows[v]);
#endif
    int u = 0;
    for (; next_run < table.runs.size() && table.runs[next_run].row == v; ++next_run) {
      const InteriorRun& run = table.runs[next_run];
      checked(m, f, d, u, run.begin);
      u = run.begin;
#if CV_SIMD128
      if (interleave) {
        u = use_avx2 ? remap::avx2::RemapInteriorRun(pairs, pair_stride, m, f, u, run.end, d)
                     : remap::baseline::RemapInteriorRun(pairs, pair_stride, m, f, u, run.end, d);
      }
#endif
      for (; u < run.end; ++u) {
        const uint8_t* p = src + m[2 * u + 1] * stride + m[2 * u];
        const int fx = f[u] & 31, fy = f[u] >> 5;
        const int top = p[0] * (32 - fx) + p[1] * fx;
        const int bottom = p[stride] * (32 - fx) + p[stride + 1] * fx;
        d[u] = static_cast<uint8_t>((top * (32 - fy) + bottom * fy + 512) >> 10);
      }
    }
    checked(m, f, d, u, xy.cols);
  }
}

bool StereoRectifier::RectifyPoint(int i, const Eigen::Vector2d& raw_pixel,
                                   Eigen::Vector2d* rectified_pixel,
                                   RectifiedResolution resolution) const {
  Eigen::Vector3d bearing;
  if (!rig_.cameras[i].Unproject(raw_pixel, &bearing)) return false;
  const Eigen::Vector3d ray = rect_from_cam_[i] * bearing;
  if (ray.z() <= 1e-9) return false;
  const RectifiedStereo& g = Rectified(resolution);
  *rectified_pixel = Eigen::Vector2d(g.focal_px * ray.x() / ray.z() + g.cx[i],
                                     g.focal_px * ray.y() / ray.z() + g.cy);
  return true;
}

}  // namespace fathom
