// The survey folder's files: names, CSV rows (format and tolerant parsing), sparse.ply, and a
// reader for a whole folder (docs/formats.md, "Survey folder").
#include "firmware/survey/survey_format.h"

#include "slam/camera/rig_io.h"

#include <charconv>
#include <cinttypes>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace fathom {

void GsdClassColour(GsdClass gsd_class, uint8_t rgb[3]) {
  switch (gsd_class) {
    case GsdClass::kTooClose:
      rgb[0] = 40, rgb[1] = 90, rgb[2] = 255;
      return;
    case GsdClass::kInRange:
      rgb[0] = 30, rgb[1] = 200, rgb[2] = 60;
      return;
    case GsdClass::kTooFar:
      rgb[0] = 230, rgb[1] = 40, rgb[2] = 40;
      return;
    case GsdClass::kUnknown:
      break;
  }
  rgb[0] = rgb[1] = rgb[2] = 128;
}

namespace {
constexpr std::string_view kTrajectoryHeader =
    "t_ns,tx,ty,tz,qx,qy,qz,qw,state,confidence,median_distance_m,median_gsd_m,speed_mps,"
    "v_max_mps,exposure_us,gain_db,saved,blur_px,angular_rate_radps";
constexpr std::string_view kImagesHeader =
    "t_ns,left_image,right_image,left_tx,left_ty,left_tz,left_qx,left_qy,left_qz,left_qw,"
    "right_tx,right_ty,right_tz,right_qx,right_qy,right_qz,right_qw,median_distance_m,"
    "median_gsd_m,exposure_us,gain_db,reason,label";
constexpr size_t kTrajectoryFields = 19, kLegacyTrajectoryFields = 17;
constexpr size_t kImageFields = 23, kLegacyImageFields = 21;
}  // namespace

std::string_view TrajectoryCsvHeader() { return kTrajectoryHeader; }
std::string_view ImagesCsvHeader() { return kImagesHeader; }
std::string_view LegacyTrajectoryCsvHeader() {
  return kTrajectoryHeader.substr(0, kTrajectoryHeader.find(",blur_px"));
}
std::string_view LegacyImagesCsvHeader() {
  return kImagesHeader.substr(0, kImagesHeader.find(",reason"));
}
std::string_view ObservationsCsvHeader() { return "t_ns,point_id,camera,u,v"; }

namespace {

void AppendF(std::string* out, const char* format, ...) __attribute__((format(printf, 2, 3)));
void AppendF(std::string* out, const char* format, ...) {
  char buffer[512];
  va_list args;
  va_start(args, format);
  const int n = std::vsnprintf(buffer, sizeof(buffer), format, args);
  va_end(args);
  if (n > 0) out->append(buffer, std::min<size_t>(n, sizeof(buffer) - 1));
}

void AppendPose(const Rigid3d& pose, std::string* out) {
  const std::array<double, 7> tum = pose.ToTum();
  AppendF(out, "%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g", tum[0], tum[1], tum[2], tum[3], tum[4],
          tum[5], tum[6]);
}

// Splits on commas without copying.
std::vector<std::string_view> Split(std::string_view line, char sep = ',') {
  std::vector<std::string_view> fields;
  size_t start = 0;
  while (true) {
    const size_t end = line.find(sep, start);
    fields.push_back(line.substr(start, end == std::string_view::npos ? end : end - start));
    if (end == std::string_view::npos) break;
    start = end + 1;
  }
  if (!fields.empty() && !fields.back().empty() && fields.back().back() == '\r') {
    fields.back().remove_suffix(1);
  }
  return fields;
}

bool ParseDouble(std::string_view s, double* value) {
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), *value);
  return ec == std::errc() && ptr == s.data() + s.size() && std::isfinite(*value);
}
template <typename Int>
bool ParseInt(std::string_view s, Int* value) {
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), *value);
  return ec == std::errc() && ptr == s.data() + s.size() && !s.empty();
}

bool Fail(std::string* error, const std::string& message) {
  if (error) *error = message;
  return false;
}

// Reads 7 TUM numbers starting at fields[first]; the quaternion must be unit.
bool ParsePose(const std::vector<std::string_view>& fields, size_t first, const char* what,
               Rigid3d* pose, std::string* error) {
  std::array<double, 7> tum;
  static const char* kNames[7] = {"tx", "ty", "tz", "qx", "qy", "qz", "qw"};
  for (int i = 0; i < 7; ++i) {
    if (!ParseDouble(fields[first + i], &tum[i])) {
      return Fail(error, std::string(what) + kNames[i] + ": expected a number, got '" +
                             std::string(fields[first + i]) + "'");
    }
  }
  const double qn =
      std::sqrt(tum[3] * tum[3] + tum[4] * tum[4] + tum[5] * tum[5] + tum[6] * tum[6]);
  if (std::abs(qn - 1.0) > 1e-4) {
    return Fail(error, std::string(what) + "qx..qw: expected a unit quaternion");
  }
  *pose = Rigid3d::FromTum(tum);
  return true;
}

bool CheckCount(const std::vector<std::string_view>& fields, size_t expected, std::string* error) {
  if (fields.size() == expected) return true;
  return Fail(error, "expected " + std::to_string(expected) + " fields, got " +
                         std::to_string(fields.size()));
}
// The current field count, or the legacy one (a survey written before the last columns).
bool CheckCount(const std::vector<std::string_view>& fields, size_t expected, size_t legacy,
                std::string* error) {
  if (fields.size() == legacy) return true;
  return CheckCount(fields, expected, error);
}

// A free-text CSV field: commas, quotes and line breaks become '_' (the files are not quoted).
std::string CsvToken(std::string_view text) {
  std::string out(text);
  for (char& c : out) {
    if (c == ',' || c == '"' || c == '\n' || c == '\r') c = '_';
  }
  return out;
}

bool ParseState(std::string_view name, TrackingState* state) {
  for (TrackingState s : {TrackingState::kNotInitialized, TrackingState::kTracking,
                          TrackingState::kRelocalized, TrackingState::kLost}) {
    if (name == TrackingStateName(s)) {
      *state = s;
      return true;
    }
  }
  return false;
}

}  // namespace

void FormatTrajectoryRow(const TrajectoryRow& row, std::string* out) {
  AppendF(out, "%" PRId64 ",", row.t_ns);
  AppendPose(row.world_from_cam0, out);
  AppendF(out, ",%s,%.4f,%.6g,%.6g,%.6g,%.6g,%.6g,%.4f,%d,%.4g,%.6g\n",
          TrackingStateName(row.state), row.confidence, row.median_distance_m, row.median_gsd_m,
          row.speed_mps, row.v_max_mps, row.exposure_us, row.gain_db, row.saved ? 1 : 0,
          row.blur_px, row.angular_rate_radps);
}

void FormatTumRow(int64_t t_ns, const Rigid3d& world_from_cam0, std::string* out) {
  const std::array<double, 7> tum = world_from_cam0.ToTum();
  AppendF(out, "%" PRId64 ".%09" PRId64 " %.10g %.10g %.10g %.10g %.10g %.10g %.10g\n",
          t_ns / 1'000'000'000, t_ns % 1'000'000'000, tum[0], tum[1], tum[2], tum[3], tum[4],
          tum[5], tum[6]);
}

void FormatImageRow(const ImageRow& row, std::string* out) {
  AppendF(out, "%" PRId64 ",%s,%s,", row.t_ns, row.left_image.c_str(), row.right_image.c_str());
  AppendPose(row.world_from_cam0, out);
  out->push_back(',');
  AppendPose(row.world_from_cam1, out);
  AppendF(out, ",%.6g,%.6g,%.6g,%.4f,", row.median_distance_m, row.median_gsd_m, row.exposure_us,
          row.gain_db);
  out->append(CsvToken(row.reason));
  out->push_back(',');
  out->append(CsvToken(row.label));
  out->push_back('\n');
}

void FormatObservation(const Observation& obs, std::string* out) {
  AppendF(out, "%" PRId64 ",%" PRIu64 ",%d,%.3f,%.3f\n", obs.t_ns, obs.point_id, obs.camera, obs.u,
          obs.v);
}

bool ParseTrajectoryRow(std::string_view line, TrajectoryRow* row, std::string* error) {
  const auto f = Split(line);
  if (!CheckCount(f, kTrajectoryFields, kLegacyTrajectoryFields, error)) return false;
  if (!ParseInt(f[0], &row->t_ns)) return Fail(error, "t_ns: expected an integer");
  if (!ParsePose(f, 1, "", &row->world_from_cam0, error)) return false;
  if (!ParseState(f[8], &row->state)) {
    return Fail(error, "state: expected tracking, relocalized, lost or not_initialized");
  }
  double* numbers[] = {&row->confidence, &row->median_distance_m, &row->median_gsd_m,
                       &row->speed_mps,  &row->v_max_mps,         &row->exposure_us,
                       &row->gain_db};
  static const char* kNames[] = {"confidence", "median_distance_m", "median_gsd_m", "speed_mps",
                                 "v_max_mps",  "exposure_us",       "gain_db"};
  for (int i = 0; i < 7; ++i) {
    if (!ParseDouble(f[9 + i], numbers[i])) {
      return Fail(error, std::string(kNames[i]) + ": expected a number");
    }
  }
  if (f[16] != "0" && f[16] != "1") return Fail(error, "saved: expected 0 or 1");
  row->saved = f[16] == "1";
  row->blur_px = row->angular_rate_radps = 0.0;
  if (f.size() == kTrajectoryFields) {
    if (!ParseDouble(f[17], &row->blur_px)) return Fail(error, "blur_px: expected a number");
    if (!ParseDouble(f[18], &row->angular_rate_radps)) {
      return Fail(error, "angular_rate_radps: expected a number");
    }
  }
  return true;
}

bool ParseImageRow(std::string_view line, ImageRow* row, std::string* error) {
  const auto f = Split(line);
  if (!CheckCount(f, kImageFields, kLegacyImageFields, error)) return false;
  if (!ParseInt(f[0], &row->t_ns)) return Fail(error, "t_ns: expected an integer");
  if (f[1].empty() || f[2].empty()) return Fail(error, "left_image/right_image: expected a path");
  row->left_image = std::string(f[1]);
  row->right_image = std::string(f[2]);
  if (!ParsePose(f, 3, "left_", &row->world_from_cam0, error)) return false;
  if (!ParsePose(f, 10, "right_", &row->world_from_cam1, error)) return false;
  double* numbers[] = {&row->median_distance_m, &row->median_gsd_m, &row->exposure_us,
                       &row->gain_db};
  static const char* kNames[] = {"median_distance_m", "median_gsd_m", "exposure_us", "gain_db"};
  for (int i = 0; i < 4; ++i) {
    if (!ParseDouble(f[17 + i], numbers[i])) {
      return Fail(error, std::string(kNames[i]) + ": expected a number");
    }
  }
  row->reason.clear();
  row->label.clear();
  if (f.size() == kImageFields) {
    row->reason = std::string(f[21]);
    row->label = std::string(f[22]);
  }
  return true;
}

bool ParseObservation(std::string_view line, Observation* obs, std::string* error) {
  const auto f = Split(line);
  if (!CheckCount(f, 5, error)) return false;
  int camera = 0;
  double u = 0, v = 0;
  if (!ParseInt(f[0], &obs->t_ns)) return Fail(error, "t_ns: expected an integer");
  if (!ParseInt(f[1], &obs->point_id)) return Fail(error, "point_id: expected an integer");
  if (!ParseInt(f[2], &camera) || (camera != 0 && camera != 1)) {
    return Fail(error, "camera: expected 0 or 1");
  }
  if (!ParseDouble(f[3], &u) || !ParseDouble(f[4], &v))
    return Fail(error, "u, v: expected numbers");
  obs->camera = static_cast<uint8_t>(camera);
  obs->u = static_cast<float>(u);
  obs->v = static_cast<float>(v);
  return true;
}

std::string SparsePlyString(const std::vector<SparsePoint>& points) {
  std::string out;
  out.reserve(64 * points.size() + 512);
  AppendF(&out,
          "ply\nformat ascii 1.0\ncomment fathom sparse map: mean GSD in metres, multiplicity = "
          "stereo pairs observing the point, colour = GSD class\nelement vertex %zu\n"
          "property double x\nproperty double y\nproperty double z\nproperty uint id\n"
          "property float mean_gsd\nproperty uint multiplicity\nproperty uchar red\n"
          "property uchar green\nproperty uchar blue\nend_header\n",
          points.size());
  for (const SparsePoint& p : points) {
    uint8_t rgb[3];
    GsdClassColour(p.gsd_class, rgb);
    AppendF(&out, "%.9g %.9g %.9g %" PRIu64 " %.6g %u %u %u %u\n", p.position.x(), p.position.y(),
            p.position.z(), p.id, p.mean_gsd_m, p.multiplicity, rgb[0], rgb[1], rgb[2]);
  }
  return out;
}

bool ParseSparsePly(std::string_view text, std::string_view source_name,
                    std::vector<SparsePoint>* points, std::string* error) {
  const std::string name(source_name);
  const size_t header_end = text.find("end_header\n");
  if (text.substr(0, 4) != "ply\n" || header_end == std::string_view::npos) {
    return Fail(error, name + ": expected a PLY header ending in end_header");
  }
  size_t count = 0;
  {
    const std::string header(text.substr(0, header_end));
    const size_t pos = header.find("element vertex ");
    if (pos == std::string::npos ||
        std::sscanf(header.c_str() + pos, "element vertex %zu", &count) != 1) {
      return Fail(error, name + ": expected an 'element vertex N' line");
    }
  }
  std::string_view body = text.substr(header_end + 11);
  // The count comes from the file: it may not promise more vertices than the body can hold
  // (a line is at least "0 0 0 0 0 0 0 0 0\n"), so a corrupt header cannot make it allocate.
  constexpr size_t kMinVertexLine = 18;
  if (count > body.size() / kMinVertexLine) {
    return Fail(error, name + ": element vertex " + std::to_string(count) +
                           ": more vertices than the file's " + std::to_string(body.size()) +
                           " bytes after the header can hold");
  }
  std::vector<SparsePoint> result;
  result.reserve(count);
  for (size_t i = 0; i < count; ++i) {
    const size_t nl = body.find('\n');
    if (nl == std::string_view::npos) {
      return Fail(error, name + ": vertex " + std::to_string(i) + ": expected " +
                             std::to_string(count) + " vertices, the file ends early");
    }
    const auto f = Split(body.substr(0, nl), ' ');
    body.remove_prefix(nl + 1);
    SparsePoint p;
    double x, y, z, gsd;
    uint32_t r, g, b;
    if (f.size() != 9 || !ParseDouble(f[0], &x) || !ParseDouble(f[1], &y) ||
        !ParseDouble(f[2], &z) || !ParseInt(f[3], &p.id) || !ParseDouble(f[4], &gsd) ||
        !ParseInt(f[5], &p.multiplicity) || !ParseInt(f[6], &r) || !ParseInt(f[7], &g) ||
        !ParseInt(f[8], &b)) {
      return Fail(error, name + ": vertex " + std::to_string(i) +
                             ": expected 'x y z id mean_gsd multiplicity red green blue'");
    }
    p.position = Eigen::Vector3d(x, y, z);
    p.mean_gsd_m = static_cast<float>(gsd);
    p.gsd_class = g > r && g > b ? GsdClass::kInRange
                  : b > r        ? GsdClass::kTooClose
                  : r > g        ? GsdClass::kTooFar
                                 : GsdClass::kUnknown;
    result.push_back(p);
  }
  *points = std::move(result);
  return true;
}

bool ReadTextFile(const std::string& path, std::string* text) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::ostringstream buffer;
  buffer << in.rdbuf();
  *text = buffer.str();
  return true;
}

namespace {

// Reads an append-only CSV: checks the header, skips a torn last line (no '\n'), counts and
// skips bad lines with a warning.
template <typename Row, typename ParseFn>
bool ReadCsv(const std::string& path, const std::string& name, std::string_view header,
             std::string_view legacy_header, bool required, ParseFn parse, std::vector<Row>* rows,
             SurveyReadReport* report, std::string* error) {
  std::string text;
  rows->clear();
  if (!ReadTextFile(path, &text)) {
    if (required) return Fail(error, name + ": cannot open the file");
    report->warnings.push_back(name + ": missing");
    return true;
  }
  std::string_view rest = text;
  size_t nl = rest.find('\n');
  std::string_view first = rest.substr(0, nl);
  if (!first.empty() && first.back() == '\r') first.remove_suffix(1);
  if (nl == std::string_view::npos || (first != header && first != legacy_header)) {
    return Fail(error, name + ": line 1: expected the header '" + std::string(header) + "'");
  }
  rest.remove_prefix(nl + 1);
  int line_no = 1;
  while (!rest.empty()) {
    ++line_no;
    nl = rest.find('\n');
    if (nl == std::string_view::npos) {
      ++report->torn_lines;
      report->warnings.push_back(name + ": line " + std::to_string(line_no) +
                                 ": torn last line skipped");
      break;
    }
    const std::string_view line = rest.substr(0, nl);
    rest.remove_prefix(nl + 1);
    Row row;
    std::string why;
    if (!parse(line, &row, &why)) {
      ++report->bad_lines;
      report->warnings.push_back(name + ": line " + std::to_string(line_no) + ": " + why);
      continue;
    }
    rows->push_back(std::move(row));
  }
  return true;
}

}  // namespace

bool ReadSurvey(const std::string& dir, Survey* survey, SurveyReadReport* report,
                std::string* error) {
  SurveyReadReport local_report;
  if (!report) report = &local_report;
  survey->dir = dir;
  if (!ReadRigYaml(dir + "/" + kCalibrationYaml, &survey->rig, error)) return false;
  if (!ReadTextFile(dir + "/" + kSurveyJson, &survey->survey_json)) {
    report->warnings.push_back(std::string(kSurveyJson) + ": missing");
  }
  if (!ReadCsv(dir + "/" + kImagesCsv, kImagesCsv, ImagesCsvHeader(), LegacyImagesCsvHeader(), true,
               ParseImageRow, &survey->images, report, error) ||
      !ReadCsv(dir + "/" + kTrajectoryCsv, kTrajectoryCsv, TrajectoryCsvHeader(),
               LegacyTrajectoryCsvHeader(), false, ParseTrajectoryRow, &survey->trajectory, report,
               error) ||
      !ReadCsv(dir + "/" + kObservationsCsv, kObservationsCsv, ObservationsCsvHeader(),
               ObservationsCsvHeader(), false, ParseObservation, &survey->observations, report,
               error)) {
    return false;
  }
  std::string ply;
  survey->points.clear();
  if (ReadTextFile(dir + "/" + kSparsePly, &ply)) {
    if (!ParseSparsePly(ply, kSparsePly, &survey->points, error)) return false;
  } else {
    report->warnings.push_back(std::string(kSparsePly) + ": missing");
  }
  return true;
}

}  // namespace fathom
