// The survey report: one self-contained HTML file saying whether a survey is good enough
// (summary, trajectory, GSD histogram, coverage, timelines, gaps), for `fathom report` and
// fathomd's /api/surveys/<name>/report.html. The plots are drawn by ui_web's report.js (uPlot),
// which the page inlines. Any thread; reads nothing itself beyond what it is given.
#pragma once

#include "firmware/survey/survey_format.h"

#include <nlohmann/json.hpp>

#include <string>
#include <string_view>
#include <vector>

namespace fathom {

struct SurveyReportOptions {
  int min_pairs = 2;               // an area seen by fewer saved pairs is a gap
  double cell_m = 0.25;            // gap grid cell on the surface's best-fit plane
  double lost_gap_s = 0.5;         // trusted frames further apart than this: a stretch lost
  size_t max_plot_points = 20000;  // larger series are thinned (every k-th) for the page
};

// What the page shows, as the JSON report.js reads (docs/formats.md, "Survey report").
// `map` is sparse_map.ply's points when the folder has them (coverage and gaps count the points
// no saved pair sees), else the survey's sparse.ply points.
nlohmann::json SurveyReportData(const Survey& survey, const std::vector<SparsePoint>& map,
                                const SurveyReportOptions& options = {});

// The whole page: the summary as HTML (readable without scripts), the data as JSON, report.js
// and report.css (ui_web's bundle) inlined.
std::string SurveyReportHtml(const nlohmann::json& data, std::string_view script,
                             std::string_view css);

// Reads SURVEY (and its sparse_map.ply) and writes the report to `html`; `ui_dir` holds
// report.js and report.css. False with one sentence on error.
bool MakeSurveyReport(const std::string& survey_dir, const std::string& ui_dir, std::string* html,
                      std::string* error);

}  // namespace fathom
