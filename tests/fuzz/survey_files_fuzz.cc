// Fuzz harness: the survey folder's text readers (firmware/survey/survey_format.h): sparse.ply,
// and the rows of trajectory.csv, images.csv and observations.csv; plus the ground-truth
// readers of recorded datasets (drivers/camera/replay/ground_truth.h: TUM lines). The first
// byte picks the reader; the rest is the file.
#include "drivers/camera/replay/ground_truth.h"
#include "firmware/survey/survey_format.h"
#include "tests/fuzz/fuzz_support.h"

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace {
// Every line of `text` through `parse`: what ReadSurvey does with a CSV.
template <typename Row, typename Parse>
void EachLine(std::string_view text, Parse parse) {
  while (!text.empty()) {
    const size_t nl = text.find('\n');
    const std::string_view line = text.substr(0, nl);
    Row row;
    std::string error;
    if (!parse(line, &row, &error) && error.empty()) __builtin_trap();
    if (nl == std::string_view::npos) break;
    text.remove_prefix(nl + 1);
  }
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  std::string error;
  switch (data[0] % 5) {
    case 0: {
      std::vector<fathom::SparsePoint> points;
      if (!fathom::ParseSparsePly(text, "sparse.ply", &points, &error) && error.empty()) {
        __builtin_trap();
      }
      break;
    }
    case 1:
      EachLine<fathom::TrajectoryRow>(text, fathom::ParseTrajectoryRow);
      break;
    case 2:
      EachLine<fathom::ImageRow>(text, fathom::ParseImageRow);
      break;
    case 3:
      EachLine<fathom::Observation>(text, fathom::ParseObservation);
      break;
    default: {
      const auto path = fathom::fuzz::ScratchDir() / "groundtruth.tum";
      fathom::fuzz::WriteWhole(path, text);
      fathom::GroundTruth truth;
      if (!fathom::ReadTumGroundTruth(path.string(), &truth, &error) && error.empty()) {
        __builtin_trap();
      }
      break;
    }
  }
  return 0;
}
