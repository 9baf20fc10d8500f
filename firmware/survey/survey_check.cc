// Checks a survey folder and repairs what it can (torn lines, missing images, lost rows).
#include "firmware/survey/survey_check.h"

#include "firmware/survey/survey_checksums.h"
#include "firmware/survey/survey_format.h"
#include "firmware/survey/survey_lock.h"
#include "firmware/survey/survey_writer.h"
#include "slam/camera/rig_io.h"

#include <fcntl.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <set>

namespace fathom {
namespace {

namespace fs = std::filesystem;

bool WriteAtomically(const fs::path& path, const std::string& data) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << data;
    out.flush();
    if (!out) return false;
  }
  const int fd = ::open(tmp.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  return !ec;
}

// Splits a CSV file into its header, whole lines and whether the last line was torn.
struct CsvText {
  bool exists = false;
  std::string header;
  std::vector<std::string> lines;
  bool torn = false;
};

CsvText ReadCsvText(const fs::path& path, bool has_header) {
  CsvText csv;
  std::string text;
  if (!ReadTextFile(path.string(), &text)) return csv;
  csv.exists = true;
  size_t start = 0;
  bool first = has_header;
  while (start < text.size()) {
    const size_t nl = text.find('\n', start);
    if (nl == std::string::npos) {
      csv.torn = true;
      break;
    }
    std::string line = text.substr(start, nl - start);
    start = nl + 1;
    if (first) {
      csv.header = std::move(line);
      first = false;
    } else {
      csv.lines.push_back(std::move(line));
    }
  }
  return csv;
}

bool FileNonEmpty(const fs::path& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec) && fs::file_size(path, ec) > 0;
}

}  // namespace

namespace {

// SHA256SUMS: the closed survey's files as the writer left them; written anew after a repair
// (or when missing or stale, with `repair`). A live survey has none yet.
void CheckChecksums(const std::string& dir, bool repair, SurveyCheckReport* report) {
  if (report->live) return;
  std::vector<std::string> problems;
  std::string error;
  const bool repaired = repair && !report->repairs.empty();
  if (!repaired) {
    if (!VerifySurveyChecksums(dir, &problems, &error)) problems.push_back(error);
    if (problems.empty()) return;
    if (!repair) {
      report->problems.insert(report->problems.end(), problems.begin(), problems.end());
      return;
    }
  }
  if (WriteSurveyChecksums(dir, &error)) {
    report->repairs.push_back(std::string(kSha256Sums) + ": written anew");
  } else {
    report->problems.push_back(error);
  }
}

}  // namespace

bool CheckSurvey(const std::string& dir, bool repair, SurveyCheckReport* report,
                 std::string* error) {
  *report = {};
  const fs::path root(dir);
  std::error_code ec;
  if (!fs::is_directory(root, ec)) {
    if (error) *error = dir + ": not a folder";
    return false;
  }
  // A live survey is only read; a repair keeps writers out while it runs.
  SurveyLock lock;
  bool busy = false;
  if (!lock.TryLock(dir, &busy, nullptr) && busy) {
    report->live = true;
    repair = false;
  }
  auto problem = [&](const std::string& what, bool fixed, const std::string& fix) {
    if (repair && fixed) {
      report->repairs.push_back(what + ": " + fix);
    } else {
      report->problems.push_back(what);
    }
  };

  // survey.json.
  nlohmann::json survey_json;
  {
    std::string text;
    if (!ReadTextFile((root / kSurveyJson).string(), &text)) {
      survey_json = {{"format", "fathom-survey"}, {"format_version", kSurveyFormatVersion}};
      const bool fixed = repair && WriteAtomically(root / kSurveyJson, survey_json.dump(2) + "\n");
      problem("survey.json: missing", fixed, "written anew (without the config snapshot)");
    } else if (!nlohmann::json::accept(text)) {
      report->problems.push_back("survey.json: does not parse as JSON");
    } else {
      survey_json = nlohmann::json::parse(text);
    }
  }

  // calibration.yaml (or from survey.json's snapshot).
  RigCalibration rig;
  std::string why;
  bool have_rig = ReadRigYaml((root / kCalibrationYaml).string(), &rig, &why);
  if (!have_rig) {
    bool fixed = false;
    if (repair && survey_json.contains("calibration_yaml") &&
        survey_json["calibration_yaml"].is_string()) {
      const std::string yaml = survey_json["calibration_yaml"];
      if (ParseRigYaml(yaml, "survey.json calibration_yaml", &rig, nullptr) &&
          WriteAtomically(root / kCalibrationYaml, yaml)) {
        fixed = have_rig = true;
      }
    }
    problem("calibration.yaml: " + why, fixed, "rebuilt from survey.json's calibration snapshot");
  }

  // Temporary files left by an interrupted write.
  for (const char* sub : {"", kLeftDir, kRightDir}) {
    const fs::path folder = root / sub;
    if (!fs::is_directory(folder, ec)) continue;
    for (const auto& entry : fs::directory_iterator(folder, ec)) {
      const bool leftover = entry.path().extension() == ".tmp" ||
                            entry.path().filename() == SurveyWriter::kReserveFile;
      if (!leftover || report->live) continue;
      const bool fixed = repair && fs::remove(entry.path(), ec);
      problem(
          fs::relative(entry.path(), root).string() + ": temporary file of an interrupted write",
          fixed, "removed");
    }
  }

  // trajectory.csv.
  std::vector<TrajectoryRow> frames;
  bool trajectory_dirty = false;
  {
    const CsvText csv = ReadCsvText(root / kTrajectoryCsv, true);
    if (!csv.exists) {
      report->problems.push_back("trajectory.csv: missing");
    } else {
      if (csv.header != TrajectoryCsvHeader()) {
        problem("trajectory.csv: line 1: not the expected header", true, "header rewritten");
        trajectory_dirty = true;
      }
      if (csv.torn) {
        problem("trajectory.csv: torn last line", true, "truncated");
        trajectory_dirty = true;
      }
      for (size_t i = 0; i < csv.lines.size(); ++i) {
        TrajectoryRow row;
        if (ParseTrajectoryRow(csv.lines[i], &row, &why)) {
          frames.push_back(row);
        } else {
          problem("trajectory.csv: line " + std::to_string(i + 2) + ": " + why, true, "dropped");
          trajectory_dirty = true;
        }
      }
    }
  }

  // images.csv: rows must parse and their images exist.
  std::vector<ImageRow> pairs;
  bool images_dirty = false;
  {
    const CsvText csv = ReadCsvText(root / kImagesCsv, true);
    if (!csv.exists) {
      problem("images.csv: missing", true, "written anew");
      images_dirty = true;
    }
    if (csv.exists && csv.header != ImagesCsvHeader()) {
      problem("images.csv: line 1: not the expected header", true, "header rewritten");
      images_dirty = true;
    }
    if (csv.torn) {
      problem("images.csv: torn last line (a pair in flight)", true, "truncated");
      images_dirty = true;
    }
    for (size_t i = 0; i < csv.lines.size(); ++i) {
      ImageRow row;
      const std::string where = "images.csv: line " + std::to_string(i + 2);
      if (!ParseImageRow(csv.lines[i], &row, &why)) {
        problem(where + ": " + why, true, "dropped");
        images_dirty = true;
      } else if (!FileNonEmpty(root / row.left_image) || !FileNonEmpty(root / row.right_image)) {
        problem(where + ": image " +
                    (FileNonEmpty(root / row.left_image) ? row.right_image : row.left_image) +
                    " is missing",
                true, "row dropped");
        images_dirty = true;
      } else {
        pairs.push_back(row);
      }
    }
  }

  // Image pairs on disk without a row: rebuild from the trajectory when it has the pose.
  {
    std::set<int64_t> listed;
    for (const ImageRow& row : pairs) listed.insert(row.t_ns);
    std::map<int64_t, const TrajectoryRow*> by_time;
    for (const TrajectoryRow& f : frames) by_time[f.t_ns] = &f;
    std::vector<ImageRow> rebuilt;
    if (fs::is_directory(root / kLeftDir, ec)) {
      for (const auto& entry : fs::directory_iterator(root / kLeftDir, ec)) {
        if (entry.path().extension() != ".png") continue;
        int64_t t_ns = 0;
        try {
          size_t used = 0;
          t_ns = std::stoll(entry.path().stem().string(), &used);
          if (used != entry.path().stem().string().size()) continue;
        } catch (...) {
          continue;
        }
        if (listed.count(t_ns)) continue;
        const std::string name = entry.path().filename().string();
        const std::string what = std::string(kLeftDir) + "/" + name + ": not in images.csv";
        const auto it = by_time.find(t_ns);
        if (!FileNonEmpty(root / kRightDir / name) || it == by_time.end() || !have_rig) {
          // The pair in flight at a crash (or a stray file): set aside, not deleted.
          bool moved = false;
          if (repair) {
            const fs::path aside = root / "images" / "unlisted";
            fs::create_directories(aside / "left", ec);
            fs::create_directories(aside / "right", ec);
            fs::rename(entry.path(), aside / "left" / name, ec);
            moved = !ec;
            if (moved && fs::exists(root / kRightDir / name, ec)) {
              fs::rename(root / kRightDir / name, aside / "right" / name, ec);
              moved = !ec;
            }
          }
          problem(what + " and cannot be restored (no right image, pose or calibration)", moved,
                  "moved to images/unlisted/");
          continue;
        }
        ImageRow row;
        row.t_ns = t_ns;
        row.left_image = std::string(kLeftDir) + "/" + name;
        row.right_image = std::string(kRightDir) + "/" + name;
        row.world_from_cam0 = it->second->world_from_cam0;
        row.world_from_cam1 = row.world_from_cam0 * rig.cam1_from_cam0.Inverse();
        row.median_distance_m = it->second->median_distance_m;
        row.median_gsd_m = it->second->median_gsd_m;
        row.exposure_us = it->second->exposure_us;
        row.gain_db = it->second->gain_db;
        rebuilt.push_back(row);
        problem(what, true, "row rebuilt from trajectory.csv and the calibration");
        images_dirty = true;
      }
    }
    pairs.insert(pairs.end(), rebuilt.begin(), rebuilt.end());
    std::sort(pairs.begin(), pairs.end(),
              [](const ImageRow& a, const ImageRow& b) { return a.t_ns < b.t_ns; });
  }

  // Saved flags.
  {
    std::set<int64_t> saved;
    for (const ImageRow& row : pairs) saved.insert(row.t_ns);
    int fixed_flags = 0;
    for (TrajectoryRow& f : frames) {
      const bool is_saved = saved.count(f.t_ns) > 0;
      if (f.saved != is_saved) {
        f.saved = is_saved;
        ++fixed_flags;
      }
    }
    if (fixed_flags > 0) {
      problem("trajectory.csv: " + std::to_string(fixed_flags) +
                  " saved flags disagree with images.csv",
              true, "fixed");
      trajectory_dirty = true;
    }
  }

  // trajectory.tum: one line per trajectory row.
  bool tum_dirty = false;
  {
    const CsvText tum = ReadCsvText(root / kTrajectoryTum, false);
    if (!tum.exists || tum.torn || tum.lines.size() != frames.size()) {
      problem("trajectory.tum: " + std::string(!tum.exists ? "missing"
                                                           : "out of step with "
                                                             "trajectory.csv"),
              true, "rebuilt from trajectory.csv");
      tum_dirty = true;
    }
  }

  // observations.csv: whole lines only.
  bool observations_dirty = false;
  std::vector<std::string> observation_lines;
  {
    CsvText csv = ReadCsvText(root / kObservationsCsv, true);
    if (csv.exists) {
      int bad = 0;
      Observation obs;
      for (std::string& line : csv.lines) {
        if (ParseObservation(line, &obs, &why)) {
          observation_lines.push_back(std::move(line));
        } else {
          ++bad;
        }
      }
      if (csv.torn || bad > 0 || csv.header != ObservationsCsvHeader()) {
        problem(
            "observations.csv: " + std::to_string(bad + (csv.torn ? 1 : 0)) + " torn or bad lines",
            true, "dropped");
        observations_dirty = true;
      }
    }
  }

  // sparse.ply.
  {
    std::string text;
    std::vector<SparsePoint> points;
    if (!ReadTextFile((root / kSparsePly).string(), &text)) {
      report->problems.push_back("sparse.ply: missing");
    } else if (!ParseSparsePly(text, kSparsePly, &points, &why)) {
      report->problems.push_back(why);
    }
  }

  // survey.json closed?
  bool json_dirty = false;
  if (survey_json.is_object() && !survey_json.value("closed", false) && !report->live) {
    problem("survey.json: not closed (the writer was interrupted)", true,
            "marked closed by fathom survey check");
    json_dirty = true;
  }

  if (repair) {
    auto rewrite = [&](bool dirty, const fs::path& path, const std::string& text) {
      if (dirty && !WriteAtomically(path, text)) {
        report->problems.push_back(path.filename().string() + ": cannot rewrite the file");
      }
    };
    std::string text(ImagesCsvHeader());
    text.push_back('\n');
    for (const ImageRow& row : pairs) FormatImageRow(row, &text);
    rewrite(images_dirty, root / kImagesCsv, text);
    text = std::string(TrajectoryCsvHeader()) + "\n";
    for (const TrajectoryRow& f : frames) FormatTrajectoryRow(f, &text);
    rewrite(trajectory_dirty, root / kTrajectoryCsv, text);
    text.clear();
    for (const TrajectoryRow& f : frames) FormatTumRow(f.t_ns, f.world_from_cam0, &text);
    rewrite(tum_dirty || trajectory_dirty, root / kTrajectoryTum, text);
    text = std::string(ObservationsCsvHeader()) + "\n";
    for (const std::string& line : observation_lines) text += line + "\n";
    rewrite(observations_dirty, root / kObservationsCsv, text);
    if (json_dirty) {
      survey_json["closed"] = true;
      survey_json["closed_by"] = "fathom survey check";
      survey_json["summary"]["pairs_saved"] = pairs.size();
      survey_json["summary"]["frames"] = frames.size();
      rewrite(true, root / kSurveyJson, survey_json.dump(2) + "\n");
    }
  }
  CheckChecksums(dir, repair, report);
  report->pairs = static_cast<int>(pairs.size());
  report->frames = static_cast<int>(frames.size());
  return true;
}

}  // namespace fathom
