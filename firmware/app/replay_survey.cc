// SurveySink: `fathom replay`'s survey folder through fathomd's guidance, policy and writer.
#include "firmware/app/replay_survey.h"

#include "firmware/app/config.h"
#include "firmware/daemon/tracking_pipeline.h"
#include "firmware/survey/survey_checksums.h"
#include "slam/base/image.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <set>

namespace fathom {
namespace {

namespace fs = std::filesystem;

// What a replay writes into OUT; ClearPreviousReplay removes these and nothing else.
const std::set<std::string>& ReplayOutputNames() {
  static const std::set<std::string> names = {
      kSurveyJson,      kCalibrationYaml, kTrajectoryCsv, kTrajectoryTum, kImagesCsv,
      kObservationsCsv, kSparsePly,       kSparseMapPly,  kSha256Sums,    "stats.json",
      "ate.json",       "report.html",    "images"};
  return names;
}

// The writer encodes Mono8/Bgr8 as they are and demosaics a Bayer mosaic to colour.
Image WrapMat(const cv::Mat& mat, PixelFormat format) {
  return Image::Wrap(const_cast<uint8_t*>(mat.data), mat.cols, mat.rows,
                     static_cast<int>(mat.step[0]), format, nullptr);
}

}  // namespace

bool ClearPreviousReplay(const std::string& out_dir, std::string* error) {
  std::error_code ec;
  if (!fs::exists(out_dir, ec) || fs::is_empty(out_dir, ec)) return true;
  if (!fs::is_directory(out_dir, ec)) {
    *error = out_dir + ": exists and is not a folder.";
    return false;
  }
  const fs::path root(out_dir);
  for (const auto& entry : fs::directory_iterator(root, ec)) {
    std::string name = entry.path().filename().string();
    if (name.size() > 4 && name.ends_with(".tmp")) name.resize(name.size() - 4);
    if (!ReplayOutputNames().count(name)) {
      *error = out_dir + ": holds " + entry.path().filename().string() +
               ", which is not a fathom replay's output; choose an empty or new folder.";
      return false;
    }
  }
  std::string text;
  if (ReadTextFile((root / kSurveyJson).string(), &text)) {
    const nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
    if (!j.is_object() || !j.contains("config") || !j["config"].is_object() ||
        !j["config"].contains("replay")) {
      *error = out_dir +
               ": holds a survey that fathom replay did not write (survey.json has no "
               "config.replay); it is left alone, choose another folder.";
      return false;
    }
  }
  for (const auto& entry : fs::directory_iterator(root, ec)) fs::remove_all(entry.path(), ec);
  if (ec) {
    *error = out_dir + ": cannot clear the previous replay's output (" + ec.message() + ").";
    return false;
  }
  return true;
}

SurveySink::SurveySink(const SurveySinkOptions& options) : options_(options) {}

SurveySink::~SurveySink() {
  if (writer_ && writer_->is_open()) writer_->Close();
}

bool SurveySink::Begin(const ReplayContext& context, std::string* error) {
  context_ = context;
  if (context.pipeline == nullptr || context.config == nullptr) {
    *error = "the survey sink needs the replay's pipeline and configuration.";
    return false;
  }
  if (!ClearPreviousReplay(context.out_dir, error)) return false;
  const FathomConfig& config = *context.config;
  // fathomd's live settings from the same fathom.yaml keys (Daemon::Start).
  GuidanceConfig g;
  g.gsd_min_m = config.survey.gsd_min_mm * 1e-3;
  g.gsd_max_m = config.survey.gsd_max_mm * 1e-3;
  g.blur_tolerance_px = config.survey.blur_tolerance_px;
  guidance_.set_config(g);
  CaptureConfig c;
  c.mode = config.survey.capture_mode;
  c.overlap = config.survey.overlap;
  c.new_points_min_gsd_m = config.survey.gsd_min_mm * 1e-3;
  c.timed_period_ns = static_cast<int64_t>(1e9 / std::max(0.01, config.survey.timed_rate_hz));
  recorder_.policy().set_config(c);
  if (!config.survey.targets_file.empty()) {
    std::vector<CaptureTarget> targets;
    if (!ReadCaptureTargets(config.survey.targets_file, &targets, error)) return false;
    recorder_.policy().SetTargets(std::move(targets));
  }
  recorder_.Reset();
  cam0_from_cam1_ = context.rig.cam1_from_cam0.Inverse();
  exposure_us_ = config.cameras.exposure_us;
  gain_db_ = config.cameras.gain_db;

  SurveyInfo info;
  info.rig = context.rig;
  info.name = fs::path(context.out_dir).filename().string();
  info.config = nlohmann::json::object();
  info.config["fathom_yaml"] = ConfigYamlString(config);
  info.config["replay"] = {{"exposure_us", exposure_us_},
                           {"gain_db", gain_db_},
                           {"note", "exposure and gain are the configured values, not measured"}};
  SurveyWriterOptions writer_options = options_.writer;
  writer_options.sparse_filter = SparseFilterFromConfig(config.survey);
  writer_ = std::make_unique<SurveyWriter>(writer_options);
  return writer_->Open(context.out_dir, info, error);
}

void SurveySink::OnFrame(const ReplayFrame& frame) {
  ++frames_;
  const FrameReport& report = *frame.report;
  TrackingPipeline& pipeline = *context_.pipeline;
  const RectifiedStereo& rect = pipeline.tracking_camera();
  // GSD and blur in the saved photographs' pixels; the overlap rule in the tracking images'.
  const double f = pipeline.PhotoFocalPx();

  // Guidance on every stereo-matched point, as fathomd's tracking loop does.
  const StereoFeatures& features = pipeline.features();
  points_.clear();
  for (int i = 0; i < features.left.size(); ++i) {
    if (!features.HasDepth(i)) continue;
    points_.push_back(
        {features.left.keypoints[i].x, features.left.keypoints[i].y, features.depth[i]});
  }
  GuidanceInput gin;
  gin.t_ns = frame.t_ns;
  gin.world_from_cam0 = frame.world_from_cam0;
  gin.state = report.state;
  gin.confidence = report.confidence;
  gin.points = points_;
  gin.exposure_us = exposure_us_;
  gin.gain_db = gain_db_;
  gin.focal_px = f;
  gin.width = context_.rig.cameras[0].width;
  gin.height = context_.rig.cameras[0].height;
  const GuidanceOutput g = guidance_.Update(gin);
  if (!report.Trusted()) {
    guidance_.Reset();
    return;
  }

  recorder_.Observe(report);
  const CaptureDecision decision =
      recorder_.Decide(frame.t_ns, frame.world_from_cam0, g, rect, /*requested=*/false);
  bool saved = false;
  if (decision.save && frame.raw_left != nullptr && frame.raw_right != nullptr &&
      !frame.raw_left->empty() && !frame.raw_right->empty()) {
    const ImageRow row = recorder_.MakeImageRow(frame.t_ns, frame.world_from_cam0, cam0_from_cam1_,
                                                g, exposure_us_, gain_db_, decision);
    observations_.clear();
    if (report.points != nullptr) {
      pipeline.AppendObservations(*report.points, row.t_ns, &observations_);
    }
    // Offline nothing is gained by dropping: wait for the writer instead.
    if (writer_->WaitForPairSlot()) {
      saved = writer_->SavePair(WrapMat(*frame.raw_left, frame.raw_format),
                                WrapMat(*frame.raw_right, frame.raw_format), row, observations_);
    }
    if (saved) {
      ++pairs_saved_;
      recorder_.OnSaved(g, decision);
    }
  }

  writer_->AddFrame(MakeTrajectoryRow(frame.t_ns, frame.world_from_cam0, report, g, exposure_us_,
                                      gain_db_, saved));
  anchors_.Add(report, frame.t_ns);
}

bool SurveySink::End(std::string* error) {
  if (!writer_ || !writer_->is_open()) return true;
  // The final map (local mapping has finished): positions in the world the poses are in.
  std::vector<SparsePoint> sparse;
  const double f = context_.pipeline->PhotoFocalPx();
  StereoSlam& slam = context_.pipeline->slam();
  PoseCorrections corrections;
  {
    std::lock_guard lock(slam.map().mutex());
    corrections = anchors_.CorrectionsByKey(slam.map());
    sparse.reserve(slam.map().NumPoints());
    for (const auto& [id, point] : slam.map().points()) {
      SparsePoint p;
      p.id = static_cast<uint64_t>(id);
      p.position = point->position_world;
      sparse.push_back(p);
    }
  }
  recorder_.FillSparse(f, guidance_.config(), &sparse);
  std::sort(sparse.begin(), sparse.end(),
            [](const SparsePoint& a, const SparsePoint& b) { return a.id < b.id; });
  writer_->SetMapPoints(std::move(sparse));
  const CapturePolicyCounters& c = recorder_.policy().counters();
  nlohmann::json summary;
  summary["source"] = "fathom replay";
  summary["frames_replayed"] = frames_;
  summary["capture_mode"] = CaptureModeName(recorder_.policy().config().mode);
  summary["held_blurred"] = c.held_blurred;
  summary["held_low_confidence"] = c.held_low_confidence;
  writer_->Close(summary, &corrections);
  const SurveyWriterStatus status = writer_->status();
  if (status.saving_stopped) {
    *error = status.warning + ".";
    return false;
  }
  if (status.pairs_dropped > 0 || status.rows_dropped > 0) {
    *error = context_.out_dir + ": the survey writer dropped " +
             std::to_string(status.pairs_dropped) + " pairs and " +
             std::to_string(status.rows_dropped) + " trajectory rows.";
    return false;
  }
  return true;
}

}  // namespace fathom
