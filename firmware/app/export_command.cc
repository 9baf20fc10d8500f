// `fathom export colmap|metashape SURVEY --out ...`: hand a survey to photogrammetry software.
#include "firmware/app/commands.h"
#include "firmware/survey/exports.h"
#include "firmware/survey/survey_format.h"

#include <CLI/CLI.hpp>

#include <iostream>
#include <memory>
#include <string>
#include <vector>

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

  struct KittiArgs {
    std::string survey, out;
  };
  auto kitti_args = std::make_shared<KittiArgs>();
  CLI::App* kitti = export_cmd->add_subcommand(
      "kitti", "The trajectory in KITTI odometry form: OUT/poses.txt and OUT/times.txt");
  kitti->add_option("survey", kitti_args->survey, "Survey folder")->required();
  kitti->add_option("--out", kitti_args->out, "Output folder (created)")->required();
  kitti->callback([kitti_args] {
    const Survey survey = ReadOrExit(kitti_args->survey);
    int rows = 0;
    std::string error;
    if (!ExportKitti(survey, kitti_args->out, &rows, &error)) {
      std::cerr << "error: " << error << "\n";
      Exit(1);
    }
    std::cout << "KITTI trajectory " << kitti_args->out << "/poses.txt: " << rows << " poses\n";
  });

  struct PlyArgs {
    std::string survey, out;
    bool map = false;
  };
  auto ply_args = std::make_shared<PlyArgs>();
  CLI::App* ply = export_cmd->add_subcommand(
      "ply", "The tie points (sparse.ply) as binary PLY with GSD, multiplicity and image colour");
  ply->add_option("survey", ply_args->survey, "Survey folder")->required();
  ply->add_option("--out", ply_args->out, "Output PLY file")->required();
  ply->add_flag("--map", ply_args->map, "The whole map (sparse_map.ply) instead of the tie points");
  ply->callback([ply_args] {
    const Survey survey = ReadOrExit(ply_args->survey);
    std::vector<SparsePoint> points = survey.points;
    std::string error, text;
    if (ply_args->map) {
      if (!ReadTextFile(ply_args->survey + "/" + kSparseMapPly, &text) ||
          !ParseSparsePly(text, kSparseMapPly, &points, &error)) {
        std::cerr << "error: " << ply_args->survey << "/" << kSparseMapPly << ": "
                  << (error.empty() ? "cannot read" : error) << "\n";
        Exit(1);
      }
    }
    if (!ExportBinaryPly(survey, points, ply_args->out, &error)) {
      std::cerr << "error: " << error << "\n";
      Exit(1);
    }
    std::cout << "binary PLY " << ply_args->out << ": " << points.size() << " points\n";
  });

  struct MetashapeArgs {
    std::string survey, out;
  };
  auto metashape_args = std::make_shared<MetashapeArgs>();
  CLI::App* metashape = export_cmd->add_subcommand(
      "metashape",
      "Metashape: OUT.csv a reference CSV (label,x,y,z,omega,phi,kappa), OUT.xml the cameras XML "
      "with calibration and the right camera as a slave sensor; and the images");
  metashape->add_option("survey", metashape_args->survey, "Survey folder")->required();
  metashape->add_option("--out", metashape_args->out, "Output .csv or .xml file")->required();
  metashape->callback([metashape_args] {
    const Survey survey = ReadOrExit(metashape_args->survey);
    int lines = 0;
    std::string error;
    const bool xml = metashape_args->out.ends_with(".xml");
    if (!(xml ? ExportMetashapeXml(survey, metashape_args->out, &lines, &error)
              : ExportMetashape(survey, metashape_args->out, &lines, &error))) {
      std::cerr << "error: " << error << "\n";
      Exit(1);
    }
    std::cout << (xml ? "Metashape cameras XML " : "Metashape reference ") << metashape_args->out
              << ": " << lines << " cameras\n";
  });
}

}  // namespace fathom
