// Rig calibration files: fathom's own rig YAML, and EuRoC, OpenCV and Kalibr importers.
#include "slam/camera/rig_io.h"

#include <Eigen/LU>
#include <yaml-cpp/yaml.h>

#include <charconv>
#include <cmath>
#include <fstream>
#include <initializer_list>
#include <optional>
#include <sstream>
#include <system_error>

namespace fathom {
namespace {

// An image size read from a file: two whole numbers in [1, 65536] (a larger one, or a
// fraction, is refused before the cast to int, which would be undefined out of range).
bool WholeResolution(const std::vector<double>& list) {
  for (const double v : list) {
    if (!(v >= 1 && v <= 65536) || v != std::floor(v)) return false;
  }
  return true;
}

// Tolerances for a matrix that should be a rotation: max |RᵀR − I| and |det R − 1|. Files
// written with 6 significant digits still pass; a hand-edited wrong entry does not.
constexpr double kRotationTolerance = 1e-4;

std::string FormatDouble(double value) {
  char buffer[32];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, result.ptr);
}

std::string BaseName(std::string_view path) {
  const size_t slash = path.find_last_of('/');
  return std::string(slash == std::string_view::npos ? path : path.substr(slash + 1));
}

bool SetError(std::string* error, std::string message) {
  if (error != nullptr) *error = std::move(message);
  return false;
}

bool ReadText(const std::string& path, std::string* text, std::string* error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return SetError(error, path + ": cannot open the file for reading.");
  std::ostringstream buffer;
  buffer << in.rdbuf();
  *text = buffer.str();
  return true;
}

bool WriteText(const std::string& path, const std::string& text, std::string* error) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return SetError(error, path + ": cannot open the file for writing.");
  out << text;
  out.close();
  if (!out) return SetError(error, path + ": writing the file failed.");
  return true;
}

// Parses YAML text. OpenCV's FileStorage (and EuRoC, which used it) starts files with
// "%YAML:1.0", which is not a valid YAML directive; that line is dropped first.
bool LoadYaml(std::string_view text, std::string_view source, YAML::Node* root,
              std::string* error) {
  std::string cleaned(text);
  if (cleaned.rfind("%YAML:", 0) == 0) {
    const size_t end = cleaned.find('\n');
    cleaned.erase(0, end == std::string::npos ? cleaned.size() : end);
  }
  try {
    *root = YAML::Load(cleaned);
  } catch (const YAML::Exception& e) {
    return SetError(error, std::string(source) + ": line " + std::to_string(e.mark.line + 1) +
                               ": not valid YAML (" + e.msg + ").");
  }
  if (!root->IsMap()) {
    return SetError(error, std::string(source) + ": expected a YAML map of keys at the top level.");
  }
  return true;
}

std::string Describe(const YAML::Node& node) {
  if (!node.IsDefined() || node.IsNull()) return "nothing";
  if (node.IsSequence()) return "a list of " + std::to_string(node.size());
  if (node.IsMap()) return "a map";
  return "\"" + node.Scalar() + "\"";
}

std::string Join(std::string_view parent, std::string_view key) {
  if (parent.empty()) return std::string(key);
  return std::string(parent) + "." + std::string(key);
}

// Typed, checked access to YAML fields; the first failure sets the error (file and key path).
class Fields {
 public:
  Fields(std::string_view source, std::string* error) : source_(source), error_(error) {}

  bool Fail(std::string_view path, std::string_view message) {
    std::string text = source_ + ": ";
    if (!path.empty()) text += std::string(path) + ": ";
    text += message;
    return SetError(error_, text + ".");
  }

  // The value under `key` of the map `map`; fails when it is absent.
  bool Child(const YAML::Node& map, std::string_view map_path, const char* key,
             std::string_view expected, YAML::Node* out) {
    const YAML::Node child = map[key];
    if (!child.IsDefined()) {
      return Fail(Join(map_path, key), "missing key, expected " + std::string(expected));
    }
    out->reset(child);  // rebinds; operator= would overwrite the node `out` referred to
    return true;
  }
  bool Has(const YAML::Node& map, const char* key) const { return map[key].IsDefined(); }

  bool Map(const YAML::Node& node, std::string_view path) {
    if (node.IsMap()) return true;
    return Fail(path, "expected a map of keys, got " + Describe(node));
  }

  // Every key of `map` must be in `allowed`.
  bool OnlyKeys(const YAML::Node& map, std::string_view path,
                std::initializer_list<std::string_view> allowed) {
    for (const auto& entry : map) {
      const std::string key = entry.first.Scalar();
      bool known = false;
      for (std::string_view a : allowed) known = known || a == key;
      if (!known) {
        std::string list;
        for (std::string_view a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
        return Fail(Join(path, key), "unknown key, expected one of: " + list);
      }
    }
    return true;
  }

  bool Double(const YAML::Node& node, std::string_view path, double* out) {
    double value = 0.0;
    if (!node.IsScalar() || !YAML::convert<double>::decode(node, value) || !std::isfinite(value)) {
      return Fail(path, "expected a finite number, got " + Describe(node));
    }
    *out = value;
    return true;
  }
  bool PositiveDouble(const YAML::Node& node, std::string_view path, double* out) {
    if (!Double(node, path, out)) return false;
    if (*out > 0.0) return true;
    return Fail(path, "expected a positive number, got " + FormatDouble(*out));
  }
  bool PositiveInt(const YAML::Node& node, std::string_view path, int* out) {
    int value = 0;
    if (!node.IsScalar() || !YAML::convert<int>::decode(node, value)) {
      return Fail(path, "expected a positive whole number, got " + Describe(node));
    }
    if (value <= 0) {
      return Fail(path, "expected a positive whole number, got " + std::to_string(value));
    }
    *out = value;
    return true;
  }
  bool String(const YAML::Node& node, std::string_view path, std::string* out) {
    if (!node.IsScalar()) return Fail(path, "expected a string, got " + Describe(node));
    *out = node.Scalar();
    return true;
  }
  // A flat list of between `min_size` and `max_size` numbers.
  bool DoubleList(const YAML::Node& node, std::string_view path, size_t min_size, size_t max_size,
                  std::vector<double>* out) {
    const std::string expected = min_size == max_size
                                     ? "a list of " + std::to_string(min_size) + " numbers"
                                     : "a list of " + std::to_string(min_size) + " to " +
                                           std::to_string(max_size) + " numbers";
    if (!node.IsSequence() || node.size() < min_size || node.size() > max_size) {
      return Fail(path, "expected " + expected + ", got " + Describe(node));
    }
    out->clear();
    for (size_t i = 0; i < node.size(); ++i) {
      double value = 0.0;
      if (!Double(node[i], std::string(path) + "[" + std::to_string(i) + "]", &value)) {
        return false;
      }
      out->push_back(value);
    }
    return true;
  }
  // A 4×4 matrix written as 4 rows of 4 numbers (Kalibr, fathom).
  bool NestedMatrix4(const YAML::Node& node, std::string_view path, Eigen::Matrix4d* out) {
    if (!node.IsSequence() || node.size() != 4) {
      return Fail(path, "expected a 4x4 matrix as 4 rows of 4 numbers, got " + Describe(node));
    }
    std::vector<double> row;
    for (int r = 0; r < 4; ++r) {
      if (!DoubleList(node[r], std::string(path) + "[" + std::to_string(r) + "]", 4, 4, &row)) {
        return false;
      }
      for (int c = 0; c < 4; ++c) (*out)(r, c) = row[c];
    }
    return true;
  }
  // An OpenCV matrix {rows, cols, dt, data} (also EuRoC's T_BS). `rows`/`cols` of 0 accept any.
  bool OpenCvMatrix(const YAML::Node& node, std::string_view path, int rows, int cols,
                    int* out_rows, int* out_cols, std::vector<double>* data) {
    if (!Map(node, path)) return false;
    YAML::Node rows_node, cols_node, data_node;
    int r = 0, c = 0;
    if (!Child(node, path, "rows", "the row count", &rows_node) ||
        !PositiveInt(rows_node, Join(path, "rows"), &r) ||
        !Child(node, path, "cols", "the column count", &cols_node) ||
        !PositiveInt(cols_node, Join(path, "cols"), &c)) {
      return false;
    }
    if ((rows > 0 && r != rows) || (cols > 0 && c != cols)) {
      return Fail(path, "expected a " + std::to_string(rows) + "x" + std::to_string(cols) +
                            " matrix, got " + std::to_string(r) + "x" + std::to_string(c));
    }
    if (!Child(node, path, "data", "the matrix entries", &data_node) ||
        !DoubleList(data_node, Join(path, "data"), static_cast<size_t>(r * c),
                    static_cast<size_t>(r * c), data)) {
      return false;
    }
    *out_rows = r;
    *out_cols = c;
    return true;
  }

  // A rotation and translation; fails when R is not a rotation or the last row is not 0 0 0 1.
  bool Rigid(const Eigen::Matrix4d& m, std::string_view path, Rigid3d* out) {
    if ((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9) {
      return Fail(path, "expected a rigid transform whose last row is 0 0 0 1");
    }
    return Rotation(m.topLeftCorner<3, 3>(), m.topRightCorner<3, 1>(), path, out);
  }
  bool Rotation(const Eigen::Matrix3d& r, const Eigen::Vector3d& t, std::string_view path,
                Rigid3d* out) {
    const double orthogonality =
        (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    const double det = r.determinant();
    if (!(orthogonality <= kRotationTolerance) || !(std::abs(det - 1.0) <= kRotationTolerance)) {
      return Fail(path, "the rotation part is not a rotation matrix (max |R^T R - I| = " +
                            FormatDouble(orthogonality) + ", det R = " + FormatDouble(det) +
                            "), expected an orthonormal matrix with determinant +1");
    }
    *out = Rigid3d(Eigen::Matrix3d(r), Eigen::Vector3d(t));
    return true;
  }

 private:
  std::string source_;
  std::string* error_;
};

// Distortion coefficients for `type` from a list: radtan 4 (k3 = 0) or 5, KB4 exactly 4.
bool SetDistortion(Fields& f, const YAML::Node& node, std::string_view path, CameraModelType type,
                   CameraModel* camera) {
  std::vector<double> d;
  const bool radtan = type == CameraModelType::kPinholeRadtan;
  if (!f.DoubleList(node, path, 4, radtan ? 5 : 4, &d)) return false;
  camera->distortion = {0.0, 0.0, 0.0, 0.0, 0.0};
  for (size_t i = 0; i < d.size(); ++i) camera->distortion[i] = d[i];
  return true;
}

bool ParseFathomCamera(Fields& f, const YAML::Node& node, const std::string& path,
                       CameraModel* camera) {
  if (!f.Map(node, path) || !f.OnlyKeys(node, path,
                                        {"model", "width", "height", "fx", "fy", "cx", "cy",
                                         "distortion", "pixel_pitch_um"})) {
    return false;
  }
  YAML::Node v;
  std::string model;
  if (!f.Child(node, path, "model", "pinhole-radtan or fisheye-kb4", &v) ||
      !f.String(v, Join(path, "model"), &model)) {
    return false;
  }
  if (!ParseCameraModel(model, &camera->type)) {
    return f.Fail(Join(path, "model"),
                  "unknown camera model \"" + model + "\", expected pinhole-radtan or fisheye-kb4");
  }
  if (!f.Child(node, path, "width", "the image width in pixels", &v) ||
      !f.PositiveInt(v, Join(path, "width"), &camera->width) ||
      !f.Child(node, path, "height", "the image height in pixels", &v) ||
      !f.PositiveInt(v, Join(path, "height"), &camera->height) ||
      !f.Child(node, path, "fx", "the focal length in pixels", &v) ||
      !f.PositiveDouble(v, Join(path, "fx"), &camera->fx) ||
      !f.Child(node, path, "fy", "the focal length in pixels", &v) ||
      !f.PositiveDouble(v, Join(path, "fy"), &camera->fy) ||
      !f.Child(node, path, "cx", "the principal point x in pixels", &v) ||
      !f.Double(v, Join(path, "cx"), &camera->cx) ||
      !f.Child(node, path, "cy", "the principal point y in pixels", &v) ||
      !f.Double(v, Join(path, "cy"), &camera->cy) ||
      !f.Child(node, path, "distortion", "the list of distortion coefficients", &v) ||
      !SetDistortion(f, v, Join(path, "distortion"), camera->type, camera)) {
    return false;
  }
  camera->pixel_pitch_um = 0.0;
  if (f.Has(node, "pixel_pitch_um")) {
    if (!f.Double(node["pixel_pitch_um"], Join(path, "pixel_pitch_um"), &camera->pixel_pitch_um)) {
      return false;
    }
    if (camera->pixel_pitch_um < 0.0) {
      return f.Fail(Join(path, "pixel_pitch_um"),
                    "expected a pixel size in micrometres >= 0 (0 = unknown), got " +
                        FormatDouble(camera->pixel_pitch_um));
    }
  }
  return true;
}

bool ValidateCamera(const CameraModel& c, std::string_view source, const std::string& name,
                    std::string* error) {
  Fields f(source, error);
  if (c.width <= 0 || c.height <= 0) {
    return f.Fail(name, "expected a positive image size, got " + std::to_string(c.width) + "x" +
                            std::to_string(c.height));
  }
  if (!(c.fx > 0.0) || !(c.fy > 0.0) || !std::isfinite(c.fx) || !std::isfinite(c.fy)) {
    return f.Fail(name, "expected positive focal lengths, got fx " + FormatDouble(c.fx) + ", fy " +
                            FormatDouble(c.fy));
  }
  if (!std::isfinite(c.cx) || !std::isfinite(c.cy)) {
    return f.Fail(name, "expected a finite principal point");
  }
  for (double d : c.distortion) {
    if (!std::isfinite(d)) return f.Fail(name, "expected finite distortion coefficients");
  }
  if (c.type == CameraModelType::kFisheyeKb4 && c.distortion[4] != 0.0) {
    return f.Fail(name, "a fisheye-kb4 camera has 4 distortion coefficients, the fifth must be 0");
  }
  if (!(c.pixel_pitch_um >= 0.0) || !std::isfinite(c.pixel_pitch_um)) {
    return f.Fail(name, "expected a pixel pitch >= 0 micrometres");
  }
  return true;
}

std::string ListOf(const double* values, int n) {
  std::string text = "[";
  for (int i = 0; i < n; ++i) text += (i ? ", " : "") + FormatDouble(values[i]);
  return text + "]";
}

}  // namespace

bool ValidateRig(const RigCalibration& rig, std::string_view source_name, std::string* error) {
  for (int i = 0; i < 2; ++i) {
    if (!ValidateCamera(rig.cameras[i], source_name, "cam" + std::to_string(i), error)) {
      return false;
    }
  }
  if (!rig.cam1_from_cam0.translation().allFinite() ||
      !rig.cam1_from_cam0.rotation().coeffs().allFinite()) {
    return SetError(error, std::string(source_name) + ": cam1_from_cam0: expected finite values.");
  }
  return true;
}

bool ParseRigYaml(std::string_view text, std::string_view source_name, RigCalibration* rig,
                  std::string* error) {
  try {
    YAML::Node root;
    if (!LoadYaml(text, source_name, &root, error)) return false;
    Fields f(source_name, error);
    if (!f.OnlyKeys(root, "", {"version", "cam0", "cam1", "cam1_from_cam0"})) return false;
    YAML::Node v;
    int version = 0;
    if (!f.Child(root, "", "version", "the format version (1)", &v) ||
        !f.PositiveInt(v, "version", &version)) {
      return false;
    }
    if (version > kRigYamlVersion) {
      return f.Fail("version", "version " + std::to_string(version) +
                                   " is newer than this fathom reads (up to " +
                                   std::to_string(kRigYamlVersion) + ")");
    }
    RigCalibration out;
    if (!f.Child(root, "", "cam0", "the left camera", &v) ||
        !ParseFathomCamera(f, v, "cam0", &out.cameras[0]) ||
        !f.Child(root, "", "cam1", "the right camera", &v) ||
        !ParseFathomCamera(f, v, "cam1", &out.cameras[1])) {
      return false;
    }
    Eigen::Matrix4d m;
    if (!f.Child(root, "", "cam1_from_cam0", "a 4x4 row-major matrix", &v) ||
        !f.NestedMatrix4(v, "cam1_from_cam0", &m) ||
        !f.Rigid(m, "cam1_from_cam0", &out.cam1_from_cam0)) {
      return false;
    }
    if (!ValidateRig(out, source_name, error)) return false;
    *rig = out;
    return true;
  } catch (const YAML::Exception& e) {
    return SetError(error, std::string(source_name) + ": unreadable YAML (" + e.msg + ").");
  }
}

bool ReadRigYaml(const std::string& path, RigCalibration* rig, std::string* error) {
  std::string text;
  if (!ReadText(path, &text, error)) return false;
  return ParseRigYaml(text, path, rig, error);
}

std::string RigYamlString(const RigCalibration& rig) {
  std::ostringstream out;
  out << "# fathom rig calibration (docs/formats.md). cam0 is the left camera, cam1 the right.\n"
      << "version: " << kRigYamlVersion << "\n";
  for (int i = 0; i < 2; ++i) {
    const CameraModel& c = rig.cameras[i];
    const bool radtan = c.type == CameraModelType::kPinholeRadtan;
    out << "cam" << i << ":\n"
        << "  model: " << CameraModelName(c.type) << "\n"
        << "  width: " << c.width << "\n"
        << "  height: " << c.height << "\n"
        << "  fx: " << FormatDouble(c.fx) << "\n"
        << "  fy: " << FormatDouble(c.fy) << "\n"
        << "  cx: " << FormatDouble(c.cx) << "\n"
        << "  cy: " << FormatDouble(c.cy) << "\n"
        << "  distortion: " << ListOf(c.distortion.data(), radtan ? 5 : 4)
        << (radtan ? "  # k1 k2 p1 p2 k3\n" : "  # k1 k2 k3 k4\n")
        << "  pixel_pitch_um: " << FormatDouble(c.pixel_pitch_um) << "\n";
  }
  const Eigen::Matrix4d m = rig.cam1_from_cam0.Matrix();
  out << "# x_cam1 = R x_cam0 + t (metres), row-major; baseline " << FormatDouble(rig.BaselineM())
      << " m.\n"
      << "cam1_from_cam0:\n";
  for (int r = 0; r < 4; ++r) {
    const double row[4] = {m(r, 0), m(r, 1), m(r, 2), m(r, 3)};
    out << "  - " << ListOf(row, 4) << "\n";
  }
  return out.str();
}

bool WriteRigYaml(const RigCalibration& rig, const std::string& path, std::string* error) {
  if (!ValidateRig(rig, path, error)) return false;
  return WriteText(path, RigYamlString(rig), error);
}

// ---------------------------------------------------------------------------------------------
// EuRoC / ASL sensor.yaml

bool ReadEurocSensorYaml(const std::string& path, EurocCamera* camera, std::string* error) {
  std::string text;
  if (!ReadText(path, &text, error)) return false;
  try {
    YAML::Node root;
    if (!LoadYaml(text, path, &root, error)) return false;
    Fields f(path, error);
    EurocCamera out;
    YAML::Node v;
    // EuRoC's sensor.yaml files share one layout: an IMU's or a Leica's is not a camera's.
    std::string sensor_type;
    if (f.Has(root, "sensor_type") &&
        (!f.String(root["sensor_type"], "sensor_type", &sensor_type) || sensor_type != "camera")) {
      return f.Fail("sensor_type", "expected camera, got \"" + sensor_type + "\"");
    }
    int rows = 0, cols = 0;
    std::vector<double> data;
    if (!f.Child(root, "", "T_BS", "the 4x4 body-from-sensor transform", &v) ||
        !f.OpenCvMatrix(v, "T_BS", 4, 4, &rows, &cols, &data)) {
      return false;
    }
    const Eigen::Matrix4d t_bs =
        Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(data.data());
    if (!f.Rigid(t_bs, "T_BS", &out.body_from_cam)) return false;

    std::vector<double> list;
    if (!f.Child(root, "", "resolution", "[width, height]", &v) ||
        !f.DoubleList(v, "resolution", 2, 2, &list)) {
      return false;
    }
    if (!WholeResolution(list)) {
      return f.Fail("resolution", "expected two positive whole numbers [width, height]");
    }
    out.camera.width = static_cast<int>(list[0]);
    out.camera.height = static_cast<int>(list[1]);

    std::string model;
    if (!f.Child(root, "", "camera_model", "pinhole", &v) || !f.String(v, "camera_model", &model)) {
      return false;
    }
    if (model != "pinhole") {
      return f.Fail("camera_model", "unsupported camera model \"" + model + "\", expected pinhole");
    }
    if (!f.Child(root, "", "intrinsics", "[fu, fv, cu, cv]", &v) ||
        !f.DoubleList(v, "intrinsics", 4, 4, &list)) {
      return false;
    }
    if (!(list[0] > 0.0) || !(list[1] > 0.0)) {
      return f.Fail("intrinsics", "expected positive focal lengths fu, fv, got " +
                                      FormatDouble(list[0]) + ", " + FormatDouble(list[1]));
    }
    out.camera.fx = list[0];
    out.camera.fy = list[1];
    out.camera.cx = list[2];
    out.camera.cy = list[3];

    // EuRoC's own files say radial-tangential; Kalibr (and fathom before) radtan: the same
    // k1 k2 p1 p2. equidistant is Kannala-Brandt with k1..k4 (TUM-VI).
    std::string distortion_model;
    constexpr const char* kDistortionModels = "radial-tangential, radtan or equidistant";
    if (!f.Child(root, "", "distortion_model", kDistortionModels, &v) ||
        !f.String(v, "distortion_model", &distortion_model)) {
      return false;
    }
    if (distortion_model == "radial-tangential" || distortion_model == "radtan") {
      out.camera.type = CameraModelType::kPinholeRadtan;
    } else if (distortion_model == "equidistant") {
      out.camera.type = CameraModelType::kFisheyeKb4;
    } else {
      return f.Fail("distortion_model", "unknown distortion model \"" + distortion_model +
                                            "\", expected " + kDistortionModels);
    }
    if (!f.Child(root, "", "distortion_coefficients", "the distortion coefficients", &v) ||
        !SetDistortion(f, v, "distortion_coefficients", out.camera.type, &out.camera)) {
      return false;
    }
    if (f.Has(root, "rate_hz") && !f.PositiveDouble(root["rate_hz"], "rate_hz", &out.rate_hz)) {
      return false;
    }
    if (f.Has(root, "pixel_pitch_um") &&
        !f.Double(root["pixel_pitch_um"], "pixel_pitch_um", &out.camera.pixel_pitch_um)) {
      return false;
    }
    if (!ValidateCamera(out.camera, path, "camera", error)) return false;
    *camera = out;
    return true;
  } catch (const YAML::Exception& e) {
    return SetError(error, path + ": unreadable YAML (" + e.msg + ").");
  }
}

bool ReadEurocSensorTransform(const std::string& path, Rigid3d* body_from_sensor,
                              std::string* error) {
  std::string text;
  if (!ReadText(path, &text, error)) return false;
  try {
    YAML::Node root;
    if (!LoadYaml(text, path, &root, error)) return false;
    Fields f(path, error);
    YAML::Node v;
    int rows = 0, cols = 0;
    std::vector<double> data;
    if (!f.Child(root, "", "T_BS", "the 4x4 body-from-sensor transform", &v) ||
        !f.OpenCvMatrix(v, "T_BS", 4, 4, &rows, &cols, &data)) {
      return false;
    }
    const Eigen::Matrix4d t_bs =
        Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(data.data());
    return f.Rigid(t_bs, "T_BS", body_from_sensor);
  } catch (const YAML::Exception& e) {
    return SetError(error, path + ": unreadable YAML (" + e.msg + ").");
  }
}

bool WriteEurocSensorYaml(const CameraModel& camera, const Rigid3d& body_from_cam,
                          const std::string& path, std::string* error, double rate_hz) {
  if (!ValidateCamera(camera, path, "camera", error)) return false;
  const bool radtan = camera.type == CameraModelType::kPinholeRadtan;
  const Eigen::Matrix4d m = body_from_cam.Matrix();
  std::ostringstream out;
  out << "# General sensor definitions (EuRoC/ASL format, written by fathom).\n"
      << "sensor_type: camera\n"
      << "comment: fathom " << CameraModelName(camera.type) << " camera\n\n"
      << "# Sensor extrinsics wrt. the body-frame.\n"
      << "T_BS:\n  cols: 4\n  rows: 4\n  data: [";
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      out << FormatDouble(m(r, c)) << (r == 3 && c == 3 ? "]\n" : ", ");
    }
    if (r < 3) out << "\n         ";
  }
  const double intrinsics[4] = {camera.fx, camera.fy, camera.cx, camera.cy};
  const int n = radtan ? (camera.distortion[4] != 0.0 ? 5 : 4) : 4;
  out << "\n# Camera specific definitions.\n"
      << "rate_hz: " << FormatDouble(rate_hz) << "\n"
      << "resolution: [" << camera.width << ", " << camera.height << "]\n"
      << "camera_model: pinhole\n"
      << "intrinsics: " << ListOf(intrinsics, 4) << "  # fu, fv, cu, cv\n"
      << "distortion_model: " << (radtan ? "radial-tangential" : "equidistant") << "\n"
      << "distortion_coefficients: " << ListOf(camera.distortion.data(), n) << "\n";
  if (camera.pixel_pitch_um > 0.0) {
    out << "pixel_pitch_um: " << FormatDouble(camera.pixel_pitch_um) << "  # fathom extension\n";
  }
  return WriteText(path, out.str(), error);
}

bool ImportEurocRig(const std::string& cam0_sensor_yaml, const std::string& cam1_sensor_yaml,
                    RigCalibration* rig, std::string* error) {
  EurocCamera cam0, cam1;
  if (!ReadEurocSensorYaml(cam0_sensor_yaml, &cam0, error) ||
      !ReadEurocSensorYaml(cam1_sensor_yaml, &cam1, error)) {
    return false;
  }
  RigCalibration out;
  out.cameras = {cam0.camera, cam1.camera};
  out.cam1_from_cam0 = cam1.body_from_cam.Inverse() * cam0.body_from_cam;
  if (!ValidateRig(out, cam0_sensor_yaml + " + " + BaseName(cam1_sensor_yaml), error)) {
    return false;
  }
  *rig = out;
  return true;
}

// ---------------------------------------------------------------------------------------------
// OpenCV stereo_calib (intrinsics.yml + extrinsics.yml)

namespace {

struct OpenCvFile {
  std::string path;
  YAML::Node root;
};

// Finds `key` in the first file that has it.
const OpenCvFile* FindKey(const std::vector<OpenCvFile>& files, const char* key) {
  for (const OpenCvFile& file : files) {
    if (file.root[key].IsDefined()) return &file;
  }
  return nullptr;
}

std::string FileList(const std::vector<OpenCvFile>& files) {
  std::string list;
  for (const OpenCvFile& file : files) list += (list.empty() ? "" : ", ") + file.path;
  return list;
}

bool OpenCvCamera(const std::vector<OpenCvFile>& files, const char* k_key, const char* d_key,
                  const OpenCvImportOptions& options, int width, int height, CameraModel* camera,
                  std::string* error) {
  const OpenCvFile* file = FindKey(files, k_key);
  if (file == nullptr) {
    return SetError(error, FileList(files) + ": " + k_key +
                               ": missing key, expected the camera matrix written by "
                               "OpenCV's stereo_calib (intrinsics.yml).");
  }
  Fields f(file->path, error);
  int rows = 0, cols = 0;
  std::vector<double> k;
  if (!f.OpenCvMatrix(file->root[k_key], k_key, 3, 3, &rows, &cols, &k)) return false;
  if (!(k[0] > 0.0) || !(k[4] > 0.0)) {
    return f.Fail(k_key, "expected positive focal lengths, got fx " + FormatDouble(k[0]) + ", fy " +
                             FormatDouble(k[4]));
  }
  if (k[1] != 0.0 || k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0) {
    return f.Fail(k_key, "expected a camera matrix [fx 0 cx; 0 fy cy; 0 0 1] (no skew)");
  }
  camera->type = options.fisheye ? CameraModelType::kFisheyeKb4 : CameraModelType::kPinholeRadtan;
  camera->fx = k[0];
  camera->fy = k[4];
  camera->cx = k[2];
  camera->cy = k[5];
  camera->width = width;
  camera->height = height;
  camera->pixel_pitch_um = options.pixel_pitch_um;

  const OpenCvFile* d_file = FindKey(files, d_key);
  if (d_file == nullptr) {
    return SetError(error, FileList(files) + ": " + d_key +
                               ": missing key, expected the distortion coefficients written by "
                               "OpenCV's stereo_calib (intrinsics.yml).");
  }
  Fields fd(d_file->path, error);
  std::vector<double> d;
  if (!fd.OpenCvMatrix(d_file->root[d_key], d_key, 0, 0, &rows, &cols, &d)) return false;
  if (rows != 1 && cols != 1) {
    return fd.Fail(d_key, "expected a row or column of coefficients, got " + std::to_string(rows) +
                              "x" + std::to_string(cols));
  }
  const size_t used = options.fisheye ? 4 : 5;
  if (d.size() < 4 || (options.fisheye && d.size() != 4)) {
    return fd.Fail(d_key, std::string("expected ") + (options.fisheye ? "4" : "4, 5, 8, 12 or 14") +
                              " coefficients, got " + std::to_string(d.size()));
  }
  for (size_t i = used; i < d.size(); ++i) {
    if (d[i] != 0.0) {
      return fd.Fail(d_key, "coefficient " + std::to_string(i) +
                                " is not 0: the rational, thin-prism and tilt terms are not "
                                "supported, expected k1 k2 p1 p2 k3 only");
    }
  }
  camera->distortion = {0.0, 0.0, 0.0, 0.0, 0.0};
  for (size_t i = 0; i < std::min(used, d.size()); ++i) camera->distortion[i] = d[i];
  return true;
}

}  // namespace

bool ImportOpenCvStereo(const std::vector<std::string>& paths, const OpenCvImportOptions& options,
                        RigCalibration* rig, std::string* error) {
  if (paths.empty() || paths.size() > 2) {
    return SetError(error,
                    "OpenCV import: expected one merged file or intrinsics.yml and "
                    "extrinsics.yml, got " +
                        std::to_string(paths.size()) + " files.");
  }
  try {
    std::vector<OpenCvFile> files;
    for (const std::string& path : paths) {
      std::string text;
      if (!ReadText(path, &text, error)) return false;
      if (text.find("<opencv_storage>") != std::string::npos) {
        return SetError(error, path +
                                   ": OpenCV XML storage is not supported, expected the YAML "
                                   "form (save the calibration as .yml).");
      }
      OpenCvFile file{path, {}};
      if (!LoadYaml(text, path, &file.root, error)) return false;
      files.push_back(file);
    }
    int width = options.width, height = options.height;
    if (const OpenCvFile* file = FindKey(files, "image_width")) {
      Fields f(file->path, error);
      int w = 0, h = 0;
      YAML::Node v;
      if (!f.PositiveInt(file->root["image_width"], "image_width", &w) ||
          !f.Child(file->root, "", "image_height", "the image height", &v) ||
          !f.PositiveInt(v, "image_height", &h)) {
        return false;
      }
      if ((width > 0 && width != w) || (height > 0 && height != h)) {
        return f.Fail("image_width", "the file says " + std::to_string(w) + "x" +
                                         std::to_string(h) + " but " + std::to_string(width) + "x" +
                                         std::to_string(height) + " was given");
      }
      width = w;
      height = h;
    }
    if (width <= 0 || height <= 0) {
      return SetError(error, FileList(files) +
                                 ": the image size is not recorded in OpenCV's stereo "
                                 "calibration files, expected it as an option (--size WxH).");
    }
    RigCalibration out;
    if (!OpenCvCamera(files, "M1", "D1", options, width, height, &out.cameras[0], error) ||
        !OpenCvCamera(files, "M2", "D2", options, width, height, &out.cameras[1], error)) {
      return false;
    }
    const OpenCvFile* r_file = FindKey(files, "R");
    const OpenCvFile* t_file = FindKey(files, "T");
    if (r_file == nullptr || t_file == nullptr) {
      return SetError(error, FileList(files) + ": " + (r_file == nullptr ? "R" : "T") +
                                 ": missing key, expected the extrinsics written by OpenCV's "
                                 "stereo_calib (extrinsics.yml).");
    }
    Fields fr(r_file->path, error);
    Fields ft(t_file->path, error);
    int rows = 0, cols = 0;
    std::vector<double> r, t;
    if (!fr.OpenCvMatrix(r_file->root["R"], "R", 3, 3, &rows, &cols, &r) ||
        !ft.OpenCvMatrix(t_file->root["T"], "T", 0, 0, &rows, &cols, &t)) {
      return false;
    }
    if (t.size() != 3 || (rows != 1 && cols != 1)) {
      return ft.Fail("T", "expected a 3x1 translation, got " + std::to_string(rows) + "x" +
                              std::to_string(cols));
    }
    const Eigen::Matrix3d rotation =
        Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(r.data());
    if (!fr.Rotation(rotation, Eigen::Vector3d(t[0], t[1], t[2]), "R", &out.cam1_from_cam0)) {
      return false;
    }
    if (!ValidateRig(out, FileList(files), error)) return false;
    *rig = out;
    return true;
  } catch (const YAML::Exception& e) {
    return SetError(error, "OpenCV import: unreadable YAML (" + e.msg + ").");
  }
}

// ---------------------------------------------------------------------------------------------
// Kalibr camchain.yaml

namespace {

bool KalibrCamera(Fields& f, const YAML::Node& node, const std::string& path, CameraModel* camera) {
  if (!f.Map(node, path)) return false;
  YAML::Node v;
  std::string model, distortion_model;
  if (!f.Child(node, path, "camera_model", "pinhole", &v) ||
      !f.String(v, Join(path, "camera_model"), &model)) {
    return false;
  }
  if (model != "pinhole") {
    return f.Fail(Join(path, "camera_model"),
                  "unsupported camera model \"" + model + "\", expected pinhole");
  }
  std::vector<double> list;
  if (!f.Child(node, path, "intrinsics", "[fu, fv, pu, pv]", &v) ||
      !f.DoubleList(v, Join(path, "intrinsics"), 4, 4, &list)) {
    return false;
  }
  if (!(list[0] > 0.0) || !(list[1] > 0.0)) {
    return f.Fail(Join(path, "intrinsics"), "expected positive focal lengths fu, fv, got " +
                                                FormatDouble(list[0]) + ", " +
                                                FormatDouble(list[1]));
  }
  camera->fx = list[0];
  camera->fy = list[1];
  camera->cx = list[2];
  camera->cy = list[3];
  if (!f.Child(node, path, "resolution", "[width, height]", &v) ||
      !f.DoubleList(v, Join(path, "resolution"), 2, 2, &list)) {
    return false;
  }
  if (!WholeResolution(list)) {
    return f.Fail(Join(path, "resolution"), "expected two positive whole numbers [width, height]");
  }
  camera->width = static_cast<int>(list[0]);
  camera->height = static_cast<int>(list[1]);
  if (!f.Child(node, path, "distortion_model", "radtan, equidistant or none", &v) ||
      !f.String(v, Join(path, "distortion_model"), &distortion_model)) {
    return false;
  }
  camera->distortion = {0.0, 0.0, 0.0, 0.0, 0.0};
  if (distortion_model == "none") {
    camera->type = CameraModelType::kPinholeRadtan;
    return true;
  }
  if (distortion_model == "radtan") {
    camera->type = CameraModelType::kPinholeRadtan;
  } else if (distortion_model == "equidistant") {
    camera->type = CameraModelType::kFisheyeKb4;
  } else {
    return f.Fail(Join(path, "distortion_model"), "unsupported distortion model \"" +
                                                      distortion_model +
                                                      "\", expected radtan, equidistant or none");
  }
  if (!f.Child(node, path, "distortion_coeffs", "the distortion coefficients", &v)) return false;
  // Kalibr's radtan has exactly k1 k2 p1 p2.
  std::vector<double> d;
  if (!f.DoubleList(v, Join(path, "distortion_coeffs"), 4, 4, &d)) return false;
  for (size_t i = 0; i < 4; ++i) camera->distortion[i] = d[i];
  return true;
}

}  // namespace

bool ImportKalibrCamchain(const std::string& path, RigCalibration* rig, std::string* error,
                          std::optional<Rigid3d>* cam0_from_imu) {
  std::string text;
  if (!ReadText(path, &text, error)) return false;
  try {
    YAML::Node root;
    if (!LoadYaml(text, path, &root, error)) return false;
    Fields f(path, error);
    RigCalibration out;
    YAML::Node v;
    if (!f.Child(root, "", "cam0", "the first camera of the chain", &v) ||
        !KalibrCamera(f, v, "cam0", &out.cameras[0]) ||
        !f.Child(root, "", "cam1", "the second camera of the chain", &v) ||
        !KalibrCamera(f, v, "cam1", &out.cameras[1])) {
      return false;
    }
    Eigen::Matrix4d m;
    if (cam0_from_imu != nullptr) {
      cam0_from_imu->reset();
      Rigid3d t;
      if (f.Has(root["cam0"], "T_cam_imu")) {
        if (!f.NestedMatrix4(root["cam0"]["T_cam_imu"], "cam0.T_cam_imu", &m) ||
            !f.Rigid(m, "cam0.T_cam_imu", &t)) {
          return false;
        }
        *cam0_from_imu = t;
      }
    }
    if (!f.Child(v, "cam1", "T_cn_cnm1", "the 4x4 transform from cam0 to cam1", &v) ||
        !f.NestedMatrix4(v, "cam1.T_cn_cnm1", &m) ||
        !f.Rigid(m, "cam1.T_cn_cnm1", &out.cam1_from_cam0)) {
      return false;
    }
    if (!ValidateRig(out, path, error)) return false;
    *rig = out;
    return true;
  } catch (const YAML::Exception& e) {
    return SetError(error, path + ": unreadable YAML (" + e.msg + ").");
  }
}

}  // namespace fathom
