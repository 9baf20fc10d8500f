#include "firmware/survey/survey_report.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <sstream>

namespace fathom {
namespace {

using json = nlohmann::json;

double Round(double v, double step) { return std::round(v / step) * step; }

std::string Base64(const std::string& bytes) {
  static const char* kAlphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  for (size_t i = 0; i < bytes.size(); i += 3) {
    uint32_t n = static_cast<uint8_t>(bytes[i]) << 16;
    if (i + 1 < bytes.size()) n |= static_cast<uint8_t>(bytes[i + 1]) << 8;
    if (i + 2 < bytes.size()) n |= static_cast<uint8_t>(bytes[i + 2]);
    out += kAlphabet[(n >> 18) & 63];
    out += kAlphabet[(n >> 12) & 63];
    out += i + 1 < bytes.size() ? kAlphabet[(n >> 6) & 63] : '=';
    out += i + 2 < bytes.size() ? kAlphabet[n & 63] : '=';
  }
  return out;
}

// The quick-look's previews and figures (`fathom quicklook`, SURVEY/quicklook/), when present.
json QuicklookData(const std::string& survey_dir) {
  const std::string dir = survey_dir + "/quicklook/";
  std::string summary, height, ortho;
  if (!ReadTextFile(dir + "quicklook.json", &summary) ||
      !ReadTextFile(dir + "height.png", &height) || !ReadTextFile(dir + "ortho.png", &ortho)) {
    return nullptr;
  }
  json q = json::parse(summary, nullptr, false);
  if (!q.is_object()) return nullptr;
  return {{"cell_m", q.value("cell_m", 0.0)},
          {"width", q.value("width", 0)},
          {"height", q.value("height", 0)},
          {"pairs_used", q.value("pairs_used", 0)},
          {"covered_share", q.value("covered_share", 0.0)},
          {"covered2_share", q.value("covered2_share", 0.0)},
          {"surface", q.value("surface", "")},
          {"height_range_m", q.value("preview_height_range_m", json::array())},
          {"height_png", "data:image/png;base64," + Base64(height)},
          {"ortho_png", "data:image/png;base64," + Base64(ortho)}};
}

// The quick-look section: both previews on a checkerboard, so the holes show.
void QuicklookHtml(const json& q, std::ostringstream& h) {
  char caption[256];
  const json& range = q["height_range_m"];
  std::snprintf(caption, sizeof(caption),
                "%d x %d cells of %.1f mm over the %s, %.1f %% seen by a pair, %.1f %% by two or "
                "more; height colours from %.3f m to %.3f m",
                q["width"].get<int>(), q["height"].get<int>(), q["cell_m"].get<double>() * 1e3,
                q["surface"].get<std::string>().c_str(), 100 * q["covered_share"].get<double>(),
                100 * q["covered2_share"].get<double>(),
                range.size() == 2 ? range[0].get<double>() : 0.0,
                range.size() == 2 ? range[1].get<double>() : 0.0);
  const char* style =
      "max-width:100%;background:repeating-conic-gradient(#bbb 0 25%,#eee 0 50%) 0 0/16px 16px";
  h << "<section id=\"quicklook\"><h2>Quick-look</h2>\n<p>" << caption << "</p>\n"
    << "<figure><img id=\"quicklook-height\" alt=\"height map\" style=\"" << style << "\" src=\""
    << q["height_png"].get<std::string>() << "\"><figcaption>height map</figcaption></figure>\n"
    << "<figure><img id=\"quicklook-ortho\" alt=\"orthophoto\" style=\"" << style << "\" src=\""
    << q["ortho_png"].get<std::string>() << "\"><figcaption>orthophoto</figcaption></figure>"
    << "</section>\n";
}

// A number from fathom.yaml's text in survey.json (config.fathom_yaml), e.g. "gsd_min_mm".
double YamlNumber(const std::string& yaml, const std::string& key, double fallback) {
  const size_t at = yaml.find("\n  " + key + ":");
  if (at == std::string::npos) return fallback;
  return std::strtod(yaml.c_str() + at + key.size() + 4, nullptr);
}

double StateLevel(TrackingState s) {
  switch (s) {
    case TrackingState::kTracking:
      return 1.0;
    case TrackingState::kRelocalized:
      return 0.5;
    default:
      return 0.0;
  }
}

json TrajectorySeries(const Survey& survey, size_t max_points) {
  const auto& rows = survey.trajectory;
  const size_t stride = std::max<size_t>(1, (rows.size() + max_points - 1) / max_points);
  json t = json::array(), x = json::array(), y = json::array(), z = json::array();
  json speed = json::array(), vmax = json::array(), blur = json::array(), exposure = json::array();
  json gain = json::array(), distance = json::array(), gsd = json::array();
  json confidence = json::array(), state = json::array();
  const int64_t t0 = rows.empty() ? 0 : rows.front().t_ns;
  for (size_t i = 0; i < rows.size(); i += stride) {
    const TrajectoryRow& r = rows[i];
    const Eigen::Vector3d& p = r.world_from_cam0.translation();
    t.push_back(Round((r.t_ns - t0) * 1e-9, 1e-3));
    x.push_back(Round(p.x(), 1e-4));
    y.push_back(Round(p.y(), 1e-4));
    z.push_back(Round(p.z(), 1e-4));
    speed.push_back(Round(r.speed_mps, 1e-4));
    vmax.push_back(Round(r.v_max_mps, 1e-4));
    blur.push_back(Round(r.blur_px, 1e-3));
    exposure.push_back(Round(r.exposure_us, 0.1));
    gain.push_back(Round(r.gain_db, 0.01));
    distance.push_back(Round(r.median_distance_m, 1e-4));
    gsd.push_back(Round(r.median_gsd_m * 1e3, 1e-4));
    confidence.push_back(Round(r.confidence, 1e-3));
    state.push_back(StateLevel(r.state));
  }
  return {{"t_s", t},
          {"x", x},
          {"y", y},
          {"z", z},
          {"speed_mps", speed},
          {"v_max_mps", vmax},
          {"blur_px", blur},
          {"exposure_us", exposure},
          {"gain_db", gain},
          {"distance_m", distance},
          {"gsd_mm", gsd},
          {"confidence", confidence},
          {"state_level", state}};
}

json GsdHistogram(const std::vector<SparsePoint>& points, double gsd_min_mm, double gsd_max_mm) {
  std::vector<double> mm;
  for (const SparsePoint& p : points) {
    if (p.mean_gsd_m > 0.0f) mm.push_back(p.mean_gsd_m * 1e3);
  }
  std::sort(mm.begin(), mm.end());
  const double top = std::max(gsd_max_mm * 1.5, mm.empty() ? 1.0 : mm[mm.size() * 99 / 100]);
  constexpr int kBins = 40;
  const double width = top / kBins;
  json centres = json::array(), counts = json::array();
  std::vector<int> n(kBins, 0);
  for (double v : mm) ++n[std::min(kBins - 1, static_cast<int>(v / width))];
  for (int i = 0; i < kBins; ++i) {
    centres.push_back(Round((i + 0.5) * width, 1e-5));
    counts.push_back(n[i]);
  }
  return {{"centres_mm", centres},
          {"counts", counts},
          {"gsd_min_mm", gsd_min_mm},
          {"gsd_max_mm", gsd_max_mm},
          {"points", mm.size()}};
}

// The surface's best-fit plane through the points: its centre and two in-plane axes.
struct Plane {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d u = Eigen::Vector3d::UnitX(), v = Eigen::Vector3d::UnitZ();
};

Plane FitPlane(const std::vector<SparsePoint>& points) {
  Plane plane;
  if (points.size() < 3) return plane;
  for (const SparsePoint& p : points) plane.centre += p.position;
  plane.centre /= static_cast<double>(points.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const SparsePoint& p : points) {
    const Eigen::Vector3d d = p.position - plane.centre;
    cov += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  plane.u = eig.eigenvectors().col(2);  // largest spread first
  plane.v = eig.eigenvectors().col(1);
  return plane;
}

int CoverageClass(uint32_t multiplicity, int min_pairs) {
  if (multiplicity == 0) return 0;
  if (static_cast<int>(multiplicity) < min_pairs) return 1;
  return static_cast<int>(multiplicity) < 2 * min_pairs ? 2 : 3;
}

json Coverage(const std::vector<SparsePoint>& map, const Plane& plane,
              const SurveyReportOptions& options) {
  const int n = options.min_pairs;
  const std::string labels[4] = {"no saved pair", "fewer than " + std::to_string(n) + " pairs",
                                 std::to_string(n) + "–" + std::to_string(2 * n - 1) + " pairs",
                                 std::to_string(2 * n) + "+ pairs"};
  json classes = json::array();
  std::vector<json> xs(4, json::array()), zs(4, json::array());
  const size_t stride = std::max<size_t>(1, map.size() / options.max_plot_points + 1);
  for (size_t i = 0; i < map.size(); i += stride) {
    const Eigen::Vector3d d = map[i].position - plane.centre;
    const int k = CoverageClass(map[i].multiplicity, n);
    xs[k].push_back(Round(d.dot(plane.u), 1e-4));
    zs[k].push_back(Round(d.dot(plane.v), 1e-4));
  }
  for (int k = 0; k < 4; ++k) classes.push_back({{"label", labels[k]}, {"x", xs[k]}, {"z", zs[k]}});
  return {{"classes", classes}};
}

std::string Extent(double a, double b) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.2f–%.2f", a, b);
  return buffer;
}

json Gaps(const Survey& survey, const std::vector<SparsePoint>& map, const Plane& plane,
          const SurveyReportOptions& options, int* areas, int* lost) {
  json rows = json::array();
  // Areas: grid cells of the plane holding map points, most of which fewer than N pairs see.
  std::map<std::pair<int, int>, std::pair<int, int>> cells;  // (all, well seen)
  for (const SparsePoint& p : map) {
    const Eigen::Vector3d d = p.position - plane.centre;
    auto& c = cells[{static_cast<int>(std::floor(d.dot(plane.u) / options.cell_m)),
                     static_cast<int>(std::floor(d.dot(plane.v) / options.cell_m))}];
    ++c.first;
    c.second += static_cast<int>(p.multiplicity) >= options.min_pairs;
  }
  *areas = 0;
  for (const auto& [cell, count] : cells) {
    if (count.first < 5 || 2 * count.second >= count.first) continue;
    ++*areas;
    if (rows.size() >= 60) continue;
    const double u0 = cell.first * options.cell_m, v0 = cell.second * options.cell_m;
    rows.push_back(
        {{"what", "area seen by fewer than " + std::to_string(options.min_pairs) + " saved pairs"},
         {"where", "u " + Extent(u0, u0 + options.cell_m) + " m, v " +
                       Extent(v0, v0 + options.cell_m) + " m"},
         {"extent", std::to_string(count.first - count.second) + " of " +
                        std::to_string(count.first) + " points"}});
  }
  // Stretches lost: trusted frames too far apart in time.
  *lost = 0;
  const auto& tr = survey.trajectory;
  const int64_t t0 = tr.empty() ? 0 : tr.front().t_ns;
  for (size_t i = 1; i < tr.size(); ++i) {
    const double dt = (tr[i].t_ns - tr[i - 1].t_ns) * 1e-9;
    if (dt <= options.lost_gap_s && tr[i].state != TrackingState::kRelocalized) continue;
    ++*lost;
    char what[96];
    std::snprintf(what, sizeof(what), "t %.1f–%.1f s", (tr[i - 1].t_ns - t0) * 1e-9,
                  (tr[i].t_ns - t0) * 1e-9);
    char extent[32];
    std::snprintf(extent, sizeof(extent), "%.1f s", dt);
    rows.push_back({{"what", dt > options.lost_gap_s ? "tracking lost" : "relocalised"},
                    {"where", what},
                    {"extent", extent}});
  }
  return rows;
}

std::string Escape(std::string_view text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

}  // namespace

nlohmann::json SurveyReportData(const Survey& survey, const std::vector<SparsePoint>& map,
                                const SurveyReportOptions& options) {
  const json meta = json::parse(survey.survey_json, nullptr, /*allow_exceptions=*/false);
  const json summary = meta.is_object() ? meta.value("summary", json::object()) : json::object();
  std::string yaml;
  if (meta.is_object() && meta.contains("config") && meta["config"].is_object()) {
    yaml = meta["config"].value("fathom_yaml", "");
  }
  const double gsd_min = YamlNumber(yaml, "gsd_min_mm", 1.0);
  const double gsd_max = YamlNumber(yaml, "gsd_max_mm", 2.0);
  const Plane plane = FitPlane(map);
  int areas = 0, lost = 0;
  json data;
  data["name"] = meta.is_object() ? meta.value("name", "") : "";
  data["trajectory"] = TrajectorySeries(survey, options.max_plot_points);
  json saved = {{"x", json::array()},
                {"y", json::array()},
                {"z", json::array()},
                {"label", json::array()},
                {"reason", json::array()}};
  std::map<std::string, int> reasons;
  for (const ImageRow& row : survey.images) {
    const Eigen::Vector3d& p = row.world_from_cam0.translation();
    saved["x"].push_back(Round(p.x(), 1e-4));
    saved["y"].push_back(Round(p.y(), 1e-4));
    saved["z"].push_back(Round(p.z(), 1e-4));
    saved["label"].push_back(row.label);
    saved["reason"].push_back(row.reason);
    ++reasons[row.reason.empty() ? "unknown" : row.reason];
  }
  data["saved"] = saved;
  data["gsd_histogram"] = GsdHistogram(survey.points, gsd_min, gsd_max);
  data["coverage"] = Coverage(map, plane, options);
  data["gaps"] = {
      {"rows", Gaps(survey, map, plane, options, &areas, &lost)},
      {"note", "Areas are cells of " + std::to_string(options.cell_m).substr(0, 4) +
                   " m on the surface's best-fit plane (u, v as in the coverage plot)."}};
  const auto& tr = survey.trajectory;
  json s;
  s["start_utc"] = meta.is_object() ? meta.value("start_utc", json()) : json();
  s["end_utc"] = meta.is_object() ? meta.value("end_utc", json()) : json();
  s["duration_s"] = tr.empty() ? 0.0 : Round((tr.back().t_ns - tr.front().t_ns) * 1e-9, 0.1);
  s["path_length_m"] = Round(summary.value("path_length_m", 0.0), 0.01);
  s["frames_tracked"] = tr.size();
  s["pairs_saved"] = survey.images.size();
  s["pairs_by_reason"] = reasons;
  s["held_blurred"] = summary.value("held_blurred", 0);
  s["held_low_confidence"] = summary.value("held_low_confidence", 0);
  s["loops_closed"] = summary.value("loops_closed", json());
  s["map_points"] = map.size();
  s["sparse_points"] = survey.points.size();
  s["gap_areas"] = areas;
  s["lost_stretches"] = lost;
  json warnings = json::array();
  if (summary.value("saving_stopped", false)) {
    warnings.push_back("saving stopped: " + summary.value("warning", std::string("?")));
  }
  if (summary.value("pairs_dropped", 0) > 0) {
    warnings.push_back(std::to_string(summary.value("pairs_dropped", 0)) + " pairs dropped");
  }
  if (!meta.is_object() || !meta.value("closed", false)) warnings.push_back("survey not closed");
  s["warnings"] = warnings;
  data["summary"] = s;
  return data;
}

std::string SurveyReportHtml(const nlohmann::json& data, std::string_view script,
                             std::string_view css) {
  const json& s = data["summary"];
  std::ostringstream h;
  const std::string name = data.value("name", "");
  h << "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
    << "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
    << "<title>fathom survey report " << Escape(name) << "</title>\n<style>" << css
    << "</style></head>\n<body>\n<h1>Survey " << Escape(name) << "</h1>\n";
  const int gaps = s.value("gap_areas", 0), lost = s.value("lost_stretches", 0);
  h << "<p class=\"verdict\">" << (gaps == 0 && lost == 0 ? "No gaps found" : "Gaps found: ")
    << (gaps ? std::to_string(gaps) + " areas seen by too few saved pairs " : "")
    << (lost ? std::to_string(lost) + " stretches lost" : "") << "</p>\n<table id=\"summary\">\n";
  auto row = [&](const char* what, const json& value) {
    h << "<tr><th>" << what << "</th><td>"
      << Escape(value.is_string() ? value.get<std::string>() : value.dump()) << "</td></tr>\n";
  };
  row("start (UTC)", s["start_utc"]);
  row("end (UTC)", s["end_utc"]);
  row("duration (s)", s["duration_s"]);
  row("path length (m)", s["path_length_m"]);
  row("frames tracked", s["frames_tracked"]);
  row("pairs saved", s["pairs_saved"]);
  row("pairs saved, why", s["pairs_by_reason"]);
  row("held back: blurred", s["held_blurred"]);
  row("held back: low confidence", s["held_low_confidence"]);
  row("loops closed", s["loops_closed"].is_null() ? json("not recorded") : s["loops_closed"]);
  row("map points / tie points", json(std::to_string(s.value("map_points", 0)) + " / " +
                                      std::to_string(s.value("sparse_points", 0))));
  h << "</table>\n";
  for (const auto& w : s["warnings"])
    h << "<p class=\"warn\">" << Escape(w.get<std::string>()) << "</p>\n";
  json page_data = data;
  if (data.contains("quicklook") && data["quicklook"].is_object()) {
    QuicklookHtml(data["quicklook"], h);
    page_data["quicklook"].erase("height_png");  // in the page once, as the images
    page_data["quicklook"].erase("ortho_png");
  }
  std::string blob = page_data.dump();
  for (size_t at = 0; (at = blob.find("</", at)) != std::string::npos; at += 3)
    blob.replace(at, 2, "<\\/");
  h << "<div id=\"plots\"></div>\n<script type=\"application/json\" id=\"fathom-report-data\">"
    << blob << "</script>\n<script>" << script << "</script>\n</body></html>\n";
  return h.str();
}

bool MakeSurveyReport(const std::string& survey_dir, const std::string& ui_dir, std::string* html,
                      std::string* error) {
  Survey survey;
  SurveyReadReport report;
  if (!ReadSurvey(survey_dir, &survey, &report, error)) return false;
  std::vector<SparsePoint> map = survey.points;
  std::string text;
  if (ReadTextFile(survey_dir + "/" + kSparseMapPly, &text) &&
      !ParseSparsePly(text, kSparseMapPly, &map, error)) {
    return false;
  }
  std::string script, css;
  if (!ReadTextFile(ui_dir + "/report.js", &script) ||
      !ReadTextFile(ui_dir + "/report.css", &css)) {
    *error = ui_dir + ": report.js or report.css missing (the viewer's bundle, built by ui_web)";
    return false;
  }
  json data = SurveyReportData(survey, map);
  data["quicklook"] = QuicklookData(survey_dir);
  *html = SurveyReportHtml(data, script, css);
  return true;
}

}  // namespace fathom
