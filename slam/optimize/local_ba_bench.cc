// Local bundle adjustment on one synthetic window (10 free + 20 fixed keyframes, stereo and
// monocular observations, 3 % gross outliers): the hand-written Schur solver against Ceres
// with auto-diff or analytic Jacobians and its Schur linear solvers. Counters: the final
// cost (½ Σ ‖r‖² over inliers), the LM steps tried and the outliers flagged, so that a faster
// variant can be seen to reach the same cost.
#include "slam/optimize/local_ba_synthetic.h"

#include <benchmark/benchmark.h>

namespace fathom {
namespace {

using Solver = LocalBaResult (*)(const SyntheticBaProblem&, std::vector<BaKeyframe>*,
                                 std::vector<BaPoint>*, std::vector<uint8_t>*);

template <bool kAnalytic, CeresBaOptions::LinearSolver kLinear>
LocalBaResult Ceres(const SyntheticBaProblem& s, std::vector<BaKeyframe>* keyframes,
                    std::vector<BaPoint>* points, std::vector<uint8_t>* is_outlier) {
  CeresBaOptions c;
  c.analytic_jacobians = kAnalytic;
  c.linear_solver = kLinear;
  return SolveLocalBaCeres(s.camera, keyframes, points, s.observations, is_outlier, {}, c);
}

// The hand-written solver with `kFirst` robust and `kSecond` plain LM steps at most.
template <int kFirst, int kSecond>
LocalBaResult Schur(const SyntheticBaProblem& s, std::vector<BaKeyframe>* keyframes,
                    std::vector<BaPoint>* points, std::vector<uint8_t>* is_outlier) {
  LocalBaOptions options;
  options.first_pass_iterations = kFirst;
  options.second_pass_iterations = kSecond;
  return SolveLocalBa(s.camera, keyframes, points, s.observations, is_outlier, options);
}

void Run(benchmark::State& state, Solver solver) {
  SyntheticBaOptions options;
  options.points = static_cast<int>(state.range(0));
  const SyntheticBaProblem s = MakeSyntheticBaProblem(options);
  std::vector<uint8_t> is_outlier;
  LocalBaResult result;
  std::vector<BaKeyframe> keyframes;
  std::vector<BaPoint> points;
  for (auto _ : state) {
    state.PauseTiming();
    keyframes = s.keyframes;
    points = s.points;
    state.ResumeTiming();
    result = solver(s, &keyframes, &points, &is_outlier);
    benchmark::DoNotOptimize(result);
  }
  state.counters["observations"] = static_cast<double>(s.observations.size());
  state.counters["initial_cost"] = result.initial_cost;
  state.counters["final_cost"] = BaCost(s.camera, keyframes, points, s.observations, is_outlier);
  state.counters["iterations"] = result.iterations;
  state.counters["outliers"] = result.outliers;
}

using L = CeresBaOptions::LinearSolver;
BENCHMARK_CAPTURE(Run, schur_handwritten, &Schur<4, 6>)
    ->Arg(1000)
    ->Arg(3000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(Run, schur_handwritten_3_3, &Schur<3, 3>)
    ->Arg(1000)
    ->Arg(3000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(Run, schur_handwritten_2_2, &Schur<2, 2>)
    ->Arg(1000)
    ->Arg(3000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(Run, ceres_autodiff_dense_schur, &Ceres<false, L::kDenseSchur>)
    ->Arg(1000)
    ->Arg(3000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(Run, ceres_analytic_dense_schur, &Ceres<true, L::kDenseSchur>)
    ->Arg(1000)
    ->Arg(3000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(Run, ceres_analytic_sparse_schur, &Ceres<true, L::kSparseSchur>)
    ->Arg(1000)
    ->Arg(3000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(Run, ceres_analytic_iterative_schur, &Ceres<true, L::kIterativeSchur>)
    ->Arg(1000)
    ->Arg(3000)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace fathom

BENCHMARK_MAIN();
