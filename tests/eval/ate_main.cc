// fathom-ate: scores an estimated TUM trajectory against ground truth (ATE, scale, drift).
#include "tests/eval/trajectory_eval.h"

#include <CLI/CLI.hpp>

#include <iostream>

int main(int argc, char** argv) {
  CLI::App app{"fathom-ate: absolute trajectory error of a TUM trajectory against ground truth"};
  std::string gt_path, est_path;
  double max_dt_s = 0.002;
  double segment_m = 0.0;
  app.add_option("GROUNDTRUTH", gt_path, "ground-truth TUM file")->required();
  app.add_option("ESTIMATE", est_path, "estimated TUM file")->required();
  app.add_option("--max-dt", max_dt_s, "association tolerance in seconds");
  app.add_option("--segment", segment_m, "drift segment length in metres (default: path/4)");
  CLI11_PARSE(app, argc, argv);
  std::vector<fathom::StampedPose> gt, est, matched_gt, matched_est;
  std::string error;
  if (!fathom::ReadTumTrajectory(gt_path, &gt, &error) ||
      !fathom::ReadTumTrajectory(est_path, &est, &error)) {
    std::cerr << "fathom-ate: " << error << "\n";
    return 2;
  }
  fathom::AssociateByTime(gt, est, max_dt_s, &matched_gt, &matched_est);
  if (matched_est.size() < 3) {
    std::cerr << "fathom-ate: fewer than 3 poses of " << est_path << " match " << gt_path
              << " within " << max_dt_s << " s.\n";
    return 2;
  }
  const fathom::AteResult result = fathom::EvaluateTrajectory(matched_gt, matched_est, segment_m);
  std::cout << fathom::AteResultJson(result) << "\n";
  return 0;
}
