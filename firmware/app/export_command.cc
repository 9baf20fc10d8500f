// `fathom export colmap|metashape SURVEY --out ...`: hand a survey to photogrammetry software.
#include "firmware/app/commands.h"
#include "firmware/survey/exports.h"
#include "firmware/survey/survey_format.h"

#include <CLI/CLI.hpp>

#include <iostream>
#include <memory>
#include <string>

namespace fathom {
namespace {

[[noreturn]] void Exit(int code) { throw CLI::RuntimeError(code); }

Survey ReadOrExit(const std::string& dir) {
  Survey survey;
  SurveyReadReport report;
  std::string error;
  if (!ReadSurvey(dir, &survey, &report, &error)) {
    std::cerr << "error: " << error << "\n";
    Exit(1);
  }
  for (const std::string& warning : report.warnings) std::cerr << "warning: " << warning << "\n";
  return survey;
}

}  // namespace

void RegisterExportCommands(CLI::App& app) {
  CLI::App* export_cmd =
      app.add_subcommand("export", "Export a survey folder to photogrammetry software");
  export_cmd->require_subcommand(1);

  struct ColmapArgs {
    std::string survey, out;
    bool no_images = false, no_database = false;
    int min_shared = 15;
    double max_error_px = ColmapExportOptions().reintersect_max_error_px;
  };
  auto colmap_args = std::make_shared<ColmapArgs>();
  CLI::App* colmap = export_cmd->add_subcommand(
      "colmap", "A COLMAP project: sparse/0/{cameras,images,points3D}.txt, images/, database.db");
  colmap->add_option("survey", colmap_args->survey, "Survey folder")->required();
  colmap->add_option("--out", colmap_args->out, "Output folder (created)")->required();
  colmap->add_flag("--no-images", colmap_args->no_images, "Do not link the images into OUT/images");
  colmap->add_flag("--no-database", colmap_args->no_database, "Do not write OUT/database.db");
  colmap->add_option("--min-shared", colmap_args->min_shared,
                     "Tie points two images must share to get a match entry");
  colmap->add_option("--max-error", colmap_args->max_error_px,
                     "Re-intersect each point in the exported poses and leave out observations "
                     "further than this (px) from it; 0 writes the map's positions as they are");
  colmap->callback([colmap_args] {
    const Survey survey = ReadOrExit(colmap_args->survey);
    ColmapExportOptions options;
    options.link_images = !colmap_args->no_images;
    options.write_database = !colmap_args->no_database;
    options.min_shared_points = colmap_args->min_shared;
    options.reintersect_max_error_px = colmap_args->max_error_px;
    ColmapExportStats stats;
    std::string error;
    if (!ExportColmap(survey, colmap_args->out, options, &stats, &error)) {
      std::cerr << "error: " << error << "\n";
      Exit(1);
    }
    std::cout << "COLMAP project " << colmap_args->out << ": " << stats.images << " images, "
              << stats.points << " points, " << stats.observations << " observations ("
              << stats.observations_filtered << " left out, over "
              << options.reintersect_max_error_px << " px), " << stats.image_pairs
              << " matched image pairs, mean reprojection error "
              << stats.mean_reprojection_error_px << " px\n";
  });

  struct MetashapeArgs {
    std::string survey, out;
  };
  auto metashape_args = std::make_shared<MetashapeArgs>();
  CLI::App* metashape = export_cmd->add_subcommand(
      "metashape", "A Metashape reference CSV (label,x,y,z,omega,phi,kappa) and its images");
  metashape->add_option("survey", metashape_args->survey, "Survey folder")->required();
  metashape->add_option("--out", metashape_args->out, "Output CSV file")->required();
  metashape->callback([metashape_args] {
    const Survey survey = ReadOrExit(metashape_args->survey);
    int lines = 0;
    std::string error;
    if (!ExportMetashape(survey, metashape_args->out, &lines, &error)) {
      std::cerr << "error: " << error << "\n";
      Exit(1);
    }
    std::cout << "Metashape reference " << metashape_args->out << ": " << lines << " cameras\n";
  });
}

}  // namespace fathom
